"""A colour scale for thickness maps: blue (thin) through green to red (thick), grey unmeasured."""

from __future__ import annotations

import numpy as np

__all__ = ["thickness_colours"]


def thickness_colours(thickness: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(N, 3) uint8 RGB for thickness values [m] between ``lo`` and ``hi`` (default p2..p98)."""
    t = np.asarray(thickness, dtype=np.float64)
    ok = np.isfinite(t)
    out = np.full((len(t), 3), 128, dtype=np.uint8)
    if not ok.any():
        return out
    lo = float(np.percentile(t[ok], 2)) if lo is None else lo
    hi = float(np.percentile(t[ok], 98)) if hi is None else hi
    u = np.clip((t[ok] - lo) / max(hi - lo, 1e-9), 0, 1)
    r = np.clip(2 * u - 1, 0, 1)
    b = np.clip(1 - 2 * u, 0, 1)
    g = 1 - r - b
    out[ok] = (np.c_[r, g, b] * 255).round().astype(np.uint8)
    return out
