"""``quattro bench faults``: a frozen or killed MPC hands the cart-pole over to the blender's LQR.

The cart-pole graph in realtime (100 Hz) from ``START`` (pole 0.15 rad off
upright, so the fault lands in a transient); at ``fault_at`` s of sim time the
MPC process is frozen with SIGSTOP for ``FREEZE_S`` s and resumed, or killed
with SIGKILL. The run goes on ``AFTER_S`` s after the fault. A run holds when
|theta| stays under ``THETA_LIMIT`` rad from the fault on (and at all).

Every combination of fault x middleware (DDS always, rclpy where importable)
x load (quiet, both cores busy with spinning processes) runs ``--runs`` times,
each at another fault time. The property holds only if every run holds.

The by-hand case (``by_hand_run``): the nodes started as the README's three
``ros2 run`` lines start them (no params file: every node on its defaults, so
the plant starts from the system's default start, 0.4 rad off upright) with
the blender's ``stale_timeout:=0.1``, realtime, both cores busy; the MPC killed
with SIGKILL at another moment of its first seconds in each run
(``BY_HAND_KILLS``): during its warm-up, before it subscribes to ``state``
(the plant then waits for it, and it is started again as a user would), at the
first state (during its first solve), or once its first few answers were out.
``--by-hand-runs`` runs per middleware.

Every run records, per period, what the simulator applied (its ``record_path``)
and, per command the blender sent, its mode, blend weight, command and the age
of the MPC answer it used (the blender's ``record_path``); ``trace`` joins the
two, and each run's joined record is kept in ``<out-dir>/faults/``.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import numpy as np

from quattro_ros.tools.launch import Graph

START = [0.1, 0.0, 0.15, 0.0]
FAULTS = ("sigstop", "sigkill")
FREEZE_S = 2.0
AFTER_S = 3.0
THETA_LIMIT = 0.2
FAULT_TIMES = (0.2, 0.5, 1.0, 0.3, 2.0, 0.7, 1.5, 0.4)   # s of sim time, one per run (cycled)

BY_HAND_PARAMS = ("blender_node:stale_timeout:=0.1",)
# When the by-hand run kills the MPC, one per run (cycled): "warmup" (a wall delay into its start, before it
# logs that it warmed up), or once the launcher's monitor has seen that many of its answers (0: at the first
# state). The monitor sees them late under load: the blender's record says how many had gone out.
BY_HAND_KILLS = ("warmup", 0, 2, 5, 1, 3, 8, 0, 4, 12)
WARMUP_KILL_S = (1.0, 2.5, 0.3)            # wall s after the MPC's start, one per warm-up kill (cycled)
BY_HAND_DURATION = 4.0                     # sim s
BY_HAND_THETA_LIMIT = 0.5                  # the default start is 0.4 rad off upright
BY_HAND_END_THETA = 0.05                   # ... and the pole is up again (|theta| under this) at the end


def middlewares() -> list[str]:
    from quattro_ros.middleware import rclpy_status
    return ["dds"] + (["rclpy"] if rclpy_status()[0] else [])


@contextlib.contextmanager
def busy_cores(count: int | None = None):
    """``count`` (default: every core) processes spinning at full speed while the block runs."""
    count = count or os.cpu_count() or 1
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


def _run_to_end(g, duration: float, timeout: float) -> None:
    g.wait_for(lambda: g.sim_time() >= duration - 0.05, timeout, "the end of the run")
    time.sleep(0.6)                                   # the last diagnostics


def _close_run(g):
    """(summary, t, |theta|) of a fault run, its graph stopped."""
    summary = g.summary() if g.monitor else {}
    g.stop()
    t, X = g.trajectory()
    return summary, t, (np.abs(X[:, 2]) if len(t) else np.array([np.inf]))


def fault_run(fault: str, middleware: str, fault_at: float, log_dir=None) -> dict:
    """One run; returns max |theta| before and after the fault, the blender's hand-overs and the nodes' counts."""
    if fault not in FAULTS:
        raise ValueError(f"fault must be one of {FAULTS}, got {fault!r}")
    duration = fault_at + (FREEZE_S if fault == "sigstop" else 0.0) + AFTER_S
    g = Graph("cartpole", "realtime", [f"sim_node:initial_state:={START}"], duration=duration,
              middleware=middleware, log_dir=log_dir)
    error, t_fault = None, float("nan")
    try:
        g.start()
        g.wait_sim_time(fault_at, 300)
        t_fault = g.sim_time()
        if fault == "sigstop":
            g.signal_node("mpc_node", signal.SIGSTOP)
            time.sleep(FREEZE_S)
            g.signal_node("mpc_node", signal.SIGCONT)
        else:
            g.kill_node("mpc_node", signal.SIGKILL)
        _run_to_end(g, duration, duration * 4 + 60)
    except RuntimeError as exc:
        error = str(exc)[:500]
    finally:
        summary, t, theta = _close_run(g)
    after = theta[t >= t_fault] if len(t) and np.isfinite(t_fault) else theta
    blender = summary.get("blender", {})
    return {"fault": fault, "middleware": middleware, "fault_at_s": float(t_fault),
            "theta_max": float(theta.max()), "theta_max_after_fault": float(after.max()) if len(after) else None,
            "holds": error is None and bool(len(after)) and float(theta.max()) < THETA_LIMIT,
            "to_lqr": blender.get("to_lqr"), "to_blend": blender.get("to_blend"), "blender_mode_end": blender.get("mode"),
            "missed_periods": summary.get("sim", {}).get("missed_periods"),
            "stale_states": summary.get("solve", {}).get("stale_states"), "error": error,
            "sim_time_s": float(t[-1]) if len(t) else None}


def trace(sim_record, blender_record) -> dict:
    """Per simulator period: t, theta, the command applied, and from the blender's last command for that
    state its mode (1 blend, 0 LQR alone), blend weight and the age (s of state time) of the MPC answer it
    used (NaN: none yet)."""
    sim, bl = np.load(sim_record), np.load(blender_record)
    t, theta, u = sim["t"], sim["X"][:, 2], sim["U"][:, 0]
    bt = bl["t"]
    # the blender's last command for each state (commands are in the order sent; a state's refined second
    # command follows its first)
    last = {}
    for i, ti in enumerate(np.round(bt, 6)):
        last[ti] = i
    idx = np.array([last.get(ti, -1) for ti in np.round(t, 6)])
    have = idx >= 0
    pick = lambda a: np.where(have, a[np.maximum(idx, 0)], np.nan)
    return {"t": t, "theta": theta, "u": u, "blend": pick(bl["blend"]), "w": pick(bl["w"]),
            "answer_age_s": pick(np.where(bl["blend"] > 0, bl["answer_age_s"], np.nan)),
            "answer_t": pick(bl["answer_t"]), "solutions": pick(bl["solutions"]),
            "u_blender": pick(bl["u"][:, 0]), "u_mpc": pick(bl["u_mpc"][:, 0]), "u_lqr": pick(bl["u_lqr"][:, 0]),
            "stale_timeout_s": float(bl["stale_timeout_s"])}


def _trace_summary(tr: dict, period: float) -> dict:
    """The blender's side of a run: MPC answers it received, the oldest answer it blended (in control
    periods), and for how many periods it blended the MPC's last answer after it came."""
    blend = tr["blend"] > 0
    ages = tr["answer_age_s"][blend]
    answered = tr["answer_t"][np.isfinite(tr["answer_t"])]
    # the longest run of consecutive states the blender sent no command for (the simulator held the last one)
    silent = longest = 0
    for unanswered in np.isnan(tr["u_blender"]):
        silent = silent + 1 if unanswered else 0
        longest = max(longest, silent)
    held = 0
    if answered.size:
        last_answer = answered.max()
        held = int(np.count_nonzero(blend & (tr["answer_t"] == last_answer) & (tr["t"] > last_answer + 1e-6)))
    return {"answers": int(np.nanmax(tr["solutions"])) if np.isfinite(tr["solutions"]).any() else 0,
            "blend_age_max_periods": round(float(ages.max()) / period, 2) if ages.size else None,
            "last_answer_held_periods": held, "blender_silent_periods_max": longest,
            "stale_timeout_s": tr["stale_timeout_s"]}


