"""``quattro bench peers``: other solvers on our MPC problems, side by side with ours.

1. Same problem: from the same cold start (inputs u_goal) each peer solves to tight
   tolerances at the first ``MATCH_STATES`` starts of each set; its inputs rolled out in our
   model must cost within 1 % of exact iLQR's optimum (our cost is the yardstick, since a
   peer's own objective can differ slightly: see each peer module).
2. Closed loop in MuJoCo from the correctness sets' first starts (``--starts``, default 20)
   and along the quadrotor figure-eight: one solve per control period, every solver on a
   start before the next start (a shared machine's drift weighs on all alike). Per solver:
   solve time per period (median, p99), iterations, closed-loop cost, successes, and ratios
   against exact iLQR and iLQR-TF with analytic and MuJoCo derivatives.

3. ``--systems robots/pusher_reach.yaml`` (a task file, on its own): the arm's reach in Crocoddyl
   beside the task's exact iLQR (``arm_*`` below, ``peers.crocoddyl_arm``), its own BENCHMARKS.md
   section (``peers_arm``) and ``peers_arm.json``.

Peers whose packages are missing (``pip install -e '.[peers]'``) are skipped with the reason.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from quattro_ros.control.metrics import closed_loop_cost
from quattro_ros.control.policies import MPCPolicy
from quattro_ros.peers import PEERS, missing
from quattro_ros.peers.problem import OCP
from quattro_ros.systems import InputError, get_system
from quattro_ros.markdown import table
from quattro_ros.assembly.factory import make_mpc, make_reference

MATCH_STATES = 5
MATCH_TOLERANCE = 0.01
DURATION_S = {"cartpole": 5.0, "quadrotor": 6.0, "figure8": 8.0}  # as bench correctness; one figure-eight lap
OURS = (("ilqr", "ilqr", "analytic"), ("ilqr mujoco", "ilqr", "mujoco"),
        ("ilqr_tf", "ilqr_tf", "analytic"), ("ilqr_tf mujoco", "ilqr_tf", "mujoco"))


def starts(system_name: str, count: int) -> np.ndarray:
    """The first ``count`` starts of the correctness set (bench correctness's sets)."""
    from quattro_ros.tools.collect import cartpole_grid_starts, quadrotor_lhs_starts
    grid = cartpole_grid_starts() if system_name == "cartpole" else quadrotor_lhs_starts(100, seed=1)
    return grid[:count]


def make_peer(name: str, ocp: OCP, settings, tight: bool = False):
    """Peer ``name`` on ``ocp``; ``tight``: converge fully (for the cost match)."""
    if name in ("osqp", "osqp-rti") or name.startswith("cvxpy-"):
        from quattro_ros.peers.qp import CvxpyQP, OSQPDirect, SQPController
        eps = 1e-7 if tight else 1e-5
        backend = OSQPDirect(ocp, eps=eps) if name.startswith("osqp") else CvxpyQP(ocp, name[6:].upper(), eps=eps)
        max_qp = 50 if tight else (1 if name == "osqp-rti" else settings.max_iterations)
        return SQPController(ocp, backend, settings, max_qp=max_qp)
    if name == "crocoddyl":
        from quattro_ros.peers.crocoddyl_ocp import CrocoddylMPC
        return CrocoddylMPC(ocp, max_iterations=200 if tight else settings.max_iterations,
                            th_stop=1e-12 if tight else settings.tolerance_abs)
    if name.startswith("casadi-"):
        from quattro_ros.peers.casadi_nmpc import CasadiNMPC
        return CasadiNMPC(ocp, name[7:], tol=1e-8 if tight else 1e-6)
    raise ValueError(f"unknown peer {name!r}")


def unavailable(name: str) -> str | None:
    """Why peer ``name`` cannot run here, or None."""
    absent = missing(name.replace("-rti", ""))
    if absent:
        return f"not installed: {', '.join(absent)} (pip install -e '.[peers]')"
    if name == "crocoddyl":
        from quattro_ros.peers.crocoddyl_ocp import self_check
        return self_check()
    return None


class PeerPolicy:
    name = "peer"

    def __init__(self, peer):
        self.peer = peer

    def control(self, x, t):
        r = self.peer.solve(x, t)
        return r.u, {"solve_ms": r.solve_ms, "iterations": r.iterations, "converged": r.converged, **r.extra}


def cost_match(system_name: str, peers, count: int) -> list:
    """Rows (state index, solver, our cost of its inputs, its own objective, relative gap)."""
    system = get_system(system_name)
    mpc, _ = make_mpc(system, "ilqr", max_iterations=200, tolerance=1e-10, tolerance_abs=1e-12)
    mpc.warmup()
    ocp = OCP.from_mpc(mpc)
    rows = []
    tight = {p: make_peer(p, ocp, mpc.settings, tight=True) for p in peers if p != "osqp-rti"}
    for i, x0 in enumerate(starts(system_name, count)):
        mpc.reset()
        ref = mpc.solve(x0, 0.0)
        rows.append({"system": system_name, "state": i, "solver": "ilqr", "cost": ref.cost, "own_cost": ref.cost,
                     "gap": 0.0, "iterations": ref.iterations})
        for name, peer in tight.items():
            peer.reset()
            r = peer.solve(x0, 0.0)
            J = ocp.cost_of(x0, r.U, ocp.Xref(0.0))
            rows.append({"system": system_name, "state": i, "solver": name, "cost": J, "own_cost": r.cost,
                         "gap": (J - ref.cost) / ref.cost, "iterations": r.iterations})
            print(f"match {system_name} {i} {name:15s} {J:.6f} vs ilqr {ref.cost:.6f} gap {rows[-1]['gap']:+.2e}",
                  file=sys.stderr)
    return rows


def controllers(system, reference, peers, backend: str):
    """(label, policy, reset) for our four configurations and the peers."""
    out = []
    for label, solver, deriv in OURS:
        mpc, notes = make_mpc(system, solver, deriv, backend=backend, reference=reference)
        if notes:
            print(f"skip {label}: {notes[0]}", file=sys.stderr)
            continue
        mpc.warmup()
        out.append((label, MPCPolicy(mpc), mpc.reset))
    ocp = OCP.from_mpc(out[0][1].mpc)
    for name in peers:
        peer = make_peer(name, ocp, out[0][1].mpc.settings)
        peer.solve(system.x_goal, 0.0)  # the first call of some tools sets up caches
        peer.reset()
        out.append((name, PeerPolicy(peer), peer.reset))
    return out


def closed_loop(case: str, system_name: str, x0s, peers, backend: str) -> list:
    """Per-solver results of closed-loop runs from every start in ``x0s``."""
    from sim_bridge.closed_loop import run_closed_loop
    system = get_system(system_name)
    tracking = case == "figure8"
    reference = make_reference(system, "figure8" if tracking else "hover")
    ctrls = controllers(system, reference, peers, backend)
    logs = {label: {"ms": [], "its": [], "cost": [], "ok": 0, "unconverged": 0, "extra_ms": []} for label, _, _ in ctrls}
    for i, x0 in enumerate(x0s):
        for label, policy, reset in ctrls:
            reset()
            run = run_closed_loop(system, policy, x0, DURATION_S[case], reference=reference)
            log = logs[label]
            log["ms"] += [inf["solve_ms"] for inf in run.infos]
            log["its"] += [inf["iterations"] for inf in run.infos]
            log["unconverged"] += sum(not inf["converged"] for inf in run.infos)
            log["extra_ms"] += [inf.get("python_residual_ms", 0.0) for inf in run.infos]
            log["cost"].append(closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q, system.cost.R))
            log["ok"] += bool(run.evaluate(system_name, tracking=tracking)["success"])
        print(f"{case} start {i + 1}/{len(x0s)} done", file=sys.stderr)
    results = []
    for label, log in logs.items():
        ms = np.array(log["ms"])
        results.append({"case": case, "solver": label, "runs": len(x0s), "solves": int(ms.size),
                        "solve_ms_median": float(np.median(ms)), "solve_ms_p99": float(np.percentile(ms, 99)),
                        "iterations_mean": float(np.mean(log["its"])), "closed_loop_cost": float(np.sum(log["cost"])),
                        "success": log["ok"], "unconverged_solves": int(log["unconverged"]),
                        "python_residual_ms_median": float(np.median(log["extra_ms"]))})
    by = {r["solver"]: r for r in results}
    for r in results:
        r["cost_vs_ilqr"] = r["closed_loop_cost"] / by["ilqr"]["closed_loop_cost"]
        for base in (b for b, _, _ in OURS if b in by):
            r[f"time_vs {base}"] = r["solve_ms_median"] / by[base]["solve_ms_median"]
        print(f"{case:9s} {r['solver']:15s} {r['solve_ms_median']:8.3f} ms (p99 {r['solve_ms_p99']:.3f}) "
              f"iters {r['iterations_mean']:.2f} cost {r['cost_vs_ilqr']:.4f}x ok {r['success']}/{r['runs']}",
              file=sys.stderr)
    return results


