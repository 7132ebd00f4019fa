"""Coverage: the sprayed thickness a trajectory leaves on a surface (ARCHITECTURE.md's model).

Reference deposition model: nozzle at o with unit axis a; surface point p with unit normal n
toward the nozzle; v = p - o, d = v . a (> 0), r = |v - d a|, sigma(d) = sigma_ref d / standoff;
rate = (1 - rebound) Q exp(-r^2 / (2 sigma^2)) / (2 pi sigma^2) max(0, cos theta), cos theta =
-n . v / |v|. Thickness is the rate integrated over the spray-on time (one sample per dt).
Only the surface points within ``reach_sigmas`` footprint sigmas of each sample's axis are
touched, found with a k-d tree, so the cost grows with the sprayed area, not with the surface.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from kinematics.robot import Robot
from planner.trajectory import JointTrajectory

__all__ = ["BayCoverage", "Coverage", "bay_share", "deposit", "nozzle_poses", "point_areas", "simulate_coverage"]


@dataclass(frozen=True)
class BayCoverage:
    """Thickness statistics of one bay (area-weighted).

    Attributes:
        id: bay index; x_range: (x0, x1) [m] along the surface frame's x.
        area_m2: surface area [m^2]; mean, min, max: thickness [m].
        within_10pct: share of the area within +-10 % of the target (0..1).
        spray_time_s: spray-on time aimed into the bay [s]; lower_bound_s: physical least [s].
    """

    id: int
    x_range: tuple[float, float]
    area_m2: float
    mean: float
    min: float
    max: float
    within_10pct: float
    spray_time_s: float
    lower_bound_s: float

    def as_dict(self) -> dict:
        """The per-bay object of coverage.json."""
        return {"id": self.id, "x_range": list(self.x_range), "area_m2": round(self.area_m2, 4),
                "mean": self.mean, "min": self.min, "max": self.max,
                "within_10pct": round(self.within_10pct, 4), "spray_time_s": round(self.spray_time_s, 3),
                "lower_bound_s": round(self.lower_bound_s, 3)}


@dataclass(frozen=True)
class Coverage:
    """A coverage simulation: thickness per surface point [m] and per-bay statistics."""

    thickness: np.ndarray
    bays: tuple[BayCoverage, ...]
    target_thickness: float
    total_time_s: float

    @property
    def efficiency(self) -> float:
        """Sum of the bays' lower bounds, each up to the spray time aimed into it, over the total time.

        A bay is credited its lower bound, or the spray time aimed into it where that is less: a
        bay the job did not spray (only the overspray of its neighbours reaches it) gets nothing,
        and one it sprayed part of gets that part. So the figure never exceeds 1 (the demo on the
        dusty scene, one perceived bay across two true ones, read 1.14 when a bay counted whole
        from half its bound).
        """
        lb = sum(min(b.lower_bound_s, b.spray_time_s) for b in self.bays)
        return lb / max(self.total_time_s, 1e-9)

    def to_json(self) -> dict:
        """The coverage.json object of ARCHITECTURE.md."""
        return {"target_thickness": self.target_thickness, "bays": [b.as_dict() for b in self.bays],
                "total_time_s": round(self.total_time_s, 3), "efficiency": round(self.efficiency, 4)}


def nozzle_poses(traj: JointTrajectory, robot: Robot, spray_only: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nozzle positions and spray axes of the samples (spray-on ones by default), and their index."""
    if tuple(traj.joint_names) != robot.joint_names:
        raise BadInput("trajectory", f"joints {list(traj.joint_names)} are not the robot's "
                       f"{list(robot.joint_names)}")
    idx = np.flatnonzero(traj.spray_on) if spray_only else np.arange(len(traj.time_from_start))
    O = np.empty((len(idx), 3))
    A = np.empty((len(idx), 3))
    for i, k in enumerate(idx):
        T = robot.T_base_frame(traj.positions[k])
        O[i], A[i] = T[:3, 3], T[:3, 2]
    return O, A, idx


