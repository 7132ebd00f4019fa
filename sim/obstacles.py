"""Obstacles on the tunnel floor (seed 001): people, boards, bottles and machines with truth.

A scene lists them under ``obstacles: [{kind, position: [x, y, z], yaw}]`` in ``world``
(none by default). Each is a closed prism mesh for the ray casters of the infrared camera and
the radars, with a temperature for the thermal image and a detector class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["KINDS", "Obstacle", "obstacle_mesh", "parse_obstacles", "random_obstacles"]

# kind -> (footprint: ("box", length_x, width_y) | ("cyl", radius), height [m],
#          temperature [deg C], detector class)
KINDS: dict[str, tuple[tuple, float, float, str]] = {
    "person": (("cyl", 0.24), 1.75, 33.0, "person"),      # skin/clothing 30-35 C
    "board": (("box", 0.05, 1.20), 0.80, 24.0, "obstacle"),
    "bottle": (("cyl", 0.13), 0.50, 17.0, "obstacle"),    # cold water in a warm heading
    "machine": (("box", 2.20, 1.50), 1.60, 55.0, "machine"),  # hot engine casing
}


@dataclass(frozen=True)
class Obstacle:
    """One obstacle standing on the floor.

    Attributes:
        kind: ``person`` | ``board`` | ``bottle`` | ``machine``.
        position: (3,) footprint centre in ``world`` [m] (z: its base, usually 0).
        yaw: rotation about world z [rad].

    """

    kind: str
    position: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))
        self.validate()

    def validate(self, source: str = "obstacles") -> None:
        """``BadInput`` on an unknown kind or a position that is not 3 finite numbers."""
        if self.kind not in KINDS:
            raise BadInput(source, f"kind {self.kind!r} is not allowed; expected one of {', '.join(KINDS)}")
        if len(self.position) != 3 or not all(math.isfinite(v) for v in self.position):
            raise BadInput(source, f"position {list(self.position)} must be 3 finite numbers [x, y, z] m")
        if not math.isfinite(self.yaw):
            raise BadInput(source, f"yaw {self.yaw} must be finite [rad]")

    @property
    def height(self) -> float:
        """Height [m]."""
        return KINDS[self.kind][1]

    @property
    def temperature(self) -> float:
        """Surface temperature [deg C]."""
        return KINDS[self.kind][2]

    @property
    def label(self) -> str:
        """Detector class: ``person``, ``machine`` or ``obstacle``."""
        return KINDS[self.kind][3]

    def footprint(self, sides: int = 16) -> np.ndarray:
        """(n, 2) world xy of the footprint polygon, counter-clockwise [m]."""
        shape = KINDS[self.kind][0]
        if shape[0] == "box":
            hx, hy = shape[1] / 2, shape[2] / 2
            local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        else:
            a = np.arange(sides) * 2 * np.pi / sides
            local = shape[1] * np.c_[np.cos(a), np.sin(a)]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.array(self.position[:2])

    def to_dict(self) -> dict:
        """The truth record: kind, class, position, yaw, height, footprint."""
        return {"kind": self.kind, "class": self.label, "position": list(self.position), "yaw": self.yaw,
                "height": self.height, "temperature": self.temperature,
                "footprint": np.round(self.footprint(), 4).tolist()}


def obstacle_mesh(obstacle: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    """A closed prism over the footprint: vertices (V, 3) [m] in ``world`` and triangles (T, 3)."""
    ring = obstacle.footprint()
    n = len(ring)
    z0 = obstacle.position[2]
    z1 = z0 + obstacle.height
    v = np.vstack([np.c_[ring, np.full(n, z0)], np.c_[ring, np.full(n, z1)],
                   [[*ring.mean(0), z0], [*ring.mean(0), z1]]])
    tri = []
    for i in range(n):
        j = (i + 1) % n
        tri += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return v, np.array(tri, dtype=np.int64)


def parse_obstacles(value, key: str = "obstacles", path: str = "<scene>") -> tuple[Obstacle, ...]:
    """The scene key as ``Obstacle`` records; ``BadInput(path, ...)`` naming the entry that is wrong."""
    if not isinstance(value, list | tuple):
        raise BadInput(path, f"{key}: expected a list of {{kind, position, yaw}}, got {value!r}")
    out = []
    for i, item in enumerate(value):
        if isinstance(item, Obstacle):
            out.append(item)
            continue
        if not isinstance(item, dict):
            raise BadInput(path, f"{key}[{i}]: expected a mapping {{kind, position, yaw}}, got {item!r}")
        unknown = sorted(set(item) - {"kind", "position", "yaw"})
        if unknown:
            raise BadInput(path, f"{key}[{i}]: unknown keys {unknown}; known keys: kind, position, yaw")
        pos = item.get("position")
        if not isinstance(pos, list | tuple) or len(pos) != 3 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in pos):
            raise BadInput(path, f"{key}[{i}].position: {pos!r} is not allowed; expected 3 numbers [x, y, z] m")
        yaw = item.get("yaw", 0.0)
        if isinstance(yaw, bool) or not isinstance(yaw, int | float):
            raise BadInput(path, f"{key}[{i}].yaw: {yaw!r} is not allowed; expected a number [rad]")
        kind = item.get("kind")
        if kind not in KINDS:
            raise BadInput(path, f"{key}[{i}].kind: {kind!r} is not allowed; expected one of {', '.join(KINDS)}")
        out.append(Obstacle(kind, tuple(pos), float(yaw)))
    return tuple(out)


def random_obstacles(rng: np.random.Generator, n: int, x_range: tuple[float, float] = (5.0, 14.5),
                     half_width: float = 4.5, viewpoint: tuple[float, float] = (3.0, 0.0),
                     kinds: tuple[str, ...] = tuple(KINDS)) -> tuple[Obstacle, ...]:
    """``n`` seeded obstacles on the floor, for training and test scenes (``world`` = ``base_link``).

    Each stands clear of the walls by 1 m (beyond its own half size), 2.5 m from the others,
    and at least 8 deg of bearing apart seen from ``viewpoint`` (the sensor head), so that
    none hides another completely.
    """
    out: list[Obstacle] = []
    for _ in range(200 * max(n, 1)):
        if len(out) == n:
            break
        kind = str(rng.choice(kinds))
        shape = KINDS[kind][0]
        reach = float(np.hypot(shape[1], shape[2]) / 2) if shape[0] == "box" else shape[1]
        y_max = half_width - 1.0 - reach
        ob = Obstacle(kind, (float(rng.uniform(*x_range)), float(rng.uniform(-y_max, y_max)), 0.0),
                      float(rng.uniform(-np.pi, np.pi)))
        b = math.atan2(ob.position[1] - viewpoint[1], ob.position[0] - viewpoint[0])
        if all(math.dist(ob.position[:2], o.position[:2]) >= 2.5 and abs(b - math.atan2(
                o.position[1] - viewpoint[1], o.position[0] - viewpoint[0])) >= math.radians(8) for o in out):
            out.append(ob)
    return tuple(out)
