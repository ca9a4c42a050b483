"""The paper's control MSE of a gain transformer: one iLQR-TF iteration against one exact iteration.

From the same warm start at every state of a recorded closed-loop run (``recorded_run``), both at
step size 1 and with the predicted gains used as they are (no safety net); ``quattro bench tf`` and
``quattro sweep`` report it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quattro_ros.assembly.factory import make_mpc, make_predictor
from quattro_ros.control import Problem
from quattro_ros.control.ilqr import backward, forward_pass, partial_backward_pass, predict_gains
from quattro_ros.systems import get_system


def control_mse(system_name: str, model_path, xs, ts, backend: str = "torch") -> dict:
    """Per-state MSE (N^2) between one iLQR-TF and one exact iteration from the same warm start."""
    system = get_system(system_name)
    card = json.loads((Path(model_path) / "model_card.json").read_text())
    p = int(card["prompt_len"])
    exact_mpc, _ = make_mpc(system, "ilqr")
    settings = exact_mpc.settings.replace(prompt_len=p)
    predictor = make_predictor(system, settings, backend, model_path)
    T, n, m = settings.horizon, system.n, system.m
    u_mse, gain_mse = [], []
    for x, t in zip(xs, ts):
        U0 = exact_mpc.warm_start(t)
        Xref = exact_mpc.reference.sample(t, system.dt, T + 1)
        prob = Problem(exact_mpc.model, exact_mpc.cost, Xref, np.tile(system.u_goal, (T, 1)), system.u_min,
                       system.u_max)
        X = prob.model.rollout(x, U0)
        A, B = prob.model.linearize(X[:-1], U0)
        k, K = np.zeros((T, m)), np.zeros((T, m, n))
        backward(prob, A, B, X, U0, settings.mu_init, 0, k, K)
        _, Xe, Ue, _, _ = forward_pass(prob, X, U0, k, K, np.inf, (1.0,))
        kt, Kt = np.zeros((T, m)), np.zeros((T, m, n))
        partial_backward_pass(prob, A, B, X, U0, p, settings.mu_init, kt, Kt)
        predict_gains(predictor, prob, X, kt, Kt, p, 0.0)
        _, Xt, Ut, _, _ = forward_pass(prob, X, U0, kt, Kt, np.inf, (1.0,))
        u_mse.append(float(np.mean((Ut - Ue) ** 2)))
        gain_mse.append(float(np.mean(np.concatenate([(kt - k).ravel(), (Kt - K).ravel()]) ** 2)))
        exact_mpc.solve(x, t)  # advance the exact warm start along the recorded run
    u = np.array(u_mse)
    return {"prompt_len": p, "u_mse_median": float(np.median(u)), "u_mse_p10": float(np.percentile(u, 10)),
            "u_mse_p90": float(np.percentile(u, 90)), "u_mse_mean": float(u.mean()),
            "gain_mse_median": float(np.median(gain_mse)),
            "val_mse_normalized": card.get("metrics", {}).get("val_mse_normalized",
                                                              card.get("metrics", {}).get("val_loss"))}