def deposit(points: np.ndarray, normals: np.ndarray, O: np.ndarray, A: np.ndarray, dt: float,
            flow_rate_m3_s: float, rebound: float, sigma_ref: float, standoff: float,
            reach_sigmas: float = 4.0, chunk: int = 2000,
            on_progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """Thickness [m] at ``points`` from nozzle samples ``O``, ``A`` each held for ``dt`` [s]."""
    P = np.asarray(points, float)
    N = np.asarray(normals, float)
    if P.ndim != 2 or P.shape[1] != 3 or N.shape != P.shape:
        raise BadInput("surface", f"points and normals must be (M, 3), got {P.shape}, {N.shape}")
    tree = cKDTree(P)
    out = np.zeros(len(P))
    q = (1 - rebound) * flow_rate_m3_s * dt
    # The footprint grows with distance: reach at the surface the axis actually meets.
    for c0 in range(0, len(O), chunk):
        o, a = O[c0:c0 + chunk], A[c0:c0 + chunk]
        # where the axis meets the surface: nearest point to the expected hit, then its depth
        _, nn = tree.query(o + standoff * a)
        d_hit = np.maximum(np.einsum("ij,ij->i", P[nn] - o, a), 1e-3)
        radius = reach_sigmas * sigma_ref * d_hit / standoff
        balls = tree.query_ball_point(o + d_hit[:, None] * a, radius)
        lens = np.fromiter((len(b) for b in balls), int, len(balls))
        if lens.sum() == 0:
            continue
        cols = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls if len(b)])
        rows = np.repeat(np.arange(len(balls)), lens)
        v = P[cols] - o[rows]
        d = np.einsum("ij,ij->i", v, a[rows])
        ok = d > 0
        r2 = np.einsum("ij,ij->i", v, v) - d * d
        sig = sigma_ref * np.maximum(d, 1e-6) / standoff
        cos_t = -np.einsum("ij,ij->i", N[cols], v) / np.maximum(np.linalg.norm(v, axis=1), 1e-12)
        rate = np.exp(-np.maximum(r2, 0) / (2 * sig * sig)) / (2 * np.pi * sig * sig) * np.maximum(cos_t, 0)
        np.add.at(out, cols[ok], q * rate[ok])
        if on_progress:
            on_progress(min(c0 + chunk, len(O)), len(O))
    return out


def point_areas(points: np.ndarray, normals: np.ndarray, k: int = 20, max_edge: float = 0.5,
                on_progress: Callable[[int, int], None] | None = None, tile: float = 1.0) -> np.ndarray:
    """The surface area each point of a cloud stands for [m^2].

    The cloud is cut into cubes of ``tile`` [m]. Each cube's points, with those within
    ``max_edge`` around it that face the same way (normals of either sign), are laid into the
    cube's mean tangent plane and triangulated (Delaunay) once; the triangles keep their
    corners' 3-D positions. Each point takes its
    Voronoi part of each triangle it is a corner of (Meyer et al.'s mixed area: a quarter or a
    half of an obtuse one), seen in its own tangent plane (its normal), so that on a regular
    grid it takes exactly its cell whichever way a square's diagonal falls, and nothing of a
    triangle with an edge over ``max_edge`` [m] (a gap in the scan: rock no point stands for).
    A point whose normal is more than 60 deg off its cube's (a fold: a duct, a corner) or
    whose cube holds too few points to triangulate is done alone, from its ``k`` nearest
    neighbours in its own tangent plane, as every point was until the nineteenth session (about
    5 times slower on a real roadway map, 12 times on the demo's rock; and, sampled at random,
    a cylinder of 4.5 m radius read 1.4 % under its area where the cubes read 0.05 % under).
    On a LiDAR cloud, dense along its rings and sparse across them, a global spacing is not: the
    median neighbour spacing squared, used until the eighteenth session, gave a real mine
    roadway's 1 m bay 5.67 m^2 where this gives 12.59 and the planner's fitted profile 14.5.
    """
    P = np.asarray(points, float)
    n = np.asarray(normals, float)
    if P.ndim != 2 or P.shape[1] != 3 or n.shape != P.shape or len(P) < 4:
        raise BadInput("surface", f"points and normals must be (M, 3) with M >= 4, got {P.shape}, {n.shape}")
    if not (tile > 0 and max_edge > 0):
        raise BadInput("point_areas", f"tile and max_edge must be > 0, got {tile}, {max_edge}")
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    tree = cKDTree(P)
    out = np.zeros(len(P))
    alone = np.zeros(len(P), bool)
    is_core = np.zeros(len(P), bool)
    cell = np.floor((P - P.min(axis=0)) / tile).astype(np.int64)
    _, cube, counts = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
    cube = cube.ravel()
    order = np.argsort(cube, kind="stable")
    starts = np.r_[0, np.cumsum(counts)]
    done = 0
    for c in range(len(counts)):
        core = order[starts[c]:starts[c + 1]]
        if len(core) >= 3:
            m = np.linalg.eigh(n[core].T @ n[core])[1][:, -1]  # the main direction, either sign
            m = (n[core] * np.where(n[core] @ m < 0, -1.0, 1.0)[:, None]).sum(axis=0)  # their mean
            m /= max(float(np.linalg.norm(m)), 1e-12)
            facing = np.abs(n[core] @ m) >= 0.5
            alone[core[~facing]] = True
            if not _cube_parts(P, n, tree, core[facing], m, max_edge, is_core, out):
                alone[core[facing]] = True
        else:
            alone[core] = True
        done += counts[c] - int(alone[order[starts[c]:starts[c + 1]]].sum())  # those alone come last
        if on_progress:
            on_progress(done, len(P))
    idx_alone = np.flatnonzero(alone)
    for a in range(0, len(idx_alone), 2000):
        part = idx_alone[a:a + 2000]
        out[part] = _point_areas_alone(P, n, tree, part, k, max_edge)
        done += len(part)
        if on_progress:
            on_progress(done, len(P))
    return out


