"""Pass-through (box) filter: keep points inside axis-aligned bounds (seed 001, formula 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.base import Filter

__all__ = ["PassThrough"]


@dataclass(frozen=True)
class PassThrough(Filter):
    """Keep x_min <= x <= x_max, likewise y and z; ``None`` leaves an axis open.

    Attributes:
        x, y, z: ``(min, max)`` [m] in the cloud's frame, or None.

    """

    name = "passthrough"
    x: tuple[float, float] | None = None
    y: tuple[float, float] | None = None
    z: tuple[float, float] | None = None

    def validate(self) -> None:
        """Each given range has min <= max."""
        for axis, r in (("x", self.x), ("y", self.y), ("z", self.z)):
            if r is not None and (len(r) != 2 or not r[0] <= r[1]):
                raise BadInput(f"passthrough.{axis}", f"expected (min, max) with min <= max, got {r}")

    def keep_mask(self, cloud: PointCloud) -> np.ndarray:
        """Inside the box."""
        keep = np.ones(len(cloud), dtype=bool)
        for i, r in enumerate((self.x, self.y, self.z)):
            if r is not None:
                c = cloud.points[:, i]
                keep &= (c >= r[0]) & (c <= r[1])
        return keep
