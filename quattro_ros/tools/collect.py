"""``quattro collect``: iLQR inside closed-loop MPC in MuJoCo, logging every iteration.

For each start, MPC drives the MuJoCo plant and every iteration of every kept
MPC step logs the nominal trajectory and exact iLQR's gains there, ``(X, k,
K, U)``, with the reference along the horizon. The driver (``--driver``) is
exact iLQR, whose own full backward passes are the labels, or iLQR-TF with a
trained model (``--model``): then every iteration, predicted or exact, is
labelled by an exact full backward pass at the nominal trajectory it starts
from, computed beside the controller (``ilqr.exact_gains``) without changing
what it does. Training on those labels (dataset aggregation) covers the states
and warm starts iLQR-TF itself visits, which exact iLQR's data misses. The driver
runs the solver's default settings, not a task file's ``mpc:``: with recycling, exact
iLQR's own full backward passes, the labels, would be few.
Starts: the paper's grid for the cart-pole, a Latin hypercube for the
quadrotor (widened with ``--range-scale``, pushed with ``--velocity-range`` /
``--rate-range``), and for a task robot (``--system PATH``) a Latin hypercube about
its task file's ``start`` in the chart state (``--position-range``, ``--velocity-range``).
Runs in parallel over starts, one job each, on a local process pool or on Ray
(``--executor``, ``--workers``, ``--address``: ``tools.executors``), and gives the
same file on either, reproducible from ``--seed``.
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
from quattro_ros.systems import SYSTEMS, InputError
from quattro_ros.tools.executors import ExecutorError, make_executor
from quattro_ros.tools.executors import add_arguments as add_executor_arguments

# The paper's ranges (docs/reference.md, "Data sets").
CARTPOLE_GRID = {"x": (-0.5, 0.5), "theta": (-0.5, 0.5), "step": 0.05}
QUAD_RANGES = {"px": (-0.3, 0.3), "py": (-0.3, 0.3), "pz": (0.2, 0.5), "roll": (-0.2, 0.2),
               "pitch": (-0.2, 0.2), "yaw": (-0.5, 0.5)}
QUAD_INDEX = {"px": 0, "py": 1, "pz": 2, "vx": 3, "vy": 4, "vz": 5, "roll": 6, "pitch": 7, "yaw": 8,
              "wx": 9, "wy": 10, "wz": 11}
DRIVERS = ("ilqr", "ilqr_tf")
# A task robot's starts: start +- this in every position coordinate of the chart (m or rad, per joint).
TASK_POSITION_RANGE = 0.1
TASK_STARTS = 100


def cartpole_grid_starts() -> np.ndarray:
    """The 21 x 21 grid over x, theta in [-0.5, 0.5] (step 0.05), zero velocities -> [441, 4]."""
    lo, hi = CARTPOLE_GRID["x"]
    values = np.round(np.arange(lo, hi + 1e-9, CARTPOLE_GRID["step"]), 10)
    xs, ths = np.meshgrid(values, values, indexing="ij")
    starts = np.zeros((xs.size, 4))
    starts[:, 0], starts[:, 2] = xs.ravel(), ths.ravel()
    return starts


def quadrotor_ranges(scale: float = 1.0, velocity: float = 0.0, rate: float = 0.0) -> dict:
    """The start ranges: the paper's, each widened ``scale`` times about its centre, and when
    ``velocity`` / ``rate`` > 0 linear velocities in [-velocity, velocity] m/s and body rates in
    [-rate, rate] rad/s (a push away from hover; the paper's starts are at rest)."""
    if not scale > 0 or velocity < 0 or rate < 0:
        raise InputError(f"--range-scale must be > 0 and --velocity-range, --rate-range >= 0, got "
                         f"{scale}, {velocity}, {rate}")
    # Written so that scale 1 gives the paper's bounds exactly (the base set stays reproducible).
    ranges = {name: (lo - (scale - 1) * (hi - lo) / 2, hi + (scale - 1) * (hi - lo) / 2)
              for name, (lo, hi) in QUAD_RANGES.items()}
    for names, half in ((("vx", "vy", "vz"), velocity), (("wx", "wy", "wz"), rate)):
        if half > 0:
            ranges.update({name: (-half, half) for name in names})
    return ranges


def quadrotor_lhs_starts(count: int, seed: int, ranges: dict | None = None) -> np.ndarray:
    """Latin-hypercube starts in ``ranges`` (default the paper's), the other states zero -> [count, 12]."""
    from scipy.stats import qmc
    ranges = ranges or QUAD_RANGES
    sample = qmc.LatinHypercube(d=len(ranges), seed=seed).random(count)
    lo = np.array([r[0] for r in ranges.values()])
    hi = np.array([r[1] for r in ranges.values()])
    scaled = qmc.scale(sample, lo, hi)
    starts = np.zeros((count, 12))
    for j, name in enumerate(ranges):
        starts[:, QUAD_INDEX[name]] = scaled[:, j]
    return starts


def task_ranges(position: float | None = None, velocity: float = 0.0) -> dict:
    """A task robot's start ranges: half-widths about its ``start`` of the chart's positions ``dq``
    (default ``TASK_POSITION_RANGE``) and of its velocities (default at rest)."""
    position = TASK_POSITION_RANGE if position is None else position
    if position < 0 or velocity < 0 or not position + velocity > 0:
        raise InputError(f"--position-range and --velocity-range must be >= 0, not both 0, got {position}, {velocity}")
    return {"position": position, "velocity": velocity}


def task_starts(system, count: int, seed: int, ranges: dict) -> np.ndarray:
    """Latin-hypercube starts about a task robot's ``start`` (chart state ``[dq, qvel]``): each
    position in start +- ``ranges["position"]``, each velocity in start +- ``ranges["velocity"]``."""
    from scipy.stats import qmc
    nv = system.n // 2
    half = np.repeat([ranges["position"], ranges["velocity"]], nv)
    free = half > 0
    starts = np.tile(np.asarray(system.start, float), (count, 1))
    sample = qmc.LatinHypercube(d=int(free.sum()), seed=seed).random(count)
    starts[:, free] += (2 * sample - 1) * half[free]
    return starts


def make_starts(system, count: int | None, seed: int, ranges: dict | None = None) -> np.ndarray:
    """``count`` starts (None: the system's default set) for ``system``: a built-in system's name
    or a ``System``."""
    from quattro_ros.assembly.factory import is_task
    if is_task(system):
        return task_starts(system, TASK_STARTS if count is None else count, seed, ranges or task_ranges())
    name = system if isinstance(system, str) else system.name
    if name == "cartpole":
        grid = cartpole_grid_starts()
        if count is None or count >= len(grid):
            return grid
        idx = np.sort(np.random.default_rng(seed).choice(len(grid), count, replace=False))
        return grid[idx]
    return quadrotor_lhs_starts(2000 if count is None else count, seed, ranges)


def start_ranges(system, args) -> dict:
    """The ranges of ``system``'s starts from the flags; a flag for another system's starts is an error."""
    from quattro_ros.assembly.factory import is_task
    given = {"--range-scale": args.range_scale != 1.0, "--velocity-range": args.velocity_range != 0.0,
             "--rate-range": args.rate_range != 0.0, "--position-range": args.position_range is not None}
    if is_task(system):
        allowed = ("--position-range", "--velocity-range")
    else:
        allowed = ("--range-scale", "--velocity-range", "--rate-range") if system.name == "quadrotor" else ()
    bad = [flag for flag, on in given.items() if on and flag not in allowed]
    if bad:
        raise InputError(f"{', '.join(bad)}: not for {system.name}'s starts (--range-scale, --velocity-range, "
                         "--rate-range are for the quadrotor; --position-range, --velocity-range for a task robot)")
    if is_task(system):
        return task_ranges(args.position_range, args.velocity_range)
    if system.name == "cartpole":
        return CARTPOLE_GRID
    return quadrotor_ranges(args.range_scale, args.velocity_range, args.rate_range)


class LoggingPolicy:
    """The MPC as a closed-loop policy that logs the samples of every ``every``-th step into ``rows``.

    ``driver`` ``ilqr``: the solver's own full backward passes (``on_backward``). ``ilqr_tf``: at
    every iteration's nominal trajectory an exact full backward pass beside the solver
    (``on_iteration`` + ``ilqr.exact_gains``), which leaves the solve as it would be unlogged.
    """

    name = "mpc"

    def __init__(self, mpc, driver: str, every: int):
        self.mpc, self.driver, self.every = mpc, driver, every
        self.rows = {"X": [], "ref": [], "k": [], "K": [], "U": [], "mpc_step": [], "iteration": []}
        self.step = -1
        self.reports = []

    def _log(self, X, U, k, K):
        rows = self.rows
        for key, value in (("X", X), ("ref", self._Xref), ("k", k), ("K", K), ("U", U)):
            rows[key].append(value.astype(np.float32))
        rows["mpc_step"].append(self.step)
        rows["iteration"].append(self._iteration)
        self._iteration += 1

    def _label(self, problem, X, U, mu):
        from quattro_ros.control.ilqr import exact_gains
        gains = exact_gains(problem, X, U, mu, self.mpc.settings)
        if gains is not None:
            self._log(X, U, *gains)
        else:
            self._iteration += 1   # no label there; the next one keeps its iteration number

    def control(self, x, t):
        self.step += 1
        self._iteration = 0
        hooks = {}
        if self.step % self.every == 0:
            mpc = self.mpc
            self._Xref = mpc.reference.sample(t, mpc.system.dt, mpc.settings.horizon + 1)
            hooks = {"on_backward": self._log} if self.driver == "ilqr" else {"on_iteration": self._label}
        report = self.mpc.solve(x, t, **hooks)
        self.reports.append(report)
        return report.u, {}


def _collect_one(job):
    """Worker: one closed-loop episode; returns its samples as a dict of arrays."""
    from sim_bridge.closed_loop import run_closed_loop
    from quattro_ros.assembly.factory import resolve_system

    system_spec, start_id, x0, duration, every, options = job
    system = resolve_system(system_spec)
    mpc = make_driver(system, options)
    policy = LoggingPolicy(mpc, options["driver"], every)
    run = run_closed_loop(system, policy, x0, duration,
                          reference=None if options["reference"] == "hover" else mpc.reference)
    rows = policy.rows
    out = {k: np.stack(v) if v else None for k, v in rows.items() if k not in ("mpc_step", "iteration")}
    out["mpc_step"] = np.asarray(rows["mpc_step"], dtype=np.int32)
    out["iteration"] = np.asarray(rows["iteration"], dtype=np.int32)
    out["start_id"] = np.full(len(rows["mpc_step"]), start_id, dtype=np.int32)
    out["final_error"] = float(np.linalg.norm(run.x_final - run.Xref[-1]))
    out["fallbacks"] = sum(r.fallbacks for r in policy.reports)
    out["iterations"] = sum(r.iterations for r in policy.reports)
    return out


def make_driver(system, options: dict):
    """The MPC that drives the plant (``assembly.factory.make_mpc``, as the nodes build it); an
    ``ilqr_tf`` driver whose model does not load is an error here, not exact iLQR in disguise."""
    from quattro_ros.assembly.factory import make_mpc, make_reference
    settings = dict(options["settings"])
    mpc, notes = make_mpc(system, options["driver"], options["derivatives"], model_path=options["model"],
                          reference=make_reference(system, options["reference"]), **settings)
    if notes:
        raise InputError(notes[0])
    return mpc


def code_version() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return f"{__version__}+{rev}" if rev else __version__


def configure(p):
    from quattro_ros.assembly.factory import DERIVATIVES, REFERENCES
    p.add_argument("--system", required=True, metavar="SYSTEM",
                   help=f"{' or '.join(SYSTEMS)}, or the path of a task file (a robot from its MJCF or URDF)")
    p.add_argument("--out", required=True, help="output .npz (a .npz.json sidecar is written beside it)")
    p.add_argument("--starts", type=int, default=None,
                   help="number of starts (cart-pole: a seeded subset of the 441-point grid; quadrotor: LHS, "
                        f"default 2000; a task robot: LHS about its start, default {TASK_STARTS})")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds per episode (default: the system's scenario_s, the paper's 15 / 10)")
    p.add_argument("--every", type=int, default=1, help="log every N-th MPC step (subsampling)")
    p.add_argument("--seed", type=int, default=0)
    add_executor_arguments(p, default_workers=max(1, (mp.cpu_count() or 1)))
    p.add_argument("--params-file", action="append", default=[], metavar="FILE",
                   help="a ROS params file of the graph (config/<system>.yaml, an overlay; repeatable): the "
                        "driver takes mpc_node's derivatives, model_path, reference and solver settings from it, "
                        "checked as the node checks them")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="one of those mpc_node parameters, as the node takes it (wins over --params-file; the "
                        "flags below win over it)")
    p.add_argument("--max-iterations", type=int, default=None, help="default 10 (mpc_node's)")
    p.add_argument("--driver", choices=DRIVERS, default="ilqr",
                   help="the MPC solver that drives the plant; the labels are exact iLQR's either way "
                        "(ilqr_tf: an exact full backward pass beside every iteration)")
    p.add_argument("--model", default=None, help="--driver ilqr_tf: the checkpoint (default: the shipped model)")
    p.add_argument("--derivatives", choices=DERIVATIVES, default=None,
                   help="derivative provider of the driver and of the labels (default analytic; a task robot: "
                        "always mujoco)")
    p.add_argument("--reference", choices=REFERENCES, default=None, help="default hover")
    p.add_argument("--tf-refresh-every", type=int, default=None,
                   help="--driver ilqr_tf: every N-th solve exact (0: never; default the solver's)")
    p.add_argument("--tf-refresh-iterations", type=int, default=None,
                   help="--driver ilqr_tf: exact iterations of a refresh solve (0: all; default the solver's)")
    p.add_argument("--range-scale", type=float, default=1.0,
                   help="quadrotor: widen each start range this many times about its centre")
    p.add_argument("--velocity-range", type=float, default=0.0,
                   help="quadrotor: initial linear velocities in [-V, V] m/s; a task robot: every joint velocity "
                        "in start +- V (default at rest)")
    p.add_argument("--position-range", type=float, default=None,
                   help=f"a task robot: every position of its chart state (m or rad, per joint) in start +- P "
                        f"(default {TASK_POSITION_RANGE})")
    p.add_argument("--rate-range", type=float, default=0.0,
                   help="quadrotor: initial body rates in [-W, W] rad/s (default at rest)")


