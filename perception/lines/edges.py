"""The edge image of an arch box: HSV, then the seed's two vertical-edge kernels (seed 000, Fig. 9).

Hue and saturation are less sensitive to the poor light of a heading than brightness; the
seed converts each box to HSV first. A grey camera has no hue or saturation (both are 0), so
the edge response is taken per channel over S and V and the larger one kept: for a grey image
that is the V channel alone, for a colour image whichever shows the edge more strongly. H is
left out: it is an angle, undefined where S is near 0, and jumps at red.

The two kernels are the seed's pair for vertical arches: a rising (dark to bright, left to
right) and a falling step, each a 3x3 Sobel-weighted difference across the arch. Their
positive parts are added, so both edges of a dark (or bright) flange respond.

Dust (``stretch``): the dust between camera and wall scatters the headlight back (a veiling
glare added to every pixel) and dims the wall behind it, so an arch's edges keep only a
fraction of their contrast while the camera's shot noise stays; in a colour image the
saturation of the near-grey rock is mostly that noise. A box whose edges LSD cannot find
is tried again on its brightness alone, stretched so that its ``STRETCH_TAIL`` and
1 - ``STRETCH_TAIL`` quantiles span 0..255: the glare (an offset) and the dimming (a gain)
are both undone within the box. Only veiled images are stretched (``veil``: the glare lifts
the darkest pixels toward the median; the simulated dusty scene 0.83, the clear ones 0.53-0.67),
and only where the plain edge image failed, so clear images give the lines they gave before.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KERNEL_FALLING", "KERNEL_RISING", "STRETCH_TAIL", "edge_image", "stretch_contrast", "to_hsv", "veil"]

KERNEL_RISING = np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]], dtype=np.float32)
KERNEL_FALLING = -KERNEL_RISING
STRETCH_TAIL = 0.01


def to_hsv(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 HSV of a grey (H, W) or BGR (H, W, 3[+1]) uint8 image (OpenCV ranges)."""
    import cv2

    img = np.ascontiguousarray(image)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = np.ascontiguousarray(img[..., :3])
    return cv2.cvtColor(img, cv2.COLOR_BGR2HSV)


def veil(image: np.ndarray) -> float:
    """How much a veiling glare lifts the image's darkest pixels: brightness 1 % quantile over its median (0..1).

    Dust between the camera and the wall scatters the headlight back into every pixel, so
    that nothing in the image is dark (the simulated dusty scene: 0.83; its clear scenes'
    steel and shadows 0.53-0.67). A ratio, so the camera's gain does not change it; read on
    every fourth pixel.
    """
    img = np.asarray(image)[::4, ::4]
    v = img if img.ndim == 2 else to_hsv(img)[..., 2]
    q01, q50 = np.quantile(v, [0.01, 0.5])
    return float(q01 / q50) if q50 > 0 else 0.0


def stretch_contrast(channel: np.ndarray, tail: float = STRETCH_TAIL) -> np.ndarray:
    """(H, W) uint8 ``channel`` with its ``tail`` and 1 - ``tail`` quantiles stretched to 0 and 255."""
    lo, hi = np.quantile(channel, [tail, 1.0 - tail])
    if hi - lo < 1.0:  # flat: nothing to stretch
        return np.asarray(channel, dtype=np.uint8)
    f = (channel.astype(np.float32) - np.float32(lo)) * np.float32(255.0 / (hi - lo))
    return np.clip(f, 0, 255).astype(np.uint8)


def edge_image(roi: np.ndarray, stretch: bool = False) -> np.ndarray:
    """(H, W) uint8 response to vertical edges of a box's pixels (grey or BGR), seed's kernels.

    The arch is expected to run along the rows (vertical in ``roi``); callers transpose boxes
    whose arch runs across the image. stretch: the brightness (V) alone, contrast-stretched
    (``stretch_contrast``): for a box seen through dust.
    """
    import cv2

    if stretch:
        channels = [stretch_contrast(roi if roi.ndim == 2 else to_hsv(roi)[..., 2])]
    elif roi.ndim == 2:  # grey: V is the grey value itself (and S, H are 0), no conversion needed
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