def by_hand_run(middleware: str, kill, log_dir=None, keep=None) -> dict:
    """One by-hand run (the module's docstring); ``kill``: "warmup" or a count of MPC answers seen.
    ``keep``: a path to save the run's joined per-period record (``trace``) to, as .npz."""
    import tempfile
    from pathlib import Path
    from quattro_ros.systems import get_system
    period = get_system("cartpole").control_period
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="quattro-faults-"))
    sim_rec, blender_rec = log_dir / "sim_record.npz", log_dir / "blender_record.npz"
    g = Graph("cartpole", "realtime", [*BY_HAND_PARAMS, f"sim_node:record_path:={sim_rec}",
                                       f"blender_node:record_path:={blender_rec}"],
              duration=BY_HAND_DURATION, middleware=middleware, log_dir=log_dir / "logs", params_file=False)
    error, t_kill, kill_note = None, float("nan"), ""
    try:
        g.start()
        if kill == "warmup":
            delay = WARMUP_KILL_S[by_hand_run.warmups % len(WARMUP_KILL_S)]
            by_hand_run.warmups += 1
            time.sleep(delay)
            warmed = "warmed up" in g.log_tail("mpc_node", 50)
            g.kill_node("mpc_node", signal.SIGKILL)
            kill_note = f"warm-up, {delay:g} s in" + (" (it had warmed up)" if warmed else "")
            time.sleep(1.0)
            if g.sim_time() >= 0:
                kill_note += "; the plant started without it"
            g.start_node("mpc_node")                      # as a user would: run it again
        else:
            m = g.monitor
            g.wait_for(lambda: g.sim_time() >= 0 and len(m.mpc_commands) >= kill, 300,
                       f"{kill} MPC answers", poll=0.001)
            g.kill_node("mpc_node", signal.SIGKILL)
            t_kill = g.sim_time()
            kill_note = f"after {kill} answers seen" if kill else "at the first state"
        _run_to_end(g, BY_HAND_DURATION, BY_HAND_DURATION * 4 + 300)
    except RuntimeError as exc:
        error = str(exc)[:500]
    finally:
        summary, t, theta = _close_run(g)
    out = {"fault": "sigkill by hand", "middleware": middleware, "kill": kill, "kill_note": kill_note,
           "fault_at_s": float(t_kill), "theta_max": float(theta.max()), "theta_end": float(theta[-1]),
           "error": error, "sim_time_s": float(t[-1]) if len(t) else None, "logs": str(log_dir)}
    blender = summary.get("blender", {})
    out.update(to_lqr=blender.get("to_lqr"), to_blend=blender.get("to_blend"), blender_mode_end=blender.get("mode"),
               missed_periods=summary.get("sim", {}).get("missed_periods"))
    try:
        tr = trace(sim_rec, blender_rec)
    except (OSError, KeyError, ValueError) as exc:
        out["error"] = out["error"] or f"no records: {exc}"
    else:
        out.update(_trace_summary(tr, period))
        if keep is not None:
            Path(keep).parent.mkdir(parents=True, exist_ok=True)
            np.savez(keep, **tr)
            out["trace"] = str(keep)
    out["holds"] = (out["error"] is None and out["sim_time_s"] is not None
                    and out["sim_time_s"] >= BY_HAND_DURATION - 0.05
                    and out["theta_max"] < BY_HAND_THETA_LIMIT and out["theta_end"] < BY_HAND_END_THETA)
    return out


