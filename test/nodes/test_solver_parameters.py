"""mpc_node's solver parameters reach the running controller, at start and while it runs (DDS, in process)."""
import pytest

from quattro_ros.nodes.mpc_node import PARAMETERS, SOLVER_PARAMETERS


def test_every_solver_parameter_is_declared_with_the_solver_default():
    from quattro_ros.control.settings import SolverSettings
    declared = {p.name: p.default for p in PARAMETERS}
    for name in SOLVER_PARAMETERS:
        assert declared[name] == getattr(SolverSettings(), name), name


def test_recycle_steps_at_start_and_while_running(mpc_node):
    node = mpc_node(solver="ilqr", recycle_every=1, recycle_steps=3)
    assert node.mpc.settings.recycle_steps == 3 and node.mpc.settings.recycle_every == 1
    ok, why = node.node.set_parameters({"recycle_steps": 2})
    assert ok, why
    assert node.mpc.settings.recycle_steps == 2
    ok, why = node.node.set_parameters({"recycle_steps": 0})
    assert not ok and "recycle_steps" in why
    assert node.mpc.settings.recycle_steps == 2             # a refused change leaves the controller as it was


def test_recycle_check_at_start_and_while_running(mpc_node):
    node = mpc_node(solver="ilqr", recycle_every=1, recycle_steps=3, recycle_check=False)
    assert node.mpc.settings.recycle_check is False
    ok, why = node.node.set_parameters({"recycle_check": True})
    assert ok, why
    assert node.mpc.settings.recycle_check is True
    ok, why = node.node.set_parameters({"recycle_check": "no"})
    assert not ok and "recycle_check" in why
    assert node.mpc.settings.recycle_check is True


def test_fd_scheme_reaches_the_derivative_provider(mpc_node):
    node = mpc_node(solver="ilqr", derivatives="fd", fd_scheme="forward")
    assert node.mpc.model.centered is False
    assert mpc_node(solver="ilqr", derivatives="fd").mpc.model.centered is True
    from quattro_ros.middleware.params import ParameterError
    with pytest.raises(ParameterError, match="'fd_scheme' = 'backward' is not one of"):
        mpc_node(solver="ilqr", fd_scheme="backward")
