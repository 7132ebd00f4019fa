"""The plane of a steel arch from its two image edges and the LiDAR depth beside them.

An arch stands in a plane across the tunnel. The LiDAR points projected between the arch's
two edges in the image are the arch's hits; those standing farthest out of the rock are its
inner flange, and the flange's width along the plane normal is spanned by the rings crossing
it, so the centre plane lies midway between the extremes (``flange_plane``). The edges
themselves, back-projected to 3-D at the depth of the hits, would not do: seen obliquely, an
I-section's near edge in the image is its outer flange at the rock and its far edge the inner
flange 0.15 m in front of it, which biases the middle by centimetres. Only where no ring hits
the arch are the edges taken back at the rock's depth (``fit_arch_plane``, low weight).

The plane normal is the direction perpendicular both to the arches' 3-D tangents and to
the surface normals of the bays beside the arch (both lie in the arch plane): the least
eigenvector of the sum of their scatter matrices, one normal for all arches of a view (they
stand parallel; one arch's short piece alone tilts it by degrees, which at 5 m is 10 cm).
This holds on a straight wall, where the arch's points alone span the wall rather than the
arch plane. The plane is the arch's centre plane, where the planner expects ``arch_x``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ArchPlane", "arch_scatter", "common_normal", "fit_arch_plane", "flange_plane"]


@dataclass(frozen=True)
class ArchPlane:
    """n . p + d = 0 with unit n, in the frame of the points that made it.

    centre: a point on the plane, the middle of the observed edges [m]; samples: number of
    3-D edge points; from_arch: True where the depth came from LiDAR points on the arch
    (False: from the rock beside it, less exact); hits: (M, 3) the scan points of the arch's
    inner flange face that placed it, where the scan did (``scan3d``), else None; beyond: an arch the scan placed
    one spacing beyond the image's outermost, confirmed by a few hits only (``scan3d`` step 6);
    sensor: (3,) the LiDAR's origin the hits were seen from (same frame), where there are hits.
    """

    normal: np.ndarray
    d: float
    centre: np.ndarray
    samples: int
    from_arch: bool
    hits: np.ndarray | None = None
    beyond: bool = False
    sensor: np.ndarray | None = None

    @property
    def row(self) -> np.ndarray:
        """(4,) ``[nx, ny, nz, d]``."""
        return np.r_[self.normal, self.d]


def arch_scatter(*polylines: np.ndarray) -> np.ndarray:
    """(3, 3) mean outer product of the unit tangents of an arch's 3-D edge polylines (K, 3).

    Its large eigen-directions lie along the arch, in the arch plane. Flange hits would not do:
    a ring crosses the flange obliquely, and the scatter of its hits leans with the ring.
    """
    t = []
    for poly in polylines:
        d = np.diff(np.asarray(poly, dtype=float).reshape(-1, 3), axis=0)
        n = np.linalg.norm(d, axis=1, keepdims=True)
        t.append(d[n[:, 0] > 1e-6] / n[n[:, 0] > 1e-6])
    T = np.concatenate(t) if t else np.zeros((0, 3))
    return T.T @ T / len(T) if len(T) else np.zeros((3, 3))


def common_normal(scatters: list[np.ndarray], surface_normals: np.ndarray) -> np.ndarray:
    """The unit direction perpendicular to every arch tangent and surface normal (least squares).

    scatters: per arch ``arch_scatter``; surface_normals: (M, 3) unit normals of the rock
    between the arches. Steel arches of one tunnel stand parallel, so one normal serves all
    arches of a view; the sign is arbitrary.
    """
    A = sum(scatters, np.zeros((3, 3))) / max(len(scatters), 1)
    m = np.asarray(surface_normals, dtype=float).reshape(-1, 3)
    if len(m):
        A = A + m.T @ m / len(m)
    return np.linalg.eigh(A)[1][:, 0]


def fit_arch_plane(edge_lo: np.ndarray, edge_hi: np.ndarray, normal: np.ndarray,
                   from_arch: bool = False) -> ArchPlane | None:
    """The arch's plane with the given unit ``normal`` from its two 3-D edge polylines.

    edge_lo, edge_hi: (K, 3) and (L, 3) [m]; the plane lies midway between their medians along
    the normal. None with fewer than two points on either edge.
    """
    if len(edge_lo) < 2 or len(edge_hi) < 2:
        return None
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    s_lo, s_hi = float(np.median(edge_lo @ n)), float(np.median(edge_hi @ n))
    s = 0.5 * (s_lo + s_hi)
    mean = np.r_[edge_lo, edge_hi].mean(axis=0)
    centre = mean + n * (s - mean @ n)
    return ArchPlane(n, -s, centre, len(edge_lo) + len(edge_hi), bool(from_arch))


def flange_plane(flange_points: np.ndarray, normal: np.ndarray, tail: float = 0.02,
                 max_width: float = 0.5) -> ArchPlane | None:
    """The arch's centre plane from LiDAR hits on its inner flange (the face toward the sensor).

    The rings cross the flange obliquely, so the hits span its whole width along the normal;
    the plane lies midway between the ``tail`` and 1 - ``tail`` quantiles of n . p (range noise
    widens both ends alike). None with fewer than 10 hits, or hits spread wider than
    ``max_width`` [m] along the normal (not one flange).
    """
    P = np.asarray(flange_points, dtype=float).reshape(-1, 3)
    if len(P) < 10:
        return None
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    lo, hi = np.quantile(P @ n, [tail, 1 - tail])
    if hi - lo > max_width:
        return None
    s = 0.5 * (lo + hi)
    mean = P.mean(axis=0)
    return ArchPlane(n, -float(s), mean + n * (s - mean @ n), len(P), True)
