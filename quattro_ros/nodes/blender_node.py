"""``blender_node``: u = w u_mpc + (1 - w) u_lqr on each state, published on ``command``.

``w = blend_weight(J, eps_low, eps_high)`` from the MPC's last ``mpc/cost``;
``u_lqr`` is LQR around the reference (``reference`` parameter: hover /
figure8, or a fixed state received on the ``reference`` topic).

The contract with ``mpc_node``: each ``mpc/solution`` (JointState) answers one
state and carries that state's stamp. A solution acts on the state in hand only
while that state is at most ``stale_timeout`` (in the states' own time base, the
stamps; default two control periods, at most ``MAX_STALE_PERIODS``: an answer
older than that acts open loop on a state it was not computed for) newer than
the state the solution answers; otherwise LQR acts alone. (States without a
stamp give no state time: then a solution acts while it arrived at most
``stale_timeout`` ago on this node's monotonic clock.)
So a frozen, dead, starved or overrunning MPC hands over to LQR within
``stale_timeout`` of state time, whatever the clocks of the processes say, and
blending resumes with the first fresh solution. The MPC publishes nothing for a
state it could not solve. Both transitions are logged and counted in
``/diagnostics``. No clock is compared with another: ``use_sim_time`` does not
matter here.

``mpc/command`` (the same control, unstamped) is not read: without a stamp its
freshness could only be judged on this node's clock. A controller that takes the
MPC's place publishes ``mpc/solution``.

``mpc_wait`` > 0 (lockstep): send each state's command only with the MPC's
solution for that very state (matched by stamp), waiting up to ``mpc_wait`` wall
seconds for it (not at all while the MPC is stale); on timeout the newest usable
solution, else LQR. 0 (realtime): send at once with the newest usable solution
(usually the previous state's), and once more when the solution for this very
state arrives: the simulator applies the newest command it has when the period
ends, so an MPC that answers within the period acts without a period's delay.

``record_path`` (npz): per command sent, the state's stamp, the mode, the blend
weight, the MPC answer used (the stamp it answers, its age), u, u_lqr and u_mpc.
"""
from __future__ import annotations

import math
import time


from quattro_msgs_py import MessageError, conversions as cv, qos, topics
from quattro_ros.assembly import REFERENCES
from quattro_ros.nodes import scheduling
from quattro_ros.nodes.common import Diagnostics, Rejections, input_qos, run_main, stamp_of
from quattro_ros.nodes.parameters import NodeParameters, Param, Table, declare_settings
from quattro_ros.control.blend import OutputBlend
from quattro_ros.control.realtime import MAX_STALE_PERIODS, STALE_PERIODS, AnswerGate, answer_timeout
from quattro_ros.nodes.records import Record
from quattro_ros.systems import SYSTEMS


def thresholds(settings, system) -> tuple[float, float]:
    """(eps_low, eps_high) with -1 standing for the system's own; ValueError unless 0 <= low < high."""
    lo, hi = settings.eps_low, settings.eps_high
    return OutputBlend.thresholds(system, None if lo < 0 else lo, None if hi < 0 else hi)


def _rules(settings, system) -> None:
    from quattro_ros.assembly.factory import make_reference
    thresholds(settings, system)
    make_reference(system, settings.reference)


