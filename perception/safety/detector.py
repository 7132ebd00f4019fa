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

__all__ = ["InfraredDetector", "default_ir_model_path"]

DEFAULT_IR_MODEL = "ir_yolo_se.onnx"


def default_ir_model_path() -> Path:
    """The shipped infrared model."""
    return MODELS / DEFAULT_IR_MODEL


class InfraredDetector(ArchDetector):
    """Person / machine / obstacle boxes in an infrared image (defaults: the shipped model, 1 thread).

    One onnxruntime thread: the model needs about 5 ms of CPU per frame, and the other core of a
    2-core computer runs the denoiser and the radars; two threads only spin against each other.
    """

    def __init__(self, model: str | Path | None = None, score_threshold: float = 0.3,
                 iou_threshold: float = 0.45, threads: int = 1) -> None:
        super().__init__(model if model is not None else default_ir_model_path(), score_threshold,
                         iou_threshold, threads)
