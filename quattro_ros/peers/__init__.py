"""Peer solvers on our MPC problems, for ``quattro bench peers``: an optional extra
(``pip install -e '.[peers]'``), outside the control core.

Each peer family is one module translating ``problem.OCP`` into the tool's own form:
``qp`` (the linearized QP, OSQP directly and CVXPY with four solvers), ``crocoddyl_ocp``
(BoxFDDP on Pinocchio models), ``casadi_nmpc`` (multiple shooting with IPOPT or Fatrop);
``crocoddyl_arm`` puts a task robot's arm (the pusher reach, from its MJCF) in Crocoddyl with
Crocoddyl's own models only (``quattro bench peers --systems robots/pusher_reach.yaml``).
"""
from __future__ import annotations

from importlib import import_module

# Peer name -> the Python modules it needs.
REQUIRES = {
    "osqp": ("osqp",),
    "cvxpy-osqp": ("cvxpy", "osqp"),
    "cvxpy-ecos": ("cvxpy", "ecos"),
    "cvxpy-scs": ("cvxpy", "scs"),
    "cvxpy-clarabel": ("cvxpy", "clarabel"),
    "crocoddyl": ("crocoddyl", "pinocchio"),
    "casadi-ipopt": ("casadi",),
    "casadi-fatrop": ("casadi",),
}
PEERS = tuple(REQUIRES)


def missing(name: str) -> list[str]:
    """The modules peer ``name`` needs that cannot be imported here (empty: it can run)."""
    out = []
    for mod in REQUIRES[name]:
        try:
            import_module(mod)
        except ImportError:
            out.append(mod)
    return out