ARM_NOTES = """How the arm's peer was set up: Crocoddyl 3.1.0 (pin 3.8.0), BoxFDDP with Crocoddyl's own models only
(no Python in its loop; `quattro_ros/peers/crocoddyl_arm.py`): the Pinocchio model from the task's MJCF
(`pin.buildModelFromMJCF`, the actuated joints, MuJoCo's compiled inertias and armature),
`DifferentialActionModelFreeFwdDynamics` with `ActuationModelFull`, `IntegratedActionModelEuler` at the plan
step, the task's weights on `ResidualModelState`, `ResidualModelControl` and `ResidualModelFrameTranslation`
(the fingertip), the joint limits as a quadratic barrier on the positions (MuJoCo's dynamics stop a joint
at its limit, Pinocchio's do not: without it, plans through the wrist's and elbow's limits cost 2-5 % more
in our model), our LQR terminal matrix on an `ActionModelLQR` node, the same horizon and ctrlrange; at most
the task's `max_iterations`, `th_stop` = its `tolerance_abs`, warm-started from the shifted (xs, us), no
time budget (ours stops after the iteration that would overrun 25 ms, so on a loaded machine it iterates less,
and its closed loop moves with the load). What its model lacks: MuJoCo's joint damping (1.0 N m s/rad on the
shoulder pan and lift, 0.1 on the others; MuJoCo's Euler integrates it implicitly) and contacts (none
during the reach). 'dynamics' is the largest state difference (rad, rad/s) between Crocoddyl's rollout and
our MuJoCo model's of its inputs (1e-15 with MuJoCo's damping set to zero, within the limits, `test/peers`),
'same traj.' our cost of Crocoddyl's own trajectory (its objective less the barrier, which is zero within
the limits), 'our cost' our cost of its inputs rolled out in our model: the gap to exact iLQR is what the
missing damping costs (with MuJoCo's damping set to zero the gap is below 0.1 % at these starts)."""


