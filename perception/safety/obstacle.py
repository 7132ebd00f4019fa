"""The obstacle record of the safety branch, as written to obstacles.json."""

from __future__ import annotations

import math
from dataclasses import dataclass

from kinematics.errors import BadInput

__all__ = ["CLASSES", "Obstacle"]

CLASSES = ("person", "machine", "obstacle")


@dataclass(frozen=True)
class Obstacle:
    """One obstacle in front of the carrier.

    Attributes:
        label: ``person`` | ``machine`` | ``obstacle`` (the infrared detector's class, or
            ``obstacle`` for a radar cluster no box explains).
        score: confidence in [0, 1] (the detector's score; radar-only: ``RADAR_ONLY_SCORE``).
        position: (x, y, z) in ``base_link`` [m]: the cluster's top-down box centre on the floor.
        distance: seed 001's distance [m]: radar origin to the cluster's nearest point, in the
            horizontal plane; NaN when no radar cluster was associated.
        nearest: (x, y) of that nearest point in ``base_link`` [m].
        box: [x1, y1, x2, y2] in the infrared image [px], or None.
        points: radar points in the cluster; doppler: their mean radial velocity [m/s].
        source: ``fused`` | ``radar`` | ``infrared``.
        cluster: index of its radar cluster in the frame (-1: none).

    """

    label: str
    score: float
    position: tuple[float, float, float]
    distance: float
    nearest: tuple[float, float] | None = None
    box: tuple[float, float, float, float] | None = None
    points: int = 0
    doppler: float = 0.0
    source: str = "fused"
    cluster: int = -1

    def validate(self) -> Obstacle:
        """``BadInput`` on an unknown class or source, a score outside [0, 1], a negative distance."""
        if self.label not in CLASSES:
            raise BadInput("obstacle", f"class {self.label!r} not one of {', '.join(CLASSES)}")
        if self.source not in ("fused", "radar", "infrared"):
            raise BadInput("obstacle", f"source {self.source!r} not one of fused, radar, infrared")
        if not 0 <= self.score <= 1 or (not math.isnan(self.distance) and self.distance < 0):
            raise BadInput("obstacle", f"score {self.score} must be in [0, 1], distance {self.distance} >= 0")
        return self

    def to_dict(self) -> dict:
        """The obstacles.json entry."""
        return {"class": self.label, "score": round(float(self.score), 4),
                "position": [round(float(v), 4) for v in self.position],
                "distance": None if math.isnan(self.distance) else round(float(self.distance), 4),
                "nearest": None if self.nearest is None else [round(float(v), 4) for v in self.nearest],
                "box": None if self.box is None else [round(float(v), 2) for v in self.box],
                "points": int(self.points), "doppler": round(float(self.doppler), 4), "source": self.source}
