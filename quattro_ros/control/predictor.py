"""The seam between the exact solver and anything that predicts gains.

A gain token for one time step is ``[k | K row-major]`` of size ``m * (1 + n)``.
A predictor maps the state error along the nominal trajectory and the exact
gains of the last ``p`` steps (the prompt) to the gains of the first ``T - p``:

    predict(x_err [T+1, n], prompt_gains [p, m*(1+n)]) -> gains [T-p, m*(1+n)]

with rows in time order (row 0 is step 0). The control core knows nothing
more about predictors than this protocol.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


class PredictorError(RuntimeError):
    """A predictor could not produce gains (it raised, timed out or returned garbage)."""


class NoModelError(PredictorError):
    """A task robot has no trained model at the path asked for: its message is the whole story."""


@runtime_checkable
class GainPredictor(Protocol):
    name: str

    def predict(self, x_err: np.ndarray, prompt_gains: np.ndarray) -> np.ndarray: ...


def gains_to_tokens(k: np.ndarray, K: np.ndarray) -> np.ndarray:
    """k [N, m], K [N, m, n] -> tokens [N, m*(1+n)]."""
    N, m = k.shape
    return np.concatenate([k, K.reshape(N, -1)], axis=1)


def tokens_to_gains(tokens: np.ndarray, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """tokens [N, m*(1+n)] -> k [N, m], K [N, m, n]."""
    tokens = np.asarray(tokens)
    if tokens.ndim != 2 or tokens.shape[1] != m * (1 + n):
        raise PredictorError(f"gain tokens must have shape [N, {m * (1 + n)}], got {tokens.shape}")
    return tokens[:, :m].copy(), tokens[:, m:].reshape(-1, m, n).copy()
