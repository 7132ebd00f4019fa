"""Statistical outlier removal with seed 001's mean neighbour distance and mu + alpha sigma."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter
from perception.kdtree import workers_for

__all__ = ["StatisticalOutlier", "mean_neighbour_distance"]


def mean_neighbour_distance(points: np.ndarray, n: int) -> np.ndarray:
    """d_i = (1/n) sum_j |p_i - p_ij| over the n nearest other points [m], shape (N,)."""
    tree = cKDTree(points)
    dist, _ = tree.query(points, k=n + 1, workers=workers_for(len(points), n + 1))
    return dist[:, 1:].mean(axis=1)


@dataclass(frozen=True)
class StatisticalOutlier(Filter):
    """Remove points whose mean neighbour distance d_i exceeds mu + alpha sigma.

    Seed 001 writes mu_i as the mean distance of p_i to its n neighbours, sigma as the standard
    deviation of those distances, and the threshold T = mu +- alpha sigma. We read it as PCL does
    (the reference implementation the seed used): mu and sigma are the mean and standard
    deviation of d_i over the whole cloud, and a point is noise if d_i > mu + alpha sigma
    (too dense a point is never noise, so only the upper side applies).

    Attributes:
        n: neighbours per point, >= 1.
        alpha: strictness; smaller removes more.

    """

    name = "statistical"
    n: int = 20
    alpha: float = 2.0

    def validate(self) -> None:
        """Need n >= 1 and a finite alpha."""
        if self.n < 1 or not np.isfinite(self.alpha):
            raise BadInput("statistical", f"need n >= 1 and a finite alpha, got {self.n}, {self.alpha}")

    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """d_i <= mu + alpha sigma."""
        if len(cloud) <= self.n:
            return np.ones(len(cloud), dtype=bool)
        d = mean_neighbour_distance(cloud.points, self.n)
        return d <= d.mean() + self.alpha * d.std()
