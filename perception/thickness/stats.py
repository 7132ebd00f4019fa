"""Thickness statistics, overall and per bay, as JSON-ready records (thickness.json)."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput
from perception.thickness.measure import ThicknessResult

__all__ = ["bay_ranges", "thickness_stats", "thickness_summary"]


def thickness_stats(values: np.ndarray) -> dict:
    """``count``, ``measured``, ``mean``, ``median``, ``std``, ``min``, ``p5``, ``p95``, ``max`` [m].

    NaN values count as unmeasured; the figures are None when nothing was measured.
    """
    v = np.asarray(values, dtype=np.float64)
    m = v[np.isfinite(v)]
    out: dict = {"count": int(v.size), "measured": int(m.size)}
    keys = ("mean", "median", "std", "min", "p5", "p95", "max")
    if not m.size:
        return {**out, **dict.fromkeys(keys)}
    vals = (m.mean(), np.median(m), m.std(), m.min(), np.percentile(m, 5), np.percentile(m, 95), m.max())
    return {**out, **{k: round(float(x), 6) for k, x in zip(keys, vals, strict=True)}}


def bay_ranges(x: np.ndarray, bay_length: float = 1.0,
               arches: list[float] | None = None) -> list[tuple[float, float]]:
    """Bays as x ranges [m]: between consecutive arch positions, or fixed lengths over the data."""
    if arches:
        a = sorted(arches)
        return [(a[i], a[i + 1]) for i in range(len(a) - 1)]
    if not bay_length > 0:
        raise BadInput("bay_length", f"expected > 0 m, got {bay_length}")
    x0 = np.floor(np.nanmin(x) / bay_length) * bay_length
    n = int(np.ceil((np.nanmax(x) - x0) / bay_length)) or 1
    return [(float(x0 + i * bay_length), float(x0 + (i + 1) * bay_length)) for i in range(n)]


def thickness_summary(result: ThicknessResult, bays: list[tuple[float, float]], axis: int = 0,
                      target: float | None = None) -> dict:
    """The thickness.json record: overall statistics and one entry per bay.

    Args:
        bays: x ranges [m] along ``axis`` (the tunnel axis).
        target: [m] optional target thickness; adds ``within_10pct`` (share of measured points
            within +-10 % of it).

    """
    x = result.points[:, axis]

    def rec(mask):
        r = thickness_stats(result.thickness[mask])
        if target is not None:
            m = result.thickness[mask]
            m = m[np.isfinite(m)]
            share = float(np.mean(np.abs(m - target) <= 0.1 * target)) if m.size else None
            r["within_10pct"] = None if share is None else round(share, 6)
        return r

    out = {"unit": "m", "method": "normal of the before surface, local planes on both scans",
           "all": rec(np.ones(len(x), dtype=bool)), "bays": []}
    for i, (x0, x1) in enumerate(bays):
        out["bays"].append({"id": i, "x_range": [x0, x1], **rec((x >= x0) & (x < x1))})
    if target is not None:
        out["target_thickness"] = target
    return out