DEFAULT_DRIVER = {"driver": "ilqr", "derivatives": "analytic", "model": None, "reference": "hover", "settings": {}}


def collect_jobs(system, starts: np.ndarray, duration: float, every: int, max_iterations: int,
                 driver: dict | None = None) -> list:
    """One job per start. An episode has no randomness of its own: the seed acts through the starts.

    ``system``: a built-in system's name, a task file's path or a ``System`` (a worker resolves it;
    a task robot travels as its file's path and is compiled there).
    ``driver``: ``DEFAULT_DRIVER``'s keys (solver, derivatives, model, reference, solver settings)."""
    from quattro_ros.assembly.factory import is_task
    if is_task(system):
        system = system.task_path
    elif not isinstance(system, str):
        system = system.name
    options = {**DEFAULT_DRIVER, **(driver or {})}
    options["settings"] = {**options["settings"], "max_iterations": max_iterations}
    return [(system, i, starts[i], duration, every, options) for i in range(len(starts))]


# collect's flags that are mpc_node's parameters: flag (argparse dest) -> parameter
FLAG_PARAMETERS = {"max_iterations": "max_iterations", "derivatives": "derivatives", "model": "model_path",
                   "reference": "reference", "tf_refresh_every": "tf_refresh_every",
                   "tf_refresh_iterations": "tf_refresh_iterations"}
