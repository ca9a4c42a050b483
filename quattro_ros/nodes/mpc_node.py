"""``mpc_node``: receding-horizon iLQR / iLQR-TF on the graph.

Subscribes ``state``, ``reset`` (a plant reset drops the warm start) and
``reference`` (a Float64MultiArray of n values, label ``reference``: holds
that state as a fixed goal until the ``reference`` parameter is set again). For
each solve it publishes ``mpc/cost``, ``mpc/solution`` (the first control, stamped
with the stamp of the state it answers), ``mpc/command`` (the same control,
unstamped, for clients that want a plain array) and, for the quadrotor,
``mpc/predicted_path``; ``/diagnostics`` has solve time and phases, iterations,
fallbacks, stale states, rejected messages, active backend and solver, and how
many recent solves outlasted the control period (a warning past 5 %).

Solves the newest valid state (``rate_hz`` = 0: once per spin, after every
sample at hand was taken and validated, so a burst or a backlog after a freeze
never turns into solves of old states) or on a ROS-time timer from the newest
state.

The contract with the blender (see ``blender_node``): every solution answers one
state and says which. When there is no valid solve for the newest state, nothing
is published, and the blender's LQR takes over once the last solution is more than
its ``stale_timeout`` older than the current state. That covers a state that is
stale when it is taken (it waited longer than ``stale_timeout`` wall seconds
since the simulator published it: this process was frozen or starved), a solve
that raised, and a dead or frozen MPC. After such a gap the warm start is
dropped: a plan for a state seconds old is no starting point.

A state's age is measured on the wall clock from its publication (the DDS source
timestamp), less the smallest such delay seen recently, so it needs no common
time base: states stamped in simulated time work with or without
``use_sim_time``, and a constant clock offset between hosts cancels out.

Runtime changes of ``solver``, ``inference_backend``, ``model_path`` and
``fpga_transport`` load the new predictor on a worker thread; solves keep the
old one until the new one is built and warmed up, then swap at the next
solve. A load that fails leaves exact iLQR in charge, and the diagnostics say why.
"""
from __future__ import annotations

import time

import numpy as np

from quattro_msgs_py import MessageError, conversions as cv, qos, topics
from quattro_ros.assembly import DERIVATIVES, REFERENCES
from quattro_ros.inference.fpga import params as fpga_params
from quattro_ros.inference.fpga.transports import TRANSPORTS as FPGA_TRANSPORTS
from quattro_ros.inference.registry import BACKENDS as REGISTERED_BACKENDS
from quattro_ros.nodes.common import Diagnostics, Rejections, input_qos, run_main, stamp_of
from quattro_ros.nodes.parameters import NodeParameters, Param, Table, declare_settings
from quattro_ros.control.settings import SolverSettings
from quattro_ros.nodes.records import Ring, RunningMean, percentiles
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
DIAGNOSTIC_WINDOW = 1000      # solves the diagnostics' percentiles are over
# More than this share of the window's solves over the control period is a warning: in realtime those answers
# come a period or more late, and on the quadrotor's figure-eight with MuJoCo derivatives such runs were the ones
# that lost the reference, or the vehicle (BENCHMARKS.md, ROS graph).
LATE_SHARE_WARN = 0.05
LATE_MIN_SOLVES = 100         # ... once that many are in the window: not for the first (cold, slow) solves alone
RECORD_LIMIT = 1_000_000      # solves kept for record_path (about 3 h at 100 Hz): a node must not grow
# What record_path holds per solve, one column each, in this order.
RECORD_FIELDS = ("t", "solve_ms", "callback_ms", "iterations", "predicted_iterations", "fallbacks",
                 "recycled_first", "lqr_start", "cost")
DELAY_WINDOW = 1000           # states over which the smallest publication -> take delay is tracked


