"""Surface normals by principal component analysis of each point's neighbourhood."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["estimate_normals", "orient_normals_towards"]


def estimate_normals(points: np.ndarray, k: int = 12) -> np.ndarray:
    """Unit normals (N, 3): the least-variance axis of the k nearest points (the point included).

    Open3D's ``estimate_normals`` (k-nearest neighbours, PCA) does the work: it is 2-3x faster
    than a KD-tree query plus batched ``eigh`` in numpy, and this runs once per frame.
    The sign is arbitrary; see ``orient_normals_towards``.

    Raises:
        BadInput: fewer than 3 points, or k < 3.

    """
    import open3d as o3d

    pts = np.array(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1:] != (3,) or len(pts) < 3 or k < 3:
        raise BadInput("points", f"need (N >= 3, 3) points and k >= 3, got {pts.shape}, k={k}")
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(min(k, len(pts))), fast_normal_computation=False)
    return np.asarray(pc.normals).copy()


def orient_normals_towards(points: np.ndarray, normals: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Flip normals so that each points toward its target (one point or (N, 3) points)."""
    flip = np.einsum("ij,ij->i", np.asarray(targets) - points, normals) < 0
    out = np.array(normals, copy=True)
    out[flip] *= -1
    return out
