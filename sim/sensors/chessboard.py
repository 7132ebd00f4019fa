"""A planar chessboard target for camera-LiDAR calibration captures."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Board", "random_board_poses"]


@dataclass(frozen=True)
class Board:
    """A chessboard of ``squares`` = (columns, rows) squares of side ``square`` [m].

    Board frame: origin at the first inner corner, x along the columns, y along the rows,
    z out of the printed side. Inner corners at (i * square, j * square, 0) for
    i < columns - 1, j < rows - 1 (OpenCV's object points). A white border of half a square
    surrounds the squares. ``T_world_board``: 4x4 pose [m].
    """

    T_world_board: np.ndarray
    squares: tuple[int, int] = (8, 6)
    square: float = 0.10

    @property
    def normal_world(self) -> np.ndarray:
        """Board z axis in ``world``."""
        return np.asarray(self.T_world_board)[:3, 2]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the board's outline in its frame [m]."""
        c, r = self.squares
        s = self.square
        return (-1.5 * s, (c - 0.5) * s, -1.5 * s, (r - 0.5) * s)

    def corners_board(self) -> np.ndarray:
        """Inner corners ((columns-1) * (rows-1), 3) in the board frame, row by row [m]."""
        c, r = self.squares
        j, i = np.mgrid[0:r - 1, 0:c - 1]
        return np.c_[i.ravel() * self.square, j.ravel() * self.square, np.zeros(i.size)]

    def corners_world(self) -> np.ndarray:
        """Inner corners in ``world`` [m]."""
        T = np.asarray(self.T_world_board)
        return self.corners_board() @ T[:3, :3].T + T[:3, 3]

    def intersect(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray distances to the board (inf on a miss) and hit positions (x, y) in its frame."""
        T = np.asarray(self.T_world_board)
        R, c = T[:3, :3], T[:3, 3]
        n = R[:, 2]
        den = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((c - origins) @ n) / den
        p = origins + t[:, None] * dirs - c
        uv = p @ R[:, :2]
        x0, x1, y0, y1 = self.extent
        ok = (np.abs(den) > 1e-9) & (t > 0) & (uv[:, 0] >= x0) & (uv[:, 0] <= x1) \
            & (uv[:, 1] >= y0) & (uv[:, 1] <= y1)
        return np.where(ok, t, np.inf), uv

    def is_white(self, uv: np.ndarray) -> np.ndarray:
        """(N,) bool: board points (x, y) [m] on white (border or white square)."""
        c, r = self.squares
        i = np.floor(uv[:, 0] / self.square).astype(int) + 1
        j = np.floor(uv[:, 1] / self.square).astype(int) + 1
        inside = (i >= 0) & (i < c) & (j >= 0) & (j < r)
        return ~inside | ((i + j) % 2 == 1)


def random_board_poses(n: int, T_world_camera: np.ndarray, distance: tuple[float, float],
                       board_size: tuple[float, float], rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` board poses in ``world`` in front of a camera.

    Tilted up to 30 deg, board centre
    within 0.06 d vertically and 0.15 d sideways at distance d in ``distance`` [m], so that
    both sensors see it.
    """
    out = []
    w, h = board_size
    for _ in range(n):
        d = rng.uniform(*distance)
        centre = np.array([rng.uniform(-0.15, 0.15) * d, rng.uniform(-0.06, 0.06) * d, d])
        ax, ay, az = np.radians(rng.uniform(-30, 30)), np.radians(rng.uniform(-30, 30)), \
            np.radians(rng.uniform(-15, 15))
        Rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
        Ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
        Rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
        # board z toward the camera (printed side seen): start from a 180 deg turn about x
        R = Rz @ Ry @ Rx @ np.diag([1.0, -1.0, -1.0])
        T_cam_board = np.eye(4)
        T_cam_board[:3, :3] = R
        T_cam_board[:3, 3] = centre - R @ np.array([w / 2, h / 2, 0.0])
        out.append(np.asarray(T_world_camera) @ T_cam_board)
    return out
