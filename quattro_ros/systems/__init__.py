"""Systems (cart-pole, quadrotor) and the derivative providers that fit them.

``SYSTEMS`` is the registry: each name is a module of this package whose
``make_system()`` returns its ``System`` description (sizes, limits, costs, start
state, control period, horizon, prompt length, blend thresholds); everything
else reads the list and the descriptions from here.

``get_system(name)`` returns a ``System``; ``make_model(system, derivatives)``
returns the ``DynamicsModel`` the solver runs on: ``analytic`` (numba, exact
Jacobians of the discrete step) or ``fd`` (central differences of the same
step, treated as a black box). The MuJoCo provider needs MuJoCo, which this
floor never imports: ``quattro_ros.assembly.make_model`` adds it as ``mujoco``.
"""
from __future__ import annotations

from importlib import import_module

from .analytic import AnalyticModel
from .base import DynamicsModel, InputError, QuadraticCost, System, check_vector
from .finite_difference import FD_SCHEMES, FiniteDifferenceModel, check_fd_scheme

SYSTEMS = ("cartpole", "quadrotor")
DERIVATIVES = ("analytic", "fd")


def get_system(name: str) -> System:
    """A fresh description of the registered system ``name``."""
    if name not in SYSTEMS:
        raise InputError(f"unknown system {name!r}; choose one of {', '.join(SYSTEMS)} "
                         "or give the path of a task file (*.yaml)")
    return import_module(f"{__name__}.{name}").make_system()


def analytic_model(system: System, integrator: str | None = None) -> AnalyticModel:
    return AnalyticModel(system.name, system.params, system.n, system.m, system.dt,
                         integrator or system.integrator)


def make_model(system: System, derivatives: str = "analytic", integrator: str | None = None,
               fd_scheme: str = "centered") -> DynamicsModel:
    """The dynamics model for ``derivatives`` in ``DERIVATIVES`` (``analytic``, ``fd``);
    ``fd_scheme`` (``FD_SCHEMES``) is how ``fd`` differentiates."""
    centered = check_fd_scheme(fd_scheme)
    if derivatives == "analytic":
        return analytic_model(system, integrator)
    if derivatives == "fd":
        return FiniteDifferenceModel(analytic_model(system, integrator).step, system.n, system.m, system.dt,
                                     centered=centered)
    raise InputError(f"unknown derivative provider {derivatives!r}; choose one of {', '.join(DERIVATIVES)} "
                     "(MuJoCo's derivatives: quattro_ros.assembly.make_model(system, 'mujoco'))")


__all__ = ["AnalyticModel", "DynamicsModel", "FiniteDifferenceModel", "InputError", "QuadraticCost", "System",
           "check_vector", "check_fd_scheme", "get_system", "make_model", "analytic_model", "SYSTEMS", "DERIVATIVES",
           "FD_SCHEMES"]
