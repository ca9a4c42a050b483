"""Read the collector's output and turn it into model inputs and targets.

File contract (``quattro collect`` writes exactly this): a compressed ``.npz`` with

    X          float32 [N, T+1, n]   absolute states along the horizon
    ref        float32 [N, T+1, n]   the reference along the horizon
    k          float32 [N, T, m]
    K          float32 [N, T, m, n]
    U          float32 [N, T, m]
    start_id   int32   [N]           which initial state / episode the sample came from
    mpc_step   int32   [N]
    iteration  int32   [N]

plus a JSON sidecar ``<file>.json`` (``data.npz.json``; ``data.json`` is also
accepted) with system, horizon, dt, n, m, counts, seed, ranges, code version, and
for a task robot ``task``: its file's path as given and its fingerprint.

Model inputs: ``x_err = X - ref``; prompt = tokens of the last ``p`` steps
(``T-p .. T-1``); targets = tokens of steps ``0 .. T-p-1``; token = ``[k | K row-major]``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REQUIRED = ("X", "ref", "k", "K", "start_id")


class DatasetError(ValueError):
    """The data file is missing, malformed or inconsistent with the requested configuration."""


def sidecar_path(path) -> Path | None:
    path = Path(path)
    for cand in (path.with_name(path.name + ".json"), path.with_suffix(".json")):
        if cand.is_file():
            return cand
    return None


def read_sidecar(path) -> dict:
    side = sidecar_path(path)
    if side is None:
        return {}
    try:
        return json.loads(side.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"data sidecar {side} is not valid JSON: {exc}") from exc


@dataclass
class GainDataset:
    """Inputs and targets as float32 arrays, one row per logged iLQR iteration."""

    x_err: np.ndarray     # [N, T+1, n]
    prompt: np.ndarray    # [N, p, token_dim]
    target: np.ndarray    # [N, T-p, token_dim]
    start_id: np.ndarray  # [N]
    n: int
    m: int
    horizon: int
    prompt_len: int
    meta: dict

    def __len__(self) -> int:
        return self.x_err.shape[0]

    @property
    def token_dim(self) -> int:
        return self.m * (1 + self.n)

    def subset(self, idx: np.ndarray) -> "GainDataset":
        return GainDataset(self.x_err[idx], self.prompt[idx], self.target[idx], self.start_id[idx], self.n,
                           self.m, self.horizon, self.prompt_len, self.meta)

    def normalizer_stats(self) -> dict:
        """The model's normalizer from this data (``GainTransformer.set_normalizer``'s arguments).

        State errors and feedforward gains k are compressed by asinh(v / s) with s
        the median |v| of each feature (see ``GainTransformer.compress``); feedback
        gains K stay linear. Mean/std are taken after compression, over the state
        errors [n] and over all gain tokens (prompt and target) [token_dim].
        """
        x = self.x_err.reshape(-1, self.n).astype(np.float64)
        g = np.concatenate([self.prompt.reshape(-1, self.token_dim), self.target.reshape(-1, self.token_dim)])
        g = g.astype(np.float64)
        x_asinh = np.maximum(np.median(np.abs(x), axis=0), 1e-12)
        g_asinh = np.zeros(self.token_dim)
        g_asinh[:self.m] = np.maximum(np.median(np.abs(g[:, :self.m]), axis=0), 1e-12)
        xc = np.arcsinh(x / x_asinh)
        gc = np.where(g_asinh > 0, np.arcsinh(g / np.where(g_asinh > 0, g_asinh, 1.0)), g)
        return dict(x_mean=xc.mean(0), x_std=xc.std(0), g_mean=gc.mean(0), g_std=gc.std(0), x_asinh=x_asinh,
                    g_asinh=g_asinh)


def tokens_from_gains(k: np.ndarray, K: np.ndarray) -> np.ndarray:
    """k [N, T, m], K [N, T, m, n] -> tokens [N, T, m*(1+n)] (``[k | K row-major]`` per step)."""
    N, T, m = k.shape
    return np.concatenate([k, K.reshape(N, T, -1)], axis=2)


def task_fingerprint(meta: dict) -> str | None:
    """The fingerprint of the task robot a sidecar's data was collected on (None: a built-in system)."""
    return (meta.get("task") or {}).get("fingerprint")


