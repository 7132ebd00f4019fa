"""Ray casting against the tunnel mesh (Open3D RaycastingScene) and analytic extras (boards)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import SprayplanError

__all__ = ["Hits", "Raycaster"]


@dataclass(frozen=True)
class Hits:
    """What each ray hit first.

    t: (N,) float32 distance along the unit ray [m], inf where nothing was hit; triangle: (N,) index
    into the tunnel's triangles (-1: none or a board); normal: (N, 3) float32 unit normal in ``world``
    facing the ray origin; material: (N,) uint8 (NONE = 255 where nothing); instance: (N,)
    int16 arch index or -1; board: (N,) index of the board hit, -1 otherwise; board_uv:
    (N, 2) hit position in that board's frame [m].
    """

    t: np.ndarray
    triangle: np.ndarray
    normal: np.ndarray
    material: np.ndarray
    instance: np.ndarray
    board: np.ndarray
    board_uv: np.ndarray


class Raycaster:
    """First hits of rays against a ``Tunnel`` (built once, cast many times)."""

    def __init__(self, tunnel) -> None:
        import open3d as o3d

        self.tunnel = tunnel
        try:
            self._scene = o3d.t.geometry.RaycastingScene()
            self._scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(tunnel.vertices, np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(tunnel.triangles, np.uint32)))
        except Exception as e:  # Open3D raises RuntimeError on bad meshes
            raise SprayplanError(f"Open3D could not build the raycasting scene: {e}; check the "
                                 "tunnel mesh (vertices finite, triangle indices in range)") from e
        self._materials = np.r_[tunnel.materials, np.uint8(255)]
        self._instances = np.r_[tunnel.instances, np.int16(-1)]

    def cast_raw(self, rays: np.ndarray) -> dict:
        """Open3D's ``cast_rays`` on (N, 6) float32 rays [ox oy oz dx dy dz]: numpy arrays."""
        import open3d as o3d

        out = self._scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays, np.float32)))
        return {"t_hit": out["t_hit"].numpy(), "primitive_ids": out["primitive_ids"].numpy(),
                "primitive_normals": out["primitive_normals"].numpy()}

    def cast(self, origins: np.ndarray, directions: np.ndarray, boards=()) -> Hits:
        """First hits of rays from ``origins`` (N, 3) or (3,) along unit ``directions`` (N, 3)."""
        d = np.asarray(directions, np.float32)
        rays = np.empty((len(d), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = d
        raw = self.cast_raw(rays)
        o = rays[:, :3]
        t = raw["t_hit"]
        tri = raw["primitive_ids"].astype(np.int64)
        tri[~np.isfinite(t)] = -1
        normal = raw["primitive_normals"]
        board = np.full(len(t), -1, np.int32)
        uv = np.zeros((len(t), 2))
        for k, b in enumerate(boards):
            tb, buv = b.intersect(o, d)
            nearer = tb < t
            if nearer.any():
                t = np.where(nearer, tb, t)
                tri = np.where(nearer, -1, tri)
                board[nearer] = k
                uv[nearer] = buv[nearer]
                normal[nearer] = b.normal_world
        nt, dt = normal.T, d.T
        flip = (nt[0] * dt[0] + nt[1] * dt[1] + nt[2] * dt[2]) > 0
        normal[flip] *= -1
        mat = self._materials[tri]
        inst = self._instances[tri]
        if len(boards):
            mat = np.where(board >= 0, np.uint8(9), mat)
        return Hits(t, tri, normal, mat, inst, board, uv)
