"""The main job, stage by stage: simulate, perceive, plan, verify, coverage, closed loop.

``run_demo`` writes a run folder (ARCHITECTURE.md: spray_areas.json, trajectory.json,
coverage.json, metrics.json, thickness.ply, report.html) and returns the metrics.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from kinematics.errors import SprayplanError

RESCAN_MATCH_M = 0.1  # a bay perceived again is the same bay when both arch planes lie this close
RIG_MOVE_MIN_M2 = 0.5  # [m^2] of the bays left unreachable before the rig moves to where the plan says they reach
RIG_MOVE_GAIN = 0.5  # the move is made only if it leaves at most this share of that unreachable
PATCH_MIN_GAIN = 0.02  # a touch-up of measured thin patches is kept when it lifts the measured share this much
RESCAN_NEAR_M = 1.0  # [m] a patch of the first selection this near one left unmeasured needs no view of its own
# The second scan's thickness on the perceived bays (5 cm voxels): the normal line from this many
# neighbours, about 0.5 m across (the footprint's scale). With the thickness tool's 100 (0.28 m)
# rough rock tilted it: large_overbreak's bays read 2.5-3.4 mm thin (docs/planner.md, step 3).
THICKNESS_K_NORMAL = 300

__all__ = ["areas_against_truth", "bays_along_axis", "rock_surface", "run_demo", "shifted_areas",
           "thickness_unmeasured", "touch_up_areas"]


def rock_surface(tunnel, T_base_world: np.ndarray, mesh_normals: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The simulator's rock (or sprayed) surface in base_link: points, normals, area per point.

    Areas: ``Tunnel.rock_areas`` (until the eleventh session the design line's cells, which
    left overbroken rock's extra area out of the bays' lower bounds: on large_overbreak the
    model's thickness over them held 91.8 % of the volume sprayed, 95.8 % over these).

    Normals: the design line's (what the deposition model takes: the simulator lays and the
    second scan measures shotcrete along them), or with ``mesh_normals`` the rock's own (what
    the nozzle is judged against).
    """
    P = tunnel.rock_points.reshape(-1, 3)
    N = (tunnel.rock_mesh_normals if mesh_normals else tunnel.rock_normals).reshape(-1, 3)
    A = tunnel.rock_areas.reshape(-1)
    R, t = T_base_world[:3, :3], T_base_world[:3, 3]
    return P @ R.T + t, N @ R.T, A


