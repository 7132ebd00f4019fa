"""Surface normals by principal component analysis of each point's neighbourhood."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput

__all__ = ["estimate_normals", "orient_normals_towards"]


def estimate_normals(points: np.ndarray, k: int = 12, tree: cKDTree | None = None) -> np.ndarray:
    """Unit normals (N, 3): the least-variance axis of the k nearest points (the point included).

    The sign is arbitrary; see ``orient_normals_towards``.

    Raises:
        BadInput: fewer than 3 points, or k < 3.

    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 3 or k < 3:
        raise BadInput("points", f"need at least 3 points and k >= 3, got {len(pts)} points, k={k}")
    k = min(k, len(pts))
    tree = tree or cKDTree(pts)
    _, idx = tree.query(pts, k=k, workers=-1)
    nb = pts[idx]  # (N, k, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vec = np.linalg.eigh(cov)
    return vec[:, :, 0]


def orient_normals_towards(points: np.ndarray, normals: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Flip normals so that each points toward its target (one point or (N, 3) points)."""
    flip = np.einsum("ij,ij->i", np.asarray(targets) - points, normals) < 0
    out = np.array(normals, copy=True)
    out[flip] *= -1
    return out
