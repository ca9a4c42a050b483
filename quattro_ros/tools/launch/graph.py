"""The graph as a Python API: three node processes, parameter routing, a monitor, a run summary.

:class:`Graph` composes the jobs of its sibling modules (``processes``,
``routing``, ``monitor``, ``summary``); ``quattro launch`` (``command``),
the tests and the benches drive it.
"""
from __future__ import annotations

import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quattro_ros.tools.launch.monitor import MONITOR_NAME, MONITOR_NICE, Monitor
from quattro_ros.tools.launch.processes import NodeProcesses, pick_free_domain
from quattro_ros.tools.launch.routing import MODULES, NODES, LaunchError, derivatives_overlay, route_overrides
from quattro_ros.tools.launch.summary import run_summary

LOCKSTEP_MPC_WAIT = 0.5     # wall s the blender waits for the MPC's answer in lockstep mode
DEFAULT_DURATION = 10.0


def ros_name(name: str) -> str:
    """``name`` as a ROS name token (namespaces): letters, digits and underscores, not led by a digit."""
    token = "".join(c if c.isalnum() or c == "_" else "_" for c in name)
    return token if token and not token[0].isdigit() else "robot_" + token


class Graph:
    """The three nodes as processes plus a :class:`Monitor`.

    ``params``: ``-p`` assignments (``"name:=value"`` or ``"node:name:=value"``), routed as
    :func:`route_overrides` does; ``mode``: ``realtime`` | ``lockstep``; ``duration`` sim s (0 = forever).
    """

    def __init__(self, system: str, mode: str = "realtime", params=(), duration: float = DEFAULT_DURATION,
                 domain_id: int | None = None, namespace: str | None = None, log_dir=None, env=None,
                 monitor: bool = True, middleware: str | None = None, params_file: bool = True):
        from quattro_ros.assembly.factory import is_task, resolve_system
        from quattro_ros.paths import data_dir
        from quattro_ros.systems import InputError
        if mode not in ("realtime", "lockstep"):
            raise LaunchError(f"--mode must be realtime or lockstep, got {mode!r}")
        try:
            self.system_description = resolve_system(system)
        except InputError as exc:
            raise LaunchError(str(exc)) from None
        name = self.system_description.name
        # The nodes get the task file's absolute path (they may run in another folder).
        self.system = self.system_description.task_path if is_task(self.system_description) else name
        self.mode, self.duration = mode, float(duration)
        self.namespace = namespace or "/" + ros_name(name)
        env_domain = os.environ.get("ROS_DOMAIN_ID", "").strip()
        # An explicit domain (argument or ROS_DOMAIN_ID) is the caller's choice; a random one is
        # checked to be empty first.
        self.domain_id = domain_id if domain_id is not None else (
            int(env_domain) if env_domain else pick_free_domain())
        config = data_dir("config") / f"{name}.yaml"
        self.config = config if config.is_file() else None     # a task robot runs on the nodes' defaults
        self.routed = route_overrides(params)
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix=f"quattro-{ros_name(name)}-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ, **(env or {}), ROS_DOMAIN_ID=str(self.domain_id), PYTHONUNBUFFERED="1")
        if middleware:
            self.env["QUATTRO_MIDDLEWARE"] = middleware
        self.want_monitor = monitor
        self.params_file = params_file      # False: as a user starts the nodes by hand, defaults and -p only
        self.processes = NodeProcesses(NODES, self.log_dir, self.env)
        self.monitor: Monitor | None = None
        self.t_launch = None

    # ------------------------------------------------------------ processes
    def derivatives_overlay(self):
        """The params file that ``-p derivatives:=...`` brings (``routing.derivatives_overlay``), or None."""
        return derivatives_overlay(self.system_description.name, self.routed["mpc_node"])

    @property
    def waited_for(self) -> list[str]:
        """The nodes the simulator waits for before its first period: the controllers, and the monitor
        so that it records from the start."""
        return ["mpc_node", "blender_node"] + ([MONITOR_NAME] if self.want_monitor else [])

    def argv(self, node: str) -> list[str]:
        extra = [f"system:={self.system}"]
        if node == "sim_node":
            extra += [f"sim_mode:={self.mode}", f"duration:={self.duration}",
                      f"wait_for_nodes:=[{', '.join(self.waited_for)}]"]
        if node == "blender_node" and self.mode == "lockstep":
            extra.append(f"mpc_wait:={LOCKSTEP_MPC_WAIT}")
        args = [sys.executable, "-m", MODULES[node], "--ros-args", "-r", f"__ns:={self.namespace}"]
        if self.params_file:
            if self.config is not None:
                args += ["--params-file", str(self.config)]
            overlay = self.derivatives_overlay()
            if overlay is not None:                # after the base file, before -p: -p still wins
                args += ["--params-file", str(overlay)]
        for a in extra + self.routed[node]:      # user overrides last: they win
            args += ["-p", a]
        return args

    def start_node(self, node: str):
        return self.processes.start(node, self.argv(node))

    def start(self, nodes=NODES) -> "Graph":
        """Start the monitor and ``nodes`` (the others can follow with :meth:`start_node`)."""
        self.t_launch = time.monotonic()
        if self.want_monitor:
            self.monitor = Monitor(self.system_description, self.namespace, self.domain_id,
                                   nice=MONITOR_NICE if self.mode == "realtime" else 0)
        for node in nodes:
            self.start_node(node)
        return self

    # the processes' state and supervision (``processes.NodeProcesses``)
    procs = property(lambda self: self.processes.procs)
    exit_codes = property(lambda self: self.processes.exit_codes)
    starts = property(lambda self: self.processes.starts)

    def log_path(self, node: str) -> Path:
        return self.processes.log_path(node)

    def log_tail(self, node: str, lines: int = 20) -> str:
        return self.processes.log_tail(node, lines)

    def poll(self) -> dict[str, int]:
        """Exit codes of nodes that ended since the last poll (each reported once)."""
        return self.processes.poll()

    def signal_node(self, node: str, sig=signal.SIGKILL) -> None:
        self.processes.send_signal(node, sig)

    def kill_node(self, node: str, sig=signal.SIGKILL, timeout: float = 5.0) -> int:
        return self.processes.kill(node, sig, timeout)

    def stop(self, grace: float = 5.0) -> dict[str, list[int]]:
        """Stop every node (``NodeProcesses.stop``) and the monitor; returns exit codes."""
        self.processes.stop(grace)
        if self.monitor is not None and not self.monitor.closed:
            self.monitor.close()          # its records stay readable
        return self.exit_codes

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------ observing
    def sim_time(self) -> float:
        m = self.monitor
        return m.states[-1][0] if m and m.states else -1.0

    def diag(self, node: str) -> dict:
        return (self.monitor.diagnostics.get(f"{self.namespace}/{node}", {}) if self.monitor else {})

    def wait_for(self, predicate, timeout: float, what: str = "condition", poll: float = 0.05) -> None:
        """Wait until ``predicate()``; raise RuntimeError on timeout or when a node dies."""
        deadline = time.monotonic() + timeout
        while not predicate():
            ended = self.poll()
            crashed = {n: c for n, c in ended.items() if not (n == "sim_node" and c == 0)}
            if crashed:
                tails = "\n".join(f"--- {n} (exit {c}):\n{self.log_tail(n)}" for n, c in crashed.items())
                raise RuntimeError(f"waiting for {what}: node(s) exited: {crashed}\n{tails}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out after {timeout} s waiting for {what}; sim time "
                                   f"{self.sim_time():.3f}; logs in {self.log_dir}")
            time.sleep(poll)

    def wait_sim_time(self, t: float, timeout: float) -> None:
        self.wait_for(lambda: self.sim_time() >= t, timeout, f"sim time {t} s")

    def reset(self, x0, timeout: float = 30.0) -> float:
        """Reset the plant to ``x0`` through the ``reset`` topic; returns the sim time of the first
        state the simulator published from ``x0``.

        The reset is recognized in every state recorded since it was sent (a one-time event: a
        window over the newest states can slide past it while this thread is descheduled, since
        a lockstep graph publishes hundreds of states per wall second)."""
        m = self.monitor
        x0 = np.asarray(x0, dtype=float)
        # The simulator's reset reader must be matched, else a reliable volatile write goes nowhere.
        self.wait_for(lambda: m.reset_pub.get_subscription_count() >= 1, timeout, "the reset subscriber")
        cursor, t_before = [len(m.states)], self.sim_time()
        m.publish_reset(x0)
        found = []

        def seen() -> bool:
            end = len(m.states)
            cursor[0] = min(cursor[0], end)             # the monitor dropped old samples meanwhile
            for t, x, _ in m.states[cursor[0]:end]:
                if t > t_before and np.allclose(x, x0, rtol=0.0, atol=1e-9):
                    found.append(t)
                    return True
            cursor[0] = end
            return False
        self.wait_for(seen, timeout, f"the reset to {x0.tolist()}")
        return found[0]

    def set_param(self, node: str, name: str, value, timeout: float = 10.0) -> tuple[bool, str]:
        from quattro_ros.middleware.param_client import ParameterClient
        client = ParameterClient(f"{self.namespace}/{node}", self.domain_id)
        try:
            if not client.wait_for_services(timeout):
                raise RuntimeError(f"parameter services of {self.namespace}/{node} not found")
            return client.set(name, value, timeout)
        finally:
            client.close()

    def trajectory(self, since: float = -1.0):
        """(t [N], X [N, n]) of the recorded states with t >= since."""
        rows = [(t, x) for t, x, _ in (self.monitor.states if self.monitor else []) if t >= since]
        if not rows:
            return np.zeros(0), np.zeros((0, self.system_description.n))
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])

    def reference_states(self, t, reference: str | None = None):
        from quattro_ros.assembly.factory import make_reference
        reference = reference or self.parameter_value("mpc_node", "reference", "hover")
        system = self.system_description
        ref = make_reference(system, reference)
        return np.array([ref.sample(float(ti), system.dt, 1)[0] for ti in np.atleast_1d(t)])

    def parameter_value(self, node: str, name: str, default=None):
        """The value this launch gave ``name`` (the last override, else the params file, else default)."""
        from quattro_ros.middleware import ros_args
        args = ros_args.parse_ros_args(self.argv(node)[3:])
        return ros_args.parameter_overrides(args, f"{self.namespace}/{node}").get(name, default)

    def summary(self, reference: str | None = None, since: float = -1.0) -> dict:
        """The run summary (``summary.run_summary``) of the states recorded since ``since``."""
        t, X = self.trajectory(since)
        reference = reference or self.parameter_value("mpc_node", "reference", "hover")
        values = self.monitor.diagnostic_values if self.monitor else {}
        return run_summary(
            self.system_description, t, X, self.reference_states(t, reference) if len(t) >= 2 else None, reference,
            {n: values.get(f"{self.namespace}/{n}", {}) for n in NODES},
            {n: (c[-1] if c else None) for n, c in self.exit_codes.items()},
            {n: self.starts[n] - 1 for n in NODES}, {n: str(self.log_path(n)) for n in NODES},
            mode=self.mode, namespace=self.namespace, domain_id=self.domain_id)
