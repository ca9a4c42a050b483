"""The launcher's summary takes numbers: /diagnostics is parsed once, on receipt, into them."""
import numpy as np

from quattro_msgs_py import conversions as cv
from quattro_msgs_py.dds import types
from quattro_ros.systems import get_system
from quattro_ros.tools.launch.summary import run_summary


def test_diagnostic_values_reads_back_what_diagnostic_status_wrote():
    status = cv.diagnostic_status(types, "/cartpole/mpc_node", {"solves": 408, "solve_ms_p50": 8.4293,
                                                                "solver": "ilqr_tf", "backend_error": "None"})
    assert all(isinstance(kv.value, str) for kv in status.values)          # the wire format is strings
    assert cv.diagnostic_values(status) == {"solves": 408, "solve_ms_p50": 8.4293, "solver": "ilqr_tf",
                                            "backend_error": "None"}


def test_run_summary_from_numbers():
    system = get_system("cartpole")
    t = np.arange(0.0, 1.0, system.dt)
    X = np.tile(system.x_goal, (len(t), 1))
    nodes = ("sim_node", "mpc_node", "blender_node")
    diag = {"mpc_node": {"solver": "ilqr", "solves": 12, "solve_ms_p50": 0.5, "fallbacks": 1.5},
            "sim_node": {"steps": 100}, "blender_node": {}}
    out = run_summary(system, t, X, X.copy(), "hover", diag, {n: 0 for n in nodes}, {n: 0 for n in nodes},
                      {n: f"{n}.log" for n in nodes}, mode="lockstep", namespace="/cartpole", domain_id=7)
    assert out["success"] and out["states_received"] == len(t) and out["final_state_error"] == 0.0
    assert out["solve"]["solves"] == 12 and out["solve"]["ms_p50"] == 0.5
    assert out["solve"]["fallbacks"] is None          # a count that is not an integer is not taken as one
    assert out["sim"]["steps"] == 100 and out["sim"]["timeouts"] is None
    assert out["crashed"] == {} and out["nodes"]["mpc_node"]["log"] == "mpc_node.log"
