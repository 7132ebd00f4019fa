"""``sprayplan train-reloc --map MAP``: train the relocalization regressor for one map (needs torch)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from kinematics.errors import BadInput

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "train-reloc", help="train the relocalization regressor for a map (train extra: torch)",
        description="Train the seed's DenseNet-style pose regressor on scans cut from MAP at poses "
                    "in its free space (fresh seeded poses and noise every step), export ONNX to "
                    "MAP_STEM.reloc.onnx beside the map (or --out) with a JSON holding the map's "
                    "fingerprint; sprayplan relocalize then uses it for that map. docs/reloc.md.")
    p.add_argument("--map", type=Path, required=True, help="map point cloud (.pcd .ply .xyz .csv)")
    p.add_argument("--out", type=Path, default=None, help="ONNX file (default MAP_STEM.reloc.onnx)")
    p.add_argument("--steps", type=int, default=600, help="training steps of --batch scans (600)")
    p.add_argument("--batch", type=int, default=16, help="scans per step (16, as the seed)")
    p.add_argument("--minutes", type=float, default=None, help="stop after this many minutes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--yaw-deg", type=float, default=180.0, help="training yaw range +- [deg] (180)")
    p.add_argument("--sensor-height", type=float, default=2.0, help="LiDAR above the floor [m] (2.0)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Train, export, write the JSON beside the model."""
    from perception.reloc import RelocMap
    from training.reloc.data import MapSource
    from training.reloc.train import export_onnx, train

    if args.steps < 1 or args.batch < 1:
        raise BadInput("--steps", f"need at least one step of one scan, got {args.steps} x {args.batch}")
    rmap = RelocMap.load(args.map, sensor_height=args.sensor_height)
    out = args.out or args.map.with_name(args.map.stem + ".reloc.onnx")
    if out.suffix != ".onnx":
        raise BadInput("--out", f"expected an .onnx file name, got {out}")
    src = MapSource(rmap, yaw_deg=args.yaw_deg)
    model, hist = train(src, args.steps, args.batch, args.seed, minutes=args.minutes,
                        log=lambda s: print(f"train-reloc: {s}", file=sys.stderr))
    sha = export_onnx(model, out)
    meta = {"model": out.stem, "map": str(args.map), "map_sha256": rmap.sha256, "map_sample": rmap.sample(),
            "pose_box": {"lo": src.lo.tolist(), "hi": src.hi.tolist()},
            "training": {"steps": len(hist), "batch": args.batch, "seed": args.seed,
                         "final_loss": hist[-1]}, "sha256": sha}
    out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"train-reloc: wrote {out} ({len(hist)} steps, loss {hist[-1]:.3f})", file=sys.stderr)
    return 0
