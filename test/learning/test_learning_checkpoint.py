import json

import pytest
import torch

from quattro_ros.network.checkpoint import CARD_NAME, WEIGHTS_NAME, CheckpointError, load_checkpoint, save_checkpoint
from quattro_ros.network.model import GainTransformer

from learning_helpers import TINY


def _saved(tmp_path, **kw):
    torch.manual_seed(1)
    model = GainTransformer(4, 1, 12, 3, **TINY).eval()
    model.set_normalizer([0] * 4, [0.5] * 4, [1] * 5, [2] * 5)
    out = save_checkpoint(model, tmp_path / "ck", system="cartpole", data={"samples": 10}, metrics={"val": 0.1},
                          command="quattro train ...", seed=3, training_time_s=1.5, **kw)
    return model, out


def test_round_trip_identical_outputs(tmp_path):
    model, out = _saved(tmp_path)
    card = json.loads((out / CARD_NAME).read_text())
    for key in ("architecture", "system", "horizon", "prompt_len", "n", "m", "token_dim", "normalizer", "data",
                "metrics", "command", "seed", "code_version", "training_time_s", "date"):
        assert key in card, key
    assert card["architecture"]["dim_feedforward"] == 64
    x, g = torch.randn(2, 13, 4), torch.randn(2, 3, 5)
    for path in (out, out / WEIGHTS_NAME):
        loaded, card2 = load_checkpoint(path, expect=dict(system="cartpole", horizon=12, prompt_len=3, n=4, m=1))
        assert not loaded.training
        with torch.no_grad():
            assert torch.equal(loaded.predict_gains(x, g), model.predict_gains(x, g))
        assert card2["seed"] == 3


def test_mismatch_names_every_difference(tmp_path):
    _, out = _saved(tmp_path)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(out, expect=dict(system="cartpole", horizon=50, prompt_len=1, n=4, m=1))
    msg = str(exc.value)
    assert msg == f"checkpoint {out} was trained for horizon 12, prompt 3; this controller runs horizon 50, prompt 1"
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(out, expect=dict(system="quadrotor", horizon=12, prompt_len=3, n=12, m=4))
    msg = str(exc.value)
    assert "system cartpole" in msg and "system quadrotor" in msg and "n=4" in msg and "n=12" in msg
    assert "m=1" in msg and "m=4" in msg and "horizon" not in msg


def test_missing(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope")
    _, out = _saved(tmp_path)
    (out / CARD_NAME).unlink()
    with pytest.raises(CheckpointError, match="no model card"):
        load_checkpoint(out)


@pytest.mark.parametrize("verify_hash", [True, False])
def test_truncated_or_corrupted(tmp_path, verify_hash):
    _, out = _saved(tmp_path)
    w = out / WEIGHTS_NAME
    data = w.read_bytes()
    w.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupted"):
        load_checkpoint(out, verify_hash=verify_hash)
    w.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(CheckpointError):
        load_checkpoint(out, verify_hash=verify_hash)


def test_card_does_not_match_tensors(tmp_path):
    _, out = _saved(tmp_path)
    card = json.loads((out / CARD_NAME).read_text())
    card["architecture"]["dim_feedforward"] = 128
    (out / CARD_NAME).write_text(json.dumps(card))
    with pytest.raises(CheckpointError, match="shape mismatch"):
        load_checkpoint(out)
    (out / CARD_NAME).write_text("{not json")
    with pytest.raises(CheckpointError, match="not valid JSON"):
        load_checkpoint(out)
