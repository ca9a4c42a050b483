"""Small pieces every node of the graph shares: parameter tables, counters, diagnostics, main().

Each node module lists its parameters in a module-level ``PARAMETERS`` tuple
of :class:`Param`. The table is plain data, importable without loading the
node's heavy dependencies, so ``quattro launch`` can route ``-p name:=value``
to the nodes that declare ``name``.
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace

from quattro_msgs_py import conversions as cv, qos, topics
from quattro_ros.nodes.param import Param


def declare_all(node, params, defaults: dict | None = None) -> dict:
    """Declare every :class:`Param` on ``node``; returns ``{name: value}`` after overrides.

    ``defaults``: declared defaults in place of the table's (a task file's ``mpc:`` settings); the
    command line and params files still override them. A name the table lacks is an error.
    """
    defaults = dict(defaults or {})
    unknown = sorted(set(defaults) - {p.name for p in params})
    if unknown:
        raise ValueError(f"{node.name} has no parameter {unknown[0]!r} (named in the task file's mpc:); "
                         f"its parameters: {', '.join(p.name for p in params)}")
    return {p.name: node.declare_parameter(p.name, _typed(p, defaults.get(p.name, p.default)), p.description,
                                           read_only=p.read_only, choices=list(p.choices) if p.choices else None,
                                           value_range=p.value_range)
            for p in params}


def _typed(param: Param, value):
    """A default from a task file as the parameter's type (YAML's 1 for a float parameter is 1.0)."""
    if isinstance(param.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if type(value) is not type(param.default) and not (isinstance(param.default, list) and isinstance(value, list)):
        raise ValueError(f"parameter {param.name} is a {type(param.default).__name__}, the task file gives "
                         f"{value!r}")
    return value


# Reader-side history of the nodes' input topics (state, command, mpc/solution, reference, reset). The
# reader's depth is not part of QoS matching, so the writers keep the quattro_msgs_py.qos profiles. Each
# sample taken is validated and counted (a flood of malformed messages is rejected one by one, not overwritten unseen
# in a keep-last 10 cache while the node is busy or descheduled); the MPC solves only the newest
# valid state of what it took, so a deep queue never turns into a backlog of stale solves. 1000 samples hold
# about 3 s of a 100 Hz state stream beside a 250 Hz flood: 200 (0.6 s) once lost samples in a full test run
# on 2 busy cores.
INPUT_DEPTH = 1000


def input_qos(profile):
    return replace(profile, depth=max(profile.depth, INPUT_DEPTH))


class Rejections:
    """Counts of rejected messages per topic, with the last reason (for diagnostics)."""

    def __init__(self, logger, log_every_s: float = 2.0):
        self.counts: dict[str, int] = {}
        self.last_reason = ""
        self._logger, self._log_every, self._last_log = logger, log_every_s, -1e9

    def reject(self, topic: str, reason) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.last_reason = f"{topic}: {reason}"
        now = time.monotonic()
        # Rate-limit the log: a flood of bad messages must not turn into a flood of log lines.
        if now - self._last_log >= self._log_every:
            self._last_log = now
            self._logger.warning(f"rejected {topic} message ({self.total} rejected so far): {reason}")

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def values(self) -> dict:
        out = {"rejected_total": self.total}
        out.update({f"rejected[{t}]": c for t, c in sorted(self.counts.items())})
        if self.last_reason:
            out["last_rejection"] = self.last_reason
        return out


class Diagnostics:
    """Publishes one ``DiagnosticStatus`` named after the node on ``/diagnostics`` at most every
    ``period_s`` of wall time (and whenever forced), whatever clock the node runs on."""

    def __init__(self, node, period_s: float = 0.5):
        self.node, self.period = node, period_s
        self.pub = node.create_publisher(topics.DIAGNOSTIC_ARRAY, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._last = -1e9

    def maybe_publish(self, values_fn, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.period:
            return
        self._last = now
        values, level, message = values_fn()
        self.pub.publish(cv.diagnostic_array(self.node.types, self.node.fully_qualified_name, values, level,
                                             message, stamp=max(self.node.now(), 0.0)))

    def publish_final(self, values_fn) -> None:
        """A last status on the way out; shutting down may already have closed the middleware."""
        try:
            self.maybe_publish(values_fn, force=True)
        except Exception:  # noqa: BLE001
            pass


def stamp_of(msg) -> float:
    """Seconds in the message's header stamp (0.0 when it has none)."""
    header = getattr(msg, "header", None)
    return cv.stamp_seconds(header.stamp) if header is not None else 0.0


def run_main(name: str, build, argv=None) -> int:
    """init the middleware, ``build(argv) -> node object with run() and destroy()``, run, shut down.

    A configuration error (``ValueError`` from ``build``) is printed as one clear line and exits 2;
    SIGTERM / Ctrl-C end ``run`` and exit 0.
    """
    from quattro_ros import middleware

    middleware.init(argv)
    try:
        node = build(argv)
    except (ValueError, FileNotFoundError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        middleware.shutdown()
        return 2
    try:
        node.run()
    except KeyboardInterrupt:
        pass
    finally:
        from quattro_ros.nodes.scheduling import drop_realtime_priority
        drop_realtime_priority()           # out of the control loop: the teardown runs at normal priority
        node.destroy()
        middleware.shutdown()
    return 0
