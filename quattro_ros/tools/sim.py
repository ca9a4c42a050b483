"""``quattro sim``: one closed-loop run in MuJoCo, no ROS graph."""
from __future__ import annotations

import json
import sys

import numpy as np

from quattro_ros.control.metrics import closed_loop_cost
from quattro_ros.inference.fpga.params import EMULATE_NEEDS_FIXED, backend_options
from quattro_ros.systems import FD_SCHEMES, SYSTEMS, InputError
from quattro_ros.assembly.factory import CONTROLLERS, DERIVATIVES, REFERENCES, is_task, make_policy

VECTOR_OPTIONS = ("--x0", "--fpga-fixed", "--fpga-par")  # values may start with '-'


def parse_vector(text: str, size: int, what: str) -> np.ndarray:
    """'v1,v2,...' -> float vector of ``size``; InputError naming the problem otherwise."""
    parts = [p for p in text.replace(" ", "").split(",") if p != ""]
    try:
        values = np.array([float(p) for p in parts])
    except ValueError as exc:
        raise InputError(f"{what} must be {size} comma-separated numbers, got {text!r}") from exc
    if values.size != size:
        raise InputError(f"{what} needs {size} values for this system, got {values.size} ({text!r})")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{what} must be finite, got {text!r}")
    return values


def parse_x0(system, text: str) -> np.ndarray:
    """``--x0`` as the controller's state: n values, or for a task robot qpos then qvel (nq + nv)."""
    if not is_task(system):
        return parse_vector(text, system.n, "--x0")
    smap = system.state_map()
    values = parse_vector(text, smap.nq + smap.nv, "--x0 (qpos, then qvel)")
    return system.state_from_mj(values[:smap.nq], values[smap.nq:])


# quattro sim's flags that are mpc_node's or blender_node's parameters: flag (argparse dest) -> parameter.
# A flag given wins over -p, which wins over --params-file; then the task file's mpc:, then the table.
MPC_FLAGS = {"derivatives": "derivatives", "fd_scheme": "fd_scheme", "threads": "threads",
             "backend": "inference_backend", "model": "model_path", "reference": "reference", "horizon": "horizon",
             "prompt_len": "prompt_len", "max_iterations": "max_iterations", "tolerance": "tolerance"}
BLENDER_FLAGS = {"eps_low": "eps_low", "eps_high": "eps_high"}


def node_settings(args):
    """``(mpc_node settings, blender_node settings, system, mpc parameters given)`` of this run: the nodes'
    tables read as the nodes read them (``--params-file``, ``-p``, then the flags given), with the nodes'
    checks. Writes the flags back into ``args`` (the summary reports them)."""
    from quattro_ros.nodes import blender_node, mpc_node
    from quattro_ros.nodes.parameters import overrides_from_args, settings_from_args
    from quattro_ros.tools.launch.routing import route_overrides

    try:
        if any(a.partition(":=")[0].rpartition(":")[2] == "system" for a in args.params):
            raise InputError("the system is --system, not a -p")
        routed = route_overrides(args.params, nodes=("mpc_node", "blender_node"))
        given = {"mpc_node": {MPC_FLAGS[f]: v for f, v in vars(args).items() if f in MPC_FLAGS and v is not None},
                 "blender_node": {BLENDER_FLAGS[f]: v for f, v in vars(args).items()
                                  if f in BLENDER_FLAGS and v is not None}}
        given["mpc_node"].update(fpga_flag_values(args))
        out = []
        for module, task_defaults in ((mpc_node, True), (blender_node, False)):
            table = module.PARAMETERS
            values = {"system": args.system, **given[table.node_name]}
            out.append(settings_from_args(table, args.params_file, routed[table.node_name], task_defaults,
                                          values))
        mpc_given = {**overrides_from_args(mpc_node.PARAMETERS, args.params_file, routed["mpc_node"]),
                     **given["mpc_node"]}
    except ValueError as exc:         # ParameterError, LaunchError, a node's rule: what the node would say
        raise InputError(str(exc)) from None
    (mpc, system), (blender, _) = out
    if is_task(system):
        mpc = mpc.replace(derivatives="mujoco")      # MuJoCo is a task robot's only model
    if args.duration is None:
        args.duration = system.scenario_s if is_task(system) else 5.0
    args.derivatives, args.fd_scheme, args.threads = mpc.derivatives, mpc.fd_scheme, mpc.threads
    args.backend, args.reference = mpc.inference_backend, mpc.reference
    return mpc, blender, system, mpc_given


