"""One entry point for cloud files: the format from the suffix, non-finite points dropped."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io.pcd import read_pcd
from perception.io.ply import read_ply
from perception.io.xyz import read_xyz

__all__ = ["CLOUD_SUFFIXES", "drop_nonfinite", "load_cloud"]

log = logging.getLogger(__name__)
CLOUD_SUFFIXES = {".pcd": read_pcd, ".ply": read_ply, ".xyz": read_xyz, ".txt": read_xyz,
                  ".csv": read_xyz, ".pts": read_xyz}


def drop_nonfinite(cloud: PointCloud, source: str | Path = "cloud") -> tuple[PointCloud, int]:
    """Remove points with a NaN or infinite coordinate; returns the cloud and how many went.

    Raises:
        BadInput: nothing finite is left (an empty cloud).

    """
    ok = np.isfinite(cloud.points).all(axis=1)
    dropped = int((~ok).sum())
    if dropped:
        log.info("%s: dropped %d of %d points with NaN or infinite coordinates",
                 source, dropped, len(cloud))
        cloud = cloud.select(ok)
    if len(cloud) == 0:
        raise BadInput(source, "empty cloud: no points with finite coordinates"
                       + (f" ({dropped} were NaN or infinite)" if dropped else ""))
    return cloud, dropped


def load_cloud(path: str | Path, frame: str = "lidar") -> PointCloud:
    """Read a PCD, PLY, XYZ/TXT/PTS or CSV cloud with its extra fields, in ``frame``.

    NaN and infinite points are dropped and counted in the log (``perception.io.load``).

    Raises:
        BadInput: unknown suffix, a corrupt or truncated file, or an empty cloud.

    """
    path = Path(path)
    reader = CLOUD_SUFFIXES.get(path.suffix.lower())
    if reader is None:
        raise BadInput(path, f"unknown cloud format {path.suffix!r}; expected one of "
                             f"{', '.join(sorted(CLOUD_SUFFIXES))}")
    if not path.is_file():
        raise BadInput(path, "no such file")
    cloud, _ = drop_nonfinite(reader(path), path)
    return PointCloud(cloud.points, dict(cloud.fields), frame)