def _cube_parts(P: np.ndarray, n: np.ndarray, tree: cKDTree, core: np.ndarray, m: np.ndarray, max_edge: float,
                is_core: np.ndarray, out: np.ndarray) -> bool:
    """Add to ``out`` the areas of the points ``core``, which face about ``m``.

    One Delaunay triangulation in the plane of ``m``, of them and of the points within
    ``max_edge`` around them that face the same way. False where they cannot be triangulated
    (too few, in a line).
    """
    from scipy.spatial import Delaunay, QhullError

    if len(core) == 0:
        return True
    lo, hi = P[core].min(axis=0) - max_edge, P[core].max(axis=0) + max_edge
    near = np.asarray(tree.query_ball_point(0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))), int)
    near = near[np.all((P[near] >= lo) & (P[near] <= hi), axis=1) & (np.abs(n[near] @ m) >= 0.3)]
    if len(near) < 3:
        return False
    u, v = _tangent_basis(m)
    try:
        tri = near[Delaunay(np.c_[P[near] @ u, P[near] @ v]).simplices]
    except QhullError:  # the points in a line
        return False
    is_core[core] = True
    tri = tri[is_core[tri].any(axis=1)]
    for j in range(3):  # each corner in turn as the point
        p, q, r = tri[:, j], tri[:, (j + 1) % 3], tri[:, (j + 2) % 3]
        sel = is_core[p]
        p, q, r = p[sel], q[sel], r[sel]
        Qv, Rv = P[q] - P[p], P[r] - P[p]
        # seen in the corner's own tangent plane; edges judged in 3-D
        Qt = Qv - np.einsum("ij,ij->i", Qv, n[p])[:, None] * n[p]
        Rt = Rv - np.einsum("ij,ij->i", Rv, n[p])[:, None] * n[p]
        np.add.at(out, p, _mixed_parts(Qt, Rt, max_edge, edges=(Qv, Rv)))
    is_core[core] = False
    return True


