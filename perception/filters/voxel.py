"""Voxel-grid downsampling: one point (the centroid) per occupied cube."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter, FilterResult

__all__ = ["VoxelDownsample", "voxel_keys"]


def voxel_keys(points: np.ndarray, size: float) -> np.ndarray:
    """One int64 key per point naming its voxel of edge ``size`` [m] (21 bits per axis)."""
    ijk = np.floor(points / size).astype(np.int64)
    ijk -= ijk.min(axis=0)
    if ijk.size and ijk.max() >= 1 << 21:
        raise BadInput("voxel.size", f"{size} m is too small for a cloud this large "
                                     f"({ijk.max(axis=0)} voxels per axis, at most {1 << 21})")
    return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]


@dataclass(frozen=True)
class VoxelDownsample(Filter):
    """Replace the points of each voxel by their centroid.

    Float fields are averaged; others (ring, return type) are taken from one of the
    voxel's points (deterministic, not necessarily the first).

    Attributes:
        size: voxel edge [m] > 0.

    """

    name = "voxel"
    size: float = 0.05

    def validate(self) -> None:
        """Need size > 0."""
        if not self.size > 0:
            raise BadInput("voxel.size", f"expected > 0 m, got {self.size}")

    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """The first point of each voxel (used when a selection is wanted instead of centroids)."""
        _, first = np.unique(voxel_keys(cloud.points, self.size), return_index=True)
        mask = np.zeros(len(cloud), dtype=bool)
        mask[first] = True
        return mask

    def apply(self, cloud: PointCloud) -> FilterResult:
        """Centroids of the occupied voxels."""
        if len(cloud) == 0:
            return FilterResult(cloud, 0, self.name, None)
        keys = voxel_keys(cloud.points, self.size)
        order = np.argsort(keys)  # quicksort: 7x faster than a stable sort here
        k = keys[order]
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        counts = np.diff(np.r_[starts, len(k)])
        pts = np.add.reduceat(cloud.points[order], starts, axis=0) / counts[:, None]
        fields = {}
        for name, v in cloud.fields.items():
            v = v[order]
            if v.dtype.kind == "f" and v.ndim == 1:
                fields[name] = (np.add.reduceat(v.astype(np.float64), starts) / counts).astype(v.dtype)
            else:
                fields[name] = v[starts]
        out = PointCloud(pts, fields, cloud.frame)
        return FilterResult(out, len(cloud) - len(out), self.name, None)
