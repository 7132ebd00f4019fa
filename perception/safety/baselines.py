"""The denoisers seed 001 compares against (Figure 1, Tables 1-2): median, mean, wavelet, plain NLM.

Each takes an (H, W) uint8 infrared image and the noise std it was given (on 8-bit) and
returns the denoised uint8 image. Kernel sizes and strengths follow the noise std so that
every method is at its reasonable setting for the level, not a strawman.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BASELINES", "mean_filter", "median_filter", "nlm_filter", "wavelet_filter"]


def median_filter(image: np.ndarray, sigma: float) -> np.ndarray:
    """OpenCV median, 3x3 up to std 12, else 5x5."""
    import cv2

    return cv2.medianBlur(np.ascontiguousarray(image, np.uint8), 3 if sigma <= 12 else 5)


def mean_filter(image: np.ndarray, sigma: float) -> np.ndarray:
    """Box mean, 3x3 up to std 12, else 5x5."""
    import cv2

    k = 3 if sigma <= 12 else 5
    return cv2.blur(np.ascontiguousarray(image, np.uint8), (k, k))


def wavelet_filter(image: np.ndarray, sigma: float, wavelet: str = "db4", levels: int = 3) -> np.ndarray:
    """Soft BayesShrink thresholds per detail band (PyWavelets), the usual wavelet denoiser."""
    import pywt

    x = np.asarray(image, np.float64)
    coeffs = pywt.wavedec2(x, wavelet, level=levels)
    out = [coeffs[0]]
    for bands in coeffs[1:]:
        new = []
        for c in bands:
            var_x = max(float(np.mean(c * c)) - sigma * sigma, 1e-6)
            new.append(pywt.threshold(c, sigma * sigma / np.sqrt(var_x), mode="soft"))
        out.append(tuple(new))
    y = pywt.waverec2(out, wavelet)[: x.shape[0], : x.shape[1]]
    return np.clip(np.rint(y), 0, 255).astype(np.uint8)


def nlm_filter(image: np.ndarray, sigma: float, h_scale: float = 1.0, search: int = 21) -> np.ndarray:
    """OpenCV non-local means, filter strength h = ``h_scale`` * std, 7x7 patches."""
    import cv2

    return cv2.fastNlMeansDenoising(np.ascontiguousarray(image, np.uint8), None, float(h_scale * sigma), 7, search)


BASELINES = {"median": median_filter, "mean": mean_filter, "wavelet": wavelet_filter, "nlm": nlm_filter}
