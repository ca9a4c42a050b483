"""The float kernel, through the cosim transport, against PyTorch's decode()."""
import numpy as np
import torch

from fpga_helpers import float_backend, needs_compiler, recorded_inputs

pytestmark = needs_compiler


def test_float_kernel_matches_torch_decode(system_model):
    backend = float_backend(system_model)
    h = recorded_inputs(system_model)
    with torch.no_grad():
        want = system_model.decode(torch.from_numpy(h)).numpy()
    got = backend.decode(h)
    err = np.abs(got - want)
    assert got.shape == want.shape == (100, system_model.seq_len, system_model.d_model)
    assert err.max() <= 1e-4, f"max abs error {err.max():.3g} over {len(h)} recorded inputs"


def test_predict_matches_torch_predict_gains(system_model):
    backend = float_backend(system_model)
    rng = np.random.default_rng(5)
    x_err = rng.normal(0, 0.1, (system_model.horizon + 1, system_model.n))
    prompt = rng.normal(0, 1.0, (system_model.prompt_len, system_model.token_dim))
    with torch.no_grad():
        want = system_model.predict_gains(torch.tensor(x_err, dtype=torch.float32),
                                          torch.tensor(prompt, dtype=torch.float32)).numpy()
    got = backend.predict(x_err, prompt)
    assert got.shape == (system_model.horizon - system_model.prompt_len, system_model.token_dim)
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, want, atol=1e-4 * (1 + np.abs(want).max()))
    info = backend.info()
    assert info["backend"] == "fpga" and info["transport"]["transport"] == "cosim"
    assert info["transport"]["simulation"] is True


def test_two_libraries_in_one_process(tiny_model, system_model):
    """Two kernel shapes loaded side by side do not interpose each other's symbols."""
    from quattro_ros.inference.fpga.backend import FpgaBackend

    small = FpgaBackend(model=tiny_model)
    big = float_backend(system_model)
    hs = recorded_inputs(tiny_model, 3)
    hb = recorded_inputs(system_model, 2)
    with torch.no_grad():
        ws = tiny_model.decode(torch.from_numpy(hs)).numpy()
        wb = system_model.decode(torch.from_numpy(hb)).numpy()
    assert np.abs(small.decode(hs) - ws).max() <= 1e-4
    assert np.abs(big.decode(hb) - wb).max() <= 1e-4
    small.close()


def test_same_library_two_models_reloads_weights(tiny_model):
    """One library, two checkpoints of the same shape: each call uses its own weights."""
    import copy

    from quattro_ros.inference.fpga.backend import FpgaBackend

    other = copy.deepcopy(tiny_model)
    with torch.no_grad():
        for p in other.layers.parameters():
            p.mul_(0.5)
    a, b = FpgaBackend(model=tiny_model), FpgaBackend(model=other)
    assert a.transport.library == b.transport.library
    h = recorded_inputs(tiny_model, 2)
    with torch.no_grad():
        wa = tiny_model.decode(torch.from_numpy(h)).numpy()
        wb = other.decode(torch.from_numpy(h)).numpy()
    assert np.abs(b.decode(h) - wb).max() <= 1e-4
    assert np.abs(a.decode(h) - wa).max() <= 1e-4
    a.close(), b.close()


def test_registry_creates_fpga_backend_from_checkpoint(tmp_path, tiny_model):
    from quattro_ros.inference.registry import create_backend
    from quattro_ros.network.checkpoint import save_checkpoint

    ckpt = save_checkpoint(tiny_model, tmp_path / "ckpt", system="tiny")
    backend = create_backend("fpga", ckpt, expect={"horizon": 5, "prompt_len": 2}, fpga_transport="cosim")
    out = backend.predict(np.zeros((6, 2)), np.zeros((2, 3)))
    assert out.shape == (3, 3) and np.isfinite(out).all()
    assert backend.name == "fpga"
    backend.close()
