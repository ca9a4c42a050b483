"""``quattro collect``: iLQR inside closed-loop MPC in MuJoCo, logging every iteration.

For each start, MPC with exact iLQR runs against the MuJoCo plant; every full
backward pass of every kept MPC step logs the nominal trajectory and the gains
it produced, ``(X, k, K, U)``, with the reference along the horizon. Starts:
the paper's grid for the cart-pole, a Latin hypercube for the quadrotor. Runs
in parallel over starts, one job each, on a local process pool or on Ray
(``--executor``, ``--workers``, ``--address``: ``tools.executors``), and gives
the same file on either, reproducible from ``--seed``.
Writes a compressed ``.npz`` and a JSON sidecar (the contract in ``learning.dataset``).
"""
from __future__ import annotations

import json
import multiprocessing as mp
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from quattro_ros import __version__
from quattro_ros.systems import SYSTEMS, InputError, get_system
from quattro_ros.tools.executors import ExecutorError, make_executor
from quattro_ros.tools.executors import add_arguments as add_executor_arguments

# The paper's ranges (docs/reference.md, "Data sets").
CARTPOLE_GRID = {"x": (-0.5, 0.5), "theta": (-0.5, 0.5), "step": 0.05}
QUAD_RANGES = {"px": (-0.3, 0.3), "py": (-0.3, 0.3), "pz": (0.2, 0.5), "roll": (-0.2, 0.2),
               "pitch": (-0.2, 0.2), "yaw": (-0.5, 0.5)}
QUAD_INDEX = {"px": 0, "py": 1, "pz": 2, "roll": 6, "pitch": 7, "yaw": 8}


def cartpole_grid_starts() -> np.ndarray:
    """The 21 x 21 grid over x, theta in [-0.5, 0.5] (step 0.05), zero velocities -> [441, 4]."""
    lo, hi = CARTPOLE_GRID["x"]
    values = np.round(np.arange(lo, hi + 1e-9, CARTPOLE_GRID["step"]), 10)
    xs, ths = np.meshgrid(values, values, indexing="ij")
    starts = np.zeros((xs.size, 4))
    starts[:, 0], starts[:, 2] = xs.ravel(), ths.ravel()
    return starts


def quadrotor_lhs_starts(count: int, seed: int) -> np.ndarray:
    """Latin-hypercube starts in the paper's ranges, zero velocities and rates -> [count, 12]."""
    from scipy.stats import qmc
    sample = qmc.LatinHypercube(d=len(QUAD_RANGES), seed=seed).random(count)
    lo = np.array([r[0] for r in QUAD_RANGES.values()])
    hi = np.array([r[1] for r in QUAD_RANGES.values()])
    scaled = qmc.scale(sample, lo, hi)
    starts = np.zeros((count, 12))
    for j, name in enumerate(QUAD_RANGES):
        starts[:, QUAD_INDEX[name]] = scaled[:, j]
    return starts


def make_starts(system_name: str, count: int | None, seed: int) -> np.ndarray:
    if system_name == "cartpole":
        grid = cartpole_grid_starts()
        if count is None or count >= len(grid):
            return grid
        idx = np.sort(np.random.default_rng(seed).choice(len(grid), count, replace=False))
        return grid[idx]
    return quadrotor_lhs_starts(2000 if count is None else count, seed)


def _collect_one(job):
    """Worker: one closed-loop episode; returns its samples as a dict of arrays."""
    from sim_bridge.closed_loop import run_closed_loop
    from quattro_ros.control.policies import MPCPolicy
    from quattro_ros.assembly.factory import make_mpc

    system_name, start_id, x0, duration, every, settings = job
    system = get_system(system_name)
    mpc, _ = make_mpc(system, "ilqr", **settings)
    rows = {"X": [], "ref": [], "k": [], "K": [], "U": [], "mpc_step": [], "iteration": []}
    state = {"step": -1, "iteration": 0, "Xref": None}

    class Logging(MPCPolicy):
        def control(self, x, t):
            state["step"] += 1
            state["iteration"] = 0
            keep = state["step"] % every == 0
            T = mpc.settings.horizon
            Xref = mpc.reference.sample(t, system.dt, T + 1)

            def log(X, U, k, K):
                rows["X"].append(X.astype(np.float32))
                rows["ref"].append(Xref.astype(np.float32))
                rows["k"].append(k.astype(np.float32))
                rows["K"].append(K.astype(np.float32))
                rows["U"].append(U.astype(np.float32))
                rows["mpc_step"].append(state["step"])
                rows["iteration"].append(state["iteration"])
                state["iteration"] += 1

            report = mpc.solve(x, t, on_backward=log if keep else None)
            return report.u, {}

    run = run_closed_loop(system, Logging(mpc), x0, duration)
    out = {k: np.stack(v) if v else None for k, v in rows.items() if k not in ("mpc_step", "iteration")}
    out["mpc_step"] = np.asarray(rows["mpc_step"], dtype=np.int32)
    out["iteration"] = np.asarray(rows["iteration"], dtype=np.int32)
    out["start_id"] = np.full(len(rows["mpc_step"]), start_id, dtype=np.int32)
    out["final_error"] = float(np.linalg.norm(run.x_final - system.x_goal))
    return out


