"""``sprayplan plan``: spray areas (or any surface) to a verified joint trajectory."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from sprayplan.commands.robot import add_robot_args, load_from_args

__all__ = ["add_parser", "add_spray_args", "load_surface", "run", "spray_params_from_args"]

SPRAY_FLAGS = {  # flag -> SprayParams key
    "--standoff": "standoff", "--target-thickness": "target_thickness",
    "--flow-rate": "flow_rate_m3_h", "--rebound": "rebound", "--sigma-ref": "sigma_ref",
    "--layer-max": "layer_max", "--max-angle-deg": "max_angle_deg",
    "--spacing-factor": "spacing_factor", "--dt": "dt",
    "--overrun": "overrun", "--foot-overrun-factor": "foot_overrun_factor",
    "--seam-overlap-factor": "seam_overlap_factor", "--seam-embed-factor": "seam_embed_factor",
    "--embed-speed": "embed_speed", "--keep-off": "keep_off", "--max-lean-deg": "max_lean_deg",
}
SPRAY_SWITCHES = {  # flag -> SprayParams key of an on/off switch
    "--spray-turnarounds": "spray_turnarounds", "--embed-arches": "embed_arches",
    "--skip-out-of-tolerance": "skip_out_of_tolerance",
}


def add_spray_args(p: argparse.ArgumentParser) -> None:
    """``--scene`` and the spray overrides shared by plan and demo."""
    p.add_argument("--scene", type=Path, default=None,
                   help="scene YAML whose spray: block gives the defaults")
    g = p.add_argument_group("spray parameters (override the scene's spray: block)")
    helps = {"standoff": "[m] (1.5)", "target_thickness": "[m] (0.10)", "flow_rate_m3_h": "[m3/h] (10)",
             "rebound": "share lost (0.10)", "sigma_ref": "footprint std at the standoff [m] (0.15)",
             "layer_max": "thickest layer [m] (0.07)", "max_angle_deg": "off the normal [deg] (10)",
             "spacing_factor": "line spacing / sigma_ref (2.5)", "dt": "sample period [s] (0.02)",
             "overrun": "half an arch flange: lines run that far past the bay edge [m] (0.075)",
             "foot_overrun_factor": "how far the line comb runs past each foot, / sigma_ref (0.75)",
             "seam_overlap_factor": "how far lines run past an arch that ends the job, / sigma_ref (0)",
             "seam_embed_factor": "extra an arch that ends the job gets from its embed pass (1.4)",
             "embed_speed": "nozzle speed of the arch-embedding passes [m/s] (0.3)",
             "keep_off": "least distance of nozzle and boom from the surface [m] (0.3)",
             "max_lean_deg": "where nothing within --max-angle-deg reaches a line (a wall's foot, rock behind a "
                             "duct), lean up (or down) the wall up to this far, reported; <= --max-angle-deg: "
                             "leave it unsprayed [deg] (45)"}
    for flag, key in SPRAY_FLAGS.items():
        g.add_argument(flag, dest=key, type=float, default=None, help=helps[key])
    switch_helps = {"spray_turnarounds": "spray through the turnarounds above the arches (on)",
                    "embed_arches": "begin the first layer with passes along each arch edge (on)",
                    "skip_out_of_tolerance": "turn the spray off wherever the jet would leave the standoff band or "
                                             "the angle limit on the surface itself (rough rock, rubble); those "
                                             "parts are reported unsprayed and the trajectory verifies (off: "
                                             "spray them from the smoothed surface)"}
    for flag, key in SPRAY_SWITCHES.items():
        g.add_argument(flag, dest=key, action=argparse.BooleanOptionalAction, default=None,
                       help=switch_helps[key])


def spray_params_from_args(args: argparse.Namespace):
    """SprayParams from the scene's spray block and the command-line overrides."""
    from dataclasses import asdict

    from planner.params import SprayParams

    base: dict = {}
    if getattr(args, "scene", None) is not None:
        from sim.scene import load_scene

        base = asdict(load_scene(args.scene).spray)
    for key in [*SPRAY_FLAGS.values(), *SPRAY_SWITCHES.values()]:
        v = getattr(args, key, None)
        if v is not None:
            base[key] = v
    return SprayParams.from_dict(base, source="spray parameters")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "plan", help="plan spray areas into a joint trajectory (trajectory.json)",
        description="Plan raster spray passes across each bay, solve the boom's IK along them and "
                    "time them into a jerk-limited trajectory. Input: spray_areas.json (base_link), "
                    "or --surface PLY/PCD in the robot's base frame with optional --arches.")
    p.add_argument("areas", nargs="?", type=Path, help="spray_areas.json from `sprayplan perceive`")
    p.add_argument("--surface", type=Path, help="any surface cloud (PLY, PCD, XYZ) in the robot's base frame")
    p.add_argument("--arches", default=None, metavar="X1,X2,...",
                   help="arch positions along base_link x [m]: one area per pair of neighbours")
    p.add_argument("--out", type=Path, required=True, help="trajectory.json to write")
    p.add_argument("--csv", type=Path, default=None, help="also write the trajectory as CSV")
    p.add_argument("--seam-passes", type=Path, default=None, metavar="TRAJ",
                   help="also plan passes along the arches that end the job into this trajectory.json, "
                        "to run after --out (it starts where that one ends): the strip behind such an "
                        "arch's flange, which the bays' passes leave thin and no scan measures, from the "
                        "deposition model")
    add_robot_args(p)
    add_spray_args(p)
    p.set_defaults(run=run)


