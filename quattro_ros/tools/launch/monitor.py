"""The monitor node: records what the graph says (state, command, cost, diagnostics) in this process."""
from __future__ import annotations

import os
import sys
import threading
import time

MONITOR_NAME = "quattro_launch"
# An observer must not delay a realtime graph: on 2 cores the monitor at the nodes' priority made the
# cart-pole miss about 1 % of its 10 ms periods (state -> blender -> command), at niceness 10 about 0.03 %.
# At 19 it lost states while both cores were busy; at 10 it kept every one. A lockstep graph runs as fast
# as the CPU allows and its timing does not matter: there a niced monitor would fall minutes behind.
MONITOR_NICE = 10
MONITOR_KEEP = 400_000      # samples per topic the monitor keeps (over an hour at 100 Hz)


class Monitor:
    """A node in this process recording what the graph says (state, command, cost, diagnostics)."""

    def __init__(self, system, namespace: str, domain_id: int, nice: int = 0):
        """``system``: the ``System`` whose graph this watches."""
        from quattro_msgs_py import qos, topics
        from quattro_msgs_py.qos import QoS
        from quattro_ros import middleware

        from quattro_msgs_py.robot import contract_for

        self.system, self._nice = system, nice
        contract = contract_for(system)
        self._reader = contract.reader()
        # On the DDS middleware whatever the nodes run on (the wire is the same): an observer should cost the
        # graph it watches as little as it can, and rclpy's executor costs about twice the CPU per message.
        self.node = middleware.create_node(MONITOR_NAME, namespace=namespace, argv=[], domain_id=domain_id,
                                           implementation="dds")
        deep = QoS(depth=1000)       # a slow test thread must not lose samples to keep-last
        # Bounded: a launch may run for days; past 2 x MONITOR_KEEP samples a topic's older half is dropped
        # (the summary covers what is kept). Plain lists: readers in other threads iterate them.
        self.states, self.commands, self.costs, self.mpc_commands = [], [], [], []
        self.diagnostics: dict[str, dict] = {}          # {status name: {key: the string on the wire}}
        self.diagnostic_values: dict[str, dict] = {}    # the same, numbers as numbers (parsed once, here)
        self.diag_levels: dict[str, tuple[int, str]] = {}
        self.state_rejects = 0
        for topic, kind in contract.state_topics:
            self.node.create_subscription(kind, topic, self._on_state, deep)
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, self._on_command, deep)
        self.node.create_subscription(topics.FLOAT64, topics.MPC_COST, self._on_cost, deep)
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.MPC_COMMAND, self._on_mpc_command, deep)
        self.node.create_subscription(topics.DIAGNOSTIC_ARRAY, topics.DIAGNOSTICS, self._on_diag, QoS(depth=100))
        self.reset_pub = self.node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.RESET, qos.RESET)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="monitor", daemon=True)
        self._thread.start()

    def _spin(self):
        if self._nice and sys.platform == "linux":   # niceness is per thread on Linux: only the monitor's
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self._nice)
        while not self._stop.is_set():
            self.node.spin_once(0.02)
            for records in (self.states, self.commands, self.costs, self.mpc_commands):
                if len(records) > 2 * MONITOR_KEEP:
                    del records[:MONITOR_KEEP]

    def _on_state(self, msg):
        from quattro_msgs_py import MessageError, conversions as cv
        try:
            x = self._reader.read(msg)
        except MessageError:
            self.state_rejects += 1            # e.g. a test injecting malformed states
            return
        if x is None:                          # a free base's Odometry: its JointState completes the state
            return
        self.states.append((cv.stamp_seconds(msg.header.stamp), x, time.monotonic()))

    def _on_command(self, msg):
        self.commands.append((list(msg.data), time.monotonic()))

    def _on_mpc_command(self, msg):
        self.mpc_commands.append((list(msg.data), time.monotonic()))

    def _on_cost(self, msg):
        self.costs.append(float(msg.data))

    def _on_diag(self, msg):
        from quattro_msgs_py import conversions as cv
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
            self.diagnostic_values[status.name] = cv.diagnostic_values(status)
            self.diag_levels[status.name] = (cv.status_level(status), status.message)

    def publish_reset(self, x=()):
        from quattro_msgs_py import conversions as cv
        self.reset_pub.publish(cv.array_to_multiarray(self.node.types, list(x), "state"))

    closed = False

    def close(self):
        self.closed = True
        self._stop.set()
        self._thread.join(timeout=2)
        self.node.destroy()
