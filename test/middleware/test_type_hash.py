"""RIHS01 hashes computed from quattro_msgs_py.definitions vs ROS 2 Jazzy's (docs/reference.md)."""
import re
from pathlib import Path

import pytest

from quattro_msgs_py.definitions import MESSAGES, SERVICES
from quattro_msgs_py.type_hash import type_hash, user_data

REFERENCE = Path(__file__).resolve().parents[2] / "docs" / "reference.md"
ROW = re.compile(r"^\| `([a-z_]+/(?:msg|srv)/[A-Za-z0-9]+)` \| `(RIHS01_[0-9a-f]{64})` \|$")


def jazzy_hashes() -> dict[str, str]:
    """The table "RIHS01 type hashes" of docs/reference.md: the hashes a ROS 2 Jazzy system reports."""
    rows = (ROW.match(line) for line in REFERENCE.read_text().splitlines())
    return {m.group(1): m.group(2) for m in rows if m}


JAZZY = jazzy_hashes()


def test_the_reference_table_is_read_whole():
    assert len(JAZZY) == 16
    assert {"nav_msgs/msg/Odometry", "rcl_interfaces/srv/SetParameters",
            "rmw_dds_common/msg/ParticipantEntitiesInfo"} <= set(JAZZY)


@pytest.mark.parametrize("type_name", sorted(JAZZY))
def test_hash_matches_jazzy(type_name):
    assert type_hash(type_name) == JAZZY[type_name]


def test_short_key_and_user_data():
    assert type_hash("sensor_msgs/JointState") == JAZZY["sensor_msgs/msg/JointState"]
    assert user_data("std_msgs/String") == f"typehash={JAZZY['std_msgs/msg/String']};".encode()
    assert user_data("rcl_interfaces/srv/GetParameters", "serviceid=1.2;").startswith(b"serviceid=1.2;typehash=RIHS01_")


def test_hash_depends_on_layout(monkeypatch):
    """A changed field order must change the hash (so the test above really checks the layout)."""
    from quattro_msgs_py import definitions, type_hash as th
    swapped = dict(definitions.MESSAGES)
    swapped["std_msgs/msg/MultiArrayDimension"] = [("size", "uint32"), ("label", "string"), ("stride", "uint32")]
    monkeypatch.setattr(th, "MESSAGES", swapped)
    th.type_hash.cache_clear()
    try:
        assert th.type_hash("std_msgs/msg/Float64MultiArray") != JAZZY["std_msgs/msg/Float64MultiArray"]
    finally:
        th.type_hash.cache_clear()


def test_unknown_type_is_a_clear_error():
    with pytest.raises(KeyError, match="no definition"):
        type_hash("foo_msgs/msg/Bar")


@pytest.mark.parametrize("type_name", sorted(MESSAGES) + sorted(SERVICES))
def test_every_defined_type_has_a_well_formed_hash(type_name):
    """What rmw parses out of USER_DATA: ``RIHS01_`` and a 32-byte SHA-256 digest in lowercase hex."""
    h = type_hash(type_name)
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", h), h
    assert len(bytes.fromhex(h[len("RIHS01_"):])) == 32
