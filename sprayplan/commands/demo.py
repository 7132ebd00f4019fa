"""``sprayplan demo``: the main job on a synthetic scene, end to end."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    from sprayplan.commands.plan import SPRAY_FLAGS, SPRAY_SWITCHES

    p = sub.add_parser(
        "demo", help="the main job on a synthetic scene: simulate, perceive, plan, coverage, report",
        description="Simulate a scene (default: 3 bays ahead of the rig), perceive the spray areas from "
                    "the simulated LiDAR and camera captures, plan and verify the boom trajectory, simulate "
                    "the sprayed thickness, close the loop with a second scan and a touch-up, and write "
                    "spray_areas.json, trajectory.json, coverage.json, metrics.json, thickness.ply and "
                    "report.html into --out.")
    p.add_argument("--scene", type=Path, default=None, help="scene YAML (default scene if omitted)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="run folder (out/demo)")
    g = p.add_argument_group("spray parameters (override the scene's spray: block)")
    for flag, key in SPRAY_FLAGS.items():
        g.add_argument(flag, dest=key, type=float, default=None)
    for flag, key in SPRAY_SWITCHES.items():
        g.add_argument(flag, dest=key, action=argparse.BooleanOptionalAction, default=None)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from sprayplan.commands.plan import SPRAY_FLAGS, SPRAY_SWITCHES
    from sprayplan.pipeline import run_demo

    overrides = {k: getattr(args, k) for k in [*SPRAY_FLAGS.values(), *SPRAY_SWITCHES.values()]
                 if getattr(args, k, None) is not None}
    m = run_demo(args.scene, args.out, overrides=overrides)
    cov = m["coverage"]
    after = cov.get("after_touch_up", cov)
    print(f"{'bay':>4}{'within 10 %':>13}{'after touch-up':>16}{'mean mm':>9}")
    for b, a in zip(cov["bays"], after["bays"], strict=True):
        print(f"{b['id']:>4}{b['within_10pct']:>13.1%}{a['within_10pct']:>16.1%}{a['mean'] * 1e3:>9.1f}")
    v = m["verify"]
    geo = v["geometry_violation_share"]
    print(f"efficiency {cov['efficiency']:.3f}; joint limits and keep-off {'OK' if v['limits_ok'] else 'VIOLATED'}; "
          f"against the true rock {geo['standoff']:.1%} of spray samples off the standoff band, "
          f"{geo['angle']:.1%} over the angle limit; {v.get('leaned_share', 0):.1%} more in planned leans "
          "where the boom cannot be perpendicular (judged against their lean)")
    move = m.get("rig_move")
    if move and move.get("moved"):
        lost = move["unreachable_m2"]
        print(f"rig moved {move['shift_m']:+.1f} m along its x axis before spraying: unreachable "
              f"{lost[0]:.2f} -> {lost[-1]:.2f} m2")
    print(f"stage times [s]: {m['stages_s']}")
    print(f"report: {Path(args.out) / 'report.html'}")
    return 0 if v["limits_ok"] else 1
