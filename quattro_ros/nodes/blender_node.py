"""``blender_node``: u = w u_mpc + (1 - w) u_lqr on each state, published on ``command``.

``w = blend_weight(J, eps_low, eps_high)`` from the MPC's last ``mpc/cost``;
``u_lqr`` is LQR around the reference (``reference`` parameter: hover /
figure8, or a fixed state received on the ``reference`` topic).

Staleness is measured in ROS time (``use_sim_time`` with the simulator's
``/clock``), so lockstep runs are deterministic: when the last valid
``mpc/command`` arrived more than ``stale_timeout`` s of ROS time ago the
blender sends pure LQR; it blends again as soon as fresh MPC commands
return. Both transitions are logged and counted in ``/diagnostics``.

``mpc_wait`` > 0 (lockstep): send each state's command only with the MPC's
answer to that state, waiting up to ``mpc_wait`` *wall* seconds for it (not
at all while the MPC is stale). Float64MultiArray carries no stamp, so the
answer is recognized by order: in lockstep the MPC's answer to state k can
only exist after the blender sent command k-1, so the first ``mpc/command``
received after that output answers state k, whether it arrives before or
after state k itself (two writers, no ordering between them). After an
output that was *not* triggered by an answer (a wait that timed out, pure
LQR), a late answer to the previous state may still be on its way, so only
a command received after the state counts; on timeout the newest command
is used. 0 (realtime): send at once with the newest MPC command.
"""
from __future__ import annotations

import math
import time

import numpy as np

from quattro_msgs_py import MessageError, conversions as cv, qos, topics
from quattro_ros.nodes.common import Diagnostics, Param, Rejections, declare_all, input_qos, run_main, stamp_of
from quattro_ros.systems import SYSTEMS

PARAMETERS = (
    Param("system", "cartpole", "system to control", read_only=True, choices=SYSTEMS),
    Param("eps_low", 0.05, "MPC cost J at or below which only LQR acts", value_range=(0.0, 1e9)),
    Param("eps_high", 1.0, "MPC cost J at or above which only the MPC acts", value_range=(0.0, 1e9)),
    Param("stale_timeout", 0.1, "s (ROS time): an older MPC command is ignored and LQR acts alone",
          value_range=(1e-4, 3600.0)),
    Param("mpc_wait", 0.0, "wall s to wait for the MPC's answer to each state (lockstep; 0 = do not wait)",
          value_range=(0.0, 60.0)),
    Param("reference", "hover", "hover (the system's goal) or figure8 (quadrotor)", choices=("hover", "figure8")),
)


