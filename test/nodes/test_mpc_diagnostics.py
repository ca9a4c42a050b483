"""mpc_node's diagnostics warn when solves outlast the control period (DDS middleware, in process)."""
import pytest

from quattro_msgs_py import conversions as cv
from quattro_ros.nodes.solve_stats import DIAGNOSTIC_WINDOW
from quattro_ros.nodes.records import Ring


@pytest.mark.parametrize("params,period_ms", [({}, 10.0), ({"rate_hz": 40.0}, 25.0)])
def test_solves_over_the_control_period_raise_a_warning_naming_the_share(mpc_node, params, period_ms):
    node = mpc_node(solver="ilqr", **params)
    for _ in range(10):                             # a slow start alone is no warning
        node.solves.solve_ms.append(2.0 * period_ms)
    values, level, message = node.diagnostic_values()
    assert level == cv.OK and values["solves_over_period"] == 10, message
    node.solves.solve_ms = Ring(DIAGNOSTIC_WINDOW)
    for _ in range(96):
        node.solves.solve_ms.append(0.5 * period_ms)
    for _ in range(4):                              # 4 % over the period: still fine
        node.solves.solve_ms.append(1.5 * period_ms)
    values, level, message = node.diagnostic_values()
    assert level == cv.OK and values["solves_over_period"] == 4, message
    node.solves.solve_ms.append(period_ms * 1.01)
    node.solves.solve_ms.append(period_ms * 1.01)          # 6 of 102: over 5 %
    node.solves.solve_ms.append(period_ms * 0.99)          # under the period: not counted
    values, level, message = node.diagnostic_values()
    assert level == cv.WARN and values["solves_over_period"] == 6
    assert f"6 of the last 103 solves took longer than the {period_ms:g} ms control period" in message


def test_a_task_robot_without_a_model_says_so_once_and_runs_exact_ilqr(mpc_node, tmp_path, caplog):
    import logging
    from pathlib import Path
    pytest.importorskip("gymnasium", reason="robots/double_pendulum.yaml's MJCF ships with gymnasium")
    task = tmp_path / "untrained_pendulum.yaml"      # no models/untrained_pendulum
    task.write_text((Path(__file__).resolve().parents[2] / "robots" / "double_pendulum.yaml").read_text())
    with caplog.at_level(logging.WARNING):
        node = mpc_node(system=str(task), solver="ilqr_tf")
        values, level, message = node.diagnostic_values()
        node.diagnostic_values()
    assert message.startswith("no trained model for task untrained_pendulum at models/untrained_pendulum: "
                              "running exact iLQR (train one with quattro collect/train --system")
    assert level == cv.WARN and values["backend_error"] == message and values["solver"] == "ilqr"
    assert [r.getMessage() for r in caplog.records if "no trained model" in r.getMessage()] == [message]