by_hand_run.warmups = 0


def run_by_hand(runs: int, mws=None, out_dir=None) -> list[dict]:
    """``runs`` by-hand runs per middleware, both cores busy."""
    from pathlib import Path
    results = []
    with busy_cores():
        for mw in mws or middlewares():
            for i in range(runs):
                kill = BY_HAND_KILLS[i % len(BY_HAND_KILLS)]
                keep = Path(out_dir) / "faults" / f"by_hand-{mw}-{i + 1:02d}.npz" if out_dir else None
                r = by_hand_run(mw, kill, keep=keep)
                r["load"] = "busy"
                results.append(r)
                print(f"faults: by hand busy {mw} run {i + 1}/{runs} (kill {r['kill_note']}): theta max "
                      f"{r['theta_max']:.3f} rad, end {r['theta_end']:.3f}, answers {r.get('answers')}, oldest "
                      f"answer blended {r.get('blend_age_max_periods')} periods, last held "
                      f"{r.get('last_answer_held_periods')}, blender silent {r.get('blender_silent_periods_max')}; "
                      f"holds {r['holds']}"
                      + (f"; error {r['error']}" if r["error"] else ""), file=sys.stderr, flush=True)
    return results


def run_matrix(runs: int, mws=None, loads=("quiet", "busy"), faults=FAULTS) -> list[dict]:
    results = []
    for load in loads:
        with busy_cores() if load == "busy" else contextlib.nullcontext():
            for mw in mws or middlewares():
                for fault in faults:
                    for i in range(runs):
                        r = fault_run(fault, mw, FAULT_TIMES[i % len(FAULT_TIMES)])
                        r["load"] = load
                        results.append(r)
                        print(f"faults: {load} {mw} {fault} run {i + 1}/{runs}: theta max {r['theta_max']:.3f} "
                              f"rad, holds {r['holds']}", file=sys.stderr, flush=True)
    return results


