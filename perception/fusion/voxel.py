"""Voxel averaging of points and their normals (the output spacing of spray areas)."""

from __future__ import annotations

import numpy as np

__all__ = ["plane_normals", "voxel_merge"]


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


def plane_normals(points: np.ndarray, normals: np.ndarray, radius: float, voxel: float = 0.1) -> np.ndarray:
    """Unit normals (N, 3) of the plane fitted (PCA) to all ``points`` within ``radius`` [m] of each.

    Each point takes the plane of the points within ``radius`` of its ``voxel`` [m] cell's
    centroid (exact moments per cell: the fit is that of the points, the cell only rounds the
    ball's edge), flipped to the side of its own normal in ``normals``. The bays' normals
    come from each capture's rings, a few tens of centimetres apart, over 0.3 m: on rough rock
    they read 5.8 deg (median) and 13 deg (p90) off the rock's own over a 0.3 m footprint
    (large_overbreak), planes over every capture's points within 0.45 m 2.4 and 5.2 deg.
    10 cm cells: 0.3 s for 61k points (the circular demo's), within 0.4 deg (median) and 1.3
    deg (p99) of 4 cm cells; 8 cm cells took twice as long.
    """
    from scipy.sparse import csr_matrix
    from scipy.spatial import cKDTree

    from perception.fusion.scan3d import least_eigvec

    P = np.asarray(points, dtype=float).reshape(-1, 3)
    N = np.asarray(normals, dtype=float).reshape(-1, 3)
    if len(P) < 3:
        return N.copy()
    X = P - P.mean(axis=0)  # moments about the middle: no cancellation at 10 m from the origin
    keys = np.floor(X / voxel).astype(np.int64)
    _, inv, cnt = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    S = np.stack([np.bincount(inv, weights=X[:, j]) for j in range(3)], axis=1)
    M = np.stack([np.bincount(inv, weights=X[:, a] * X[:, b]) for a in range(3) for b in range(3)], axis=1)
    C = S / cnt[:, None]
    n = len(C)
    pairs = cKDTree(C).query_pairs(radius, output_type="ndarray")
    i = np.r_[pairs[:, 0], pairs[:, 1], np.arange(n)]
    j = np.r_[pairs[:, 1], pairs[:, 0], np.arange(n)]
    A = csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    w = A @ cnt.astype(float)
    mu = (A @ S) / w[:, None]
    cov = (A @ M).reshape(-1, 3, 3) / w[:, None, None] - mu[:, :, None] * mu[:, None, :]
    out = least_eigvec(cov)[inv]
    out[np.einsum("ij,ij->i", out, N) < 0] *= -1
    few = (w < 6)[inv]  # too few points around to fit a plane: the point keeps its normal
    out[few] = N[few]
    return out
