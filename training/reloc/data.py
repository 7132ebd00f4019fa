"""Training scans: from the simulated long tunnel (ray cast) or cut from any map (``cut_scan``).

A source gives ``(points, intensity)`` in the sensor frame for a pose and a seed, and samples
seeded training poses. Every step draws fresh poses and noise (seed = (run seed, step)), so the
training set is as large as the steps and never repeats; the held-out drive uses other seeds.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MapSource", "SimSource", "batch"]


class SimSource:
    """Scans of ``sim.long_tunnel.LongTunnel`` (the shipped model's data)."""

    def __init__(self, tunnel=None) -> None:
        from sim.long_tunnel import LongTunnel

        self.tunnel = tunnel or LongTunnel()
        L = self.tunnel.config.length
        self.lo = np.array([4.0, -1.2, 1.9, np.radians(-12.0)])
        self.hi = np.array([L - 4.0, 1.2, 2.1, np.radians(12.0)])

    def poses(self, n: int, seed) -> np.ndarray:
        """(n, 4) poses uniform in the pose box."""
        from sim.long_tunnel import drive_poses

        return drive_poses(self.tunnel.config, n, seed)

    def scan(self, pose, seed) -> tuple[np.ndarray, np.ndarray]:
        """Points and intensity of one ray-cast frame."""
        sc = self.tunnel.scan_at(pose, seed)
        return sc.points, sc.intensity


class MapSource:
    """Scans cut from a ``RelocMap`` at poses around its free-space candidates."""

    def __init__(self, reloc_map, yaw_deg: float = 180.0) -> None:
        self.map = reloc_map
        self.yaw = np.radians(yaw_deg)
        c = reloc_map.candidates
        self.lo = np.r_[c[:, :3].min(0) - 0.5, -self.yaw]
        self.hi = np.r_[c[:, :3].max(0) + 0.5, self.yaw]

    def poses(self, n: int, seed) -> np.ndarray:
        """(n, 4) poses: a random candidate, +-0.5 m, random yaw."""
        rng = np.random.default_rng(seed)
        c = self.map.candidates[rng.integers(0, len(self.map.candidates), n), :3]
        xy = c[:, :2] + rng.uniform(-0.5, 0.5, (n, 2))
        return np.c_[xy, c[:, 2] + rng.uniform(-0.1, 0.1, n), rng.uniform(-self.yaw, self.yaw, n)]

    def scan(self, pose, seed) -> tuple[np.ndarray, np.ndarray]:
        """Points and intensity cut from the map."""
        from perception.reloc.virtual_scan import cut_scan

        return cut_scan(self.map.points, pose, np.random.default_rng(seed), tree=self.map.tree,
                        intensity=self.map.intensity)


def batch(source, poses: np.ndarray, seed: int) -> np.ndarray:
    """(B, 9, 448, 448) float32 inputs for ``poses`` (B, 4)."""
    from perception.reloc.projection import project_slices

    return np.stack([project_slices(*source.scan(p, (seed, k))) for k, p in enumerate(poses)])
