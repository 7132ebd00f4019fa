"""The passable region (seed 001 Figure 16): roadway boundaries and obstacles into a 2-D grid and polygon.

A top-down grid in ``base_link`` ahead of the radar origin. Cells beyond the roadway walls
(each wall's y from the radar's wall returns, the design width where too few) are boundary;
each obstacle's cluster hull (or a disc at an infrared-only obstacle) is obstacle; cells the
radars cannot see (outside their joint field of view, in an obstacle's shadow) are unknown.
The carrier's centre can go where it keeps half its width plus a margin from obstacles and
walls (the clearance cells around them are free but not passable); the passable region is
what of that is connected to the carrier's front. Its outline is the polygon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["CELL", "PassableConfig", "PassableRegion", "passable_region"]

# grid cell codes
CELL = {"unknown": 0, "passable": 1, "obstacle": 2, "boundary": 3, "clearance": 4, "free": 5}
_COLOURS = {0: (160, 90, 40), 1: (60, 200, 60), 2: (40, 40, 220), 3: (110, 110, 110), 4: (90, 170, 220),
            5: (150, 220, 150)}  # BGR: unknown blue, passable green, obstacle red, boundary grey


@dataclass(frozen=True)
class PassableConfig:
    """Grid settings.

    Attributes:
        resolution: cell size [m]; length: extent ahead of the radar origin [m].
        roadway_width: the design width [m] (walls where the radar sees too few wall returns).
        carrier_width: the carrier's width [m]; margin: extra clearance [m].
        fov_deg: half field of view of the two radars together [deg] (yaw 10 + half FOV 50).
        min_wall_points: wall returns needed to place a wall from data.

    """

    resolution: float = 0.1
    length: float = 12.0
    roadway_width: float = 9.0
    carrier_width: float = 2.6
    margin: float = 0.2
    fov_deg: float = 60.0
    min_wall_points: int = 5

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Positive sizes; ``BadInput`` otherwise."""
        if not (0 < self.resolution <= 1 and self.length > 0 and self.roadway_width > 0 and self.carrier_width > 0
                and self.margin >= 0 and 0 < self.fov_deg <= 90):
            raise BadInput("PassableConfig", f"sizes must be positive (resolution <= 1 m, fov in (0, 90]); got {self}")


