"""Angle crop: drop points in given azimuth sectors of the sensor (seed 000, IV.B.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter

__all__ = ["AngleCrop"]


@dataclass(frozen=True)
class AngleCrop(Filter):
    """Remove points whose azimuth atan2(y, x) lies in any of the excluded sectors.

    Attributes:
        exclude_deg: sectors ``(from, to)`` [deg], counter-clockwise from x (the sensor's
            forward axis); a sector may wrap (``(300, 60)``). E.g. the boom behind a LiDAR.
        elevation_min_deg, elevation_max_deg: optional elevation band to keep [deg].

    """

    name = "angle"
    exclude_deg: tuple[tuple[float, float], ...] = ()
    elevation_min_deg: float = -90.0
    elevation_max_deg: float = 90.0

    def validate(self) -> None:
        """Sectors are pairs; the elevation band is ordered."""
        for s in self.exclude_deg:
            if len(s) != 2 or not all(math.isfinite(v) for v in s):
                raise BadInput("angle.exclude_deg", f"expected (from, to) pairs in deg, got {s}")
        if not -90 <= self.elevation_min_deg < self.elevation_max_deg <= 90:
            raise BadInput("angle", f"need -90 <= elevation_min_deg < elevation_max_deg <= 90, got "
                                    f"{self.elevation_min_deg}, {self.elevation_max_deg}")

    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """Outside every excluded sector, inside the elevation band."""
        p = cloud.points
        az = np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360.0
        keep = np.ones(len(p), dtype=bool)
        for a, b in self.exclude_deg:
            a, b = a % 360.0, b % 360.0
            keep &= ~(((az >= a) & (az <= b)) if a <= b else ((az >= a) | (az <= b)))
        if self.elevation_min_deg > -90 or self.elevation_max_deg < 90:
            el = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
            keep &= (el >= self.elevation_min_deg) & (el <= self.elevation_max_deg)
        return keep
