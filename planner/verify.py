"""Check a trajectory independently of how it was planned.

Limits from finite differences of the samples (velocity from positions, acceleration from
velocities, jerk from accelerations, and the consistency of positions with velocities),
then the nozzle geometry of every spray-on sample against a surface (standoff along the
spray axis and angle to the surface normal), and the distance of nozzle and boom from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from kinematics.robot import Robot
from planner.clearance import Clearance
from planner.trajectory import JointTrajectory

__all__ = ["STANDOFF_TOL_M", "VerifyReport", "pose_geometry", "surface_stats", "verify"]


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify`.

    Attributes:
        ok: no violation found.
        samples: samples checked; spray_samples: spray-on samples with geometry checked.
        violations: kind -> count ("position", "velocity", "acceleration", "jerk",
            "consistency", "standoff", "angle", "keep_off", "no_surface").
        worst: kind -> worst ratio to its limit (or worst value [m] / [deg]).
        off_edge: spray-on samples aimed just past the surface's edge (within a footprint,
            2 sigma_ref: a seam overlap, below a foot), where there is no surface to judge the
            geometry against; not a violation. Farther out a sample counts as "no_surface".
        leaned: spray-on samples checked inside the trajectory's ``leaned`` intervals (the
            planner leaned there because nothing closer to the normal reaches): their angle is
            judged against the planned lean plus ``max_angle_deg``; ``worst["angle"]`` is that of
            the other samples, ``worst["angle_leaned"]`` theirs.

    """

    ok: bool
    samples: int
    spray_samples: int
    violations: dict = field(default_factory=dict)
    worst: dict = field(default_factory=dict)
    off_edge: int = 0
    leaned: int = 0

    def summary(self) -> str:
        """One line per check."""
        lines = [f"{'OK' if self.ok else 'FAILED'}: {self.samples} samples, "
                 f"{self.spray_samples} spray-on samples checked against the surface"]
        for k, v in self.worst.items():
            lines.append(f"  {k:<13} worst {v:.4g}   violations {self.violations.get(k, 0)}")
        if self.violations.get("no_surface") or self.off_edge:
            lines.append(f"  no surface    {self.violations.get('no_surface', 0)} samples; "
                         f"{self.off_edge} just past the surface's edge (not judged)")
        if self.leaned:
            lines.append(f"  leaned        {self.leaned} samples in planned leans (judged against their lean)")
        return "\n".join(lines)


def _limit_arrays(traj: JointTrajectory, robot: Robot | None) -> dict[str, np.ndarray]:
    if robot is not None:
        lim = robot.limits
        if tuple(traj.joint_names) != robot.joint_names:
            raise BadInput("trajectory", f"joint names {list(traj.joint_names)} do not match the "
                           f"robot's {list(robot.joint_names)}")
        return {"lower": lim.lower, "upper": lim.upper, "velocity": lim.velocity,
                "acceleration": lim.acceleration, "jerk": lim.jerk}
    try:
        L = [traj.limits[n] for n in traj.joint_names]
    except KeyError as e:
        raise BadInput("trajectory", f"no limits for joint {e} in the file and no robot given") from e
    return {"lower": np.array([v["position"][0] for v in L]), "upper": np.array([v["position"][1] for v in L]),
            "velocity": np.array([v["velocity"] for v in L]),
            "acceleration": np.array([v["acceleration"] for v in L]),
            "jerk": np.array([v["jerk"] for v in L])}


STANDOFF_TOL_M = 0.05  # the standoff band a spray-on sample is judged within, +- [m] (issue 7)


