"""``sim_node``: the MuJoCo plant on the graph.

Publishes ``/clock`` then ``state`` (JointState for the cart-pole and for a task
robot's joints, with its free base on ``odom``; Odometry for the quadrotor; the
messages of ``quattro_msgs_py.robot``) once per control period (``control_every``
MuJoCo steps, default the system's control period), applies the latest valid
``command`` (clipped to the actuators' range), and resets to a state sent on
``reset``. Malformed commands / resets are rejected and counted, never fatal.

Modes (``sim_mode``):

- ``realtime``: periods paced to the wall clock (``realtime_factor`` x);
  each period applies the newest command received; a period in which no
  new command arrived counts as *missed*.
- ``lockstep``: publish the state, wait for one valid command, advance one
  period. If none arrives within ``lockstep_timeout`` wall seconds it
  advances holding the last command and counts a timeout. Deterministic: the
  plant sees exactly one command per state.

Both modes first wait (``start_timeout`` wall s, default as long as it takes) until every node named
in ``wait_for_nodes`` subscribes to ``state`` (the MPC subscribes only once it
has warmed up), so the run starts when the controllers are ready. Other
readers of ``state`` (``ros2 topic echo``, a monitor) do not start it.
``/clock`` stays monotonic across resets (time keeps counting).

``duration`` > 0 sim seconds: publish the final state, diagnostics, exit 0.
``record_path`` (npz): t, X, U per period and, per step, the wall latency
from the state's publication to the first valid command (the graph's round trip);
per period also that latency (NaN: no command, a missed period) and, in
realtime, how late this node's own loop woke for the period's end.
"""
from __future__ import annotations

import math
import time

import numpy as np

from quattro_msgs_py import MessageError, conversions as cv, qos, topics
from quattro_ros.middleware import ros_args
from quattro_ros.nodes import scheduling
from quattro_ros.nodes.common import Diagnostics, Rejections, input_qos, run_main
from quattro_ros.nodes.parameters import NodeParameters, Param, Table, declare_settings
from quattro_ros.nodes.records import Record, Ring
from quattro_ros.systems import SYSTEMS

MODES = ("realtime", "lockstep")

PARAMETERS = Table("sim_node", (
    Param("system", "cartpole", f"plant to simulate: {' or '.join(SYSTEMS)}, or the path of a task file",
          read_only=True),
    Param("initial_state", [], "start state in our state order, for a task robot qpos then qvel "
          "([] = the system's default start)", read_only=True),
    Param("sim_mode", "realtime", "realtime (wall-clock paced) or lockstep (one command per state)",
          read_only=True, choices=MODES),
    Param("lockstep_timeout", 1.0, "lockstep: wall seconds to wait for a command before holding the last one",
          value_range=(0.001, 3600.0)),
    Param("start_timeout", 0.0, "wall seconds to wait for wait_for_nodes before starting anyway (0 = as long as "
          "it takes)", value_range=(0.0, 1e6)),
    Param("wait_for_nodes", ["mpc_node", "blender_node"],
          "start once these nodes subscribe to state (relative names are in this node's namespace)"),
    Param("duration", 0.0, "simulated seconds to run, then exit (0 = forever)", value_range=(0.0, 1e9)),
    Param("control_every", 0, "MuJoCo steps per control period (0 = the system's default)",
          read_only=True, value_range=(0, 100000, 1)),
    Param("realtime_factor", 1.0, "realtime mode: simulated seconds per wall second", value_range=(0.01, 100.0)),
    Param("record_path", "", "write t, X, U and round-trip latencies to this .npz at exit ('' = off; the "
          "newest RECORD_LIMIT periods are kept)", read_only=True),
    scheduling.PARAM,
))

RECORD_LIMIT = 1_000_000      # periods kept for record_path (about 3 h at 100 Hz): a node must not grow
WAIT_LOG_S = 5.0              # while waiting for the controllers, say so this often
LATENCY_WINDOW = 2000         # round trips the diagnostics' percentiles are over