def arm_cost_match(task: str, system, x0s) -> list:
    """Rows per start: exact iLQR's optimum, and Crocoddyl's plan judged by our cost and its own."""
    from quattro_ros.control import ilqr
    from quattro_ros.peers.crocoddyl_arm import CrocoddylArmMPC
    mpc, _ = make_mpc(system, "ilqr", "mujoco", max_iterations=200, tolerance=1e-10, tolerance_abs=1e-12)
    mpc.warmup()
    ocp = OCP.from_mpc(mpc)
    peer = CrocoddylArmMPC(ocp, max_iterations=200, th_stop=1e-12)
    rows = []
    for i, x0 in enumerate(x0s):
        mpc.reset()
        ref = mpc.solve(x0, 0.0)
        peer.reset()
        r = peer.solve(x0, 0.0)
        Xref = ocp.Xref(0.0)
        Xc = peer.rollout(x0, r.U)
        J = ocp.cost_of(x0, r.U, Xref)
        rows.append({"system": system.name, "state": i, "ilqr": ref.cost, "ilqr_iterations": ref.iterations,
                     "cost": J, "own_cost": r.cost + peer.outside_cost(x0),
                     "same_trajectory": float(ilqr.evaluate(ocp.problem(Xref), Xc, r.U)),
                     "dynamics": float(np.max(np.abs(Xc - ocp.model.rollout(x0, r.U)))),
                     "gap": (J - ref.cost) / ref.cost, "iterations": r.iterations})
        print(f"match {system.name} {i} crocoddyl {J:.6f} vs ilqr {ref.cost:.6f} gap {rows[-1]['gap']:+.2e}",
              file=sys.stderr)
    return rows


