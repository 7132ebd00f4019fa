"""``sprayplan thickness --before A --after B --out thickness.ply``: measured sprayed thickness."""

from __future__ import annotations

import argparse
from pathlib import Path

from kinematics.errors import BadInput

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "thickness", help="sprayed thickness between a before and an after scan",
        description="Measure the thickness along the surface normal at every point of the before "
                    "scan (both scans in one frame, x along the tunnel axis); write a PLY of the "
                    "before points with a float property 'thickness' [m] (NaN where unmeasured) "
                    "and colours, and thickness.json with overall and per-bay statistics beside it.")
    p.add_argument("--before", type=Path, required=True, help="scan before spraying (.pcd .ply .xyz .csv)")
    p.add_argument("--after", type=Path, required=True, help="scan after spraying, same frame")
    p.add_argument("--out", type=Path, required=True, help="output PLY (thickness.ply)")
    p.add_argument("--bay-length", type=float, default=1.0,
                   help="bay length along x for the statistics [m] (1.0), unless --arches")
    p.add_argument("--arches", default=None, metavar="X1,X2,..",
                   help="arch positions along x [m]; bays lie between consecutive arches")
    p.add_argument("--target-thickness", type=float, default=None,
                   help="target thickness [m]; adds the share within +-10 %% per bay")
    p.add_argument("--max-thickness", type=float, default=0.5,
                   help="larger gaps count as unmeasured [m] (0.5)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Measure and write the PLY and the JSON; returns the exit code."""
    from perception.cloud import PointCloud
    from perception.io import encode_ply, load_cloud
    from perception.thickness import (
        ThicknessConfig,
        bay_ranges,
        measure_thickness,
        thickness_colours,
        thickness_summary,
    )
    from sprayplan.io import write_bytes_atomic, write_json_atomic

    arches = None
    if args.arches:
        try:
            arches = [float(v) for v in args.arches.split(",")]
        except ValueError as e:
            raise BadInput("--arches", f"expected comma-separated numbers, got {args.arches!r}") from e
        if len(arches) < 2:
            raise BadInput("--arches", "expected at least two arch positions")
    if args.out.suffix.lower() != ".ply":
        raise BadInput("--out", f"expected a .ply file name, got {args.out}")
    before = load_cloud(args.before, frame="scan")
    after = load_cloud(args.after, frame="scan")
    cfg = ThicknessConfig(max_thickness=args.max_thickness)
    try:
        res = measure_thickness(PointCloud(before.points, frame="scan"), PointCloud(after.points, frame="scan"),
                                cfg)
    except BadInput as e:  # name the files, not the tool's arguments
        raise BadInput(f"{args.before} / {args.after}", e.reason) from e
    summary = thickness_summary(res, bay_ranges(res.points[:, 0], args.bay_length, arches),
                                target=args.target_thickness)
    summary.update({"before": str(args.before), "after": str(args.after), "ply": args.out.name})
    cloud = PointCloud(res.points, {"thickness": res.thickness.astype("float32")}, "scan")
    write_bytes_atomic(args.out, encode_ply(cloud, thickness_colours(res.thickness)))
    write_json_atomic(args.out.with_suffix(".json"), summary)
    a = summary["all"]
    med = "n/a" if a["median"] is None else f"{a['median'] * 1000:.1f} mm"
    print(f"thickness: {a['measured']} of {a['count']} points measured, median {med}; "
          f"wrote {args.out} and {args.out.with_suffix('.json').name}")
    return 0
