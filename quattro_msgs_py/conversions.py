"""numpy <-> ROS message conversions for the Quattro graph.

Duck-typed: the functions only get and set fields by their ROS names, so the
same code works on rclpy's generated classes and on the Cyclone DDS IDL
structs of :mod:`quattro_msgs_py.dds`. Builders take ``types``, the message
factory the middleware provides (``node.types``), and never import a
middleware themselves.

State vectors (our order):

- cart-pole ``x = [x, xdot, theta, thetadot]``  <-> ``sensor_msgs/JointState``
  with names ``["cart_slider", "pole_hinge"]``, position ``[x, theta]``,
  velocity ``[xdot, thetadot]``.
- quadrotor ``x = [p(3), v(3) world, roll, pitch, yaw, w(3) body]`` <->
  ``nav_msgs/Odometry``: frame ``world`` (ENU), child ``base_link``,
  orientation = quaternion of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (sign with
  ``w >= 0``), twist.linear = ``R^T v`` (body frame, as REP 105 puts twist in
  the child frame), twist.angular = body rates. Angles are read back as
  ``quattro_ros.systems.rotations`` defines them (canonical, gimbal lock
  handled): the same state the simulator's own map gives for that pose.

Readers (message -> array) validate and raise :class:`MessageError` with
what was expected and what came; nodes count those as rejected messages.
"""
from __future__ import annotations

import math

import numpy as np

from quattro_ros.systems import cartpole, quadrotor
from quattro_ros.systems.rotations import quat_to_mat, quat_to_rpy_scalar, rpy_to_mat, rpy_to_quat_scalar

CARTPOLE_JOINTS = ("cart_slider", "pole_hinge")
WORLD_FRAME = "world"
BODY_FRAME = "base_link"
CARTPOLE_N, QUADROTOR_N = len(cartpole.STATE_NAMES), len(quadrotor.STATE_NAMES)

# DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3


class MessageError(ValueError):
    """A message that cannot be turned into a valid array (wrong size, NaN/Inf, unknown names...)."""


# ---------------------------------------------------------------- helpers

def _floats(values) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).ravel()]


def _checked(what: str, values, size: int | None = None) -> np.ndarray:
    """Sequence field -> float array, checked for emptiness, size and finiteness."""
    try:
        arr = np.asarray(list(values), dtype=float)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{what}: not a sequence of numbers ({exc})") from None
    if arr.size == 0:
        raise MessageError(f"{what} is empty, expected {size if size is not None else 'values'}")
    if size is not None and arr.size != size:
        raise MessageError(f"{what} has {arr.size} values, expected {size}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise MessageError(f"{what} holds non-finite values at index {np.flatnonzero(bad).tolist()}: "
                           f"{arr[bad].tolist()}")
    return arr


def _vector(what: str, x, size: int) -> np.ndarray:
    arr = np.asarray(x, dtype=float).ravel()
    if arr.size != size:
        raise ValueError(f"{what} has {arr.size} values, expected {size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} holds non-finite values: {arr.tolist()}")
    return arr


def set_stamp(stamp, t: float) -> None:
    """Write ``t`` seconds into a ``builtin_interfaces/Time`` (sec, nanosec)."""
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"time stamp must be finite and >= 0, got {t}")
    sec = int(math.floor(t))
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    stamp.sec, stamp.nanosec = sec, nanosec