def arm_closed_loop(task: str, system, x0s) -> list:
    """Exact iLQR with the task's own settings and Crocoddyl, taking turns start by start."""
    from quattro_ros.assembly.factory import make_policy
    from quattro_ros.bench import mpc_settings
    from quattro_ros.peers.crocoddyl_arm import CrocoddylArmMPC
    from sim_bridge.closed_loop import run_closed_loop
    # mpc_node's settings for the task, as quattro sim takes them (its table, then the task file's mpc:)
    policy, mpc, _ = make_policy(system, "ilqr", **mpc_settings.mpc_keywords(*mpc_settings.node_settings(task)))
    peer = CrocoddylArmMPC(OCP.from_mpc(mpc), max_iterations=mpc.settings.max_iterations,
                           th_stop=mpc.settings.tolerance_abs)
    peer.solve(system.start, 0.0)
    peer.reset()
    ctrls = [("exact iLQR", policy, mpc.reset), ("crocoddyl", PeerPolicy(peer), peer.reset)]
    logs = {label: {"ms": [], "its": [], "cost": [], "ok": 0, "misses": []} for label, _, _ in ctrls}
    for i, x0 in enumerate(x0s):
        for label, pol, reset in ctrls:
            reset()
            run = run_closed_loop(system, pol, x0, system.scenario_s, reference=mpc.reference)
            solves = [inf for inf in run.infos if "solve_ms" in inf]
            logs[label]["ms"] += [inf["solve_ms"] for inf in solves]
            logs[label]["its"] += [max(inf["iterations"], 1) for inf in solves]
            logs[label]["cost"].append(closed_loop_cost(run.X, run.U, run.Xref, system.u_goal, system.cost.Q,
                                                        system.cost.R))
            metrics = run.evaluate(system)
            logs[label]["ok"] += bool(metrics["success"])
            if not metrics["success"]:
                logs[label]["misses"].append({"start": i, "final_residuals": metrics.get("residual_norms", {})})
        print(f"{system.name} start {i + 1}/{len(x0s)} done", file=sys.stderr)
    out = []
    for label, log in logs.items():
        ms, its = np.array(log["ms"]), np.array(log["its"])
        out.append({"case": system.name, "solver": label, "runs": len(x0s), "solves": int(ms.size),
                    "per_iteration_ms": float(ms.sum() / its.sum()), "solve_ms_median": float(np.median(ms)),
                    "solve_ms_p99": float(np.percentile(ms, 99)), "iterations_mean": float(its.mean()),
                    "closed_loop_cost": float(np.sum(log["cost"])), "success": log["ok"], "misses": log["misses"]})
    for r in out:
        r["cost_vs_ilqr"] = r["closed_loop_cost"] / out[0]["closed_loop_cost"]
        r["time_vs_ilqr"] = r["solve_ms_median"] / out[0]["solve_ms_median"]
        print(f"{r['case']} {r['solver']:12s} {r['per_iteration_ms']:.3f} ms/iter, {r['solve_ms_median']:.3f} ms "
              f"(p99 {r['solve_ms_p99']:.3f}) iters {r['iterations_mean']:.2f} cost {r['cost_vs_ilqr']:.4f}x "
              f"ok {r['success']}/{r['runs']}", file=sys.stderr)
    return out


def arm_summary(match, results, date: str) -> str:
    """What the arm's tables say, in numbers."""
    gaps = [100 * r["gap"] for r in match]
    agree = max(abs(r["own_cost"] - r["same_trajectory"]) / r["same_trajectory"] for r in match)
    ours, croc = results
    return (f"- cost match: Crocoddyl's plans cost {min(gaps):+.2f} to {max(gaps):+.2f} % against exact iLQR's "
            "optimum in our model; its own objective and our cost of its own (damping-free) rollout differ by "
            f"{agree:.1e} (relative), so the gap is the dynamics: the damping its model lacks.\n"
            f"- closed loop: Crocoddyl {croc['per_iteration_ms']:.2f} ms per iteration against exact iLQR's "
            f"{ours['per_iteration_ms']:.2f} ({croc['per_iteration_ms'] / ours['per_iteration_ms']:.2f}x: Pinocchio's "
            "analytic derivatives against MuJoCo's finite differences), "
            f"{croc['iterations_mean']:.2f} iterations per solve against {ours['iterations_mean']:.2f} (the task's "
            f"recycled step), solve p50 {croc['solve_ms_median']:.2f} against {ours['solve_ms_median']:.2f} ms, "
            f"closed-loop cost {100 * (croc['cost_vs_ilqr'] - 1):+.2f} %, success {croc['success']}/{croc['runs']} "
            f"against {ours['success']}/{ours['runs']}{_misses(results)}. Run {date} UTC.")


