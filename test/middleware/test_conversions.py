"""numpy <-> message conversions: round trips and every rejection."""
import array
import math

import numpy as np
import pytest

from quattro_msgs_py import conversions as cv
from quattro_msgs_py.conversions import MessageError
from quattro_msgs_py.dds import types as dds_types
from quattro_msgs_py.definitions import DEFAULTS, MESSAGES, canonical_name, parse_field_type


class _RclpyLikeTypes:
    """Plain classes shaped like rclpy's: float64[] fields are array.array('d'), byte fields are bytes."""

    def __getattr__(self, short):
        name = next(n for n in MESSAGES if n.endswith("/" + short))
        return self._make(name)

    def __getitem__(self, key):
        return self._make(canonical_name(key))

    def _make(self, name):
        outer = self

        def init(obj):
            for fname, ftype in MESSAGES[name]:
                base, kind, bound, _ = parse_field_type(ftype)
                if kind == "single":
                    value = (outer._make(base)() if base in MESSAGES else
                             b"\x00" if base == "byte" else "" if base == "string" else 0.0 if "float" in base else 0)
                elif base == "float64":
                    value = array.array("d", [0.0] * (bound or 0) if kind == "array" else [])
                else:
                    value = []
                setattr(obj, fname, DEFAULTS.get(name, {}).get(fname, value))
        return type(name.rsplit("/", 1)[1], (), {"__init__": init})


FACTORIES = [pytest.param(dds_types, id="idl"), pytest.param(_RclpyLikeTypes(), id="rclpy-like")]


def _wire(msg):
    """Serialize and parse IDL messages (a real wire round trip); pass others through."""
    return type(msg).deserialize(msg.serialize()) if hasattr(msg, "serialize") else msg


@pytest.mark.parametrize("types", FACTORIES)
def test_cartpole_round_trip(types):
    x = np.array([0.3, -1.25, 0.05, 2.0])
    msg = _wire(cv.cartpole_to_joint_state(types, x, stamp=1.5))
    assert list(msg.name) == ["cart_slider", "pole_hinge"]
    assert list(msg.position) == [0.3, 0.05] and list(msg.velocity) == [-1.25, 2.0]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_000)
    np.testing.assert_array_equal(cv.joint_state_to_cartpole(msg), x)


def test_joint_state_any_joint_order():
    msg = dds_types.JointState(name=["pole_hinge", "cart_slider"], position=[0.2, 1.0], velocity=[3.0, 4.0])
    np.testing.assert_array_equal(cv.joint_state_to_cartpole(msg), [1.0, 4.0, 0.2, 3.0])


@pytest.mark.parametrize("fields, message", [
    (dict(name=["cart_slider", "pole"], position=[0, 0], velocity=[0, 0]), r"unknown \['pole'\].*missing \['pole_hinge'\]"),
    (dict(name=["cart_slider"], position=[0], velocity=[0]), "missing"),
    (dict(name=[], position=[], velocity=[]), "expected"),
    (dict(name=["cart_slider", "pole_hinge"], position=[0.0], velocity=[0, 0]), "position has 1 values, expected 2"),
    (dict(name=["cart_slider", "pole_hinge"], position=[0, 0], velocity=[]), "velocity is empty, expected 2"),
    (dict(name=["cart_slider", "pole_hinge"], position=[0, math.nan], velocity=[0, 0]), r"non-finite.*\[1\]"),
    (dict(name=["cart_slider", "pole_hinge"], position=[0, 0], velocity=[math.inf, 0]), "non-finite"),
    (dict(name=["cart_slider", "cart_slider"], position=[0, 0], velocity=[0, 0]), "expected"),
])
def test_joint_state_rejections(fields, message):
    with pytest.raises(MessageError, match=message):
        cv.joint_state_to_cartpole(dds_types.JointState(**fields))


def test_message_error_is_a_value_error():
    assert issubclass(MessageError, ValueError)


