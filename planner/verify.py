"""Check a trajectory independently of how it was planned.

Limits from finite differences of the samples (velocity from positions, acceleration from
velocities, jerk from accelerations, and the consistency of positions with velocities),
then the nozzle geometry of every spray-on sample against a surface (standoff along the
spray axis and angle to the surface normal), and the distance of nozzle and boom from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from kinematics.robot import Robot
from planner.trajectory import JointTrajectory

__all__ = ["VerifyReport", "verify"]


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify`.

    Attributes:
        ok: no violation found.
        samples: samples checked; spray_samples: spray-on samples with geometry checked.
        violations: kind -> count ("position", "velocity", "acceleration", "jerk",
            "consistency", "standoff", "angle", "keep_off", "no_surface").
        worst: kind -> worst ratio to its limit (or worst value [m] / [deg]).

    """

    ok: bool
    samples: int
    spray_samples: int
    violations: dict = field(default_factory=dict)
    worst: dict = field(default_factory=dict)

    def summary(self) -> str:
        """One line per check."""
        lines = [f"{'OK' if self.ok else 'FAILED'}: {self.samples} samples, "
                 f"{self.spray_samples} spray-on samples checked against the surface"]
        for k, v in self.worst.items():
            lines.append(f"  {k:<13} worst {v:.4g}   violations {self.violations.get(k, 0)}")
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


def verify(traj: JointTrajectory, robot: Robot | None = None, surface_points: np.ndarray | None = None,
           surface_normals: np.ndarray | None = None, standoff: float | None = None,
           standoff_tol: float = 0.05, max_angle_deg: float = 10.0, keep_off: float = 0.3,
           rel_tol: float = 1e-3, geometry_stride: int = 1) -> VerifyReport:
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
        rel_tol: relative slack on the rate limits for finite-difference round-off.
        geometry_stride: check geometry at every k-th sample.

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
        spacing = float(np.median(tree.query(P[:: max(len(P) // 500, 1)], k=2)[0][:, 1]))
        # Nozzle poses of the spray-on samples.
        Ts = np.array([robot.T_base_frame(q[k]) for k in spray_idx])
        o, a = Ts[:, :3, 3], Ts[:, :3, 2]
        # The hit: of the surface points near the expected hit, the one nearest the axis.
        kq = min(32, len(P))
        _, nn = tree.query(o + so * a, k=kq)
        V = P[nn] - o[:, None, :]
        axial = np.einsum("nkj,nj->nk", V, a)
        perp = np.linalg.norm(V - axial[..., None] * a[:, None, :], axis=2)
        j = np.argmin(perp, axis=1)
        rows = np.arange(len(spray_idx))
        hit_ok = perp[rows, j] <= max(3 * spacing, 0.05)
        hit = nn[rows, j]
        so_err_a = np.abs(axial[rows, j] - so)[hit_ok]
        # The surface normal the spray meets: the mean over the footprint (sigma_ref).
        ball = tree.query_ball_point(P[hit[hit_ok]], sigma)
        n_mean = np.array([Nrm[b].mean(axis=0) for b in ball]) if len(ball) else np.zeros((0, 3))
        n_mean /= np.maximum(np.linalg.norm(n_mean, axis=1, keepdims=True), 1e-12)
        a_ok = a[hit_ok]
        facing = np.sign(np.einsum("nj,nj->n", n_mean, -a_ok))
        cosang = np.clip(np.einsum("nj,nj->n", n_mean * facing[:, None], -a_ok), -1, 1)
        ang_a = np.degrees(np.arccos(cosang))
        worst["standoff"] = float(so_err_a.max()) if len(so_err_a) else 0.0
        viol["standoff"] = int(np.count_nonzero(so_err_a > standoff_tol))
        worst["angle"] = float(ang_a.max()) if len(ang_a) else 0.0
        viol["angle"] = int(np.count_nonzero(ang_a > max_angle_deg + 1e-6))
        viol["no_surface"] = int(np.count_nonzero(~hit_ok))
        checked = int(np.count_nonzero(hit_ok))
        # Keep-off: nozzle and the moving links' collision shapes, every 0.1 s.
        moving = _moving_links(robot)
        shapes = [sh for sh in robot.collision_shapes() if sh[0] in moving]
        frames = [robot.tool] + [sh[0] for sh in shapes]
        local_pts, local_rad, owner = [np.zeros((1, 3))], [np.zeros(1)], [0]
        for i, (_, T_ls, kind, size) in enumerate(shapes, 1):
            if kind == "cylinder":
                r, length = size
                z = np.linspace(-length / 2, length / 2, max(int(length / 0.1), 2))
                loc = np.c_[np.zeros_like(z), np.zeros_like(z), z]
            else:
                r = float(np.sort(size)[1] / 2)
                ax = int(np.argmax(size))
                z = np.linspace(-size[ax] / 2, size[ax] / 2, max(int(size[ax] / 0.1), 2))
                loc = np.zeros((len(z), 3))
                loc[:, ax] = z
            local_pts.append(loc @ T_ls[:3, :3].T + T_ls[:3, 3])
            local_rad.append(np.full(len(z), r))
            owner.append(i)
        rad = np.concatenate(local_rad)
        world = []
        for k in range(0, len(q), max(int(round(0.1 / dt)), 1)):
            Tf = robot.T_base_frames(q[k], frames)
            world.extend(lp @ Tf[i][:3, :3].T + Tf[i][:3, 3] for lp, i in zip(local_pts, owner, strict=True))
        W = np.concatenate(world)
        # Far points are not searched to the end: only clearances under keep_off matter,
        # and the reported worst is capped at keep_off + 1 m.
        cap = keep_off + float(rad.max()) + 1.0
        dist, _ = tree.query(W, distance_upper_bound=cap)
        clearance = np.minimum(dist, cap) - np.tile(rad, len(W) // len(rad))
        worst["keep_off"] = float(clearance.min())
        viol["keep_off"] = int(np.count_nonzero(clearance < keep_off))
    ok = all(v == 0 for v in viol.values())
    return VerifyReport(ok, len(q), checked, viol, worst)


def _moving_links(robot: Robot) -> set[str]:
    """Links that move with some joint (children of the first movable joint, transitively)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(robot.xml)
    children: dict[str, list[str]] = {}
    first = None
    for j in root.iter("joint"):
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        children.setdefault(parent, []).append(child)
        if first is None and j.get("type") in ("revolute", "prismatic", "continuous"):
            first = child
    out, stack = set(), [first] if first else []
    while stack:
        link = stack.pop()
        out.add(link)
        stack.extend(children.get(link, []))
    return out
