"""Line segments (LSD), their (rho, theta) form, merging of near-identical lines, and NMS.

Seed 000, III.B.2: LSD splits long lines at occlusions and blur and each pixel belongs to one
support region, so one edge comes out in pieces; in (rho, theta) the pieces of one edge nearly
coincide and are merged; non-maximum suppression then keeps one line per edge, and the two
longest lines are the arch's edges.

Hesse form: ``x cos(theta) + y sin(theta) = rho`` with theta in (-pi/2, pi/2] [rad], rho [px]
(may be negative), in the coordinates of the image the segments came from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Line", "detect_segments", "merge_lines", "nms_lines", "to_lines"]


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


_LSD = None


def detect_segments(gray: np.ndarray) -> np.ndarray:
    """(S, 4) segments ``[x1, y1, x2, y2]`` [px] by OpenCV's LSD on a uint8 image."""
    import cv2

    global _LSD
    if _LSD is None:
        _LSD = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    if gray.shape[0] < 4 or gray.shape[1] < 4:
        return np.zeros((0, 4))
    lines = _LSD.detect(np.ascontiguousarray(gray))[0]
    return np.zeros((0, 4)) if lines is None else lines.reshape(-1, 4).astype(float)


def to_lines(segments: np.ndarray, max_tilt: float = np.radians(30)) -> list[Line]:
    """Each segment as a ``Line``; only those within ``max_tilt`` [rad] of vertical."""
    out = []
    for x1, y1, x2, y2 in np.asarray(segments, dtype=float).reshape(-1, 4):
        dx, dy = x2 - x1, y2 - y1
        length = float(np.hypot(dx, dy))
        if length < 1e-6:
            continue
        theta = np.arctan2(-dx, dy)  # the normal (dy, -dx), rotated to (-pi/2, pi/2]
        if theta <= -np.pi / 2:
            theta += np.pi
        elif theta > np.pi / 2:
            theta -= np.pi
        if abs(theta) > max_tilt:
            continue
        rho = x1 * np.cos(theta) + y1 * np.sin(theta)
        out.append(Line(float(rho), float(theta), length, float(min(y1, y2)), float(max(y1, y2))))
    return out


def merge_lines(lines: list[Line], rho_tol: float = 2.0, theta_tol: float = np.radians(3)) -> list[Line]:
    """Merge lines whose rho and theta nearly coincide (the pieces of one edge).

    Greedy, longest first: a line joins the first group whose (length-weighted) rho and theta
    are within ``rho_tol`` [px] and ``theta_tol`` [rad]; a group's line has the weighted mean
    rho and theta, the summed length and the union of the extents.
    """
    groups: list[list[float]] = []  # per group: sum w, sum w rho, sum w theta, y0, y1
    for ln in sorted(lines, key=lambda t: -t.length):
        for g in groups:
            if abs(g[1] / g[0] - ln.rho) <= rho_tol and abs(g[2] / g[0] - ln.theta) <= theta_tol:
                g[0] += ln.length
                g[1] += ln.length * ln.rho
                g[2] += ln.length * ln.theta
                g[3], g[4] = min(g[3], ln.y0), max(g[4], ln.y1)
                break
        else:
            groups.append([ln.length, ln.length * ln.rho, ln.length * ln.theta, ln.y0, ln.y1])
    merged = [Line(g[1] / g[0], g[2] / g[0], g[0], g[3], g[4]) for g in groups]
    return sorted(merged, key=lambda t: -t.length)


def nms_lines(lines: list[Line], min_separation: float, y_mid: float) -> list[Line]:
    """Non-maximum suppression of lines, longest first.

    A line closer than ``min_separation`` [px] (along x at row ``y_mid``) to one already kept
    is dropped.
    """
    kept: list[Line] = []
    for ln in sorted(lines, key=lambda t: -t.length):
        x = float(ln.x_at(y_mid))
        if all(abs(x - float(k.x_at(y_mid))) >= min_separation for k in kept):
            kept.append(ln)
    return kept
