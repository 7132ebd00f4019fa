"""Dual 4D radar: registration into ``base_link``, the seed's three filters, clusters with distances.

Seed 001 sections 2.2 and 4.4: the two radars' clouds are mapped by their mounts into the
carrier frame (``perception.registration.merge_sensors``), then pass-through (the roadway box:
drops ghosts beyond the walls, the floor layers and their below-floor mirrors), radius (isolated
droplets) and statistical filters (residual outliers) of ``perception.filters``, then DBSCAN
in the top-down view. An obstacle's distance is the seed's: from the radar origin (the midpoint
of the two radars) to the nearest point of its cluster, in the horizontal plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters import PassThrough, RadiusOutlier, StatisticalOutlier
from perception.registration.merge import merge_sensors
from perception.safety.cluster import dbscan

__all__ = ["RadarClusters", "RadarConfig", "cluster_distance", "radar_origin", "process_radars"]


@dataclass(frozen=True)
class RadarConfig:
    """Filter and clustering settings (base_link, metres).

    Attributes:
        roadway_width: the roadway's width [m] (design); points beyond its walls are ghosts.
        wall_margin: obstacles are sought this far inside the walls [m].
        z: (min, max) height band kept [m] (drops the floor layers and their mirrors).
        max_range: farthest x ahead of the radar origin [m].
        radius, radius_k: radius filter (removed if <= k others within radius).
        stat_n, stat_alpha: statistical filter (n neighbours, mu + alpha sigma).
        eps, min_points: DBSCAN in the top-down view; min_cluster: fewest points of an obstacle.
        nearest_quantile: the nearest point's distance is this quantile of the cluster's
            horizontal distances (0: the seed's plain minimum; 0.05 ignores the one or two
            returns that range noise or a droplet put in front of the object).
        max_doppler_std: a cluster whose Doppler spread exceeds this [m/s] is mist (droplets
            swirl, a solid body moves as one) and is dropped.

    """

    roadway_width: float = 9.0
    wall_margin: float = 0.4
    z: tuple[float, float] = (0.15, 2.6)
    max_range: float = 12.0
    radius: float = 0.4
    radius_k: int = 2
    stat_n: int = 6
    stat_alpha: float = 2.0
    eps: float = 0.35
    min_points: int = 4
    min_cluster: int = 6
    nearest_quantile: float = 0.05
    max_doppler_std: float = 0.25

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Positive sizes; ``BadInput`` otherwise."""
        if not (self.roadway_width > 2 * self.wall_margin >= 0 and self.z[0] < self.z[1] and self.max_range > 0
                and self.eps > 0 and self.min_cluster >= 1 and 0 <= self.nearest_quantile < 1):
            raise BadInput("RadarConfig", f"need roadway_width > 2 wall_margin >= 0, z min < max, positive "
                           f"max_range, eps, min_cluster, nearest_quantile in [0, 1); got {self}")


@dataclass(frozen=True)
class RadarClusters:
    """The processed radar frame.

    Attributes:
        merged: both radars in ``base_link`` (fields doppler, snr, sensor), before filtering.
        kept: after the three filters; labels: (len(kept),) cluster index or -1.
        walls: (M, 3) points near the roadway walls (for the passable region) [m].
        origin: (3,) radar origin in ``base_link`` [m].
        clusters: list of (index array into kept) per obstacle cluster, largest first.
        distances: (K,) seed 001 distance per cluster [m]; nearest: (K, 2) its nearest point.
        removed: points removed per filter name.

    """

    merged: PointCloud
    kept: PointCloud
    labels: np.ndarray
    walls: np.ndarray
    origin: np.ndarray
    clusters: list
    distances: np.ndarray
    nearest: np.ndarray
    removed: dict


def radar_origin(mounts: dict[str, np.ndarray]) -> np.ndarray:
    """Midpoint of the radars' origins in ``base_link`` [m] (the seed's radar origin)."""
    names = [k for k in mounts if k.startswith("radar")]
    if not names:
        raise BadInput("mounts", f"no radar mount among {sorted(mounts)}")
    return np.mean([np.asarray(mounts[k], float)[:3, 3] for k in names], axis=0)


def cluster_distance(points: np.ndarray, origin: np.ndarray, quantile: float = 0.0) -> tuple[float, np.ndarray]:
    """Horizontal distance [m] from ``origin`` to the nearest of ``points`` and that point (x, y).

    ``quantile`` > 0 takes that quantile of the distances instead of the minimum (robust nearest).
    """
    p = np.asarray(points, float)
    d = np.linalg.norm(p[:, :2] - np.asarray(origin, float)[:2], axis=1)
    value = float(np.quantile(d, quantile)) if quantile > 0 else float(d.min())
    return value, p[int(np.argmin(np.abs(d - value))), :2]


def process_radars(clouds: dict[str, PointCloud], mounts: dict[str, np.ndarray],
                   cfg: RadarConfig | None = None) -> RadarClusters:
    """Register, filter and cluster one frame of both radars (clouds in their own frames)."""
    cfg = cfg or RadarConfig()
    radar_mounts = {k: v for k, v in mounts.items() if k in clouds}
    merged = merge_sensors(clouds, radar_mounts, "base_link")
    o = radar_origin(radar_mounts)
    half = cfg.roadway_width / 2
    removed = {}
    box = PassThrough(x=(o[0] + 0.3, o[0] + cfg.max_range), y=(-half + cfg.wall_margin, half - cfg.wall_margin),
                      z=tuple(cfg.z))
    r = box.apply(merged)
    removed["passthrough"] = r.removed
    cloud = r.cloud
    p = merged.points
    near_wall = (np.abs(np.abs(p[:, 1]) - half) < 0.6) & (p[:, 2] > cfg.z[0]) & (p[:, 2] < 3.5) & \
        (p[:, 0] > o[0] + 0.3) & (p[:, 0] < o[0] + cfg.max_range)
    for f in (RadiusOutlier(cfg.radius, cfg.radius_k), StatisticalOutlier(cfg.stat_n, cfg.stat_alpha)):
        if len(cloud) > f.__dict__.get("n", 0) + 1:
            r = f.apply(cloud)
            removed[f.name] = r.removed
            cloud = r.cloud
    labels = dbscan(cloud.points, cfg.eps, cfg.min_points) if len(cloud) else np.zeros(0, int)
    clusters, dist, nearest = [], [], []
    for c in range(labels.max() + 1 if len(labels) else 0):
        idx = np.flatnonzero(labels == c)
        if len(idx) < cfg.min_cluster:
            labels[idx] = -1
            continue
        if "doppler" in cloud.fields and np.std(cloud.fields["doppler"][idx]) > cfg.max_doppler_std:
            labels[idx] = -1
            continue
        d, q = cluster_distance(cloud.points[idx], o, cfg.nearest_quantile)
        clusters.append(idx)
        dist.append(d)
        nearest.append(q)
    return RadarClusters(merged, cloud, labels, p[near_wall], o, clusters, np.array(dist),
                         np.array(nearest).reshape(-1, 2), removed)
