"""The rclpy adapter against a minimal stand-in for rclpy's documented API (rclpy is not installable here).

This checks the adapter's own logic - QoS mapping, descriptors, the (ok, reason) callback wrapping,
choices, the int-for-float override leniency - not rclpy itself.
"""
import enum
import sys
import types as pytypes
from dataclasses import dataclass, field

import pytest


@dataclass
class _Msg:
    successful: bool = True
    reason: str = ""


@dataclass
class _Descriptor:
    description: str = ""
    read_only: bool = False
    additional_constraints: str = ""
    floating_point_range: list = field(default_factory=list)
    integer_range: list = field(default_factory=list)


@dataclass
class _Range:
    from_value: float = 0
    to_value: float = 0
    step: float = 0


class _Parameter:
    class Type(enum.Enum):
        INTEGER = 2
        DOUBLE = 3

    def __init__(self, name, value=None):
        self.name, self.value = name, value
        self.type_ = self.Type.INTEGER if isinstance(value, int) and not isinstance(value, bool) else self.Type.DOUBLE


class _Timeout(Exception):
    pass


class _Handler:
    """rclpy's Task as the executor's generator yields it: call it, then ask for its exception."""

    def __init__(self, fn): self.fn, self.error = fn, None
    def exception(self): return self.error

    def __call__(self):
        try:
            self.fn()
        except Exception as exc:      # a Task keeps the callback's exception
            self.error = exc


class _Executor:
    """Each wait hands out the callbacks queued in ``ready`` before it (one list per wait)."""

    def __init__(self, context=None): self.nodes, self.ready, self.waits = [], [], []
    def add_node(self, node): self.nodes.append(node)
    def remove_node(self, node): self.nodes.remove(node)
    def shutdown(self, timeout_sec=None): pass

    def _wait_for_ready_callbacks(self, timeout_sec=None):
        self.waits.append(timeout_sec)
        batch = self.ready.pop(0) if self.ready else []
        if not batch:
            raise _Timeout()
        for fn in batch:
            yield _Handler(fn), None, None


class _Node:
    def __init__(self, name, namespace="", context=None):
        self._name, self._ns = name, namespace or "/"
        self._parameter_overrides = {"dt": _Parameter("dt", 1)}
        self._params, self._callbacks, self.created = {}, [], []
        self.context = None

    def get_name(self): return self._name
    def get_namespace(self): return self._ns
    def get_fully_qualified_name(self): return self._ns.rstrip("/") + "/" + self._name

    def declare_parameter(self, name, value, descriptor):
        if name in self._parameter_overrides:
            value = self._parameter_overrides[name].value
        self._params[name] = _Parameter(name, value)
        self.created.append(("descriptor", name, descriptor))
        return self._params[name]

    def get_parameter(self, name): return self._params[name]
    def add_on_set_parameters_callback(self, cb): self._callbacks.append(cb)

    def set_parameters_atomically(self, params):
        for cb in self._callbacks:
            result = cb(params)
            if not result.successful:
                return result
        for p in params:
            self._params[p.name] = p
        return _Msg(True, "")

    def create_publisher(self, cls, topic, qos, event_callbacks=None):
        self.created.append(("pub", cls, topic, qos))
        return object()


@pytest.fixture
def adapter(monkeypatch):
    qos_mod = pytypes.ModuleType("rclpy.qos")

    class _Enum(enum.Enum):
        KEEP_LAST = 1
        RELIABLE = 2
        BEST_EFFORT = 3
        VOLATILE = 4
        TRANSIENT_LOCAL = 5
    qos_mod.HistoryPolicy = qos_mod.ReliabilityPolicy = qos_mod.DurabilityPolicy = _Enum
    qos_mod.QoSProfile = lambda **kw: kw
    rclpy = pytypes.ModuleType("rclpy")
    rclpy._ok = False
    rclpy.ok = lambda: rclpy._ok
    rclpy.init = lambda args=None, domain_id=None: setattr(rclpy, "_ok", True)
    modules = {
        "rclpy": rclpy, "rclpy.qos": qos_mod,
        "rclpy.node": pytypes.SimpleNamespace(Node=_Node),
        "rclpy.parameter": pytypes.SimpleNamespace(Parameter=_Parameter),
        "rclpy.executors": pytypes.SimpleNamespace(ExternalShutdownException=RuntimeError,
                                                   SingleThreadedExecutor=_Executor, TimeoutException=_Timeout,
                                                   ShutdownException=LookupError,
                                                   ConditionReachedException=StopAsyncIteration),
        "rclpy.event_handler": pytypes.SimpleNamespace(PublisherEventCallbacks=lambda **kw: kw,
                                                       SubscriptionEventCallbacks=lambda **kw: kw),
        "rcl_interfaces.msg": pytypes.SimpleNamespace(ParameterDescriptor=_Descriptor, SetParametersResult=_Msg,
                                                      FloatingPointRange=_Range, IntegerRange=_Range),
        "rcl_interfaces": pytypes.ModuleType("rcl_interfaces"),
        "std_msgs": pytypes.ModuleType("std_msgs"),
        "std_msgs.msg": pytypes.SimpleNamespace(Float64MultiArray="Float64MultiArrayClass"),
    }
    for name, mod in modules.items():
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.delitem(sys.modules, "quattro_ros.middleware.rclpy_node", raising=False)
    monkeypatch.setenv("QUATTRO_MIDDLEWARE", "rclpy")
    from quattro_ros import middleware
    # `from . import rclpy_node` reuses the package attribute when there is one: drop it (a real rclpy_node
    # imported earlier comes back at teardown) so the stand-in is imported, and drop the stand-in after.
    monkeypatch.delattr(middleware, "rclpy_node", raising=False)
    yield middleware
    sys.modules.pop("quattro_ros.middleware.rclpy_node", None)
    middleware.__dict__.pop("rclpy_node", None)