def _mixed_parts(Q: np.ndarray, R: np.ndarray, max_edge: float,
                 edges: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """A corner's mixed-area part of each triangle (0, Q, R) [m^2].

    Q and R are the triangle's two other corners relative to it (rows, any dimension); a
    triangle with an edge over ``max_edge`` gives nothing, its edges judged on ``edges`` (the
    corners before projection) where given, else on Q and R.
    """
    qq, rr, qr = np.einsum("ij,ij->i", Q, Q), np.einsum("ij,ij->i", R, R), np.einsum("ij,ij->i", Q, R)
    Qe, Re = edges if edges is not None else (Q, R)
    long_edge = np.maximum.reduce([np.einsum("ij,ij->i", Qe, Qe), np.einsum("ij,ij->i", Re, Re),
                                   np.einsum("ij,ij->i", Re - Qe, Re - Qe)]) > max_edge ** 2
    area = 0.5 * np.sqrt(np.maximum(qq * rr - qr ** 2, 0.0))
    dot_q, dot_r = qq - qr, rr - qr  # the angles at Q and at R: (0 - Q) . (R - Q), (0 - R) . (Q - R)
    with np.errstate(divide="ignore", invalid="ignore"):
        vor = (rr * dot_q + qq * dot_r) / (8 * 2 * area)  # cot = dot / (2 area)
    part = np.where(qr < 0, area / 2, np.where((dot_q < 0) | (dot_r < 0), area / 4, vor))
    return np.where(long_edge | (area <= 1e-15), 0.0, part)


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors at right angles to each other and to the unit vector n."""
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _point_areas_alone(P: np.ndarray, n: np.ndarray, tree: cKDTree, which: np.ndarray, k: int,
                       max_edge: float) -> np.ndarray:
    """``point_areas`` of the points ``which``, each from its own ``k`` nearest neighbours."""
    from scipy.spatial import Delaunay, QhullError

    _, idx = tree.query(P[which], k=min(k + 1, len(P)))  # sorted: the point itself first
    out = np.zeros(len(which))
    for j, i in enumerate(which):
        u, v = _tangent_basis(n[i])
        V = P[idx[j]] - P[i]  # idx[j][0] is the point itself
        Q = np.c_[V @ u, V @ v]
        spread = np.linalg.svd(Q - Q.mean(axis=0), compute_uv=False)
        if spread[1] < 0.25 * spread[0] and k < len(P) - 1:
            # neighbours along one line (a scan ring much denser than the rings are apart):
            # four times as many reach the rings beside it
            V = P[tree.query(P[i], k=min(4 * k + 1, len(P)))[1]] - P[i]
            Q = np.c_[V @ u, V @ v]
        try:
            tri = Delaunay(Q)
        except QhullError:  # its neighbours in a line: no area to share
            continue
        s = tri.simplices[(tri.simplices == 0).any(axis=1)]
        s = np.where(s[:, [1]] == 0, s[:, [1, 2, 0]], np.where(s[:, [2]] == 0, s[:, [2, 0, 1]], s))  # point first
        out[j] = float(_mixed_parts(Q[s[:, 1]], Q[s[:, 2]], max_edge).sum())  # the point itself is Q[0] = 0
    return out


def bay_share(x: np.ndarray, x0: float, x1: float, tol: float = 1e-6) -> np.ndarray:
    """Share of each surface point's area that lies in the bay x0 <= x <= x1.

    A point on a bay boundary (within ``tol``) stands for a cell that straddles it: half of
    it belongs to each side, so that neighbouring bays do not both count it.
    """
    x = np.asarray(x, float)
    share = ((x >= x0 - tol) & (x <= x1 + tol)).astype(float)
    share[(np.abs(x - x0) <= tol) | (np.abs(x - x1) <= tol)] = 0.5
    return share


def simulate_coverage(traj: JointTrajectory, robot: Robot, points: np.ndarray, normals: np.ndarray,
                      areas: np.ndarray, bays: Sequence[tuple[float, float]] | None = None,
                      target_thickness: float | None = None, axis: np.ndarray | None = None,
                      on_progress: Callable[[int, int], None] | None = None) -> Coverage:
    """Thickness of ``traj`` on a surface and per-bay statistics.

    Args:
        traj: the trajectory (its ``spray`` block gives Q, rebound, sigma_ref, standoff).
        robot: for the nozzle's forward kinematics.
        points, normals: (M, 3) surface in the robot's base frame, normals toward the nozzle.
        areas: (M,) surface area each point stands for [m^2].
        bays: x ranges of the bays along ``axis`` (default: the whole surface as one bay).
        target_thickness: [m] (default: the trajectory's ``spray.target_thickness``).
        axis: tunnel axis in the base frame (default x).
    """
    sp = traj.spray
    try:
        Q, reb, sig, so = (float(sp[k]) for k in ("flow_rate_m3_s", "rebound", "sigma_ref", "standoff"))
    except KeyError as e:
        raise BadInput("trajectory", f"its spray block lacks {e}") from e
    target = float(target_thickness if target_thickness is not None else sp.get("target_thickness", 0.1))
    areas = np.asarray(areas, float)
    if areas.shape != (len(points),):
        raise BadInput("areas", f"expected one area per point ({len(points)}), got {areas.shape}")
    O, A, _ = nozzle_poses(traj, robot)
    t = deposit(points, normals, O, A, traj.dt, Q, reb, sig, so, on_progress=on_progress)
    ax = np.array([1.0, 0, 0]) if axis is None else np.asarray(axis, float)
    x = np.asarray(points, float) @ ax
    if bays is None:
        bays = [(float(x.min()), float(x.max()))]
    hit_x = (O + so * A) @ ax
    out = []
    for i, (x0, x1) in enumerate(bays):
        share = bay_share(x, x0, x1)
        m = share > 0
        w = areas[m] * share[m]
        if not m.any() or w.sum() <= 0:
            out.append(BayCoverage(i, (x0, x1), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            continue
        tb = t[m]
        within = float(w[np.abs(tb - target) <= 0.1 * target].sum() / w.sum())
        spray_t = float(np.count_nonzero((hit_x >= x0) & (hit_x < x1)) * traj.dt)
        lb = float(w.sum()) * target / ((1 - reb) * Q)
        out.append(BayCoverage(i, (float(x0), float(x1)), float(w.sum()), float(np.average(tb, weights=w)),
                               float(tb.min()), float(tb.max()), within, spray_t, lb))
    return Coverage(t, tuple(out), target, traj.duration)
