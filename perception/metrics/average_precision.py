"""Precision, recall, AP and mAP at an IoU threshold, PASCAL VOC style (all-point interpolation).

Matching (VOC): per class, detections of all images sorted by score, highest first; each is a
true positive when its best-overlapping ground-truth box of the same image has IoU >= the
threshold and was not matched before, else a false positive. AP is the area under the
precision-recall curve after making precision monotone (VOC 2010+ "all points").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from perception.metrics.iou import box_iou

__all__ = ["ClassAP", "average_precision", "evaluate_detections", "mean_average_precision"]


@dataclass(frozen=True)
class ClassAP:
    """The evaluation of one class.

    ap: average precision; precision, recall: at the last detection (all detections kept);
    curve_precision, curve_recall: (D,) cumulative curves in score order; positives: number
    of ground-truth boxes; detections: number of detections.
    """

    ap: float
    precision: float
    recall: float
    curve_precision: np.ndarray
    curve_recall: np.ndarray
    positives: int
    detections: int


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC all-point AP from cumulative recall and precision curves (score order)."""
    r = np.r_[0.0, np.asarray(recall, dtype=float), 1.0]
    p = np.r_[0.0, np.asarray(precision, dtype=float), 0.0]
    p = np.maximum.accumulate(p[::-1])[::-1]
    i = np.flatnonzero(r[1:] != r[:-1])
    return float(np.sum((r[i + 1] - r[i]) * p[i + 1]))


def evaluate_detections(detections: Mapping[str, Sequence], truth: Mapping[str, Sequence],
                        iou_threshold: float = 0.5,
                        difficult: Mapping[str, Sequence[bool]] | None = None) -> ClassAP:
    """Evaluate one class.

    detections: image key -> sequence of ``(box [x1, y1, x2, y2], score)``;
    truth: image key -> sequence of boxes. Images missing from ``detections`` have none.
    difficult: image key -> one bool per truth box; as in VOC, a difficult box is not a
    positive, and a detection matched to it counts neither way.
    """
    rows = []
    for key, dets in detections.items():
        for box, score in dets:
            rows.append((float(score), key, np.asarray(box, dtype=float)))
    rows.sort(key=lambda r: -r[0])
    gt = {k: np.asarray(v, dtype=float).reshape(-1, 4) for k, v in truth.items()}
    used = {k: np.zeros(len(v), bool) for k, v in gt.items()}
    hard = {k: (np.asarray(difficult[k], bool).reshape(-1) if difficult is not None and k in difficult
                else np.zeros(len(v), bool)) for k, v in gt.items()}
    positives = int(sum((~h).sum() for h in hard.values()))
    tp, keep = np.zeros(len(rows)), np.ones(len(rows), bool)
    for i, (_, key, box) in enumerate(rows):
        g = gt.get(key)
        if g is None or not len(g):
            continue
        iou = box_iou(box[None], g)[0]
        j = int(np.argmax(iou))
        if iou[j] >= iou_threshold:
            if hard[key][j]:
                keep[i] = False
            elif not used[key][j]:
                used[key][j] = True
                tp[i] = 1
    tp = tp[keep]
    rows = [r for r, k in zip(rows, keep, strict=True) if k]
    ctp = np.cumsum(tp)
    cfp = np.cumsum(1 - tp)
    rec = ctp / positives if positives else np.zeros(len(rows))
    prec = ctp / np.maximum(ctp + cfp, np.finfo(float).eps)
    ap = average_precision(rec, prec) if positives else 0.0
    return ClassAP(ap, float(prec[-1]) if len(rows) else 0.0, float(rec[-1]) if len(rows) else 0.0,
                   prec, rec, positives, len(rows))


def mean_average_precision(detections: Mapping[str, Sequence], truth: Mapping[str, Sequence],
                           iou_threshold: float = 0.5) -> tuple[float, dict[int, ClassAP]]:
    """Mean AP over classes and the per-class results.

    detections: image key -> sequence of ``(box, score, class)``; truth: image key ->
    sequence of ``(box, class)``. Classes are those present in the truth.
    """
    classes = sorted({int(c) for v in truth.values() for _, c in v})
    out = {}
    for c in classes:
        d = {k: [(b, s) for b, s, cc in v if int(cc) == c] for k, v in detections.items()}
        t = {k: [b for b, cc in v if int(cc) == c] for k, v in truth.items()}
        out[c] = evaluate_detections(d, t, iou_threshold)
    m = float(np.mean([r.ap for r in out.values()])) if out else 0.0
    return m, out
