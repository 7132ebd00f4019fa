"""PointCloud2 through the three bag formats rosbags writes: ROS 2 sqlite3 and mcap, ROS 1."""

import shutil

import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.io import read_bag_clouds
from tests.test_perception_io import NEBULA_BAG


def _pc2_msg(store, pts, intensity, ring, t, stamp_ns):
    M = store.types
    Header, Time = M["std_msgs/msg/Header"], M["builtin_interfaces/msg/Time"]
    PF, PC2 = M["sensor_msgs/msg/PointField"], M["sensor_msgs/msg/PointCloud2"]
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"),
                   ("pad", "u1", (2,)), ("t", "<f4")])
    arr = np.zeros(len(pts), dt)
    arr["x"], arr["y"], arr["z"] = pts.T
    arr["intensity"], arr["ring"], arr["t"] = intensity, ring, t
    fields = [PF(name="x", offset=0, datatype=7, count=1), PF(name="y", offset=4, datatype=7, count=1),
              PF(name="z", offset=8, datatype=7, count=1), PF(name="intensity", offset=12, datatype=7, count=1),
              PF(name="ring", offset=16, datatype=4, count=1), PF(name="t", offset=20, datatype=7, count=1)]
    extra = {"seq": 0} if "seq" in Header.__dataclass_fields__ else {}  # ROS 1 headers count
    header = Header(stamp=Time(sec=stamp_ns // 10 ** 9, nanosec=stamp_ns % 10 ** 9), frame_id="os_lidar",
                    **extra)
    return PC2(header=header, height=1, width=len(pts), fields=fields, is_bigendian=False,
               point_step=dt.itemsize, row_step=dt.itemsize * len(pts), data=arr.view(np.uint8),
               is_dense=True)


@pytest.mark.parametrize("kind", ["ros2_sqlite3", "ros2_mcap", "ros1"])
def test_pointcloud2_bag_formats(tmp_path, kind):
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(9)
    pts = rng.normal(size=(500, 3)).astype(np.float32)
    inten = rng.uniform(0, 255, 500).astype(np.float32)
    ring = rng.integers(0, 32, 500).astype(np.uint16)
    t = np.linspace(0, 0.1, 500, dtype=np.float32)
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        store = get_typestore(Stores.ROS1_NOETIC)
        path = tmp_path / "rec.bag"
        with Writer(path) as w:
            conn = w.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=store)
            for k in range(2):
                msg = _pc2_msg(store, pts + k, inten, ring, t, 1_000_000_000 + k * 100_000_000)
                w.write(conn, 1_000_000_000 + k, store.serialize_ros1(msg, conn.msgtype))
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        store = get_typestore(Stores.ROS2_HUMBLE)
        path = tmp_path / "rec"
        plugin = StoragePlugin.MCAP if kind == "ros2_mcap" else StoragePlugin.SQLITE3
        with Writer(path, version=9, storage_plugin=plugin) as w:
            conn = w.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=store)
            for k in range(2):
                msg = _pc2_msg(store, pts + k, inten, ring, t, 1_000_000_000 + k * 100_000_000)
                w.write(conn, 1_000_000_000 + k, store.serialize_cdr(msg, conn.msgtype))
    clouds = list(read_bag_clouds(path))
    assert [c.topic for c in clouds] == ["/points", "/points"]
    assert clouds[1].frame_id == "os_lidar" and abs(clouds[1].stamp - 1.1) < 1e-9
    c = clouds[1].cloud
    assert np.allclose(c.points, pts + 1, atol=1e-6)
    assert np.array_equal(c.fields["ring"], ring) and np.allclose(c.fields["time"], t)
    assert np.allclose(c.fields["intensity"], inten)


def test_truncated_bag_is_bad_input(tmp_path):
    bag = tmp_path / "bag"
    shutil.copytree(NEBULA_BAG, bag)
    db = next(bag.glob("*.db3"))
    db.write_bytes(db.read_bytes()[:300_000])
    with pytest.raises(BadInput) as e:
        list(read_bag_clouds(bag))
    assert "bag" in str(e.value)


def test_bag_without_cloud_topics_lists_topics(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / "other"
    with Writer(path, version=9) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        w.write(conn, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="hi"), conn.msgtype))
    with pytest.raises(BadInput, match="/chatter"):
        list(read_bag_clouds(path))
