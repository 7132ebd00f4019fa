"""Where a bay's scans left its surface unmeasured, and a boom pose whose sensors look at it.

The planner bridges a gap in a bay's points along the profile (``ProfileSurface.sample``) and
reports the bridged part (``BayReport.unobserved_m2``): there the nozzle follows a guess, up to
9 cm off the rock on the demo's far crown, where no LiDAR ring of the default sweep reaches.
Before planning, the rig can look again: ``unobserved_views`` finds each patch of a bay that no
point measures (the cells of a 0.1 m grid in (x, s) whose footprint, 2 sigma_ref, holds fewer
than 3 points; the same test as the report's) and each wall a profile ends on above the floor
(an oblique view saw its upper part only; the report's test, inside the profile, misses it),
and ``view_pose`` solves the boom pose that puts the nozzle, and so the camera and LiDAR beside
it, ``standoff`` off the patch's middle along its normal, as the default sweep does for the
design line (sim.sensors.poses).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import Unreachable
from perception.area import SprayArea
from perception.fusion.clustering import euclidean_clusters
from planner.params import SprayParams
from planner.surface import ProfileSurface, fit_surface

__all__ = ["UnobservedPatch", "unobserved_cells", "unobserved_views", "view_pose", "view_poses"]

VIEW_STANDOFFS = (3.0, 2.5, 2.0)  # [m] the default sweep's, nearest last
FOOT_GAP = 0.8  # [m] a profile ending this far above the floor leaves a wall below it unmeasured
MAX_REACH_DOWN = 2.0  # [m] how far below the profile's end a view of the wall below aims


@dataclass(frozen=True)
class UnobservedPatch:
    """A connected part of a bay that no scan point measures.

    area_id: the bay; area_m2: its area [m^2]; centre: the surface point (bridged) of the
    patch's cell nearest its centroid [m]; normal: the surface's unit normal there, out of the
    rock; z_range: lowest and highest z of the patch [m].
    """

    area_id: int
    area_m2: float
    centre: np.ndarray
    normal: np.ndarray
    z_range: tuple[float, float]

    def as_dict(self) -> dict:
        """JSON-ready."""
        return {"area_id": self.area_id, "area_m2": round(self.area_m2, 3),
                "centre": [round(float(v), 3) for v in self.centre],
                "normal": [round(float(v), 4) for v in self.normal], "z_range": list(self.z_range)}


def unobserved_cells(area: SprayArea, surf: ProfileSurface, ax: tuple[float, float], params: SprayParams,
                     cell: float = 0.1, measuring: np.ndarray | None = None, over_arches: bool = True
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(surface points (M, 3), normals (M, 3), unmeasured (M,) bool) of the bay's (x, s) cells.

    ax: the bay's rock edges along the surface axis (half a flange inside the arch planes); the
    grid runs ``overrun`` past them, over half of each arch, like the bay's lining (only between
    them with ``over_arches`` False). A cell is unmeasured where fewer than 3 of ``measuring``
    (default the area's points) lie within 2 sigma_ref of it.
    """
    reach = params.overrun if over_arches else 0.0
    xs = np.arange(ax[0] - reach + 0.5 * cell, ax[1] + reach, cell)
    ss = np.arange(surf.s_range[0] + 0.5 * cell, surf.s_range[1], cell)
    if not len(xs) or not len(ss):
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool)
    X, S = np.meshgrid(xs, ss, indexing="ij")
    P, N = surf.sample(X.ravel(), S.ravel(), max(params.sigma_ref, 2 * params.sample_step))
    pts = area.points if measuring is None else measuring
    if not len(pts):
        return P, N, np.ones(len(P), bool)
    n = cKDTree(pts).query_ball_point(P, 2 * params.sigma_ref, return_length=True)
    return P, N, n < 3


