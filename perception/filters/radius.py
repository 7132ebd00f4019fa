"""Radius outlier removal: drop points with too few neighbours within a radius (seed 001)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter
from perception.kdtree import workers_for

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
        # more than k others within r  <=>  the (k + 2)-th nearest point (self first) is within r;
        # a bounded k-NN query stops early where a ball count would visit every neighbour
        tree = cKDTree(cloud.points)
        d, _ = tree.query(cloud.points, k=self.k + 2, distance_upper_bound=self.radius,
                          workers=workers_for(len(cloud), self.k + 2))
        return np.isfinite(d[:, -1])
