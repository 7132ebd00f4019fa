"""The infrared detector's configuration (stored in the ONNX metadata as ``detector_config``)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

from kinematics.errors import BadInput

__all__ = ["IRConfig"]


@dataclass(frozen=True)
class IRConfig:
    """Network and loss settings.

    Attributes:
        input_size: (width, height) [px] (seed: 384 x 288, one channel).
        classes: class names.
        widths: channels of the five backbone stages (YOLOv5s halved twice over is
            (8, 16, 32, 64, 128); the seed halves YOLOv5s once: (16, 32, 64, 128, 256)).
        depth: bottlenecks per C3 block.
        strides: of the three detection scales (P3, P4, P5).
        anchors: three (w, h) anchors per scale [input px], nine in all, small to large.
        se_ratio: SE reduction ratio r.
        box_gain, obj_gain, cls_gain: loss weights (lambda_coord is box_gain); smooth_l1:
            alpha of the Smooth-L1 term; gamma: focal exponent; ema: sliding average of the
            positive / negative counts of the dynamic weights; neg_floor: least negative weight
            beta (0: the seed's beta = N_pos / N alone, which on simulated frames left the
            background at confidences of 0.3-0.5; 0.25 is RetinaNet's alpha).

    """

    input_size: tuple[int, int] = (384, 288)
    classes: tuple[str, ...] = ("person", "machine", "obstacle")
    widths: tuple[int, ...] = (8, 16, 32, 64, 128)
    depth: int = 1
    strides: tuple[int, ...] = (8, 16, 32)
    anchors: tuple = ((8, 14), (14, 34), (26, 62), (40, 96), (70, 60), (60, 150), (110, 110), (150, 200),
                      (260, 220))
    se_ratio: int = 4
    box_gain: float = 1.0
    obj_gain: float = 1.0
    cls_gain: float = 0.5
    smooth_l1: float = 0.5
    gamma: float = 2.0
    ema: float = 0.9
    neg_floor: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "input_size", tuple(int(v) for v in self.input_size))
        object.__setattr__(self, "classes", tuple(self.classes))
        object.__setattr__(self, "widths", tuple(int(v) for v in self.widths))
        object.__setattr__(self, "strides", tuple(int(v) for v in self.strides))
        object.__setattr__(self, "anchors", tuple(tuple(float(x) for x in a) for a in self.anchors))
        self.validate()

    def validate(self) -> IRConfig:
        """``BadInput`` on inconsistent sizes."""
        w, h = self.input_size
        if len(self.widths) != 5 or len(self.strides) != 3 or len(self.anchors) != 9 or not self.classes:
            raise BadInput("IRConfig", "need 5 widths, 3 strides, 9 anchors and at least one class")
        if w % 32 or h % 32:
            raise BadInput("IRConfig", f"input_size {self.input_size} must be multiples of 32")
        return self

    def to_json(self) -> str:
        """JSON text of every field."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> IRConfig:
        """Inverse of ``to_json``."""
        return cls(**json.loads(text))
