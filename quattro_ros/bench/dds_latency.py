"""Round-trip latency of the DDS middleware: state published -> command received, no compute between.

    quattro bench dds_latency                      (idle and with every core busy; BENCHMARKS.md)
    python -m quattro_ros.bench.dds_latency [--samples 2000] [--rate 100] [--domain-id D] [--json] [--check]

A child process runs an echo node (``bench.echo_node``: subscribes ``state``, publishes a
``command`` for each state, like an MPC node with a zero-time solver); this
process publishes JointState at ``--rate`` Hz and times each round trip. The
result is the middleware's share of the control loop's latency.

The target (:data:`TARGET_RTT_P50_MS`, on an otherwise idle machine) is checked here, by the bench, not
by the unit tests: a timed assertion in a test fails whenever the test machine is busy (issue 27: p50
18 ms in a full suite run with leftover graphs loading both cores). ``--check`` exits 1 when missed.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import time

import numpy as np

TARGET_RTT_P50_MS = 10.0     # median state -> command round trip on loopback, idle machine
START_TIMEOUT_S = 120.0      # the echo node's start (imports) and discovery, a loaded machine included


def measure(samples: int = 2000, rate_hz: float = 100.0, domain_id: int | None = None,
            reply_timeout_s: float = 1.0) -> dict:
    """``samples`` round trips at ``rate_hz``; a state whose command takes over ``reply_timeout_s`` counts
    as not received."""
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros.middleware.dds_node import DdsNode

    if domain_id is None:
        from quattro_ros.tools.launch import pick_free_domain
        domain_id = pick_free_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    lifetime = START_TIMEOUT_S + samples * (1.0 / rate_hz + reply_timeout_s)     # the longest this can take
    child = subprocess.Popen([sys.executable, "-m", "quattro_ros.bench.echo_node", f"{lifetime:.0f}"], env=env,
                             stdout=subprocess.PIPE, text=True)
    try:
        if not select.select([child.stdout], [], [], START_TIMEOUT_S)[0] or child.stdout.readline().strip() != "READY":
            raise RuntimeError(f"the echo node did not start within {START_TIMEOUT_S:g} s (exit code {child.poll()})")
        node = DdsNode("driver", namespace="/latency", argv=[], domain_id=domain_id)
        pub = node.create_publisher(topics.JOINT_STATE, topics.STATE, qos.STATE)
        got = {}
        node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND,
                                 lambda m: got.setdefault(int(m.data[0]), time.perf_counter()), qos.COMMAND)
        deadline = time.monotonic() + START_TIMEOUT_S
        while pub.get_subscription_count() == 0 or not got:          # discovery, then a first echo
            pub.publish(cv.cartpole_to_joint_state(node.types, [-1, 0, 0, 0]))
            node.spin_once(0.05)
            if time.monotonic() > deadline or child.poll() is not None:
                raise RuntimeError(f"the echo node never answered (exit code {child.poll()})")
        rtts, period = [], 1.0 / rate_hz
        for i in range(samples):
            t0 = time.perf_counter()
            pub.publish(cv.cartpole_to_joint_state(node.types, [i, 0, 0, 0]))
            while i not in got and time.perf_counter() - t0 < reply_timeout_s:
                node.spin_once(0.1)
            if i in got:
                rtts.append(got[i] - t0)
            rest = period - (time.perf_counter() - t0)
            if rest > 0:
                time.sleep(rest)
        node.destroy()
    finally:
        child.kill()
        child.wait()
    ms = np.array(rtts) * 1e3
    stats = ({"rtt_ms_p50": float(np.percentile(ms, 50)), "rtt_ms_p99": float(np.percentile(ms, 99)),
              "rtt_ms_max": float(ms.max())} if len(ms) else
             {"rtt_ms_p50": float("nan"), "rtt_ms_p99": float("nan"), "rtt_ms_max": float("nan")})
    return {"samples": samples, "received": len(rtts), "rate_hz": rate_hz, **stats}


def within_target(result: dict) -> bool:
    """Every round trip completed, and the median under :data:`TARGET_RTT_P50_MS`."""
    return result["received"] == result["samples"] and result["rtt_ms_p50"] < TARGET_RTT_P50_MS


def run_suite(args) -> dict:
    """``quattro bench dds_latency``: 2000 round trips at 100 Hz, idle and with every core busy (the
    target is the idle row's)."""
    from quattro_ros.bench.benchmarks_md import load_average
    from quattro_ros.markdown import table
    from quattro_ros.bench.faults import busy_cores

    results = []
    for load in ("idle", "busy"):
        load_start = load_average()
        if load == "busy":
            with busy_cores():
                r = measure()
        else:
            r = measure()
        results.append({**r, "load": load, "load_start": load_start, "load_end": load_average(),
                        "target_rtt_ms_p50": TARGET_RTT_P50_MS, "within_target": within_target(r)})
    rows = [(r["load"], f"{r['load_start']} / {r['load_end']}", f"{r['received']} / {r['samples']}",
             f"{r['rtt_ms_p50']:.3f}", f"{r['rtt_ms_p99']:.3f}", f"{r['rtt_ms_max']:.3f}",
             ("yes" if r["within_target"] else "NO") if r["load"] == "idle" else "-") for r in results]
    body = ("## DDS latency\n\n`quattro bench dds_latency`: the DDS middleware's round trip on loopback, a "
            "JointState published -> the echo node's command received (no compute between), 2000 at 100 Hz. "
            f"Target: p50 < {TARGET_RTT_P50_MS:g} ms with every round trip completed, idle. Busy: one process "
            "spinning per core for the whole row.\n\n"
            + table(["load", "load avg start / end", "received", "p50 ms", "p99 ms", "max ms", "within target"],
                    rows))
    return {"results": results, "markdown": body}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--domain-id", type=int, default=None)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--check", action="store_true",
                        help=f"exit 1 unless every round trip completed with p50 < {TARGET_RTT_P50_MS:g} ms")
    args = parser.parse_args(argv)
    result = measure(args.samples, args.rate, args.domain_id)
    result["within_target"] = within_target(result)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['received']}/{result['samples']} round trips at {args.rate:g} Hz: state -> command "
              f"p50 {result['rtt_ms_p50']:.3f} ms, p99 {result['rtt_ms_p99']:.3f} ms, max {result['rtt_ms_max']:.3f} ms "
              f"(target p50 < {TARGET_RTT_P50_MS:g} ms: {'met' if result['within_target'] else 'missed'})")
    return 1 if args.check and not result["within_target"] else 0


if __name__ == "__main__":
    sys.exit(main())
