"""Radius outlier removal: drop points with too few neighbours within a radius (seed 001)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter

__all__ = ["RadiusOutlier"]


@dataclass(frozen=True)
class RadiusOutlier(Filter):
    """Remove p_i when the number of *other* points within ``radius`` does not exceed ``k``.

    Attributes:
        radius: [m] > 0.
        k: neighbour threshold (seed 001: removed if count <= k), >= 0.

    """

    name = "radius"
    radius: float = 0.2
    k: int = 3

    def validate(self) -> None:
        """Need radius > 0 and k >= 0."""
        if not self.radius > 0 or self.k < 0:
            raise BadInput("radius", f"need radius > 0 m and k >= 0, got {self.radius}, {self.k}")

    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """More than k other points within radius."""
        if len(cloud) == 0:
            return np.zeros(0, dtype=bool)
        tree = cKDTree(cloud.points)
        counts = tree.query_ball_point(cloud.points, self.radius, return_length=True, workers=-1)
        return (np.asarray(counts) - 1) > self.k
