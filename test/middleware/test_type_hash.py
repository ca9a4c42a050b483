"""RIHS01 hashes computed from quattro_msgs_py.definitions vs ROS 2 Jazzy's (REFERENCE.md)."""
import pytest

from quattro_msgs_py.type_hash import type_hash, user_data

# Copied from REFERENCE.md, "ROS 2 wire facts" (hashes seen on a real Jazzy)
JAZZY = {
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "std_msgs/msg/Float64": "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    "std_msgs/msg/Float64MultiArray": "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
    "std_msgs/msg/Header": "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "nav_msgs/msg/Path": "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "geometry_msgs/msg/PoseStamped": "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "rosgraph_msgs/msg/Clock": "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    "diagnostic_msgs/msg/DiagnosticArray": "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    "rcl_interfaces/msg/ParameterEvent": "RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204",
    "rcl_interfaces/srv/GetParameters": "RIHS01_bf9803d5c74cf989a5de3e0c2e99444599a627c7ff75f97b8c05b01003675cbc",
    "rcl_interfaces/srv/SetParameters": "RIHS01_56eed9a67e169f9cb6c1f987bc88f868c14a8fc9f743a263bc734c154015d7e0",
    "rcl_interfaces/srv/ListParameters": "RIHS01_3e6062bfbb27bfb8730d4cef2558221f51a11646d78e7bb30a1e83afac3aad9d",
    "rcl_interfaces/srv/DescribeParameters": "RIHS01_845b484d71eb0673dae682f2e3ba3c4851a65a3dcfb97bddd82c5b57e91e4cff",
    "rmw_dds_common/msg/ParticipantEntitiesInfo":
        "RIHS01_91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e",
}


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


def test_pamoja_parses_our_hashes():
    """pamoja-ros2 cannot compute hashes, but it parses them: ours must be well-formed RIHS01."""
    ros2 = pytest.importorskip("pamoja.ros2")
    digest = ros2.type_hash_digest(type_hash("std_msgs/msg/String"))
    assert digest is not None and bytes(digest).hex() == JAZZY["std_msgs/msg/String"][len("RIHS01_"):]
