"""The point cloud record every perception stage passes along."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import BadInput

__all__ = ["PointCloud"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class PointCloud:
    """Points in one frame with optional per-point fields.

    Attributes:
        points: shape (N, 3) float64 [m], coordinates in ``frame``.
        fields: per-point extra values by name (``intensity``, ``ring``, ``time`` [s] ...),
            each of length N; read-only copies.
        frame: name of the frame the points are in (``lidar``, ``base_link``, ``world`` ...).

    """

    points: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    frame: str = "lidar"

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", _frozen(np.asarray(self.points, dtype=np.float64)))
        object.__setattr__(self, "fields", {k: _frozen(np.asarray(v)) for k, v in self.fields.items()})
        self.validate()

    def validate(self) -> None:
        """Raise ``BadInput`` unless points are (N, 3) and every field has N rows."""
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise BadInput("points", f"expected shape (N, 3), got {self.points.shape}")
        for name, v in self.fields.items():
            if len(v) != len(self.points):
                raise BadInput(f"field {name}", f"expected {len(self.points)} rows, got {len(v)}")

    @classmethod
    def _fresh(cls, points: np.ndarray, fields: dict[str, np.ndarray], frame: str) -> PointCloud:
        """Wrap arrays this module just made (no copies; they are frozen in place)."""
        obj = object.__new__(cls)
        for a in (points, *fields.values()):
            a.flags.writeable = False
        object.__setattr__(obj, "points", points)
        object.__setattr__(obj, "fields", fields)
        object.__setattr__(obj, "frame", frame)
        obj.validate()
        return obj

    def __len__(self) -> int:
        return len(self.points)

    def select(self, mask_or_index: np.ndarray) -> PointCloud:
        """The subset given by a boolean mask or an index array, fields kept."""
        idx = np.asarray(mask_or_index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return PointCloud._fresh(self.points.take(idx, axis=0),
                                 {k: v.take(idx, axis=0) for k, v in self.fields.items()}, self.frame)

    def transformed(self, T_new_old: np.ndarray, frame: str) -> PointCloud:
        """The same points mapped by the 4x4 ``T_new_old`` into ``frame``."""
        T = np.asarray(T_new_old, dtype=np.float64)
        if T.shape != (4, 4):
            raise BadInput("T_new_old", f"expected shape (4, 4), got {T.shape}")
        return PointCloud(self.points @ T[:3, :3].T + T[:3, 3], dict(self.fields), frame)

    @staticmethod
    def concatenate(clouds: list[PointCloud], frame: str | None = None) -> PointCloud:
        """Stack clouds of one frame; only the fields every cloud has are kept."""
        if not clouds:
            raise BadInput("clouds", "expected at least one cloud, got none")
        names = set.intersection(*(set(c.fields) for c in clouds))
        return PointCloud(np.concatenate([c.points for c in clouds]),
                          {n: np.concatenate([c.fields[n] for c in clouds]) for n in sorted(names)},
                          frame or clouds[0].frame)