@dataclass(frozen=True)
class PassableRegion:
    """The grid and its outline.

    Attributes:
        grid: (H, W) uint8 ``CELL`` codes; row i at x = x0 + (i + 0.5) res, column j at
            y = y0 + (j + 0.5) res (``base_link``).
        x0, y0: the grid's corner [m]; resolution [m].
        polygon: (N, 2) outline of the passable region in ``base_link`` [m] (empty if none).
        walls: (y_left, y_right) of the roadway boundaries used [m].
        area: passable area [m2].

    """

    grid: np.ndarray
    x0: float
    y0: float
    resolution: float
    polygon: np.ndarray
    walls: tuple[float, float]
    area: float

    def to_json(self) -> dict:
        """The passable.json object."""
        return {"frame": "base_link", "resolution": self.resolution, "origin": [self.x0, self.y0],
                "shape": list(self.grid.shape), "cells": CELL, "walls": [round(w, 4) for w in self.walls],
                "area_m2": round(self.area, 3), "polygon": np.round(self.polygon, 3).tolist(),
                "grid_rows": ["".join(str(int(c)) for c in row) for row in self.grid]}

    def to_image(self, scale: int = 4) -> np.ndarray:
        """(H', W', 3) uint8 BGR top-down picture: forward up, left to the left."""
        import cv2

        lut = np.zeros((256, 3), np.uint8)
        for k, c in _COLOURS.items():
            lut[k] = c
        img = lut[self.grid][::-1, ::-1]  # row 0 (nearest) at the bottom, +y (left) on the left
        img = cv2.resize(np.ascontiguousarray(img), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        return img

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of points (N, 2) in ``base_link`` (may fall outside the grid)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        return (np.floor((xy[:, 0] - self.x0) / self.resolution).astype(int),
                np.floor((xy[:, 1] - self.y0) / self.resolution).astype(int))


def _wall(points: np.ndarray, side: float, default: float, need: int) -> float:
    sel = points[np.sign(points[:, 1]) == side] if len(points) else points
    if len(sel) < need:
        return default
    return float(np.median(sel[:, 1]))


def passable_region(radar, obstacles, cfg: PassableConfig | None = None) -> PassableRegion:
    """The passable region of one frame from ``RadarClusters`` and the fused ``Obstacle`` list."""
    import cv2

    cfg = cfg or PassableConfig()
    res = cfg.resolution
    o = np.asarray(radar.origin, float)
    half = cfg.roadway_width / 2
    x0, y0 = float(o[0]), -half - 0.5
    H, W = int(round(cfg.length / res)), int(round((2 * half + 1.0) / res))
    xs = x0 + (np.arange(H) + 0.5) * res
    ys = y0 + (np.arange(W) + 0.5) * res
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    left = _wall(radar.walls, 1.0, half, cfg.min_wall_points)
    right = _wall(radar.walls, -1.0, -half, cfg.min_wall_points)
    grid = np.full((H, W), CELL["free"], np.uint8)
    boundary = (Y >= left) | (Y <= right)
    obstacle = np.zeros((H, W), np.uint8)
    pts = radar.kept.points
    shadows = []
    for ob, idx in _obstacle_points(obstacles, radar):
        if idx is not None:
            p = pts[idx][:, :2]
        else:
            p = np.asarray(ob.position[:2], float) + 0.3 * np.array([[1, 0], [0, 1], [-1, 0], [0, -1.0]])
        cells = np.c_[(p[:, 1] - y0) / res, (p[:, 0] - x0) / res].astype(np.float32)
        hull = cv2.convexHull(cells).astype(np.int32)
        cv2.fillConvexPoly(obstacle, hull, 1)
        for r, c in cells.astype(int):
            if 0 <= c < H and 0 <= r < W:
                obstacle[c, r] = 1
        b = np.arctan2(p[:, 1] - o[1], p[:, 0] - o[0])
        shadows.append((b.min(), b.max(), float(np.min(np.linalg.norm(p - o[:2], axis=1)))))
    obstacle = obstacle.astype(bool)
    bearing = np.arctan2(Y - o[1], X - o[0])
    rng = np.hypot(X - o[0], Y - o[1])
    unseen = np.abs(bearing) > np.radians(cfg.fov_deg)
    for lo, hi, near in shadows:
        unseen |= (bearing >= lo) & (bearing <= hi) & (rng > near + 0.5)
    reach = cfg.carrier_width / 2 + cfg.margin
    k = 2 * int(np.ceil(reach / res)) + 1
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    blocked = cv2.dilate((obstacle | boundary).astype(np.uint8), disc).astype(bool)
    grid[unseen] = CELL["unknown"]
    grid[blocked & ~unseen] = CELL["clearance"]
    grid[boundary] = CELL["boundary"]
    grid[obstacle] = CELL["obstacle"]
    drivable = (grid == CELL["free"]).astype(np.uint8)
    n, comp = cv2.connectedComponents(drivable, connectivity=4)
    seeds = np.unique(comp[: max(1, int(1.0 / res))][drivable[: max(1, int(1.0 / res))] > 0])
    passable = np.isin(comp, seeds[seeds > 0])
    grid[passable] = CELL["passable"]
    polygon = np.zeros((0, 2))
    if passable.any():
        contours, _ = cv2.findContours(passable.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        c = max(contours, key=cv2.contourArea)
        c = cv2.approxPolyDP(c, 1.0, True)[:, 0, :].astype(float)
        polygon = np.c_[x0 + (c[:, 1] + 0.5) * res, y0 + (c[:, 0] + 0.5) * res]
    return PassableRegion(grid, x0, y0, res, polygon, (left, right), float(passable.sum() * res * res))


def _obstacle_points(obstacles, radar):
    """(obstacle, cluster index array or None) for each obstacle with a known position."""
    out = []
    for ob in obstacles:
        if 0 <= ob.cluster < len(radar.clusters):
            out.append((ob, radar.clusters[ob.cluster]))
        elif np.all(np.isfinite(ob.position[:2])):
            out.append((ob, None))
    return out
