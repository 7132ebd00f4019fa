"""mAP@0.5 and latency of an exported ONNX model on a labelled folder (YOLO TXT or VOC XML)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

__all__ = ["evaluate_arrays", "evaluate_folder", "median_latency_ms"]


def evaluate_folder(model: str | Path, folder: str | Path, iou_threshold: float = 0.5,
                    nms_iou: float = 0.45) -> dict:
    """``{"map50", "precision", "recall", "images", "boxes"}`` of ``model`` on ``folder``.

    Detections are kept down to score 0.01 for the AP (the curve needs them); precision and
    recall are those at the detector's default threshold; ``nms_iou`` is the NMS overlap.
    """
    import cv2

    from perception.detection import ArchDetector
    from perception.metrics import evaluate_detections
    from training.datasets import load_folder

    items = load_folder(folder)
    det = ArchDetector(model, score_threshold=0.01, iou_threshold=nms_iou)
    thr = ArchDetector.__init__.__defaults__[1]
    dets, truth, dets_thr = {}, {}, {}
    for it in items:
        img = cv2.imread(str(it.path), cv2.IMREAD_UNCHANGED)
        found = det.detect(img)
        key = it.path.name
        dets[key] = [(d.box, d.score) for d in found]
        dets_thr[key] = [(d.box, d.score) for d in found if d.score >= thr]
        truth[key] = it.boxes
    r = evaluate_detections(dets, truth, iou_threshold)
    rt = evaluate_detections(dets_thr, truth, iou_threshold)
    return {"map50": r.ap, "precision": rt.precision, "recall": rt.recall, "images": len(items),
            "boxes": r.positives}


def evaluate_arrays(model, imgs: np.ndarray, targets: list[np.ndarray], iou_threshold: float = 0.5,
                    nms_iou: float = 0.45, batch: int = 32) -> float:
    """mAP@0.5 of a torch ``training.model.Detector`` on letterboxed arrays (``train.load_arrays``).

    The same decode, score floor 0.01 and NMS as ``ArchDetector``, in input pixels, boxes clipped
    to the input (one class: the first; the images fill the input, as 640x480 renders do). Used to
    choose epochs on a validation set without exporting ONNX.
    """
    import torch

    from perception.detection.nms import nms
    from perception.metrics import evaluate_detections
    from training.model import Decode

    decode = Decode(model.cfg)
    model.eval()
    dets, truth = {}, {}
    with torch.no_grad():
        for s in range(0, len(imgs), batch):
            x = torch.from_numpy(np.ascontiguousarray(imgs[s:s + batch])).float()[:, None] / 255.0
            out = decode(model(x)).numpy()
            w, h = model.cfg.input_size
            out[..., :4] = np.clip(out[..., :4], 0, [w, h, w, h])  # as unletterbox clips to the image
            for k, o in enumerate(out):
                m = np.flatnonzero(o[:, 5] >= 0.01)
                keep = m[nms(o[m, :4], o[m, 5], nms_iou)]
                dets[s + k] = [(b, v) for b, v in zip(o[keep, :4], o[keep, 5], strict=True)]
                truth[s + k] = targets[s + k][:, 1:5]
    return float(evaluate_detections(dets, truth, iou_threshold).ap)


def median_latency_ms(model: str | Path, image: np.ndarray, runs: int = 50, threads: int = 2) -> float:
    """Median wall time of ``ArchDetector.detect`` on ``image`` [ms] (after 5 warm-up runs)."""
    from perception.detection import ArchDetector

    det = ArchDetector(model, threads=threads)
    for _ in range(5):
        det.detect(image)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        det.detect(image)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)
