"""Two (or more) sensors with known mounts merged into one cloud in a common frame (seed 001)."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["merge_sensors"]


def merge_sensors(clouds: dict[str, PointCloud], mounts: dict[str, np.ndarray],
                  frame: str = "base_link") -> PointCloud:
    """Map each sensor's cloud by its mount ``T_frame_sensor`` and stack them.

    The result has a ``sensor`` field (index into ``sorted(clouds)``); fields every cloud
    shares are kept.

    Raises:
        BadInput: a cloud without a mount, or a mount that is not a rigid 4x4 transform.

    """
    if not clouds:
        raise BadInput("clouds", "expected at least one sensor cloud")
    parts = []
    for k, name in enumerate(sorted(clouds)):
        if name not in mounts:
            raise BadInput(f"mounts.{name}", f"no mount for sensor {name!r}; mounts given: {sorted(mounts)}")
        T = np.asarray(mounts[name], dtype=np.float64)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise BadInput(f"mounts.{name}", "expected a rigid 4x4 transform T_frame_sensor")
        c = clouds[name].transformed(T, frame)
        parts.append(PointCloud(c.points, {**c.fields, "sensor": np.full(len(c), k, np.uint8)}, frame))
    return PointCloud.concatenate(parts, frame)
