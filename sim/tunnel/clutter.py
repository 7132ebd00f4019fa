"""Things a real heading has besides rock and steel: a ventilation duct, a pipe, cables, lamps.

Each item is a simple solid inside the arches (clear of their inner flanges), along the
tunnel axis, so that tests can check hits against it analytically.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.materials import Material
from sim.profile import Profile

__all__ = ["ClutterItem", "clutter_items", "clutter_mesh"]


@dataclass(frozen=True)
class ClutterItem:
    """One clutter solid in ``world``.

    kind: ``duct`` | ``pipe`` | ``cable`` | ``lamp``; shape: ``cylinder`` (axis along x
    through ``centre`` = (y, z), ``radius``) or ``box`` (``centre`` = (x, y, z), ``half`` =
    half sizes); x_range: [x0, x1] of a cylinder [m]. All in m.
    """

    kind: str
    shape: str
    centre: tuple
    radius: float = 0.0
    half: tuple = (0.0, 0.0, 0.0)
    x_range: tuple = (0.0, 0.0)

    @property
    def material(self) -> int:
        """Material label of the item."""
        return int(Material[self.kind.upper()])

    def distance(self, points_world: np.ndarray) -> np.ndarray:
        """Distance of points (N, 3) from the item's surface [m] (0 on it)."""
        p = np.asarray(points_world, float)
        if self.shape == "cylinder":
            r = np.hypot(p[:, 1] - self.centre[0], p[:, 2] - self.centre[1])
            x0, x1 = self.x_range
            along = np.maximum(0.0, np.maximum(x0 - p[:, 0], p[:, 0] - x1))
            side = np.where(along > 0, np.hypot(np.maximum(r - self.radius, 0.0), along),
                            np.abs(r - self.radius))
            cap = np.where(r <= self.radius, np.minimum(np.abs(p[:, 0] - x0), np.abs(p[:, 0] - x1)),
                           np.inf)
            return np.minimum(side, cap)
        d = np.abs(p - np.asarray(self.centre)) - np.asarray(self.half)
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        inside = np.minimum(d.max(axis=1), 0.0)
        return outside + np.abs(inside)


def _inside(profile: Profile, s: float, inset: float) -> tuple[float, float]:
    yz, nrm = profile.evaluate(np.array([s]))
    y, z = yz[0] + nrm[0] * inset
    return float(y), float(z)


def clutter_items(cfg, profile: Profile, length: float, depth: float) -> list[ClutterItem]:
    """The enabled items of a ``ClutterConfig`` for this profile (positions in docs/sim.md)."""
    items: list[ClutterItem] = []
    L = profile.length
    x0, x1 = 0.0, length - 0.5
    if cfg.duct:  # 0.8 m fabric duct hanging under the left crown
        r = 0.4
        items.append(ClutterItem("duct", "cylinder", _inside(profile, 0.68 * L, depth + 0.25 + r),
                                 radius=r, x_range=(x0, x1)))
    if cfg.pipe:  # water pipe along the right wall, about 1.2 m up
        r = 0.08
        s = _height_s(profile, 1.2, right=True)
        items.append(ClutterItem("pipe", "cylinder", _inside(profile, s, depth + 0.1 + r),
                                 radius=r, x_range=(x0, x1)))
    if cfg.cables:  # three cables along the left wall
        for k in range(3):
            s = _height_s(profile, 2.0 + 0.12 * k, right=False)
            items.append(ClutterItem("cable", "cylinder", _inside(profile, s, depth + 0.05 + 0.015),
                                     radius=0.015, x_range=(x0, x1)))
    if cfg.lamps:  # a lamp on each wall every 6 m
        for xl in np.arange(3.0, length - 1.0, 6.0):
            for right in (True, False):
                y, z = _inside(profile, _height_s(profile, 2.6, right=right), depth + 0.12)
                items.append(ClutterItem("lamp", "box", (float(xl), y, z), half=(0.25, 0.06, 0.08)))
    return items


def _height_s(profile: Profile, z: float, right: bool) -> float:
    s = np.linspace(0, profile.length, 4001)
    yz, _ = profile.evaluate(s)
    half = s < profile.length / 2 if right else s >= profile.length / 2
    i = np.argmin(np.where(half, np.abs(yz[:, 1] - z), np.inf))
    return float(s[i])


def clutter_mesh(items: list[ClutterItem]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle mesh of the items: (vertices (V, 3), triangles (T, 3), material per triangle)."""
    vs, ts, ms, n = [], [], [], 0
    for it in items:
        if it.shape == "cylinder":
            k = 24 if it.radius > 0.1 else 12
            a = np.linspace(0, 2 * np.pi, k, endpoint=False)
            ring = np.c_[it.centre[0] + it.radius * np.cos(a), it.centre[1] + it.radius * np.sin(a)]
            v = np.concatenate([np.c_[np.full(k, x), ring] for x in it.x_range])
            i = np.arange(k)
            j = (i + 1) % k
            tri = np.concatenate([np.c_[i, j, i + k], np.c_[j, j + k, i + k]])
            # end caps (fans)
            c0 = np.array([[it.x_range[0], *it.centre], [it.x_range[1], *it.centre]])
            v = np.concatenate([v, c0])
            tri = np.concatenate([tri, np.c_[np.full(k, 2 * k), j, i],
                                  np.c_[np.full(k, 2 * k + 1), i + k, j + k]])
        else:
            c, h = np.asarray(it.centre), np.asarray(it.half)
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            v = c + corners * h
            tri = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        vs.append(v)
        ts.append(tri + n)
        ms.append(np.full(len(tri), it.material, np.uint8))
        n += len(v)
    if not vs:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.uint8)
    return np.concatenate(vs), np.concatenate(ts).astype(np.int32), np.concatenate(ms)
