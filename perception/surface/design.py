"""Design lines of a tunnel cross-section and the signed distance of points from them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["ArchDesign"]


@dataclass(frozen=True)
class ArchDesign:
    """The ``arch`` profile of ARCHITECTURE.md in the (y, z) plane.

    Vertical walls at y = +-width/2 from z = 0 to ``wall_height``, a semicircular crown of
    radius width/2 centred at (y0, z0 + wall_height); (y0, z0) shifts the whole line.

    Attributes:
        width, wall_height: [m]; y0, z0: [m] offset of the line's centre and floor.

    """

    width: float = 9.0
    wall_height: float = 3.5
    y0: float = 0.0
    z0: float = 0.0

    def validate(self) -> None:
        """Need width > 0 and wall_height >= 0."""
        if not self.width > 0 or not self.wall_height >= 0:
            raise BadInput("design", f"need width > 0 and wall_height >= 0, got {self.width}, "
                                     f"{self.wall_height}")

    def __post_init__(self) -> None:
        self.validate()

    @property
    def height(self) -> float:
        """Floor to crown [m]."""
        return self.wall_height + self.width / 2

    def signed_distance(self, yz: np.ndarray) -> np.ndarray:
        """Distance [m] of (N, 2) points from the line, positive outside (overbreak).

        Below the springline the distance is to the nearer wall; above it to the crown circle.
        """
        yz = np.asarray(yz, dtype=np.float64)
        y, z = yz[:, 0] - self.y0, yz[:, 1] - self.z0
        r = self.width / 2
        wall = np.abs(y) - r
        crown = np.hypot(y, z - self.wall_height) - r
        return np.where(z <= self.wall_height, wall, crown)

    def arc_length(self, yz: np.ndarray) -> np.ndarray:
        """Arc length [m] along the line from the right wall's foot (y = -width/2, z = 0)."""
        yz = np.asarray(yz, dtype=np.float64)
        y, z = yz[:, 0] - self.y0, yz[:, 1] - self.z0
        r, h = self.width / 2, self.wall_height
        phi = np.arctan2(z - h, -y)  # 0 at the right springline, pi at the left
        crown = h + r * np.clip(phi, 0, np.pi)
        right = np.clip(z, 0, h)
        left = 2 * h + np.pi * r - np.clip(z, 0, h)
        return np.where(z > h, crown, np.where(y < 0, right, left))
