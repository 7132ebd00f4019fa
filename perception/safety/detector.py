"""The infrared obstacle detector (onnxruntime): the arch detector's runtime with the IR model.

The shipped model (perception/models/ir_yolo_se.onnx, model card beside it) is seed 001's
lightweight YOLOv5 (one channel at 384 x 288, halved channels, SE in the C3 blocks), trained
by training/infrared/. Its graph has the same contract as the arch detector's (ONNX metadata
``detector_config``; rows [x1, y1, x2, y2, confidence, class scores]), so letterbox, decode and
NMS are ``perception.detection.ArchDetector``'s.
"""

from __future__ import annotations

from pathlib import Path

from perception.detection.detector import MODELS, ArchDetector
from perception.detection.nms import nms

__all__ = ["InfraredDetector", "default_ir_model_path"]

DEFAULT_IR_MODEL = "ir_yolo_se.onnx"


def default_ir_model_path() -> Path:
    """The shipped infrared model."""
    return MODELS / DEFAULT_IR_MODEL


class InfraredDetector(ArchDetector):
    """Person / machine / obstacle boxes in an infrared image (defaults: the shipped model, 1 thread).

    The default score threshold 0.4 is the model card's operating point (0.27 false boxes a frame
    at 0.4, 0.80 at 0.3, on the simulated test set); boxes of different classes overlapping
    by more than ``agnostic_iou`` are one thing, and only the best-scored is kept.

    One onnxruntime thread: the model needs about 5 ms of CPU per frame, and the other core of a
    2-core computer runs the denoiser and the radars; two threads only spin against each other.
    """

    def __init__(self, model: str | Path | None = None, score_threshold: float = 0.4,
                 iou_threshold: float = 0.45, threads: int = 1, agnostic_iou: float = 0.7) -> None:
        super().__init__(model if model is not None else default_ir_model_path(), score_threshold,
                         iou_threshold, threads)
        self.agnostic_iou = float(agnostic_iou)

    def detect(self, image):
        """Per-class NMS, then across classes: one thing gets one class (the best-scored box)."""
        import numpy as np

        dets = super().detect(image)
        if len(dets) < 2:
            return dets
        keep = nms(np.array([d.box for d in dets]), np.array([d.score for d in dets]), self.agnostic_iou)
        return [dets[i] for i in sorted(keep)]
