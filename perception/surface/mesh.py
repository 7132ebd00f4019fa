"""Triangle mesh of a registered tunnel cloud, with Open3D's ball-pivoting algorithm.

Why ball pivoting: seed 000 uses PCL's greedy projection triangulation, which connects the
measured points themselves. Ball pivoting is Open3D's method of the same kind: it
interpolates (every vertex is a measured point, nothing is smoothed or invented), it handles
an open surface such as a tunnel shell, and holes stay holes where the LiDAR saw nothing.
Poisson reconstruction, the other Open3D choice, fits a smooth implicit surface: it closes the
tunnel's open ends and occlusion shadows with invented surface and shifts sharp edges (steel
arches) by centimetres, which would bias thickness and overbreak figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput, SprayplanError
from perception.cloud import PointCloud
from perception.registration.normals import estimate_normals, orient_normals_towards

__all__ = ["TriangleMesh", "reconstruct_mesh"]


@dataclass(frozen=True)
class TriangleMesh:
    """Vertices (V, 3) [m] with unit normals (V, 3) and triangles (T, 3) vertex indices."""

    vertices: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray

    def validate(self) -> None:
        """Indices within range; shapes consistent."""
        tri = self.triangles
        if self.vertices.shape != self.normals.shape or tri.ndim != 2 or tri.shape[1] != 3:
            raise BadInput("mesh", "expected vertices and normals (V, 3) and triangles (T, 3)")
        if len(self.triangles) and (self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)):
            raise BadInput("mesh", "triangle index out of range")

    def area(self) -> float:
        """Total triangle area [m2]."""
        v = self.vertices[self.triangles]
        return float(0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum())


def reconstruct_mesh(cloud: PointCloud, inside: np.ndarray | None = None,
                     radii_factors: tuple[float, ...] = (1.5, 3.0, 6.0), normal_k: int = 12) -> TriangleMesh:
    """Ball-pivoting mesh of ``cloud``; ball radii are multiples of the mean point spacing.

    Args:
        cloud: surface points [m] (downsample first: ball pivoting is O(N log N) but slow in Python
            terms beyond ~10^6 points).
        inside: a point inside the tunnel (or (N, 3) per point) the normals face; default the
            centroid.
        radii_factors: ball radii as multiples of the mean nearest-neighbour distance.

    Raises:
        BadInput: fewer than 10 points.
        SprayplanError: Open3D failed.

    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    pts = cloud.points
    if len(pts) < 10:
        raise BadInput("cloud", f"need at least 10 points to mesh, got {len(pts)}")
    tree = cKDTree(pts)
    spacing = float(tree.query(pts, k=2, workers=-1)[0][:, 1].mean())
    nrm = estimate_normals(pts, normal_k)
    nrm = orient_normals_towards(pts, nrm, pts.mean(axis=0) if inside is None else inside)
    try:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(pts)))
        pc.normals = o3d.utility.Vector3dVector(nrm)
        radii = o3d.utility.DoubleVector([f * spacing for f in radii_factors])
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pc, radii)
    except RuntimeError as e:
        raise SprayplanError(f"Open3D ball pivoting failed ({e}); try a coarser voxel grid first") from e
    tri = np.asarray(mesh.triangles, dtype=np.int64)
    out = TriangleMesh(np.asarray(mesh.vertices).copy(), nrm, tri)
    out.validate()
    return out