def _misses(results) -> str:
    """Which runs missed the task's success rule, with their final residual norms."""
    out = [f"{r['solver']} at start {m['start']} (final "
           + ", ".join(f"{k} {v:.4f}" for k, v in m["final_residuals"].items()) + ")"
           for r in results for m in r["misses"]]
    return f" (missed: {'; '.join(out)}; the rule: every residual below the task's tolerance over its hold)" \
        if out else ""


def arm_markdown(task: str, match, results, count: int, seed: int, date: str) -> str:
    mrows = [(r["state"], f"{r['ilqr']:.4f} ({r['ilqr_iterations']})", f"{r['cost']:.4f}", f"{r['own_cost']:.4f}",
              f"{r['same_trajectory']:.4f}", f"{100 * r['gap']:+.2f} %", f"{r['dynamics']:.3g}", r["iterations"])
             for r in match]
    crows = [(r["solver"], r["solves"], f"{r['per_iteration_ms']:.3f}",
              f"{r['solve_ms_median']:.3f} / {r['solve_ms_p99']:.3f}", f"{r['iterations_mean']:.2f}",
              f"{r['closed_loop_cost']:.2f} ({r['cost_vs_ilqr']:.4f}x)", f"{r['success']}/{r['runs']}",
              f"{r['time_vs_ilqr']:.2f}") for r in results]
    return (f"## Peers on a robot arm (the pusher reach)\n\n`quattro bench peers --systems {task} --starts {count} "
            f"--seed {seed}`: the reach of `{task}` (7 joints, T=25, Euler at 10 ms, the fingertip residual, our LQR "
            "terminal cost) given to Crocoddyl, beside exact iLQR with the task's own settings (its `mpc:`: forward "
            "differences, a recycled step, the 25 ms budget), from `quattro bench robots`' held-out starts.\n\n"
            + arm_summary(match, results, date) + "\n\n"
            "Same problem first: from the same cold start (inputs u_goal) at the first "
            f"{min(MATCH_STATES, count)} starts, both solved to tight tolerances (iLQR with MuJoCo's centred "
            "differences).\n\n"
            + table(["state", "exact iLQR (iters)", "our cost", "own objective", "same traj.", "gap",
                     "dynamics max abs dx", "iterations"], mrows)
            + f"\n\nClosed loop in MuJoCo ({count} starts, 3 s each, one solve per 40 ms period, the two solvers "
            "taking turns start by start); time per iteration = all solve time over all iterations; cost: the sum "
            "over runs of the closed-loop state and input cost (as `quattro bench robots`).\n\n"
            + table(["solver", "solves", "ms/iter", "solve p50 / p99 ms", "iters/solve", "closed-loop cost (vs ilqr)",
                     "success", "time vs ilqr"], crows)
            + f"\n\n{ARM_NOTES}")


def run_arm(args, tasks) -> dict:
    from quattro_ros.assembly.factory import resolve_system
    from quattro_ros.bench.benchmarks_md import utc_now
    from quattro_ros.bench.robots import held_out_starts
    why = unavailable("crocoddyl")
    if why:
        raise SystemExit(f"quattro bench peers: crocoddyl: {why}")
    if len(tasks) != 1:
        raise SystemExit("quattro bench peers: one task file at a time")
    task = tasks[0]
    system = resolve_system(task)
    count = getattr(args, "starts", 0) or 5
    seed = getattr(args, "seed", 1)
    x0s = held_out_starts(system, count, seed)
    match = arm_cost_match(task, system, x0s[:MATCH_STATES])
    results = arm_closed_loop(task, system, x0s)
    date = utc_now()
    return {"section": "peers_arm", "match": match, "results": results, "date": date,
            "markdown": arm_markdown(task, match, results, count, seed, date)}


