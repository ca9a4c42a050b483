"""The run summary: what ``quattro launch --json`` prints, from numbers.

The trajectory comes as arrays, the nodes' diagnostics as the values the
monitor parsed once on receipt (``Monitor.diagnostic_values``: numbers where
the wire's string is one), the exit codes as the supervisor recorded them;
nothing here parses a formatted string.
"""
from __future__ import annotations

import signal

import numpy as np

from sim_bridge.closed_loop import run_metrics

SIM_COUNTERS = ("steps", "timeouts", "missed_periods", "overruns", "clipped", "diverged")


def _number(values: dict, key: str, kind=float):
    v = values.get(key)
    if isinstance(v, bool) or not isinstance(v, int if kind is int else (int, float)):
        return None       # absent, or not a number on the wire: as before, None
    return kind(v)


def run_summary(system, t, X, X_ref, reference: str, diagnostics: dict, exit_codes: dict, restarts: dict,
                logs: dict, mode: str, namespace: str, domain_id: int) -> dict:
    """One JSON-able dict: success and metrics per ``sim_bridge.closed_loop.run_metrics``, solve statistics, blender and
    simulator counters, rejected messages, every node's exit code and whether any crashed.

    ``system``: the ``System``; ``t`` [N] sim s, ``X`` [N, n] states, ``X_ref`` [N, n] the reference at
    ``t`` (None under two states); ``diagnostics``, ``exit_codes``, ``restarts``, ``logs``: by node name.
    """
    out = {"system": system.name, "mode": mode, "namespace": namespace, "domain_id": domain_id,
           "reference": reference, "states_received": int(len(t))}
    if len(t) >= 2:
        metrics = run_metrics(system, t, X, X_ref, tracking=reference != "hover")
        out.update(metrics)
        out["sim_time_s"] = float(t[-1])
        out["final_state"] = [float(v) for v in X[-1]]
        if system.name == "cartpole":
            out["pole_up_within_5s"] = bool(metrics.get("settle_time_s", np.inf) <= 5.0)
    else:
        out.update(success=False, final_state_error=None)
    mpc, blender, sim = (diagnostics.get(n, {}) for n in ("mpc_node", "blender_node", "sim_node"))
    num = _number
    out["solve"] = {"solver": mpc.get("solver"), "backend": mpc.get("backend"),
                    "backend_status": mpc.get("backend_status"), "backend_error": mpc.get("backend_error"),
                    "solves": num(mpc, "solves", int), "ms_p50": num(mpc, "solve_ms_p50"),
                    "ms_p99": num(mpc, "solve_ms_p99"), "ms_mean": num(mpc, "solve_ms_mean"),
                    "iterations_mean": num(mpc, "iterations_mean"), "fallbacks": num(mpc, "fallbacks", int),
                    "stale_states": num(mpc, "stale_states", int),
                    "solves_over_period": num(mpc, "solves_over_period", int), "notes": mpc.get("notes")}
    out["blender"] = {"mode": blender.get("mode"), "to_lqr": num(blender, "to_lqr", int),
                      "to_blend": num(blender, "to_blend", int),
                      "blend_weight_mean": num(blender, "blend_weight_mean")}
    out["sim"] = {k: num(sim, k, int) for k in SIM_COUNTERS}
    if out["sim"]["diverged"]:                 # the plant blew up and was reset: no success to report
        out["success"] = False
    out["rejected"] = {n: num(diagnostics.get(n, {}), "rejected_total", int) for n in exit_codes}
    crashed = {n: c for n, c in exit_codes.items() if c not in (None, 0, -signal.SIGTERM)}
    out["nodes"] = {n: {"exit_code": exit_codes[n], "restarts": restarts[n], "log": logs[n]} for n in exit_codes}
    out["crashed"] = crashed
    return out
