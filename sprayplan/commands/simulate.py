"""``sprayplan simulate``: a synthetic capture folder (LiDAR, camera, calibration, ground truth)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "simulate", help="write a synthetic sensor capture folder with ground truth",
        description="Build the scene's tunnel (rock with overbreak, steel arches, floor, face), "
                    "pose the boom's LiDAR and camera by forward kinematics at each scan pose and "
                    "write the capture folder of docs/ARCHITECTURE.md: lidar/NNN.pcd, "
                    "camera/NNN.png, calib.yaml, captures.json, truth.json, scene.yaml, plus "
                    "truth/ material masks and calib/ chessboard captures (docs/sim.md).")
    p.add_argument("--scene", type=Path, default=None,
                   help="scene YAML (default: the default scene; examples in sim/scenes/)")
    p.add_argument("--out", type=Path, required=True, help="capture folder to write")
    p.add_argument("--seed", type=int, default=None, help="override the scene's seed")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    import time

    from sim import load_scene, simulate
    from sprayplan.progress import progress

    t0 = time.perf_counter()
    scene = load_scene(args.scene)
    if args.seed is not None:
        scene = scene.replace(seed=args.seed)
    result = simulate(scene, args.out, progress=lambda it, total, label: progress(it, total, label))
    n_pts = sum(len(s.points) for s in result.scans)
    print(f"wrote {args.out}: {len(result.scans)} captures ({n_pts} LiDAR points), "
          f"{len(result.boards)} chessboard captures, {len(result.truth['arches'])} arches, "
          f"{len(result.truth['bays'])} bays in {time.perf_counter() - t0:.1f} s")
    return 0
