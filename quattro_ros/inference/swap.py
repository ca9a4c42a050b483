"""Loading a new predictor configuration while the controller keeps solving with the old one.

A node asks for a configuration (``request``); a worker thread builds it with the ``load``
callable; the control loop picks the finished result up between two solves (``take``), so a
solve never sees a half-built predictor and never waits for one. A newer request supersedes an
older one still loading: the older result is discarded when it arrives, never applied.

:class:`PredictorSwap` is that cycle for an ``MPCController``: each configuration's predictor is built
and probed once off the control loop, swapped in between two solves, and a load that fails leaves
exact iLQR in charge with the reason kept for the diagnostics.
"""
from __future__ import annotations

import threading

import numpy as np

from quattro_ros.control.predictor import NoModelError


class BackgroundLoader:
    """``load(config) -> result`` runs on a worker thread and must not raise; ``discard(result)``
    releases a superseded result (e.g. closes its predictor)."""

    def __init__(self, load, discard=lambda result: None):
        self._load, self._discard = load, discard
        self._lock = threading.Lock()
        self._generation = 0
        self._ready = None
        self._loading: str | None = None

    @property
    def loading(self) -> str | None:
        """The description of the configuration being loaded, or None."""
        return self._loading

    def request(self, config, description: str = "") -> threading.Thread:
        with self._lock:
            self._generation += 1
            generation = self._generation
            self._loading = description or str(config)

        def work():
            result = self._load(config)
            with self._lock:
                superseded = generation != self._generation
                if not superseded:
                    if self._ready is not None:       # never taken, and older than this one
                        self._discard(self._ready)
                    self._ready, self._loading = result, None
            if superseded:
                self._discard(result)

        thread = threading.Thread(target=work, name="predictor-loader", daemon=True)
        thread.start()
        return thread

    def take(self):
        """The newest finished result (once), or None."""
        if self._ready is None:                       # the common case: no lock taken
            return None
        with self._lock:
            result, self._ready = self._ready, None
        return result


def close_predictor(predictor) -> None:
    if predictor is not None and hasattr(predictor, "close"):
        try:
            predictor.close()
        except Exception:  # noqa: BLE001 - a backend that fails to close must not stop the node
            pass


class PredictorSwap:
    """The predictor of a running ``MPCController``: loaded (built, then probed) on a worker thread,
    swapped in between two solves, and exact iLQR in charge whenever a load fails.

    ``build(config, settings) -> predictor`` builds the predictor a configuration asks for (a dict
    with at least ``solver``) or raises; ``describe(config)`` names it; ``log`` gets what changed.
    """

    def __init__(self, mpc, build, describe, log):
        self.mpc, self._build, self._describe, self._log = mpc, build, describe, log
        self.loader = BackgroundLoader(self.load, discard=lambda result: close_predictor(result[0]))
        self.status, self.error = "exact iLQR", ""
        self.swaps = self.load_failures = 0

    def load(self, config: dict):
        """(predictor or None, solver to run, description, error): never raises."""
        desc = self._describe(config)
        if config["solver"] == "ilqr":
            return None, "ilqr", desc, ""
        settings = self.mpc.settings.replace(solver="ilqr_tf")
        try:
            predictor = self._build(config, settings)
            # Its first (slow) call happens here, not on a control period. Zero inputs of the
            # protocol's shapes: no dynamics model, so nothing is compiled under the GIL meanwhile.
            T, p, n, m = settings.horizon, settings.prompt_len, self.mpc.system.n, self.mpc.system.m
            predictor.predict(np.zeros((T + 1, n)), np.zeros((p, m * (1 + n))))
        except NoModelError as exc:   # a task robot not trained for yet: the message says how to train one
            return None, "ilqr", desc, str(exc)
        except Exception as exc:  # noqa: BLE001 - any failure leaves exact iLQR in charge
            return None, "ilqr", desc, f"{desc} unavailable ({type(exc).__name__}: {exc}); running exact iLQR"
        return predictor, "ilqr_tf", desc, ""

    def apply(self, result, initial: bool = False) -> None:
        """Put a ``load`` result in charge (the old predictor is closed); a failed one leaves exact iLQR."""
        predictor, solver, desc, error = result
        old = self.mpc.predictor
        self.mpc.set_predictor(predictor)
        self.mpc.set_settings(self.mpc.settings.replace(solver=solver))
        if old is not predictor:
            close_predictor(old)
        if error:
            self.load_failures += 1
            self.status, self.error = "exact iLQR (fallback)", error
            self._log.warning(error)
        else:
            self.status, self.error = desc, ""
            if not initial:
                self._log.info(f"now solving with {desc}")
        if not initial:
            self.swaps += 1

    def swap_if_ready(self) -> None:
        """Between two solves: the newest finished load, if any, takes over."""
        result = self.loader.take()
        if result is not None:
            self.apply(result)