TF_ONLY = ("model_path", "tf_refresh_every", "tf_refresh_iterations", "tf_recycle", "tf_confirm",
           "predictor_budget_ms")


def driver_settings(args):
    """``(mpc_node settings, parameters given)`` of the driver: ``--params-file``, ``-p``, then the flags
    given, read and checked as mpc_node reads and checks them. Only the parameters the driver uses may be
    given. Writes ``max_iterations``, ``derivatives`` and ``reference`` back into ``args``."""
    from quattro_ros.nodes.mpc_node import PARAMETERS, SOLVER_PARAMETERS
    from quattro_ros.nodes.parameters import overrides_from_args, settings_from_args

    flags = {FLAG_PARAMETERS[f]: v for f, v in vars(args).items() if f in FLAG_PARAMETERS and v is not None}
    try:
        given = {**overrides_from_args(PARAMETERS, args.params_file, args.params), **flags}
        given.pop("system", None)                    # --system's, or the file's for the same system
        unused = sorted(set(given) - {"derivatives", "model_path", "reference", *SOLVER_PARAMETERS})
        if unused:
            raise InputError(f"quattro collect does not use mpc_node's {', '.join(unused)}")
        settings, _ = settings_from_args(PARAMETERS, args.params_file, args.params,
                                         given={**flags, "system": args.system})
    except ValueError as exc:          # ParameterError, a node's rule: what the node would say
        raise InputError(str(exc)) from None
    args.max_iterations, args.reference = settings.max_iterations, settings.reference
    args.derivatives = args.derivatives if args.derivatives == "mujoco" else settings.derivatives
    return settings, given


