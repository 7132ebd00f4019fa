"""Clearance of the nozzle and the boom's collision shapes from a surface cloud."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from scipy.spatial import cKDTree

from kinematics.robot import Robot

__all__ = ["Clearance"]


def _moving_links(robot: Robot) -> set[str]:
    """Links that move with some joint (descendants of the first movable joint's child)."""
    root = ET.fromstring(robot.xml)
    children: dict[str, list[str]] = {}
    first = None
    for j in root.findall("joint"):
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        children.setdefault(parent, []).append(child)
        if first is None and j.get("type") in ("revolute", "prismatic", "continuous"):
            first = child
    out, stack = set(), [first] if first else []
    while stack:
        link = stack.pop()
        out.add(link)
        stack.extend(children.get(link, []))
    return out


class Clearance:
    """Least distance [m] of the nozzle and the moving links' shapes from a surface.

    Every moving link's box or cylinder is sampled along its long axis every 0.1 m, and the
    distance less its cross-section radius is taken.

    Distances above ``cap`` [m] are reported as ``cap`` (far points are not searched to the end).
    """

    def __init__(self, robot: Robot, surface_points: np.ndarray, cap: float = 2.0) -> None:
        self.robot = robot
        self.tree = cKDTree(np.asarray(surface_points, float))
        moving = _moving_links(robot)
        shapes = [sh for sh in robot.collision_shapes() if sh[0] in moving]
        self.frames = [robot.tool] + [sh[0] for sh in shapes]
        self.local = [np.zeros((1, 3))]
        rad = [np.zeros(1)]
        self.names = [robot.tool]
        for link, T_ls, kind, size in shapes:
            if kind == "cylinder":
                r, length = size
                z = np.linspace(-length / 2, length / 2, max(int(length / 0.1), 2))
                loc = np.c_[np.zeros_like(z), np.zeros_like(z), z]
            else:
                r = float(np.sort(size)[1] / 2)
                ax = int(np.argmax(size))
                z = np.linspace(-size[ax] / 2, size[ax] / 2, max(int(size[ax] / 0.1), 2))
                loc = np.zeros((len(z), 3))
                loc[:, ax] = z
            self.local.append(loc @ T_ls[:3, :3].T + T_ls[:3, 3])
            rad.append(np.full(len(z), r))
            self.names.append(link)
        self.radius = np.concatenate(rad)
        self.owner = np.concatenate([np.full(len(lp), i) for i, lp in enumerate(self.local)])
        self.cap = float(cap) + float(self.radius.max())
        self._grid = _near_grid(np.asarray(surface_points, float).reshape(-1, 3), self.cap)

    def points(self, q: np.ndarray) -> np.ndarray:
        """Sample points of nozzle and shapes at joints ``q``, shape (M, 3), base frame."""
        Ts = self.robot.T_base_frames(q, self.frames)
        return np.concatenate([lp @ T[:3, :3].T + T[:3, 3] for lp, T in zip(self.local, Ts, strict=True)])

    def of(self, Q: np.ndarray, offset: np.ndarray | None = None) -> tuple[np.ndarray, list[str]]:
        """Least clearance per configuration, shape (K,), and the link that sets it.

        offset: where the robot's base stands in the surface's frame [m] (a rig moved along the
        tunnel; default: at its origin).
        """
        Q = np.atleast_2d(Q)
        W = np.concatenate([self.points(q) for q in Q])
        if offset is not None:
            W = W + np.asarray(offset, float)
        dist = np.full(len(W), np.inf)
        near = self._near(W)
        if near.any():
            dist[near] = self.tree.query(W[near], distance_upper_bound=self.cap)[0]
        clear = (np.minimum(dist, self.cap) - np.tile(self.radius, len(Q))).reshape(len(Q), -1)
        j = np.argmin(clear, axis=1)
        return clear[np.arange(len(Q)), j], [self.names[self.owner[k]] for k in j]

    def _near(self, W: np.ndarray) -> np.ndarray:
        """Which points (N, 3) may lie within ``cap`` of the surface (the others are not searched)."""
        if self._grid is None:
            return np.ones(len(W), bool)
        origin, size, near = self._grid
        c = np.floor((W - origin) / size).astype(np.int64)
        inside = np.all((c >= 0) & (c < near.shape), axis=1)
        out = np.zeros(len(W), bool)
        ci = c[inside]
        out[inside] = near[ci[:, 0], ci[:, 1], ci[:, 2]]
        return out


_GRID_MAX_CELLS = 4_000_000


def _near_grid(P: np.ndarray, cap: float) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(origin, cell size, cells within ``cap`` of a point of ``P``) of a voxel grid, or None.

    The boom spends nearly all its time metres from the rock: a point whose cell no surface
    point's cell lies within ``cap`` of is farther than ``cap`` and needs no tree search (the
    planner's clearance checks took 0.6 of its 2.5 s per bay on the Kd-tree). Conservative:
    cells are marked ``ceil(cap / size) + 1`` cells (Chebyshev) around every occupied one.
    """
    from scipy.ndimage import binary_dilation

    if len(P) == 0 or not np.isfinite(cap) or cap <= 0:
        return None
    size = max(cap / 2.0, 0.05)
    k = int(np.ceil(cap / size)) + 1
    origin = P.min(axis=0) - (k + 1) * size
    dims = np.floor((P.max(axis=0) - origin) / size).astype(np.int64) + k + 2
    if np.prod(dims) > _GRID_MAX_CELLS:
        return None
    occ = np.zeros(tuple(dims), bool)
    c = np.floor((P - origin) / size).astype(np.int64)
    occ[c[:, 0], c[:, 1], c[:, 2]] = True
    near = binary_dilation(occ, structure=np.ones((3, 3, 3), bool), iterations=k)
    return origin, size, near