def verify(traj: JointTrajectory, robot: Robot | None = None, surface_points: np.ndarray | None = None,
           surface_normals: np.ndarray | None = None, standoff: float | None = None,
           standoff_tol: float = STANDOFF_TOL_M, max_angle_deg: float = 10.0, keep_off: float = 0.3,
           rel_tol: float = 1e-3, geometry_stride: int = 1, clearance_every: float = 0.1,
           keep_off_points: np.ndarray | None = None) -> VerifyReport:
    """Verify ``traj``.

    Args:
        traj: the trajectory; robot: its robot (for FK and limits; default: the file's limits
            and no geometry checks).
        surface_points, surface_normals: (N, 3) surface in the robot's base frame, normals
            toward the nozzle (estimated from neighbours when omitted).
        standoff: expected standoff [m] (default: the trajectory's ``spray.standoff``).
        standoff_tol: allowed standoff error [m]; max_angle_deg: allowed angle [deg].
        keep_off: least distance of the nozzle and the moving links' collision shapes from
            the surface [m].
        keep_off_points: (K, 3) the cloud the keep-off is checked against (default: the
            surface): a whole scan where the nozzle is judged on the part it sprays.
        rel_tol: relative slack on the rate limits for finite-difference round-off.
        geometry_stride: check geometry at every k-th sample.
        clearance_every: check the clearance every this many seconds [s].

    """
    lim = _limit_arrays(traj, robot)
    q, qd, qdd, dt = traj.positions, traj.velocities, traj.accelerations, traj.dt
    viol: dict[str, int] = {}
    worst: dict[str, float] = {}
    slack = 1 + rel_tol

    def record(kind: str, ratio: np.ndarray) -> None:
        worst[kind] = float(np.max(ratio)) if ratio.size else 0.0
        viol[kind] = int(np.count_nonzero(ratio > slack))

    span = np.maximum(lim["upper"] - lim["lower"], 1e-9)
    out = np.maximum(lim["lower"] - q, q - lim["upper"]) / span
    worst["position"] = float(out.max())
    viol["position"] = int(np.count_nonzero(out > 1e-9))
    record("velocity", np.abs(np.diff(q, axis=0) / dt) / lim["velocity"])
    record("acceleration", np.abs(np.diff(qd, axis=0) / dt) / lim["acceleration"])
    record("jerk", np.abs(np.diff(qdd, axis=0) / dt) / lim["jerk"])
    # Positions must follow from the velocities (trapezoid rule, tolerance of the rule's error).
    pred = q[:-1] + 0.5 * (qd[:-1] + qd[1:]) * dt
    err = np.abs(pred - q[1:]) / np.maximum(lim["jerk"] * dt**3, 1e-12)
    record("consistency", err / 10.0)
    spray_idx = np.flatnonzero(traj.spray_on)[::max(int(geometry_stride), 1)]
    checked = 0
    off_edge = 0
    leaned_n = 0
    if robot is not None and surface_points is not None and len(spray_idx):
        P = np.asarray(surface_points, float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 10:
            raise BadInput("surface", f"expected (N >= 10, 3) points, got {P.shape}")
        tree = cKDTree(P)
        if surface_normals is None:
            _, nn = tree.query(P, k=min(12, len(P)))
            C = P[nn] - P[nn].mean(axis=1, keepdims=True)
            _, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", C, C))
            Nrm = vec[:, :, 0]
        else:
            Nrm = np.asarray(surface_normals, float)
        so = float(standoff if standoff is not None else traj.spray.get("standoff", 1.5))
        sigma = float(traj.spray.get("sigma_ref", 0.15))
        spacing, full = surface_stats(tree, P, sigma)  # full: points a footprint holds inside the surface
        so_err_l, ang_l, judged_l, no_hit, off_edge = [], [], [], 0, 0
        for c0 in range(0, len(spray_idx), 4000):  # in chunks: bounded memory on long jobs
            so_err, ang, miss, edge, judged = _geometry(robot, q, spray_idx[c0:c0 + 4000], tree, P, Nrm, so,
                                                        sigma, spacing, full)
            so_err_l.append(so_err)
            ang_l.append(ang)
            judged_l.append(spray_idx[c0:c0 + 4000][judged])
            no_hit += miss
            off_edge += edge
        so_err_a, ang_a = np.concatenate(so_err_l), np.concatenate(ang_l)
        lean = planned_lean(traj.leaned, traj.dt, np.concatenate(judged_l))
        worst["standoff"] = float(so_err_a.max()) if len(so_err_a) else 0.0
        viol["standoff"] = int(np.count_nonzero(so_err_a > standoff_tol))
        plain = lean == 0
        worst["angle"] = float(ang_a[plain].max()) if plain.any() else 0.0
        if not plain.all():
            worst["angle_leaned"] = float(ang_a[~plain].max())
        leaned_n = int(np.count_nonzero(~plain))
        viol["angle"] = int(np.count_nonzero(ang_a > max_angle_deg + lean + 1e-6))
        viol["no_surface"] = int(no_hit)
        checked = int(len(so_err_a))
        # Keep-off: nozzle and the moving links' collision shapes, every clearance_every seconds.
        K = P if keep_off_points is None else np.asarray(keep_off_points, float).reshape(-1, 3)
        cl = Clearance(robot, K, cap=keep_off + 0.2)  # clearances beyond keep_off + 0.2 m read as that
        qs = q[:: max(int(round(clearance_every / dt)), 1)]
        clear = np.concatenate([cl.of(qs[c0:c0 + 500])[0] for c0 in range(0, len(qs), 500)])
        worst["keep_off"] = float(clear.min())
        viol["keep_off"] = int(np.count_nonzero(clear < keep_off))
    ok = all(v == 0 for v in viol.values())
    return VerifyReport(ok, len(q), checked, viol, worst, off_edge, leaned_n)


def planned_lean(leaned: Sequence[tuple[float, float, float]], dt: float, idx: np.ndarray) -> np.ndarray:
    """The planned lean [deg] at samples ``idx`` (0 outside the ``leaned`` (start, end, deg) intervals)."""
    lean = np.zeros(len(idx))
    t = np.asarray(idx) * dt
    for a, b, deg in leaned:
        m = (t >= a - 0.5 * dt) & (t <= b + 0.5 * dt)
        lean[m] = np.maximum(lean[m], deg)
    return lean


def surface_stats(tree: cKDTree, P: np.ndarray, sigma: float) -> tuple[float, float]:
    """(point spacing [m], points a footprint holds inside the surface) of a surface cloud."""
    probe = P[:: max(len(P) // 500, 1)]
    spacing = float(np.median(tree.query(probe, k=2)[0][:, 1]))
    full = float(np.median([len(b) for b in tree.query_ball_point(probe, 2 * sigma)]))
    return spacing, full


def pose_geometry(o: np.ndarray, a: np.ndarray, tree: cKDTree, P: np.ndarray, Nrm: np.ndarray, so: float,
                  sigma: float, spacing: float, full: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standoff error [m], angle [deg] and status of nozzle poses (origins ``o``, axes ``a``).

    Status 0: judged; 1: aimed at or just past the surface's edge (a footprint less than half
    on the surface, whose plane the edge's few points do not give, or a miss within a
    footprint of it): not judged; 2: meets no surface. Error and angle are NaN where not judged.
    """
    # The hit: of the surface points near the expected hit, the one nearest the axis.
    kq = min(32, len(P))
    _, nn = tree.query(o + so * a, k=kq)
    nn = nn.reshape(len(o), -1)
    V = P[nn] - o[:, None, :]
    axial = np.einsum("nkj,nj->nk", V, a)
    perp = np.linalg.norm(V - axial[..., None] * a[:, None, :], axis=2)
    j = np.argmin(perp, axis=1)
    rows = np.arange(len(o))
    hit_ok = perp[rows, j] <= max(3 * spacing, 0.05)
    # A jet may aim just past the surface's edge (over a seam, below a foot): within a
    # footprint (2 sigma_ref) of the edge that is planned; farther out it meets no surface.
    status = np.where(perp[rows, j] <= max(3 * spacing, 0.05, 2 * sigma), 1, 2)
    hit = nn[rows, j]
    # The surface the jet meets is the footprint's mean plane (points within 2 sigma_ref of
    # the hit, those facing the footprint's way): rock roughness below the footprint does not
    # count as standoff error.
    ball = tree.query_ball_point(P[hit[hit_ok]], 2 * sigma)
    lens = np.fromiter((len(b) for b in ball), int, len(ball))
    on = lens >= 0.5 * full
    judged = np.flatnonzero(hit_ok)[on]
    status[judged] = 0
    m_mean = np.zeros((len(judged), 3))
    n_mean = np.zeros((len(judged), 3))
    a_ok, o_ok = a[judged], o[judged]
    if len(judged):
        members = np.concatenate([b for b, k in zip(ball, on, strict=True) if k]).astype(int)
        m_mean, n_mean = _footprint_planes(P, Nrm, members, lens[on])
        # Then the footprint about where the axis meets that plane, not about one rock point
        # (on a sparse cloud the point nearest the axis may lie 20 cm off it). Real mine
        # section: 5.3 / 3.9 % of the spray samples off the band / over 10 deg without this
        # step, 4.2 / 3.2 % with it; a second step gave 4.0 / 3.1 %.
        n_mean = n_mean * np.sign(np.einsum("nj,nj->n", n_mean, -a_ok))[:, None]
        cos = np.maximum(np.einsum("nj,nj->n", n_mean, -a_ok), 0.2)
        t = np.clip(np.einsum("nj,nj->n", n_mean, o_ok - m_mean) / cos, 0.5 * so, 1.5 * so)
        b2 = tree.query_ball_point(o_ok + t[:, None] * a_ok, 2 * sigma)
        l2 = np.fromiter((len(b) for b in b2), int, len(b2))
        keep = l2 >= 3
        if keep.any():
            mem2 = np.concatenate([b for b, k in zip(b2, keep, strict=True) if k]).astype(int)
            m_mean[keep], n_mean[keep] = _footprint_planes(P, Nrm, mem2, l2[keep])
    facing = np.sign(np.einsum("nj,nj->n", n_mean, -a_ok))
    n_mean = n_mean * facing[:, None]
    cosang = np.clip(np.einsum("nj,nj->n", n_mean, -a_ok), -1, 1)
    err = np.full(len(o), np.nan)
    ang = np.full(len(o), np.nan)
    ang[judged] = np.degrees(np.arccos(cosang))
    dist_plane = np.einsum("nj,nj->n", n_mean, o_ok - m_mean)  # nozzle height over the plane
    err[judged] = np.abs(dist_plane / np.maximum(cosang, 1e-6) - so)
    return err, ang, status


_FACING_COS = 0.5  # a footprint point whose normal is over 60 deg off the footprint's takes no part


def _footprint_planes(P: np.ndarray, Nrm: np.ndarray, members: np.ndarray, lens: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Mean point and unit normal of each footprint's surface (``lens`` consecutive ``members`` each).

    The footprint's direction is the principal axis of its points' normals (their signs do
    not matter); the points whose normal lies over 60 deg off it (rock facets, debris, cables,
    normals of a scan line's own plane) take no part in the plane: on the real mine section's
    rough feet a plain mean of every normal there tilted the plane up to 85 deg.
    """
    starts = np.r_[0, np.cumsum(lens)[:-1]]
    seg = np.repeat(np.arange(len(lens)), lens)
    Nm = Nrm[members]
    S = np.add.reduceat(Nm[:, :, None] * Nm[:, None, :], starts, axis=0)
    d = np.linalg.eigh(S)[1][:, :, 2]
    c = np.einsum("kj,kj->k", Nm, d[seg])
    w = (np.abs(c) >= _FACING_COS).astype(float)
    W = np.maximum(np.add.reduceat(w, starts), 1e-12)
    m = np.add.reduceat(w[:, None] * P[members], starts, axis=0) / W[:, None]
    n = np.add.reduceat((w * np.sign(c))[:, None] * Nm, starts, axis=0)
    return m, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _geometry(robot: Robot, q: np.ndarray, idx: np.ndarray, tree: cKDTree, P: np.ndarray, Nrm: np.ndarray,
              so: float, sigma: float, spacing: float, full: float
              ) -> tuple[np.ndarray, np.ndarray, int, int, np.ndarray]:
    """Standoff errors [m] and angles [deg] of the spray samples ``idx`` that meet the surface.

    Also returns how many met no surface, how many aimed at or just past its edge
    (``pose_geometry``), and the positions in ``idx`` of the judged samples.
    """
    Ts = np.array([robot.T_base_frame(q[k]) for k in idx])
    err, ang, status = pose_geometry(Ts[:, :3, 3], Ts[:, :3, 2], tree, P, Nrm, so, sigma, spacing, full)
    ok = np.flatnonzero(status == 0)
    return err[ok], ang[ok], int(np.count_nonzero(status == 2)), int(np.count_nonzero(status == 1)), ok
