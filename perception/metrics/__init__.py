"""Detection metrics: IoU, precision, recall, AP and mAP at IoU 0.5 (VOC all-point)."""

from perception.metrics.average_precision import (
    ClassAP,
    average_precision,
    evaluate_detections,
    mean_average_precision,
)
from perception.metrics.iou import box_iou

__all__ = ["ClassAP", "average_precision", "box_iou", "evaluate_detections", "mean_average_precision"]
