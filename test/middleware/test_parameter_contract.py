"""The parameter contract, the same on both middlewares: a set is checked whole before anything changes.

Order: each value's own checks (declared, read-only, type, choices, range), then the on-set checks in the
order they were added; only after all of them passed are the values stored and the post-set callbacks
run (in the order added). A refused set runs no post-set callback and changes no value.

Each case runs on the DDS middleware, on the rclpy adapter over the rclpy stand-in (whose callback order
is rclpy's: newest first), and on rclpy itself where it loads.
"""
import pytest

from quattro_ros.middleware import rclpy_status
from rclpy_standin import adapter  # noqa: F401 - the fixture

HAVE_RCLPY, RCLPY_MISSING = rclpy_status()

KINDS = ["dds", "rclpy_standin",
         pytest.param("rclpy", marks=pytest.mark.skipif(not HAVE_RCLPY, reason=RCLPY_MISSING))]


@pytest.fixture(params=KINDS)
def node(request, monkeypatch):
    """A node of each middleware with ``horizon`` (int in [1, 100]), ``solver`` (a choice), ``model_path``
    (read-only), ``eps`` (float)."""
    kind = request.param
    if kind == "rclpy_standin":
        made = request.getfixturevalue("adapter").create_node("contract_node")
    else:
        if kind == "dds":
            pytest.importorskip("cyclonedds")
        request.getfixturevalue("domain_id")
        from quattro_ros import middleware
        made = middleware.create_node("contract_node", argv=[], implementation=kind)
    made.declare_parameter("horizon", 30, value_range=(1, 100, 1))
    made.declare_parameter("solver", "ilqr_tf", choices=["ilqr", "ilqr_tf"])
    made.declare_parameter("model_path", "", read_only=True)
    made.declare_parameter("eps", 1.0)
    yield made
    if kind != "rclpy_standin":
        made.destroy()
    if kind == "rclpy":
        from quattro_ros.middleware import rclpy_node
        rclpy_node.shutdown()          # the next test's node gets a fresh rclpy.init on its own domain


@pytest.fixture
def calls(node):
    """Two checks and two post-set callbacks on ``node``; every call is recorded in ``calls``, the
    post-set ones with the value the node reports for each name set at that moment."""
    seen = []

    def check(tag):
        def cb(new):
            seen.append((tag, dict(new)))
            return (new.get("horizon") != 13, "13 is refused") if tag == "check A" else (True, "")
        return cb

    def post(tag):
        return lambda new: seen.append((tag, {k: node.get_parameter(k) for k in new}))

    node.add_on_set_parameters_callback(check("check A"))
    node.add_post_set_parameters_callback(post("post A"))
    node.add_on_set_parameters_callback(check("check B"))
    node.add_post_set_parameters_callback(post("post B"))
    return seen


def test_a_good_set_is_checked_in_order_then_applied_in_order(node, calls):
    assert node.set_parameters({"horizon": 40}) == (True, "")
    assert calls == [("check A", {"horizon": 40}), ("check B", {"horizon": 40}),
                     ("post A", {"horizon": 40}), ("post B", {"horizon": 40})]   # stored before post-set


def test_a_check_that_refuses_stops_the_set_before_anything_is_applied(node, calls):
    assert node.set_parameters({"horizon": 13}) == (False, "13 is refused")
    assert calls == [("check A", {"horizon": 13})]
    assert node.get_parameter("horizon") == 30


@pytest.mark.parametrize("values, why", [
    ({"solver": "ILQR"}, "not one of"),
    ({"horizon": 101}, ""),
    ({"model_path": "m"}, "read-only"),
    ({"eps": 0.5, "solver": "sqp"}, "not one of"),        # one bad value refuses the whole set
])
def test_a_value_the_declaration_refuses_reaches_no_callback(node, calls, values, why):
    ok, reason = node.set_parameters(values)
    assert not ok and why in reason, reason
    assert calls == []                                  # the node's checks never saw it, nothing applied
    assert (node.get_parameter("solver"), node.get_parameter("eps"), node.get_parameter("horizon")) == \
        ("ilqr_tf", 1.0, 30)


def test_a_set_of_several_values_is_checked_and_applied_as_one(node, calls):
    assert node.set_parameters({"eps": 2.0, "solver": "ilqr"}) == (True, "")
    assert [tag for tag, _ in calls] == ["check A", "check B", "post A", "post B"]
    assert calls[2][1] == {"eps": 2.0, "solver": "ilqr"}