QUAD_STATES = [
    np.array([0.1, -0.2, 0.5, 0.3, -0.4, 0.1, 0.2, -0.15, 0.4, 0.05, -0.02, 0.3]),
    np.array([1.0, 2.0, 3.0, -1.0, 0.5, 2.0, -3.0, 1.2, 3.1, 1.0, 2.0, 3.0]),
    np.array([0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0.0]),
    np.array([0, 0, 0, 1, 2, 3, math.pi - 1e-3, -1.4, -math.pi + 1e-3, 0, 0, 0.0]),
]


@pytest.mark.parametrize("types", FACTORIES)
@pytest.mark.parametrize("x", QUAD_STATES)
def test_quadrotor_round_trip_exact(types, x):
    msg = _wire(cv.quadrotor_to_odometry(types, x, stamp=2.25))
    assert msg.header.frame_id == "world" and msg.child_frame_id == "base_link"
    np.testing.assert_allclose(cv.odometry_to_quadrotor(msg), x, rtol=0, atol=1e-12)


def test_odometry_semantics():
    """Yaw 90 deg, world velocity +x: the body sees it along -y; quaternion is (0,0,sin45,cos45)."""
    x = np.zeros(12)
    x[3], x[8], x[9:12] = 1.0, math.pi / 2, [0.1, 0.2, 0.3]
    msg = cv.quadrotor_to_odometry(dds_types, x)
    q = msg.pose.pose.orientation
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], [0, 0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-15)
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    np.testing.assert_allclose([lin.x, lin.y, lin.z], [0, -1, 0], atol=1e-15)
    assert [ang.x, ang.y, ang.z] == [0.1, 0.2, 0.3]


@pytest.mark.parametrize("rpy", [(0.1, -0.2, math.pi - 0.01), (0.1, -0.2, math.pi + 0.01), (0.0, 0.0, -math.pi - 0.01),
                                 (0.3, math.pi / 2, 0.4), (0.3, -math.pi / 2, -2.0)])
def test_odometry_angles_are_the_simulators(rpy):
    """One convention: a pose read from the wire gives the angles the simulator's own map reads
    from MuJoCo's quaternion (canonical: yaw wrapped into [-pi, pi], gimbal lock folded into roll)."""
    from sim_bridge.state_maps import QuadrotorMap

    x = np.zeros(12)
    x[6:9] = rpy
    back = cv.odometry_to_quadrotor(cv.quadrotor_to_odometry(dds_types, x))
    qpos, qvel, sim = np.empty(7), np.empty(6), np.empty(12)
    smap = QuadrotorMap()
    smap.to_mj(x, qpos, qvel)
    smap.from_mj(qpos, qvel, sim)
    np.testing.assert_allclose(back[6:9], sim[6:9], atol=1e-9)
    assert -math.pi <= back[8] <= math.pi
    if abs(rpy[1]) < 1:                                                      # away from the lock
        assert back[8] == pytest.approx(math.remainder(rpy[2], 2 * math.pi), abs=1e-12)
    else:
        assert back[8] == 0.0                                                # the lock: yaw kept at 0


def _odom(**over):
    msg = cv.quadrotor_to_odometry(dds_types, QUAD_STATES[0])
    for path, value in over.items():
        obj = msg
        *head, last = path.split("__")
        for part in head:
            obj = getattr(obj, part)
        setattr(obj, last, value)
    return msg


@pytest.mark.parametrize("over, message", [
    (dict(pose__pose__position__x=math.nan), "position holds non-finite"),
    (dict(pose__pose__orientation__w=math.inf), "orientation holds non-finite"),
    (dict(twist__twist__linear__z=-math.inf), "linear holds non-finite"),
    (dict(twist__twist__angular__y=math.nan), "angular holds non-finite"),
    (dict(pose__pose__orientation__x=0.0, pose__pose__orientation__y=0.0, pose__pose__orientation__z=0.0,
          pose__pose__orientation__w=0.0), "norm 0, expected a unit quaternion"),
])
def test_odometry_rejections(over, message):
    with pytest.raises(MessageError, match=message):
        cv.odometry_to_quadrotor(_odom(**over))


