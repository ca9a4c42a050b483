"""The output blender: one law for ``BlendPolicy`` (``quattro sim --controller blend``) and ``blender_node``."""
from __future__ import annotations

import numpy as np

from ..systems.base import System
from .lqr import blend, blend_weight


class OutputBlend:
    """u = clip(w u_mpc + (1 - w) u_lqr, u_min, u_max), w = ``blend_weight(J, eps_low, eps_high)`` from the
    MPC's cost J; without an MPC command (None) LQR acts alone, w = 0."""

    def __init__(self, u_min, u_max, eps_low: float, eps_high: float):
        self.u_min, self.u_max = np.asarray(u_min), np.asarray(u_max)
        self.eps = (eps_low, eps_high)

    @staticmethod
    def thresholds(system: System, eps_low: float | None = None, eps_high: float | None = None):
        """(eps_low, eps_high), None standing for the system's own (``System.blend_thresholds``);
        ValueError unless 0 <= low < high."""
        own_lo, own_hi = system.blend_thresholds
        lo, hi = (own_lo if eps_low is None else eps_low), (own_hi if eps_high is None else eps_high)
        blend_weight(0.0, lo, hi)
        return lo, hi

    @classmethod
    def for_system(cls, system: System, eps_low: float | None = None, eps_high: float | None = None):
        return cls(system.u_min, system.u_max, *cls.thresholds(system, eps_low, eps_high))

    @property
    def eps(self) -> tuple[float, float]:
        return self._eps

    @eps.setter
    def eps(self, value) -> None:
        lo, hi = value
        blend_weight(0.0, lo, hi)            # validates the thresholds now, not mid-run
        self._eps = (lo, hi)

    def weight(self, J: float) -> float:
        return blend_weight(J, *self._eps)

    def __call__(self, u_mpc, u_lqr, J: float):
        """(u, w) for the MPC's command ``u_mpc`` (or None) and cost ``J``, and LQR's ``u_lqr``."""
        if u_mpc is None:
            return u_lqr, 0.0
        w = self.weight(J)
        return np.clip(blend(u_mpc, u_lqr, w), self.u_min, self.u_max), w
