"""The echo node of ``bench.dds_latency``: an MPC node with a zero-time solver.

    python -m quattro_ros.bench.echo_node [LIFETIME_S]      (ROS_DOMAIN_ID picks the domain)

Subscribes ``/latency/state`` (cart-pole JointState) and publishes a ``command``
carrying the state's first element for each one, so the driver can match each
answer to its state. Prints ``READY`` once its endpoints exist, and shuts down
after ``LIFETIME_S`` (default 60) s whatever happens, so a lost driver never leaves it running.
"""
from __future__ import annotations

import sys

LIFETIME_S = 60.0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    lifetime = float(argv[0]) if argv else LIFETIME_S
    from quattro_msgs_py import conversions as cv, qos, topics
    from quattro_ros.middleware import dds_node

    node = dds_node.DdsNode("echo", namespace="/latency", argv=[])
    pub = node.create_publisher(topics.FLOAT64_MULTI_ARRAY, topics.COMMAND, qos.COMMAND)

    def on_state(msg):
        x = cv.msg_to_state("cartpole", msg)
        pub.publish(cv.command_to_msg(node.types, [x[0]], "force"))

    node.create_subscription(topics.JOINT_STATE, topics.STATE, on_state, qos.STATE)
    node.create_timer(lifetime, dds_node.shutdown)
    print("READY", flush=True)
    node.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
