"""The relocalization result: the sensor's pose in the map with a confidence, or "not localised"."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["RelocPose"]


@dataclass(frozen=True)
class RelocPose:
    """Pose of the LiDAR in the map frame (roll and pitch taken as zero).

    Attributes:
        x, y, z: [m] in the map frame.
        yaw: [rad] about the map's z, in (-pi, pi].
        confidence: 0..1; a pose is ``localised`` only above the threshold of the method.
        localised: False means "not localised": x..yaw are then the best guess, not to be used.
        method: how it was found ("regressor+icp", "retrieval+icp", "regressor", "retrieval").
        rmse: [m] point-to-plane RMS residual after refinement (NaN without refinement).
        fitness: share of scan points within 0.2 m of the map after refinement (NaN without).
        reason: why not localised (empty when localised).

    """

    x: float
    y: float
    z: float
    yaw: float
    confidence: float
    localised: bool
    method: str
    rmse: float = math.nan
    fitness: float = math.nan
    reason: str = ""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Finite pose, confidence in [0, 1], a reason when not localised."""
        if not all(math.isfinite(v) for v in (self.x, self.y, self.z, self.yaw)):
            raise BadInput("pose", f"non-finite pose {self.x, self.y, self.z, self.yaw}")
        if not 0.0 <= self.confidence <= 1.0:
            raise BadInput("pose", f"confidence {self.confidence} outside [0, 1]")
        if not self.localised and not self.reason:
            raise BadInput("pose", "a pose that is not localised needs a reason")

    @property
    def T(self) -> np.ndarray:
        """4x4 ``T_map_lidar``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [self.x, self.y, self.z]
        return T

    def to_json(self) -> dict:
        """``pose.json``: {"x", "y", "z", "yaw", "confidence", "localised"} plus method, rmse, fitness, reason."""
        def num(v):
            return None if not math.isfinite(v) else round(float(v), 6)
        return {"x": num(self.x), "y": num(self.y), "z": num(self.z), "yaw": num(self.yaw),
                "confidence": round(float(self.confidence), 4), "localised": bool(self.localised),
                "method": self.method, "rmse": num(self.rmse), "fitness": num(self.fitness),
                "reason": self.reason}
