"""Process supervision: each node in its own process group, logs per start, exit codes, stop."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import time
from pathlib import Path

from quattro_ros.tools.launch.routing import LaunchError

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


def _pdeathsig():
    """In the child: own process group, and SIGTERM when the launcher dies (Linux)."""
    os.setsid()
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - best effort off Linux
        pass


class NodeProcesses:
    """The node processes of one graph: each in its own process group, its output in
    ``log_dir/<node>.<start>.log``, every exit code kept in order (restarts included)."""

    def __init__(self, nodes, log_dir: Path, env: dict):
        self.log_dir, self.env = Path(log_dir), env
        self.procs: dict[str, subprocess.Popen] = {}
        self.exit_codes: dict[str, list[int]] = {n: [] for n in nodes}
        self.starts: dict[str, int] = {n: 0 for n in nodes}

    def start(self, node: str, argv: list[str]) -> subprocess.Popen:
        self.starts[node] += 1
        log = open(self.log_dir / f"{node}.{self.starts[node]}.log", "w")
        proc = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, preexec_fn=_pdeathsig)
        log.close()
        self.procs[node] = proc
        return proc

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

    def send_signal(self, node: str, sig=signal.SIGKILL) -> None:
        proc = self.procs.get(node)
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, sig)

    def kill(self, node: str, sig=signal.SIGKILL, timeout: float = 5.0) -> int:
        proc = self.procs[node]
        self.send_signal(node, sig)
        code = proc.wait(timeout)
        self.poll()
        return code

    def stop(self, grace: float = 5.0) -> dict[str, list[int]]:
        """SIGTERM every process group, SIGKILL what is left after ``grace`` s (ros2 launch's default
        ``sigterm_timeout``); returns exit codes."""
        for node in list(self.procs):
            self.send_signal(node, signal.SIGTERM)
        deadline = time.monotonic() + grace
        for node, proc in list(self.procs.items()):
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.send_signal(node, signal.SIGKILL)
                proc.wait()
        for proc in self.procs.values():      # anything else in their groups
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        self.poll()
        return self.exit_codes