class BlenderNode:
    def __init__(self, argv=None):
        from quattro_ros import middleware
        from quattro_ros.control import LQRController
        from quattro_ros.systems import get_system, make_model
        from quattro_ros.tools.factory import make_reference

        self.node = middleware.create_node("blender_node", argv=argv)
        p = declare_all(self.node, PARAMETERS)
        self._check_eps(p["eps_low"], p["eps_high"])
        s = self.system = get_system(p["system"])
        self.lqr = LQRController(make_model(s), s.lqr_cost, s.x_goal, s.u_goal, s.u_min, s.u_max)
        self.lqr.command(s.x_goal)                           # first call outside the control loop
        self.reference = make_reference(s, p["reference"])
        self.label = topics.COMMAND_LABELS[s.name]
        self.rejections = Rejections(self.node.get_logger())
        self.counts = {"outputs": 0, "lqr_outputs": 0, "to_lqr": 0, "to_blend": 0, "mpc_wait_timeouts": 0,
                       "mpc_commands": 0}
        self.u_mpc, self.t_mpc, self.J = None, None, math.nan
        self.x, self.t_state, self.first_state_t = None, None, None
        self.answered = True                 # the current state already got its command
        self.cmd_since_output = False        # an mpc/command arrived after our last output
        self.last_by_answer = True           # our last output was triggered by the MPC's answer
        self.deadline = None
        self.mode = "lqr"
        self.transition_t = None             # ROS time of the last blend <-> LQR transition
        self.w_last, self.w_sum = 0.0, 0.0

        self.pub = self.node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, qos.COMMAND)
        self.diag = Diagnostics(self.node)
        self.node.add_on_set_parameters_callback(self.on_set_parameters)
        # Cost before command: when both are pending, the cost of a solve is read before its command.
        self.node.create_subscription(topics.FLOAT64, topics.MPC_COST, self.on_cost, qos.COST)
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.MPC_COMMAND, self.on_mpc_command,
                                      input_qos(qos.COMMAND))
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.REFERENCE, self.on_reference,
                                      qos.REFERENCE)
        # The MPC's command subscription exists before the state one: ready when state matches.
        self.node.create_subscription(topics.STATE_TYPES[s.name], topics.STATE, self.on_state, input_qos(qos.STATE))

    @staticmethod
    def _check_eps(lo, hi):
        if not hi > lo >= 0:
            raise ValueError(f"need 0 <= eps_low < eps_high, got eps_low={lo}, eps_high={hi}")

    # ------------------------------------------------------------ callbacks
    def on_set_parameters(self, changes: dict):
        from quattro_ros.tools.factory import make_reference
        lo = changes.get("eps_low", self.node.get_parameter("eps_low"))
        hi = changes.get("eps_high", self.node.get_parameter("eps_high"))
        try:
            self._check_eps(lo, hi)
            reference = make_reference(self.system, changes["reference"]) if "reference" in changes else None
        except ValueError as exc:
            return False, str(exc)
        if reference is not None:
            self.reference = reference
        return True, ""

    def on_reference(self, msg) -> None:
        from quattro_ros.control import ConstantReference
        try:
            x = cv.multiarray_to_array(msg, self.system.n, "reference", what="reference")
        except MessageError as exc:
            self.rejections.reject(topics.REFERENCE, exc)
            return
        self.reference = ConstantReference(x)

    def on_cost(self, msg) -> None:
        try:
            self.J = cv.msg_to_cost(msg)
        except MessageError as exc:
            self.rejections.reject(topics.MPC_COST, exc)

    def on_mpc_command(self, msg) -> None:
        try:
            u = cv.msg_to_command(msg, self.system.m, self.label)
        except MessageError as exc:
            self.rejections.reject(topics.MPC_COMMAND, exc)
            return
        self.u_mpc, self.t_mpc = u, self.node.now()
        self.counts["mpc_commands"] += 1
        self.cmd_since_output = True
        if not self.answered:
            self.output(by_answer=True)

    def on_state(self, msg) -> None:
        try:
            x = cv.msg_to_state(self.system.name, msg)
        except MessageError as exc:
            self.rejections.reject(topics.STATE, exc)
            return
        stamp = stamp_of(msg)
        self.x, self.t_state = x, stamp if stamp > 0 else self.node.now()
        if self.first_state_t is None:
            self.first_state_t = self.t_state
        self.answered = False
        wait = self.node.get_parameter("mpc_wait")
        if wait > 0 and self._worth_waiting():
            if self.last_by_answer and self.cmd_since_output:
                self.output(by_answer=True)           # the answer came in before the state
            else:
                self.cmd_since_output = False         # strict: only a command after this state
                self.deadline = time.monotonic() + wait
        else:
            self.output()

    # ------------------------------------------------------------ the blend
    def mpc_fresh(self) -> bool:
        return self.t_mpc is not None and self.node.now() - self.t_mpc <= self.node.get_parameter("stale_timeout")

    def _worth_waiting(self) -> bool:
        if self.t_mpc is None:   # no MPC command yet: wait for the first one during the first stale_timeout
            return self.node.now() - self.first_state_t <= self.node.get_parameter("stale_timeout")
        return self.mpc_fresh()

    def output(self, by_answer: bool = False) -> None:
        self.answered, self.deadline = True, None
        self.cmd_since_output, self.last_by_answer = False, by_answer
        s, x = self.system, self.x
        x_ref = self.reference.sample(self.t_state, s.dt, 1)[0]
        u_lqr = self.lqr.command(x, x_ref)
        fresh = self.mpc_fresh()
        mode = "blend" if fresh else "lqr"
        if mode != self.mode:
            self.counts["to_lqr" if mode == "lqr" else "to_blend"] += 1
            age = "none yet" if self.t_mpc is None else f"{self.node.now() - self.t_mpc:.3f} s old"
            self.node.get_logger().info(
                f"t={self.t_state:.3f}: " + ("MPC command stale (" + age + "): pure LQR" if mode == "lqr"
                                             else "fresh MPC commands: blending again"))
            self.mode, self.transition_t = mode, self.t_state
        if fresh:
            w = self._weight()
            u = np.clip(w * self.u_mpc + (1.0 - w) * u_lqr, s.u_min, s.u_max)
        else:
            w, u = 0.0, u_lqr
            self.counts["lqr_outputs"] += 1
        self.w_last, self.w_sum = w, self.w_sum + w
        self.counts["outputs"] += 1
        self.pub.publish(cv.command_to_msg(self.node.types, u, self.label))

    def _weight(self) -> float:
        from quattro_ros.control import blend_weight
        return blend_weight(self.J, self.node.get_parameter("eps_low"), self.node.get_parameter("eps_high"))

    # ------------------------------------------------------------ loop, diagnostics
    def run(self) -> None:
        from quattro_ros import middleware
        while middleware.ok():
            timeout = 0.05 if self.deadline is None else max(0.0, min(0.05, self.deadline - time.monotonic()))
            self.node.spin_once(timeout)
            if self.deadline is not None and not self.answered and time.monotonic() >= self.deadline:
                self.counts["mpc_wait_timeouts"] += 1
                self.output()
            self.diag.maybe_publish(self.diagnostic_values)

    def diagnostic_values(self):
        n = max(self.counts["outputs"], 1)
        values = {"system": self.system.name, "mode": self.mode, **self.counts,
                  "blend_weight_last": f"{self.w_last:.4f}", "blend_weight_mean": f"{self.w_sum / n:.4f}",
                  "mpc_cost_last": f"{self.J:.6g}",
                  "mpc_age_s": "none" if self.t_mpc is None else f"{self.node.now() - self.t_mpc:.4f}",
                  "mpc_last_t": "none" if self.t_mpc is None else f"{self.t_mpc:.4f}",
                  "last_transition_t": "none" if self.transition_t is None else f"{self.transition_t:.4f}",
                  **self.rejections.values()}
        level, message = cv.OK, f"mode {self.mode}"
        if self.mode == "lqr" and self.counts["outputs"]:
            level, message = cv.WARN, "MPC stale: pure LQR"
        if self.rejections.total:
            message += f"; {self.rejections.total} rejected messages"
        return values, level, message

    def destroy(self) -> None:
        self.diag.publish_final(self.diagnostic_values)
        self.node.destroy()


def main(argv=None) -> int:
    return run_main("blender_node", BlenderNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
