"""``quattro collect``: the file contract the trainer reads, and reproducibility from the seed."""
import json
import subprocess
import sys

import numpy as np

from quattro_ros.tools.collect import cartpole_grid_starts, make_starts, quadrotor_lhs_starts
from quattro_ros.learning.dataset import load_dataset


def collect(out, *args):
    cmd = [sys.executable, "-m", "quattro_ros.cli", "collect", "--out", str(out), "--workers", "1", *args]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def test_collect_writes_the_contract_and_is_reproducible(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    args = ["--system", "cartpole", "--starts", "2", "--duration", "0.3", "--seed", "4"]
    collect(a, *args)
    collect(b, *args)
    da, db = np.load(a), np.load(b)
    N = da["X"].shape[0]
    assert N > 0
    assert da["X"].shape == (N, 31, 4) and da["ref"].shape == (N, 31, 4)
    assert da["k"].shape == (N, 30, 1) and da["K"].shape == (N, 30, 1, 4) and da["U"].shape == (N, 30, 1)
    assert da["X"].dtype == np.float32 and da["start_id"].dtype == np.int32
    assert set(np.unique(da["start_id"])) == {0, 1}
    # Every MPC step logs at least its first iteration.
    assert np.all(np.diff(da["mpc_step"][da["start_id"] == 0]) >= 0)
    assert (da["iteration"] == 0).sum() == 2 * 30
    for key in da.files:
        np.testing.assert_array_equal(da[key], db[key])
    side = json.loads((tmp_path / "a.npz.json").read_text())
    for key in ("system", "horizon", "dt", "n", "m", "samples", "starts", "seed", "ranges", "code_version"):
        assert key in side
    assert side["samples"] == N and side["system"] == "cartpole" and side["seed"] == 4
    ds = load_dataset(a, prompt_len=5, system="cartpole")
    assert ds.prompt.shape == (N, 5, 5) and ds.target.shape == (N, 25, 5)
    # The gains logged are those of the logged trajectory: the state error feeds the model.
    np.testing.assert_allclose(ds.x_err, da["X"] - da["ref"], atol=1e-6)


def test_start_sets():
    grid = cartpole_grid_starts()
    subset = make_starts("cartpole", 10, seed=1)
    assert subset.shape == (10, 4) and all(any(np.allclose(s, g) for g in grid) for s in subset)
    lhs = quadrotor_lhs_starts(50, seed=0)
    assert lhs.shape == (50, 12)
    assert lhs[:, 0].min() >= -0.3 and lhs[:, 0].max() <= 0.3
    assert lhs[:, 2].min() >= 0.2 and lhs[:, 2].max() <= 0.5
    assert np.abs(lhs[:, 8]).max() <= 0.5 and np.all(lhs[:, 3:6] == 0)
    # Latin hypercube: each of the 50 strata of every range holds exactly one start.
    strata = np.floor((lhs[:, 0] + 0.3) / 0.6 * 50).astype(int)
    assert len(set(strata)) == 50
    assert not np.allclose(quadrotor_lhs_starts(50, seed=1), lhs)
