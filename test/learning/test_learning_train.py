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
