"""``sprayplan safety``: obstacles and the passable region from the carrier's infrared camera and radars."""

from __future__ import annotations

import argparse
from pathlib import Path

from kinematics.errors import BadInput

__all__ = ["add_parser", "run", "safety_folder"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "safety", help="people and obstacles (infrared + dual 4D radar) and the passable region",
        description="Run the safety branch (docs/safety.md) on every frame of CAPTURE_DIR/safety/: hybrid "
                    "infrared denoising, the infrared detector, both radars registered into base_link, filtered "
                    "and clustered, decision-level fusion, and the passable region. Writes obstacles.json "
                    "(per obstacle its class, score, position in base_link and distance from the radar origin "
                    "[m]) and, beside it, passable.json and passable.png of the last frame.")
    p.add_argument("capture_dir", type=Path, metavar="CAPTURE_DIR")
    p.add_argument("--out", type=Path, required=True, help="obstacles.json to write")
    p.add_argument("--simulate", type=Path, default=None, metavar="SCENE",
                   help="first write a simulated safety capture of this scene into CAPTURE_DIR/safety/")
    p.add_argument("--frames", type=int, default=1, help="frames to simulate with --simulate (1)")
    p.add_argument("--model", type=Path, default=None, help="infrared ONNX model (default: the shipped one)")
    p.add_argument("--no-detector", action="store_true", help="radar only: every obstacle is class 'obstacle'")
    p.add_argument("--score", type=float, default=0.4, help="lowest detector score kept (0.4)")
    p.add_argument("--roadway-width", type=float, default=None,
                   help="roadway width [m] (default: safety.json roadway.width, else 9.0)")
    p.set_defaults(run=run)


def safety_folder(folder: Path, detector=None, roadway_width: float | None = None, progress=None) -> tuple:
    """(obstacles.json mapping, last frame's ``SafetyResult``) for every frame of ``folder``."""
    from perception.safety import PassableConfig, RadarConfig, SafetyConfig, SafetyPipeline, load_safety_capture

    cap = load_safety_capture(folder)
    width = roadway_width if roadway_width is not None else float(cap.meta.get("roadway", {}).get("width", 9.0))
    carrier = float(cap.meta.get("carrier", {}).get("width", 2.6))
    cfg = SafetyConfig(radar=RadarConfig(roadway_width=width),
                       passable=PassableConfig(roadway_width=width, carrier_width=carrier))
    pipe = SafetyPipeline(cap.mounts, cap.K, cfg, detector)
    wrap = progress or (lambda it, total, label: it)
    frames, result = [], None
    for i in wrap(range(len(cap.frames)), len(cap.frames), "safety"):
        image, clouds = cap.frame(i)
        result = pipe.process(image, clouds)
        frames.append({"id": cap.frames[i].get("id", i), "infrared": cap.frames[i]["infrared"],
                       "obstacles": [o.to_dict() for o in result.obstacles],
                       "timings_ms": {k: round(v, 2) for k, v in result.timings.items()}})
    origin = [round(float(v), 4) for v in result.radar.origin]
    out = {"frame": "base_link", "radar_origin": origin, "distance": "horizontal, radar origin to the nearest "
           "point of the obstacle's cluster [m]", "obstacles": frames[-1]["obstacles"], "frames": frames}
    return out, result


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    import cv2

    from sprayplan.io import write_bytes_atomic, write_json_atomic
    from sprayplan.progress import ProgressBar, progress

    if args.simulate is not None:
        import sim
        from sim.safety_world import SafetyWorld, write_safety_capture

        if args.frames < 1:
            raise BadInput("--frames", f"need at least 1 frame, got {args.frames}")
        scene = sim.load_scene(args.simulate)
        args.capture_dir.mkdir(parents=True, exist_ok=True)
        bar = ProgressBar("simulate")
        write_safety_capture(SafetyWorld(scene), args.capture_dir, args.frames, progress=bar.update)
        bar.close()
        if not (args.capture_dir / "scene.yaml").exists():
            (args.capture_dir / "scene.yaml").write_text(scene.to_yaml(), encoding="utf-8")
    if not args.capture_dir.is_dir():
        raise BadInput(args.capture_dir, "not a folder")
    detector = None
    if not args.no_detector:
        from perception.safety import InfraredDetector
        from perception.safety.detector import default_ir_model_path

        path = args.model or default_ir_model_path()
        if not Path(path).is_file():
            raise BadInput(path, "infrared model not found; train it (python -m training.infrared.train), give "
                           "--model, or run radar only with --no-detector")
        detector = InfraredDetector(path, score_threshold=args.score)
    obstacles, last = safety_folder(args.capture_dir, detector, args.roadway_width, progress)
    write_json_atomic(args.out, obstacles)
    out_dir = args.out.parent
    region = last.passable
    write_json_atomic(out_dir / "passable.json", {**region.to_json(), "obstacles": obstacles["obstacles"]})
    ok, buf = cv2.imencode(".png", region.to_image())
    write_bytes_atomic(out_dir / "passable.png", buf.tobytes())
    near = min((o["distance"] for o in obstacles["obstacles"] if o["distance"] is not None), default=None)
    people = sum(o["class"] == "person" for o in obstacles["obstacles"])
    print(f"{len(obstacles['obstacles'])} obstacles ({people} people), nearest "
          f"{'-' if near is None else f'{near:.2f} m'}, passable {region.area:.1f} m2 -> {args.out}")
    return 0


