"""The table of compiled continuous models, by integer system id.

The integrator kernels call ``continuous`` / ``continuous_jacobian`` with a
system id instead of taking the model functions as arguments: numba caches a
kernel's specializations in one index per kernel, and an index whose keys
hold function objects cannot be written back from a process where one of
those functions was never loaded. An integer key caches cleanly. Adding a
system is one id and one branch in each function here.

numba's cache keys a kernel on its own file only: after editing a model's
``dynamics`` or ``jacobian``, delete quattro_ros/systems/__pycache__ or the
integrator kernels keep the compiled old model.
"""
import numba as nb

from . import cartpole, quadrotor

SYSTEM_IDS = {"cartpole": 0, "quadrotor": 1}


@nb.njit(cache=True)
def continuous(sid, x, u, p, out):
    """xdot = f(x, u) of system ``sid`` into ``out``."""
    if sid == 0:
        cartpole.dynamics(x, u, p, out)
    else:
        quadrotor.dynamics(x, u, p, out)


@nb.njit(cache=True)
def continuous_jacobian(sid, x, u, p, out, fx, fu):
    """xdot into ``out`` and df/dx, df/du of system ``sid`` (only the structurally
    non-zero entries are written): the RK4 chain rule needs both at every stage."""
    if sid == 0:
        cartpole.jacobian(x, u, p, out, fx, fu)
    else:
        quadrotor.jacobian(x, u, p, out, fx, fu)
