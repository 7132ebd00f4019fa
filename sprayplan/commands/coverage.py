"""``sprayplan coverage``: the thickness a trajectory would spray, per bay."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from sprayplan.commands.robot import add_robot_args, load_from_args

__all__ = ["add_parser", "run", "write_thickness_ply"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "coverage", help="simulate the sprayed thickness of a trajectory (coverage.json and a PLY)",
        description="Integrate the reference deposition model (docs/ARCHITECTURE.md) over a surface for "
                    "the spray-on samples of a trajectory file; per bay: area, mean/min/max thickness, "
                    "share within +-10 % of the target, spray time and its physical lower bound.")
    p.add_argument("trajectory", type=Path, nargs="+",
                   help="trajectory.json; more files are run after it, each starting where the one before "
                        "ends (the seam passes of `sprayplan plan --seam-passes`, a touch-up): their lining "
                        "together")
    p.add_argument("--surface", type=Path, required=True,
                   help="surface cloud or mesh (PLY/PCD/XYZ; a mesh's vertices) in the robot's base frame, "
                        "with normals or not; each point stands for its Voronoi share of the surface, from a "
                        "triangulation of the cloud a 1 m cube at a time (a gap over 0.5 m stands for no area)")
    p.add_argument("--out", type=Path, required=True, help="coverage.json to write (and <out>.ply beside it)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--bays", default=None, metavar="X0,X1,...", help="bay bounds along x [m]")
    g.add_argument("--areas", type=Path, default=None, help="spray_areas.json whose arch_x bound the bays")
    p.add_argument("--target-thickness", type=float, default=None, help="[m] (default: the trajectory's)")
    add_robot_args(p)
    p.set_defaults(run=run)


def write_thickness_ply(path: Path, points: np.ndarray, thickness: np.ndarray,
                        before_touch_up: np.ndarray | None = None) -> None:
    """PLY of the surface points with a float ``thickness`` property [m] and colours.

    ``before_touch_up`` (the demo): the main job's thickness alone, as a second float property
    ``thickness_before_touch_up`` [m]; ``thickness`` and the colours are the final lining's.
    """
    from perception.cloud import PointCloud
    from perception.io import encode_ply
    from perception.thickness.colour import thickness_colours
    from sprayplan.io import write_bytes_atomic

    fields = {"thickness": np.asarray(thickness, float)}
    if before_touch_up is not None:
        fields["thickness_before_touch_up"] = np.asarray(before_touch_up, float)
    cloud = PointCloud(points, fields, "base_link")
    write_bytes_atomic(path, encode_ply(cloud, thickness_colours(thickness)))


def _surface_with_areas(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, normals and the area each point stands for [m^2] (``planner.coverage.point_areas``)."""
    from planner.coverage import point_areas
    from sprayplan.commands.plan import load_surface
    from sprayplan.progress import ProgressBar

    P, N = load_surface(path)
    bar = ProgressBar("surface areas")
    try:
        A = point_areas(P, N, on_progress=bar.update)
    except BadInput as e:  # say which file
        raise BadInput(path, e.reason) from None
    finally:
        bar.close()
    return P, N, A


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from planner.coverage import simulate_coverage
    from planner.trajectory import JointTrajectory
    from sprayplan.io import read_json, write_json_atomic
    from sprayplan.progress import ProgressBar

    traj = None
    for path in args.trajectory:
        t = JointTrajectory.from_json(read_json(path), str(path))
        if traj is None:
            traj = t
            continue
        try:
            traj = traj.then(t)
        except BadInput as e:
            raise BadInput(str(path), f"cannot run after {args.trajectory[0]}: {e.reason}") from None
    robot = load_from_args(args)
    P, N, A = _surface_with_areas(args.surface)
    bays = None
    if args.bays:
        try:
            xs = sorted(float(v) for v in args.bays.split(","))
        except ValueError:
            raise BadInput("--bays", f"expected comma-separated metres, got {args.bays!r}") from None
        if len(xs) < 2:
            raise BadInput("--bays", "need at least two bounds")
        bays = list(zip(xs[:-1], xs[1:], strict=True))
    elif args.areas:
        from perception.area import areas_from_json

        areas = areas_from_json(read_json(args.areas), str(args.areas))
        bays = [a.arch_x for a in areas]
    bar = ProgressBar("coverage")
    try:
        cov = simulate_coverage(traj, robot, P, N, A, bays, args.target_thickness, on_progress=bar.update)
    finally:
        bar.close()
    write_json_atomic(args.out, cov.to_json())
    write_thickness_ply(args.out.with_suffix(".ply"), P, cov.thickness)
    print(f"{'bay':>4}{'area m2':>9}{'mean mm':>9}{'min mm':>8}{'max mm':>8}{'+-10%':>7}{'spray s':>9}{'lower s':>9}")
    for b in cov.bays:
        print(f"{b.id:>4}{b.area_m2:>9.2f}{b.mean * 1e3:>9.1f}{b.min * 1e3:>8.1f}{b.max * 1e3:>8.1f}"
              f"{b.within_10pct:>7.0%}{b.spray_time_s:>9.1f}{b.lower_bound_s:>9.1f}")
    print(f"total {cov.total_time_s:.1f} s, efficiency {cov.efficiency:.3f}; wrote {args.out} and "
          f"{args.out.with_suffix('.ply')}")
    return 0
