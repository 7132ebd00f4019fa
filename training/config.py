"""The detector's shape: one frozen record, saved beside the weights and in the ONNX metadata."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from kinematics.errors import BadInput

__all__ = ["DetectorConfig"]


@dataclass(frozen=True)
class DetectorConfig:
    """Widths and anchors of the Darknet-style detector (training/model.py).

    input_size: (width, height) of the network input [px] (the letterboxed image).
    stages: output channels of the four stages; stage_strides: their strides (after the
    stride-2 stem: total strides 4, 8, 16, 16 by default, so that the output grid is fine
    enough for arches a few cells apart).
    mids: bottleneck channels of each stage's residual unit.
    route: channels of the stride-2 DBL that brings stage ``route_from`` (stride 8) down to
    the output stride, concatenated with stage 4 instead of upsampling (seed 000, III.B.2).
    head: channels of the head's 1x1 and 3x3 DBLs.
    anchors: B (w, h) anchor sizes [input px]; classes: class names (N = len).
    """

    input_size: tuple[int, int] = (256, 192)
    stem: int = 16
    stages: tuple[int, ...] = (32, 64, 96, 128)
    stage_strides: tuple[int, ...] = (2, 2, 2, 1)
    mids: tuple[int, ...] = (16, 32, 48, 64)
    route: int = 64
    route_from: int = 1
    head: tuple[int, int] = (128, 128)
    anchors: tuple[tuple[float, float], ...] = ((250.0, 20.0), (250.0, 40.0), (180.0, 80.0))
    classes: tuple[str, ...] = ("arch",)
    stride: int = field(default=16)

    def validate(self) -> DetectorConfig:
        """Raise ``BadInput`` on inconsistent widths or sizes; returns self."""
        w, h = self.input_size
        if w % self.stride or h % self.stride:
            raise BadInput("input_size", f"{self.input_size} must be multiples of {self.stride}")
        if len(self.stages) != 4 or len(self.mids) != 4 or len(self.stage_strides) != 4:
            raise BadInput("stages", "expected 4 stage widths, strides and residual widths")
        total = 2 * int(np.prod(self.stage_strides))
        route = 2 * int(np.prod(self.stage_strides[:self.route_from + 1])) * 2
        if total != self.stride or route != self.stride:
            raise BadInput("stage_strides", f"stem x stages gives stride {total} and the route {route}; "
                                            f"both must equal stride {self.stride}")
        if not self.anchors or not self.classes:
            raise BadInput("anchors", "need at least one anchor and one class")
        return self

    @property
    def grid(self) -> tuple[int, int]:
        """(columns, rows) of output cells."""
        return (self.input_size[0] // self.stride, self.input_size[1] // self.stride)

    def to_json(self) -> str:
        """JSON text of every field."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> DetectorConfig:
        """The record from ``to_json`` text."""
        d = json.loads(text)
        d["anchors"] = tuple(tuple(a) for a in d["anchors"])
        for k in ("input_size", "stages", "stage_strides", "mids", "head", "classes"):
            d[k] = tuple(d[k])
        return cls(**d).validate()
