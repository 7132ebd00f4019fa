"""The seed's projection of one LiDAR scan to three top-down height-slice images (9 channels).

Seed 002, 3.1: keep points within 1.5 m above and below the LiDAR and split them into the slices
[0.5, 1.5), [-0.5, 0.5) and [-1.5, -0.5] m (sensor frame, z up); each slice is a top-down
448 x 448 x 3 image, and the three are stacked, top slice first, into a (9, 448, 448) input.
A pixel is ``cell`` m square (0.1 m: 44.8 m of tunnel, +-22.4 m around the sensor, x forward
along the image rows' index, y to the left along the columns'). The seed's images are RGB
without saying what the colours mean; ours encode, per slice:

- channel 0, occupancy: min(1, count / 4) of the points in the cell. Walls, niches, pipes and
  parked equipment show as lines and blobs; the main cue for position along the tunnel.
- channel 1, height: the mean height of the cell's points within the slice, 0 at its bottom and
  1 at its top (empty cells 0). It separates a pipe (thin, one height) from a wall (all heights)
  and shows where a profile narrows (the crown enters the top slice).
- channel 2, reflectance: mean intensity over the scan's 99th-percentile intensity, clipped to
  1 (scale-free, so a scanner with another intensity scale gives the same picture). Materials
  (ducts, lamps, steel) differ where geometry does not.

Values are float32 in [0, 1].
"""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["CHANNELS", "SLICES", "project_slices"]

SLICES = ((0.5, 1.5), (-0.5, 0.5), (-1.5, -0.5))  # [m] above the LiDAR, top first (seed Fig. 2 a, b, c)
CHANNELS = ("occupancy", "height", "reflectance")


def project_slices(points: np.ndarray, intensity: np.ndarray | None = None, size: int = 448,
                   cell: float = 0.1) -> np.ndarray:
    """(9, size, size) float32 image of ``points`` (N, 3) [m] in the sensor frame (z up).

    ``intensity`` (N,) is optional (zeros: the reflectance channels stay 0). Row = x, column = y,
    both centred on the sensor.
    """
    p = np.asarray(points, np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BadInput("scan", f"expected points of shape (N, 3), got {p.shape}")
    inten = np.zeros(len(p), np.float32) if intensity is None else np.asarray(intensity, np.float32)
    if inten.shape != (len(p),):
        raise BadInput("scan", f"expected intensity of shape ({len(p)},), got {inten.shape}")
    scale = float(np.percentile(inten, 99)) if len(inten) else 0.0
    refl = np.clip(inten / scale, 0, 1) if scale > 0 else np.zeros_like(inten)
    half = size * cell / 2
    r = np.floor((p[:, 0] + half) / cell).astype(np.int64)
    c = np.floor((p[:, 1] + half) / cell).astype(np.int64)
    inside = (r >= 0) & (r < size) & (c >= 0) & (c < size)
    out = np.zeros((9, size * size), np.float32)
    for k, (lo, hi) in enumerate(SLICES):
        m = inside & (p[:, 2] >= lo) & ((p[:, 2] < hi) if k < 2 else (p[:, 2] <= hi))
        idx = r[m] * size + c[m]
        n = np.bincount(idx, minlength=size * size).astype(np.float32)
        hs = np.bincount(idx, weights=(p[m, 2] - lo) / (hi - lo), minlength=size * size)
        rs = np.bincount(idx, weights=refl[m], minlength=size * size)
        nz = n > 0
        out[3 * k] = np.minimum(1.0, n / 4.0)
        out[3 * k + 1, nz] = hs[nz] / n[nz]
        out[3 * k + 2, nz] = rs[nz] / n[nz]
    return out.reshape(9, size, size)
