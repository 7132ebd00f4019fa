"""Range crop: drop points too close to (or too far from) the sensor (seed 000, IV.B.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter

__all__ = ["RangeCrop"]


@dataclass(frozen=True)
class RangeCrop(Filter):
    """Keep min_range <= |p| <= max_range, distances from the frame origin (the sensor).

    Attributes:
        min_range: [m] >= 0; the boom, the rig and dust right at the sensor lie below it.
        max_range: [m] > min_range.

    """

    name = "range"
    min_range: float = 0.5
    max_range: float = 100.0

    def validate(self) -> None:
        """0 <= min_range < max_range."""
        if not 0 <= self.min_range < self.max_range:
            raise BadInput("range", f"need 0 <= min_range < max_range, got {self.min_range}, "
                                    f"{self.max_range}")

    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """Within the range band."""
        r2 = np.einsum("ij,ij->i", cloud.points, cloud.points)
        return (r2 >= self.min_range ** 2) & (r2 <= self.max_range ** 2)
