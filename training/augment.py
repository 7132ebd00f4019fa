"""Training-time randomisation of letterboxed grey images (on top of the rendered variety).

Flips (the arches stay arches upside down and mirrored), a random translation, and
photometric changes: exposure gain, contrast, gamma, blur, extra noise, a veil of dust.
Everything draws from the ``numpy.random.Generator`` it is given.
"""

from __future__ import annotations

import numpy as np

__all__ = ["augment"]


def augment(img: np.ndarray, boxes: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) uint8 image and (K, 4) [x1, y1, x2, y2] boxes -> randomised copies."""
    import cv2

    h, w = img.shape
    out = img.astype(np.float32)
    b = np.asarray(boxes, float).reshape(-1, 4).copy()
    if rng.uniform() < 0.5:
        out = out[:, ::-1]
        b[:, [0, 2]] = w - b[:, [2, 0]]
    if rng.uniform() < 0.5:
        out = out[::-1]
        b[:, [1, 3]] = h - b[:, [3, 1]]
    if rng.uniform() < 0.5:
        dx, dy = rng.integers(-w // 8, w // 8 + 1), rng.integers(-h // 8, h // 8 + 1)
        M = np.float32([[1, 0, dx], [0, 1, dy]])
        out = cv2.warpAffine(np.ascontiguousarray(out), M, (w, h), borderValue=114.0)
        b += [dx, dy, dx, dy]
        b = np.clip(b, 0, [w, h, w, h])
        keep = ((b[:, 2] - b[:, 0]) >= 3) & ((b[:, 3] - b[:, 1]) >= 3)
        b = b[keep]
    x = out / 255.0
    x = np.clip(x * rng.uniform(0.6, 1.5), 0, 1)
    x = np.clip((x - x.mean()) * rng.uniform(0.6, 1.4) + x.mean(), 0, 1)
    x = x ** rng.uniform(0.7, 1.4)
    if rng.uniform() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.5, 1.5))
    if rng.uniform() < 0.3:
        veil = rng.uniform(0.1, 0.4)
        x = x * (1 - veil) + veil * rng.uniform(0.3, 0.7)
    x = x + rng.normal(0, rng.uniform(0, 0.04), x.shape)
    return np.clip(x * 255, 0, 255).astype(np.uint8), b