def mpc_options(mpc, fpga: bool) -> dict:
    """``make_policy``'s MPC keywords (all but the system, the controller and the blender's thresholds) for
    mpc_node's settings ``mpc``; ``fpga``: pass the fpga parameters as backend options (else the backend's
    own defaults)."""
    from quattro_ros.inference.fpga.params import FPGA_PARAMETER_NAMES
    from quattro_ros.nodes.mpc_node import SOLVER_PARAMETERS

    options = None
    if fpga:
        options = backend_options({k: getattr(mpc, k) for k in ("fpga_transport", *FPGA_PARAMETER_NAMES)})
    return dict(derivatives=mpc.derivatives, backend=mpc.inference_backend, model_path=mpc.model_path or None,
                reference=mpc.reference, backend_options=options, horizon=mpc.horizon or None,
                prompt_len=mpc.prompt_len or None, threads=mpc.threads, fd_scheme=mpc.fd_scheme,
                **{k: getattr(mpc, k) for k in SOLVER_PARAMETERS})


def policy_options(mpc, blender, fpga: bool) -> dict:
    """``make_policy``'s keywords (all but the system and the controller) for the nodes' settings."""
    return dict(mpc_options(mpc, fpga), eps_low=None if blender.eps_low < 0 else blender.eps_low,
                eps_high=None if blender.eps_high < 0 else blender.eps_high)


def fpga_flag_values(args) -> dict:
    """mpc_node's fpga parameters that the --fpga-* flags give, ``{parameter: value}``."""
    values = {}
    if args.fpga_transport:
        values["fpga_transport"] = args.fpga_transport
    if args.fpga_fixed:
        w, i = (int(v) for v in parse_vector(args.fpga_fixed, 2, "--fpga-fixed"))
        if not 0 < i < w <= 64:
            raise InputError(f"--fpga-fixed needs 0 < I < W <= 64, got {args.fpga_fixed!r}")
        values.update(fpga_number_type="fixed", fpga_fixed_width=w, fpga_fixed_int_bits=i)
    if args.fpga_par:
        p_in, p_out = (int(v) for v in parse_vector(args.fpga_par, 2, "--fpga-par"))
        if p_in < 1 or p_out < 1:
            raise InputError(f"--fpga-par needs two positive integers, got {args.fpga_par!r}")
        values.update(fpga_par=p_in, fpga_par_out=p_out)
    for flag in ("bitstream", "xclbin", "kernel_config"):
        if getattr(args, f"fpga_{flag}"):
            values[f"fpga_{flag}"] = getattr(args, f"fpga_{flag}")
    return values


def fpga_options(args) -> dict | None:
    """Backend options for the fpga backend from the --fpga-* flags (None when none is given)."""
    values = fpga_flag_values(args)
    return backend_options(values) if values else None


