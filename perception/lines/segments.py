"""Line segments (LSD), their (rho, theta) form, merging of near-identical lines, and NMS.

Seed 000, III.B.2: LSD splits long lines at occlusions and blur and each pixel belongs to one
support region, so one edge comes out in pieces; in (rho, theta) the pieces of one edge nearly
coincide and are merged; non-maximum suppression then keeps one line per edge, and the two
longest lines are the arch's edges.

Hesse form: ``x cos(theta) + y sin(theta) = rho`` with theta in (-pi/2, pi/2] [rad], rho [px]
(may be negative), in the coordinates of the image the segments came from.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

__all__ = ["Line", "detect_segments", "line_arrays", "merge_arrays", "merge_lines", "nms_arrays", "nms_lines",
           "to_lines", "x_at_rows"]


@dataclass(frozen=True)
class Line:
    """A straight line with the extent of the segments it was made of.

    rho [px], theta [rad] (Hesse form above); length: summed length of its segments [px];
    y0, y1: the extent of those segments along y (the arch direction) [px].
    """

    rho: float
    theta: float
    length: float
    y0: float
    y1: float

    def x_at(self, y: np.ndarray | float) -> np.ndarray:
        """The x of the line at row(s) y (lines are near-vertical here)."""
        c = np.cos(self.theta)
        return (self.rho - np.asarray(y, dtype=float) * np.sin(self.theta)) / (c if abs(c) > 1e-9 else 1e-9)

    def shifted(self, dx: float, dy: float) -> Line:
        """The same line in coordinates shifted by (dx, dy) (x_new = x + dx)."""
        rho = self.rho + dx * np.cos(self.theta) + dy * np.sin(self.theta)
        return Line(float(rho), self.theta, self.length, self.y0 + dy, self.y1 + dy)


_LSD = threading.local()  # one detector per thread: OpenCV's LSD object is not thread-safe


def detect_segments(gray: np.ndarray) -> np.ndarray:
    """(S, 4) segments ``[x1, y1, x2, y2]`` [px] by OpenCV's LSD on a uint8 image (any thread)."""
    import cv2

    lsd = getattr(_LSD, "detector", None)
    if lsd is None:
        lsd = _LSD.detector = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    if gray.shape[0] < 4 or gray.shape[1] < 4:
        return np.zeros((0, 4))
    lines = lsd.detect(np.ascontiguousarray(gray))[0]
    return np.zeros((0, 4)) if lines is None else lines.reshape(-1, 4).astype(float)


def line_arrays(segments: np.ndarray, max_tilt: float = np.radians(30), dx: float = 0.0,
                dy: float = 0.0) -> np.ndarray:
    """(L, 5) ``[rho, theta, length, y0, y1]`` of the segments within ``max_tilt`` [rad] of vertical.

    What ``to_lines`` gives, as one array (no object per segment), in coordinates shifted by
    (dx, dy) as ``Line.shifted`` would.
    """
    S = np.asarray(segments, dtype=float).reshape(-1, 4)
    x1, y1, x2, y2 = S.T
    ddx, ddy = x2 - x1, y2 - y1
    length = np.hypot(ddx, ddy)
    theta = np.arctan2(-ddx, ddy)  # the normal (dy, -dx), rotated to (-pi/2, pi/2]
    theta = np.where(theta <= -np.pi / 2, theta + np.pi, np.where(theta > np.pi / 2, theta - np.pi, theta))
    ok = (length >= 1e-6) & (np.abs(theta) <= max_tilt)
    theta, length, x1, y1, y2 = theta[ok], length[ok], x1[ok], y1[ok], y2[ok]
    c, s = np.cos(theta), np.sin(theta)
    rho = x1 * c + y1 * s
    if dx or dy:
        rho = rho + dx * c + dy * s
    return np.c_[rho, theta, length, np.minimum(y1, y2) + dy, np.maximum(y1, y2) + dy]


def to_lines(segments: np.ndarray, max_tilt: float = np.radians(30)) -> list[Line]:
    """Each segment as a ``Line``; only those within ``max_tilt`` [rad] of vertical."""
    return [Line(*map(float, row)) for row in line_arrays(segments, max_tilt)]


def merge_arrays(lines: np.ndarray, rho_tol: float = 2.0, theta_tol: float = np.radians(3)) -> np.ndarray:
    """``merge_lines`` on (L, 5) ``line_arrays`` rows; (M, 5) rows, longest first."""
    L = np.asarray(lines, dtype=float).reshape(-1, 5)
    groups: list[list[float]] = []  # per group: sum w, sum w rho, sum w theta, y0, y1
    for rho, theta, w, y0, y1 in L[np.argsort(-L[:, 2], kind="stable")].tolist():
        for g in groups:
            if abs(g[1] / g[0] - rho) <= rho_tol and abs(g[2] / g[0] - theta) <= theta_tol:
                g[0] += w
                g[1] += w * rho
                g[2] += w * theta
                g[3], g[4] = min(g[3], y0), max(g[4], y1)
                break
        else:
            groups.append([w, w * rho, w * theta, y0, y1])
    out = np.array([[g[1] / g[0], g[2] / g[0], g[0], g[3], g[4]] for g in groups]).reshape(-1, 5)
    return out[np.argsort(-out[:, 2], kind="stable")]


def merge_lines(lines: list[Line], rho_tol: float = 2.0, theta_tol: float = np.radians(3)) -> list[Line]:
    """Merge lines whose rho and theta nearly coincide (the pieces of one edge).

    Greedy, longest first: a line joins the first group whose (length-weighted) rho and theta
    are within ``rho_tol`` [px] and ``theta_tol`` [rad]; a group's line has the weighted mean
    rho and theta, the summed length and the union of the extents.
    """
    L = np.array([[ln.rho, ln.theta, ln.length, ln.y0, ln.y1] for ln in lines]).reshape(-1, 5)
    return [Line(*map(float, row)) for row in merge_arrays(L, rho_tol, theta_tol)]


def x_at_rows(lines: np.ndarray, y: float) -> np.ndarray:
    """``Line.x_at(y)`` of each (L, 5) row."""
    c = np.cos(lines[:, 1])
    return (lines[:, 0] - y * np.sin(lines[:, 1])) / np.where(np.abs(c) > 1e-9, c, 1e-9)


def nms_arrays(lines: np.ndarray, min_separation: float, y_mid: float) -> np.ndarray:
    """``nms_lines`` on (L, 5) rows; the kept rows, longest first."""
    L = np.asarray(lines, dtype=float).reshape(-1, 5)
    L = L[np.argsort(-L[:, 2], kind="stable")]
    xs = x_at_rows(L, y_mid).tolist()
    kept: list[int] = []
    for i, x in enumerate(xs):
        if all(abs(x - xs[k]) >= min_separation for k in kept):
            kept.append(i)
    return L[kept]


def nms_lines(lines: list[Line], min_separation: float, y_mid: float) -> list[Line]:
    """Non-maximum suppression of lines, longest first.

    A line closer than ``min_separation`` [px] (along x at row ``y_mid``) to one already kept
    is dropped.
    """
    L = np.array([[ln.rho, ln.theta, ln.length, ln.y0, ln.y1] for ln in lines]).reshape(-1, 5)
    return [Line(*map(float, row)) for row in nms_arrays(L, min_separation, y_mid)]