def bays_along_axis(bays, T_base_world: np.ndarray) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The tunnel axis in base_link, and the simulator's bays (world x ranges) as ranges along it.

    A rig turned on its carrier (large_overbreak: 0.02 rad) sees each arch plane at a slant to
    its own x: bays cut on base x took 9 cm of rock beyond the arch at one wall and left 9 cm of
    the bay at the other. Along the axis, x_world = x0 is one value for every point of the plane.
    """
    axis = T_base_world[:3, :3] @ np.array([1.0, 0.0, 0.0])
    return axis, [tuple(float(axis @ (T_base_world @ [x, 0.0, 0.0, 1.0])[:3]) for x in (x0, x1))
                  for x0, x1 in bays]


def thickness_unmeasured(areas, measured: np.ndarray, params, cell: float = 0.1) -> list[dict]:
    """Per bay, the rock the thickness check has no reading of: ``area``, ``area_m2``, ``z_range``.

    ``measured``: the thickness at every point of the areas, in order (NaN where the second scan
    gives none). The look-again's test of what the first scan left unmeasured
    (``planner.rescan.unobserved_cells``) over the bay's rock between its flange faces, with the
    points that have a reading as the measuring ones: a ``cell`` square of the bay's own (x, s)
    surface is unmeasured where fewer than 3 of them lie within 2 sigma_ref. That is rock behind
    an obstacle or unseen from every capture: neither the touch-up nor this report knows its
    thickness. (The strips under the flanges are
    the seam passes' part: no scan sees them.) ``z_range`` is null where all is measured.
    """
    from planner.plan import _arch_coordinates
    from planner.rescan import unobserved_cells
    from planner.surface import fit_surface

    out, i0 = [], 0
    for a in areas:
        m = np.asarray(measured[i0:i0 + len(a.points)], float)
        i0 += len(a.points)
        surf = fit_surface(a.points, a.normals, a.arch_planes)
        c0, c1 = _arch_coordinates(a, surf)
        ax = (c0 + params.overrun, c1 - params.overrun)
        P, _, none = unobserved_cells(a, surf, ax, params, cell, measuring=a.points[np.isfinite(m)],
                                      over_arches=False)
        z = P[none, 2]
        # the cells' share of the rock between the flange faces (whole cells overhang its edges)
        m2 = float(none.mean()) * (ax[1] - ax[0]) * surf.profile_length if len(none) else 0.0
        out.append({"area": int(a.id), "area_m2": round(m2, 3),
                    "z_range": [round(float(z.min()), 2), round(float(z.max()), 2)] if len(z) else None})
    return out


def touch_up_areas(points: np.ndarray, normals: np.ndarray, measured: np.ndarray, target: float,
                   bays: list[tuple[float, float]], min_area: float = 0.3, cell: float = 0.1) -> tuple[list, float]:
    """Spray areas of the patches measured under 90 % of the target, and the deficit they need.

    Per bay, the points are mapped to (x, s) on the bay's own surface fit and binned on a
    ``cell`` grid; connected thin cells form a patch, and a patch of at least ``min_area``
    [m^2] becomes an area (its points, bounded by planes at its x extent). Scattered thin
    points (the LiDAR's noise is as large as the +-10 % band) make no patch. Returns the areas
    and the median deficit [m] over them.
    """
    from scipy import ndimage

    from perception.area import SprayArea
    from planner.surface import fit_surface

    under = np.isfinite(measured) & (measured < 0.9 * target)
    areas = []
    deficits = []
    for x0, x1 in bays:
        m = (points[:, 0] >= x0) & (points[:, 0] <= x1)
        if m.sum() < 50 or not (under & m).any():
            continue
        idx = np.flatnonzero(m)
        planes = np.array([[1.0, 0, 0, -x0], [1.0, 0, 0, -x1]])
        try:
            surf = fit_surface(points[idx], normals[idx], planes)
        except SprayplanError:
            continue
        gx = np.floor((surf.x_of_point - surf.x_of_point.min()) / cell).astype(int)
        gs = np.floor(surf.s_of_point / cell).astype(int)
        grid_n = np.zeros((gx.max() + 1, gs.max() + 1))
        grid_u = np.zeros_like(grid_n)
        np.add.at(grid_n, (gx, gs), 1)
        np.add.at(grid_u, (gx, gs), under[idx])
        thin = (grid_n > 0) & (grid_u > 0.5 * grid_n)
        labels, n = ndimage.label(thin, structure=np.ones((3, 3)))
        for k in range(1, n + 1):
            comp = labels == k
            if comp.sum() * cell * cell < min_area:
                continue
            near = ndimage.binary_dilation(comp)[gx, gs]
            sel = idx[near]
            xs = points[sel, 0]
            a, b = float(xs.min()), float(xs.max())
            if b - a < cell or len(sel) < 30:
                continue
            pl = np.array([[1.0, 0, 0, -a], [1.0, 0, 0, -b]])
            areas.append(SprayArea(len(areas), points[sel], normals[sel], (a, b), pl, 1.0))
            deficits.append(target - measured[idx[comp[gx, gs] & under[idx]]])
    deficit = float(np.median(np.concatenate(deficits))) if deficits else 0.0
    return areas, deficit


def shifted_areas(areas, shift: float) -> list:
    """``areas`` as a rig moved ``shift`` [m] along its own x sees them (points move by -shift)."""
    from perception.area import SprayArea

    d = np.array([shift, 0.0, 0.0])
    out = []
    for a in areas:
        planes = np.array(a.arch_planes, dtype=float)
        planes[:, 3] += planes[:, :3] @ d  # n . (p' + d) + c = 0
        out.append(SprayArea(a.id, a.points - d, a.normals, (a.arch_x[0] - shift, a.arch_x[1] - shift), planes,
                             a.score, a.frame))
    return out


class _Stages:
    """Wall time per stage, with a progress line per stage."""

    def __init__(self, verbose: bool) -> None:
        self.times: dict[str, float] = {}
        self.verbose = verbose

    def run(self, name: str, fn, *a, **kw):
        if self.verbose:
            print(f"[{len(self.times) + 1}] {name} ...", flush=True)
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        self.times[name] = round(time.perf_counter() - t0, 3)
        if self.verbose:
            print(f"    {name}: {self.times[name]:.2f} s", flush=True)
        return out


def run_demo(scene_path: str | Path | None, out_dir: str | Path, verbose: bool = True,
             overrides: dict | None = None) -> dict:
    """Run the whole main job on a (synthetic) scene into ``out_dir``; returns metrics.json."""
    import sim
    from kinematics.robot import load_robot
    from perception.area import areas_to_json
    from perception.cloud import PointCloud
    from perception.thickness import ThicknessConfig, measure_thickness
    from planner.coverage import simulate_coverage
    from planner.params import SprayParams
    from planner.plan import plan_areas
    from planner.verify import STANDOFF_TOL_M, verify
    from sprayplan.commands.coverage import write_thickness_ply
    from sprayplan.io import write_json_atomic
    from sprayplan.progress import ProgressBar, progress

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = _Stages(verbose)
    scene = sim.load_scene(scene_path)
    robot = load_robot()
    spray = {**asdict(scene.spray), **(overrides or {})}
    params = SprayParams.from_dict(spray, source="scene spray")
    world = sim.SimWorld(scene, robot=robot)
    T_world_base = world.T_world_base
    T_base_world = np.linalg.inv(T_world_base)

    capture_dir = out / "capture"
    caps = st.run("simulate", sim.simulate, scene, capture_dir, progress=progress, world=world)

    from perception.detection import ArchDetector
    from perception.fusion.folder import perceive_folder

    detector = ArchDetector()
    areas, perception_stats = st.run("perceive", perceive_folder, capture_dir, robot, detector=detector,
                                     progress=progress, keep_first=True)
    first_areas = perception_stats.pop("first_areas")
    perception_stats["quality"] = _perception_quality(areas, caps.truth, T_base_world)
    if not areas:
        raise SprayplanError(f"perception found no spray area in {capture_dir}: "
                             f"{perception_stats.get('reason', 'see the debug output')}")
    # Parts of a bay no scan point measures would be planned on a bridged guess (the far bay's
    # crown of the default scene: the default sweep's rings barely reach it). Look again: one
    # more capture aimed at each such patch, then perceive every capture again. Also at each
    # patch of what the images showed (the first selection) that the second, between the merged
    # planes, filled with LiDAR points only (more than RESCAN_NEAR_M from the patches left): no
    # camera saw it, nor what lies beside it (the inclined scene's first bay, which no image of
    # its sweep holds, is found so).
    from planner.rescan import unobserved_views

    patches = unobserved_views(areas, params)
    patches += [p for p in unobserved_views(first_areas, params)
                if all(np.linalg.norm(p.centre - q.centre) > RESCAN_NEAR_M for q in patches)]
    if patches:
        caps, areas, perception_stats = st.run("rescan", _rescan, scene, robot, caps, areas, patches,
                                               capture_dir, detector, perception_stats)
        perception_stats["quality"] = _perception_quality(areas, caps.truth, T_base_world)
        if not areas:
            raise SprayplanError(f"perception found no spray area in {capture_dir} after the rescan: "
                                 f"{perception_stats.get('reason', 'see the debug output')}")
    write_json_atomic(out / "spray_areas.json", areas_to_json(areas))

    # The captures' LiDAR points in base_link, through each capture's forward kinematics: the
    # surface the boom keeps off, and the "before" scan of the closed loop.
    before_pts = _scans_in_base(robot, caps.joints, caps.scans)

    bar = ProgressBar("planning passes")
    try:
        plan = st.run("plan", plan_areas, areas, robot, params, on_progress=bar.update,
                      keep_off_points=before_pts)
    finally:
        bar.close()
    # Where the plan from here leaves the bays partly unreachable and says from where they reach
    # (large_overbreak: its first bay stands too near for the boom's shortest reach), the rig
    # moves there before spraying, as its operator would, and the job is planned again from
    # there; the perceived areas and the scans go along by the known move (the carrier's
    # odometry). Kept only if the plan from there leaves at most RIG_MOVE_GAIN of it unreachable.
    rig_move = None
    lost = sum(b.unreachable_m2 for b in plan.bays)
    shifts = [b.rig_shift_m for b in sorted(plan.bays, key=lambda b: -b.unreachable_m2) if b.rig_shift_m is not None]
    if lost >= RIG_MOVE_MIN_M2 and shifts:
        shift = float(shifts[0])
        d = np.array([shift, 0.0, 0.0])
        x, y, z, yaw = (float(v) for v in scene.rig.base_pose)
        pose = [x + shift * math.cos(yaw), y + shift * math.sin(yaw), z, yaw]
        rig_move = {"shift_m": shift, "base_pose": [round(v, 4) for v in pose], "moved": False,
                    "unreachable_m2": [round(lost, 4)]}
        bar = ProgressBar(f"planning from {shift:+.1f} m")
        try:
            plan2 = st.run("plan from the moved rig", plan_areas, shifted_areas(areas, shift), robot, params,
                           on_progress=bar.update, keep_off_points=before_pts - d)
            lost2 = sum(b.unreachable_m2 for b in plan2.bays)
            rig_move["unreachable_m2"].append(round(lost2, 4))
            if lost2 <= RIG_MOVE_GAIN * lost:
                scene = scene.replace(**{"rig.base_pose": pose})
                world = sim.SimWorld(scene, robot=robot)
                T_world_base = world.T_world_base
                T_base_world = np.linalg.inv(T_world_base)
                areas = shifted_areas(areas, shift)
                before_pts = before_pts - d
                plan = plan2
                rig_move["moved"] = True
                write_json_atomic(out / "spray_areas.json", areas_to_json(areas))
            else:
                rig_move["why_not"] = "the plan from there leaves too much unreachable as well"
        except SprayplanError as e:
            rig_move["why_not"] = str(e)
        finally:
            bar.close()
    traj = plan.trajectory
    write_json_atomic(out / "trajectory.json", traj.to_json(), compact=True)

    tunnel = world.tunnel
    P, N, A = rock_surface(tunnel, T_base_world)
    bays = [tuple(float(v) for v in b["x_range"]) for b in caps.truth["bays"]]
    axis_base, bays_base = bays_along_axis(bays, T_base_world)
    perception_stats["quality"]["bays"] = areas_against_truth(areas, P, A, axis_base, bays_base,
                                                               2 * params.sigma_ref)
    perception_stats["quality"]["captures"] = _captures_against_truth(perception_stats.get("captures", []),
                                                                      caps.truth)
    # judged against the rock's own normals: until the eleventh session the design line's,
    # which on large_overbreak's rock read 35 % of the samples over 10 deg, 24 % on the rock
    N_rock = tunnel.rock_mesh_normals.reshape(-1, 3) @ T_base_world[:3, :3].T
    rep = st.run("verify", verify, traj, robot, P, N_rock, params.standoff, max_angle_deg=params.max_angle_deg,
                 keep_off=params.keep_off, geometry_stride=10, clearance_every=0.2)

    bar = ProgressBar("coverage")
    try:
        cov = st.run("coverage", simulate_coverage, traj, robot, P, N, A, bays_base,
                     params.target_thickness, axis=axis_base, on_progress=bar.update)
    finally:
        bar.close()

    # Closed loop: spray the simulated rock, scan again, measure, touch up what is thin.
    def closed_loop():
        sprayed = tunnel.sprayed(cov.thickness.reshape(tunnel.rock_shape))
        w2 = world.with_tunnel(sprayed)
        after = [w2.scan(q, capture=100 + i) for i, q in enumerate(caps.joints)]
        after_pts = _scans_in_base(robot, caps.joints, after)
        # thickness on the perceived bays' own points (the rock between the arches)
        bay_pts = np.concatenate([a.points for a in areas])
        res = measure_thickness(PointCloud(bay_pts, frame="base_link"),
                                PointCloud(after_pts, frame="base_link"), ThicknessConfig(k_normal=THICKNESS_K_NORMAL))
        measured = np.asarray(res.thickness)
        # the measurement against the simulated truth: thickness of the nearest rock vertex
        from scipy.spatial import cKDTree

        _, nn = cKDTree(P).query(bay_pts)
        ok = np.isfinite(measured)
        err = np.abs(measured[ok] - cov.thickness[nn[ok]])
        # A LiDAR's range noise is as large as the +-10 % band: judge "thin" on the median over
        # a footprint (2 sigma_ref), not point by point.
        tree = cKDTree(bay_pts)
        smooth = np.array([np.nanmedian(measured[b]) if np.isfinite(measured[b]).any() else np.nan
                           for b in tree.query_ball_point(bay_pts, 4 * params.sigma_ref)])
        # normals of the thickness tool point from the before toward the after surface: inward
        t_areas, deficit = touch_up_areas(bay_pts, np.asarray(res.normals), smooth,
                                          params.target_thickness, [a.arch_x for a in areas])
        out_d: dict = {"measured_points": int(ok.sum()),
                       "measured_median_error_mm": round(float(np.median(err)) * 1e3, 2) if len(err) else None,
                       "measured_p95_error_mm": round(float(np.percentile(err, 95)) * 1e3, 2) if len(err) else None,
                       "thickness_unmeasured": thickness_unmeasured(areas, measured, params),
                       "touch_up_areas": len(t_areas), "deficit_m": round(deficit, 4)}
        from planner.coverage import Coverage, deposit, nozzle_poses
        from planner.seams import plan_seam_passes

        def predicted(cov_now, total, extra_traj):
            """The lining after ``extra_traj`` on top of ``cov_now`` (``total``: the whole touch-up)."""
            extra = simulate_coverage(extra_traj, robot, P, N, A, bays_base, params.target_thickness,
                                      axis=axis_base)
            thick = cov_now.thickness + extra.thickness
            return _restat(Coverage(thick, cov.bays, cov.target_thickness, traj.duration + total.duration),
                           P, A, bays_base, params, traj, total, axis_base)

        def share(c) -> float:
            return float(np.mean([b.within_10pct for b in c.bays]))

        def per_bay(*covs) -> list:
            return [[round(b.within_10pct, 4) for b in c.bays] for c in covs]

        cov2 = cov
        traj2 = None
        # a patch lies inside lining that is already there: no overlap past its edges (a patch
        # is bounded by its own extent, not by arches: no flange to run over)
        p2 = params.replace(target_thickness=max(deficit, 0.005), embed_arches=False, overrun=0.0,
                            layer_max=max(deficit, 0.005), foot_overrun_factor=0.0, seam_overlap_factor=0.0)
        if t_areas and deficit > 0.002:
            try:
                t2 = plan_areas(t_areas, robot, p2, keep_off_points=before_pts).trajectory
                # Before the boom moves, keep the touch-up only if it makes the lining more
                # uniform by PATCH_MIN_GAIN or more (the seam passes' rule): the measured
                # thickness (smoothed as above) plus what the deposition model says the touch-up
                # lays there, on the perceived bays' points. No look at the simulated rock
                # decides it (until the tenth session one did, on the rock's own thickness); the
                # figures after it are what that rock gets. Measured: frontal +0.4, dusty +0.4,
                # large_overbreak +0.7 points on the measured lining; on the rock -0.4, -2.6
                # and -1.0 on the patched bays, had they been kept.
                O2, A2, _ = nozzle_poses(t2, robot)
                add = deposit(bay_pts, np.concatenate([a.normals for a in areas]), O2, A2, t2.dt,
                              params.flow_rate_m3_s, params.rebound, params.sigma_ref, params.standoff)
                seen = np.isfinite(smooth)
                tgt = params.target_thickness

                def even(th) -> float:
                    return round(float(np.mean(np.abs(th[seen] - tgt) <= 0.1 * tgt)), 4)

                out_d["patches_predicted_on_measured"] = [even(smooth), even(smooth + add)]
                cand = predicted(cov, t2, t2)
                out_d["predicted_within_10pct"] = [round(share(cov), 4), round(share(cand), 4)]
                out_d["predicted_within_10pct_per_bay"] = per_bay(cov, cand)
                if even(smooth + add) >= even(smooth) + PATCH_MIN_GAIN:
                    cov2, traj2 = cand, t2
                else:
                    out_d["patches_rejected"] = ("predicted to make the measured lining less than "
                                                  f"{100 * PATCH_MIN_GAIN:.0f} points more uniform")
            except SprayplanError as e:
                out_d["touch_up_error"] = str(e)
        # The strips along the job's end arches lie behind their flanges, where no scan
        # measures: the deposition model says what they lack, on the perceived bays, from the
        # job's nozzle poses so far (planner/seams.py); the passes start where the job so far ends.
        try:
            done = [t for t in (traj, traj2) if t is not None]
            seams, t3 = plan_seam_passes(areas, robot, params, done, keep_off_points=before_pts)
            out_d["seam_passes"] = [sp.as_dict() for sp in seams]
            if t3 is not None:
                # chosen and kept on the model's prediction on the perceived bays alone: no look
                # at the simulated rock decides them (the figures after them are what it gets)
                total = t3 if traj2 is None else traj2.then(t3)
                cand = predicted(cov2, total, t3)
                out_d["seams_predicted_within_10pct_per_bay"] = per_bay(cov2, cand)
                cov2, traj2 = cand, total
        except SprayplanError as e:
            out_d["seam_error"] = str(e)
        if traj2 is None and "patches_rejected" in out_d:
            out_d["touch_up_rejected"] = "predicted to make the lining less uniform"
        return measured, out_d, cov2, traj2

    measured, loop, cov_after, traj2 = st.run("closed loop", closed_loop)
    if traj2 is not None:
        write_json_atomic(out / "trajectory_touch_up.json", traj2.to_json(), compact=True)

    interlock = None
    if getattr(scene, "obstacles", ()):
        interlock = st.run("safety and interlock", _safety_interlock, scene, capture_dir, out, robot, traj)
    write_thickness_ply(out / "thickness.ply", P, cov_after.thickness, before_touch_up=cov.thickness)
    cov_json = cov.to_json()
    cov_json["after_touch_up"] = cov_after.to_json()
    write_json_atomic(out / "coverage.json", cov_json)

    metrics = {
        "scene": str(scene_path) if scene_path else "default",
        "stages_s": st.times,
        "rig_move": rig_move,
        "perception": perception_stats,
        "plan": {"total_time_s": plan.total_time_s, "efficiency": round(plan.efficiency, 4),
                 "bays": [b.as_dict() for b in plan.bays], "profile_outliers": plan.profile_outliers()},
        "verify": {"ok": rep.ok, "violations": rep.violations, "worst": rep.worst,
                   "spray_samples": rep.spray_samples,
                   "against": "the simulated rock surface (truth), not the perceived one",
                   "standoff_tol_m": STANDOFF_TOL_M,
                   "limits_ok": all(rep.violations.get(k, 0) == 0 for k in
                                    ("position", "velocity", "acceleration", "jerk", "consistency", "keep_off")),
                   "geometry_violation_share": {k: round(rep.violations.get(k, 0) / max(rep.spray_samples, 1), 4)
                                                for k in ("standoff", "angle")},
                   "leaned_share": round(rep.leaned / max(rep.spray_samples, 1), 4)},
        "coverage": cov_json,
        "closed_loop": loop,
        "spray": params.as_dict(),
        "thickness_grid": {"ns": int(tunnel.rock_shape[0]), "nx": int(tunnel.rock_shape[1]),
                           "s": np.round(tunnel.rock_s, 4).tolist(), "x": np.round(P.reshape(
                               tunnel.rock_shape + (3,))[0] @ axis_base, 4).tolist()},
    }
    if traj2 is not None:
        metrics["closed_loop"]["touch_up_time_s"] = traj2.duration
    if interlock is not None:
        metrics["interlock"] = interlock
    write_json_atomic(out / "metrics.json", _finite(metrics))
    from sprayplan.report import write_report

    st.run("report", write_report, out)
    metrics["stages_s"] = st.times
    write_json_atomic(out / "metrics.json", _finite(metrics))
    return metrics


def _rescan(scene, robot, caps, areas, patches, capture_dir: Path, detector, stats: dict):
    """One more capture aimed at each unmeasured patch (``planner.rescan``), then perceive again.

    The capture folder is simulated again with the extra poses appended (the first captures are
    the same: each capture's noise is seeded by its index) and every capture is perceived.
    Returns (captures, areas, perception stats).
    """
    import sim
    from kinematics.ik import NozzleIK
    from perception.fusion.folder import perceive_folder
    from planner.rescan import view_poses
    from sprayplan.progress import progress

    joints = [np.asarray(q, float) for q in caps.joints]
    views = view_poses(patches, NozzleIK(robot), joints[-1])
    extra = [v.pop("q") for v in views]
    extra = [q for q in extra if q is not None]
    info = {"patches": views, "captures_before": len(joints), "captures": len(joints) + len(extra)}
    if not extra:
        stats["rescan"] = {**info, "note": "no boom pose sees the unmeasured patches"}
        return caps, areas, stats
    board = scene.calibration.joints or [joints[len(joints) // 2]]  # the calibration captures stay
    scene2 = scene.replace(**{"rig.scan_joints": [[float(v) for v in q] for q in joints + extra],
                              "calibration.joints": [[float(v) for v in q] for q in board]})
    caps2 = sim.simulate(scene2, capture_dir, progress=progress, world=sim.SimWorld(scene2, robot=robot))
    areas2, stats2 = perceive_folder(capture_dir, robot, detector=detector, progress=progress)
    # a bay the new views add (one the first captures did not see) is kept: the merge's rules
    # drop arches that too few captures confirm
    info["bays_added"] = sum(not any(np.allclose(a.arch_x, b.arch_x, atol=RESCAN_MATCH_M) for b in areas)
                             for a in areas2)
    stats2["rescan"] = info
    return caps2, areas2, stats2


def _safety_interlock(scene, capture_dir: Path, out: Path, robot, traj) -> dict:
    """Simulate the safety sensors, perceive people and obstacles, and run the spray interlock.

    Writes ``obstacles.json`` and, when the interlock stops the spray, ``trajectory_interlocked.json``
    (the plan cut with a jerk-limited stop; it resumes only on command).
    """
    from perception.safety import InfraredDetector
    from perception.safety.detector import default_ir_model_path
    from planner.interlock import apply_interlock
    from sim.safety_world import SafetyWorld, write_safety_capture
    from sprayplan.commands.safety import safety_folder
    from sprayplan.io import write_json_atomic

    write_safety_capture(SafetyWorld(scene), capture_dir, 1)
    obstacles, _ = safety_folder(capture_dir, InfraredDetector(default_ir_model_path()))
    write_json_atomic(out / "obstacles.json", obstacles)
    people = [o["position"] for o in obstacles["obstacles"] if o.get("class") == "person"]
    res = apply_interlock(traj, robot, np.asarray(people, float).reshape(-1, 3))
    if res.stopped:
        write_json_atomic(out / "trajectory_interlocked.json", res.trajectory.to_json(), compact=True)
    return {"people_seen": len(people), "obstacles_seen": len(obstacles["obstacles"]), **res.to_dict()}


def _perception_quality(areas, truth: dict, T_base_world: np.ndarray) -> dict:
    """Perceived bays against the simulator's truth: arch plane x errors, bays found."""
    arches_world = sorted(float(a["x"]) for a in truth.get("arches", []))
    arches = [float((T_base_world @ [x, 0, 0, 1])[0]) for x in arches_world]
    errs = []
    for a in areas:
        for x in a.arch_x:
            if arches:
                errs.append(min(abs(x - xa) for xa in arches))
    return {"bays_true": len(truth.get("bays", [])), "bays_found": len(areas),
            "arch_face_error_m": {"note": "distance of each perceived bounding plane to the nearest arch centre",
                                  "median": float(np.median(errs)) if errs else None,
                                  "max": float(np.max(errs)) if errs else None}}


# A perceived point farther than this from the true rock is not the bay's rock (the arch's
# flange, which stands 0.15 m proud of it, the floor, a duct, dust) [m]; and one farther than
# OFF_BAY_X_M outside the true bay's arch middles along the axis lies in the next bay [m].
OFF_ROCK_M = 0.15
OFF_BAY_X_M = 0.1


def areas_against_truth(areas, rock_points: np.ndarray, rock_areas: np.ndarray, axis: np.ndarray,
                        bays: list[tuple[float, float]], radius: float) -> list[dict]:
    """Each perceived area against the simulator's true bay it lies in (base_link, [m]).

    The true bay is the one whose range along ``axis`` (unit, base_link) holds the median of the
    area's points. ``arch_error_m``: where each perceived bounding plane meets the axis through
    the area's centroid, less where the true arch's middle does (along the axis);
    ``rock_found``: the share of the true bay's rock area (``rock_areas`` per point) within
    ``radius`` of a perceived point (the planner's footprint: what lies farther is planned on a
    bridged guess); ``points_off``: the share of the area's points farther than OFF_ROCK_M from
    the true rock or OFF_BAY_X_M outside the bay. ``bay`` is None for an area that lies in no
    true bay.
    """
    from scipy.spatial import cKDTree

    from planner.coverage import bay_share

    x_rock = rock_points @ axis
    rock = cKDTree(rock_points)
    out = []
    for a in areas:
        x_pts = a.points @ axis
        x_mid = float(np.median(x_pts))
        j = next((k for k, (b0, b1) in enumerate(bays) if b0 <= x_mid <= b1), None)
        row = {"area": a.id, "bay": j, "points": len(a.points), "arch_x": [round(float(v), 4) for v in a.arch_x]}
        if j is not None:
            b0, b1 = bays[j]
            w = rock_areas * bay_share(x_rock, b0, b1)
            m = w > 0
            d, _ = cKDTree(a.points).query(rock_points[m], distance_upper_bound=radius)
            found = float(np.sum(w[m][np.isfinite(d)]) / np.sum(w[m]))
            d_rock, _ = rock.query(a.points)
            off = (x_pts < b0 - OFF_BAY_X_M) | (x_pts > b1 + OFF_BAY_X_M) | (d_rock > OFF_ROCK_M)
            # each bounding plane along the axis through the area's centroid, against the arch's
            c = a.points.mean(axis=0)
            at = sorted(float(c @ axis - (pl[:3] @ c + pl[3]) / (pl[:3] @ axis)) for pl in a.arch_planes)
            row.update({"arch_error_m": [round(v - t, 4) for v, t in zip(at, (b0, b1), strict=True)],
                        "rock_found": round(found, 4), "points_off": round(float(off.mean()), 4)})
        out.append(row)
    return out


def _captures_against_truth(captures: list[dict], truth: dict) -> list[dict]:
    """Per capture: arches the detector found in the image against those the image shows."""
    boxes = truth.get("boxes", {})
    return [{"image": c.get("image"), "arches_found": c.get("arches"),
             "arches_in_view": len(boxes.get(c.get("image"), [])) if c.get("image") in boxes else None}
            for c in captures]


def _scans_in_base(robot, joints, scans) -> np.ndarray:
    """All scans' points in base_link, each through FK of its capture's joints (N, 3)."""
    out = []
    for q, s in zip(joints, scans, strict=True):
        T = robot.T_base_frame(q, "lidar")
        out.append(np.asarray(s.points, float) @ T[:3, :3].T + T[:3, 3])
    return np.concatenate(out)


def _restat(cov, P, A, bays, params, traj, traj2, axis):
    """Per-bay statistics of a summed thickness field (spray times of both trajectories; bays along ``axis``)."""
    from planner.coverage import BayCoverage, Coverage, bay_share

    target = params.target_thickness
    out = []
    x = P @ axis
    for b, (x0, x1) in zip(cov.bays, bays, strict=True):
        share = bay_share(x, x0, x1)
        m = share > 0
        w, tb = A[m] * share[m], cov.thickness[m]
        within = float(w[np.abs(tb - target) <= 0.1 * target].sum() / w.sum())
        out.append(BayCoverage(b.id, b.x_range, b.area_m2, float(np.average(tb, weights=w)), float(tb.min()),
                               float(tb.max()), within, b.spray_time_s, b.lower_bound_s))
    return Coverage(cov.thickness, tuple(out), target, traj.duration + traj2.duration)


def _finite(obj):
    """Replace NaN/inf by None so that the JSON is valid."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (np.floating, np.integer)):
        return _finite(obj.item())
    return obj
