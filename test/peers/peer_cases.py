"""Shared small problems for the peer tests: short horizons, tight tolerances."""
import numpy as np

from quattro_ros.peers.problem import OCP
from quattro_ros.systems import get_system
from quattro_ros.assembly.factory import make_mpc

STARTS = {"cartpole": np.array([0.2, 0.0, 0.3, 0.0]),
          "quadrotor": np.array([0.1, -0.1, 0.4, 0.0, 0.0, 0.0, 0.1, -0.05, 0.2, 0.0, 0.0, 0.0])}


def tiny(system_name: str, horizon: int = 6):
    """(mpc, ocp) of a short horizon, iLQR converged tightly."""
    mpc, _ = make_mpc(get_system(system_name), "ilqr", horizon=horizon, prompt_len=1, max_iterations=100,
                      tolerance=1e-10, tolerance_abs=1e-12)
    return mpc, OCP.from_mpc(mpc)

