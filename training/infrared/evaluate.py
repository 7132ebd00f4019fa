"""mAP@0.5 of the infrared detector, and the same with thermally invisible truth boxes set aside.

A truth box whose thermal contrast (``training.infrared.data.box_contrast``: clean grey levels,
obstacle against the 3 px around it) is below ``INVISIBLE_CONTRAST`` is as good as absent from the
image: a board at the rock's temperature. Such boxes are treated as PASCAL VOC treats its
``difficult`` ones: they are not counted as positives, and a detection whose best-overlapping
truth box (IoU >= 0.5) is one of them is neither a true nor a false positive. This is a
diagnostic beside the plain mAP over every box, which stays the figure of the target: the
detector still finds some of these boards from what they hide (the dark foot of the wall behind
them), so setting them aside can lower an AP as well as raise it. Nothing is dropped from the data.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["INVISIBLE_CONTRAST", "map_with_difficult"]

# grey levels of the 8-bit clean image (4.25 grey levels per deg C): below the 1-grey-level
# quantisation of the image plus the blur's and the denoiser's smearing, 3 levels = 0.7 deg C
INVISIBLE_CONTRAST = 3.0


def map_with_difficult(detections: Mapping[str, Sequence], truth: Mapping[str, Sequence],
                       difficult: Mapping[str, Sequence[bool]], iou_threshold: float = 0.5,
                       classes: Sequence[int] | None = None) -> tuple[float, dict[int, dict]]:
    """VOC mAP (all-point) with ``difficult`` truth boxes ignored.

    detections: key -> [(box, score, class)]; truth: key -> [(box, class)]; difficult: key ->
    one bool per truth box. Returns the mean AP and per class {"ap", "positives", "ignored"}.
    """
    from perception.metrics.average_precision import evaluate_detections

    if classes is None:
        classes = sorted({int(c) for v in truth.values() for _, c in v})
    out = {}
    for c in classes:
        gt, hard = {}, {}
        for k, v in truth.items():
            sel = [i for i, (_, cc) in enumerate(v) if int(cc) == c]
            gt[k] = [v[i][0] for i in sel]
            hard[k] = [bool(difficult[k][i]) for i in sel]
        dets = {k: [(b, s) for b, s, cc in v if int(cc) == c] for k, v in detections.items()}
        r = evaluate_detections(dets, gt, iou_threshold, difficult=hard)
        out[c] = {"ap": r.ap, "positives": r.positives, "ignored": int(sum(sum(h) for h in hard.values()))}
    m = float(np.mean([r["ap"] for r in out.values()])) if out else 0.0
    return m, out