@pytest.mark.parametrize("system, n", [("cartpole", 4), ("quadrotor", 12)])
def test_state_builders_reject_bad_vectors(system, n):
    with pytest.raises(ValueError, match=f"expected {n}"):
        cv.state_to_msg(system, dds_types, np.zeros(n + 1))
    with pytest.raises(ValueError, match="non-finite"):
        cv.state_to_msg(system, dds_types, np.full(n, np.nan))
    with pytest.raises(ValueError, match="unknown system"):
        cv.state_to_msg("boat", dds_types, np.zeros(n))
    np.testing.assert_allclose(cv.msg_to_state(system, cv.state_to_msg(system, dds_types, np.ones(n) * 0.1)),
                               np.ones(n) * 0.1, rtol=0, atol=1e-15)


@pytest.mark.parametrize("types", FACTORIES)
@pytest.mark.parametrize("label, u", [("force", [3.5]), ("thrust", [1.0, 2.0, 3.0, 4.0])])
def test_command_round_trip(types, label, u):
    msg = _wire(cv.command_to_msg(types, np.array(u), label))
    dim = msg.layout.dim[0]
    assert (dim.label, dim.size, dim.stride, msg.layout.data_offset) == (label, len(u), len(u), 0)
    np.testing.assert_array_equal(cv.msg_to_command(msg, len(u), label), u)


@pytest.mark.parametrize("data, label, message", [
    ([1.0, 2.0], "force", "2 values, expected 1"),
    ([], "force", "empty, expected 1"),
    ([math.nan], "force", "non-finite"),
    ([math.inf], "force", "non-finite"),
    ([1.0], "thrust", "label 'force', expected 'thrust'"),
])
def test_command_rejections(data, label, message):
    msg = cv.command_to_msg(dds_types, [0.0], "force")
    msg.data = data
    with pytest.raises(MessageError, match=message):
        cv.msg_to_command(msg, 1, label)


def test_command_without_layout_is_accepted():
    """`ros2 topic pub ... "{data: [1.0]}"` sends no layout; that is fine."""
    assert cv.msg_to_command(dds_types.Float64MultiArray(data=[1.0]), 1, "force").tolist() == [1.0]


def test_cost_clock_path():
    assert cv.msg_to_cost(_wire(cv.cost_to_msg(dds_types, 12.5))) == 12.5
    with pytest.raises(MessageError, match="finite"):
        cv.msg_to_cost(dds_types.Float64(data=math.nan))
    clk = _wire(cv.clock_msg(dds_types, 3.999999999))
    assert (clk.clock.sec, clk.clock.nanosec) == (3, 999_999_999) and abs(cv.clock_seconds(clk) - 3.999999999) < 1e-12
    clk = cv.clock_msg(dds_types, 0.9999999999)
    assert (clk.clock.sec, clk.clock.nanosec) == (1, 0)
    with pytest.raises(ValueError, match=">= 0"):
        cv.clock_msg(dds_types, -1.0)
    path = _wire(cv.path_from_positions(dds_types, np.arange(6.0).reshape(2, 3), stamp=1.0))
    assert path.header.frame_id == "world" and len(path.poses) == 2
    assert [path.poses[1].pose.position.x, path.poses[1].pose.position.z] == [3.0, 5.0]
    assert path.poses[0].pose.orientation.w == 1.0


@pytest.mark.parametrize("types", FACTORIES)
def test_diagnostics(types):
    msg = _wire(cv.diagnostic_array(types, "mpc_node: solver", {"solve_ms": 1.5, "rejected": 3}, level=cv.WARN,
                                    message="slow", hardware_id="cpu", stamp=4.0))
    status = msg.status[0]
    assert cv.status_level(status) == 1
    assert (status.name, status.message, status.hardware_id) == ("mpc_node: solver", "slow", "cpu")
    assert [(kv.key, kv.value) for kv in status.values] == [("solve_ms", "1.5"), ("rejected", "3")]
    if types is not dds_types:
        assert status.level == b"\x01"   # rclpy's byte representation is kept
    with pytest.raises(ValueError, match="diagnostic level"):
        cv.diagnostic_status(types, "x", level=7)


def test_conversions_do_not_need_cyclonedds():
    import subprocess
    import sys
    code = ("import sys, quattro_msgs_py, quattro_msgs_py.conversions, quattro_msgs_py.type_hash;"
            "assert 'cyclonedds' not in sys.modules, 'cyclonedds imported'")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
