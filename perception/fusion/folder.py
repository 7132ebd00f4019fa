"""A capture folder (docs/ARCHITECTURE.md) to spray areas in ``base_link``."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.area import SprayArea
from perception.camera import load_calib
from perception.fusion.merge import merge_captures, select_between_merged
from perception.fusion.pipeline import CaptureResult, FusionConfig, perceive_capture
from perception.io import load_cloud

__all__ = ["load_detections", "perceive_folder", "read_captures"]


def read_captures(folder: str | Path) -> list[dict]:
    """The ``captures`` list of ``folder/captures.json``, each with ``lidar``, ``image``, ``joints``."""
    path = Path(folder) / "captures.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        caps = data["captures"]
        if not isinstance(caps, list):
            raise TypeError("'captures' is not a list")
    except OSError as e:
        raise BadInput(path, f"cannot read: {e.strerror or e}") from e
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise BadInput(path, f"expected {{'captures': [{{'joints', 'lidar', 'image'}}, ...]}}: {e}") from e
    for i, c in enumerate(caps):
        if not isinstance(c, dict) or not c.get("lidar") or not c.get("image"):
            raise BadInput(path, f"capture #{i} needs 'lidar' and 'image' paths")
    return caps


def load_detections(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A detections.json (``sprayplan detect``) as image path -> (boxes (K, 4), scores (K,))."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        out = {}
        for im in data["images"]:
            d = im["detections"]
            out[im["file"]] = (np.array([x["box"] for x in d], dtype=float).reshape(-1, 4),
                               np.array([x.get("score", 1.0) for x in d], dtype=float))
        return out
    except OSError as e:
        raise BadInput(path, f"cannot read: {e.strerror or e}") from e
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise BadInput(path, f"expected detections.json {{'images': [{{'file', 'detections': "
                             f"[{{'box', 'score'}}]}}]}}: {e}") from e


def perceive_folder(folder: str | Path, robot, detector=None,
                    detections: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                    config: FusionConfig | None = None,
                    progress: Callable[[Iterable, int, str], Iterable] | None = None,
                    keep_results: bool = False, keep_first: bool = False) -> tuple[list[SprayArea], dict]:
    """Spray areas in the robot's base frame from every capture of ``folder``, and statistics.

    Boxes come from ``detector`` (perception.detection.ArchDetector) or, for images listed in
    ``detections``, from there. With ``config.reselect`` (the default) and two captures or more,
    each capture's bays are then selected again in its scan between the merged arch planes
    (``select_between_merged``) and the areas built from those. The statistics hold per capture the
    counts, per-stage times [s] and any reason for finding nothing, the total stage times, and
    ``reason`` when no area was found; with ``keep_results`` also the ``CaptureResult`` records
    under ``results`` (the second selection's where there was one); with ``keep_first`` the
    areas of the first selection (what the images showed) under ``first_areas``.
    """
    cfg = config or FusionConfig()
    folder = Path(folder)
    if not folder.is_dir():
        raise BadInput(folder, "not a folder")
    t0 = time.perf_counter()
    calib_path = folder / "calib.yaml"
    calib = load_calib(calib_path)
    caps = read_captures(folder)
    if detector is None and detections is None:
        raise BadInput(folder, "no detector and no detections given")
    wrap = progress or (lambda it, total, label: it)
    results: list[CaptureResult] = []
    scans: list[tuple[np.ndarray, np.ndarray]] = []  # (points, T_base_lidar) for the second selection
    per = []
    load_s = time.perf_counter() - t0
    for c in wrap(caps, len(caps), "perceive"):
        t = time.perf_counter()
        q = c.get("joints")
        if q is None:
            raise BadInput(folder / "captures.json", f"capture {c.get('id')} has no joints: perceive needs "
                           "the boom's joint values to bring the areas into base_link (sprayplan import --joints)")
        cloud = load_cloud(folder / c["lidar"])
        image = _read_image(folder / c["image"])
        load_s += time.perf_counter() - t
        T_base_lidar = robot.T_base_frame(np.asarray(q, dtype=float), "lidar")
        if detections is not None and c["image"] in detections:
            boxes, scores = detections[c["image"]]
            res = perceive_capture(cloud.points, image, calib, boxes=boxes, scores=scores,
                                   T_frame_lidar=T_base_lidar, frame=robot.base, config=config,
                                   source=str(c["image"]), calib_source=str(calib_path))
        else:
            if detector is None:
                raise BadInput(folder, f"{c['image']} is not in the detections given")
            res = perceive_capture(cloud.points, image, calib, detector=detector, T_frame_lidar=T_base_lidar,
                                   frame=robot.base, config=config, source=str(c["image"]),
                                   calib_source=str(calib_path))
        results.append(res)
        scans.append((cloud.points, T_base_lidar))
        proj = res.projection
        per.append({"id": c.get("id"), "image": c["image"], "points": len(cloud),
                    "in_image": 0 if proj is None else len(proj.index),
                    "behind_camera": 0 if proj is None else proj.behind,
                    "arches": len(res.arches), "bays": len(res.bays),
                    "bay_points": [len(b.raw_index) for b in res.bays],
                    "reason": res.reason, "notes": res.notes, "times_s": res.times})
    t = time.perf_counter()
    areas, reason = merge_captures(results, voxel=cfg.voxel, d_th=cfg.d_th, min_cluster_share=cfg.min_cluster_share)
    stages: dict[str, float] = {"load": load_s}
    for r in results:
        for k, v in r.times.items():
            stages[k] = stages.get(k, 0.0) + v
    stages["merge"] = time.perf_counter() - t
    first_areas = areas
    if cfg.reselect and areas and len(results) > 1:  # one capture: its planes are the merged ones
        t = time.perf_counter()
        again, areas2 = select_between_merged(results, scans, areas, calib, cfg, progress=progress)
        if areas2:
            areas, results = areas2, again
            for p, r in zip(per, again, strict=True):
                p["bays_between_merged_planes"] = len(r.bays)
                p["bay_points_between_merged_planes"] = [len(b.raw_index) for b in r.bays]
        stages["reselect"] = time.perf_counter() - t
    stats = {"captures": per, "stage_times_s": stages, "areas": len(areas), "reason": reason}
    if keep_results:
        stats["results"] = results
    if keep_first:
        stats["first_areas"] = first_areas
    return areas, stats


def _read_image(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BadInput(path, "cannot read the image (missing or not PNG/JPEG)")
    if img.dtype != np.uint8:
        img = (img / max(1, img.max()) * 255).astype(np.uint8) if img.dtype != np.uint8 else img
    return img
