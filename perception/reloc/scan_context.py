"""Scan Context (Kim and Kim, IROS 2018): the global descriptor baseline and the fallback's retrieval.

A scan becomes a ``rings`` x ``sectors`` polar grid around the sensor out to ``max_range``; each
bin holds the highest point's height above ``floor_offset`` m below the sensor (0 where empty).
The ring key (mean per ring) does not change with yaw and finds candidates in a KD-tree; the
column-shift cosine distance ranks them and gives the yaw to one sector (6 deg). The database
holds one descriptor per free-space candidate of the map (``RelocMap.candidates``), made from the
map points within range that the LiDAR's vertical field of view (+-15 deg) would see.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput

__all__ = ["ScanContextIndex", "scan_context"]

RINGS, SECTORS, MAX_RANGE, FLOOR_OFFSET = 20, 60, 30.0, 3.0


def scan_context(points: np.ndarray, rings: int = RINGS, sectors: int = SECTORS,
                 max_range: float = MAX_RANGE) -> np.ndarray:
    """(rings, sectors) descriptor of ``points`` (N, 3) in the sensor frame (z up)."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BadInput("scan", f"expected points of shape (N, 3), got {p.shape}")
    r = np.hypot(p[:, 0], p[:, 1])
    h = p[:, 2] + FLOOR_OFFSET
    m = (r < max_range) & (r > 0.3) & (h > 0) & (h < 2 * FLOOR_OFFSET + 2)
    ring = np.minimum((r[m] / max_range * rings).astype(np.int64), rings - 1)
    sec = np.minimum(((np.arctan2(p[m, 1], p[m, 0]) % (2 * np.pi)) / (2 * np.pi) * sectors).astype(np.int64),
                     sectors - 1)
    d = np.zeros(rings * sectors)
    np.maximum.at(d, ring * sectors + sec, h[m])
    return d.reshape(rings, sectors)


def _unit_columns(d: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(d, axis=-2, keepdims=True)
    return np.divide(d, n, out=np.zeros_like(d), where=n > 0)


@dataclass(frozen=True)
class ScanContextIndex:
    """Descriptors (M, rings, sectors) of the map's candidate poses (M, 4) and a ring-key tree."""

    poses: np.ndarray
    descriptors: np.ndarray
    tree: cKDTree

    @cached_property
    def spectra(self) -> np.ndarray:
        """FFT over sectors of the unit-column descriptors (computed once, not per query)."""
        return np.fft.rfft(_unit_columns(self.descriptors), axis=2)

    @classmethod
    def build(cls, reloc_map, fov_deg: float = 15.0) -> ScanContextIndex:
        """One descriptor per candidate of ``reloc_map`` from the map points it would see."""
        cand = reloc_map.candidates
        key = np.floor(reloc_map.points / 0.5).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        P = reloc_map.points[first].astype(np.float64)
        tree = cKDTree(P)
        descs = []
        tan = np.tan(np.radians(fov_deg + 1.0))
        for c, idx in zip(cand, tree.query_ball_point(cand[:, :3], MAX_RANGE), strict=True):
            q = P[idx] - c[:3]
            keep = np.abs(q[:, 2]) <= np.hypot(q[:, 0], q[:, 1]) * tan
            descs.append(scan_context(q[keep]))
        D = np.stack(descs)
        return cls(cand, D, cKDTree(D.mean(axis=2)))

    def query(self, points: np.ndarray, k: int = 3, shortlist: int | None = 60,
              separation: float = 3.0) -> list[tuple[np.ndarray, float]]:
        """The ``k`` best candidate poses [x, y, z, yaw] with their distance (0 best .. 1).

        ``shortlist``: candidates whose ring keys are nearest are ranked by the column-shift
        distance (None: all of them; on the long tunnel the ring keys alone lose the right place
        for 2 scans in 30, the full ranking has it among the first 8 for all). They lie at least
        ``separation`` m apart: a tunnel seen backwards looks alike, and the runners-up must not
        all be neighbours of one wrong place. The yaw is the best column shift refined by a
        parabola through the correlation at the shifts beside it (below one 6 deg sector).
        """
        d = scan_context(points)
        if shortlist is None or shortlist >= len(self.poses):
            idx = np.arange(len(self.poses))
        else:
            _, idx = self.tree.query(d.mean(axis=1), shortlist)
            idx = np.atleast_1d(idx)
        Q = _unit_columns(d)
        valid = max(1, int((np.linalg.norm(d, axis=0) > 0).sum()))
        F = self.spectra[idx]  # (n, rings, sectors // 2 + 1)
        # circular cross-correlation over sectors, summed over rings, via the FFT
        # (summed over rings before the inverse FFT: it is linear)
        score = np.fft.irfft(np.einsum("rk,nrk->nk", np.fft.rfft(Q, axis=1).conj(), F), n=d.shape[1],
                             axis=1) / valid  # (n, shifts): column match when C is shifted by -s
        best_shift = score.argmax(axis=1)
        rows = np.arange(len(idx))
        S = score.shape[1]
        a, b, c = score[rows, (best_shift - 1) % S], score[rows, best_shift], score[rows, (best_shift + 1) % S]
        den = a - 2 * b + c
        frac = np.where(den < -1e-12, 0.5 * (a - c) / np.where(den < -1e-12, den, -1.0), 0.0)
        dist = 1.0 - score.max(axis=1)
        out = []
        for o in np.argsort(dist):
            if len(out) == k:
                break
            pose = self.poses[idx[o]].copy()
            if any(np.hypot(*(pose[:2] - p[:2])) < separation for p, _ in out):
                continue
            yaw = (best_shift[o] + np.clip(frac[o], -0.5, 0.5)) * 2 * np.pi / d.shape[1]
            pose[3] = (yaw + np.pi) % (2 * np.pi) - np.pi
            out.append((pose, float(dist[o])))
        return out
