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

Peers whose packages are missing (``pip install -e '.[peers]'``) are skipped with the reason.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ..control.metrics import closed_loop_cost
from ..control.policies import MPCPolicy
from ..peers import PEERS, missing
from ..peers.problem import OCP
from ..systems import get_system
from .benchmarks_md import table
from .factory import make_mpc, make_reference

MATCH_STATES = 5
MATCH_TOLERANCE = 0.01
DURATION_S = {"cartpole": 5.0, "quadrotor": 6.0, "figure8": 8.0}  # as bench correctness; one figure-eight lap
OURS = (("ilqr", "ilqr", "analytic"), ("ilqr mujoco", "ilqr", "mujoco"),
        ("ilqr_tf", "ilqr_tf", "analytic"), ("ilqr_tf mujoco", "ilqr_tf", "mujoco"))


def starts(system_name: str, count: int) -> np.ndarray:
    """The first ``count`` starts of the correctness set (bench correctness's sets)."""
    from ..learning.collect import cartpole_grid_starts, quadrotor_lhs_starts
    grid = cartpole_grid_starts() if system_name == "cartpole" else quadrotor_lhs_starts(100, seed=1)
    return grid[:count]


def make_peer(name: str, ocp: OCP, settings, tight: bool = False):
    """Peer ``name`` on ``ocp``; ``tight``: converge fully (for the cost match)."""
    if name in ("osqp", "osqp-rti") or name.startswith("cvxpy-"):
        from ..peers.qp import CvxpyQP, OSQPDirect, SQPController
        eps = 1e-7 if tight else 1e-5
        backend = OSQPDirect(ocp, eps=eps) if name.startswith("osqp") else CvxpyQP(ocp, name[6:].upper(), eps=eps)
        max_qp = 50 if tight else (1 if name == "osqp-rti" else settings.max_iterations)
        return SQPController(ocp, backend, settings, max_qp=max_qp)
    if name == "crocoddyl":
        from ..peers.crocoddyl_ocp import CrocoddylMPC
        return CrocoddylMPC(ocp, max_iterations=200 if tight else settings.max_iterations,
                            th_stop=1e-12 if tight else settings.tolerance_abs)
    if name.startswith("casadi-"):
        from ..peers.casadi_nmpc import CasadiNMPC
        return CasadiNMPC(ocp, name[7:], tol=1e-8 if tight else 1e-6)
    raise ValueError(f"unknown peer {name!r}")


def unavailable(name: str) -> str | None:
    """Why peer ``name`` cannot run here, or None."""
    absent = missing(name.replace("-rti", ""))
    if absent:
        return f"not installed: {', '.join(absent)} (pip install -e '.[peers]')"
    if name == "crocoddyl":
        from ..peers.crocoddyl_ocp import self_check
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
            ax.scatter(r["solve_ms_median"], r["cost_vs_ilqr"], marker=markers[j % len(markers)], s=60,
                       label=r["solver"], color=plt.cm.tab20(j % 20))
        ax.set_xscale("log")
        ax.set_xlabel("solve time per control period, median [ms]")
        ax.set_ylabel("closed-loop cost / exact iLQR's")
        ax.set_title(case)
        ax.grid(True, which="both", alpha=0.3)
    axes[0][-1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(match, results, skipped, args) -> str:
    mrows = [(r["system"], r["state"], r["solver"], f"{r['cost']:.6f}", f"{r['own_cost']:.6f}",
              f"{100 * r['gap']:+.4f} %", r["iterations"]) for r in match]
    bases = [b for b, _, _ in OURS]
    crows = [(r["case"], r["solver"], r["solves"], f"{r['solve_ms_median']:.3f} / {r['solve_ms_p99']:.3f}",
              f"{r['iterations_mean']:.2f}", f"{r['closed_loop_cost']:.2f} ({r['cost_vs_ilqr']:.4f}x)",
              f"{r['success']}/{r['runs']}", r["unconverged_solves"],
              " / ".join(f"{r[f'time_vs {b}']:.2f}" if f"time_vs {b}" in r else "-" for b in bases))
             for r in results]
    skip = "".join(f"\n- {k}: {v}" for k, v in skipped.items()) or " none"
    return (f"## Peers on the same problems\n\n`quattro bench peers --starts {args.starts}`: the cart-pole (T=30) and "
            "quadrotor (T=50) MPC problems of our controllers (same RK4 model, dt, weights, LQR terminal cost, "
            "input limits, reference) given to other solvers.\n\n"
            f"Same problem first: from the same cold start (inputs u_goal), each peer solved to tight tolerances; "
            "'our cost' is our cost J of its inputs rolled out in our model, 'own' the peer's own objective, "
            "gap = our cost / exact iLQR's optimum - 1 (must be under 1 %).\n\n"
            + table(["system", "state", "solver", "our cost", "own objective", "gap", "iterations"], mrows)
            + "\n\nClosed loop in MuJoCo, one solve per control period (cart-pole 10 ms, quadrotor 20 ms), every "
            "solver on a start before the next start; time per period = the whole solve call (reference, "
            "linearization, modelling layer, solver). Iterations: iLQR iterations, QPs per period (SQP), IPOPT / "
            "Fatrop iterations. Cost: sum over runs of the closed-loop cost (1/2 |x - r|^2_Q + 1/2 |u - u_ref|^2_R "
            "per control instant).\n\n"
            + table(["case", "solver", "solves", "ms median / p99", "iters", "closed-loop cost (vs ilqr)", "success",
                     "unconverged solves", "time vs " + " / ".join(bases)], crows)
            + f"\n\nSkipped here:{skip}\n\n![solve time vs closed-loop cost](bench_results/peers.png)")


def run_suite(args) -> dict:
    systems = getattr(args, "systems", ["cartpole", "quadrotor"])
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
    plot(results, out_dir / "peers.png")
    return {"match": match, "results": results, "skipped": skipped, "match_failures": len(bad),
            "markdown": markdown(match, results, skipped, args)}


def configure(p):
    from .bench import configure as bench_configure
    bench_configure(p)
    p.add_argument("--peers", nargs="+", default=None, choices=list(PEERS) + ["osqp-rti"])


def main(argv=None) -> int:
    """``python -m quattro_ros.tools.bench_peers [--starts N] [--peers ...]`` (the suite with a peer choice)."""
    import argparse
    from .bench import run
    p = argparse.ArgumentParser(prog="bench_peers")
    configure(p)
    args = p.parse_args(["peers"] + (sys.argv[1:] if argv is None else argv))
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