def load_dataset(path, prompt_len: int, system: str | None = None, max_samples: int | None = None,
                 seed: int = 0, fingerprint: str | None = None) -> GainDataset:
    """Load ``path`` (npz) and build inputs for prompt length ``prompt_len``.

    ``system`` given: the sidecar must name that system and, for a task robot, the task of
    ``fingerprint`` (None: a built-in system's data, no task).
    ``max_samples`` keeps a deterministic random subset (from ``seed``) of the rows.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"no data file at {path}")
    meta = read_sidecar(path)
    if system is not None and meta.get("system") not in (None, system):
        raise DatasetError(f"data {path} was collected for system '{meta.get('system')}', not '{system}'")
    got = task_fingerprint(meta)
    if system is not None and meta.get("system") is not None and got != fingerprint:
        have = f"task fingerprint {got[:12]}… ({meta['task'].get('path')})" if got else "a built-in system"
        want = f"this robot's task, fingerprint {fingerprint[:12]}…" if fingerprint else "a built-in system"
        raise DatasetError(f"data {path} was collected for {have}, not for {want}: collect it for this robot "
                           "(quattro collect --system)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [key for key in REQUIRED if key not in z.files]
            if missing:
                raise DatasetError(f"data {path} lacks arrays {missing} (has {z.files})")
            start_id = np.asarray(z["start_id"]).astype(np.int64).reshape(-1)
            N = start_id.shape[0]
            idx = None
            if max_samples is not None and max_samples < N:
                idx = np.sort(np.random.default_rng(seed).choice(N, size=max_samples, replace=False))
            take = (lambda a: a[idx]) if idx is not None else (lambda a: a)
            X = take(z["X"]).astype(np.float32)
            ref = take(z["ref"]).astype(np.float32)
            k = take(z["k"]).astype(np.float32)
            K = take(z["K"]).astype(np.float32)
            start_id = take(start_id)
    except DatasetError:
        raise
    except Exception as exc:  # zipfile / numpy errors on a damaged file
        raise DatasetError(f"cannot read data {path}: {exc}") from exc

    if X.ndim != 3 or ref.shape != X.shape:
        raise DatasetError(f"X {X.shape} and ref {ref.shape} must both be [N, T+1, n]")
    N, T1, n = X.shape
    T = T1 - 1
    if k.ndim != 3 or k.shape[:2] != (N, T):
        raise DatasetError(f"k has shape {k.shape}, expected [N={N}, T={T}, m]")
    m = k.shape[2]
    if K.shape != (N, T, m, n):
        raise DatasetError(f"K has shape {K.shape}, expected {(N, T, m, n)}")
    if start_id.shape != (N,):
        raise DatasetError(f"start_id has shape {start_id.shape}, expected ({N},)")
    for key, want in (("horizon", T), ("n", n), ("m", m)):
        if key in meta and meta[key] is not None and int(meta[key]) != want:
            raise DatasetError(f"data sidecar says {key}={meta[key]} but the arrays have {key}={want}")
    if not 1 <= prompt_len < T:
        raise DatasetError(f"prompt length {prompt_len} must be in [1, {T - 1}] for horizon {T}")
    finite = np.isfinite(X).all(axis=(1, 2)) & np.isfinite(ref).all(axis=(1, 2)) \
        & np.isfinite(k).all(axis=(1, 2)) & np.isfinite(K).all(axis=(1, 2, 3))
    if not finite.all():
        keep = np.flatnonzero(finite)
        X, ref, k, K, start_id = X[keep], ref[keep], k[keep], K[keep], start_id[keep]
        meta = {**meta, "dropped_non_finite": int((~finite).sum())}

    tokens = tokens_from_gains(k, K)
    del k, K
    x_err = X - ref
    del X, ref
    p = prompt_len
    return GainDataset(x_err=np.ascontiguousarray(x_err), prompt=np.ascontiguousarray(tokens[:, T - p:]),
                       target=np.ascontiguousarray(tokens[:, : T - p]), start_id=start_id, n=n, m=m, horizon=T,
                       prompt_len=p, meta=meta)


def load_datasets(paths, prompt_len: int, system: str | None = None, max_samples: int | None = None,
                  seed: int = 0, fingerprint: str | None = None) -> GainDataset:
    """``load_dataset`` of one path, or of several concatenated (e.g. exact iLQR's data and a DAgger
    set driven by iLQR-TF). The files must agree on system, task, horizon, dt, n and m; each file's
    starts keep their own ids (offset past the previous file's), so a split by start never puts
    one episode in both parts. ``max_samples`` then keeps a random subset of all rows (from ``seed``).
    The meta is the one file's sidecar, or the shared keys with ``files``: every sidecar.
    """
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    if not paths:
        raise DatasetError("no data file given")
    if len(paths) == 1:
        return load_dataset(paths[0], prompt_len, system, max_samples, seed, fingerprint)
    parts = [load_dataset(p, prompt_len, system, fingerprint=fingerprint) for p in paths]
    first = parts[0]
    for path, part in zip(paths[1:], parts[1:]):
        for key in ("system", "horizon", "dt", "n", "m"):
            if part.meta.get(key, first.meta.get(key)) != first.meta.get(key, part.meta.get(key)):
                raise DatasetError(f"data {path} has {key}={part.meta.get(key)}, but {paths[0]} has "
                                   f"{key}={first.meta.get(key)}")
        if task_fingerprint(part.meta) != task_fingerprint(first.meta):
            raise DatasetError(f"data {path} has task fingerprint {task_fingerprint(part.meta)}, but {paths[0]} "
                               f"has {task_fingerprint(first.meta)}")
    offsets = np.cumsum([0] + [int(p.start_id.max()) + 1 for p in parts[:-1]])
    start_id = np.concatenate([p.start_id + off for p, off in zip(parts, offsets)])
    files = [{"path": str(path), **p.meta} for path, p in zip(paths, parts)]
    meta = {**{key: first.meta.get(key) for key in ("system", "task", "horizon", "dt", "n", "m")},
            "samples": int(start_id.size), "files": files}
    data = GainDataset(np.concatenate([p.x_err for p in parts]), np.concatenate([p.prompt for p in parts]),
                       np.concatenate([p.target for p in parts]), start_id, first.n, first.m, first.horizon,
                       first.prompt_len, meta)
    del parts
    if max_samples is not None and max_samples < len(data):
        data = data.subset(np.sort(np.random.default_rng(seed).choice(len(data), size=max_samples, replace=False)))
    return data


def split_by_start(start_id: np.ndarray, val_fraction: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, val), split by ``start_id`` so no episode lands in both. Deterministic in ``seed``."""
    start_id = np.asarray(start_id)
    ids = np.unique(start_id)
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    n_val = int(round(val_fraction * len(ids)))
    if val_fraction > 0 and len(ids) >= 2:
        n_val = min(max(n_val, 1), len(ids) - 1)
    else:
        n_val = 0
    perm = np.random.default_rng(seed).permutation(ids)
    is_val = np.isin(start_id, perm[:n_val])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)