def stamp_seconds(stamp) -> float:
    """``builtin_interfaces/Time`` -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def _header(msg, frame_id: str, stamp: float | None):
    msg.header.frame_id = frame_id
    if stamp is not None:
        set_stamp(msg.header.stamp, stamp)


# ---------------------------------------------------------------- cart-pole

def cartpole_to_joint_state(types, x, stamp: float | None = None):
    """``[x, xdot, theta, thetadot]`` -> ``sensor_msgs/JointState``."""
    x = _vector("cart-pole state", x, CARTPOLE_N)
    msg = types.JointState()
    _header(msg, "", stamp)
    msg.name = list(CARTPOLE_JOINTS)
    msg.position = [float(x[0]), float(x[2])]
    msg.velocity = [float(x[1]), float(x[3])]
    msg.effort = []
    return msg


def joint_state_to_cartpole(msg) -> np.ndarray:
    """``sensor_msgs/JointState`` -> ``[x, xdot, theta, thetadot]`` (joints matched by name, any order)."""
    names = list(msg.name)
    if sorted(names) != sorted(CARTPOLE_JOINTS):
        unknown = [n for n in names if n not in CARTPOLE_JOINTS]
        missing = [n for n in CARTPOLE_JOINTS if n not in names]
        raise MessageError(f"JointState names {names}, expected {list(CARTPOLE_JOINTS)}"
                           + (f"; unknown {unknown}" if unknown else "")
                           + (f"; missing {missing}" if missing else ""))
    position = _checked("JointState.position", msg.position, len(names))
    velocity = _checked("JointState.velocity", msg.velocity, len(names))
    i, j = names.index("cart_slider"), names.index("pole_hinge")
    return np.array([position[i], velocity[i], position[j], velocity[j]])


# ---------------------------------------------------------------- quadrotor

def quadrotor_to_odometry(types, x, stamp: float | None = None):
    """``[p, v_world, roll, pitch, yaw, w_body]`` -> ``nav_msgs/Odometry``."""
    x = _vector("quadrotor state", x, QUADROTOR_N)
    msg = types.Odometry()
    _header(msg, WORLD_FRAME, stamp)
    msg.child_frame_id = BODY_FRAME
    p = msg.pose.pose.position
    p.x, p.y, p.z = (float(v) for v in x[0:3])
    wxyz = rpy_to_quat_scalar(*x[6:9])
    q = msg.pose.pose.orientation
    q.w, q.x, q.y, q.z = (-v for v in wxyz) if wxyz[0] < 0 else wxyz
    v_body = rpy_to_mat(x[6:9]).T @ x[3:6]
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in v_body)
    ang.x, ang.y, ang.z = (float(v) for v in x[9:12])
    return msg


def odometry_to_quadrotor(msg) -> np.ndarray:
    """``nav_msgs/Odometry`` -> ``[p, v_world, roll, pitch, yaw, w_body]`` (12,)."""
    pose, twist = msg.pose.pose, msg.twist.twist
    p = _checked("Odometry.pose.position", [pose.position.x, pose.position.y, pose.position.z], 3)
    q = _checked("Odometry.pose.orientation",
                 [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w], 4)
    v_body = _checked("Odometry.twist.linear", [twist.linear.x, twist.linear.y, twist.linear.z], 3)
    w_body = _checked("Odometry.twist.angular", [twist.angular.x, twist.angular.y, twist.angular.z], 3)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise MessageError(f"Odometry.pose.orientation has norm {norm:.6g}, expected a unit quaternion")
    x, y, z, w = q / norm
    rpy = quat_to_rpy_scalar(w, x, y, z, 0.0, 0.0, 0.0, False)
    return np.concatenate([p, quat_to_mat(np.array([w, x, y, z])) @ v_body, rpy, w_body])


# ---------------------------------------------------------------- dispatch by system

def state_to_msg(system: str, types, x, stamp: float | None = None):
    """State vector -> the system's ``state`` message (JointState or Odometry)."""
    if system == "cartpole":
        return cartpole_to_joint_state(types, x, stamp)
    if system == "quadrotor":
        return quadrotor_to_odometry(types, x, stamp)
    raise ValueError(f"unknown system '{system}', expected 'cartpole' or 'quadrotor'")


def msg_to_state(system: str, msg) -> np.ndarray:
    """The system's ``state`` message -> state vector; raises :class:`MessageError`."""
    if system == "cartpole":
        return joint_state_to_cartpole(msg)
    if system == "quadrotor":
        return odometry_to_quadrotor(msg)
    raise ValueError(f"unknown system '{system}', expected 'cartpole' or 'quadrotor'")


# ---------------------------------------------------------------- arrays, commands, cost

def array_to_multiarray(types, values, label: str):
    """1-D values -> ``std_msgs/Float64MultiArray`` with one dimension ``label`` (size = stride = len)."""
    data = _floats(values)
    msg = types.Float64MultiArray()
    dim = types.MultiArrayDimension()
    dim.label, dim.size, dim.stride = label, len(data), len(data)
    msg.layout.dim = [dim]
    msg.layout.data_offset = 0
    msg.data = data
    return msg


def multiarray_to_array(msg, size: int | None = None, label: str | None = None,
                        what: str = "Float64MultiArray") -> np.ndarray:
    """``Float64MultiArray`` -> (size,) array, checked for size, finiteness and, when the
    publisher gave one, the dimension label (a layout-less message is accepted)."""
    dims = list(msg.layout.dim)
    if label is not None and dims and dims[0].label and dims[0].label != label:
        raise MessageError(f"{what} layout label '{dims[0].label}', expected '{label}'")
    offset = int(msg.layout.data_offset)
    data = list(msg.data)[offset:]
    return _checked(f"{what}.data", data, size)


def msg_to_reset(msg, n: int):
    """``reset`` (Float64MultiArray, label ``state``) -> the n-state to reset to, or None for an empty
    message (the simulator's own ``initial_state``)."""
    return multiarray_to_array(msg, n, "state", what="reset") if len(msg.data) else None


def command_to_msg(types, u, label: str):
    """Command ``u`` (m,) -> ``Float64MultiArray`` (label ``force`` or ``thrust``)."""
    return array_to_multiarray(types, u, label)


