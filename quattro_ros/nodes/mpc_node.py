"""``mpc_node``: receding-horizon iLQR / iLQR-TF on the graph.

Subscribes ``state``, ``reset`` (a plant reset drops the warm start) and
``reference`` (a Float64MultiArray of n values, label ``reference``: holds
that state as a fixed goal until the ``reference`` parameter is set again). For
each solve it publishes ``mpc/cost``, ``mpc/solution`` (the first control, stamped
with the stamp of the state it answers), ``mpc/command`` (the same control,
unstamped, for clients that want a plain array) and, for the quadrotor,
``mpc/predicted_path``; ``/diagnostics`` has solve time and phases, iterations,
fallbacks, stale states, rejected messages, active backend and solver, and how
many recent solves outlasted the control period (``control.realtime.late_solves``).

Solves the newest valid state (``rate_hz`` = 0: once per spin, after every
sample at hand was taken and validated, so a burst or a backlog after a freeze
never turns into solves of old states) or on a ROS-time timer from the newest
state.

The contract with the blender (see ``blender_node``): every solution answers one
state and says which. When there is no valid solve for the newest state, nothing
is published, and the blender's LQR takes over once the last solution is more than
its ``stale_timeout`` older than the current state. That covers a state that is
stale when it is taken (``control.realtime.StateGate``: it waited longer than
``stale_timeout`` wall seconds since the simulator published it), a solve that
raised, and a dead or frozen MPC. After such a gap the warm start is dropped.

Runtime changes of ``solver``, ``inference_backend``, ``model_path`` and
``fpga_transport`` load the new predictor on a worker thread
(``inference.swap.PredictorSwap``); solves keep the old one until the new one is
built and warmed up, then swap at the next solve. A load that fails leaves exact
iLQR in charge, and the diagnostics say why.
"""
from __future__ import annotations

from quattro_msgs_py import MessageError, conversions as cv, qos, topics
from quattro_ros.assembly import DERIVATIVES, REFERENCES
from quattro_ros.inference.fpga import params as fpga_params
from quattro_ros.inference.fpga.transports import TRANSPORTS as FPGA_TRANSPORTS
from quattro_ros.inference.registry import BACKENDS as REGISTERED_BACKENDS
from quattro_ros.nodes.common import Diagnostics, Rejections, input_qos, run_main, stamp_of
from quattro_ros.nodes.parameters import NodeParameters, Param, Table, declare_settings
from quattro_ros.control.realtime import Restart, StateGate
from quattro_ros.control.settings import SolverSettings
from quattro_ros.inference.swap import PredictorSwap
from quattro_ros.nodes.solve_stats import SolveStats
from quattro_ros.systems import FD_SCHEMES, SYSTEMS

BACKENDS = tuple(REGISTERED_BACKENDS)    # the names alone: a backend's module is imported when it is made
TRANSPORTS = tuple(FPGA_TRANSPORTS)
_SOLVER = SolverSettings()    # the solver parameters' defaults are the solver's own
# The parameters that are SolverSettings fields of the same name (settable while running).
SOLVER_PARAMETERS = ("max_iterations", "tolerance", "predictor_budget_ms", "time_budget_ms", "tf_refresh_every",
                     "tf_refresh_iterations", "tf_recycle", "recycle_every", "recycle_steps", "recycle_check", "tf_confirm")


def _rules(settings, system) -> None:
    """The checks of the values together (at start, and of every set before anything is applied)."""
    from quattro_ros.assembly.factory import make_reference
    from quattro_ros.inference.registry import list_backends

    if settings.dt and abs(settings.dt - system.dt) > 1e-12:
        raise ValueError(f"dt={settings.dt} s but the {system.name} model steps dt={system.dt} s; the MPC's "
                         f"model dt is fixed by the system: set dt:={system.dt} or leave it out")
    if settings.inference_backend not in list_backends():
        raise ValueError(f"unknown inference_backend '{settings.inference_backend}'; available: "
                         f"{', '.join(list_backends())}")
    _SOLVER.replace(**{name: getattr(settings, name) for name in SOLVER_PARAMETERS})
    make_reference(system, settings.reference)


