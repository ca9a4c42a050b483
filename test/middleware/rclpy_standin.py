"""A minimal stand-in for rclpy, for the rclpy adapter's tests where rclpy is not importable; imported by
name (``from rclpy_standin import adapter``).

Its parameter semantics are rclpy's (Jazzy, ``rclpy/node.py``): ``add_on_set_parameters_callback`` and
``add_post_set_parameters_callback`` insert at the front (the callback added last runs first); a set runs
the on-set callbacks until one refuses, then stores the values, then runs the post-set callbacks. A
read-only parameter is refused before any callback, as rclpy's descriptor check does.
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
        self._params, self._callbacks, self._post_set, self.created = {}, [], [], []
        self._descriptors = {}
        self.context = None

    def get_name(self): return self._name
    def get_namespace(self): return self._ns
    def get_fully_qualified_name(self): return self._ns.rstrip("/") + "/" + self._name

    def declare_parameter(self, name, value, descriptor):
        if name in self._parameter_overrides:
            value = self._parameter_overrides[name].value
        self._params[name] = _Parameter(name, value)
        self._descriptors[name] = descriptor
        self.created.append(("descriptor", name, descriptor))
        return self._params[name]

    def get_parameter(self, name): return self._params[name]
    def add_on_set_parameters_callback(self, cb): self._callbacks.insert(0, cb)     # rclpy: newest first
    def add_post_set_parameters_callback(self, cb): self._post_set.insert(0, cb)

    def set_parameters_atomically(self, params):
        for p in params:
            descriptor = self._descriptors.get(p.name)
            if descriptor is not None and descriptor.read_only:
                return _Msg(False, f"Trying to set a read-only parameter: {p.name}.")
        for cb in self._callbacks:
            result = cb(params)
            if not result.successful:
                return result
        for p in params:
            self._params[p.name] = p
        for cb in self._post_set:
            cb(params)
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


