"""Loading a new predictor configuration while the controller keeps solving with the old one.

A node asks for a configuration (``request``); a worker thread builds it with the ``load``
callable; the control loop picks the finished result up between two solves (``take``), so a
solve never sees a half-built predictor and never waits for one. A newer request supersedes an
older one still loading: the older result is discarded when it arrives, never applied.
"""
from __future__ import annotations

import threading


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