def plot(results, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cases = sorted({r["case"] for r in results}, key=list(DURATION_S).index)
    fig, axes = plt.subplots(1, len(cases), figsize=(5.5 * len(cases), 4.5), squeeze=False)
    markers = "os^vD<>phX*P8"
    solvers = list(dict.fromkeys(r["solver"] for r in results))
    for ax, case in zip(axes[0], cases):
        for r in (r for r in results if r["case"] == case):
            j = solvers.index(r["solver"])
            ax.scatter(r["solve_ms_median"], 100 * (r["cost_vs_ilqr"] - 1), marker=markers[j % len(markers)], s=60,
                       label=r["solver"], color=plt.cm.tab20(j % 20))
        ax.set_xscale("log")
        ax.set_xlabel("solve time per control period, median [ms]")
        ax.set_ylabel("closed-loop cost above exact iLQR's [%]")
        ax.set_title(case)
        ax.grid(True, which="both", alpha=0.3)
    axes[0][-1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


NOTES = """How each peer was set up (what makes the comparison fair, and where it is not):

- QP peers run SQP per control period: linearize our RK4 model (our analytic Jacobians, timed as part of
  the solve) about the rollout of the current inputs, solve the QP, line search on our nonlinear cost with
  iLQR's step sizes, stop with iLQR's test (|dJ| <= max(1e-4 |J|, 1e-5)) or after 10 QPs (iLQR's
  max_iterations). QP tolerances 1e-5 (1e-7 in the cost match). `osqp` is OSQP on its own sparse matrices,
  set up once, updated with `update(Ax=...)` and warm-started from the previous primal and dual solution
  shifted by the elapsed steps; `osqp-rti` is the same with one QP per period (real-time iteration: cheaper,
  not converged). `cvxpy-*` is one DPP problem compiled once; OSQP and SCS get CVXPY's warm start (the
  previous, unshifted solution); ECOS and Clarabel are interior-point solvers without one.
- CasADi: multiple shooting on CasADi's restatement of our ODE with the same RK4 step (checked equal to our
  model in test/peers), derivatives by CasADi's AD evaluated in its virtual machine (compiling them with gcc
  -O1 took more than 10 minutes for the quadrotor here, so no code generation); IPOPT (MUMPS) and Fatrop,
  tolerance 1e-6, warm-started from the shifted primal solution and multipliers (IPOPT with
  `warm_start_init_point`).
- Crocoddyl 3.1.0 (pin 3.8.0): BoxFDDP, at most 10 iterations, `th_stop` 1e-5, warm-started from the
  shifted (xs, us). Differences from our problem: RK4 integrates the running cost over its stages; the
  quadrotor's running attitude cost is on log(R) instead of Euler angles; the cart-pole's actuation and the
  terminal costs are small Python models (Crocoddyl calls back into Python at every node).
- Reading the ratios: every peer gets analytic derivatives (ours for the QPs, CasADi's AD, Pinocchio's), so
  the like-for-like baseline is exact iLQR with analytic derivatives. Peers that beat `ilqr mujoco` or
  `ilqr_tf` do so because those pay for MuJoCo's finite differences or the transformer's inference, which
  only pay off where no analytic model exists (see the iteration and tf sections). `cvxpy-osqp` against `osqp`
  is the same solver on the same QP: the difference is what CVXPY's layer (parameter substitution, problem
  data, solution retrieval) and its unshifted warm start cost per period.
- Not compared here: acados and MuJoCo MPC. `pip download --no-deps` of `acados`, `acados_template`,
  `mujoco_mpc` and `mjpc` finds no distribution on the package index reachable from this machine (both are
  built from source with their own toolchains)."""


def summary(match, results) -> str:
    """What the tables say, in numbers: the cost match and, per case, the fastest peer against iLQR."""
    lines = []
    for name in dict.fromkeys(r["system"] for r in match):
        peers = [r for r in match if r["system"] == name and r["solver"] != "ilqr"]
        states = sorted({r["state"] for r in peers})
        within = [i for i in states if all(abs(r["gap"]) <= MATCH_TOLERANCE for r in peers if r["state"] == i)]
        below = [i for i in states if all(r["gap"] < -1e-3 for r in peers if r["state"] == i)]
        line = f"- cost match, {name}: every peer within 1 % of exact iLQR at {len(within)} of {len(states)} states"
        if below:
            line += (f"; at state(s) {', '.join(map(str, below))} every peer is below iLQR (by up to "
                     f"{-100 * min(r['gap'] for r in peers if r['state'] in below):.2f} %): there our iLQR stops "
                     "short of the constrained optimum, not the peers")
        lines.append(line + ".")
    for case in dict.fromkeys(r["case"] for r in results):
        rows = [r for r in results if r["case"] == case]
        ilqr = next(r for r in rows if r["solver"] == "ilqr")
        peers = [r for r in rows if r["solver"] not in {b for b, _, _ in OURS}]
        fair = [r for r in peers if r["cost_vs_ilqr"] <= 1.01]
        if not fair:
            continue
        best = min(fair, key=lambda r: r["solve_ms_median"])
        lines.append(f"- {case}: exact iLQR {ilqr['solve_ms_median']:.3f} ms per period (median); fastest peer at "
                     f"equal closed-loop cost (within 1 %) {best['solver']} {best['solve_ms_median']:.3f} ms, "
                     f"{best['solve_ms_median'] / ilqr['solve_ms_median']:.1f}x iLQR's time.")
    return "\n".join(lines)


def markdown(match, results, skipped, count, command=None) -> str:
    """The section; ``command``: the run's command line(s), when not ``quattro bench peers --starts count``."""
    mrows = [(r["system"], r["state"], r["solver"], f"{r['cost']:.6f}", f"{r['own_cost']:.6f}",
              f"{100 * r['gap']:+.4f} %", r["iterations"]) for r in match]
    bases = [b for b, _, _ in OURS]
    crows = [(r["case"], r["solver"], r["solves"], f"{r['solve_ms_median']:.3f} / {r['solve_ms_p99']:.3f}",
              f"{r['iterations_mean']:.2f}", f"{r['closed_loop_cost']:.2f} ({r['cost_vs_ilqr']:.4f}x)",
              f"{r['success']}/{r['runs']}", r["unconverged_solves"],
              " / ".join(f"{r[f'time_vs {b}']:.2f}" if f"time_vs {b}" in r else "-" for b in bases))
             for r in results]
    skip = "".join(f"\n- {k}: {v}" for k, v in skipped.items()) or " none"
    command = command or f"quattro bench peers --starts {count}"
    return (f"## Peers on the same problems\n\n`{command}`: the cart-pole (T=30) and "
            "quadrotor (T=50) MPC problems of our controllers (same RK4 model, dt, weights, LQR terminal cost, "
            "input limits, reference) given to other solvers.\n\n"
            + summary(match, results) + "\n\n"
            f"Same problem first: from the same cold start (inputs u_goal) at the first {MATCH_STATES} starts of "
            "each set, each peer solved to tight tolerances; 'our cost' is our cost J of its inputs rolled out in "
            "our model, 'own' the peer's own objective, gap = our cost / exact iLQR's optimum - 1.\n\n"
            + table(["system", "state", "solver", "our cost", "own objective", "gap", "iterations"], mrows)
            + f"\n\nClosed loop in MuJoCo from the first {count} starts of each correctness set (cart-pole 5 s, "
            "quadrotor 6 s) and one figure-eight lap (8 s from hover), one solve per control period (cart-pole "
            "10 ms, quadrotor 20 ms), every solver on a start before the next start; time per period = the whole "
            "solve call (reference, linearization, modelling layer, solver). Iterations: iLQR / FDDP iterations, "
            "QPs per period (SQP), IPOPT / Fatrop iterations. Cost: sum over runs of the closed-loop cost "
            "(1/2 |x - r|^2_Q + 1/2 |u - u_ref|^2_R per control instant). iLQR-TF uses the shipped models "
            "(torch).\n\n"
            + table(["case", "solver", "solves", "ms median / p99", "iters", "closed-loop cost (vs ilqr)", "success",
                     "unconverged solves", "time vs " + " / ".join(bases)], crows)
            + f"\n\n{NOTES}\n\nSkipped in this run:{skip}\n\n"
            "![solve time per period vs closed-loop cost](bench_results/peers.png)")


def merge(paths) -> dict:
    """One run's JSON from runs over different systems (``--systems`` split across processes, which
    then share the machine: the load line keeps the highest of their loads). InputError when two
    runs hold the same case or were measured on different machines."""
    runs = [json.loads(Path(p).read_text()) for p in paths]
    seen = {}
    for path, run in zip(paths, runs):
        for case in {r["case"] for r in run["results"]}:
            if case in seen:
                raise InputError(f"case {case!r} is in both {seen[case]} and {path}")
            seen[case] = path
    machines = [run.get("machine") or {} for run in runs]
    hardware = [{k: v for k, v in m.items() if not k.startswith("load_")} for m in machines]
    if any(h != hardware[0] for h in hardware[1:]):
        raise InputError(f"the runs were measured on different machines: {hardware}")
    machine = dict(machines[0])
    for key in ("load_start", "load_end"):
        loads = [m[key] for m in machines if m.get(key) is not None]
        machine[key] = max(loads) if loads else None
    return {"match": [m for run in runs for m in run["match"]],
            "results": [r for run in runs for r in run["results"]],
            "skipped": {k: v for run in runs for k, v in run.get("skipped", {}).items()},
            "match_failures": sum(run.get("match_failures", 0) for run in runs),
            "machine": machine, "wall_s": max(run.get("wall_s", 0.0) for run in runs),
            "command": " & ".join(run.get("command", "?") for run in runs)}


def render(path: Path = Path("bench_results/peers.json")) -> str:
    """The BENCHMARKS.md section again from a saved run (no solving); a run cut short leaves
    ``peers_partial.json`` (no machine line of its own: this machine's is used)."""
    from quattro_ros.bench.benchmarks_md import machine, machine_line, write_section
    out = json.loads(path.read_text())
    count = max(r["runs"] for r in out["results"] if r["case"] != "figure8")
    md = markdown(out["match"], out["results"], out.get("skipped", {}), count, out.get("command"))
    plot(out["results"], path.with_name("peers.png"))
    write_section("peers", md + "\n\n" + machine_line(out.get("machine") or machine()))
    return md


def run_suite(args) -> dict:
    systems = getattr(args, "systems", ["cartpole", "quadrotor"])
    from sim_bridge.task import is_task_path
    tasks = [s for s in systems if is_task_path(s)]
    if tasks:
        if len(tasks) != len(systems):
            raise SystemExit("quattro bench peers: run task files (the arm) apart from the built-in systems")
        return run_arm(args, tasks)
    count = getattr(args, "starts", 0) or 20
    backend = (getattr(args, "backends", None) or ["torch"])[0]
    wanted = getattr(args, "peers", None) or list(PEERS) + ["osqp-rti"]
    skipped = {p: why for p in wanted if (why := unavailable(p))}
    peers = [p for p in wanted if p not in skipped]
    for p, why in skipped.items():
        print(f"skip {p}: {why}", file=sys.stderr)
    out_dir = Path(getattr(args, "out_dir", "bench_results"))
    out_dir.mkdir(parents=True, exist_ok=True)
    match, results = [], []
    for name in systems:
        match += cost_match(name, peers, MATCH_STATES)
    bad = [r for r in match if r["gap"] > MATCH_TOLERANCE]
    for r in bad:
        print(f"cost match FAILED: {r}", file=sys.stderr)
    cases = [(name, name, starts(name, count)) for name in systems]
    if "quadrotor" in systems:
        cases.append(("figure8", "quadrotor", get_system("quadrotor").x_goal[None]))
    for case, name, x0s in cases:
        t0 = time.time()
        results += closed_loop(case, name, x0s, peers, backend)
        print(f"{case}: {time.time() - t0:.0f} s", file=sys.stderr)
        (out_dir / "peers_partial.json").write_text(json.dumps({"match": match, "results": results}, default=float))
    (out_dir / "peers_partial.json").unlink()  # the run finished: peers.json has it all
    plot(results, out_dir / "peers.png")
    return {"match": match, "results": results, "skipped": skipped, "match_failures": len(bad),
            "markdown": markdown(match, results, skipped, count)}


def configure(p):
    from quattro_ros.bench.suites import configure as bench_configure
    bench_configure(p)
    p.add_argument("--peers", nargs="+", default=None, choices=list(PEERS) + ["osqp-rti"])
    p.add_argument("--render", action="store_true", help="rewrite the BENCHMARKS.md section from bench_results/peers.json")
    p.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                   help="write <out-dir>/peers.json from runs over different --systems, then --render")


def main(argv=None) -> int:
    """``python -m quattro_ros.bench.peers [--starts N] [--peers ...]`` (the suite with a peer choice)."""
    import argparse
    from quattro_ros.bench.suites import run
    p = argparse.ArgumentParser(prog="bench_peers")
    configure(p)
    args = p.parse_args(["peers"] + (sys.argv[1:] if argv is None else argv))
    target = Path(args.out_dir) / "peers.json"
    if args.merge:
        try:
            merged = merge(args.merge)
        except (InputError, OSError, ValueError, KeyError) as exc:
            p.error(f"--merge: {exc}")
        target.write_text(json.dumps(merged, indent=2, default=float))
    if args.render or args.merge:
        print(render(target))
        return 0
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
