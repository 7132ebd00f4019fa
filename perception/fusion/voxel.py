"""Voxel averaging of points and their normals (the output spacing of spray areas)."""

from __future__ import annotations

import numpy as np

__all__ = ["voxel_merge"]


def voxel_merge(points: np.ndarray, normals: np.ndarray | None, size: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean point (and renormalised mean normal) per cubic voxel of edge ``size`` [m]."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(P) == 0:
        return P, None if normals is None else np.zeros((0, 3))
    keys = np.floor(P / size).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    out = np.zeros((len(counts), 3))
    np.add.at(out, inv, P)
    out /= counts[:, None]
    if normals is None:
        return out, None
    N = np.zeros((len(counts), 3))
    np.add.at(N, inv, np.asarray(normals, dtype=float).reshape(-1, 3))
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    mean_len = norm / counts[:, None]  # below 1 where the voxel's normals disagree
    return out, N / np.where(norm > 1e-12, norm, 1.0) * (mean_len > 0.5)
