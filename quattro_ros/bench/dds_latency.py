"""Round-trip latency of the DDS middleware: state published -> command received, no compute between.

    python -m quattro_ros.bench.dds_latency [--samples 2000] [--rate 100] [--domain-id D] [--json]

A child process runs an echo node (``bench.echo_node``: subscribes ``state``, publishes a
``command`` for each state, like an MPC node with a zero-time solver); this
process publishes JointState at ``--rate`` Hz and times each round trip. The
result is the middleware's share of the control loop's latency.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import time

import numpy as np


def measure(samples: int = 2000, rate_hz: float = 100.0, domain_id: int | None = None) -> dict:
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros.middleware.dds_node import DdsNode

    domain_id = random.randint(100, 232) if domain_id is None else domain_id
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    child = subprocess.Popen([sys.executable, "-m", "quattro_ros.bench.echo_node"], env=env, stdout=subprocess.PIPE,
                             text=True)
    try:
        child.stdout.readline()
        node = DdsNode("driver", namespace="/latency", argv=[], domain_id=domain_id)
        pub = node.create_publisher(topics.JOINT_STATE, topics.STATE, qos.STATE)
        got = {}
        node.create_subscription(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND,
                                 lambda m: got.setdefault(int(m.data[0]), time.perf_counter()), qos.COMMAND)
        deadline = time.time() + 20
        while pub.get_subscription_count() == 0 or not got:          # discovery, then a first echo
            pub.publish(cv.cartpole_to_joint_state(node.types, [-1, 0, 0, 0]))
            node.spin_once(0.05)
            if time.time() > deadline:
                raise RuntimeError("the echo node never answered")
        rtts, period = [], 1.0 / rate_hz
        for i in range(samples):
            t0 = time.perf_counter()
            pub.publish(cv.cartpole_to_joint_state(node.types, [i, 0, 0, 0]))
            while i not in got and time.perf_counter() - t0 < 1.0:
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
    return {"samples": samples, "received": len(rtts), "rate_hz": rate_hz,
            "rtt_ms_p50": float(np.percentile(ms, 50)), "rtt_ms_p99": float(np.percentile(ms, 99)),
            "rtt_ms_max": float(ms.max())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--domain-id", type=int, default=None)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = measure(args.samples, args.rate, args.domain_id)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['received']}/{result['samples']} round trips at {args.rate:g} Hz: state -> command "
              f"p50 {result['rtt_ms_p50']:.3f} ms, p99 {result['rtt_ms_p99']:.3f} ms, max {result['rtt_ms_max']:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
