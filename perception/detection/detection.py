"""The ``Detection`` record: one box found in one image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["Detection"]


@dataclass(frozen=True)
class Detection:
    """A detected object.

    box: (x1, y1, x2, y2) in the original image [px, pixel edges: pixel (r, c) covers
    x in [c, c + 1)]; score: class-specific confidence in [0, 1] (seed 000, eq. (4));
    class_id: index into the model's classes; label: the class name.
    """

    box: tuple[float, float, float, float]
    score: float
    class_id: int = 0
    label: str = "arch"

    def validate(self) -> Detection:
        """Raise ``BadInput`` unless x1 <= x2, y1 <= y2, all finite and score in [0, 1]."""
        b = np.asarray(self.box, dtype=float)
        if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] < b[0] or b[3] < b[1]:
            raise BadInput("box", f"expected finite [x1, y1, x2, y2] with x1 <= x2, y1 <= y2, got {self.box}")
        if not 0.0 <= self.score <= 1.0:
            raise BadInput("score", f"expected a value in [0, 1], got {self.score}")
        return self

    def to_dict(self) -> dict:
        """``{"box", "score", "class"}`` as in detections.json (class: the label)."""
        return {"box": [round(float(v), 2) for v in self.box], "score": round(float(self.score), 4),
                "class": self.label}
