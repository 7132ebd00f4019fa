"""Decision-level fusion (seed 001 section 5.2): infrared boxes give the class, radar clusters the distance.

Each radar cluster is projected into the infrared image through the camera's mount and
intrinsics; a box and a cluster are associated when a share of at least ``min_overlap`` of the
cluster's projected points falls inside the (slightly grown) box, greedily by that share, each
used once. Associated pairs become ``fused`` obstacles (class and score from the box, position
and distance from the radar). A cluster without a box is an ``obstacle`` seen by radar alone; a
box without a cluster keeps its class with a distance from the flat-floor ray through its bottom
centre (``source = infrared``).
"""

from __future__ import annotations

import numpy as np

from perception.safety.obstacle import CLASSES, Obstacle
from perception.safety.radar import RadarClusters

__all__ = ["RADAR_ONLY_SCORE", "fuse", "project_points"]

RADAR_ONLY_SCORE = 0.5


def project_points(points_base: np.ndarray, K: np.ndarray, T_base_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of ``base_link`` points and a mask of those in front of the camera."""
    T = np.linalg.inv(np.asarray(T_base_camera, float))
    pc = np.asarray(points_base, float) @ T[:3, :3].T + T[:3, 3]
    front = pc[:, 2] > 0.1
    z = np.where(front, pc[:, 2], 1.0)
    uv = np.c_[K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]]
    return uv, front


def _floor_point(box, K, T_base_camera) -> np.ndarray | None:
    u, v = (box[0] + box[2]) / 2, box[3]
    d_cam = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
    R, o = np.asarray(T_base_camera)[:3, :3], np.asarray(T_base_camera)[:3, 3]
    d = R @ d_cam
    if d[2] >= -1e-6:
        return None
    return o + d * (-o[2] / d[2])


def fuse(detections, radar: RadarClusters, K: np.ndarray, T_base_camera: np.ndarray,
         min_overlap: float = 0.3, grow: float = 0.1) -> list[Obstacle]:
    """Obstacles from ``detections`` (``perception.detection.Detection``) and the radar's clusters."""
    pts = radar.kept.points
    shares = np.zeros((len(detections), len(radar.clusters)))
    for j, idx in enumerate(radar.clusters):
        uv, front = project_points(pts[idx], K, T_base_camera)
        for i, det in enumerate(detections):
            x1, y1, x2, y2 = det.box
            gx, gy = grow * (x2 - x1), grow * (y2 - y1)
            inside = front & (uv[:, 0] >= x1 - gx) & (uv[:, 0] <= x2 + gx) & (uv[:, 1] >= y1 - gy) & \
                (uv[:, 1] <= y2 + gy)
            shares[i, j] = inside.mean() if len(idx) else 0.0
    pairs = []
    s = shares.copy()
    while s.size and s.max() >= min_overlap:
        i, j = np.unravel_index(np.argmax(s), s.shape)
        pairs.append((int(i), int(j)))
        s[i, :] = -1
        s[:, j] = -1
    used_d, used_c = {i for i, _ in pairs}, {j for _, j in pairs}
    out = []

    def cluster_obstacle(j: int, label: str, score: float, box, source: str) -> Obstacle:
        p = pts[radar.clusters[j]]
        lo, hi = p[:, :2].min(0), p[:, :2].max(0)
        dop = radar.kept.fields.get("doppler")
        return Obstacle(label, float(score), (float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), 0.0),
                        float(radar.distances[j]), tuple(map(float, radar.nearest[j])),
                        None if box is None else tuple(map(float, box)), len(p),
                        0.0 if dop is None else float(np.mean(dop[radar.clusters[j]])), source, j).validate()

    for i, j in pairs:
        det = detections[i]
        label = det.label if det.label in CLASSES else "obstacle"
        out.append(cluster_obstacle(j, label, det.score, det.box, "fused"))
    for j in range(len(radar.clusters)):
        if j not in used_c:
            out.append(cluster_obstacle(j, "obstacle", RADAR_ONLY_SCORE, None, "radar"))
    for i, det in enumerate(detections):
        if i in used_d:
            continue
        q = _floor_point(det.box, K, T_base_camera)
        label = det.label if det.label in CLASSES else "obstacle"
        if q is None:
            pos, dist, near = (float("nan"),) * 3, float("nan"), None
        else:
            pos = (float(q[0]), float(q[1]), 0.0)
            dist = float(np.linalg.norm(q[:2] - radar.origin[:2]))
            near = (float(q[0]), float(q[1]))
        out.append(Obstacle(label, float(det.score), pos, dist, near, tuple(map(float, det.box)), 0, 0.0,
                            "infrared").validate())
    out.sort(key=lambda o: (np.inf if np.isnan(o.distance) else o.distance))
    return out
