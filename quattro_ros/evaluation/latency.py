"""Batch-1 latency of a gain predictor (``quattro bench tf``, ``quattro sweep``; not a unit test)."""
from __future__ import annotations

import time

import numpy as np


def _dims(backend) -> tuple[int, int, int, int]:
    for src in (backend, getattr(backend, "info", lambda: {})()):
        get = (lambda k: getattr(src, k, None)) if not isinstance(src, dict) else src.get
        vals = [get(k) for k in ("n", "m", "horizon", "prompt_len")]
        if all(v is not None for v in vals):
            return tuple(int(v) for v in vals)
    raise ValueError("cannot tell the backend's dimensions (n, m, horizon, prompt_len); pass x_err and prompt_gains")


def measure_latency(backend, n_calls: int = 200, warmup: int = 10, x_err=None, prompt_gains=None,
                    seed: int = 0, keep_times: bool = False) -> dict:
    """Time ``n_calls`` calls of ``backend.predict`` at batch 1 -> dict(median_ms, p99_ms, ...).

    Inputs are random (fixed ``seed``) unless given. The first ``warmup`` calls are not timed.
    ``keep_times`` adds every call's time (``times_ms``), to pool calls measured in turns.
    """
    if x_err is None or prompt_gains is None:
        n, m, T, p = _dims(backend)
        rng = np.random.default_rng(seed)
        x_err = rng.normal(0.0, 0.1, (T + 1, n)) if x_err is None else x_err
        prompt_gains = rng.normal(0.0, 1.0, (p, m * (1 + n))) if prompt_gains is None else prompt_gains
    for _ in range(max(0, warmup)):
        backend.predict(x_err, prompt_gains)
    times = np.empty(max(1, int(n_calls)))
    clock = time.perf_counter
    for i in range(times.size):
        t0 = clock()
        backend.predict(x_err, prompt_gains)
        times[i] = clock() - t0
    ms = times * 1e3
    out = dict(median_ms=float(np.median(ms)), p99_ms=float(np.percentile(ms, 99)), mean_ms=float(ms.mean()),
               min_ms=float(ms.min()), max_ms=float(ms.max()), n_calls=int(times.size),
               backend=getattr(backend, "name", type(backend).__name__))
    if keep_times:
        out["times_ms"] = ms
    return out
