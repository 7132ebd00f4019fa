"""Joint limits: position, velocity, acceleration and jerk, and loading them from YAML."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["JointLimits", "load_limits_yaml"]


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, in joint order.

    Attributes:
        names: joint names.
        lower, upper: position limits [rad or m], shape (n,).
        velocity: [rad/s or m/s], acceleration: [rad/s^2 or m/s^2], jerk: [rad/s^3 or m/s^3],
            each shape (n,), all > 0.
        source: where acceleration and jerk came from (a file, or "derived").

    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        for field in ("lower", "upper", "velocity", "acceleration", "jerk"):
            arr = np.array(getattr(self, field), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, field, arr)
        self.validate()

    def validate(self) -> None:
        """Raise ``BadInput`` unless shapes agree, lower <= upper and the rates are > 0."""
        n = len(self.names)
        for field in ("lower", "upper", "velocity", "acceleration", "jerk"):
            arr = getattr(self, field)
            if arr.shape != (n,):
                raise BadInput(field, f"expected shape ({n},), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise BadInput(field, f"limits must be finite, got {arr.tolist()}")
        if np.any(self.lower > self.upper):
            raise BadInput("lower", "each lower position limit must be <= its upper limit")
        for field in ("velocity", "acceleration", "jerk"):
            if np.any(getattr(self, field) <= 0):
                raise BadInput(field, f"{field} limits must be > 0, got {getattr(self, field)}")

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped into the position limits (a new array)."""
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def contains(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``q`` lies within the position limits, up to ``tol``."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def as_dict(self) -> dict[str, dict[str, object]]:
        """The ``limits`` block of trajectory.json: name -> position, velocity, ..."""
        return {
            name: {
                "position": [float(self.lower[i]), float(self.upper[i])],
                "velocity": float(self.velocity[i]),
                "acceleration": float(self.acceleration[i]),
                "jerk": float(self.jerk[i]),
            }
            for i, name in enumerate(self.names)
        }


def load_limits_yaml(path: str | Path, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration and jerk limits for ``names`` from a limits YAML (see urdf/limits.yaml).

    Returns:
        (acceleration, jerk), each shape (len(names),).

    """
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError as e:
        raise BadInput(path, "no such limits file") from e
    except yaml.YAMLError as e:
        raise BadInput(path, f"malformed YAML: {e}") from e
    if not isinstance(doc, dict) or not isinstance(doc.get("joints"), dict):
        raise BadInput(path, "expected a mapping with a 'joints:' block")
    joints = doc["joints"]
    unknown = sorted(set(joints) - set(names))
    if unknown:
        raise BadInput(path, f"unknown joints {unknown}; the robot has {list(names)}")
    acc, jerk = [], []
    for name in names:
        entry = joints.get(name)
        if not isinstance(entry, dict) or "acceleration" not in entry or "jerk" not in entry:
            raise BadInput(path, f"joint {name!r} needs 'acceleration' and 'jerk'")
        try:
            acc.append(float(entry["acceleration"]))
            jerk.append(float(entry["jerk"]))
        except (TypeError, ValueError) as e:
            raise BadInput(path, f"joint {name!r}: limits must be numbers") from e
    return np.array(acc), np.array(jerk)