PARAMETERS = Table("blender_node", (
    Param("system", "cartpole", f"system to control: {' or '.join(SYSTEMS)}, or the path of a task file",
          read_only=True),
    Param("eps_low", -1.0, "MPC cost J at or below which only LQR acts (-1 = the system's threshold)",
          value_range=(-1.0, 1e9)),
    Param("eps_high", -1.0, "MPC cost J at or above which only the MPC acts (-1 = the system's threshold)",
          value_range=(-1.0, 1e9)),
    Param("command_joints", [""], "the order of the command array: actuator (or joint) names, e.g. a "
          "forward_command_controller's joints ([''] = the system's actuator order)", read_only=True),
    Param("stale_timeout", 0.0, "s of state time: a solution for an older state is ignored and LQR acts alone "
          f"(0 = {STALE_PERIODS} control periods of the system; at most {MAX_STALE_PERIODS}: a larger value is "
          "cut to that, with a warning)", value_range=(0.0, 3600.0)),
    Param("mpc_wait", 0.0, "wall s to wait for the MPC's answer to each state (lockstep; 0 = do not wait)",
          value_range=(0.0, 60.0)),
    Param("reference", "hover", "hover (the system's goal) or figure8 (quadrotor)", choices=REFERENCES),
    Param("record_path", "", "write per command sent (one or two per state): the state's t, mode, blend weight, "
          "the age of the MPC answer used, and u, u_lqr, u_mpc, to this .npz at exit ('' = off; the newest "
          "RECORD_LIMIT commands are kept)", read_only=True),
    scheduling.PARAM,
), rules=_rules)

RECORD_LIMIT = 1_000_000      # commands kept for record_path (1.5 to 3 h at 100 Hz): a node must not grow
# What record_path holds per command sent, one column each; then u, u_lqr and u_mpc (m columns each; u_mpc NaN
# where LQR acted alone).
RECORD_FIELDS = {name: 0 for name in ("t", "wall_s", "blend", "w", "answer_t", "answer_age_s", "refined", "cost",
                                      "solutions")}


