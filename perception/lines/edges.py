"""The edge image of an arch box: HSV, then the seed's two vertical-edge kernels (seed 000, Fig. 9).

Hue and saturation are less sensitive to the poor light of a heading than brightness; the
seed converts each box to HSV first. A grey camera has no hue or saturation (both are 0), so
the edge response is taken per channel over S and V and the larger one kept: for a grey image
that is the V channel alone, for a colour image whichever shows the edge more strongly. H is
left out: it is an angle, undefined where S is near 0, and jumps at red.

The two kernels are the seed's pair for vertical arches: a rising (dark to bright, left to
right) and a falling step, each a 3x3 Sobel-weighted difference across the arch. Their
positive parts are added, so both edges of a dark (or bright) flange respond.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KERNEL_FALLING", "KERNEL_RISING", "edge_image", "to_hsv"]

KERNEL_RISING = np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]], dtype=np.float32)
KERNEL_FALLING = -KERNEL_RISING


def to_hsv(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 HSV of a grey (H, W) or BGR (H, W, 3[+1]) uint8 image (OpenCV ranges)."""
    import cv2

    img = np.ascontiguousarray(image)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = np.ascontiguousarray(img[..., :3])
    return cv2.cvtColor(img, cv2.COLOR_BGR2HSV)


def edge_image(roi: np.ndarray) -> np.ndarray:
    """(H, W) uint8 response to vertical edges of a box's pixels (grey or BGR), seed's kernels.

    The arch is expected to run along the rows (vertical in ``roi``); callers transpose boxes
    whose arch runs across the image.
    """
    import cv2

    if roi.ndim == 2:  # grey: V is the grey value itself (and S, H are 0), no conversion needed
        channels = [roi]
    else:
        hsv = to_hsv(roi)
        channels = [hsv[..., 1], hsv[..., 2]]
    best = None
    for ch in channels:
        f = ch.astype(np.float32)
        # the falling kernel is the rising one negated: the two positive parts add up to |rising|
        r = np.abs(cv2.filter2D(f, -1, KERNEL_RISING))
        best = r if best is None else np.maximum(best, r)
    return np.clip(best * 0.25, 0, 255).astype(np.uint8)