def configure(p):
    p.add_argument("--system", default="cartpole", metavar="SYSTEM",
                   help=f"{' or '.join(SYSTEMS)}, or the path of a task file (a robot from its MJCF or URDF)")
    p.add_argument("--params-file", action="append", default=[], metavar="FILE",
                   help="a ROS params file of the graph (config/<system>.yaml, an overlay such as "
                        "config/<system>_mujoco.yaml; repeatable, later files win): mpc_node's and blender_node's "
                        "parameters, read and checked as the nodes read and check them")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="a parameter of mpc_node or blender_node (node:name:=value for one of them), as the "
                        "node takes it; wins over --params-file, and the flags below win over it")
    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="default: mpc_node's solver where --params-file or -p gives it, else ilqr")
    p.add_argument("--derivatives", choices=DERIVATIVES, default=None, help="mpc_node's derivatives (analytic)")
    p.add_argument("--fd-scheme", choices=FD_SCHEMES, default=None,
                   help="finite differences of --derivatives fd and mujoco "
                        "(forward: about half the linearization time; default centered, or the task file's)")
    p.add_argument("--threads", type=int, default=None,
                   help="threads of MuJoCo's finite differences (--derivatives mujoco), as mpc_node's threads")
    p.add_argument("--backend", default=None, help="inference backend for ilqr_tf / blend (mpc_node's "
                   "inference_backend, torch)")
    p.add_argument("--fpga-transport", default=None,
                   help=f"transport of the fpga backend (cosim, pynq, xrt, emulate); {EMULATE_NEEDS_FIXED}")
    p.add_argument("--fpga-fixed", default=None, metavar="W,I",
                   help="fpga backend: run the kernel in ap_fixed<W,I> instead of float (e.g. 16,6)")
    p.add_argument("--fpga-par", default=None, metavar="IN,OUT",
                   help="fpga backend (cosim): kernel parallelism, input columns x outputs per cycle (e.g. 32,16)")
    p.add_argument("--fpga-bitstream", default=None, metavar="BIT", help="fpga backend (pynq): the .bit file")
    p.add_argument("--fpga-xclbin", default=None, metavar="XCLBIN", help="fpga backend (xrt): the .xclbin file")
    p.add_argument("--fpga-kernel-config", default=None, metavar="HEADER",
                   help="fpga backend (pynq, xrt): the quattro_config.h the image was built from "
                        "(default: the one beside the image)")
    p.add_argument("--model", default=None, help="checkpoint (default: the shipped model for the system)")
    p.add_argument("--x0", default=None, help="initial state, comma-separated: n values in the system's state order, "
                   "for a task robot nq + nv (qpos, then qvel) (default: the system's start state)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated seconds (default 5, or the task file's duration)")
    p.add_argument("--reference", choices=REFERENCES, default=None, help="hover, or figure8 (quadrotor)")
    p.add_argument("--horizon", type=int, default=None)
    p.add_argument("--prompt-len", type=int, default=None)
    p.add_argument("--max-iterations", type=int, default=None, help="default 10, or the task file's mpc:")
    p.add_argument("--tolerance", type=float, default=None, help="default 1e-4, or the task file's mpc:")
    p.add_argument("--terminal-cost", choices=("lqr", "paper"), default="lqr")
    p.add_argument("--eps-low", type=float, default=None)
    p.add_argument("--eps-high", type=float, default=None)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="write a PNG of states and commands over time; with a tracking reference (figure8) "
                        "also the x-y path against the reference")
    p.add_argument("--video", default=None, metavar="FILE",
                   help="render the run offscreen with MuJoCo (EGL or OSMesa; MUJOCO_GL picks one) to a .gif "
                        "(Pillow) or .mp4 (imageio + imageio-ffmpeg), playing in simulated time")
    p.add_argument("--video-fps", type=float, default=30.0, metavar="FPS",
                   help="--video: at most this many frames per simulated second (every k-th control instant)")
    p.add_argument("--video-size", default="480x360", metavar="WxH", help="--video: frame size in pixels")


