"""How a closed-loop run did: the acceptance thresholds of each system, in one place.

Cart-pole: stabilized when |theta| < 0.01 rad and |x| < 0.05 m from some time
on, and that time (the settling time) is at most 5 s.
Quadrotor: the position error drops below 1 cm within 5 s and stays there,
and the steady-state error (mean over the last second) is below 5 mm.
Tracking a moving reference: the RMS position error after the first 2 s.
Any other system (a task robot) gives its own rule: ``System.success_tol`` on the norm of
``x - x_ref`` (for a task robot the tangent-space error to the goal), held over the last
``System.success_hold_s`` seconds.
"""
from __future__ import annotations

import numpy as np

SETTLE_LIMIT_S = 5.0
CARTPOLE_X_TOL, CARTPOLE_THETA_TOL = 0.05, 0.01
QUAD_POS_TOL, QUAD_STEADY_TOL = 0.01, 0.005


def settling_time(t: np.ndarray, inside: np.ndarray) -> float:
    """First time from which every sample is inside; inf if the last one is not."""
    if not inside[-1]:
        return float("inf")
    outside = np.flatnonzero(~inside)
    return 0.0 if outside.size == 0 else float(t[outside[-1] + 1])


def closed_loop_cost(X, U, Xref, u_ref, Q, R) -> float:
    """Sum over control instants of 1/2 |x - r|^2_Q + 1/2 |u - u_ref|^2_R."""
    dx = X - Xref
    du = U - u_ref
    return float(0.5 * np.einsum("ti,ij,tj->", dx, Q, dx) + 0.5 * np.einsum("ti,ij,tj->", du, R, du))


def evaluate_run(system, t, X, Xref, tracking: bool = False) -> dict:
    """Success and error figures of a run sampled at times t [N] with states X [N, n].

    ``system``: a ``System``, or the name of one of the two built-in systems.
    """
    t, X, Xref = np.asarray(t), np.asarray(X), np.asarray(Xref)
    err = X - Xref
    out = {"final_state_error": float(np.linalg.norm(err[-1]))}
    system_name = system if isinstance(system, str) else system.name
    tol = None if isinstance(system, str) else system.success_tol
    if tol is not None:
        dist = np.linalg.norm(err, axis=1)
        held = t >= t[-1] - system.success_hold_s
        out.update(settle_time_s=settling_time(t, dist < tol), max_error_last_s=float(dist[held].max()),
                   success=bool(np.all(dist[held] < tol)))
    elif system_name == "cartpole":
        inside = (np.abs(err[:, 0]) < CARTPOLE_X_TOL) & (np.abs(err[:, 2]) < CARTPOLE_THETA_TOL)
        ts = settling_time(t, inside)
        out.update(settle_time_s=ts, success=bool(ts <= SETTLE_LIMIT_S))
    elif system_name == "quadrotor":
        pos = np.linalg.norm(err[:, :3], axis=1)
        out["final_position_error"] = float(pos[-1])
        if tracking:
            late = t >= t[0] + 2.0
            rms = float(np.sqrt(np.mean(pos[late] ** 2))) if late.any() else float("inf")
            out.update(tracking_rms_error=rms, success=bool(rms < 0.05))
        else:
            ts = settling_time(t, pos < QUAD_POS_TOL)
            last = t >= t[-1] - 1.0
            steady = float(np.mean(pos[last]))
            out.update(settle_time_s=ts, steady_state_error=steady,
                       success=bool(ts <= SETTLE_LIMIT_S and steady < QUAD_STEADY_TOL))
    else:
        raise ValueError(f"system {system_name!r} has no success rule (give it a success_tol)")
    return out