def driver_options(args, system) -> tuple[dict, object]:
    """The driver of ``args`` and one MPC built from it: checked before any job starts (a bad option
    is one clear error, a model that does not load too)."""
    from quattro_ros.nodes.mpc_node import SOLVER_PARAMETERS
    params, given = driver_settings(args)
    flag_of = {name: "--" + dest.replace("_", "-") for dest, name in FLAG_PARAMETERS.items()
               if getattr(args, dest) is not None}
    tf_only = [flag_of.get(name, name) for name in TF_ONLY if name in given]
    if args.driver != "ilqr_tf" and tf_only:
        raise InputError(f"{', '.join(tf_only)} only apply to --driver ilqr_tf")
    settings = {k: getattr(params, k) for k in SOLVER_PARAMETERS if k in given and k != "max_iterations"}
    options = {"driver": args.driver, "derivatives": args.derivatives, "model": params.model_path or None,
               "reference": args.reference, "settings": settings}
    mpc = make_driver(system, {**options, "settings": {**settings, "max_iterations": args.max_iterations}})
    return options, mpc


def model_record(options: dict, mpc) -> dict | None:
    """What the sidecar says of an ``ilqr_tf`` driver's model: the path given and the loaded card's weights."""
    if options["driver"] != "ilqr_tf":
        return None
    card = getattr(mpc.predictor, "card", {})
    return {"path": options["model"] or f"models/{mpc.system.name} (the shipped default)",
            "weights_sha256": card.get("weights_sha256"),
            "architecture": {k: card.get("architecture", {}).get(k) for k in ("d_model", "nhead", "num_layers")}}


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
    return {"arrays": arrays, "final_error": finals, "fallbacks": sum(p["fallbacks"] for p in parts),
            "iterations": sum(p["iterations"] for p in parts)}


