"""The only code that touches a ROS client library: one small node API, two implementations.

``QUATTRO_MIDDLEWARE`` picks the implementation: ``rclpy`` (ROS 2 Jazzy's
client library) or ``dds`` (Cyclone DDS speaking the ROS 2 wire format, no
ROS needed); unset, rclpy is used when importable, else dds. Nodes are
written once against this API and never branch on which one they got.

API (both implementations)::

    init(argv=None)                      # optional; installs SIGTERM -> shutdown for dds
    shutdown(); ok() -> bool
    create_node(name, namespace=None, argv=None, domain_id=None) -> Node
    backend_name() -> "rclpy" | "dds"

    Node.name, .namespace, .fully_qualified_name      # "/cartpole/mpc_node"
    Node.types                                         # message factory: types.JointState(), types["std_msgs/Float64"]
    Node.declare_parameter(name, default, description="", read_only=False, choices=None, value_range=None) -> value
    Node.get_parameter(name) -> value;  Node.has_parameter(name) -> bool
    Node.set_parameters({name: value}) -> (ok, reason)
    Node.add_on_set_parameters_callback(cb)            # cb({name: new value}) -> (ok, reason): checks only;
                                                       # rejected = unchanged. Runs after each value's checks
                                                       # (read-only, type, choices, range), in the order added
    Node.add_post_set_parameters_callback(cb)          # cb({name: new value}) once the set succeeded: applies
    Node.create_publisher(type_key, topic, qos=None) -> pub   # pub.publish(msg), pub.get_subscription_count(),
                                                       # pub.subscriber_nodes() -> {"/ns/node", ...}
    Node.create_subscription(type_key, topic, callback, qos=None, with_source_time=False) -> sub
                                                       # with_source_time: callback(msg, t) with t the writer's
                                                       # wall clock (s since the epoch) when it published msg
    Node.create_timer(period_s, callback) -> timer     # timer.cancel(); runs on ROS time with use_sim_time
    Node.now() -> float seconds                        # /clock time when use_sim_time is true
    Node.get_logger() -> .debug/.info/.warning/.error
    Node.spin(); Node.spin_once(timeout_s=None); Node.destroy()   # spin_once: waits up to timeout_s for
                                                       # work, then runs every callback already waiting

``argv`` defaults to ``sys.argv[1:]`` and understands ``--ros-args -p
name:=value --params-file FILE -r __ns:=/x -r __node:=y`` (see
:mod:`.ros_args`). ``qos`` is a :class:`quattro_msgs_py.qos.QoS` (the graph's
profiles live in ``quattro_msgs_py.qos``) or an int depth. Callbacks run one
at a time in the thread that spins.

Example::

    from quattro_msgs_py import conversions as cv, qos, topics, MessageError
    from quattro_ros import middleware

    def main(argv=None):
        node = middleware.create_node("blender_node", namespace="/cartpole", argv=argv)
        eps_low = node.declare_parameter("eps_low", 1.0, "cost below which only LQR acts", value_range=(0.0, 1e6))
        pub = node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, qos.COMMAND)

        def on_state(msg):
            try:
                x = cv.msg_to_state("cartpole", msg)
            except MessageError as exc:
                node.get_logger().warning(f"rejected state: {exc}")
                return
            pub.publish(cv.command_to_msg(node.types, [-(x[0] + x[2])], "force"))

        node.create_subscription(topics.JOINT_STATE, topics.STATE, on_state, qos.STATE)
        node.add_on_set_parameters_callback(lambda new: (new.get("eps_low", 0.0) >= 0.0, "eps_low must be >= 0"))
        node.spin()
        node.destroy()
"""
from __future__ import annotations

import importlib.util
import os
import signal
import threading

_CHOICES = ("rclpy", "dds")
_init_argv = None


_rclpy_probe: tuple[bool, str] | None = None


def rclpy_status() -> tuple[bool, str]:
    """(usable, why not): rclpy and the message packages the graph uses import in this Python.

    A sourced ROS 2 puts rclpy on ``PYTHONPATH`` for every Python, but its compiled message packages
    only load in the Python and numpy they were built for (Jazzy's: numpy 1.x); elsewhere importing
    them fails, and the DDS middleware is the one that works.
    """
    global _rclpy_probe
    if _rclpy_probe is None:
        if importlib.util.find_spec("rclpy") is None:
            _rclpy_probe = (False, "rclpy is not importable (no ROS 2 sourced)")
        else:
            try:
                import rclpy  # noqa: F401
                from sensor_msgs.msg import JointState  # noqa: F401 - a compiled message package
                _rclpy_probe = (True, "")
            except Exception as exc:  # noqa: BLE001 - any import failure means: not usable here
                import numpy
                _rclpy_probe = (False, f"rclpy is on the path but does not load in this Python "
                                       f"({type(exc).__name__}: {exc}; numpy {numpy.__version__} here, ROS 2 "
                                       f"Jazzy's packages are built against numpy 1.x)")
    return _rclpy_probe


def backend_name() -> str:
    """The middleware in use: ``QUATTRO_MIDDLEWARE``, else rclpy if it loads here (:func:`rclpy_status`),
    else dds."""
    chosen = os.environ.get("QUATTRO_MIDDLEWARE", "").strip().lower()
    if chosen:
        if chosen not in _CHOICES:
            raise ValueError(f"QUATTRO_MIDDLEWARE={chosen!r}: expected one of {_CHOICES}")
        return chosen
    return "rclpy" if rclpy_status()[0] else "dds"


def _impl():
    if backend_name() == "rclpy":
        from . import rclpy_node
        return rclpy_node
    from . import dds_node
    return dds_node


def init(argv=None) -> None:
    """Initialize the middleware (rclpy.init; for dds: SIGTERM/SIGINT end ``spin()`` cleanly)."""
    global _init_argv
    _init_argv = argv
    impl = _impl()
    if hasattr(impl, "init"):
        impl.init(argv)
    elif threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda *_: impl.shutdown())


def shutdown() -> None:
    _impl().shutdown()


def ok() -> bool:
    return _impl().ok()


def create_node(name: str, namespace: str | None = None, argv=None, domain_id: int | None = None,
                implementation: str | None = None):
    """A node on the selected middleware (see the module docstring), or on ``implementation`` (``dds`` |
    ``rclpy``) when given; argv defaults to init's, then sys.argv[1:]."""
    if implementation not in (None, *_CHOICES):
        raise ValueError(f"implementation must be one of {_CHOICES}, got {implementation!r}")
    if implementation == "dds":
        from . import dds_node as impl
    elif implementation == "rclpy":
        from . import rclpy_node as impl
    else:
        impl = _impl()
    cls = impl.RclpyNode if hasattr(impl, "RclpyNode") else impl.DdsNode
    return cls(name, namespace=namespace, argv=argv if argv is not None else _init_argv, domain_id=domain_id)


__all__ = ["backend_name", "create_node", "init", "ok", "rclpy_status", "shutdown"]