def load_surface(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals of a surface file; normals estimated (toward the origin) if absent."""
    from perception.io import load_cloud

    cloud = load_cloud(path, frame="base")
    P = cloud.points
    if len(P) < 50:
        raise BadInput(path, f"a surface needs at least 50 points, got {len(P)}")
    f = cloud.fields
    if all(k in f for k in ("nx", "ny", "nz")):
        N = np.c_[f["nx"], f["ny"], f["nz"]].astype(float)
        ok = np.linalg.norm(N, axis=1) > 1e-6
        P, N = P[ok], N[ok]
    else:
        import open3d as o3d

        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(P, dtype=np.float64)))
        spacing = float(np.median(np.asarray(pc.compute_nearest_neighbor_distance())))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=max(10 * spacing, 0.05), max_nn=30))
        N = np.asarray(pc.normals)
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    N[np.sum(N * -P, axis=1) < 0] *= -1  # toward the robot base
    return P, N


def _areas_from_args(args: argparse.Namespace, robot, margin: float = 0.0) -> tuple[list, np.ndarray]:
    """The areas to plan, and the points of the surface the boom keeps off.

    That surface is the areas' points, or with ``--surface`` the whole surface: the boom passes
    the rock beside a bay too. Until the eighteenth session it kept off the bays alone, and on a
    real mine roadway a link came 12 cm into the rock beside the bay.
    """
    from perception.area import areas_from_json
    from planner.plan import area_from_surface

    if args.surface is not None:
        if args.areas is not None:
            raise BadInput("plan", "give either AREAS_FILE or --surface, not both")
        P, N = load_surface(args.surface)
        if args.arches:
            try:
                xs = sorted(float(v) for v in args.arches.split(","))
            except ValueError:
                raise BadInput("--arches", f"expected comma-separated metres, got {args.arches!r}") from None
            if len(xs) < 2:
                raise BadInput("--arches", "need at least two arch positions")
            return [area_from_surface(P, N, k, (a, b), robot.base)
                    for k, (a, b) in enumerate(zip(xs[:-1], xs[1:], strict=True))], P
        return [area_from_surface(P, N, 0, frame=robot.base, margin=margin)], P
    if args.areas is None:
        raise BadInput("plan", "give AREAS_FILE or --surface FILE")
    from sprayplan.io import read_json

    areas = areas_from_json(read_json(args.areas), str(args.areas))
    return areas, np.concatenate([a.points for a in areas])


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from planner.plan import plan_areas
    from planner.verify import verify
    from sprayplan.io import write_json_atomic, write_text_atomic
    from sprayplan.progress import ProgressBar

    params = spray_params_from_args(args)
    if args.seam_passes is not None and args.seam_passes.resolve() == args.out.resolve():
        raise BadInput("--seam-passes", "must name another file than --out")
    robot = load_from_args(args)
    areas, rock = _areas_from_args(args, robot, params.overrun)
    t0 = time.perf_counter()
    bar = ProgressBar("planning passes")
    try:
        result = plan_areas(areas, robot, params, on_progress=bar.update, keep_off_points=rock)
    finally:
        bar.close()
    t_plan = time.perf_counter() - t0
    # the nozzle judged on the areas it sprays (the surface the plan follows), the keep-off on all
    pts = np.concatenate([a.points for a in areas])
    nrm = np.concatenate([a.normals for a in areas])
    rep = verify(result.trajectory, robot, pts, nrm, params.standoff, max_angle_deg=params.max_angle_deg,
                 keep_off=params.keep_off, geometry_stride=2, keep_off_points=rock)
    views = _rescan_views(areas, robot, params)
    seams, seam_traj, seam_rep, seam_error = [], None, None, None
    if args.seam_passes is not None:
        from kinematics.errors import SprayplanError
        from planner.seams import plan_seam_passes

        bar = ProgressBar("planning seam passes")
        try:
            seams, seam_traj = plan_seam_passes(areas, robot, params, [result.trajectory], keep_off_points=rock,
                                                on_progress=bar.update)
        except SprayplanError as e:  # the job's own plan is still written and good
            seam_error = str(e)
        finally:
            bar.close()
        if seam_traj is not None:
            seam_rep = verify(seam_traj, robot, pts, nrm, params.standoff, max_angle_deg=params.max_angle_deg,
                              keep_off=params.keep_off, geometry_stride=2, keep_off_points=rock)
    write_json_atomic(args.out, result.trajectory.to_json(), compact=True)
    if seam_traj is not None:
        write_json_atomic(args.seam_passes, seam_traj.to_json(), compact=True)
    report = {"plan_time_s": round(t_plan, 3), "total_time_s": result.total_time_s,
              "efficiency": round(result.efficiency, 4), "bays": [b.as_dict() for b in result.bays],
              "profile_outliers": result.profile_outliers(),
              "rescan_views": views,
              "verify": {"ok": rep.ok, "violations": rep.violations, "worst": rep.worst},
              "spray": params.as_dict()}
    if args.seam_passes is not None:
        report["seam_passes"] = {"passes": [sp.as_dict() for sp in seams], "error": seam_error,
                                 "file": str(args.seam_passes) if seam_traj is not None else None,
                                 "time_s": seam_traj.duration if seam_traj is not None else 0.0,
                                 "verify": None if seam_rep is None else
                                 {"ok": seam_rep.ok, "violations": seam_rep.violations, "worst": seam_rep.worst}}
    report_path = args.out.with_name(args.out.stem + "_report.json")
    write_json_atomic(report_path, report)
    if args.csv:
        write_text_atomic(args.csv, result.trajectory.to_csv())
    print(f"planned {len(areas)} area(s) in {t_plan:.2f} s: {result.total_time_s:.1f} s of trajectory, "
          f"efficiency {result.efficiency:.3f}")
    print(f"{'bay':>4}{'area m2':>9}{'lower s':>9}{'time s':>9}{'eff':>7}{'passes':>8}  unreachable")
    for b in result.bays:
        un = b.unreachable_m2
        print(f"{b.area_id:>4}{b.area_m2:>9.2f}{b.lower_bound_s:>9.1f}{b.time_s:>9.1f}{b.efficiency:>7.3f}"
              f"{b.passes:>8}  {un:.2f} m2 {b.suggestion}")
        if b.out_of_tolerance:
            n = sum(p["samples"] for p in b.out_of_tolerance)
            z0 = min(p["z_range"][0] for p in b.out_of_tolerance)
            z1 = max(p["z_range"][1] for p in b.out_of_tolerance)
            print(f"      bay {b.area_id}: spray off on {n} samples at z {z0:.1f}-{z1:.1f} m where the jet would leave "
                  "the standoff band or the angle limit (--skip-out-of-tolerance); counted unreachable")
        if b.unobserved_m2 > 0.05:
            z0, z1 = b.unobserved_z
            print(f"      bay {b.area_id}: {b.unobserved_m2:.2f} m2 at z {z0:.1f}-{z1:.1f} m planned on no scan data "
                  "(the surface bridged there): scan it from another pose to check")
    for o in report["profile_outliers"]:
        off = 100 * (o["ratio"] - 1)
        print(f"      bay {o['area_id']}: its profile is {o['profile_length_m']:.2f} m, {off:+.0f} % against the "
              f"job's median {o['median_m']:.2f} m: check its points (an object taken for rock, or part of the bay "
              "missing) before spraying")
    for v in views:
        c = ", ".join(f"{x:.2f}" for x in v["centre"])
        where = (f"joints [{', '.join(f'{q:.3f}' for q in v['joints'])}] aim the tool 3 m or nearer off it"
                 if v["joints"] is not None else "no pose of this robot aims the tool at it")
        print(f"      rescan bay {v['area_id']}: {v['area_m2']:.2f} m2 unmeasured around ({c}); {where}")
    print(rep.summary())
    if args.seam_passes is not None:
        for sp in seams:
            as_planned = ""
            if sp.dropped:
                as_planned = f"; dropped: {sp.dropped}"
            elif sp.within_planned is not None:
                as_planned = f", {100 * sp.within_planned:.0f} % as planned"
            print(f"      seam pass along the arch at x {sp.arch_x:.2f} m (bay {sp.area_id}): {sp.lack_mm:.0f} mm "
                  f"short at its middle, a pass at x {sp.x:.2f} m at {sp.speed:.3f} m/s lifts its strip within "
                  f"+-10 % from {100 * sp.within_before:.0f} to {100 * sp.within_after:.0f} % (predicted)"
                  + as_planned)
        if seam_error is not None:
            print(f"seam passes: not planned: {seam_error}")
        elif seam_traj is None and seams:
            print("      no seam pass kept: as planned, none would make its strip more even")
        elif seam_traj is None:
            print("      no seam pass needed: the arches that end the job are predicted even")
        else:
            print(f"seam passes: {seam_traj.duration:.1f} s, {seam_rep.summary().splitlines()[0]}")
            print(f"wrote {args.seam_passes}")
    print(f"wrote {args.out} and {report_path}")
    ok = rep.ok and seam_error is None and (seam_rep is None or seam_rep.ok)
    return 0 if ok else 1


def _rescan_views(areas, robot, params) -> list[dict]:
    """Per unmeasured patch of 0.5 m^2 or more (``planner.rescan``): where, and the joints that look at it."""
    from kinematics.ik import NozzleIK
    from planner.rescan import unobserved_views, view_poses

    patches = unobserved_views(areas, params)
    return [{k: v for k, v in r.items() if k != "q"} for r in view_poses(patches, NozzleIK(robot))] if patches else []