PARAMETERS = Table("mpc_node", (
    Param("system", "cartpole", f"system to control: {' or '.join(SYSTEMS)}, or the path of a task file",
          read_only=True),
    Param("horizon", 0, "MPC horizon in model steps (0 = the system's default)", read_only=True,
          value_range=(0, 1000, 1)),
    Param("dt", 0.0, "model step in s; must equal the system's model dt (0 = the system's)", read_only=True),
    Param("solver", "ilqr_tf", "ilqr (exact) or ilqr_tf (transformer-predicted backward pass)",
          choices=("ilqr", "ilqr_tf"), reload=True),
    Param("prompt_len", 0, "exact final steps prompting the predictor (0 = the system's default)",
          read_only=True, value_range=(0, 1000, 1)),
    Param("inference_backend", "torch", "gain predictor backend: torch, onnxruntime or fpga", choices=BACKENDS,
          reload=True),
    Param("fpga_transport", "cosim",
          "fpga backend transport: cosim (C simulation), pynq, xrt or emulate (bit-exact ap_fixed emulation)",
          choices=TRANSPORTS, reload=True),
    *(Param(name, default, description, choices=choices, value_range=value_range, reload=True)
      for name, default, description, choices, value_range, _keyword in fpga_params.FPGA_PARAMETERS),
    Param("model_path", "", "checkpoint directory ('' = the shipped models/<system>)", reload=True),
    Param("max_iterations", _SOLVER.max_iterations, "iLQR iterations per solve", value_range=(1, 1000, 1)),
    Param("tolerance", _SOLVER.tolerance, "relative cost change that ends the iterations",
          value_range=(1e-12, 1.0)),
    Param("predictor_budget_ms", _SOLVER.predictor_budget_ms, "discard predictions slower than this (0 = no budget)",
          value_range=(0.0, 1e6)),
    Param("time_budget_ms", _SOLVER.time_budget_ms, "wall ms a solve may take: after its first iteration the next "
          "runs only if it would end within this, at the pace so far (0 = no budget)", value_range=(0.0, 1e6)),
    Param("tf_refresh_every", _SOLVER.tf_refresh_every, "iLQR-TF: every N-th solve is an exact refresh (0 = never)",
          value_range=(0, 1000000, 1)),
    Param("tf_refresh_iterations", _SOLVER.tf_refresh_iterations,
          "iLQR-TF: exact iterations of a refresh solve (0 = the whole solve)", value_range=(0, 1000, 1)),
    Param("tf_recycle", _SOLVER.tf_recycle, "iLQR-TF: after a rejected prediction, try the derivatives already "
          "at hand before linearizing the whole horizon"),
    Param("tf_confirm", _SOLVER.tf_confirm, "iLQR-TF: a predicted step ends a solve only if the full backward pass "
          "on the derivatives at hand agrees (no linearization)"),
    Param("recycle_every", _SOLVER.recycle_every, "every N-th solve begins with the last solve's derivatives, "
          "shifted, instead of a linearization (0 = never; either solver)", value_range=(0, 1000000, 1)),
    Param("recycle_steps", _SOLVER.recycle_steps, "iterations a recycling solve may run on those derivatives "
          "before it linearizes (either solver)", value_range=(1, 1000, 1)),
    Param("recycle_check", _SOLVER.recycle_check, "a recycling solve's second and later steps end it when their "
          "backward pass expects no decrease worth the stopping test (no forward pass; either solver)"),
    Param("threads", 1, "threads of the MuJoCo finite differences (derivatives:=mujoco)", read_only=True,
          value_range=(1, 64, 1)),
    Param("fd_scheme", "centered", "finite differences of derivatives:=fd and mujoco: centered (2 steps per "
          "column) or forward (1, about half the linearization time)", read_only=True, choices=FD_SCHEMES),
    Param("rate_hz", 0.0, "solve rate on the node clock, simulated time with use_sim_time:=true (0 = solve on each state message)", read_only=True,
          value_range=(0.0, 10000.0)),
    Param("stale_timeout", 0.2, "wall s a state may wait before it is solved; an older one is not solved, "
          "and the warm start is dropped after such a gap", value_range=(1e-4, 3600.0)),
    Param("derivatives", "analytic", "Jacobians: analytic, fd or mujoco", read_only=True,
          choices=DERIVATIVES),
    Param("reference", "hover", "hover (the system's goal) or figure8 (quadrotor)", choices=REFERENCES),
    Param("record_path", "", "write per-solve timings, iteration counts and costs to this .npz at exit "
          "('' = off; the newest RECORD_LIMIT solves are kept)", read_only=True),
), rules=_rules)
# A change of one of these loads a new predictor, on a worker thread.
RELOAD_ON = PARAMETERS.names(reload=True)