class MpcNode:
    def __init__(self, argv=None):
        from quattro_ros import middleware
        from quattro_msgs_py.robot import contract_for
        from quattro_ros.inference.swap import BackgroundLoader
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
        self.stats = {"solves": 0, "stale_states": 0, "solve_errors": 0, "warm_start_resets": 0, "fallbacks": 0,
                      "recycled_steps": 0, "recycled_first": 0, "lqr_starts": 0, "predicted_iterations": 0, "swaps": 0, "load_failures": 0,
                      "reference_updates": 0}
        self.solve_ms, self.callback_ms = Ring(DIAGNOSTIC_WINDOW), Ring(DIAGNOSTIC_WINDOW)
        self.iterations = RunningMean()
        self.record = Ring(RECORD_LIMIT, (len(RECORD_FIELDS),)) if p.record_path else None
        self.phase_sum = {}
        self.last = None
        self.last_solved = None            # (stamp, perf_counter) of the last state solved
        self.notes = list(notes)
        self.loader = BackgroundLoader(self._load, discard=lambda result: _close(result[0]))
        self.backend_status = "exact iLQR"
        self.backend_error = ""
        self.latest_state = None           # (x, stamp, age in s when taken, perf_counter when taken)
        self.state_pending = False         # a valid state arrived that has not been solved yet
        self.delays = Ring(DELAY_WINDOW)   # publication -> take delays (s, sender's clock vs ours)

        # Load the requested predictor now (blocking is fine before we subscribe), then warm up.
        result = self._load(self._config(p))
        self._apply(result, initial=True)
        warm_s = self.mpc.warmup()
        log.info(f"warmed up in {warm_s:.2f} s: solver {self.mpc.settings.solver}, backend {self.backend_status}")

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
        self.reset_pending = False
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.RESET, self.on_reset, input_qos(qos.RESET))
        rate = p.rate_hz
        self.period_ms = 1e3 / rate if rate > 0 else 1e3 * self.system.control_period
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

    def _load(self, config: dict):
        """(predictor or None, solver to run, description, error): never raises."""
        from quattro_ros.assembly.factory import NoModelError, make_predictor

        desc = self._describe(config)
        if config["solver"] == "ilqr":
            return None, "ilqr", desc, ""
        options = fpga_params.backend_options(config) if config["inference_backend"] == "fpga" else {}
        settings = self.mpc.settings.replace(solver="ilqr_tf")
        try:
            predictor = make_predictor(self.system, settings, config["inference_backend"],
                                       config["model_path"] or None, **options)
            # Its first (slow) call happens here, not on a control period. Zero inputs of the
            # protocol's shapes: no dynamics model, so nothing is compiled under the GIL meanwhile.
            T, p, n, m = settings.horizon, settings.prompt_len, self.system.n, self.system.m
            predictor.predict(np.zeros((T + 1, n)), np.zeros((p, m * (1 + n))))
        except NoModelError as exc:   # a task robot not trained for yet: the message says how to train one
            return None, "ilqr", desc, str(exc)
        except Exception as exc:  # noqa: BLE001 - any failure leaves exact iLQR in charge
            return None, "ilqr", desc, f"{desc} unavailable ({type(exc).__name__}: {exc}); running exact iLQR"
        return predictor, "ilqr_tf", desc, ""

    def _apply(self, result, initial: bool = False) -> None:
        predictor, solver, desc, error = result
        old = self.mpc.predictor
        self.mpc.set_predictor(predictor)
        self.mpc.set_settings(self.mpc.settings.replace(solver=solver))
        if old is not predictor:
            _close(old)
        log = self.node.get_logger()
        if error:
            self.stats["load_failures"] += 1
            self.backend_status, self.backend_error = "exact iLQR (fallback)", error
            log.warning(error)
        else:
            self.backend_status, self.backend_error = desc, ""
            if not initial:
                log.info(f"now solving with {desc}")
        if not initial:
            self.stats["swaps"] += 1

    def _swap_if_ready(self) -> None:
        result = self.loader.take()
        if result is not None:
            self._apply(result)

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
        self.reset_pending = True

    def on_state(self, msg, sent: float) -> None:
        taken = time.perf_counter()
        try:
            x = self.reader.read(msg)
        except MessageError as exc:
            self.rejections.reject(topics.STATE, exc)
            return
        if x is None:        # half a state (a free base's Odometry): its JointState completes it
            return
        # How long this sample waited: publication -> now on the wall clock, less the smallest delay seen
        # lately (transport latency and any clock offset between the hosts).
        delay = time.time() - sent
        self.delays.append(delay)
        self.latest_state = (x, stamp_of(msg), delay - float(self.delays.values().min()), taken)
        # rate_hz = 0: solved by run() once the samples at hand are all taken, the newest only.
        self.state_pending = self.params.values.rate_hz == 0

    def on_timer(self) -> None:
        self.control()

    def control(self) -> None:
        if self.latest_state is None:
            return
        x, stamp, waited, taken = self.latest_state
        stale_timeout = self.params.values.stale_timeout
        # A timer solves the newest state again and again: its age grows from when it was taken.
        age = waited + time.perf_counter() - taken
        if age > stale_timeout:
            self.stats["stale_states"] += 1
            if self.stats["stale_states"] == 1 or self.stats["stale_states"] % 100 == 0:
                self.node.get_logger().warning(
                    f"state waited {age:.3f} s (> stale_timeout {stale_timeout:g} s): not solved, no command "
                    f"published ({self.stats['stale_states']} so far); the blender's LQR acts meanwhile")
            return
        self._swap_if_ready()
        t = stamp        # the reference's time is the states' time (0 throughout for unstamped states)
        if self.reset_pending or self._after_gap(stamp):
            self.stats["warm_start_resets"] += not self.reset_pending
            self.reset_pending = False
            self.mpc.reset()
        try:
            report = self.mpc.solve(x, t)
        except Exception as exc:  # noqa: BLE001 - the node never dies on a solve; no command for this state
            self.stats["solve_errors"] += 1
            self.rejections.reject("solve", exc)
            return
        self.last_solved = (stamp, time.perf_counter())
        types = self.node.types
        self.cost_pub.publish(cv.cost_to_msg(types, report.cost))
        self.solution_pub.publish(cv.solution_to_msg(types, report.u, stamp, self.actuators))
        self.cmd_pub.publish(self.contract.command_message(types, report.u))
        callback_ms = (time.perf_counter() - taken) * 1e3
        if self.path_pub is not None:
            self.path_pub.publish(cv.path_from_positions(types, self.contract.path(report.X), stamp=t))
        self.last = report
        self.stats["solves"] += 1
        self.stats["fallbacks"] += report.fallbacks
        self.stats["recycled_steps"] += report.recycled_fallbacks    # its published name, read by the benches
        self.stats["recycled_first"] += report.recycled_first
        self.stats["lqr_starts"] += report.lqr_start
        self.stats["predicted_iterations"] += report.predicted_iterations
        self.solve_ms.append(report.solve_ms)
        self.callback_ms.append(callback_ms)
        self.iterations.add(report.iterations)
        if self.record is not None:        # in RECORD_FIELDS' order
            self.record.append((t, report.solve_ms, callback_ms, report.iterations, report.predicted_iterations,
                                report.fallbacks, report.recycled_first, report.lqr_start, report.cost))
        for k, v in report.timings_ms.items():
            self.phase_sum[k] = self.phase_sum.get(k, 0.0) + v

    def _after_gap(self, stamp: float) -> bool:
        """True when the warm start belongs to another time: the last solve was more than stale_timeout ago
        (state time or wall time), or the states' clock went back (a restarted simulator)."""
        if self.last_solved is None:
            return False
        last_stamp, last_wall = self.last_solved
        timeout = self.params.values.stale_timeout
        return (stamp - last_stamp > timeout or stamp < last_stamp
                or time.perf_counter() - last_wall > max(timeout, 1.0))

    # ------------------------------------------------------------ diagnostics
    def diagnostic_values(self):
        s = self.mpc.settings
        requested = self.params.values
        values = {"system": self.system.name, "solver": s.solver, "solver_requested": requested.solver,
                  "backend": self.mpc.predictor.name if (self.mpc.predictor is not None and s.solver ==
                                                         "ilqr_tf") else "none",
                  "backend_requested": requested.inference_backend,
                  "backend_status": self.backend_status, "horizon": s.horizon, **self.stats,
                  **self.rejections.values()}
        if self.loader.loading:
            values["loading"] = self.loader.loading
        if self.backend_error:
            values["backend_error"] = self.backend_error
        if self.notes:
            values["notes"] = "; ".join(self.notes)
        solve_ms = self.solve_ms.values()
        for k, v in percentiles(solve_ms).items():
            values[f"solve_ms_{k}"] = f"{v:.4f}"
        late = int(np.count_nonzero(solve_ms > self.period_ms))
        values["solves_over_period"] = late
        for k, v in percentiles(self.callback_ms.values()).items():
            values[f"callback_ms_{k}"] = f"{v:.4f}"
        if self.iterations.count:
            values["iterations_mean"] = f"{self.iterations.mean:.3f}"
        if self.stats["solves"]:
            for k, v in self.phase_sum.items():
                values[f"phase_ms_mean[{k}]"] = f"{v / self.stats['solves']:.4f}"
        if self.last is not None:
            values.update(cost_last=f"{self.last.cost:.6g}", iterations_last=self.last.iterations,
                          solve_ms_last=f"{self.last.solve_ms:.4f}")
        level, message = cv.OK, f"{s.solver} via {self.backend_status}"
        if self.backend_error:
            level, message = cv.WARN, self.backend_error
        elif self.stats["stale_states"] or self.stats["solve_errors"]:
            level, message = cv.WARN, (f"{self.stats['stale_states']} stale states and {self.stats['solve_errors']} "
                                       f"failed solves left unanswered (the blender's LQR acted)")
        elif solve_ms.size >= LATE_MIN_SOLVES and late > LATE_SHARE_WARN * solve_ms.size:
            level, message = cv.WARN, (f"{late} of the last {solve_ms.size} solves took longer than the "
                                       f"{self.period_ms:g} ms control period: in realtime their answers come late "
                                       "(lower max_iterations, add threads, or run lockstep)")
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
        if path and self.record is not None:
            rows = self.record.values()
            np.savez(path, **{name: rows[:, i] for i, name in enumerate(RECORD_FIELDS)}, dropped=self.record.dropped)
        self.diag.publish_final(self.diagnostic_values)
        self.node.destroy()


def _close(predictor) -> None:
    if predictor is not None and hasattr(predictor, "close"):
        try:
            predictor.close()
        except Exception:  # noqa: BLE001 - a backend that fails to close must not stop the node
            pass


def main(argv=None) -> int:
    return run_main("mpc_node", MpcNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
