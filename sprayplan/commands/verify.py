"""``sprayplan verify``: check a trajectory file's limits and nozzle geometry."""

from __future__ import annotations

import argparse
from pathlib import Path

from sprayplan.commands.robot import add_robot_args, load_from_args

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "verify", help="check a trajectory.json: limits from finite differences, nozzle geometry",
        description="Check every sample of a trajectory file against joint position, velocity, "
                    "acceleration and jerk limits (from finite differences), and, with --surface, the "
                    "nozzle's standoff and angle on every spray-on sample and the boom's distance from "
                    "the surface. Exit 0 when all checks pass, 1 when any fails.")
    p.add_argument("trajectory", type=Path, help="trajectory.json")
    p.add_argument("--surface", type=Path, default=None, help="surface cloud in the robot's base frame")
    p.add_argument("--standoff-tol", type=float, default=0.05, help="allowed standoff error [m] (0.05)")
    p.add_argument("--max-angle-deg", type=float, default=10.0, help="allowed spray angle [deg] (10)")
    p.add_argument("--keep-off", type=float, default=0.3, help="least distance from the surface [m] (0.3)")
    add_robot_args(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from planner.trajectory import JointTrajectory
    from planner.verify import verify
    from sprayplan.commands.plan import load_surface
    from sprayplan.io import read_json

    traj = JointTrajectory.from_json(read_json(args.trajectory), str(args.trajectory))
    robot = load_from_args(args)
    P = N = None
    if args.surface is not None:
        P, N = load_surface(args.surface)
    rep = verify(traj, robot, P, N, standoff_tol=args.standoff_tol, max_angle_deg=args.max_angle_deg,
                 keep_off=args.keep_off)
    print(rep.summary())
    return 0 if rep.ok else 1
