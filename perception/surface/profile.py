"""Cross-section profiles: slices along the tunnel axis, measured and fitted to the design line.

The result is the as-excavated overbreak (rock outside the design line, positive) and
underbreak (rock inside it, negative) map over (x, arc length).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.surface.design import ArchDesign

__all__ = ["OverbreakMap", "ProfileSlice", "fit_design", "overbreak_map", "slice_profile"]


@dataclass(frozen=True)
class ProfileSlice:
    """The points of one slice x0 <= x < x1, as (N, 2) (y, z) [m], and its size.

    Attributes:
        x_range: [m] along the axis. yz: (N, 2) [m].
        width: [m] y extent of the slice's points, isolated strays left out (a point counts
            when more than 3 others lie within 1 m of it in the slice plane; floors are sparse).
        height: [m] z extent, floor to crown, the same points.

    """

    x_range: tuple[float, float]
    yz: np.ndarray
    width: float
    height: float


def slice_profile(cloud: PointCloud, x0: float, x1: float, axis: int = 0) -> ProfileSlice:
    """The slice of ``cloud`` with x0 <= coordinate ``axis`` < x1 (tunnel frame: x along the axis).

    Raises:
        BadInput: fewer than 20 points in the slice.

    """
    c = cloud.points[:, axis]
    sel = cloud.points[(c >= x0) & (c < x1)]
    if len(sel) < 20:
        raise BadInput("slice", f"only {len(sel)} points in {x0} <= x < {x1} (need 20)")
    others = [i for i in range(3) if i != axis]
    yz = sel[:, others]
    from scipy.spatial import cKDTree

    dense = np.asarray(cKDTree(yz).query_ball_point(yz, 1.0, return_length=True)) > 4
    core = yz[dense] if dense.sum() >= 10 else yz
    lo, hi = core.min(axis=0), core.max(axis=0)
    return ProfileSlice((float(x0), float(x1)), yz, float(hi[0] - lo[0]), float(hi[1] - lo[1]))


def fit_design(profile: ProfileSlice, design: ArchDesign, fit_offset: bool = True,
               floor_margin: float = 0.2) -> tuple[ArchDesign, np.ndarray]:
    """Place the design line on a slice and return it with each point's signed deviation.

    With ``fit_offset`` the line's (y0, z0) is fitted by a robust (soft-L1) least squares on
    the deviation (a map frame's centre line is rarely the design's); otherwise the given
    placement is used. Floor points (within ``floor_margin`` [m] above z0) are left out.

    Returns:
        (placed design, deviation (N,) [m], positive = overbreak, NaN for floor points).

    """
    yz = profile.yz
    wall = yz[:, 1] > design.z0 + floor_margin
    if wall.sum() < 10:
        raise BadInput("slice", "fewer than 10 points above the floor to fit the design line")
    if fit_offset:
        def res(p):
            d = ArchDesign(design.width, design.wall_height, p[0], p[1])
            return d.signed_distance(yz[wall])
        sol = least_squares(res, [design.y0, design.z0], loss="soft_l1", f_scale=0.1)
        design = ArchDesign(design.width, design.wall_height, float(sol.x[0]), float(sol.x[1]))
    dev = np.full(len(yz), np.nan)
    keep = yz[:, 1] > design.z0 + floor_margin
    dev[keep] = design.signed_distance(yz[keep])
    return design, dev


@dataclass(frozen=True)
class OverbreakMap:
    """Mean deviation from the design line per cell of (x, arc length).

    Attributes:
        x_edges: (I + 1,) [m]; s_edges: (J + 1,) [m] arc length from the right wall's foot.
        mean: (I, J) [m] positive overbreak, negative underbreak, NaN where no points.
        count: (I, J) points per cell.

    """

    x_edges: np.ndarray
    s_edges: np.ndarray
    mean: np.ndarray
    count: np.ndarray

    def summary(self) -> dict:
        """Overall figures [m]: max overbreak, max underbreak, mean, share of cells measured."""
        m = self.mean[np.isfinite(self.mean)]
        return {"max_overbreak_m": float(m.max()) if m.size else None,
                "max_underbreak_m": float(-m.min()) if m.size and m.min() < 0 else 0.0,
                "mean_m": float(m.mean()) if m.size else None,
                "measured_share": float(np.isfinite(self.mean).mean())}


def overbreak_map(cloud: PointCloud, design: ArchDesign, x_step: float = 0.5,
                  s_step: float = 0.5, fit_offset: bool = False) -> OverbreakMap:
    """Slices every ``x_step`` along x fitted to the design, binned by arc length.

    The cloud is in the tunnel frame (x along the axis, z up). With ``fit_offset`` each
    slice's placement is fitted (use it for clouds whose frame is not the design's).
    """
    x = cloud.points[:, 0]
    x_edges = np.arange(np.floor(x.min() / x_step) * x_step, x.max() + x_step, x_step)
    total = 2 * design.wall_height + np.pi * design.width / 2
    s_edges = np.arange(0.0, total + s_step, s_step)
    mean = np.full((len(x_edges) - 1, len(s_edges) - 1), np.nan)
    count = np.zeros(mean.shape, dtype=np.int64)
    for i in range(len(x_edges) - 1):
        try:
            sl = slice_profile(cloud, x_edges[i], x_edges[i + 1])
            placed, dev = fit_design(sl, design, fit_offset)
        except BadInput:
            continue
        ok = np.isfinite(dev)
        s = placed.arc_length(sl.yz[ok])
        j = np.clip(np.searchsorted(s_edges, s, side="right") - 1, 0, len(s_edges) - 2)
        count[i] = np.bincount(j, minlength=len(s_edges) - 1)
        sums = np.bincount(j, weights=dev[ok], minlength=len(s_edges) - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean[i] = np.where(count[i] > 0, sums / np.maximum(count[i], 1), np.nan)
    return OverbreakMap(x_edges, s_edges, mean, count)
