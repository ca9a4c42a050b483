"""The Cyclone DDS configuration every process of this package uses unless ``CYCLONEDDS_URI`` is set.

The loopback interface only, multicast off, unicast discovery to 127.0.0.1 over the
participant-index port range (enough for :data:`MAX_PARTICIPANTS` processes per domain
on the machine): nothing leaves this machine. The DDS middleware configures its domains
with it; the rclpy middleware hands it to rmw_cyclonedds through ``CYCLONEDDS_URI``.

``python -m quattro_ros.middleware.loopback`` prints it, so that ROS 2 tools in another
shell can join the same graph: ``export CYCLONEDDS_URI="$(python3 -m quattro_ros.middleware.loopback)"``.
"""
from __future__ import annotations

import os

MAX_PARTICIPANTS = 32

LOOPBACK_CONFIG = f"""<CycloneDDS xmlns="https://cdds.io/config"><Domain id="any">
  <General>
    <Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
    <AllowMulticast>false</AllowMulticast>
  </General>
  <Discovery>
    <ParticipantIndex>auto</ParticipantIndex>
    <MaxAutoParticipantIndex>{MAX_PARTICIPANTS - 1}</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers>
  </Discovery>
</Domain></CycloneDDS>"""


def ensure_cyclonedds_uri(environ=os.environ) -> str:
    """Set ``CYCLONEDDS_URI`` to the loopback configuration where the user has not set one; returns it."""
    if not environ.get("CYCLONEDDS_URI", "").strip():
        environ["CYCLONEDDS_URI"] = LOOPBACK_CONFIG
    return environ["CYCLONEDDS_URI"]


if __name__ == "__main__":
    print(" ".join(LOOPBACK_CONFIG.split()))
