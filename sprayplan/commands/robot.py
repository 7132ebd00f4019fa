"""``sprayplan robot``: the robot model, its limits and frames, and where it can spray."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["add_parser", "reach_table", "run"]

DEFAULT_WIDTH = 9.0  # [m] default scene's tunnel (ARCHITECTURE.md)
DEFAULT_WALL_HEIGHT = 3.5  # [m]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "robot", help="print the robot model and a reachability table of the default tunnel",
        description="Print joints, limits and frames of a robot model, then, for the default "
                    "scene's tunnel profile (arch, 9 m wide, walls 3.5 m), the share of the "
                    "design line the nozzle can spray at each distance x ahead of the rig.")
    add_robot_args(p)
    p.add_argument("--standoff", type=float, default=1.5, help="nozzle-to-surface distance [m] (1.5)")
    p.add_argument("--max-angle-deg", type=float, default=10.0,
                   help="largest angle between spray axis and surface normal [deg] (10)")
    p.add_argument("--x", default="3:18:1", metavar="FROM:TO:STEP",
                   help="distances ahead of base_link to tabulate [m] (3:18:1, TO inclusive)")
    p.add_argument("--spacing", type=float, default=0.5,
                   help="sample spacing along the profile [m] (0.5)")
    p.add_argument("--no-reach", action="store_true", help="skip the reachability table")
    p.set_defaults(run=run)


def add_robot_args(p: argparse.ArgumentParser) -> None:
    """``--urdf``, ``--tool``, ``--package-root``, shared by every command that loads a robot."""
    p.add_argument("--urdf", type=Path, default=None,
                   help="robot URDF (default: the shipped AMV 4200H boom, urdf/amv4200h.urdf)")
    p.add_argument("--tool", default=None,
                   help="nozzle frame; its z axis is the spray direction (default: nozzle)")
    p.add_argument("--package-root", action="append", default=[], metavar="NAME=DIR",
                   help="where package://NAME/ lives; repeatable")


def load_from_args(args: argparse.Namespace):
    """The robot named by ``--urdf``/``--tool``/``--package-root``."""
    from kinematics.robot import load_robot

    roots = {}
    for item in args.package_root:
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            raise BadInput("--package-root", f"expected NAME=DIR, got {item!r}")
        roots[name] = Path(folder)
    return load_robot(args.urdf, tool=args.tool, package_roots=roots)


def _parse_range(text: str) -> np.ndarray:
    try:
        a, b, c = (float(v) for v in text.split(":"))
    except ValueError:
        raise BadInput("--x", f"expected FROM:TO:STEP in metres, got {text!r}") from None
    if not c > 0 or b < a:
        raise BadInput("--x", f"need STEP > 0 and TO >= FROM, got {text!r}")
    return np.arange(a, b + 1e-9, c)


def reach_table(robot, xs: np.ndarray, standoff: float, max_angle: float, spacing: float,
                label: str = "reachability") -> list[dict]:
    """Per x ahead of the rig: shares of the arch design line reachable (walls, crown)."""
    from kinematics.ik import NozzleIK
    from kinematics.reachability import reachability
    from sim.profile import arch_profile
    from sprayplan.progress import progress

    ik = NozzleIK(robot)
    yz, nrm, s = arch_profile(DEFAULT_WIDTH, DEFAULT_WALL_HEIGHT, spacing)
    part = np.where(s <= DEFAULT_WALL_HEIGHT, 0, np.where(s >= s[-1] - DEFAULT_WALL_HEIGHT, 2, 1))
    rows = []
    q0 = None
    for x in progress(xs, label=label):
        P = np.c_[np.full(len(yz), x), yz]
        N = np.c_[np.zeros(len(yz)), nrm]
        res = reachability(ik, P, N, standoff, max_angle, q0)
        ok = np.flatnonzero(res.reachable)
        if len(ok):
            q0 = res.q[ok[len(ok) // 2]]
        rows.append({
            "x": float(x),
            "all": res.fraction,
            "right_wall": float(res.reachable[part == 0].mean()),
            "crown": float(res.reachable[part == 1].mean()),
            "left_wall": float(res.reachable[part == 2].mean()),
            "max_angle_used_deg": float(np.degrees(np.nanmax(res.angle))) if len(ok) else math.nan,
            "mask": "".join("#" if v else "." for v in res.reachable),
        })
    return rows


def format_table(rows: list[dict], standoff: float, max_angle_deg: float) -> str:
    lines = [f"reachability of the arch design line (9 m x 8 m, walls 3.5 m) at {standoff} m "
             f"standoff within {max_angle_deg} deg of the normal",
             "x [m] ahead of base_link; shares of profile samples; map runs right wall foot -> "
             "crown -> left wall foot (# reachable)",
             f"{'x':>6}{'all':>7}{'R wall':>8}{'crown':>7}{'L wall':>8}  map"]
    for r in rows:
        lines.append(f"{r['x']:>6.1f}{r['all']:>7.0%}{r['right_wall']:>8.0%}{r['crown']:>7.0%}"
                     f"{r['left_wall']:>8.0%}  {r['mask']}")
    full = [r["x"] for r in rows if r["all"] == 1.0]
    if full:
        lines.append(f"whole profile reachable for x in [{min(full):.1f}, {max(full):.1f}] m")
    else:
        lines.append("no x at which the whole profile is reachable")
    return "\n".join(lines)


def _mounts(robot) -> str:
    lines = []
    for frame in ("boom_mount", "lidar", "camera_optical"):
        if frame not in robot.frames:
            continue
        parent = "base_link" if frame == "boom_mount" else "nozzle"
        if parent not in robot.frames:
            continue
        T = np.round(robot.T_a_b(robot.neutral(), parent, frame), 9)
        rows = "; ".join(" ".join(f"{v + 0.0:+.3f}" for v in row[:3])
                         + f" | {row[3] + 0.0:+.3f}" for row in T[:3])
        lines.append(f"T_{parent}_{frame} = [{rows}]")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    if not args.standoff > 0:
        raise BadInput("--standoff", f"must be > 0 m, got {args.standoff}")
    if not 0 <= args.max_angle_deg < 90:
        raise BadInput("--max-angle-deg", f"must be in [0, 90), got {args.max_angle_deg}")
    if not args.spacing > 0:
        raise BadInput("--spacing", f"must be > 0 m, got {args.spacing}")
    xs = _parse_range(args.x)
    robot = load_from_args(args)
    print(robot.summary())
    mounts = _mounts(robot)
    if mounts:
        print("sensor and boom mounts (rotation | translation [m]):")
        print(mounts)
    if not args.no_reach:
        rows = reach_table(robot, xs, args.standoff, math.radians(args.max_angle_deg), args.spacing)
        print(format_table(rows, args.standoff, args.max_angle_deg))
    return 0