def test_rclpy_adapter(adapter):
    from quattro_msgs_py import qos
    node = adapter.create_node("mpc_node", namespace="/cartpole")
    assert node.backend == "rclpy" and node.fully_qualified_name == "/cartpole/mpc_node"
    assert node.declare_parameter("dt", 0.01, "step", value_range=(0.001, 1.0)) == 1.0   # int override -> float
    assert node.declare_parameter("horizon", 30, value_range=(1, 100, 1)) == 30
    assert node.declare_parameter("solver", "ilqr", choices=["ilqr", "ilqr_tf"]) == "ilqr"
    descriptors = {name: d for kind, name, d in node._node.created if kind == "descriptor"}
    assert [(r.from_value, r.to_value) for r in descriptors["dt"].floating_point_range] == [(0.001, 1.0)]
    assert descriptors["horizon"].integer_range[0].step == 1
    assert descriptors["solver"].additional_constraints == "one of: ilqr, ilqr_tf"

    node.add_on_set_parameters_callback(lambda new: (new.get("horizon") != 13, "no 13"))
    assert node.set_parameters({"horizon": 40}) == (True, "") and node.get_parameter("horizon") == 40
    assert node.set_parameters({"horizon": 13}) == (False, "no 13") and node.get_parameter("horizon") == 40
    ok, reason = node.set_parameters({"solver": "sqp"})
    assert not ok and "not one of" in reason

    node.create_publisher("std_msgs/Float64MultiArray", "mpc/command", qos.CLOCK_SUB)
    _, cls, topic, profile = node._node.created[-1]
    assert (cls, topic, profile["depth"], profile["reliability"].name) == \
        ("Float64MultiArrayClass", "mpc/command", 1, "BEST_EFFORT")


def test_spin_once_takes_every_waiting_callback_in_batches(adapter):
    """One spin_once runs every callback ready at its first wait, then batches without waiting until one
    finds nothing (the DDS middleware's semantics); a callback's exception reaches the caller."""
    node = adapter.create_node("blender_node")
    ex, ran = node._executor, []
    node._node.context = pytypes.SimpleNamespace(ok=lambda: True)
    ex.ready = [[lambda: ran.append(1), lambda: ran.append(2)], [lambda: ran.append(3)], [], [lambda: ran.append(4)]]
    node.spin_once(0.05)
    assert ran == [1, 2, 3] and ex.waits == [0.05, 0.0, 0.0]      # the 4th is for the next spin
    node.spin_once(0.05)
    assert ran == [1, 2, 3, 4]

    ex.ready = [[lambda: ran.append(0)] for _ in range(node.DRAIN_LIMIT + 10)]
    ex.waits.clear()
    node.spin_once(0.05)                                             # a flood: bounded
    assert len(ex.waits) == node.DRAIN_LIMIT + 1

    def boom():
        raise ValueError("callback failed")
    ex.ready = [[boom]]
    with pytest.raises(ValueError, match="callback failed"):
        node.spin_once(0.05)


def test_shutdown_after_rclpys_own_sigint_shutdown_does_not_raise(adapter):
    """rclpy's SIGINT handling shuts the context down from its own thread: between our ok() and our
    shutdown() it may already have, and rclpy.shutdown then raises. That must not kill the node (it did,
    exit code 1, under ros2 launch); a failure with the context still up must still raise."""
    import rclpy
    from quattro_ros.middleware import rclpy_node

    class RCLError(RuntimeError):
        pass

    uninstalled = []
    rclpy.uninstall_signal_handlers = lambda: uninstalled.append(True)

    def shut_down_already():
        rclpy._ok = False                  # what the signal thread did a moment ago
        raise RCLError("failed to shutdown: rcl_shutdown already called on the given context")
    rclpy._ok, rclpy.shutdown = True, shut_down_already
    rclpy_node.shutdown()
    assert uninstalled and not rclpy.ok()

    def broken():
        raise RCLError("some other failure")
    rclpy._ok, rclpy.shutdown = True, broken
    with pytest.raises(RCLError):
        rclpy_node.shutdown()
