"""``sprayplan demo``: the most complete real job available, end to end."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

__all__ = ["add_parser", "run"]

STILL_TO_COME = (
    "still to come: the synthetic tunnel and its sensors (sim), perception of the bays between "
    "arches, raster path planning with time-optimal trajectories, coverage simulation and the "
    "report. At this stage the demo shows the robot model and where it can spray."
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("demo", help="run the main job on the default synthetic scene",
                       description="Run the main job. " + STILL_TO_COME)
    p.add_argument("--scene", type=Path, default=None, help="scene YAML (default scene if omitted)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="run folder (out/demo)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    import time

    from kinematics.robot import load_robot
    from sprayplan.commands.robot import format_table, reach_table
    from sprayplan.io import write_json_atomic

    t0 = time.perf_counter()
    robot = load_robot()
    print(robot.summary())
    rows = reach_table(robot, np.arange(3.0, 18.01, 1.0), 1.5, math.radians(10.0), 0.5)
    print(format_table(rows, 1.5, 10.0))
    write_json_atomic(args.out / "metrics.json", {
        "stages": {"robot_and_reachability_s": time.perf_counter() - t0},
        "reachability": [{k: v for k, v in r.items() if k != "max_angle_used_deg"
                          or not math.isnan(v)} for r in rows],
    })
    print(f"wrote {args.out / 'metrics.json'}")
    print(STILL_TO_COME)
    return 0
