"""``sprayplan perceive``: spray areas (the bays between steel arches) from a capture folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["add_parser", "debug_images", "run"]

COLOURS = [(255, 128, 0), (0, 200, 0), (0, 220, 255), (255, 0, 255), (0, 128, 255), (255, 255, 0)]  # BGR


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "perceive", help="find the spray areas (bays between arches) in a capture folder",
        description="Detect the steel arches in each camera image (the shipped detector, or boxes "
                    "from --detections), refine them to their edges (HSV, vertical-edge kernels, "
                    "LSD), project the LiDAR scan into the image, cut out the points between "
                    "adjacent arches, cluster them (Kd-tree, --d-th) and write spray_areas.json "
                    "in base_link through the boom's forward kinematics (docs/fusion.md). Finding "
                    "nothing is not an error: the file then has no areas and a 'reason'.")
    p.add_argument("capture_dir", type=Path, metavar="CAPTURE_DIR")
    p.add_argument("--out", type=Path, required=True, help="spray_areas.json to write")
    p.add_argument("--debug", type=Path, default=None, metavar="DIR",
                   help="also write per image an overlay (boxes, refined edges, projected points "
                        "coloured by area) and perceive_stats.json into DIR")
    p.add_argument("--detections", type=Path, default=None, metavar="FILE",
                   help="boxes from a detections.json (sprayplan detect, or any labelling) instead "
                        "of running the detector")
    p.add_argument("--model", type=Path, default=None, help="ONNX detector (default: the shipped one)")
    p.add_argument("--score", type=float, default=0.3, help="lowest detector score kept (0.3)")
    p.add_argument("--d-th", dest="d_th", type=float, default=None,
                   help="clustering radius threshold d_th [m] (0.3)")
    p.add_argument("--no-lines", dest="lines", action="store_false",
                   help="use the detector's boxes as the arches' edges (no line refinement)")
    p.add_argument("--no-reselect", dest="reselect", action="store_false",
                   help="keep each capture's own selection: do not select the bays again between the "
                        "arch planes merged over all captures (default with two captures or more: "
                        "select again; docs/fusion.md, step 8)")
    p.add_argument("--urdf", type=Path, default=None, help="robot URDF (default: the shipped boom)")
    p.set_defaults(run=run)


def debug_images(folder: Path, results, captures: list[dict], out_dir: Path) -> list[Path]:
    """Overlay PNGs of every capture; returns the files written.

    Detector boxes red, refined edges yellow, LiDAR points in the image grey, those of each
    found bay in its colour, the reason for finding nothing in red at the bottom.
    """
    import cv2

    from sprayplan.io import write_bytes_atomic

    written = []
    for res, cap in zip(results, captures, strict=True):
        img = cv2.imread(str(folder / cap["image"]), cv2.IMREAD_UNCHANGED)
        vis = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else np.ascontiguousarray(img[..., :3])
        h, w = vis.shape[:2]
        proj = res.projection
        if proj is not None:
            for u, v in np.round(proj.uv).astype(int):
                if 0 <= u < w and 0 <= v < h:
                    vis[v, u] = (160, 160, 160)
            for k, b in enumerate(res.bays):
                m = np.isin(proj.index, b.raw_index)
                for u, v in np.round(proj.uv[m]).astype(int):
                    cv2.circle(vis, (int(u), int(v)), 1, COLOURS[k % len(COLOURS)], -1)
        for e in res.arches:
            x1, y1, x2, y2 = (int(round(t)) for t in e.box)
            cv2.rectangle(vis, (x1, y1), (max(x1, x2 - 1), max(y1, y2 - 1)), (0, 0, 255), 1)
            a = np.arange(*e.a_range)
            for c in e.bounds(a):
                pts = np.round(e.to_image(a, c)).astype(np.int32).reshape(-1, 1, 2)
                cv2.polylines(vis, [pts], False, (0, 255, 255), 1)
        if res.reason:
            cv2.putText(vis, res.reason[-90:], (5, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 255), 1)
        ok, buf = cv2.imencode(".png", vis)
        written.append(write_bytes_atomic(out_dir / (Path(cap["image"]).stem + "_perceive.png"), buf.tobytes()))
    return written


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from dataclasses import replace

    from kinematics.robot import load_robot
    from perception.area import areas_to_json
    from perception.fusion import FusionConfig, load_detections, perceive_folder, read_captures
    from sprayplan.io import write_json_atomic
    from sprayplan.progress import progress

    if not args.capture_dir.is_dir():
        raise BadInput(args.capture_dir, "not a folder")
    cfg = FusionConfig(refine_lines=args.lines, reselect=args.reselect)
    if args.d_th is not None:
        cfg = replace(cfg, d_th=args.d_th)
    cfg.validate()
    robot = load_robot(args.urdf) if args.urdf else load_robot()
    detections = load_detections(args.detections) if args.detections else None
    detector = None
    if detections is None:
        from perception.detection import ArchDetector

        detector = ArchDetector(args.model, score_threshold=args.score)
    areas, stats = perceive_folder(args.capture_dir, robot, detector=detector, detections=detections,
                                   config=cfg, progress=progress, keep_results=args.debug is not None)
    doc = areas_to_json(areas)
    if not areas:
        doc["reason"] = stats["reason"]
    write_json_atomic(args.out, doc)
    if args.debug is not None:
        results = stats.pop("results")
        debug_images(args.capture_dir, results, read_captures(args.capture_dir), args.debug)
        write_json_atomic(args.debug / "perceive_stats.json", stats)
    n = sum(len(a.points) for a in areas)
    print(f"{len(areas)} spray areas ({n} points) from {len(stats['captures'])} captures -> {args.out}")
    if not areas:
        print(f"no spray area: {stats['reason']}", file=sys.stderr)
    return 0
