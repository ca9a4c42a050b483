"""The x-y path of quadrotor tracking runs against their reference, for ``quattro sim --plot``
and ``quattro bench tracking``."""
from __future__ import annotations

import numpy as np


def xy_paths(run) -> tuple[np.ndarray, np.ndarray]:
    """(flown [N, 2], reference [N, 2]): world x and y (m) of a ``ClosedLoopRun`` at its control instants."""
    if run.X.shape[1] < 2 or run.Xref.shape != run.X.shape:
        raise ValueError(f"an x-y path needs states with x, y first and a reference of the same shape, got "
                         f"X {run.X.shape} and Xref {run.Xref.shape}")
    return run.X[:, :2].copy(), run.Xref[:, :2].copy()


def draw_xy(ax, runs: dict) -> None:
    """The reference (of the first run: all share it) and each labelled run's flown path on ``ax``."""
    reference = xy_paths(next(iter(runs.values())))[1]
    ax.plot(reference[:, 0], reference[:, 1], "k--", lw=1.5, label="reference")
    for label, run in runs.items():
        flown = xy_paths(run)[0]
        ax.plot(flown[:, 0], flown[:, 1], lw=1.0, label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