def run_suite(args) -> dict:
    from quattro_ros.markdown import table
    runs = getattr(args, "runs", None)
    runs = 5 if runs is None else runs
    by_hand_runs = getattr(args, "by_hand_runs", None)
    by_hand_runs = 20 if by_hand_runs is None else by_hand_runs
    mws = getattr(args, "middlewares", None)
    by_hand = run_by_hand(by_hand_runs, mws, getattr(args, "out_dir", None)) if by_hand_runs > 0 else []
    results = run_matrix(runs, mws) if runs > 0 else []
    groups = {}
    for r in results:
        groups.setdefault((r["fault"], r["middleware"], r["load"]), []).append(r)
    rows = [(f, mw, load, f"{sum(r['holds'] for r in rs)} / {len(rs)}",
             f"{max(r['theta_max'] for r in rs):.3f}",
             " ".join(f"{r['theta_max']:.3f}" for r in rs),
             f"{min(r['fault_at_s'] for r in rs):.2f}-{max(r['fault_at_s'] for r in rs):.2f}")
            for (f, mw, load), rs in groups.items()]
    body = (f"## Faults\n\n`quattro bench faults --runs {runs} --by-hand-runs {by_hand_runs}`: the cart-pole graph in "
            f"realtime at 100 Hz from {START}; the MPC frozen with SIGSTOP for {FREEZE_S:g} s and resumed, or killed "
            f"with SIGKILL, at a different sim time in each run; {AFTER_S:g} s more after the fault. A run holds when "
            f"|theta| < {THETA_LIMIT} rad throughout. Busy: one process spinning per core for the whole row.\n\n"
            + (table(["fault", "middleware", "load", "runs holding", "max |theta| rad", "max |theta| per run",
                      "fault at (s)"], rows) if rows else "(not run)"))
    hand_groups = {}
    for r in by_hand:
        hand_groups.setdefault((r["middleware"], r["load"]), []).append(r)

    def kills(rs):
        warm = sum(r["kill"] == "warmup" for r in rs)
        first = sum(r["kill"] == 0 for r in rs)
        counts = [k for k in BY_HAND_KILLS if k not in ("warmup", 0)]
        return (f"{warm} in warm-up, {first} at the first state, {len(rs) - warm - first} after "
                f"{min(counts)}-{max(counts)} answers")

    def rng(values):
        values = [v for v in values if v is not None]
        return f"{min(values):g}-{max(values):g}" if values else "-"
    hand_rows = [(mw, load, f"{sum(r['holds'] for r in rs)} / {len(rs)}", kills(rs),
                  rng([r.get("answers") for r in rs if r["kill"] != "warmup"]),
                  f"{max(r['theta_max'] for r in rs):.3f}", f"{max(r['theta_end'] for r in rs):.3f}",
                  rng([r.get("blend_age_max_periods") for r in rs]), rng([r.get("last_answer_held_periods") for r in rs]),
                  rng([r.get("blender_silent_periods_max") for r in rs]),
                  " ".join(f"{r['theta_max']:.3f}" for r in rs))
                 for (mw, load), rs in hand_groups.items()]
    body += (f"\n\nBy hand: the three nodes started as the README's `ros2 run` lines start them (no params file: "
             f"each node on its defaults, the plant from the system's default start, 0.4 rad off upright), with "
             f"`{' '.join('-p ' + p.split(':', 1)[1] for p in BY_HAND_PARAMS)}` on the blender, realtime, "
             f"{BY_HAND_DURATION:g} s; the MPC killed with SIGKILL in its warm-up (before it subscribes; the plant "
             "waits, and it is started again), at the first state, or after its first few answers. A run holds when "
             f"|theta| < {BY_HAND_THETA_LIMIT} rad throughout and < {BY_HAND_END_THETA} rad at the end. Per command, "
             "the blender's record (`record_path`) has its mode, weight and the age of the MPC answer it used: "
             "\"oldest answer blended\" is the largest such age in control periods, \"last answer held\" the "
             "periods the blender went on blending the MPC's last answer after it, \"blender silent\" the longest "
             "run of states it sent no command for (the simulator held the last one).\n\n"
             + (table(["middleware", "load", "runs holding", "MPC killed", "its answers before (blender's count)",
                       "max |theta| rad", "max |theta| at the end", "oldest answer blended (periods)",
                       "last answer held (periods)", "blender silent (periods)", "max |theta| per run"], hand_rows) if hand_rows else "(not run)"))
    return {"results": results + by_hand, "markdown": body}
