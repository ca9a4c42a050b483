import json

from quattro_ros import cli


def test_tiny_training_run_lowers_loss(synthetic, tmp_path):
    path, _ = synthetic(n_starts=8, per_start=24)
    out = tmp_path / "run"
    rc = cli.main(["train", "--system", "cartpole", "--data", str(path), "--out", str(out), "--prompt-len", "3",
                   "--d-model", "32", "--nhead", "4", "--ff", "64", "--layers", "1", "--dropout", "0",
                   "--epochs", "12", "--batch-size", "32", "--lr", "3e-3", "--warmup-steps", "5", "--patience", "50",
                   "--val-fraction", "0.25", "--threads", "1", "--seed", "0", "--no-progress"])
    assert rc == 0
    card = json.loads((out / "model_card.json").read_text())
    hist = card["training"]["history"]
    assert hist[-1]["train_loss"] < 0.5 * hist[0]["train_loss"]
    assert min(h["val_loss"] for h in hist) < hist[0]["val_loss"]
    assert card["metrics"]["val_mse_normalized"] > 0 and card["metrics"]["val_mse_raw"] > 0
    assert card["data"]["system"] == "cartpole" and card["seed"] == 0 and card["command"].startswith("quattro train --system cartpole --data")
    assert card["architecture"]["num_layers"] == 1 and card["training_time_s"] > 0
    assert (out / "loss_curve.png").stat().st_size > 1000
    assert (out / "model.safetensors").is_file()


def _tiny(path, out, *extra, d_model="32"):
    return cli.main(["train", "--system", "cartpole", "--data", str(path), "--out", str(out), "--prompt-len", "3",
                     "--d-model", d_model, "--nhead", "4", "--ff", "64", "--layers", "1", "--dropout", "0",
                     "--batch-size", "32", "--warmup-steps", "5", "--val-fraction", "0.25", "--threads", "1",
                     "--seed", "0", "--no-progress", *extra])


def test_init_continues_from_a_checkpoint_and_refuses_another_architecture(synthetic, tmp_path):
    import pytest
    import torch

    from quattro_ros.network.checkpoint import load_checkpoint

    path, _ = synthetic(n_starts=8, per_start=24)
    assert _tiny(path, tmp_path / "a", "--epochs", "6", "--lr", "3e-3") == 0
    first = json.loads((tmp_path / "a" / "model_card.json").read_text())
    # Zero learning rate: the continued model is the checkpoint, normalizer included.
    assert _tiny(path, tmp_path / "b", "--epochs", "1", "--lr", "0", "--init", str(tmp_path / "a")) == 0
    a, _ = load_checkpoint(tmp_path / "a")
    b, card = load_checkpoint(tmp_path / "b")
    for (name, ta), tb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(ta, tb), name
    assert card["training"]["init"]["path"] == str(tmp_path / "a")
    assert card["training"]["init"]["weights_sha256"] == first["weights_sha256"]
    assert abs(card["metrics"]["val_mse_normalized"] - first["metrics"]["val_mse_normalized"]) < 1e-6
    with pytest.raises(SystemExit, match="d_model 32 \\(options say 64\\)"):
        _tiny(path, tmp_path / "c", "--epochs", "1", "--init", str(tmp_path / "a"), d_model="64")


def test_training_on_two_files_records_both(synthetic, tmp_path):
    base, _ = synthetic(name="base.npz", n_starts=6, per_start=12)
    dagger, _ = synthetic(name="dagger.npz", n_starts=4, per_start=12, seed=1)
    out = tmp_path / "both"
    assert cli.main(["train", "--system", "cartpole", "--data", str(base), str(dagger), "--out", str(out),
                     "--prompt-len", "3", "--d-model", "32", "--nhead", "4", "--ff", "64", "--layers", "1",
                     "--epochs", "1", "--batch-size", "32", "--threads", "1", "--no-progress"]) == 0
    card = json.loads((out / "model_card.json").read_text())
    assert [f["path"] for f in card["data"]["files"]] == [str(base), str(dagger)]
    assert card["data"]["samples"] == 120 and f"--data {base} {dagger} --out" in card["command"]
    assert card["training"]["n_train"] + card["training"]["n_val"] == 120
