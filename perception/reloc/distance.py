"""A truncated distance field of the map: distance to the nearest map point by one array lookup.

Scoring a pose hypothesis by the scan's mean truncated distance to the map is the inner loop of
the refinement's candidate search (hundreds of hypotheses per scan); a KD-tree query per point
and hypothesis costs about a microsecond, a lookup here a few nanoseconds. The field is stored
block-sparse, so that a curved mine drift with a large bounding box costs memory only near its
points: the space is cut into blocks of ``block``^3 cells of ``cell`` m; blocks that hold a map
point and their 26 neighbours store the distance of each cell centre to the nearest map point
(truncated at ``trunc`` m, 8 bits); every other place is ``trunc`` away. Lookups are exact to
within half a cell diagonal (0.17 m at 0.2 m cells): good for ranking hypotheses, not for the
final fitness (that uses the map's KD-tree).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput

__all__ = ["DistanceField"]


class DistanceField:
    """Truncated distance [m] to the nearest of ``points`` (N, 3), block-sparse on a ``cell`` m grid."""

    def __init__(self, points: np.ndarray, tree: cKDTree | None = None, cell: float = 0.2, block: int = 8,
                 trunc: float = 1.0) -> None:
        P = np.asarray(points, np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 1:
            raise BadInput("map", f"expected points of shape (N, 3), got {P.shape}")
        if not (cell > 0 and block >= 2 and 0 < trunc <= cell * block):
            raise BadInput("DistanceField", f"need cell > 0, block >= 2 and 0 < trunc <= cell * block, got "
                                            f"{cell}, {block}, {trunc}")
        self.cell, self.block, self.trunc = float(cell), int(block), float(trunc)
        bsize = cell * block
        self.lo = P.min(0) - 1.5 * bsize
        keys = np.unique(np.floor((P - self.lo) / bsize).astype(np.int64), axis=0)
        off = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3)
        keys = np.unique((keys[:, None, :] + off[None]).reshape(-1, 3), axis=0)
        self.shape = keys.max(0) + 1
        nb = len(keys)
        self.coarse = np.full(int(np.prod(self.shape)), nb, np.int32)  # block nb: all "far"
        self.coarse[np.ravel_multi_index(tuple(keys.T), self.shape)] = np.arange(nb, dtype=np.int32)
        local = np.stack(np.meshgrid(*[np.arange(block)] * 3, indexing="ij"), -1).reshape(-1, 3)
        tree = tree if tree is not None else cKDTree(P)
        d = np.full((nb + 1, block ** 3), 255, np.uint8)
        for s in range(0, nb, 2048):  # in chunks: bounded memory for big maps
            k = keys[s:s + 2048]
            centres = self.lo + ((k[:, None, :] * block + local[None]) + 0.5) * cell
            dist, _ = tree.query(centres.reshape(-1, 3), distance_upper_bound=trunc, workers=-1)
            d[s:s + len(k)] = np.round(np.minimum(dist, trunc) / trunc * 255).reshape(len(k), -1)
        self.d = d.ravel()
        self.blocks = nb
        self._dims = self.shape * block

    def query(self, points: np.ndarray) -> np.ndarray:
        """Truncated distances [m] (float32) of ``points`` (..., 3)."""
        p = np.asarray(points, np.float32)
        g = np.floor((p - self.lo.astype(np.float32)) * np.float32(1.0 / self.cell)).astype(np.int32)
        outside = np.any((g < 0) | (g >= self._dims), axis=-1)
        g = np.clip(g, 0, self._dims - 1)
        B = self.block
        b, lr = g // B, g % B
        bi = self.coarse[(b[..., 0] * self.shape[1] + b[..., 1]) * self.shape[2] + b[..., 2]].astype(np.int64)
        bi[outside] = self.blocks
        v = self.d[bi * B ** 3 + (lr[..., 0] * B + lr[..., 1]) * B + lr[..., 2]]
        return v.astype(np.float32) * np.float32(self.trunc / 255)