def unobserved_views(areas: Sequence[SprayArea], params: SprayParams | None = None, min_m2: float = 0.5,
                     cell: float = 0.1, link: float = 0.3) -> list[UnobservedPatch]:
    """Patches of at least ``min_m2`` [m^2] that no point of their bay measures, largest first.

    Cells closer than ``link`` [m] are one patch (the seed's Euclidean clustering).
    """
    from planner.plan import _arch_coordinates

    params = params or SprayParams()
    out = []
    floor = min(float(np.percentile(a.points[:, 2], 1)) for a in areas) if areas else 0.0
    for a in areas:
        surf = fit_surface(a.points, a.normals, a.arch_planes)
        c0, c1 = _arch_coordinates(a, surf)
        ax = (c0 + params.overrun, c1 - params.overrun)
        out += _short_walls(a, surf, ax, floor, min_m2)
        P, N, none = unobserved_cells(a, surf, ax, params, cell)
        if not none.any():
            continue
        Pu, Nu = P[none], N[none]
        labels = euclidean_clusters(Pu, link)
        for k in np.unique(labels):
            m = labels == k
            m2 = float(m.sum()) * cell * cell
            if m2 < min_m2:
                continue
            i = int(np.argmin(np.linalg.norm(Pu[m] - Pu[m].mean(axis=0), axis=1)))
            z = Pu[m, 2]
            out.append(UnobservedPatch(int(a.id), m2, Pu[m][i].copy(), Nu[m][i] / np.linalg.norm(Nu[m][i]),
                                       (round(float(z.min()), 2), round(float(z.max()), 2))))
    return sorted(out, key=lambda p: -p.area_m2)


def _short_walls(area: SprayArea, surf: ProfileSurface, ax: tuple[float, float], floor: float,
                 min_m2: float) -> list[UnobservedPatch]:
    """Patches below a profile that ends on a wall above the floor (the view saw its upper part only).

    The profile of a bay runs from one wall's foot over the crown to the other's; where an end
    stands more than ``FOOT_GAP`` above ``floor`` (the lowest points of the job's bays), the wall
    below it is unmeasured, and neither the plan's ``unobserved_m2`` (inside the profile only)
    nor its lines reach it. Walls below the springline stand about vertical: the patch's middle
    lies below the end, halfway down to the floor (at most ``MAX_REACH_DOWN``), its normal the
    end's, made horizontal.
    """
    out = []
    x = np.array([0.5 * (ax[0] + ax[1])])
    for k, inward in ((0, 1.0), (1, -1.0)):
        s_end = surf.s_range[k]
        (E,), (N,) = surf.sample(x, np.array([s_end]), 0.15)
        drop = float(E[2] - floor)
        if drop <= FOOT_GAP:
            continue
        (E_in,), _ = surf.sample(x, np.array([s_end + inward * 0.2]), 0.15)
        t = E - E_in
        t /= max(np.linalg.norm(t), 1e-9)
        if t[2] > -0.3:  # the profile does not head down there (a crown cut short): not a wall
            continue
        m2 = drop * (ax[1] - ax[0])
        h = np.array([N[0], N[1], 0.0])  # walls below the springline stand about vertical
        if m2 < min_m2 or np.linalg.norm(h) < 0.5:
            continue
        centre = E - np.array([0.0, 0.0, min(0.5 * drop, MAX_REACH_DOWN)])
        out.append(UnobservedPatch(int(area.id), float(m2), centre, h / np.linalg.norm(h),
                                   (round(floor, 2), round(float(E[2]), 2))))
    return out


def view_pose(patch: UnobservedPatch, ik, q0: np.ndarray | None = None,
              standoffs: Sequence[float] = VIEW_STANDOFFS) -> np.ndarray | None:
    """Joints (5,) that put the nozzle ``standoff`` off the patch's centre, aiming along its normal.

    The nearer standoffs are tried when the farthest is out of reach; None if none is.

    ik: a ``kinematics.ik.NozzleIK``; q0: warm start (the last capture's pose).
    """
    for s in standoffs:
        try:
            return ik.solve(patch.centre + s * patch.normal, -patch.normal, q0).q
        except Unreachable:
            continue
    return None


def view_poses(patches: Sequence[UnobservedPatch], ik, q0: np.ndarray | None = None) -> list[dict]:
    """Per patch, its ``as_dict`` with the ``joints`` that look at it (None where none reaches).

    Each pose is warm-started from the last one found (from ``q0`` first), so a rig driving them
    in order moves little between them. ``"q"`` holds the joint vector itself (not for JSON).
    """
    out = []
    for p in patches:
        q = view_pose(p, ik, q0)
        q0 = q if q is not None else q0
        out.append({**p.as_dict(), "joints": None if q is None else [round(float(v), 6) for v in q], "q": q})
    return out
