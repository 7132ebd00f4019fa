"""Seed 001's hybrid infrared denoising (section 2.1.1): two NLM paths, Sobel edges, fusion, mild NLM.

1. Aggressive path: NLM with strength ``aggressive`` * std removes nearly all noise (and
   detail); a percentile contrast stretch and the Sobel operator give clean edge magnitudes,
   normalised to a weight map w in [0, 1] (1 on strong edges).
2. Standard path: NLM with ``standard`` * std keeps detail; contrast enhancement as an
   edge-weighted unsharp mask of gain ``sharpen`` restores the edge contrast NLM flattens.
3. Weighted fusion: w * standard + (1 - w) * aggressive, so flat regions take the cleaner
   aggressive estimate and edges the detailed one.
4. Mild NLM (``mild`` * std, smaller windows) removes the weak residue of the fusion.

``std`` is the noise std on 8-bit; ``estimate_noise_std`` gives it from the image when unknown.
``HybridDenoiser.fast()`` is the real-time setting of a safety frame (smaller search windows,
the aggressive path at half resolution).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from kinematics.errors import BadInput

__all__ = ["HybridDenoiser", "estimate_noise_std"]


def estimate_noise_std(image: np.ndarray) -> float:
    """Gaussian noise std of an (H, W) uint8 image [grey levels] (Immerkaer 1996, Laplacian difference)."""
    import cv2

    x = np.asarray(image, np.float32)
    if x.ndim != 2 or min(x.shape) < 3:
        raise BadInput("image", f"expected an (H, W) image of at least 3x3, got {x.shape}")
    m = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = np.abs(cv2.filter2D(x, -1, m)[1:-1, 1:-1])
    # edges of the scene inflate the sum: drop the strongest 5 % of responses (edges, not noise)
    r = np.sort(r.ravel())[: int(0.95 * r.size)]
    return float(np.sqrt(np.pi / 2) * r.mean() / 6.0 * 1.13)


@dataclass(frozen=True)
class HybridDenoiser:
    """The hybrid denoiser's settings (strengths are multiples of the noise std).

    Attributes:
        aggressive, standard, mild: NLM strengths h / std of the three NLM passes.
        sharpen: gain of the edge-weighted unsharp mask (contrast enhancement) on the
            standard path; 0 turns it off.
        search, template: NLM search and patch windows [px] of the two main paths.
        mild_search, mild_template: windows of the final mild pass [px].
        aggressive_scale: 1 full resolution, 0.5 the aggressive path at half resolution.
        edge_blur: std of the blur of the Sobel magnitude [px].

    """

    aggressive: float = 1.6
    standard: float = 1.0
    mild: float = 0.4
    sharpen: float = 0.1
    search: int = 21
    template: int = 7
    mild_search: int = 11
    mild_template: int = 5
    aggressive_scale: float = 1.0
    edge_blur: float = 1.5

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Positive strengths, odd windows, scale in (0, 1]; ``BadInput`` otherwise."""
        if not (self.aggressive > 0 and self.standard > 0 and self.mild >= 0 and self.sharpen >= 0):
            raise BadInput("HybridDenoiser", f"strengths must be > 0 (mild, sharpen >= 0), got {self}")
        for name in ("search", "template", "mild_search", "mild_template"):
            v = getattr(self, name)
            if v < 1 or v % 2 == 0:
                raise BadInput("HybridDenoiser", f"{name} must be an odd window >= 1 px, got {v}")
        if not 0 < self.aggressive_scale <= 1:
            raise BadInput("HybridDenoiser", f"aggressive_scale must be in (0, 1], got {self.aggressive_scale}")

    @classmethod
    def fast(cls) -> HybridDenoiser:
        """The real-time setting used in a safety frame."""
        return replace(cls(), search=7, mild_search=5, mild_template=3, aggressive_scale=0.5)

    def edges(self, image: np.ndarray, std: float) -> tuple[np.ndarray, np.ndarray]:
        """The aggressive path: (smoothed image float32, edge weight map in [0, 1])."""
        import cv2

        h, w = image.shape
        if self.aggressive_scale < 1:
            size = (max(8, round(w * self.aggressive_scale)), max(8, round(h * self.aggressive_scale)))
            small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            # averaging s x s pixels divides the noise std by 1/s
            a = cv2.fastNlMeansDenoising(small, None, float(self.aggressive * std * self.aggressive_scale),
                                         self.template, self.search)
            a = cv2.resize(a, (w, h), interpolation=cv2.INTER_LINEAR)
        else:
            a = cv2.fastNlMeansDenoising(image, None, float(self.aggressive * std), self.template, self.search)
        af = a.astype(np.float32)
        lo, hi = np.percentile(af, (1, 99))
        stretched = ((af - lo) * (255.0 / max(float(hi - lo), 1.0))).astype(np.float32)
        gx = cv2.Sobel(stretched, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(stretched, cv2.CV_32F, 0, 1, ksize=3)
        mag = cv2.GaussianBlur(cv2.magnitude(gx, gy), (0, 0), self.edge_blur)
        weight = np.clip(mag / (float(np.percentile(mag, 95)) + 1e-6), 0.0, 1.0)
        return af, weight

    def __call__(self, image: np.ndarray, std: float | None = None) -> np.ndarray:
        """Denoise an (H, W) uint8 image with noise std ``std`` (estimated when None)."""
        import cv2

        img = np.asarray(image)
        if img.ndim != 2 or img.dtype != np.uint8 or min(img.shape) < 16:
            raise BadInput("image", f"expected an (H, W) uint8 infrared image of at least 16x16, got "
                           f"{img.shape} {img.dtype}")
        img = np.ascontiguousarray(img)
        sd = estimate_noise_std(img) if std is None else float(std)
        if sd <= 0.5:
            return img.copy()
        smooth, w = self.edges(img, sd)
        b = cv2.fastNlMeansDenoising(img, None, float(self.standard * sd), self.template, self.search)
        bf = b.astype(np.float32)
        if self.sharpen > 0:
            bf = bf + self.sharpen * w * (bf - cv2.GaussianBlur(bf, (0, 0), 1.0))
        fused = np.clip(np.rint(w * bf + (1.0 - w) * smooth), 0, 255).astype(np.uint8)
        if self.mild <= 0:
            return fused
        return cv2.fastNlMeansDenoising(fused, None, float(self.mild * sd), self.mild_template, self.mild_search)
