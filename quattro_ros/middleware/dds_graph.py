"""Who is on the ROS graph: the node names behind DDS endpoints, from ``ros_discovery_info``.

Every ROS 2 participant (rclpy on rmw_cyclonedds, and our DDS nodes) publishes one
``rmw_dds_common/ParticipantEntitiesInfo`` sample listing its nodes and each node's reader
and writer GIDs (a GID is the endpoint's 16-byte DDS GUID). The topic is keyless, so a
reader keeps only the newest sample: :class:`GraphView` takes every sample as it comes and
keeps the newest one per participant.
"""
from __future__ import annotations

from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from quattro_msgs_py import qos as q
from quattro_msgs_py.dds import message_class
from quattro_msgs_py.type_hash import user_data

from .dds_qos import dds_qos
from .ros_args import fully_qualified_name

TOPIC = "ros_discovery_info"
TYPE = "rmw_dds_common/ParticipantEntitiesInfo"
# Deep enough for every announcement between two refreshes (each node announces once per new endpoint).
HISTORY = q.QoS(q.RELIABLE, q.TRANSIENT_LOCAL, 1000)


class GraphView:
    def __init__(self, participant, topic: Topic | None = None):
        topic = topic or Topic(participant, TOPIC, message_class(TYPE))
        # rmw_cyclonedds logs a warning for every endpoint without a type hash, this reader included
        self._reader = DataReader(participant, topic, qos=dds_qos(HISTORY, user_data(TYPE)))
        self._participants: dict[bytes, list] = {}      # participant GID -> its NodeEntitiesInfo list

    def refresh(self) -> None:
        while True:
            samples = self._reader.take(N=256)
            for info in samples:
                if getattr(info, "node_entities_info_seq", None) is not None:
                    self._participants[bytes(info.gid.data)] = list(info.node_entities_info_seq)
            if len(samples) < 256:
                return

    def node_names(self) -> list[str]:
        self.refresh()
        return sorted({fully_qualified_name(n.node_namespace, n.node_name)
                       for nodes in self._participants.values() for n in nodes})

    def reader_nodes(self, reader_gids) -> set[str]:
        """Fully qualified names of the nodes that own these reader GIDs (unannounced readers are left out)."""
        self.refresh()
        wanted = {bytes(g)[:16] for g in reader_gids}
        return {fully_qualified_name(n.node_namespace, n.node_name)
                for nodes in self._participants.values() for n in nodes
                if any(bytes(g.data)[:16] in wanted for g in n.reader_gid_seq)}
