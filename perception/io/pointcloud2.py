"""``sensor_msgs/PointCloud2`` decoding: the byte layout given by the message's field list."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["decode_pointcloud2"]

# sensor_msgs/PointField datatypes
_PF = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_RENAME = {"t": "time", "timestamp": "time", "time_stamp": "time", "channel": "ring"}


def decode_pointcloud2(msg: object, source: str = "PointCloud2") -> PointCloud:
    """Decode a deserialised PointCloud2 (attributes as in ROS) into a ``PointCloud``.

    Extra fields are kept; ``t``/``timestamp``/``time_stamp`` are named ``time`` and
    ``channel`` is named ``ring``. Points stay in the message's frame, named ``lidar``.

    Raises:
        BadInput: no x/y/z, an unknown datatype, or data shorter than ``row_step * height``.

    """
    fields = list(msg.fields)
    names = [f.name for f in fields]
    for axis in "xyz":
        if axis not in names:
            raise BadInput(source, f"PointCloud2 has no field {axis!r}; fields: {names}")
    order = ">" if msg.is_bigendian else "<"
    spec = {"names": [], "formats": [], "offsets": [], "itemsize": int(msg.point_step)}
    for f in fields:
        if f.datatype not in _PF:
            raise BadInput(source, f"PointCloud2 field {f.name}: datatype {f.datatype} unknown")
        if f.count != 1:
            continue
        spec["names"].append(f.name)
        spec["formats"].append(order + _PF[f.datatype])
        spec["offsets"].append(int(f.offset))
    dt = np.dtype(spec)
    data = np.asarray(msg.data, dtype=np.uint8)
    need = int(msg.row_step) * int(msg.height)
    if data.size < need or msg.point_step <= 0:
        raise BadInput(source, f"PointCloud2 data has {data.size} bytes, expected {need}")
    rows = data[:need].reshape(int(msg.height), int(msg.row_step))[:, :int(msg.width) * int(msg.point_step)]
    arr = np.frombuffer(np.ascontiguousarray(rows).tobytes(), dt)
    pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
    extra = {_RENAME.get(n, n): arr[n].astype(arr[n].dtype.newbyteorder("="))
             for n in spec["names"] if n not in "xyz"}
    return PointCloud(pts, extra)