class SimNode:
    def __init__(self, argv=None):
        from quattro_ros import middleware
        from quattro_msgs_py.robot import contract_for
        from sim_bridge.closed_loop import steps_per_period
        from sim_bridge.physics import Physics

        self.node = middleware.create_node("sim_node", argv=argv)
        p, self.system = declare_settings(self.node, PARAMETERS)
        self.params = NodeParameters(self.node, PARAMETERS, p, self.system)
        self.contract = contract_for(self.system)
        self.physics = Physics(self.system)
        self.n, self.m = self.physics.n, self.physics.m
        x0 = p.initial_state
        self.x0 = self.contract.user_state(x0) if list(x0) else self.system.start.copy()
        self.mode = p.sim_mode
        self.every = p.control_every or steps_per_period(self.system, self.physics.timestep)
        self.period = self.every * self.physics.timestep

        self.rejections = Rejections(self.node.get_logger())
        self.counts = {"steps": 0, "commands": 0, "timeouts": 0, "missed_periods": 0, "clipped": 0,
                       "resets": 0, "overruns": 0, "diverged": 0}
        self.t_offset = 0.0          # /clock keeps counting across resets
        self.u = self.system.u_goal.copy()      # hover thrust / zero force until the first command
        self.fresh = False           # a valid command arrived since the last state
        self.pending_reset = None
        self.latency_ms, self._published_at = Ring(LATENCY_WINDOW), None
        # Per period t, X, U, its round trip (NaN: none) and wake lateness; and every round trip: only kept
        # when a record is asked for
        self.record = Record(RECORD_LIMIT, {"t": 0, "X": self.n, "U": self.m, "period_latency_ms": 0,
                                            "wake_late_ms": 0}) if p.record_path else None
        self.round_trips = Ring(RECORD_LIMIT) if p.record_path else None
        self._round_trip_ms = math.nan       # this period's round trip (NaN until a command), for the record
        self.x = np.empty(self.n)
        self.physics.reset(self.x0)
        self.physics.state(self.x)

        self.clock_pub = self.node.create_publisher(topics.CLOCK_TYPE, topics.CLOCK, qos.CLOCK_PUB)
        self.state_pubs = {topic: self.node.create_publisher(kind, topic, qos.STATE)
                           for topic, kind in self.contract.state_topics}
        self.state_pub = self.state_pubs[topics.STATE]
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, self.on_command,
                                      input_qos(qos.COMMAND))
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.RESET, self.on_reset, input_qos(qos.RESET))
        self.diag = Diagnostics(self.node)
        self.realtime_priority = scheduling.apply_realtime_priority(p.realtime_priority, self.node.get_logger())

    # ------------------------------------------------------------ callbacks
    def on_command(self, msg) -> None:
        try:
            u = self.contract.read_command(msg)
        except MessageError as exc:
            self.rejections.reject(topics.COMMAND, exc)
            return
        if self._published_at is not None and not self.fresh:
            latency_ms = (time.perf_counter() - self._published_at) * 1e3
            self.latency_ms.append(latency_ms)
            if self.record is not None:
                self.round_trips.append(latency_ms)
                self._round_trip_ms = latency_ms
        self.u = u
        self.fresh = True
        self.counts["commands"] += 1

    def on_reset(self, msg) -> None:
        try:
            x = self.contract.read_reset(msg)
        except MessageError as exc:
            self.rejections.reject(topics.RESET, exc)
            return
        self.pending_reset = np.array(self.x0 if x is None else x, dtype=float)

    # ------------------------------------------------------------ loop
    @property
    def t(self) -> float:
        return self.t_offset + self.physics.time

    def publish_state(self) -> None:
        if self.pending_reset is not None:
            self.t_offset, x, self.pending_reset = self.t, self.pending_reset, None
            self.physics.reset(x)
            self.counts["resets"] += 1
            self.node.get_logger().info(f"reset to {x.tolist()} at t={self.t:.3f} s")
            self.x[:] = x
        else:
            self.physics.state(self.x, ref=self.x)
        t = self.t
        self.clock_pub.publish(cv.clock_msg(self.node.types, t))
        for topic, msg in self.contract.state_messages(self.node.types, self.x, t):
            self.state_pubs[topic].publish(msg)
        self._published_at = time.perf_counter()
        self._round_trip_ms = math.nan
        self.fresh = False

    def advance(self, late_ms: float = 0.0) -> None:
        if self.physics.apply(self.u):
            self.counts["clipped"] += 1
        if self.record is not None:
            self.record.append(t=self.t, X=self.x, U=self.u, period_latency_ms=self._round_trip_ms,
                               wake_late_ms=late_ms)
        self.physics.step(self.every)
        self.counts["steps"] += 1
        if self.physics.diverged:
            # MuJoCo reset the plant to the model's qpos0 by itself; say so, and start over from initial_state.
            self.counts["diverged"] += 1
            self.node.get_logger().error(f"t={self.t:.3f} s: MuJoCo found the simulation unstable (NaN, Inf or "
                                         f"huge values); resetting to initial_state")
            self.pending_reset = self.x0.copy()

    def wait_for_graph(self, ok) -> None:
        want = {ros_args.resolve_name(n, self.node.namespace, self.node.name)
                for n in self.params.values.wait_for_nodes if n}
        topic, log = self.state_pub.topic_name, self.node.get_logger()
        timeout = self.params.values.start_timeout
        start = time.monotonic()
        next_log = start + 1.0                # quiet when the controllers are there at once
        while ok():
            seen = self.state_pub.subscriber_nodes()
            missing = want - seen
            if not missing:
                break
            waited = time.monotonic() - start
            if 0 < timeout < waited:
                log.warning(f"{', '.join(sorted(missing))} did not subscribe to {topic} within {timeout} s; "
                            f"starting anyway (wait_for_nodes names the nodes to wait for)")
                break
            if time.monotonic() >= next_log:
                log.info(f"waiting {waited:.0f} s for {', '.join(sorted(missing))} to subscribe to {topic} "
                         f"(subscribed: {', '.join(sorted(seen)) or 'none'})")
                next_log += WAIT_LOG_S
            self.node.spin_once(0.05)
        # Let the subscribers' own discovery of our writers settle before the first sample.
        end = time.monotonic() + 0.3
        while ok() and time.monotonic() < end:
            self.node.spin_once(0.05)

    def done(self) -> bool:
        duration = self.params.values.duration
        return duration > 0 and self.physics.time + self.t_offset >= duration - 1e-9

    def run(self) -> None:
        from quattro_ros import middleware

        ok = middleware.ok
        self.wait_for_graph(ok)
        if not ok():
            return
        self.node.get_logger().info(f"{self.system.name} {self.mode}: control period {self.period * 1e3:.1f} ms "
                                    f"({self.every} MuJoCo steps), start {self.x0.tolist()}")
        wall0, k = time.monotonic(), 0
        while ok() and not self.done():
            self.publish_state()
            late_ms = 0.0
            if self.mode == "lockstep":
                deadline = time.monotonic() + self.params.values.lockstep_timeout
                while ok() and not self.fresh and time.monotonic() < deadline:
                    self.node.spin_once(max(0.0, min(0.05, deadline - time.monotonic())))
                if not self.fresh and ok():
                    self.counts["timeouts"] += 1
            else:
                k += 1
                due = wall0 + k * self.period / self.params.values.realtime_factor
                while ok():
                    rest = due - time.monotonic()
                    if rest <= 0:
                        break
                    self.node.spin_once(rest)
                late_ms = (time.monotonic() - due) * 1e3
                if late_ms > self.period * 1e3:
                    self.counts["overruns"] += 1
                    wall0 += time.monotonic() - due      # re-anchor: never burst to catch up
                if not self.fresh:
                    self.counts["missed_periods"] += 1
            self.advance(late_ms)
            self.diag.maybe_publish(self.diagnostic_values)
        if self.done():
            self.publish_state()                          # the final state, for observers
            self.node.get_logger().info(f"done: {self.t:.3f} s simulated, {self.counts['steps']} periods, "
                                       f"{self.counts['missed_periods']} missed, {self.counts['overruns']} overruns")
        scheduling.drop_realtime_priority()               # the record and the way out at normal priority
        self.diag.maybe_publish(self.diagnostic_values, force=True)
        self.write_record()
        end = time.monotonic() + 0.3                      # let reliable writers deliver the last samples
        while time.monotonic() < end:
            self.node.spin_once(0.05)

    def diagnostic_values(self):
        lat = self.latency_ms.values() if len(self.latency_ms) else None
        values = {"system": self.system.name, "sim_mode": self.mode, "realtime_priority": self.realtime_priority,
                  "sim_time": f"{self.t:.4f}",
                  "control_period_ms": f"{self.period * 1e3:.3f}", **self.counts, **self.rejections.values()}
        if lat is not None:
            values.update(round_trip_ms_p50=f"{np.percentile(lat, 50):.3f}",
                          round_trip_ms_p99=f"{np.percentile(lat, 99):.3f}")
        level, msg = cv.OK, "running"
        if self.counts["timeouts"] or self.counts["missed_periods"]:
            level, msg = cv.WARN, (f"{self.counts['timeouts']} lockstep timeouts, "
                                   f"{self.counts['missed_periods']} missed periods")
        if self.rejections.total:
            level = cv.WARN
            msg += f"; {self.rejections.total} rejected messages"
        return values, level, msg

    def write_record(self) -> None:
        path = self.params.values.record_path
        if not path or self.record is None:
            return
        self.record.save(path, latency_ms=self.round_trips.values())

    def destroy(self) -> None:
        self.node.destroy()


def main(argv=None) -> int:
    return run_main("sim_node", SimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
