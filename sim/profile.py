"""Tunnel design lines: the cross-section a lining is sprayed to (ARCHITECTURE.md).

A profile lies in the (y, z) plane of ``world``: y to the left, z up, the floor at z = 0.
"""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["Profile", "arch_profile", "design_profile"]


def arch_profile(width: float, wall_height: float,
                 spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample the ``arch`` design line from the right wall's foot over the crown to the left.

    Vertical walls at y = -/+ width/2 from z = 0 to z = wall_height, then a semicircular
    crown of radius width/2 centred at (0, wall_height).

    Args:
        width: [m] > 0; wall_height: [m] >= 0; spacing: arc length between samples [m] > 0.

    Returns:
        (yz, normals, s): points shape (N, 2), unit normals pointing into the tunnel
        (out of the rock, toward a nozzle) shape (N, 2), and arc length from the start [m].

    """
    if not width > 0 or not wall_height >= 0 or not spacing > 0:
        raise BadInput("profile", f"need width > 0, wall_height >= 0, spacing > 0; got "
                       f"{width}, {wall_height}, {spacing}")
    r = width / 2
    wall = wall_height
    crown = np.pi * r
    total = 2 * wall + crown
    n = max(int(np.ceil(total / spacing)), 1) + 1
    s = np.linspace(0.0, total, n)
    yz = np.empty((n, 2))
    nrm = np.empty((n, 2))
    right = s <= wall
    left = s >= wall + crown
    mid = ~right & ~left
    yz[right] = np.c_[np.full(right.sum(), -r), s[right]]
    nrm[right] = (1.0, 0.0)
    yz[left] = np.c_[np.full(left.sum(), r), total - s[left]]
    nrm[left] = (-1.0, 0.0)
    phi = (s[mid] - wall) / r  # 0 at the right springline, pi at the left
    yz[mid] = np.c_[-r * np.cos(phi), wall + r * np.sin(phi)]
    nrm[mid] = np.c_[np.cos(phi), -np.sin(phi)]
    return yz, nrm, s


class Profile:
    """A design line made of straight segments and circular arcs, in the (y, z) plane.

    Runs from the right wall's foot (y < 0, z = 0) over the crown to the left foot. Every
    profile shipped here is convex, so pushing a point of it outward along its normal by d
    gives a point at signed distance d (``offset``). Lengths in m, angles in rad.

    Args:
        kind: ``arch`` | ``circle`` | ``horseshoe``; width: span [m]; wall_height: springline
            (``circle``: centre) height above the floor [m].

    """

    def __init__(self, kind: str, width: float, wall_height: float) -> None:
        if not width > 0 or not wall_height >= 0:
            raise BadInput("profile", f"need width > 0 and wall_height >= 0, got {width}, {wall_height}")
        r, h = width / 2, wall_height
        self.kind, self.width, self.wall_height = kind, float(width), float(wall_height)
        # pieces: ("line", p0, p1) or ("arc", centre, radius, a0, a1) with points
        # centre + radius * (cos a, sin a) in (y, z); arcs run counter-clockwise (a0 < a1).
        # pieces in walking order (right foot -> crown -> left foot): ("line", p0, p1) or
        # ("arc", centre, radius, a0, a1), points centre + radius * (cos a, sin a) in (y, z)
        # for a from a0 to a1. Every centre lies on the tunnel side (convex profiles).
        if kind == "arch":
            pieces = [("line", (-r, 0.0), (-r, h)), ("arc", (0.0, h), r, np.pi, 0.0),
                      ("line", (r, h), (r, 0.0))]
        elif kind == "circle":
            if not h < r:
                raise BadInput("profile", f"circle: centre height {h} must be below the radius {r}")
            a = np.arcsin(h / r)  # the floor chord z = 0 meets the circle at angles pi + a, -a
            pieces = [("arc", (0.0, h), r, np.pi + a, -a)]
        elif kind == "horseshoe":
            if not h <= 2 * r:
                raise BadInput("profile", f"horseshoe: wall_height {h} must be <= width {2 * r}")
            b = np.arcsin(h / (2 * r))  # side arcs of radius 2r reach the floor at angle b
            pieces = [("arc", (r, h), 2 * r, np.pi + b, np.pi), ("arc", (0.0, h), r, np.pi, 0.0),
                      ("arc", (-r, h), 2 * r, 0.0, -b)]
        else:
            raise BadInput("profile", f"unknown profile {kind!r}; expected arch, circle or horseshoe")
        self._pieces = pieces
        self._lengths = np.array([self._piece_length(p) for p in pieces])
        self._starts = np.r_[0.0, np.cumsum(self._lengths)]
        self.length = float(self._starts[-1])  # arc length of the whole line [m]

    @staticmethod
    def _piece_length(p: tuple) -> float:
        if p[0] == "line":
            return float(np.hypot(p[2][0] - p[1][0], p[2][1] - p[1][1]))
        return float(p[2] * abs(p[4] - p[3]))

    def _locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(np.asarray(s, float), 0.0, self.length)
        k = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self._pieces) - 1)
        return k, s - self._starts[k]

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (N, 2) [m] and inward unit normals (N, 2) at arc lengths ``s`` [m]."""
        s = np.atleast_1d(np.asarray(s, float))
        k, u = self._locate(s)
        yz = np.empty((len(s), 2))
        nrm = np.empty((len(s), 2))
        for i, p in enumerate(self._pieces):
            m = k == i
            if not m.any():
                continue
            if p[0] == "line":
                p0, p1 = np.array(p[1]), np.array(p[2])
                d = (p1 - p0) / self._lengths[i]
                yz[m] = p0 + u[m, None] * d
                nrm[m] = (d[1], -d[0])  # right of the walking direction = inward
            else:
                c, rad, a0, a1 = np.array(p[1]), p[2], p[3], p[4]
                sgn = np.sign(a1 - a0)
                a = a0 + sgn * u[m] / rad
                radial = np.c_[np.cos(a), np.sin(a)]
                yz[m] = c + rad * radial
                nrm[m] = -radial  # toward the centre
        return yz, nrm

    def sample(self, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evenly spaced samples, ends included: (yz (N, 2), inward normals (N, 2), s (N,)) [m]."""
        if not spacing > 0:
            raise BadInput("spacing", f"must be > 0 m, got {spacing}")
        n = max(int(np.ceil(self.length / spacing)), 1) + 1
        s = np.linspace(0.0, self.length, n)
        yz, nrm = self.evaluate(s)
        return yz, nrm, s

    def offset(self, yz: np.ndarray) -> np.ndarray:
        """Signed distance of points (N, 2) from the design line [m].

        > 0 outside (in the rock), < 0 inside the tunnel; measured to the nearest point of
        the line.
        """
        return self.nearest(yz)[0]

    def arclength(self, yz: np.ndarray) -> np.ndarray:
        """Arc length s [m] of the design line's point nearest to each point (N, 2)."""
        return self.nearest(yz)[1]

    def nearest(self, yz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(signed offset (N,) [m] as ``offset``, arc length (N,) [m] of the nearest point)."""
        q = np.atleast_2d(np.asarray(yz, float))
        best = np.full(len(q), np.inf)
        signed = np.zeros(len(q))
        s_best = np.zeros(len(q))
        for i, p in enumerate(self._pieces):
            if p[0] == "line":
                p0, p1 = np.array(p[1]), np.array(p[2])
                d = (p1 - p0) / self._lengths[i]
                u = np.clip((q - p0) @ d, 0.0, self._lengths[i])
                foot = p0 + u[:, None] * d
                inward = np.array([d[1], -d[0]])
            else:
                c, rad, a0, a1 = np.array(p[1]), p[2], p[3], p[4]
                lo, hi = min(a0, a1), max(a0, a1)
                ang = np.arctan2(q[:, 1] - c[1], q[:, 0] - c[0])
                mid = 0.5 * (lo + hi)
                ang = mid + (ang - mid + np.pi) % (2 * np.pi) - np.pi
                ang = np.clip(ang, lo, hi)
                radial = np.c_[np.cos(ang), np.sin(ang)]
                foot = c + rad * radial
                inward = -radial
                u = rad * np.abs(ang - a0)
            v = q - foot
            dist = np.linalg.norm(v, axis=1)
            sign = np.where(np.sum(v * inward, axis=-1) > 0, -1.0, 1.0)
            better = dist < best
            best = np.where(better, dist, best)
            signed = np.where(better, sign * dist, signed)
            s_best = np.where(better, self._starts[i] + u, s_best)
        return signed, s_best


def design_profile(kind: str, width: float, wall_height: float) -> Profile:
    """The design line of a tunnel: ``Profile(kind, width, wall_height)``."""
    return Profile(kind, width, wall_height)