def code_version() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return f"{__version__}+{rev}" if rev else __version__


def configure(p):
    p.add_argument("--system", choices=SYSTEMS, required=True)
    p.add_argument("--out", required=True, help="output .npz (a .npz.json sidecar is written beside it)")
    p.add_argument("--starts", type=int, default=None,
                   help="number of starts (cart-pole: a seeded subset of the 441-point grid; quadrotor: LHS, "
                        "default 2000)")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds per episode (default: the system's scenario_s, the paper's 15 / 10)")
    p.add_argument("--every", type=int, default=1, help="log every N-th MPC step (subsampling)")
    p.add_argument("--seed", type=int, default=0)
    add_executor_arguments(p, default_workers=max(1, (mp.cpu_count() or 1)))
    p.add_argument("--max-iterations", type=int, default=10)


def collect_jobs(system_name: str, starts: np.ndarray, duration: float, every: int, max_iterations: int) -> list:
    """One job per start. An episode has no randomness of its own: the seed acts through the starts."""
    settings = {"max_iterations": max_iterations}
    return [(system_name, i, starts[i], duration, every, settings) for i in range(len(starts))]


def run_jobs(jobs: list, executor, desc: str = "collect") -> dict:
    """The jobs' samples concatenated in job order (InputError if no episode logged any)."""
    from tqdm import tqdm
    parts = list(tqdm(executor.imap(_collect_one, jobs), total=len(jobs), desc=desc, file=sys.stderr,
                      mininterval=2.0))
    parts = [p for p in parts if p["X"] is not None]
    if not parts:
        raise InputError("no samples were logged")
    finals = np.array([p["final_error"] for p in parts])
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in
              ("X", "ref", "k", "K", "U", "start_id", "mpc_step", "iteration")}
    return {"arrays": arrays, "final_error": finals}


def run(args) -> int:
    try:
        return _run(args)
    except (InputError, ExecutorError) as exc:
        print(f"quattro collect: {exc}", file=sys.stderr)
        return 2


def _run(args) -> int:
    system = get_system(args.system)
    duration = args.duration or system.scenario_s
    if args.every < 1 or duration <= 0:
        raise InputError("--every must be >= 1 and --duration > 0")
    starts = make_starts(system.name, args.starts, args.seed)
    jobs = collect_jobs(system.name, starts, duration, args.every, args.max_iterations)
    t0 = time.time()
    with make_executor(args.executor, args.workers, args.address) as executor:
        where = executor.describe()
        result = run_jobs(jobs, executor, desc=f"collect {system.name}")
    arrays, finals = result["arrays"], result["final_error"]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    sidecar = {
        "system": system.name, "horizon": system.default_horizon, "dt": system.dt, "n": system.n, "m": system.m,
        "samples": int(arrays["X"].shape[0]), "starts": int(len(starts)), "duration_s": duration,
        "every": args.every, "seed": args.seed, "max_iterations": args.max_iterations,
        "start_distribution": "grid" if system.name == "cartpole" else "latin_hypercube",
        "ranges": CARTPOLE_GRID if system.name == "cartpole" else QUAD_RANGES,
        "final_error": {"median": float(np.median(finals)), "max": float(finals.max())},
        "code_version": code_version(), "wall_s": round(time.time() - t0, 1), "executor": where,
        "command": "quattro collect " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["collect"] else " ".join(sys.argv),
    }
    Path(str(out) + ".json").write_text(json.dumps(sidecar, indent=2))
    print(json.dumps({k: sidecar[k] for k in ("system", "samples", "starts", "wall_s", "final_error")}))
    return 0
