"""``sprayplan relocalize SCAN --map MAP --out pose.json``: the LiDAR's pose in a tunnel map from one scan."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "relocalize", help="the rig's LiDAR pose in a tunnel map from one scan",
        description="Relocalise one LiDAR scan (points in the sensor frame, z up) in MAP and write "
                    'pose.json = {"x", "y", "z", "yaw", "confidence", "localised"} in the map frame '
                    "(plus method, rmse, fitness and the reason when not localised). With a model "
                    "trained for MAP (MAP_STEM.reloc.onnx beside it, from sprayplan train-reloc, or a "
                    "shipped one whose map fingerprint matches) its pose is refined by ICP; without "
                    "one it falls back to Scan Context retrieval + ICP and says so. docs/reloc.md.")
    p.add_argument("scan", type=Path, metavar="SCAN", help="scan file (.pcd .ply .xyz .csv), sensor frame")
    p.add_argument("--map", type=Path, required=True, help="map point cloud (.pcd .ply .xyz .csv)")
    p.add_argument("--out", type=Path, required=True, help="pose.json to write")
    p.add_argument("--model", type=Path, default=None, help="ONNX regressor (default: the map's, if any)")
    p.add_argument("--no-model", action="store_true", help="use retrieval + ICP even if a model exists")
    p.add_argument("--sensor-height", type=float, default=2.0,
                   help="LiDAR height above the floor for the retrieval candidates [m] (2.0)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Relocalise and write pose.json; exit 0 whether localised or not (see the file's "localised")."""
    import numpy as np

    from perception.io import load_cloud
    from perception.reloc import PoseRegressor, RelocMap, find_model, relocalize
    from sprayplan.io import write_json_atomic

    scan = load_cloud(args.scan, frame="lidar")
    rmap = RelocMap.load(args.map, sensor_height=args.sensor_height)
    model = None if args.no_model else (args.model or find_model(rmap))
    regressor = PoseRegressor(model) if model is not None else None
    if regressor is None:
        print(f"relocalize: no trained model for {args.map}; falling back to Scan Context retrieval + ICP "
              "(train one with: sprayplan train-reloc --map MAP)", file=sys.stderr)
    inten = scan.fields.get("intensity")
    pose = relocalize(np.asarray(scan.points), rmap, regressor,
                      intensity=None if inten is None else np.asarray(inten))
    out = pose.to_json()
    out["model"] = None if model is None else str(model)
    write_json_atomic(args.out, out)
    state = "localised" if pose.localised else f"NOT localised ({pose.reason})"
    print(f"relocalize: {state}: x {pose.x:.3f} y {pose.y:.3f} z {pose.z:.3f} m, yaw "
          f"{np.degrees(pose.yaw):.2f} deg, confidence {pose.confidence:.2f} [{pose.method}] -> {args.out}",
          file=sys.stderr)
    return 0
