"""ROS bags through the ``rosbags`` library (no ROS install): ROS 1 .bag, ROS 2 .db3 and .mcap.

Point clouds come from ``sensor_msgs/PointCloud2`` and ``velodyne_msgs/VelodyneScan``
(VLP-16 packets, decoded by ``perception.io.velodyne``). The velodyne message types are
registered here from their definitions, so bags that lack them still read.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io.pointcloud2 import decode_pointcloud2
from perception.io.velodyne import Vlp16Decoder

__all__ = ["BagCloud", "read_bag_clouds"]

VELODYNE_MSGS = {
    "velodyne_msgs/msg/VelodynePacket": "builtin_interfaces/Time stamp\nuint8[1206] data\n",
    "velodyne_msgs/msg/VelodyneScan": "std_msgs/Header header\nvelodyne_msgs/VelodynePacket[] packets\n",
}
CLOUD_TYPES = ("sensor_msgs/msg/PointCloud2", "velodyne_msgs/msg/VelodyneScan")


@dataclass(frozen=True)
class BagCloud:
    """One cloud out of a bag: ``topic``, ``stamp`` [s] (header or scan time), ``frame_id``, ``cloud``."""

    topic: str
    stamp: float
    frame_id: str
    cloud: PointCloud


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in VELODYNE_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def read_bag_clouds(path: str | Path, topics: list[str] | None = None,
                    vlp16: dict | None = None) -> Iterator[BagCloud]:
    """Yield every point cloud of a bag in time order.

    Args:
        path: a ROS 1 ``.bag`` file, or a ROS 2 bag folder (or its ``.db3``/``.mcap`` file).
        topics: restrict to these topics; default every PointCloud2 and VelodyneScan topic.
        vlp16: keyword arguments of ``Vlp16Decoder`` for VelodyneScan topics.

    Raises:
        BadInput: the bag cannot be opened or read, or it holds no point cloud topic.

    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise BadInput(path, "no such bag file or folder")
    in_folder = path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists()
    bag_path = path.parent if in_folder else path
    try:
        reader = AnyReader([bag_path], default_typestore=_typestore())
        reader.open()
    except Exception as e:  # rosbags raises several unrelated types
        raise BadInput(path, f"cannot open as a ROS bag ({type(e).__name__}: {e}); expected a ROS 1 "
                             f".bag file or a ROS 2 bag folder with metadata.yaml") from e
    try:
        conns = [c for c in reader.connections if c.msgtype in CLOUD_TYPES
                 and (topics is None or c.topic in topics)]
        if not conns:
            have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
            raise BadInput(path, f"no point cloud topic (PointCloud2 or VelodyneScan); topics: {have}")
        try:
            yield from _messages(reader, conns, path, vlp16 or {})
        except BadInput:
            raise
        except Exception as e:
            raise BadInput(path, f"corrupt or truncated bag ({type(e).__name__}: {e})") from e
    finally:
        reader.close()


def _messages(reader, conns, path: Path, vlp16: dict) -> Iterator[BagCloud]:
    decoders: dict[str, Vlp16Decoder] = {}
    for conn, _t, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        if conn.msgtype.endswith("PointCloud2"):
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            yield BagCloud(conn.topic, stamp, msg.header.frame_id,
                           decode_pointcloud2(msg, f"{path}:{conn.topic}"))
            continue
        dec = decoders.setdefault(conn.topic, Vlp16Decoder(**vlp16))
        packets = [(bytes(p.data), p.stamp.sec + 1e-9 * p.stamp.nanosec) for p in msg.packets]
        for stamp, cloud in dec.feed(packets):
            yield BagCloud(conn.topic, stamp, msg.header.frame_id, cloud)
