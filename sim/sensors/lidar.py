"""A spinning multi-ring LiDAR (VLP-16 by default) simulated by ray casting."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from sim.materials import REFLECTIVITY

__all__ = ["LidarModel", "LidarScan"]


@dataclass(frozen=True)
class LidarScan:
    """One LiDAR frame.

    points: (N, 3) float32 in the ``lidar`` frame [m]; intensity: (N,) float32 in 0..255;
    ring: (N,) uint16 (0 = lowest beam). Ground truth (synthetic only): material (N,) uint8,
    instance (N,) int16 arch index or -1; T_world_lidar: 4x4 pose of the sensor [m].
    """

    points: np.ndarray
    intensity: np.ndarray
    ring: np.ndarray
    material: np.ndarray
    instance: np.ndarray
    T_world_lidar: np.ndarray

    def points_world(self) -> np.ndarray:
        """(N, 3) points in ``world`` [m]."""
        T = self.T_world_lidar
        return self.points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]

    def validate(self) -> None:
        """Consistent shapes and a 4x4 pose; ``BadInput`` otherwise."""
        n = len(self.points)
        shapes = {"points": self.points.shape, "intensity": self.intensity.shape,
                  "ring": self.ring.shape, "material": self.material.shape,
                  "instance": self.instance.shape, "T_world_lidar": np.shape(self.T_world_lidar)}
        want = {"points": (n, 3), "intensity": (n,), "ring": (n,), "material": (n,),
                "instance": (n,), "T_world_lidar": (4, 4)}
        for k, v in shapes.items():
            if v != want[k]:
                raise BadInput("LidarScan", f"{k} has shape {v}, expected {want[k]}")


class LidarModel:
    """Beam pattern and noise of a ``LidarConfig``.

    Rings are evenly spaced in elevation from ``fov_down_deg`` to ``fov_up_deg``; azimuths
    start at 0 (lidar x) and step by ``azimuth_step_deg`` counter-clockwise about z. Rays
    are ordered by azimuth, then ring (the firing order of a Velodyne).
    """

    def __init__(self, cfg) -> None:
        self.cfg = cfg
        if cfg.rings == 1:
            elev = np.array([np.radians(0.5 * (cfg.fov_up_deg + cfg.fov_down_deg))])
        else:
            elev = np.radians(np.linspace(cfg.fov_down_deg, cfg.fov_up_deg, cfg.rings))
        n_az = int(round(360.0 / cfg.azimuth_step_deg))
        az = np.arange(n_az) * (2 * np.pi / n_az)
        self.elevations = elev  # (rings,) [rad]
        self.azimuths = az  # (n_az,) [rad]
        A, E = np.meshgrid(az, elev, indexing="ij")  # (n_az, rings)
        self.directions = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)],
                                   axis=-1).reshape(-1, 3)  # unit, lidar frame
        self.ring_of_ray = np.tile(np.arange(len(elev), dtype=np.uint16), n_az)

    @property
    def n_rays(self) -> int:
        """Rays per frame."""
        return len(self.directions)

    def scan(self, raycaster, T_world_lidar: np.ndarray, rng: np.random.Generator,
             boards=()) -> LidarScan:
        """Cast one frame from pose ``T_world_lidar``; noise and dropout from ``rng``."""
        cfg = self.cfg
        T = np.asarray(T_world_lidar, float)
        R = T[:3, :3]
        d_world = np.ascontiguousarray((R @ self.directions.T).T)
        hits = raycaster.cast(T[:3, 3], d_world, boards)
        t = hits.t
        keep = np.isfinite(t) & (t >= cfg.min_range) & (t <= cfg.max_range)
        if cfg.dropout > 0:
            keep &= rng.random(len(t)) >= cfg.dropout
        idx = np.flatnonzero(keep)
        noise = np.clip(rng.standard_normal(len(idx)), -3.0, 3.0) * cfg.range_noise
        r = t[idx] + noise
        pts = self.directions[idx] * r[:, None]
        cos_inc = np.abs(np.sum(hits.normal[idx] * d_world[idx], axis=1))
        refl = REFLECTIVITY[hits.material[idx]]
        if len(boards):
            on_board = hits.board[idx] >= 0
            if on_board.any():
                white = np.zeros(len(idx), bool)
                for k, b in enumerate(boards):
                    m = hits.board[idx] == k
                    white[m] = b.is_white(hits.board_uv[idx][m])
                refl = np.where(on_board, np.where(white, 0.8, 0.05), refl)
        inten = 255.0 * refl * cos_inc + cfg.intensity_noise * rng.standard_normal(len(idx))
        return LidarScan(points=pts.astype(np.float32),
                         intensity=np.clip(inten, 0, 255).astype(np.float32),
                         ring=self.ring_of_ray[idx], material=hits.material[idx],
                         instance=hits.instance[idx], T_world_lidar=T)
