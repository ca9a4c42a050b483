"""Helpers shared by the learning/inference tests (synthetic collector output, a tiny config)."""
from __future__ import annotations

import json

import numpy as np

TINY = dict(d_model=32, nhead=4, dim_feedforward=64, num_layers=2, dropout=0.0)


def write_synthetic(path, n_starts=6, per_start=20, T=12, n=4, m=1, seed=0, system="cartpole"):
    """A collector-shaped .npz + sidecar whose gains are a smooth, learnable function of the states.

    K_t is an LQR-like gain that decays backward in time, scaled by the initial error;
    k_t = -K_t x_err_t. Returns the arrays as a dict.
    """
    rng = np.random.default_rng(seed)
    N = n_starts * per_start
    start_id = np.repeat(np.arange(n_starts), per_start).astype(np.int32)
    x0 = rng.normal(0, 0.3, (n_starts, n))[start_id] + rng.normal(0, 0.02, (N, n))
    t = np.arange(T + 1)
    X = x0[:, None, :] * np.exp(-0.1 * t)[None, :, None] + 0.01 * rng.normal(size=(N, T + 1, n))
    ref = np.zeros_like(X)
    ref[:, :, 0] = 0.1
    base = rng.normal(0, 1.0, (m, n))
    scale = 1.0 + 0.5 * np.tanh(np.abs(x0).sum(1))  # [N]
    decay = 1.0 - 0.5 * (np.arange(T) / T)  # larger at t=0, like a backward recursion settling
    K = scale[:, None, None, None] * decay[None, :, None, None] * base[None, None]
    err = (X - ref)[:, :T]
    k = -np.einsum("ntmj,ntj->ntm", K, err)
    U = k + 0.01 * rng.normal(size=k.shape)
    mpc_step = np.tile(np.arange(per_start), n_starts).astype(np.int32)
    np.savez_compressed(path, X=X.astype(np.float32), ref=ref.astype(np.float32), k=k.astype(np.float32),
                        K=K.astype(np.float32), U=U.astype(np.float32), start_id=start_id, mpc_step=mpc_step,
                        iteration=np.zeros(N, np.int32))
    side = dict(system=system, horizon=T, dt=0.01, n=n, m=m, counts=dict(samples=N, starts=n_starts), seed=seed,
                ranges={"x": [-0.5, 0.5]}, code_version="synthetic")
    with open(str(path) + ".json", "w") as f:
        json.dump(side, f)
    return dict(X=X, ref=ref, k=k, K=K, start_id=start_id, side=side)


