"""The DDS middleware's parameter store: typing, overrides, constraints, callbacks."""
import pytest

from quattro_msgs_py.dds import message_class
from quattro_ros.middleware import params as P


def test_declare_uses_override_with_ros_typing():
    store = P.ParameterStore({"horizon": 30, "dt": 1, "undeclared": "kept"})
    assert store.declare("horizon", 10) == 30
    assert store.declare("dt", 0.01) == 1.0 and isinstance(store.get("dt"), float)  # int accepted for float
    assert store.declare("solver", "ilqr") == "ilqr"
    assert store.overrides["undeclared"] == "kept"


def test_declare_rejects_wrong_override_type_and_constraints():
    store = P.ParameterStore({"horizon": "long", "solver": "nope", "rate_hz": 0.0})
    with pytest.raises(P.ParameterError, match="horizon.*integer.*string"):
        store.declare("horizon", 10)
    with pytest.raises(P.ParameterError, match="not one of"):
        store.declare("solver", "ilqr", choices=["ilqr", "ilqr_tf"])
    with pytest.raises(P.ParameterError, match="out of range"):
        store.declare("rate_hz", 50.0, value_range=(1.0, 1000.0))
    store.declare("x", 1)
    with pytest.raises(P.ParameterError, match="already declared"):
        store.declare("x", 2)
    with pytest.raises(P.ParameterError, match="not declared"):
        store.get("y")


def test_set_checks_and_callbacks():
    store = P.ParameterStore()
    store.declare("horizon", 30, value_range=(1, 100))
    store.declare("model_path", "m.pt", read_only=True)
    store.declare("eps", [0.1, 1.0])
    seen = []
    store.add_callback(lambda new: (seen.append(new), (new.get("horizon") != 13, "13 is unlucky"))[1])
    assert store.set({"horizon": 40}) == (True, "") and store.get("horizon") == 40
    assert seen[-1] == {"horizon": 40}
    ok, reason = store.set({"horizon": 13})
    assert not ok and reason == "13 is unlucky" and store.get("horizon") == 40
    assert store.set({"horizon": 0.5})[1].startswith("parameter 'horizon' is of type integer")
    assert store.set({"horizon": 101}) == (False, "parameter 'horizon' = 101 is out of range [1, 100]")
    assert store.set({"model_path": "x"}) == (False, "parameter 'model_path' is read-only")
    assert store.set({"nope": 1}) == (False, "parameter 'nope' is not declared")
    assert store.set({"eps": [1, 2]}) == (True, "") and store.get("eps") == [1.0, 2.0]
    # atomic: one bad value leaves the good one unset
    assert not store.set({"horizon": 50, "model_path": "y"})[0] and store.get("horizon") == 40


def test_range_step():
    store = P.ParameterStore()
    store.declare("n", 10, value_range=(0, 100, 5))
    assert store.set({"n": 15})[0] and not store.set({"n": 17})[0]


@pytest.mark.parametrize("value, ptype", [
    (True, P.BOOL), (3, P.INTEGER), (0.5, P.DOUBLE), ("s", P.STRING), (b"\x01\x02", P.BYTE_ARRAY),
    ([True, False], P.BOOL_ARRAY), ([1, 2], P.INTEGER_ARRAY), ([1.0, 2], P.DOUBLE_ARRAY), (["a"], P.STRING_ARRAY),
    ([], P.DOUBLE_ARRAY),
])
def test_parameter_value_round_trip(value, ptype):
    Value = message_class("rcl_interfaces/ParameterValue")
    assert P.type_of(value) == ptype
    msg = P.to_parameter_value(Value, value)
    back = P.from_parameter_value(Value.deserialize(msg.serialize()))
    assert msg.type == ptype and back == (value if ptype != P.DOUBLE_ARRAY else [float(v) for v in value])


def test_list_filter_like_rclcpp():
    names = ["a", "b.c", "b.d.e"]
    assert [n for n in names if P.list_matches(n, [], 0)] == names
    assert [n for n in names if P.list_matches(n, [], 1)] == ["a"]
    assert [n for n in names if P.list_matches(n, ["b"], 1)] == ["b.c"]
    assert [n for n in names if P.list_matches(n, ["b"], 0)] == ["b.c", "b.d.e"]
