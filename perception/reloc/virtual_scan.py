"""A LiDAR-like scan cut from a map at a pose: the real-data test's scans and map-only training data.

From the map points within ``max_range`` of the pose, in the sensor frame, keep those inside
the vertical field of view and, per (azimuth, ring) bin, only the nearest (a z-buffer, so walls
hide what lies behind them); add Gaussian range noise. Default bins: 16 rings over +-15 deg and
0.4 deg of azimuth (a VLP-16 at 20 Hz).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput

__all__ = ["cut_scan"]


def cut_scan(map_points: np.ndarray, pose, rng: np.random.Generator, tree: cKDTree | None = None,
             intensity: np.ndarray | None = None, max_range: float = 40.0, fov_deg: float = 15.0,
             rings: int = 16, azimuth_step_deg: float = 0.4,
             range_noise: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) float32 in the sensor frame and intensity (M,) seen from ``pose`` = [x, y, z, yaw]."""
    P = np.asarray(map_points)
    if P.ndim != 2 or P.shape[1] != 3:
        raise BadInput("map", f"expected points of shape (N, 3), got {P.shape}")
    tree = tree if tree is not None else cKDTree(P)
    x, y, z, yaw = (float(v) for v in pose)
    idx = np.asarray(tree.query_ball_point([x, y, z], max_range), dtype=np.int64)
    if len(idx) == 0:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.float32)
    d = P[idx] - [x, y, z]
    c, s = np.cos(yaw), np.sin(yaw)
    q = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1)
    r = np.linalg.norm(q, axis=1)
    elev = np.degrees(np.arcsin(np.clip(q[:, 2] / np.maximum(r, 1e-9), -1, 1)))
    half_ring = fov_deg / (rings - 1)
    keep = (np.abs(elev) <= fov_deg + half_ring) & (r > 0.3)
    q, r, elev, idx = q[keep], r[keep], elev[keep], idx[keep]
    ring = np.clip(np.round((elev + fov_deg) / (2 * fov_deg / (rings - 1))), 0, rings - 1).astype(np.int64)
    az = np.floor((np.degrees(np.arctan2(q[:, 1], q[:, 0])) % 360.0) / azimuth_step_deg).astype(np.int64)
    b = az * rings + ring
    order = np.lexsort((r, b))
    first = order[np.r_[True, b[order][1:] != b[order][:-1]]]
    q, r = q[first], r[first]
    noisy = r + np.clip(rng.standard_normal(len(r)), -3, 3) * range_noise
    pts = q * (noisy / r)[:, None]
    inten = np.zeros(len(first), np.float32) if intensity is None else np.asarray(intensity)[idx[first]]
    return pts.astype(np.float32), inten.astype(np.float32)
