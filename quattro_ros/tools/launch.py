"""``quattro launch SYSTEM``: the sim / MPC / blender graph as three processes, no ROS needed.

    quattro launch cartpole [--duration S] [--mode realtime|lockstep] [-p name:=value ...] [--json]

Each node runs as its own process (``python -m`` of its module, the same
code as the ``sim_node`` / ``mpc_node`` / ``blender_node`` executables) in
its own process group, in namespace ``/SYSTEM`` on a random ROS domain id on
which no DDS participant answers (``ROS_DOMAIN_ID`` when set: used as is),
with ``config/SYSTEM.yaml`` as params file. ``-p name:=value`` goes
to every node that declares ``name`` (``-p mpc_node:name:=value`` to one);
an unknown name is an error. ``--mode lockstep`` also sets the blender's
``mpc_wait`` so that every command answers the MPC's solve of that state.

This process runs a monitor node on the same domain: it records ``state``,
``command`` and ``/diagnostics``, prints a status line (sim time, state
error, solve ms, backend) and, at the end, one JSON summary (``--json``:
only the JSON on stdout): success per ``quattro_ros.control.metrics``, final
error, solve statistics from the MPC's diagnostics, rejected messages, the
exit code of every node and whether any crashed. A node that dies is
reported with its exit code and ends the run (exit status 3). Ctrl-C,
SIGTERM or a crash stop every node: SIGTERM to its process group, SIGKILL
after a grace period; children also get SIGTERM if this process dies.

:class:`Graph` is the same machinery as a Python API (tests, benchmarks).
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

NODES = ("sim_node", "mpc_node", "blender_node")
MODULES = {"sim_node": "quattro_ros.nodes.sim_node", "mpc_node": "quattro_ros.nodes.mpc_node",
           "blender_node": "quattro_ros.nodes.blender_node"}
LOCKSTEP_MPC_WAIT = 0.5     # wall s the blender waits for the MPC's answer in lockstep mode
DEFAULT_DURATION = 10.0
MONITOR_KEEP = 400_000      # samples per topic the monitor keeps (over an hour at 100 Hz)


class LaunchError(ValueError):
    """A bad launch request (unknown parameter, system, mode...)."""


DOMAIN_PROBE_S = 0.5        # wall s to listen for other participants before taking a random domain


def domain_participants(domain_id: int, wait: float = DOMAIN_PROBE_S) -> int:
    """How many participants other than a probe answer on ``domain_id`` within ``wait`` s."""
    from quattro_ros.middleware.dds_domain import participants_on
    return participants_on(domain_id, wait)


def pick_free_domain(exclude=(), wait: float = DOMAIN_PROBE_S, tries: int = 40) -> int:
    """A random ROS domain id in 1..232, not in ``exclude``, on which no participant answered within
    ``wait`` s: another graph (a test, a benchmark) on the same domain would mix its topics with ours."""
    rng = random.SystemRandom()
    candidates = [d for d in range(1, 233) if d not in set(exclude)]
    rng.shuffle(candidates)
    for d in candidates[:tries]:
        if domain_participants(d, wait) == 0:
            return d
    raise LaunchError(f"no empty ROS domain found in {tries} random tries")


def node_parameters() -> dict[str, set[str]]:
    """``{node: names of the parameters it declares}`` from the nodes' PARAMETERS tables."""
    from importlib import import_module
    out = {}
    for node, module in MODULES.items():
        out[node] = {p.name for p in import_module(module).PARAMETERS} | {"use_sim_time"}
    return out


def route_overrides(assignments, nodes=NODES) -> dict[str, list[str]]:
    """``["name:=value", "mpc_node:name:=value"]`` -> ``{node: ["name:=value", ...]}``."""
    declared = node_parameters()
    routed = {n: [] for n in nodes}
    for text in assignments:
        if ":=" not in text:
            raise LaunchError(f"-p expects name:=value (or node:name:=value), got {text!r}")
        name, _, value = text.partition(":=")
        target = None
        if ":" in name:
            target, _, name = name.partition(":")
            if target not in routed:
                raise LaunchError(f"-p {text}: unknown node {target!r}; nodes: {', '.join(nodes)}")
        if name == "system":
            raise LaunchError("the system is the launch argument (quattro launch cartpole|quadrotor), not a -p")
        takers = [target] if target else [n for n in nodes if name in declared[n]]
        if not takers or (target and name not in declared[target]):
            known = ", ".join(f"{n}: {' '.join(sorted(declared[n]))}" for n in nodes)
            raise LaunchError(f"no node declares parameter {name!r} (-p {text}); declared: {known}")
        for n in takers:
            routed[n].append(f"{name}:={value}")
    return routed