def msg_to_command(msg, m: int, label: str | None = None) -> np.ndarray:
    """``Float64MultiArray`` -> command (m,); raises :class:`MessageError`."""
    return multiarray_to_array(msg, m, label, what="command")


def solution_to_msg(types, u, stamp: float, actuators):
    """A solve's first control ``u`` -> ``sensor_msgs/JointState`` (``mpc/solution``): ``effort`` per
    actuator name, ``header.stamp`` the stamp of the state that solve answers."""
    u = _checked("solution", u, len(actuators))
    msg = types.JointState()
    _header(msg, "", stamp)
    msg.name = list(actuators)
    msg.position, msg.velocity = [], []
    msg.effort = [float(v) for v in u]
    return msg


def msg_to_solution(msg, actuators) -> tuple[float, np.ndarray]:
    """``mpc/solution`` JointState -> (stamp of the state it answers, u in ``actuators`` order)."""
    names = list(msg.name)
    if sorted(names) != sorted(actuators) or len(set(names)) != len(names):
        raise MessageError(f"solution names {names}, expected the actuators {list(actuators)}")
    effort = _checked("solution.effort", msg.effort, len(names))
    stamp = stamp_seconds(msg.header.stamp)
    if not math.isfinite(stamp) or stamp < 0:
        raise MessageError(f"solution stamp {stamp}, expected the stamp of a state")
    return stamp, np.array([effort[names.index(a)] for a in actuators])


def cost_to_msg(types, J: float):
    """Cost J -> ``std_msgs/Float64``."""
    msg = types.Float64()
    msg.data = float(J)
    return msg


def msg_to_cost(msg) -> float:
    """``std_msgs/Float64`` -> J; NaN/Inf rejected."""
    J = float(msg.data)
    if not math.isfinite(J):
        raise MessageError(f"cost is {J}, expected a finite number")
    return J


def clock_msg(types, t: float):
    """Seconds -> ``rosgraph_msgs/Clock``."""
    msg = types.Clock()
    set_stamp(msg.clock, t)
    return msg


def clock_seconds(msg) -> float:
    """``rosgraph_msgs/Clock`` -> seconds."""
    return stamp_seconds(msg.clock)


def path_from_positions(types, positions, frame_id: str = WORLD_FRAME, stamp: float | None = None):
    """(N, 3) positions -> ``nav_msgs/Path`` of PoseStamped (identity orientation)."""
    P = np.asarray(positions, dtype=float).reshape(-1, 3)
    msg = types.Path()
    _header(msg, frame_id, stamp)
    poses = []
    for row in P:
        ps = types.PoseStamped()
        ps.header.frame_id = frame_id
        if stamp is not None:
            set_stamp(ps.header.stamp, stamp)
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in row)
        poses.append(ps)
    msg.poses = poses
    return msg


# ---------------------------------------------------------------- diagnostics

def _set_level(status, level: int) -> None:
    # ROS `byte`: rclpy's default (and setter) is a 1-byte bytes object, the IDL struct's an int.
    status.level = bytes([level]) if isinstance(status.level, (bytes, bytearray)) else int(level)


def status_level(status) -> int:
    """DiagnosticStatus.level as an int, whichever representation the message class uses."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def diagnostic_status(types, name: str, values: dict | None = None, level: int = OK, message: str = "",
                      hardware_id: str = ""):
    """One ``diagnostic_msgs/DiagnosticStatus``; values are stringified."""
    if level not in (OK, WARN, ERROR, STALE):
        raise ValueError(f"diagnostic level must be 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE), got {level}")
    status = types.DiagnosticStatus()
    _set_level(status, level)
    status.name, status.message, status.hardware_id = name, message, hardware_id
    kvs = []
    for key, value in (values or {}).items():
        kv = types.KeyValue()
        kv.key, kv.value = str(key), str(value)
        kvs.append(kv)
    status.values = kvs
    return status


def diagnostic_values(status) -> dict:
    """The inverse of :func:`diagnostic_status`'s stringifying: ``{key: value}`` with every value
    that reads as an int or a float as that number, the rest as the string on the wire."""
    out = {}
    for kv in status.values:
        text = kv.value
        for kind in (int, float):
            try:
                out[kv.key] = kind(text)
                break
            except ValueError:
                continue
        else:
            out[kv.key] = text
    return out


def diagnostic_array(types, name: str, values: dict | None = None, level: int = OK, message: str = "",
                     hardware_id: str = "", stamp: float | None = None):
    """``diagnostic_msgs/DiagnosticArray`` with one status built by :func:`diagnostic_status`."""
    msg = types.DiagnosticArray()
    _header(msg, "", stamp)
    msg.status = [diagnostic_status(types, name, values, level, message, hardware_id)]
    return msg