def run(args) -> int:
    try:
        return _run(args)
    except (InputError, ExecutorError) as exc:
        print(f"quattro collect: {exc}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from quattro_ros.assembly.factory import is_task, resolve_system, task_record
    system = resolve_system(args.system)
    if is_task(system):
        args.derivatives = "mujoco"        # MuJoCo is a task robot's only model
    duration = args.duration or system.scenario_s
    if args.every < 1 or duration <= 0:
        raise InputError("--every must be >= 1 and --duration > 0")
    ranges = start_ranges(system, args)
    driver, probe = driver_options(args, system)
    starts = make_starts(system, args.starts, args.seed, ranges)
    jobs = collect_jobs(system, starts, duration, args.every, args.max_iterations, driver)
    t0 = time.time()
    with make_executor(args.executor, args.workers, args.address) as executor:
        where = executor.describe()
        result = run_jobs(jobs, executor, desc=f"collect {system.name}")
    arrays, finals = result["arrays"], result["final_error"]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    sidecar = {
        "system": system.name, "task": task_record(system, args.system), "horizon": system.default_horizon,
        "dt": system.dt, "n": system.n, "m": system.m,
        "samples": int(arrays["X"].shape[0]), "starts": int(len(starts)), "duration_s": duration,
        "every": args.every, "seed": args.seed, "max_iterations": args.max_iterations,
        "start_distribution": "latin_hypercube about the task's start" if is_task(system) else
                              "grid" if system.name == "cartpole" else "latin_hypercube",
        "ranges": ranges, "range_scale": args.range_scale,
        "driver": driver["driver"], "model": model_record(driver, probe), "derivatives": driver["derivatives"],
        "reference": driver["reference"], "driver_settings": driver["settings"],
        "labels": "exact iLQR's full backward passes" if driver["driver"] == "ilqr" else
                  "an exact full backward pass at every iteration's nominal trajectory, beside the driver",
        "driver_fallbacks_per_iteration": result["fallbacks"] / max(result["iterations"], 1),
        "final_error": {"median": float(np.median(finals)), "max": float(finals.max())},
        "code_version": code_version(), "wall_s": round(time.time() - t0, 1), "executor": where,
        "command": "quattro collect " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["collect"] else " ".join(sys.argv),
    }
    Path(str(out) + ".json").write_text(json.dumps(sidecar, indent=2))
    print(json.dumps({k: sidecar[k] for k in ("system", "samples", "starts", "wall_s", "final_error",
                                              "driver_fallbacks_per_iteration")}))
    return 0