def _pdeathsig():
    """In the child: own process group, and SIGTERM when the launcher dies (Linux)."""
    os.setsid()
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - best effort off Linux
        pass


class Monitor:
    """A node in this process recording what the graph says (state, command, cost, diagnostics)."""

    def __init__(self, system: str, namespace: str, domain_id: int):
        from quattro_msgs_py import qos, topics
        from quattro_msgs_py.qos import QoS
        from quattro_ros import middleware

        self.system = system
        # On the DDS middleware whatever the nodes run on (the wire is the same): an observer should cost the
        # graph it watches as little as it can, and rclpy's executor costs about twice the CPU per message.
        self.node = middleware.create_node("quattro_launch", namespace=namespace, argv=[], domain_id=domain_id,
                                           implementation="dds")
        deep = QoS(depth=1000)       # a slow test thread must not lose samples to keep-last
        # Bounded: a launch may run for days; past 2 x MONITOR_KEEP samples a topic's older half is dropped
        # (the summary covers what is kept). Plain lists: readers in other threads iterate them.
        self.states, self.commands, self.costs, self.mpc_commands = [], [], [], []
        self.diagnostics: dict[str, dict] = {}
        self.diag_levels: dict[str, tuple[int, str]] = {}
        self.state_rejects = 0
        self.node.create_subscription(topics.STATE_TYPES[system], topics.STATE, self._on_state, deep)
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, self._on_command, deep)
        self.node.create_subscription(topics.FLOAT64, topics.MPC_COST, self._on_cost, deep)
        self.node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.MPC_COMMAND, self._on_mpc_command, deep)
        self.node.create_subscription(topics.DIAGNOSTIC_ARRAY, topics.DIAGNOSTICS, self._on_diag, QoS(depth=100))
        self.reset_pub = self.node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.RESET, qos.RESET)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="monitor", daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.node.spin_once(0.02)
            for records in (self.states, self.commands, self.costs, self.mpc_commands):
                if len(records) > 2 * MONITOR_KEEP:
                    del records[:MONITOR_KEEP]

    def _on_state(self, msg):
        from quattro_msgs_py import MessageError, conversions as cv
        try:
            x = cv.msg_to_state(self.system, msg)
        except MessageError:
            self.state_rejects += 1            # e.g. a test injecting malformed states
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


