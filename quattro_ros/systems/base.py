"""The surface every system and every derivative provider shares.

Notation (fixed once for the whole package):
    n, m      state and input sizes
    T         horizon length (number of inputs)
    x  [n]    a state,        X [T+1, n] a state trajectory
    u  [m]    an input,       U [T, m]   an input sequence
    A  [T, n, n], B [T, n, m]  Jacobians of the *discrete* step x' = f(x, u)

A ``DynamicsModel`` answers "where do I go" (``step``, ``rollout``,
``rollout_feedback``) and "what are the derivatives there" (``linearize``).
Solvers only talk to this interface, so analytic Jacobians, finite
differences of any black-box step and MuJoCo's ``mjd_transitionFD`` are
interchangeable.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


class InputError(ValueError):
    """A state, input or setting had the wrong size, type or a non-finite value."""


def check_vector(name: str, value, size: int) -> np.ndarray:
    """Return ``value`` as a float64 vector of ``size`` or raise ``InputError`` saying why."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a vector of {size} numbers, got {value!r}") from exc
    if arr.ndim != 1 or arr.shape[0] != size:
        raise InputError(f"{name} must have {size} elements, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = [i for i in range(size) if not np.isfinite(arr[i])]
        raise InputError(f"{name} has non-finite values at indices {bad}: {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class QuadraticCost:
    """J = sum_t 1/2 |x_t - r_t|^2_Q + 1/2 |u_t - u_ref|^2_R  +  1/2 |x_T - r_T|^2_Qf."""

    Q: np.ndarray   # [n, n]
    R: np.ndarray   # [m, m]
    Qf: np.ndarray  # [n, n]


class DynamicsModel(ABC):
    """A discrete-time model x' = f(x, u) with its Jacobians.

    Subclasses must implement ``step`` and ``linearize``; ``rollout`` and
    ``rollout_feedback`` have plain-Python defaults that fast models override.
    """

    n: int
    m: int
    dt: float

    @abstractmethod
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One discrete step: x [n], u [m] -> x' [n]."""

    @abstractmethod
    def linearize(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians along a trajectory: X [N, n], U [N, m] -> A [N, n, n], B [N, n, m].

        Row i of X pairs with row i of U (pass ``X[:-1]`` for a full horizon).
        """

    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Open-loop rollout: x0 [n], U [T, m] -> X [T+1, n]."""
        X = np.empty((U.shape[0] + 1, self.n))
        X[0] = x0
        for t in range(U.shape[0]):
            X[t + 1] = self.step(X[t], U[t])
        return X

    def rollout_feedback(self, Xbar, Ubar, k, K, alpha, u_min, u_max):
        """Closed-loop rollout of the iLQR forward pass.

        u_t = clip(Ubar_t + alpha k_t + K_t (x_t - Xbar_t), u_min, u_max),
        x_{t+1} = f(x_t, u_t), from x_0 = Xbar_0. Returns X [T+1, n], U [T, m].
        """
        T = Ubar.shape[0]
        X = np.empty_like(Xbar)
        U = np.empty_like(Ubar)
        X[0] = Xbar[0]
        for t in range(T):
            U[t] = np.clip(Ubar[t] + alpha * k[t] + K[t] @ (X[t] - Xbar[t]), u_min, u_max)
            X[t + 1] = self.step(X[t], U[t])
        return X, U


# The blend law's (eps_low, eps_high) on the MPC's optimized cost J: the paper's, for both systems, and a
# task file's unless its blend: says otherwise (docs/reference.md).
BLEND_THRESHOLDS = (0.05, 1.0)


@dataclass
class System:
    """One robot's description: the plant, its MPC problem and the facts everyone reads.

    A system is a module of this package with ``make_system()``, listed in
    ``SYSTEMS`` (``quattro_ros.systems``); its continuous dynamics are compiled
    through ``kernels`` with ``params``. ``make_model(system, derivatives)`` gives
    the ``DynamicsModel`` a solver runs on.
    """

    name: str
    n: int
    m: int
    dt: float                     # model step (s): the MPC's horizon is sampled at this step
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    u_min: np.ndarray
    u_max: np.ndarray
    cost: QuadraticCost
    x_goal: np.ndarray
    u_goal: np.ndarray
    params: np.ndarray            # the compiled model's parameter vector (see the system's module)
    start: np.ndarray             # default start state of the simulator, ``quattro sim`` and the benches
    control_period: float         # s between MPC solves in closed loop (the command is held between)
    scenario_s: float             # length of the paper's closed-loop scenario (data collection, bench mpc)
    default_horizon: int
    default_prompt_len: int
    blend_thresholds: tuple[float, float]  # (eps_low, eps_high) on the MPC's optimized cost J
    lqr_cost: QuadraticCost | None = None  # the LQR fallback's weights; None: those of ``cost``
    integrator: str = "rk4"
    # A generic success rule (task robots): the state's distance to the goal below ``success_tol``
    # over the last ``success_hold_s`` seconds. None: the system's own rule (``control.metrics``).
    success_tol: float | None = None
    success_hold_s: float = 1.0

    def __post_init__(self):
        if self.lqr_cost is None:
            self.lqr_cost = self.cost

    def check_state(self, x, name: str = "state") -> np.ndarray:
        return check_vector(f"{self.name} {name}", x, self.n)

    def check_input(self, u, name: str = "command") -> np.ndarray:
        return check_vector(f"{self.name} {name}", u, self.m)