class BlenderNode:
    def __init__(self, argv=None):
        from quattro_ros import middleware
        from quattro_msgs_py.robot import contract_for
        from quattro_ros.assembly.factory import make_lqr, make_reference

        self.node = middleware.create_node("blender_node", argv=argv)
        p, s = declare_settings(self.node, PARAMETERS)
        self.system = s
        self.blend = OutputBlend.for_system(s, *thresholds(p, s))
        self.contract = contract_for(s)
        names = [n for n in p.command_joints if n]
        self.command_order = names or None
        if names:
            self.contract.order(names)                       # every actuator once, or a clear error now
        self.lqr = make_lqr(s)
        self.lqr.command(s.x_goal)                           # first call outside the control loop
        self.reference = make_reference(s, p.reference)
        self.actuators = self.contract.actuators
        self.rejections = Rejections(self.node.get_logger())
        self.stale_timeout = self._stale_timeout(p.stale_timeout)
        self.counts = {"outputs": 0, "lqr_outputs": 0, "to_lqr": 0, "to_blend": 0, "mpc_wait_timeouts": 0,
                       "mpc_solutions": 0, "refined_outputs": 0}
        self.J = math.nan
        self.answers = AnswerGate()
        self.x, self.stamp = None, None
        self.waiting_until = None            # monotonic deadline while waiting for this state's solution
        self.state_pending = False           # a valid state arrived that has no command yet
        self.refined = False                 # realtime: the state's own solution already sent a second command
        self.mode = "lqr"
        self.transition_t = None             # state time of the last blend <-> LQR transition
        self.w_last, self.w_sum = 0.0, 0.0
        self.record = Record(RECORD_LIMIT, {**RECORD_FIELDS, "u": s.m, "u_lqr": s.m, "u_mpc": s.m}) \
            if p.record_path else None

        self.pub = self.node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, qos.COMMAND)
        self.diag = Diagnostics(self.node)
        self.params = NodeParameters(self.node, PARAMETERS, p, s, apply=self.apply_parameters)
        # Cost before solution: when both are pending, the cost of a solve is read before its solution.
        self.node.create_subscription(topics.FLOAT64, topics.MPC_COST, self.on_cost, qos.COST)
        self.node.create_subscription(topics.JOINT_STATE, topics.MPC_SOLUTION, self.on_solution,
                                      input_qos(qos.COMMAND))
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.REFERENCE, self.on_reference,
                                      input_qos(qos.REFERENCE))
        # The MPC's subscriptions exist before the state one: ready when state matches.
        self.reader = self.contract.reader()
        for topic, kind in self.contract.state_topics:
            self.node.create_subscription(kind, topic, self.on_state, input_qos(qos.STATE))
        # Also before the first state: rclpy's first log line takes 40 to 90 ms (its logging set-up), which
        # inside the control loop holds the plant on an old command for several periods.
        self.node.get_logger().info(f"{s.name}: LQR blended with the MPC by cost (eps {self.eps[0]:g} to "
                                    f"{self.eps[1]:g}), stale_timeout {self.stale_timeout:.3f} s of state time")
        self.realtime_priority = scheduling.apply_realtime_priority(p.realtime_priority, self.node.get_logger())

    @property
    def eps(self) -> tuple[float, float]:
        """The blend's thresholds in force (``OutputBlend.eps``)."""
        return self.blend.eps

    @eps.setter
    def eps(self, value) -> None:
        self.blend.eps = value

    def _stale_timeout(self, value: float) -> float:
        """The stale_timeout in force for the parameter's ``value``: 0 is the default, and more than
        ``MAX_STALE_PERIODS`` control periods is cut to that, with a warning."""
        timeout, cut = answer_timeout(value, self.system.control_period)
        if cut:
            self.node.get_logger().warning(
                f"stale_timeout {value:g} s is more than {MAX_STALE_PERIODS} control periods of {self.system.name} "
                f"({timeout:g} s); an MPC answer that old would act open loop on a state it was not computed for: "
                f"using {timeout:g} s")
        return timeout

    # ------------------------------------------------------------ callbacks
    def apply_parameters(self, old, new, changed: set) -> None:
        """After a successful set (the table's rules checked it whole): what the new settings change."""
        from quattro_ros.assembly.factory import make_reference
        self.eps = thresholds(new, self.system)
        if "stale_timeout" in changed:
            self.stale_timeout = self._stale_timeout(new.stale_timeout)
        if "reference" in changed:
            self.reference = make_reference(self.system, new.reference)

    def on_reference(self, msg) -> None:
        from quattro_ros.control import ConstantReference
        try:
            kind, values = self.contract.read_reference(msg)
        except MessageError as exc:
            self.rejections.reject(topics.REFERENCE, exc)
            return
        if kind == "state":          # residual targets are the MPC's: LQR holds the goal
            self.reference = ConstantReference(values)

    def on_cost(self, msg) -> None:
        try:
            self.J = cv.msg_to_cost(msg)
        except MessageError as exc:
            self.rejections.reject(topics.MPC_COST, exc)

    def on_solution(self, msg) -> None:
        try:
            stamp, u = cv.msg_to_solution(msg, self.actuators)
        except MessageError as exc:
            self.rejections.reject(topics.MPC_SOLUTION, exc)
            return
        self.answers.arrived(stamp, u)
        self.counts["mpc_solutions"] += 1
        answers_current = self.answers.answers(self.stamp)
        if self.waiting_until is not None and answers_current:
            self.output()
        elif answers_current and not self.state_pending and self.params.values.mpc_wait == 0 \
                and not self.refined:
            # Realtime: the command for this state went out at once with the previous state's solution; the
            # plant applies the newest command it has at the end of the period, so send the exact one too.
            self.refined = True
            self.counts["refined_outputs"] += 1
            self.output()

    def on_state(self, msg) -> None:
        try:
            x = self.reader.read(msg)
        except MessageError as exc:
            self.rejections.reject(topics.STATE, exc)
            return
        if x is None:        # half a state (a free base's Odometry): its JointState completes it
            return
        stamp = stamp_of(msg)
        self.x, self.stamp = x, stamp
        self.answers.state(stamp)
        # Answered by run() once the samples at hand are all taken: the newest state only, so that a node
        # that fell behind (descheduled, starved) sends one command for the current state, not a burst of
        # commands for old ones.
        self.state_pending, self.waiting_until, self.refined = True, None, False

    def on_new_state(self) -> None:
        self.state_pending = False
        wait = self.params.values.mpc_wait
        if wait > 0 and not self.answers.answers(self.stamp) and self.answers.worth_waiting(
                self.stamp, self.stale_timeout, wait):
            self.waiting_until = time.monotonic() + wait
        else:
            self.output()

    # ------------------------------------------------------------ the blend
    def output(self) -> None:
        self.waiting_until = None
        u_lqr = self.lqr.command(self.x, self.reference.sample(self.stamp, self.system.dt, 1)[0])
        u_mpc = self.answers.usable(self.stamp, self.stale_timeout)
        mode = "lqr" if u_mpc is None else "blend"
        if mode != self.mode:
            self.counts["to_lqr" if mode == "lqr" else "to_blend"] += 1
            self.node.get_logger().info(f"t={self.stamp:.3f}: " + (
                f"no MPC solution for a state within stale_timeout ({self._solution_age()}): pure LQR"
                if mode == "lqr" else "fresh MPC solutions: blending again"))
            self.mode, self.transition_t = mode, self.stamp
        u, w = self.blend(u_mpc, u_lqr, self.J)
        self.counts["lqr_outputs"] += u_mpc is None
        self.w_last, self.w_sum = w, self.w_sum + w
        self.counts["outputs"] += 1
        self.pub.publish(self.contract.command_message(self.node.types, u, self.command_order))
        if self.record is not None:
            answer_t = math.nan if self.answers.answer is None else self.answers.answer.stamp
            self.record.append(t=self.stamp, wall_s=time.monotonic(), blend=u_mpc is not None, w=w, answer_t=answer_t,
                               answer_age_s=self.stamp - answer_t, refined=self.refined, cost=self.J,
                               solutions=self.counts["mpc_solutions"], u=u, u_lqr=u_lqr,
                               u_mpc=math.nan if u_mpc is None else u_mpc)

    def _solution_age(self) -> str:
        age = self.answers.age(self.stamp)
        return "none yet" if age is None else f"the last answers a state {age:.3f} s older"

    # ------------------------------------------------------------ loop, diagnostics
    def run(self) -> None:
        from quattro_ros import middleware
        while middleware.ok():
            deadline = self.waiting_until
            timeout = 0.05 if deadline is None else max(0.0, min(0.05, deadline - time.monotonic()))
            self.node.spin_once(timeout)
            if self.state_pending:
                self.on_new_state()
            if self.waiting_until is not None and time.monotonic() >= self.waiting_until:
                self.counts["mpc_wait_timeouts"] += 1
                self.output()
            self.diag.maybe_publish(self.diagnostic_values)

    def diagnostic_values(self):
        n = max(self.counts["outputs"], 1)
        values = {"system": self.system.name, "mode": self.mode, "realtime_priority": self.realtime_priority,
                  "stale_timeout_s": f"{self.stale_timeout:.4f}", **self.counts,
                  "blend_weight_last": f"{self.w_last:.4f}", "blend_weight_mean": f"{self.w_sum / n:.4f}",
                  "mpc_cost_last": f"{self.J:.6g}",
                  "mpc_solution_age_s": "none" if self.answers.answer is None or self.stamp is None
                  else f"{self.answers.age(self.stamp):.4f}",
                  "mpc_solution_t": "none" if self.answers.answer is None else f"{self.answers.answer.stamp:.4f}",
                  "last_transition_t": "none" if self.transition_t is None else f"{self.transition_t:.4f}",
                  **self.rejections.values()}
        level, message = cv.OK, f"mode {self.mode}"
        if self.mode == "lqr" and self.counts["outputs"]:
            level, message = cv.WARN, "no fresh MPC solution: pure LQR"
        if self.rejections.total:
            message += f"; {self.rejections.total} rejected messages"
        return values, level, message

    def write_record(self) -> None:
        path = self.params.values.record_path
        if not path or self.record is None:
            return
        self.record.save(path, stale_timeout_s=self.stale_timeout)

    def destroy(self) -> None:
        self.write_record()
        self.diag.publish_final(self.diagnostic_values)
        self.node.destroy()


def main(argv=None) -> int:
    return run_main("blender_node", BlenderNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
