"""mpc_node's diagnostics warn when solves outlast the control period (DDS middleware, in process)."""
import pytest

from quattro_msgs_py import conversions as cv
from quattro_ros.nodes.mpc_node import DIAGNOSTIC_WINDOW
from quattro_ros.nodes.records import Ring


@pytest.mark.parametrize("params,period_ms", [({}, 10.0), ({"rate_hz": 40.0}, 25.0)])
def test_solves_over_the_control_period_raise_a_warning_naming_the_share(mpc_node, params, period_ms):
    node = mpc_node(solver="ilqr", **params)
    for _ in range(10):                             # a slow start alone is no warning
        node.solve_ms.append(2.0 * period_ms)
    values, level, message = node.diagnostic_values()
    assert level == cv.OK and values["solves_over_period"] == 10, message
    node.solve_ms = Ring(DIAGNOSTIC_WINDOW)
    for _ in range(96):
        node.solve_ms.append(0.5 * period_ms)
    for _ in range(4):                              # 4 % over the period: still fine
        node.solve_ms.append(1.5 * period_ms)
    values, level, message = node.diagnostic_values()
    assert level == cv.OK and values["solves_over_period"] == 4, message
    node.solve_ms.append(period_ms * 1.01)
    node.solve_ms.append(period_ms * 1.01)          # 6 of 102: over 5 %
    node.solve_ms.append(period_ms * 0.99)          # under the period: not counted
    values, level, message = node.diagnostic_values()
    assert level == cv.WARN and values["solves_over_period"] == 6
    assert f"6 of the last 103 solves took longer than the {period_ms:g} ms control period" in message
