import pytest
import torch

from quattro_ros.network.model import PAPER_CONFIGS, GainTransformer, causal_mask

from learning_helpers import TINY


@pytest.mark.parametrize("system,params", [("cartpole", 402_693), ("quadrotor", 616_244)])
def test_paper_parameter_counts(system, params):
    model = GainTransformer.for_system(system)
    assert model.num_parameters() == params  # authors' release: ~402.7k and ~616.2k
    cfg = PAPER_CONFIGS[system]
    assert model.seq_len == 2 * cfg["horizon"] + 1


@pytest.mark.parametrize("n,m,T,p", [(4, 1, 30, 5), (12, 4, 50, 1)])
def test_shapes(n, m, T, p):
    model = GainTransformer(n, m, T, p, **TINY).eval()
    x, g = torch.randn(3, T + 1, n), torch.randn(3, p, m * (1 + n))
    h = model.tokens(x, g)
    assert h.shape == (3, 2 * T + 1, 32)
    assert model.decode(h).shape == h.shape
    assert model.project(h).shape == (3, T - p, m * (1 + n))
    assert model(x, g).shape == (3, T - p, m * (1 + n))
    assert model.predict_gains(x[0], g[0]).shape == (T - p, m * (1 + n))


def test_causal_mask_masks():
    assert torch.equal(causal_mask(3), torch.tensor([[0, -float("inf"), -float("inf")], [0, 0, -float("inf")],
                                                     [0, 0, 0]]))
    model = GainTransformer(4, 1, 12, 3, **TINY).eval()
    h = torch.randn(1, model.seq_len, 32)
    h2 = h.clone()
    j = 20
    h2[0, j] += 5.0
    with torch.no_grad():
        a, b = model.decode(h), model.decode(h2)
    assert torch.allclose(a[:, :j], b[:, :j], atol=1e-6)  # earlier positions unaffected
    assert not torch.allclose(a[:, j:], b[:, j:], atol=1e-3)


def test_targets_in_reverse_time():
    """The last target token is step 0: changing it changes only output row 0."""
    model = GainTransformer(4, 1, 12, 3, **TINY).eval()
    x, g = torch.randn(1, 13, 4), torch.randn(1, 3, 5)
    with torch.no_grad():
        a = model(x, g)
        model.target_tokens[-1] += 3.0
        b = model(x, g)
    assert torch.allclose(a[:, 1:], b[:, 1:], atol=1e-6)
    assert not torch.allclose(a[:, 0], b[:, 0], atol=1e-3)


def test_normalizer_round_trip_and_floor():
    model = GainTransformer(4, 1, 12, 3, **TINY)
    model.set_normalizer([1, 2, 3, 4], [0.5, 1, 0.0, 2], [0] * 5, [1, 1, 1, 1, 1e-12])
    assert float(model.x_std[2]) > 0 and float(model.g_std[4]) > 1e-6  # floored
    g = torch.randn(7, 5)
    assert torch.allclose(model.denormalize_gains(model.normalize_gains(g)), g, atol=1e-5)
    x = torch.randn(7, 4)
    assert torch.allclose(model.normalize_states(x) * model.x_std + model.x_mean, x, atol=1e-5)


def test_bad_config():
    with pytest.raises(ValueError):
        GainTransformer(4, 1, 10, 10)
