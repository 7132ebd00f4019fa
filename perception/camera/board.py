"""The chessboard calibration target and its board frame.

Board frame: origin at the first inner corner OpenCV reports, x along the pattern's columns,
y along its rows, z into the board (so that z of a board facing the camera points away from
it). Units: m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["Chessboard"]


@dataclass(frozen=True)
class Chessboard:
    """A planar chessboard.

    squares: (columns, rows) of squares (the inner-corner pattern is one less each way).
    square: side of a square [m].
    border: plain margin around the squares up to the board's physical edge [m]; the
    LiDAR sees the physical edge.
    """

    squares: tuple[int, int] = (8, 6)
    square: float = 0.10  # [m]
    border: float = 0.0  # [m]

    def validate(self, path: str = "board") -> Chessboard:
        """Raise ``BadInput`` unless the pattern has at least 3x3 squares and sizes are positive."""
        c, r = self.squares
        if int(c) != c or int(r) != r or c < 3 or r < 3:
            raise BadInput(path, f"squares: expected two integers >= 3, got {self.squares}")
        if not self.square > 0 or not self.border >= 0:
            raise BadInput(path, f"square must be > 0 and border >= 0 m, got {self.square}, {self.border}")
        return self

    @property
    def pattern(self) -> tuple[int, int]:
        """Inner corners per row and per column, OpenCV's ``patternSize``."""
        return (int(self.squares[0]) - 1, int(self.squares[1]) - 1)

    def object_points(self) -> np.ndarray:
        """(M, 3) inner corners in the board frame [m], in OpenCV's row-major order."""
        nx, ny = self.pattern
        j, i = np.mgrid[0:ny, 0:nx]
        return np.c_[i.ravel() * self.square, j.ravel() * self.square, np.zeros(nx * ny)]

    def outline(self) -> np.ndarray:
        """(4, 2) physical corners of the board in the board frame [m], counter-clockwise."""
        lo = -self.square - self.border
        hx = (self.squares[0] - 1) * self.square + self.border
        hy = (self.squares[1] - 1) * self.square + self.border
        return np.array([[lo, lo], [hx, lo], [hx, hy], [lo, hy]])
