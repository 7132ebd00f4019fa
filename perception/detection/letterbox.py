"""Letterboxing: fit an image into the network input keeping its aspect ratio."""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["letterbox", "to_gray", "unletterbox"]

PAD_VALUE = 114  # grey of the padding (YOLO's)


def to_gray(image: np.ndarray) -> np.ndarray:
    """8-bit single-channel image from grey, BGR or BGRA input (other dtypes clipped to 0..255)."""
    import cv2

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2:
        raise BadInput("image", f"expected (H, W) or (H, W, 3|4), got shape {np.asarray(image).shape}")
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return img


def letterbox(gray: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Scale (H, W) ``gray`` to fit ``size`` = (width, height), centred on PAD_VALUE.

    Returns the canvas (height, width) uint8, the scale (input px per image px) and the
    padding (x, y) [input px]: input = image * scale + pad.
    """
    import cv2

    h, w = gray.shape[:2]
    W, H = size
    s = min(W / w, H / h)
    nw, nh = max(1, round(w * s)), max(1, round(h * s))
    px, py = (W - nw) // 2, (H - nh) // 2
    canvas = np.full((H, W), PAD_VALUE, np.uint8)
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    canvas[py:py + nh, px:px + nw] = cv2.resize(gray, (nw, nh), interpolation=interp)
    return canvas, s, (float(px), float(py))


def unletterbox(boxes: np.ndarray, scale: float, pad: tuple[float, float], shape: tuple[int, int]) -> np.ndarray:
    """(K, 4) input-pixel boxes back to image pixels, clipped to the (H, W) ``shape``."""
    b = (np.asarray(boxes, dtype=float).reshape(-1, 4) - [pad[0], pad[1], pad[0], pad[1]]) / scale
    h, w = shape
    return np.clip(b, 0, [w, h, w, h])
