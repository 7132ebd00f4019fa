"""Steel arches as I-sections (two flanges and a web) swept along the design line."""

from __future__ import annotations

import numpy as np

from sim.profile import Profile
from sim.tunnel.rock import grid_triangles

__all__ = ["i_section"]


def _swept_box(yz: np.ndarray, nrm: np.ndarray, x0: float, x1: float, o0: float, o1: float,
               start: int) -> tuple[np.ndarray, np.ndarray]:
    """A rectangle x in [x0, x1] by offset in [o0, o1] (< 0 inward) swept along samples."""
    corners = [(x0, o0), (x1, o0), (x1, o1), (x0, o1), (x0, o0)]
    ns = len(yz)
    verts = np.empty((ns, 5, 3))
    for j, (x, o) in enumerate(corners):
        verts[:, j, 0] = x
        verts[:, j, 1:] = yz - nrm * o
    return verts.reshape(-1, 3), grid_triangles(ns, 5, start)


def i_section(profile: Profile, x: float, flange_width: float, depth: float, thickness: float,
              spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Surface of one arch centred at world ``x`` [m].

    Outer flange on the design line
    (offset -thickness..0), inner flange at offset -depth..-depth+thickness, web between.

    Returns:
        (vertices (V, 3) in ``world`` [m], triangles (T, 3) indices into them).

    """
    yz, nrm, _ = profile.sample(spacing)
    h, t = flange_width / 2, thickness
    boxes = [(x - h, x + h, -t, 0.0), (x - h, x + h, -depth, -depth + t),
             (x - t / 2, x + t / 2, -depth + t, -t)]
    vs, ts, n = [], [], 0
    for x0, x1, o0, o1 in boxes:
        v, tri = _swept_box(yz, nrm, x0, x1, o0, o1, n)
        vs.append(v)
        ts.append(tri)
        n += len(v)
    return np.concatenate(vs), np.concatenate(ts)
