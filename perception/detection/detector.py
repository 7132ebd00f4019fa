"""Arch detection with onnxruntime: letterbox, one session run, decode, NMS.

The ONNX graph (training/export.py) takes (1, 1, H, W) float32 grey in [0, 1] and returns
(1, A, 5 + N) rows ``[x1, y1, x2, y2, confidence, score_1..score_N]`` in input pixels, the
scores already class-specific (seed 000, eq. (4)). Its metadata ``detector_config`` holds
the training/config.py record (input size, classes).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput, SprayplanError
from perception.detection.detection import Detection
from perception.detection.letterbox import letterbox, to_gray, unletterbox
from perception.detection.nms import nms

__all__ = ["ArchDetector", "default_model_path"]

MODELS = Path(__file__).resolve().parent.parent / "models"
DEFAULT_MODEL = "arch_darknet_tiny_int8.onnx"


def default_model_path() -> Path:
    """The shipped model (perception/models/, see its model card)."""
    return MODELS / DEFAULT_MODEL


class ArchDetector:
    """A loaded model; build once, call ``detect`` per image.

    Args:
        model: ONNX file (default: the shipped model).
        score_threshold: lowest class-specific score kept.
        iou_threshold: NMS overlap above which the lower-scored box is dropped.
        threads: onnxruntime intra-op threads (0: its default).

    """

    def __init__(self, model: str | Path | None = None, score_threshold: float = 0.3,
                 iou_threshold: float = 0.45, threads: int = 0) -> None:
        import onnxruntime as ort

        self.path = Path(model) if model is not None else default_model_path()
        if not self.path.is_file():
            raise BadInput(self.path, "model file not found; give an .onnx exported by training/export.py")
        if not 0 <= score_threshold <= 1 or not 0 <= iou_threshold <= 1:
            raise BadInput("thresholds", f"score and IoU thresholds must be in [0, 1], got "
                                         f"{score_threshold}, {iou_threshold}")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own Fail/InvalidGraph types
            raise BadInput(self.path, f"onnxruntime cannot load the model: {e}") from e
        meta = self.session.get_modelmeta().custom_metadata_map
        if "detector_config" not in meta:
            raise BadInput(self.path, "no 'detector_config' metadata; export it with training/export.py")
        cfg = json.loads(meta["detector_config"])
        self.input_size = tuple(int(v) for v in cfg["input_size"])
        self.classes = tuple(cfg["classes"])
        self.input_name = self.session.get_inputs()[0].name
        self.score_threshold = float(score_threshold)
        self.iou_threshold = float(iou_threshold)

    def preprocess(self, image: np.ndarray) -> tuple[np.ndarray, float, tuple[float, float]]:
        """(1, 1, H, W) float32 input, scale and padding of the letterbox."""
        canvas, s, pad = letterbox(to_gray(image), self.input_size)
        return canvas[None, None].astype(np.float32) / 255.0, s, pad

    def raw(self, x: np.ndarray) -> np.ndarray:
        """The session's (A, 5 + N) output for a preprocessed input."""
        try:
            return self.session.run(None, {self.input_name: x})[0][0]
        except Exception as e:
            raise SprayplanError(f"onnxruntime inference failed on {self.path.name}: {e}") from e

    def detect(self, image: np.ndarray) -> list[Detection]:
        """Detections in ``image`` (grey or BGR, any size), highest score first, per class NMS."""
        img = np.asarray(image)
        x, s, pad = self.preprocess(img)
        out = self.raw(x)
        boxes = out[:, :4]
        result: list[Detection] = []
        for c, name in enumerate(self.classes):
            sc = out[:, 5 + c]
            m = np.flatnonzero(sc >= self.score_threshold)
            if not len(m):
                continue
            keep = m[nms(boxes[m], sc[m], self.iou_threshold)]
            b = unletterbox(boxes[keep], s, pad, img.shape[:2])
            for bb, v in zip(b, sc[keep], strict=True):
                if bb[2] > bb[0] and bb[3] > bb[1]:
                    result.append(Detection(tuple(float(t) for t in bb), float(v), c, name))
        result.sort(key=lambda d: -d.score)
        return result