class Graph:
    """The three nodes as processes plus a :class:`Monitor`.

    ``params``: ``-p`` assignments (``"name:=value"`` or ``"node:name:=value"``), routed as
    :func:`route_overrides` does; ``mode``: ``realtime`` | ``lockstep``; ``duration`` sim s (0 = forever).
    """

    def __init__(self, system: str, mode: str = "realtime", params=(), duration: float = DEFAULT_DURATION,
                 domain_id: int | None = None, namespace: str | None = None, log_dir=None, env=None,
                 monitor: bool = True, middleware: str | None = None, params_file: bool = True):
        from quattro_ros.paths import data_dir
        if system not in ("cartpole", "quadrotor"):
            raise LaunchError(f"unknown system {system!r}; choose cartpole or quadrotor")
        if mode not in ("realtime", "lockstep"):
            raise LaunchError(f"--mode must be realtime or lockstep, got {mode!r}")
        self.system, self.mode, self.duration = system, mode, float(duration)
        self.namespace = namespace or "/" + system
        env_domain = os.environ.get("ROS_DOMAIN_ID", "").strip()
        # An explicit domain (argument or ROS_DOMAIN_ID) is the caller's choice; a random one is
        # checked to be empty first.
        self.domain_id = domain_id if domain_id is not None else (
            int(env_domain) if env_domain else pick_free_domain())
        self.config = data_dir("config") / f"{system}.yaml"
        self.routed = route_overrides(params)
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix=f"quattro-{system}-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ, **(env or {}), ROS_DOMAIN_ID=str(self.domain_id), PYTHONUNBUFFERED="1")
        if middleware:
            self.env["QUATTRO_MIDDLEWARE"] = middleware
        self.want_monitor = monitor
        self.params_file = params_file      # False: as a user starts the nodes by hand, defaults and -p only
        self.procs: dict[str, subprocess.Popen] = {}
        self.exit_codes: dict[str, list[int]] = {n: [] for n in NODES}
        self.starts: dict[str, int] = {n: 0 for n in NODES}
        self.monitor: Monitor | None = None
        self.t_launch = None

    # ------------------------------------------------------------ processes
    def argv(self, node: str) -> list[str]:
        extra = [f"system:={self.system}"]
        if node == "sim_node":
            extra += [f"sim_mode:={self.mode}", f"duration:={self.duration}",
                      f"wait_for_subscribers:={3 if self.want_monitor else 2}"]
        if node == "blender_node" and self.mode == "lockstep":
            extra.append(f"mpc_wait:={LOCKSTEP_MPC_WAIT}")
        args = [sys.executable, "-m", MODULES[node], "--ros-args", "-r", f"__ns:={self.namespace}"]
        if self.params_file:
            args += ["--params-file", str(self.config)]
        for a in extra + self.routed[node]:      # user overrides last: they win
            args += ["-p", a]
        return args

    def start_node(self, node: str) -> subprocess.Popen:
        self.starts[node] += 1
        log = open(self.log_dir / f"{node}.{self.starts[node]}.log", "w")
        proc = subprocess.Popen(self.argv(node), env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, preexec_fn=_pdeathsig)
        log.close()
        self.procs[node] = proc
        return proc

    def start(self) -> "Graph":
        self.t_launch = time.monotonic()
        if self.want_monitor:
            self.monitor = Monitor(self.system, self.namespace, self.domain_id)
        for node in NODES:
            self.start_node(node)
        return self

    def log_path(self, node: str) -> Path:
        return self.log_dir / f"{node}.{self.starts[node]}.log"

    def log_tail(self, node: str, lines: int = 20) -> str:
        try:
            return "\n".join(self.log_path(node).read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def poll(self) -> dict[str, int]:
        """Exit codes of nodes that ended since the last poll (each reported once)."""
        ended = {}
        for node, proc in list(self.procs.items()):
            code = proc.poll()
            if code is not None:
                ended[node] = code
                self.exit_codes[node].append(code)
                del self.procs[node]
        return ended

    def signal_node(self, node: str, sig=signal.SIGKILL) -> None:
        proc = self.procs.get(node)
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, sig)

    def kill_node(self, node: str, sig=signal.SIGKILL, timeout: float = 5.0) -> int:
        proc = self.procs[node]
        self.signal_node(node, sig)
        code = proc.wait(timeout)
        self.poll()
        return code

    def stop(self, grace: float = 5.0) -> dict[str, list[int]]:
        """SIGTERM every process group, SIGKILL what is left after ``grace`` s (ros2 launch's default
        ``sigterm_timeout``); returns exit codes."""
        for node in list(self.procs):
            self.signal_node(node, signal.SIGTERM)
        deadline = time.monotonic() + grace
        for node, proc in list(self.procs.items()):
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.signal_node(node, signal.SIGKILL)
                proc.wait()
        for proc in self.procs.values():      # anything else in their groups
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        self.poll()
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
            return np.zeros(0), np.zeros((0, 4 if self.system == "cartpole" else 12))
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])

    def reference_states(self, t, reference: str | None = None):
        from quattro_ros.systems import get_system
        from quattro_ros.assembly.factory import make_reference
        reference = reference or self.parameter_value("mpc_node", "reference", "hover")
        ref = make_reference(get_system(self.system), reference)
        return np.array([ref.sample(float(ti), 0.01, 1)[0] for ti in np.atleast_1d(t)])

    def parameter_value(self, node: str, name: str, default=None):
        """The value this launch gave ``name`` (the last override, else the params file, else default)."""
        from quattro_ros.middleware import ros_args
        args = ros_args.parse_ros_args(self.argv(node)[3:])
        return ros_args.parameter_overrides(args, f"{self.namespace}/{node}").get(name, default)

    def summary(self, reference: str | None = None, since: float = -1.0) -> dict:
        from quattro_ros.control.metrics import evaluate_run
        t, X = self.trajectory(since)
        reference = reference or self.parameter_value("mpc_node", "reference", "hover")
        out = {"system": self.system, "mode": self.mode, "namespace": self.namespace, "domain_id": self.domain_id,
               "reference": reference, "states_received": int(len(t))}
        if len(t) >= 2:
            metrics = evaluate_run(self.system, t, X, self.reference_states(t, reference),
                                   tracking=reference != "hover")
            out.update(metrics)
            out["sim_time_s"] = float(t[-1])
            out["final_state"] = [float(v) for v in X[-1]]
            if self.system == "cartpole":
                out["pole_up_within_5s"] = bool(metrics.get("settle_time_s", np.inf) <= 5.0)
        else:
            out.update(success=False, final_state_error=None)
        mpc, blender, sim = self.diag("mpc_node"), self.diag("blender_node"), self.diag("sim_node")

        def num(d, k, cast=float):
            try:
                return cast(d[k])
            except (KeyError, ValueError):
                return None

        out["solve"] = {"solver": mpc.get("solver"), "backend": mpc.get("backend"),
                        "backend_status": mpc.get("backend_status"), "backend_error": mpc.get("backend_error"),
                        "solves": num(mpc, "solves", int), "ms_p50": num(mpc, "solve_ms_p50"),
                        "ms_p99": num(mpc, "solve_ms_p99"), "ms_mean": num(mpc, "solve_ms_mean"),
                        "iterations_mean": num(mpc, "iterations_mean"), "fallbacks": num(mpc, "fallbacks", int),
                        "stale_states": num(mpc, "stale_states", int), "notes": mpc.get("notes")}
        out["blender"] = {"mode": blender.get("mode"), "to_lqr": num(blender, "to_lqr", int),
                          "to_blend": num(blender, "to_blend", int),
                          "blend_weight_mean": num(blender, "blend_weight_mean")}
        out["sim"] = {k: num(sim, k, int) for k in ("steps", "timeouts", "missed_periods", "overruns", "clipped")}
        out["rejected"] = {n: num(self.diag(n), "rejected_total", int) for n in NODES}
        codes = {n: (c[-1] if c else None) for n, c in self.exit_codes.items()}
        crashed = {n: c for n, c in codes.items() if c not in (None, 0, -signal.SIGTERM)}
        out["nodes"] = {n: {"exit_code": codes[n], "restarts": self.starts[n] - 1, "log": str(self.log_path(n))}
                        for n in NODES}
        out["crashed"] = crashed
        return out


