"""``SprayArea``: one bay between two steel arches, the record perception hands the planner."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["SprayArea", "areas_from_json", "areas_to_json"]


@dataclass(frozen=True)
class SprayArea:
    """A spraying area (a bay) in one frame.

    Attributes:
        id: bay index (0 for the bay between the first two arches).
        points: surface points, shape (N, 3) [m], in ``frame``.
        normals: unit normals, shape (N, 3), pointing out of the rock toward the nozzle.
        arch_x: x [m] of the two bounding arch planes along ``frame``'s x, (left, right) with
            left < right, for a rig aligned with the tunnel.
        arch_planes: shape (2, 4), rows (nx, ny, nz, d) with n . p + d = 0, unit n.
        score: confidence in [0, 1].
        frame: the frame of the coordinates (``base_link`` when handed to the planner).
    """

    id: int
    points: np.ndarray
    normals: np.ndarray
    arch_x: tuple[float, float]
    arch_planes: np.ndarray
    score: float = 1.0
    frame: str = "base_link"

    def __post_init__(self) -> None:
        for name in ("points", "normals", "arch_planes"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "arch_x", (float(self.arch_x[0]), float(self.arch_x[1])))
        object.__setattr__(self, "id", int(self.id))
        object.__setattr__(self, "score", float(self.score))
        self.validate()

    def validate(self) -> None:
        """Raise ``BadInput`` unless shapes, units and orderings are consistent."""
        where = f"spray area {self.id}"
        if self.points.ndim != 2 or self.points.shape[1] != 3 or len(self.points) < 3:
            raise BadInput(where, f"points must be (N >= 3, 3), got {self.points.shape}")
        if self.normals.shape != self.points.shape:
            raise BadInput(where, f"normals {self.normals.shape} must match points {self.points.shape}")
        if not (np.all(np.isfinite(self.points)) and np.all(np.isfinite(self.normals))):
            raise BadInput(where, "points and normals must be finite")
        if np.any(np.abs(np.linalg.norm(self.normals, axis=1) - 1) > 1e-3):
            raise BadInput(where, "normals must be unit vectors")
        if self.arch_planes.shape != (2, 4):
            raise BadInput(where, f"arch_planes must be (2, 4), got {self.arch_planes.shape}")
        if not self.arch_x[0] < self.arch_x[1]:
            raise BadInput(where, f"arch_x must be (left, right) with left < right, got {self.arch_x}")
        if not 0.0 <= self.score <= 1.0:
            raise BadInput(where, f"score must be in [0, 1], got {self.score}")

    def transformed(self, T_new_frame: np.ndarray, new_frame: str) -> SprayArea:
        """The same area in ``new_frame``, given the 4x4 ``T_new_frame`` (old -> new)."""
        T = np.asarray(T_new_frame, dtype=float)
        R, t = T[:3, :3], T[:3, 3]
        pts = self.points @ R.T + t
        nrm = self.normals @ R.T
        planes = []
        for n, d in zip(self.arch_planes[:, :3], self.arch_planes[:, 3], strict=True):
            n_new = R @ n
            planes.append([*n_new, d - n_new @ t])
        xs = [-(p[3]) / p[0] if abs(p[0]) > 1e-9 else x for p, x in zip(planes, self.arch_x, strict=True)]
        xs = sorted(xs)
        return SprayArea(self.id, pts, nrm, (xs[0], xs[1]), np.array(planes), self.score, new_frame)


def areas_to_json(areas: Sequence[SprayArea]) -> dict:
    """The ``spray_areas.json`` object of ARCHITECTURE.md."""
    frames = {a.frame for a in areas}
    if len(frames) > 1:
        raise BadInput("areas", f"all areas must share one frame, got {sorted(frames)}")
    return {
        "frame": frames.pop() if frames else "base_link",
        "areas": [{
            "id": a.id,
            "points": np.round(a.points, 5).tolist(),
            "normals": np.round(a.normals, 5).tolist(),
            "arch_x": list(a.arch_x),
            "arch_planes": a.arch_planes.tolist(),
            "score": a.score,
        } for a in areas],
    }


def areas_from_json(obj: object, source: str = "spray_areas.json") -> list[SprayArea]:
    """Parse a ``spray_areas.json`` object; ``BadInput`` naming ``source`` when malformed."""
    if not isinstance(obj, dict) or not isinstance(obj.get("areas"), list):
        raise BadInput(source, "expected an object with an 'areas' list")
    frame = obj.get("frame", "base_link")
    out = []
    for i, a in enumerate(obj["areas"]):
        try:
            normals = np.asarray(a["normals"], dtype=float)
            normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
            out.append(SprayArea(int(a["id"]), np.asarray(a["points"], float), normals,
                                 tuple(a["arch_x"]), np.asarray(a["arch_planes"], float),
                                 float(a.get("score", 1.0)), frame))
        except (KeyError, TypeError, ValueError) as e:
            raise BadInput(source, f"area #{i}: {type(e).__name__}: {e}") from e
        except BadInput as e:
            raise BadInput(source, e.reason) from e
    return out
