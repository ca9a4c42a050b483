"""A tiny cart-pole gain transformer, trained in seconds via quattro_ros.learning.

The data are generated here: exact iLQR in receding-horizon MPC on the analytic
model from six starts, every backward pass logged, as the collector does in
MuJoCo. A few epochs give predictions good enough for iLQR-TF to accept many
of them; the exact solver stays the safety net either way.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HORIZON, PROMPT = 30, 5


def write_cartpole_data(path: Path, starts=((0.3, 0.4), (-0.3, -0.4), (0.2, -0.3), (-0.1, 0.5), (0.0, 0.2),
                                            (0.4, -0.1)), seconds: float = 0.8) -> None:
    """Exact iLQR-in-MPC on the analytic cart-pole model, logging every backward pass (the collector's
    data, without MuJoCo and in a fraction of the time)."""
    from quattro_ros.systems import get_system
    from quattro_ros.assembly.factory import make_mpc

    s = get_system("cartpole")
    for attempt in range(3):
        try:
            mpc, _ = make_mpc(s, "ilqr")
            mpc.warmup()
            break
        except ReferenceError:
            # numba's on-disk cache of the integrators (functions taking dispatchers) can be caught
            # mid-write by another process; compiling again succeeds.
            if attempt == 2:
                raise
    rows = {k: [] for k in ("X", "ref", "k", "K", "U", "start_id", "mpc_step", "iteration")}
    for sid, (x_pos, theta) in enumerate(starts):
        mpc.reset()
        x = np.array([x_pos, 0.0, theta, 0.0])
        for step in range(int(seconds / s.dt)):
            count = [0]

            def log(X, U, k, K, sid=sid, step=step, count=count):
                for key, v in (("X", X), ("ref", np.zeros_like(X)), ("k", k), ("K", K), ("U", U)):
                    rows[key].append(np.array(v, dtype=np.float32))
                rows["start_id"].append(sid)
                rows["mpc_step"].append(step)
                rows["iteration"].append(count[0])
                count[0] += 1

            u = mpc.solve(x, step * s.dt, on_backward=log).u
            x = mpc.model.step(x, u)
    arrays = {k: np.array(v) for k, v in rows.items()}
    for k in ("start_id", "mpc_step", "iteration"):
        arrays[k] = arrays[k].astype(np.int32)
    np.savez_compressed(path, **arrays)
    side = dict(system="cartpole", horizon=HORIZON, dt=s.dt, n=4, m=1,
                counts=dict(samples=len(arrays["X"]), starts=len(starts)), seed=0, ranges={"x": [-0.5, 0.5]},
                code_version="test/graph fixture (analytic model)")
    Path(str(path) + ".json").write_text(json.dumps(side))


def train_tiny_cartpole(out_dir: Path) -> Path:
    from quattro_ros.cli import train as train_cli
    from quattro_ros.learning.train import TrainConfig, train

    out_dir.mkdir(parents=True, exist_ok=True)
    data = out_dir / "synthetic.npz"
    write_cartpole_data(data)
    parser = argparse.ArgumentParser()
    train_cli.configure(parser)
    args = parser.parse_args(["--system", "cartpole", "--data", str(data), "--out", str(out_dir / "model"),
                              "--prompt-len", str(PROMPT), "--d-model", "32", "--nhead", "4", "--ff", "64",
                              "--layers", "2", "--dropout", "0", "--epochs", "60", "--batch-size", "64",
                              "--lr", "3e-3", "--warmup-steps", "5", "--threads", "1", "--no-progress",
                              "--val-fraction", "0.2"])
    train(TrainConfig(**vars(args)), log=lambda *a, **k: None)
    return out_dir / "model"


if __name__ == "__main__":
    import sys
    import time
    t = time.time()
    print(train_tiny_cartpole(Path(sys.argv[1])), time.time() - t)