class MpcNode:
    def __init__(self, argv=None):
        from quattro_ros import middleware
        from quattro_msgs_py.robot import contract_for
        from quattro_ros.assembly.factory import make_mpc, make_reference

        self.node = middleware.create_node("mpc_node", argv=argv)
        log = self.node.get_logger()
        # A task file's mpc: settings are this robot's defaults; the command line still wins.
        p, self.system = declare_settings(self.node, PARAMETERS, task_defaults=True)
        self.contract = contract_for(self.system)
        self.derivatives = p.derivatives
        self.mpc, notes = make_mpc(self.system, "ilqr", self.derivatives, horizon=p.horizon or None,
                                   prompt_len=p.prompt_len or None, reference=make_reference(
                                       self.system, p.reference), threads=p.threads,
                                   fd_scheme=p.fd_scheme,
                                   **{name: getattr(p, name) for name in SOLVER_PARAMETERS})
        self.rejections = Rejections(log)
        rate = p.rate_hz
        self.solves = SolveStats(1e3 / rate if rate > 0 else 1e3 * self.system.control_period,
                                 record=bool(p.record_path))
        self.stats = self.solves.counts
        self.notes = list(notes)
        self.gate = StateGate()
        self.state_pending = False         # a valid state arrived that has not been solved yet
        self.swap = PredictorSwap(self.mpc, self._build, self._describe, log)
        self.loader = self.swap.loader

        # Load the requested predictor now (blocking is fine before we subscribe), then warm up.
        self.swap.apply(self.swap.load(self._config(p)), initial=True)
        warm_s = self.mpc.warmup()
        log.info(f"warmed up in {warm_s:.2f} s: solver {self.mpc.settings.solver}, backend {self.swap.status}")

        self.cost_pub = self.node.create_publisher(topics.FLOAT64, topics.MPC_COST, qos.COST)
        self.solution_pub = self.node.create_publisher(topics.JOINT_STATE, topics.MPC_SOLUTION, qos.COMMAND)
        self.actuators = self.contract.actuators
        self.cmd_pub = self.node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.MPC_COMMAND, qos.COMMAND)
        self.path_pub = (self.node.create_publisher(topics.PATH, topics.PREDICTED_PATH, qos.PATH)
                         if self.contract.path(self.system.x_goal[None]) is not None else None)
        self.diag = Diagnostics(self.node)
        self.params = NodeParameters(self.node, PARAMETERS, p, self.system, apply=self.apply_parameters)
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.REFERENCE, self.on_reference,
                                      input_qos(qos.REFERENCE))
        # A plant reset makes the warm start (the plan from the old state) worthless: forget it.
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.RESET, self.on_reset, input_qos(qos.RESET))
        if rate > 0:
            self.node.create_timer(1.0 / rate, self.on_timer)
        # Subscribing to state last: a matched state subscription means "warmed up and ready".
        self.reader = self.contract.reader()
        for topic, kind in self.contract.state_topics:
            self.node.create_subscription(kind, topic, self.on_state, input_qos(qos.STATE), with_source_time=True)

    # ------------------------------------------------------------ predictor loading
    @staticmethod
    def _config(settings) -> dict:
        return {k: getattr(settings, k) for k in RELOAD_ON}

    @staticmethod
    def _describe(config: dict) -> str:
        if config["solver"] == "ilqr":
            return "exact iLQR"
        extra = f" ({fpga_params.describe(config)})" if config["inference_backend"] == "fpga" else ""
        return f"{config['inference_backend']}{extra} ({config['model_path'] or 'shipped model'})"

    def _build(self, config: dict, settings):
        from quattro_ros.assembly.factory import make_predictor
        options = fpga_params.backend_options(config) if config["inference_backend"] == "fpga" else {}
        return make_predictor(self.system, settings, config["inference_backend"], config["model_path"] or None,
                              **options)

    # ------------------------------------------------------------ callbacks
    def apply_parameters(self, old, new, changed: set) -> None:
        """After a successful set (the table's rules checked it whole): what the new settings change."""
        from quattro_ros.assembly.factory import make_reference

        solver = {k: getattr(new, k) for k in SOLVER_PARAMETERS if k in changed}
        if solver:
            self.mpc.set_settings(self.mpc.settings.replace(**solver))
        if "reference" in changed:
            self.mpc.set_reference(make_reference(self.system, new.reference))
            self.stats["reference_updates"] += 1
        if changed & set(RELOAD_ON):
            config = self._config(new)
            self.node.get_logger().info(f"loading {self._describe(config)} in the background")
            self.loader.request(config, self._describe(config))

    def on_reference(self, msg) -> None:
        from quattro_ros.control import ConstantReference
        try:
            kind, values = self.contract.read_reference(msg)
            if kind == "targets":
                self.mpc.extra_cost.set_targets(values)
        except (MessageError, ValueError) as exc:
            self.rejections.reject(topics.REFERENCE, exc)
            return
        if kind == "state":
            self.mpc.set_reference(ConstantReference(values))
        self.stats["reference_updates"] += 1

    def on_reset(self, msg) -> None:
        try:
            self.contract.read_reset(msg)       # what the simulator rejects does not reset the plan
        except MessageError as exc:
            self.rejections.reject(topics.RESET, exc)
            return
        self.gate.plant_reset()

    def on_state(self, msg, sent: float) -> None:
        taken = self.gate.clock()
        try:
            x = self.reader.read(msg)
        except MessageError as exc:
            self.rejections.reject(topics.STATE, exc)
            return
        if x is None:        # half a state (a free base's Odometry): its JointState completes it
            return
        self.gate.take(x, stamp_of(msg), sent, taken)
        # rate_hz = 0: solved by run() once the samples at hand are all taken, the newest only.
        self.state_pending = self.params.values.rate_hz == 0

    def on_timer(self) -> None:
        self.control()

    def control(self) -> None:
        state = self.gate.latest
        if state is None:
            return
        stale_timeout = self.params.values.stale_timeout
        age = self.gate.stale(stale_timeout)
        if age is not None:
            self.stats["stale_states"] += 1
            if self.stats["stale_states"] == 1 or self.stats["stale_states"] % 100 == 0:
                self.node.get_logger().warning(
                    f"state waited {age:.3f} s (> stale_timeout {stale_timeout:g} s): not solved, no command "
                    f"published ({self.stats['stale_states']} so far); the blender's LQR acts meanwhile")
            return
        self.swap.swap_if_ready()
        t = state.stamp      # the reference's time is the states' time (0 throughout for unstamped states)
        restart = self.gate.restart(t, stale_timeout)
        if restart is not None:
            self.stats["warm_start_resets"] += restart is Restart.GAP
            self.mpc.reset()
        try:
            report = self.mpc.solve(state.x, t)
        except Exception as exc:  # noqa: BLE001 - the node never dies on a solve; no command for this state
            self.stats["solve_errors"] += 1
            self.rejections.reject("solve", exc)
            return
        self.gate.solved(state)
        types = self.node.types
        self.cost_pub.publish(cv.cost_to_msg(types, report.cost))
        self.solution_pub.publish(cv.solution_to_msg(types, report.u, t, self.actuators))
        self.cmd_pub.publish(self.contract.command_message(types, report.u))
        callback_ms = self.gate.since_taken_ms(state)
        if self.path_pub is not None:
            self.path_pub.publish(cv.path_from_positions(types, self.contract.path(report.X), stamp=t))
        self.solves.add(report, t, callback_ms)

    # ------------------------------------------------------------ diagnostics
    def diagnostic_values(self):
        s, swap = self.mpc.settings, self.swap
        self.stats.update(swaps=swap.swaps, load_failures=swap.load_failures)
        values = {"system": self.system.name, "solver": s.solver, "solver_requested": self.params.values.solver,
                  "backend": self.mpc.predictor.name if (self.mpc.predictor is not None and s.solver ==
                                                               "ilqr_tf") else "none",
                  "backend_requested": self.params.values.inference_backend,
                  "backend_status": swap.status, "horizon": s.horizon, **self.stats,
                  **self.rejections.values()}
        if self.loader.loading:
            values["loading"] = self.loader.loading
        if swap.error:
            values["backend_error"] = swap.error
        if self.notes:
            values["notes"] = "; ".join(self.notes)
        values.update(self.solves.values())
        level, message = cv.OK, f"{s.solver} via {swap.status}"
        if swap.error:
            level, message = cv.WARN, swap.error
        elif self.stats["stale_states"] or self.stats["solve_errors"]:
            level, message = cv.WARN, (f"{self.stats['stale_states']} stale states and {self.stats['solve_errors']} "
                                       f"failed solves left unanswered (the blender's LQR acted)")
        elif self.solves.late()[1]:
            level, message = cv.WARN, self.solves.late_message()
        return values, level, message

    def run(self) -> None:
        from quattro_ros import middleware
        while middleware.ok():
            self.node.spin_once(0.05)
            if self.state_pending:
                self.state_pending = False
                self.control()
            self.diag.maybe_publish(self.diagnostic_values)

    def destroy(self) -> None:
        path = self.params.values.record_path
        if path and self.solves.record is not None:
            self.solves.record.save(path)
        self.diag.publish_final(self.diagnostic_values)
        self.node.destroy()


def main(argv=None) -> int:
    return run_main("mpc_node", MpcNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
