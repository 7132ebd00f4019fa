"""``sprayplan detect``: steel-arch boxes in every camera image of a capture folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from kinematics.errors import BadInput

__all__ = ["add_parser", "detect_folder", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "detect", help="detect the steel arches in a capture folder's camera images",
        description="Run the shipped arch detector (perception/models/, see its model card) on "
                    "every image listed in CAPTURE_DIR/captures.json (or, without one, every "
                    "PNG/JPG under CAPTURE_DIR/camera/ or CAPTURE_DIR) and write "
                    "detections.json (docs/ARCHITECTURE.md).")
    p.add_argument("capture_dir", type=Path, metavar="CAPTURE_DIR")
    p.add_argument("--out", type=Path, required=True, help="detections.json to write")
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: the shipped one)")
    p.add_argument("--score", type=float, default=0.3, help="lowest score kept (0.3)")
    p.add_argument("--iou", type=float, default=0.45, help="NMS IoU threshold (0.45)")
    p.add_argument("--overlay", type=Path, default=None, metavar="DIR",
                   help="also write each image with its boxes drawn into DIR")
    p.set_defaults(run=run)


def _images(folder: Path) -> list[str]:
    cap = folder / "captures.json"
    if cap.is_file():
        try:
            data = json.loads(cap.read_text(encoding="utf-8"))
            files = [c["image"] for c in data["captures"] if c.get("image")]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise BadInput(cap, f"expected {{'captures': [{{'image': 'camera/000.png', ...}}]}}: {e}") from e
        return files
    base = folder / "camera" if (folder / "camera").is_dir() else folder
    files = sorted(str(p.relative_to(folder)) for p in base.iterdir()
                   if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
    if not files:
        raise BadInput(folder, "no captures.json and no images under camera/ or in the folder")
    return files


def detect_folder(folder: Path, detector, overlay: Path | None = None, progress=None) -> dict:
    """The detections.json mapping for every image of ``folder``."""
    import cv2

    from sprayplan.io import write_bytes_atomic

    wrap = progress or (lambda it, total, label: it)
    out = []
    files = _images(folder)
    for rel in wrap(files, len(files), "detect"):
        path = folder / rel
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise BadInput(path, "cannot read the image (missing or not PNG/JPEG)")
        dets = detector.detect(img)
        out.append({"file": rel, "detections": [d.to_dict() for d in dets]})
        if overlay is not None:
            vis = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img[..., :3].copy()
            for d in dets:
                x1, y1, x2, y2 = (int(round(v)) for v in d.box)
                cv2.rectangle(vis, (x1, y1), (max(x1, x2 - 1), max(y1, y2 - 1)), (0, 0, 255), 2)
                cv2.putText(vis, f"{d.label} {d.score:.2f}", (x1 + 3, max(12, y1 + 14)),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 255), 1)
            ok, buf = cv2.imencode(".png", vis)
            write_bytes_atomic(overlay / (Path(rel).stem + "_overlay.png"), buf.tobytes())
    return {"images": out}


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from perception.detection import ArchDetector
    from sprayplan.io import write_json_atomic
    from sprayplan.progress import progress

    if not args.capture_dir.is_dir():
        raise BadInput(args.capture_dir, "not a folder")
    detector = ArchDetector(args.model, score_threshold=args.score, iou_threshold=args.iou)
    result = detect_folder(args.capture_dir, detector, args.overlay, progress)
    write_json_atomic(args.out, result)
    n = sum(len(i["detections"]) for i in result["images"])
    print(f"{n} arches in {len(result['images'])} images -> {args.out}")
    return 0
