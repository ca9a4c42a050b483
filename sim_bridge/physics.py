"""``Physics``: the simulated plant, one shipped MJCF seen through our state vector.

    sim = Physics("quadrotor")          # sim timestep from the MJCF (0.001 s) unless given
    sim.reset(x0)                       # x0 [n] in our coordinates, ctrl = 0, time = 0
    clipped = sim.apply(u)              # u [m], clipped to the actuators' ctrlrange
    sim.step(20)                        # 20 MuJoCo steps with that command held
    x = sim.state()                     # x [n]

State conventions are those of ``quattro_ros.systems`` (see ``sim_bridge.state_maps``);
``state()`` returns canonical Euler angles (roll, yaw in [-pi, pi], pitch in
[-pi/2, pi/2]) unless a ``ref`` state is given to unwrap against.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from quattro_ros.paths import mjcf_path
from quattro_ros.systems.base import InputError, check_vector

from .state_maps import state_map
from .task import TaskSystem


def model_and_map(system):
    """(a fresh ``MjModel``, its state map) for a shipped system's name or ``System``, or a task robot."""
    if isinstance(system, TaskSystem):
        model = system.compile()
        return model, system.state_map(model)
    name = system if isinstance(system, str) else system.name
    return load_model(name), state_map(name)


def load_model(system_name: str) -> mujoco.MjModel:
    """A fresh ``MjModel`` compiled from the shipped MJCF of ``system_name``."""
    smap = state_map(system_name)   # rejects unknown names with the list of known ones
    model = mujoco.MjModel.from_xml_path(str(mjcf_path(system_name)))
    if (model.nq, model.nv) != (smap.nq, smap.nv):
        raise ValueError(f"{system_name} MJCF has nq={model.nq}, nv={model.nv}; "
                         f"the state map expects nq={smap.nq}, nv={smap.nv}")
    return model


def ctrl_limits(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """``u_min, u_max [nu]`` from the actuators' ctrlrange (+-inf where not limited)."""
    limited = model.actuator_ctrllimited.astype(bool)
    lo = np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf)
    hi = np.where(limited, model.actuator_ctrlrange[:, 1], np.inf)
    return lo, hi


class Physics:
    """A MuJoCo simulation of ``cartpole``, ``quadrotor`` (a name or ``System``) or a task robot
    (``TaskSystem``) with our state and command vectors.

    Attributes: ``model``, ``data`` (MuJoCo's), ``n``, ``m`` (state and command sizes),
    ``u_min``, ``u_max`` [m] (the ctrlrange), ``last_clipped`` (whether the last
    ``apply`` had to clip).
    """

    def __init__(self, system, timestep: float | None = None):
        self.system_name = system if isinstance(system, str) else system.name
        self.model, self.map = model_and_map(system)
        if timestep is not None:
            if not (isinstance(timestep, (int, float)) and math.isfinite(timestep) and timestep > 0):
                raise InputError(f"timestep must be a positive number of seconds, got {timestep!r}")
            self.model.opt.timestep = float(timestep)
        self.data = mujoco.MjData(self.model)
        self.n = self.map.n
        self.m = self.model.nu
        self.u_min, self.u_max = ctrl_limits(self.model)
        self.last_clipped = False
        self._x = np.zeros(self.n)
        self.reset(self._x)

    @property
    def time(self) -> float:
        """Simulated time in s since the last ``reset``."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """MuJoCo's step length in s."""
        return float(self.model.opt.timestep)

    def reset(self, x) -> None:
        """Put the plant at state ``x [n]`` with zero command and time 0."""
        x = check_vector(f"{self.system_name} state", x, self.n)
        mujoco.mj_resetData(self.model, self.data)
        self.map.to_mj(x, self.data.qpos, self.data.qvel)
        self.last_clipped = False
        mujoco.mj_forward(self.model, self.data)

    def state(self, out: np.ndarray | None = None, ref=None) -> np.ndarray:
        """The current state ``[n]``, written into ``out`` if given (no allocation).

        ``ref [n]``: return the Euler angles nearest to ``ref``'s instead of the canonical ones.
        """
        if out is None:
            out = np.empty(self.n)
        return self.map.from_mj(self.data.qpos, self.data.qvel, out, ref)

    def apply(self, u) -> bool:
        """Set the command ``u [m]`` held over the next steps; returns True if it was clipped.

        Raises ``InputError`` for a wrong size or a non-finite entry. Out-of-range entries
        are clipped to ``[u_min, u_max]`` (the actuators' ctrlrange), as a real driver would.
        """
        u = check_vector(f"{self.system_name} command", u, self.m)
        ctrl = self.data.ctrl
        np.clip(u, self.u_min, self.u_max, out=ctrl)
        self.last_clipped = not np.array_equal(ctrl, u)
        return self.last_clipped

    def step(self, n_steps: int = 1) -> None:
        """Advance ``n_steps`` MuJoCo steps holding the current command."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
            raise InputError(f"n_steps must be a positive integer, got {n_steps!r}")
        mujoco.mj_step(self.model, self.data, int(n_steps))

    @property
    def diverged(self) -> bool:
        """Whether MuJoCo found the simulation unstable since the last ``reset`` (a NaN, Inf or huge
        position, velocity or acceleration): it then resets the state to the model's ``qpos0`` by itself, so the state that
        follows says nothing about the run."""
        w = self.data.warning
        return any(w[int(k)].number > 0 for k in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                                  mujoco.mjtWarning.mjWARN_BADQACC))

    def __repr__(self) -> str:
        return (f"Physics({self.system_name!r}, timestep={self.timestep}, n={self.n}, m={self.m}, "
                f"t={self.time:.4f})")
