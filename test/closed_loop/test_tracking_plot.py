"""``quattro sim --plot`` of a tracking run: the x-y panel draws the run's own path and reference."""
import numpy as np
import pytest

from quattro_ros.systems import get_system
from quattro_ros.tools.sim import run_figure
from quattro_ros.tools.tracking_plot import xy_paths
from sim_bridge.closed_loop import ClosedLoopRun


def fake_run(system, samples=40, seed=0):
    rng = np.random.default_rng(seed)
    X, Xref = rng.normal(size=(samples, system.n)), rng.normal(size=(samples, system.n))
    return ClosedLoopRun(np.arange(samples) * system.control_period, X, rng.normal(size=(samples, system.m)), Xref,
                         X[-1], samples * system.control_period)


def lines_by_label(ax):
    return {line.get_label(): line.get_xydata() for line in ax.get_lines()}


def test_tracking_figure_plots_the_runs_xy_path_and_reference():
    system = get_system("quadrotor")
    run = fake_run(system)
    fig = run_figure(system, run, tracking=True, label="ilqr")
    xy = lines_by_label(fig.axes[0])
    assert set(xy) == {"reference", "ilqr"}
    np.testing.assert_array_equal(xy["ilqr"], run.X[:, :2])
    np.testing.assert_array_equal(xy["reference"], run.Xref[:, :2])
    assert fig.axes[0].get_xlabel() == "x [m]" and fig.axes[0].get_ylabel() == "y [m]"
    # The states over time stay, beside the path: one line per state.
    assert len(fig.axes) == 3 and len(fig.axes[1].get_lines()) == system.n


def test_hover_figure_has_no_xy_panel():
    system = get_system("cartpole")
    fig = run_figure(system, fake_run(system), tracking=False)
    assert len(fig.axes) == 2
    assert [len(ax.get_lines()) for ax in fig.axes] == [system.n, system.m]


def test_xy_paths_refuses_a_reference_of_another_shape():
    system = get_system("quadrotor")
    run = fake_run(system)
    run.Xref = run.Xref[:-1]
    with pytest.raises(ValueError, match="same shape"):
        xy_paths(run)