def summarize(system, run, infos, controller: str, args, notes) -> dict:
    tracking = args.reference != "hover"
    metrics = run.evaluate(system, tracking=tracking)
    solves = [i for i in infos if "solve_ms" in i]
    solve_ms = np.array([i["solve_ms"] for i in solves]) if solves else np.zeros(0)
    iters = np.array([i["iterations"] for i in solves]) if solves else np.zeros(0)
    out = {
        "system": system.name, "controller": controller, "derivatives": args.derivatives,
        "fd_scheme": args.fd_scheme if args.derivatives != "analytic" else None,
        "threads": args.threads if args.derivatives == "mujoco" else None,
        "backend": args.backend if controller in ("ilqr_tf", "blend") else None,
        "x0": [float(v) for v in run.X[0]], "duration_s": run.t_final, "reference": args.reference,
        "final_state": [float(v) for v in run.x_final],
        **metrics,
        "closed_loop_cost": closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R),
        "solves": int(len(solves)),
        "solve_ms": {"median": float(np.median(solve_ms)) if solves else 0.0,
                     "p99": float(np.percentile(solve_ms, 99)) if solves else 0.0,
                     "mean": float(np.mean(solve_ms)) if solves else 0.0},
        "iterations": {"mean": float(np.mean(iters)) if solves else 0.0, "max": int(iters.max()) if solves else 0},
        "per_iteration_ms": float(np.median(solve_ms / np.maximum(iters, 1))) if solves else 0.0,
        "compute_s": float(solve_ms.sum() / 1e3),
        "fallbacks": int(sum(i["fallbacks"] for i in solves)),
        "predicted_iterations": int(sum(i["predicted_iterations"] for i in solves)),
        "phase_ms_mean": {k: float(np.mean([i["timings_ms"][k] for i in solves])) for k in
                          (solves[0]["timings_ms"] if solves else {})},
        "notes": notes,
    }
    if controller == "blend":
        out["blend_weight_mean"] = float(np.mean([i["blend_weight"] for i in infos]))
    return out


def run_figure(system, run, tracking: bool = False, label: str = "flown"):
    """The figure of ``--plot``: states and commands over time; a tracking run also gets its x-y path
    against the reference, on the left."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from quattro_ros.tools.tracking_plot import draw_xy
    if tracking:
        fig = plt.figure(figsize=(14, 7))
        grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.4))
        draw_xy(fig.add_subplot(grid[:, 0]), {label: run})
        ax_x = fig.add_subplot(grid[0, 1])
        axes = (ax_x, fig.add_subplot(grid[1, 1], sharex=ax_x))
    else:
        fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i, name in enumerate(system.state_names):
        axes[0].plot(run.t, run.X[:, i], label=name)
    axes[0].set_ylabel("state")
    axes[0].legend(ncol=4, fontsize=7)
    for j, name in enumerate(system.input_names):
        axes[1].step(run.t, run.U[:, j], where="post", label=name)
    axes[1].set_ylabel("command")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=7)
    fig.suptitle(f"{system.name} closed loop")
    fig.tight_layout()
    return fig


def plot_run(system, run, path: str, tracking: bool = False, label: str = "flown") -> None:
    import matplotlib.pyplot as plt
    fig = run_figure(system, run, tracking, label)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args) -> int:
    from sim_bridge.closed_loop import run_closed_loop
    from sim_bridge.render import check_video, write_video
    try:
        mpc_settings, blender_settings, system, given = node_settings(args)
        x0 = parse_x0(system, args.x0) if args.x0 else system.start.copy()
        if args.controller is None:
            args.controller = mpc_settings.solver if "solver" in given else "ilqr"
        if not args.duration > 0:
            raise InputError(f"--duration must be > 0 s, got {args.duration}")
        fpga = any(k.startswith("fpga_") for k in given)
        video = check_video(args.video, args.video_fps, args.video_size) if args.video else None
        policy, mpc, notes = make_policy(system, args.controller, terminal_cost=args.terminal_cost,
                                         **policy_options(mpc_settings, blender_settings, fpga))
        ref = mpc.reference if mpc is not None else policy.reference
        run_ = run_closed_loop(system, policy, x0, args.duration, reference=ref)
        if video:
            write_video(system, run_, video)
    except InputError as exc:
        print(f"quattro sim: error: {exc}", file=sys.stderr)
        return 2
    summary = summarize(system, run_, run_.infos, args.controller, args, notes)
    summary["mpc_parameters"] = given
    if args.plot:
        plot_run(system, run_, args.plot, tracking=args.reference != "hover", label=args.controller)
        summary["plot"] = args.plot
    if args.video:
        summary["video"] = args.video
    if args.json:
        print(json.dumps(summary))
    else:
        keys = ("success", "final_state_error", "settle_time_s", "closed_loop_cost", "iterations", "solve_ms",
                "compute_s", "fallbacks")
        for k in keys:
            if k in summary:
                print(f"{k:>20}: {summary[k]}")
        for note in notes:
            print(f"note: {note}")
    return 0 if summary["success"] else 1
