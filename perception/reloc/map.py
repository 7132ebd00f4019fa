"""The map a scan is relocalised in: points, normals for ICP, free-space candidates, a fingerprint.

``RelocMap(points, intensity)`` keeps the map in its own frame (z up). ``candidates`` are sensor
positions inside the drift, on a ``spacing`` m grid: columns with a floor and a roof and nothing
in between, the sensor ``sensor_height`` m above the floor (where the database of Scan Context
descriptors and the map-cut training scans are placed). ``sha256`` fingerprints the points
(float32 bytes), so that a trained model is only used with the map it was trained on. A map
built again by the simulator on another machine differs in its last bits (the ray caster's
floating point), and so in a few hundred of its voxels' points: ``sample`` and ``matches``
recognise it by its geometry instead (a model card's ``map_sample``).
"""

from __future__ import annotations

import hashlib
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput

__all__ = ["RelocMap", "map_sha256"]

# a map matches a card's sample when its point count is within MATCH_COUNT of the card's and
# at most MATCH_FAR of the sample lies over MATCH_DIST [m] from the map (the map's own voxel
# is 0.1 m; another layout leaves its niches, passages or equipment out)
MATCH_COUNT = 0.02
MATCH_DIST = 0.2
MATCH_FAR = 0.002
SAMPLE_POINTS = 2000


def map_sha256(points: np.ndarray) -> str:
    """Hex sha256 of the points as C-ordered float32 (N, 3)."""
    return hashlib.sha256(np.ascontiguousarray(points, np.float32).tobytes()).hexdigest()


class RelocMap:
    """A point-cloud map [m] with what relocalization needs, built lazily and once."""

    def __init__(self, points: np.ndarray, intensity: np.ndarray | None = None, path: Path | None = None,
                 spacing: float = 1.0, sensor_height: float = 2.0, normal_voxel: float = 0.2) -> None:
        P = np.asarray(points, np.float32)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 100:
            raise BadInput(path or "map", f"expected at least 100 points of shape (N, 3), got {P.shape}")
        self.points = P
        self.intensity = None if intensity is None else np.asarray(intensity, np.float32)
        self.path = None if path is None else Path(path)
        self.spacing = spacing
        self.sensor_height = sensor_height
        self.normal_voxel = normal_voxel
        self.sha256 = map_sha256(P)

    @classmethod
    def load(cls, path: str | Path, **kw) -> RelocMap:
        """Read a map file (PCD, PLY, XYZ; ``perception.io.load_cloud``), dropping far outliers in z."""
        from perception.io import load_cloud

        cloud = load_cloud(path, frame="map")
        P = np.asarray(cloud.points)
        inten = cloud.fields.get("intensity") if hasattr(cloud, "fields") else None
        return cls(P, None if inten is None else np.asarray(inten), path=Path(path), **kw)

    def sample(self, n: int = SAMPLE_POINTS, seed: int = 0) -> dict:
        """What a model card keeps of its map: the point count and ``n`` seeded points [m], to the mm."""
        rng = np.random.default_rng(seed)
        idx = np.sort(rng.choice(len(self.points), size=min(n, len(self.points)), replace=False))
        return {"points": int(len(self.points)), "sample": np.round(self.points[idx].astype(float), 3).tolist()}

    def matches(self, card: dict) -> bool:
        """Whether this is the map of a card's ``sample`` (``RelocMap.sample``): the same layout up to noise.

        Its point count within ``MATCH_COUNT`` of the card's, and at most ``MATCH_FAR`` of the
        sample farther than ``MATCH_DIST`` from its points. Measured: the long tunnel's map built
        with its scans moved by 1e-6 m (as another machine's ray caster moves them) changes 330 of
        its 474930 points and keeps every sample point within 0.1 m; the map one metre along x,
        or without three of its four niches, does not match (8 % and 2.4 % of the sample over
        0.2 m). The same layout with other rock relief (``LongTunnelConfig(seed=8)``) matches
        (0.1 %): the model has learnt the layout, which that map shares.
        """
        try:
            n = int(card["points"])
            S = np.asarray(card["sample"], float).reshape(-1, 3)
        except (KeyError, TypeError, ValueError):
            return False
        if n <= 0 or len(S) == 0 or abs(len(self.points) - n) > MATCH_COUNT * n:
            return False
        d, _ = self.tree.query(S, distance_upper_bound=MATCH_DIST)
        return float(np.mean(~np.isfinite(d))) <= MATCH_FAR

    @cached_property
    def tree(self) -> cKDTree:
        """KD-tree over all points."""
        return cKDTree(self.points)

    def _plane_target(self, voxel: float):
        from perception.registration import PlaneTarget, estimate_normals

        key = np.floor(self.points / voxel).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        P = self.points[np.sort(first)].astype(np.float64)
        return PlaneTarget.build(P, estimate_normals(P, k=12))

    @cached_property
    def target(self):
        """``perception.registration.PlaneTarget`` of the map voxelised to ``normal_voxel`` with normals."""
        return self._plane_target(self.normal_voxel)

    @cached_property
    def coarse_target(self):
        """The same at twice ``normal_voxel`` (the coarse ICP pass: a quarter of the points)."""
        return self._plane_target(2 * self.normal_voxel)

    @cached_property
    def distance_field(self):
        """``perception.reloc.distance.DistanceField`` of the points (0.2 m cells, truncated at 1 m)."""
        from perception.reloc.distance import DistanceField

        return DistanceField(self.points, self.tree)

    @cached_property
    def candidates(self) -> np.ndarray:
        """(M, 4) free-space sensor positions [x, y, z, 0] on the ``spacing`` grid."""
        P = self.points
        lo, hi = P[:, :2].min(0), P[:, :2].max(0)
        gx, gy = np.meshgrid(np.arange(lo[0], hi[0], self.spacing), np.arange(lo[1], hi[1], self.spacing),
                             indexing="ij")
        cells = np.stack([gx.ravel(), gy.ravel()], 1) + self.spacing / 2
        tree2 = cKDTree(P[:, :2])
        out = []
        for c, idx in zip(cells, tree2.query_ball_point(cells, 0.5 * self.spacing), strict=True):
            if len(idx) < 4:
                continue
            z = np.sort(P[idx, 2])
            floor, roof = z[: max(1, len(z) // 20)].mean(), z[-max(1, len(z) // 20):].mean()
            if roof - floor < self.sensor_height + 0.8:
                continue
            mid = (z > floor + 0.3) & (z < floor + self.sensor_height + 0.5)
            if mid.sum() <= 1:
                out.append([c[0], c[1], floor + self.sensor_height, 0.0])
        if not out:
            raise BadInput(self.path or "map", "no free space found for a sensor (need a floor and a roof "
                                               f"over {self.sensor_height + 0.8:.1f} m apart)")
        return np.asarray(out)

    @cached_property
    def index(self):
        """``perception.reloc.scan_context.ScanContextIndex`` over the candidates."""
        from perception.reloc.scan_context import ScanContextIndex

        return ScanContextIndex.build(self)
