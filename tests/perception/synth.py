"""Synthetic tunnel surfaces for the perception tests (analytic; seeded).

The rock lies outside the ``arch`` design line (sim.profile.arch_profile) by a smooth field in
[0, overbreak]; steel arch ribs stand ``depth`` inward of the design line. World frame of
ARCHITECTURE.md: x along the axis, y left, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.cloud import PointCloud
from sim.profile import arch_profile


@dataclass(frozen=True)
class Tunnel:
    width: float = 9.0
    wall_height: float = 3.5
    length: float = 16.0
    overbreak: float = 0.10
    arches: tuple[float, ...] = (9.0, 10.0, 11.0, 12.0)
    flange: float = 0.15
    depth: float = 0.15
    seed: int = 0

    def field(self, x, s):
        """Smooth overbreak [m] in [0, overbreak] at axis position x and arc length s."""
        rng = np.random.default_rng(self.seed)
        ph = rng.uniform(0, 2 * np.pi, 4)
        f = (np.sin(0.9 * x + ph[0]) * np.cos(0.7 * s + ph[1]) + 0.5 * np.sin(0.35 * x + 1.3 * s + ph[2])
             + 0.3 * np.cos(2.1 * x - 0.5 * s + ph[3]))
        return self.overbreak * (f + 1.8) / 3.6

    def _profile(self, s):
        yz, nrm, ss = arch_profile(self.width, self.wall_height, 0.01)
        return (np.interp(s, ss, yz[:, 0]), np.interp(s, ss, yz[:, 1]),
                np.interp(s, ss, nrm[:, 0]), np.interp(s, ss, nrm[:, 1]), ss[-1])

    def rock(self, n, rng, x_range=None, thickness=None):
        """n points on the rock surface (optionally offset inward by a thickness field)."""
        total = 2 * self.wall_height + np.pi * self.width / 2
        x0, x1 = x_range or (0.0, self.length)
        x = rng.uniform(x0, x1, n)
        s = rng.uniform(0, total, n)
        y, z, ny, nz, _ = self._profile(s)
        ob = self.field(x, s)
        off = -ob + (0 if thickness is None else thickness(x, s))
        pts = np.c_[x, y + ny * off, z + nz * off]
        return pts, np.c_[np.zeros(n), ny, nz], x, s

    def ribs(self, n_per, rng):
        """Points on the inner and side faces of the steel arches."""
        total = 2 * self.wall_height + np.pi * self.width / 2
        out = []
        for xa in self.arches:
            s = rng.uniform(0, total, n_per)
            y, z, ny, nz, _ = self._profile(s)
            x = xa + rng.uniform(-self.flange / 2, self.flange / 2, n_per)
            out.append(np.c_[x, y + ny * self.depth, z + nz * self.depth])
            for side in (-1, 1):  # side faces, from the rock to the flange
                m = n_per // 3
                t = rng.uniform(-0.05, self.depth, m)
                out.append(np.c_[np.full(m, xa + side * self.flange / 2), y[:m] + ny[:m] * t,
                                 z[:m] + nz[:m] * t])
        return np.vstack(out) if out else np.zeros((0, 3))

    def floor(self, n, rng):
        x = rng.uniform(0, self.length, n)
        y = rng.uniform(-self.width / 2, self.width / 2, n)
        return np.c_[x, y, np.zeros(n)]


def pose(x, y, z, roll=0.0, pitch=0.0, yaw=0.0):
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()
    T[:3, 3] = (x, y, z)
    return T


def perturb(T, rng, trans=0.10, rot_deg=2.0):
    """T composed with a random motion of exactly ``trans`` [m] and ``rot_deg`` [deg]."""
    from scipy.spatial.transform import Rotation

    d = rng.normal(size=3)
    a = rng.normal(size=3)
    dT = np.eye(4)
    dT[:3, :3] = Rotation.from_rotvec(np.radians(rot_deg) * a / np.linalg.norm(a)).as_matrix()
    dT[:3, 3] = trans * d / np.linalg.norm(d)
    return T @ dT


def pose_error(T_est, T_true):
    from scipy.spatial.transform import Rotation

    D = np.linalg.inv(T_true) @ T_est
    return float(np.linalg.norm(D[:3, 3])), float(np.linalg.norm(Rotation.from_matrix(D[:3, :3]).as_rotvec()))


def scan(world_pts, T_world_lidar, rng, max_range=12.0, noise=0.005):
    """The world points a sensor at T_world_lidar sees within max_range, in its frame, noisy."""
    p = (world_pts - T_world_lidar[:3, 3]) @ T_world_lidar[:3, :3]
    p = p[np.linalg.norm(p, axis=1) < max_range]
    return PointCloud(p + rng.normal(scale=noise, size=p.shape))
