"""The Quattro graph's contract: topic names, QoS profiles, message types, conversions.

- :mod:`quattro_msgs_py.topics` - topic names and their message types
- :mod:`quattro_msgs_py.qos` - QoS profiles as plain data (:class:`~quattro_msgs_py.qos.QoS`)
- :mod:`quattro_msgs_py.definitions` - ROS 2 field layouts of every type used, as data
- :mod:`quattro_msgs_py.type_hash` - RIHS01 type hashes computed from those layouts
- :mod:`quattro_msgs_py.conversions` - numpy <-> message, duck-typed (rclpy or IDL classes)
- :mod:`quattro_msgs_py.dds` - Cyclone DDS IDL structs (the only module that needs cyclonedds)

Importing this package (and everything but ``dds``) needs neither ROS nor cyclonedds.
"""
from . import qos, topics
from .conversions import MessageError

__all__ = ["MessageError", "qos", "topics"]
