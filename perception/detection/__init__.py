"""Arch detection in camera images with the shipped ONNX model (seed 000, III.B.2)."""

from perception.detection.detection import Detection
from perception.detection.detector import ArchDetector, default_model_path
from perception.detection.letterbox import letterbox, unletterbox
from perception.detection.nms import nms

__all__ = ["ArchDetector", "Detection", "default_model_path", "letterbox", "nms", "unletterbox"]