# ---------------------------------------------------------------- the command

def configure(p) -> None:
    p.add_argument("system", choices=("cartpole", "quadrotor"))
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                   help=f"simulated seconds (default {DEFAULT_DURATION:g}; 0 = until Ctrl-C)")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="parameter override for every node declaring NAME (NODE:NAME:=VALUE for one node)")
    p.add_argument("--json", action="store_true", help="print only the JSON summary on stdout")
    p.add_argument("--log-dir", default=None, help="where the nodes' logs go (default: a temp folder)")
    p.add_argument("--start-timeout", type=float, default=120.0, help="wall s for the graph to start")


def _status_line(graph: Graph) -> str:
    t, X = graph.trajectory(graph.sim_time() - 1e-9)
    err = float(np.linalg.norm(X[-1] - graph.reference_states(t[-1:])[0])) if len(t) else float("nan")
    mpc = graph.diag("mpc_node")
    return (f"t={graph.sim_time():7.2f} s  |x-ref|={err:.4f}  solve {mpc.get('solve_ms_p50', '?')} ms p50 "
            f"({mpc.get('solve_ms_p99', '?')} p99)  solver {mpc.get('solver', '?')}  backend "
            f"{mpc.get('backend', '?')}  blender {graph.diag('blender_node').get('mode', '?')}")


def run(args) -> int:
    try:
        graph = Graph(args.system, args.mode, args.params, args.duration, log_dir=args.log_dir)
    except (LaunchError, FileNotFoundError) as exc:
        print(f"quattro launch: error: {exc}", file=sys.stderr)
        return 2

    def on_term(*_):
        raise KeyboardInterrupt
    old_term = signal.signal(signal.SIGTERM, on_term)
    status, interrupted, error = 0, False, None
    tty = sys.stderr.isatty()
    try:
        graph.start()
        print(f"quattro launch: {args.system} ({args.mode}) on ROS domain {graph.domain_id}, namespace "
              f"{graph.namespace}, logs in {graph.log_dir}", file=sys.stderr)
        graph.wait_for(lambda: graph.sim_time() >= 0, args.start_timeout, "the first state")
        last = 0.0
        while True:
            ended = graph.poll()
            if ended:
                sim_done = ended.get("sim_node") == 0 and len(ended) == 1
                if not sim_done:
                    error = ended
                    status = 3
                break
            if time.monotonic() - last >= 0.5:
                last = time.monotonic()
                print(("\r" if tty else "") + _status_line(graph), end="" if tty else "\n", file=sys.stderr,
                      flush=True)
            time.sleep(0.05)
        time.sleep(0.3)   # the last diagnostics
    except KeyboardInterrupt:
        interrupted, status = True, 130
    except RuntimeError as exc:    # a node died while starting, or the start timed out
        error, status = str(exc), 3
    finally:
        if tty:
            print(file=sys.stderr)
        summary = graph.summary() if graph.monitor else {}
        graph.stop()
        signal.signal(signal.SIGTERM, old_term)
    summary = {**summary, **{k: v for k, v in graph.summary().items() if k in ("nodes", "crashed")}}
    summary["interrupted"] = interrupted
    if error:
        summary["error"] = error if isinstance(error, str) else f"node(s) exited early: {error}"
        for node in (error if isinstance(error, dict) else {}):
            print(f"--- {node} exited with {error[node]}; last log lines:\n{graph.log_tail(node)}", file=sys.stderr)
    if status == 0 and not summary.get("success"):
        status = 1
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        print(json.dumps(summary, indent=2, default=float))
    return status
