"""``sprayplan import BAG --out CAPTURE_DIR``: a recording turned into a capture folder."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["add_parser", "run"]

JOINT_NAMES = ["slew", "lift", "telescope", "wrist_roll", "nozzle_tilt"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand ``import``."""
    p = sub.add_parser(
        "import", help="turn a ROS bag into a capture folder",
        description="Read every point cloud (sensor_msgs/PointCloud2 or velodyne_msgs/VelodyneScan, "
                    "VLP-16 packets decoded by sprayplan) from a ROS 1 .bag or ROS 2 bag folder "
                    "(.db3 or .mcap) and write the capture folder of docs/ARCHITECTURE.md: "
                    "lidar/NNN.pcd (fields x y z intensity ring) and captures.json.")
    p.add_argument("bag", type=Path, help="ROS 1 .bag file or ROS 2 bag folder")
    p.add_argument("--out", type=Path, required=True, help="capture folder to write")
    p.add_argument("--topic", action="append", default=None,
                   help="point cloud topic to import (repeatable; default: all)")
    p.add_argument("--joints", type=float, nargs=5, default=None, metavar="Q",
                   help="boom joints during the recording, in the order "
                        f"{' '.join(JOINT_NAMES)} [m, rad] (default: unknown, written as null)")
    p.add_argument("--every", type=int, default=1, help="keep every Nth scan (1)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Decode the bag and write the folder; returns the exit code."""
    from perception.cloud import PointCloud
    from perception.io import drop_nonfinite, encode_pcd, read_bag_clouds
    from sprayplan.io import write_bytes_atomic, write_json_atomic
    from sprayplan.progress import progress

    if args.every < 1:
        raise BadInput("--every", f"expected an integer >= 1, got {args.every}")
    out: Path = args.out
    captures = []
    t0 = None
    dropped = 0
    for i, item in enumerate(progress(read_bag_clouds(args.bag, args.topic), total=None, label="import")):
        if i % args.every:
            continue
        cloud, n_bad = drop_nonfinite(item.cloud, f"{args.bag}:{item.topic}")
        dropped += n_bad
        fields = {"intensity": cloud.fields.get("intensity", np.zeros(len(cloud))).astype(np.float32),
                  "ring": cloud.fields.get("ring", np.zeros(len(cloud), np.uint16)).astype(np.uint16)}
        if "time" in cloud.fields:
            fields["time"] = cloud.fields["time"].astype(np.float32)
        k = len(captures)
        rel = f"lidar/{k:03d}.pcd"
        write_bytes_atomic(out / rel, encode_pcd(PointCloud(cloud.points, fields, "lidar")))
        t0 = item.stamp if t0 is None else t0
        captures.append({"id": k, "joints": list(args.joints) if args.joints else None, "lidar": rel,
                         "image": None, "time": round(item.stamp - t0, 9), "topic": item.topic,
                         "frame_id": item.frame_id, "points": len(cloud)})
    if not captures:
        raise BadInput(args.bag, "the bag holds no complete point cloud")
    write_json_atomic(out / "captures.json", {"joint_names": JOINT_NAMES, "rig_pose": None,
                                              "source": str(args.bag), "captures": captures})
    print(f"imported {len(captures)} clouds from {args.bag} into {out}"
          + (f" ({dropped} non-finite points dropped)" if dropped else ""))
    return 0
