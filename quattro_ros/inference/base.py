"""Shared input validation and buffers for the gain-predictor backends."""
from __future__ import annotations

import numpy as np

from quattro_ros.control.predictor import PredictorError


class PredictorBase:
    """Holds the model dimensions and float32 input buffers; validates inputs and outputs.

    Subclasses set ``name`` and implement ``_run() -> np.ndarray [T-p, token_dim]``
    reading ``self._x`` [1, T+1, n] and ``self._p`` [1, p, token_dim].
    """

    name = "base"

    def _setup_dims(self, n: int, m: int, horizon: int, prompt_len: int, x_buf=None, p_buf=None) -> None:
        self.n, self.m, self.horizon, self.prompt_len = int(n), int(m), int(horizon), int(prompt_len)
        self.token_dim = self.m * (1 + self.n)
        self.x_shape = (self.horizon + 1, self.n)
        self.p_shape = (self.prompt_len, self.token_dim)
        self.out_shape = (self.horizon - self.prompt_len, self.token_dim)
        self._x = x_buf if x_buf is not None else np.zeros((1, *self.x_shape), np.float32)
        self._p = p_buf if p_buf is not None else np.zeros((1, *self.p_shape), np.float32)
        self.calls = 0
        self.failures = 0

    def _load_inputs(self, x_err, prompt_gains) -> None:
        for label, value, shape, buf in (("x_err", x_err, self.x_shape, self._x),
                                         ("prompt_gains", prompt_gains, self.p_shape, self._p)):
            arr = np.asarray(value)
            if arr.shape != shape:
                raise PredictorError(f"{self.name} backend: {label} must have shape {list(shape)}, "
                                     f"got {list(arr.shape)}")
            if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
                raise PredictorError(f"{self.name} backend: {label} must be real numbers, got dtype {arr.dtype}")
            with np.errstate(over="ignore", invalid="ignore"):
                np.copyto(buf[0], arr, casting="unsafe")
            if not np.isfinite(buf).all():
                bad = np.argwhere(~np.isfinite(buf[0]))[:5].tolist()
                raise PredictorError(f"{self.name} backend: {label} has non-finite values (as float32) at {bad}")

    def _check_output(self, out) -> np.ndarray:
        out = np.asarray(out)
        if out.shape != self.out_shape:
            raise PredictorError(f"{self.name} backend: model returned shape {list(out.shape)}, "
                                 f"expected {list(self.out_shape)}")
        if not np.isfinite(out).all():
            raise PredictorError(f"{self.name} backend: model returned {int((~np.isfinite(out)).sum())} "
                                 "non-finite gain values")
        return out.astype(np.float64)  # a fresh array the caller may keep

    def predict(self, x_err, prompt_gains) -> np.ndarray:
        """x_err [T+1, n], prompt_gains [p, m*(1+n)] -> gains [T-p, m*(1+n)] (float64, time order)."""
        self.calls += 1
        try:
            self._load_inputs(x_err, prompt_gains)
            return self._check_output(self._run())
        except PredictorError:
            self.failures += 1
            raise
        except Exception as exc:  # anything the runtime raises becomes a PredictorError
            self.failures += 1
            raise PredictorError(f"{self.name} backend failed: {type(exc).__name__}: {exc}") from exc

    def _run(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def dims(self) -> dict:
        return dict(n=self.n, m=self.m, horizon=self.horizon, prompt_len=self.prompt_len, token_dim=self.token_dim)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def load_model(label: str, model_path=None, model=None, expect=None, error=PredictorError):
    """(model in eval mode with frozen weights, card) from a checkpoint path or a model object.

    A checkpoint is loaded without executing code and checked against ``expect``;
    a model object is checked the same way (except for the system and its task, which it
    does not know). Failures raise ``error`` with the checkpoint's own message.
    """
    from quattro_ros.network.checkpoint import CheckpointError, check_expectations, load_checkpoint
    if model is None:
        if model_path is None:
            raise error(f"{label} backend: give model_path or model")
        try:
            model, card = load_checkpoint(model_path, expect=expect)
        except CheckpointError as exc:
            raise error(str(exc)) from exc
    else:
        card = {"system": getattr(model, "system", None), "horizon": model.horizon,
                "prompt_len": model.prompt_len, "n": model.n, "m": model.m, "architecture": model.config()}
        try:
            unknown = ("system", "task_fingerprint", "task_file")
            check_expectations(card, {k: v for k, v in (expect or {}).items() if k not in unknown}, where="model")
        except CheckpointError as exc:
            raise error(str(exc)) from exc
    model = model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model, card
