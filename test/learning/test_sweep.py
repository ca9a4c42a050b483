"""``quattro sweep``: a two-cell grid end to end on the local executor, and its refusals."""
import json

import numpy as np
import pytest

from learning_helpers import write_synthetic
from quattro_ros.cli import main
from quattro_ros.network.checkpoint import load_checkpoint
from quattro_ros.tools.sweep import grid_cells


def test_two_cells_train_with_the_same_budget_and_write_their_outputs(tmp_path, capsys):
    data = tmp_path / "data.npz"
    write_synthetic(data, n_starts=6, per_start=20, T=30)     # the cart-pole's horizon: control MSE runs the MPC
    out = tmp_path / "sweep"
    rc = main(["sweep", "--system", "cartpole", "--data", str(data), "--d-models", "32", "--nheads", "2,4",
               "--prompt-lens", "3", "--layers", "1", "--ff", "32", "--steps", "4", "--batch-size", "16",
               "--max-samples", "120", "--solves", "3", "--latency-calls", "10", "--backends", "torch",
               "--out-dir", str(out)])
    assert rc == 0, capsys.readouterr().err
    report = json.loads((out / "sweep.json").read_text())
    cells = report["cells"]
    assert [(c["d_model"], c["nhead"], c["prompt_len"]) for c in cells] == [(32, 2, 3), (32, 4, 3)]
    assert report["executor"] == {"executor": "local", "workers": 1}
    for c in cells:
        assert c["steps"] == 4 and c["stop_reason"] == "max steps (4)"
        assert np.isfinite(c["val_mse_normalized"]) and np.isfinite(c["u_mse_median"]) and c["u_mse_median"] >= 0
        assert c["latency"]["torch"]["median_ms"] > 0 and c["latency"]["torch"]["calls"] == 10
        model, card = load_checkpoint(out / "cells" / c["name"])
        assert model.nhead == c["nhead"] and card["prompt_len"] == 3
        assert card["training"]["max_steps"] == 4 and "epoch" in (out / "cells" / c["name"] / "train.log").read_text()
    md = (out / "sweep.md").read_text()
    assert md.count("\n| 32 | ") == 2 and "control MSE" in md
    assert (out / "sweep.png").stat().st_size > 10_000


def test_grids_and_their_refusals(tmp_path, capsys):
    ablation = grid_cells("cartpole", "ablation")
    assert len(ablation) == 16 and {c["prompt_len"] for c in ablation} == {5}
    assert {(c["d_model"], c["nhead"]) for c in ablation} == {(d, h) for d in (32, 64, 128, 256) for h in (1, 2, 4, 8)}
    assert [c["prompt_len"] for c in grid_cells("quadrotor", "prompt")] == [1, 5, 10, 20, 30, 40]
    data = tmp_path / "data.npz"
    write_synthetic(data, T=30)
    base = ["sweep", "--system", "cartpole", "--data", str(data), "--out-dir", str(tmp_path / "o")]
    assert main(base + ["--d-models", "32,48", "--nheads", "3"]) == 2
    assert "d_model must be divisible by nhead; not: 32 by 3" in capsys.readouterr().err
    assert main(base + ["--prompt-lens", "30"]) == 2
    assert "below the horizon (30)" in capsys.readouterr().err
    assert main(base + ["--nheads", "two"]) == 2
    assert "comma-separated integers" in capsys.readouterr().err
    assert main(["sweep", "--system", "cartpole", "--data", str(tmp_path / "none.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(base + ["--executor", "ray", "--address", "ray://"]) == 2
    assert "expected auto, host:port" in capsys.readouterr().err
    short = tmp_path / "short.npz"
    write_synthetic(short, T=12)
    assert main(["sweep", "--system", "cartpole", "--data", str(short), "--out-dir", str(tmp_path / "o")]) == 2
    assert "holds cartpole data of horizon 12; the sweep needs cartpole data of horizon 30" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
