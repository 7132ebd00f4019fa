"""LiDAR points into the camera image (seed 000, III.B.3): extrinsics, pinhole, distortion."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.camera import Calibration

__all__ = ["Projection", "project_cloud"]


@dataclass(frozen=True)
class Projection:
    """The points of a scan that land in the image.

    index: (M,) indices into the scan; uv: (M, 2) distorted pixels (u, v); points_camera:
    (M, 3) in ``camera_optical`` [m]; behind: points at depth <= min_depth (dropped);
    outside: points in front of the camera but outside the image.
    """

    index: np.ndarray
    uv: np.ndarray
    points_camera: np.ndarray
    behind: int
    outside: int


def _normalized_bounds(calib: Calibration) -> np.ndarray:
    """Where rays can land in the image, in ideal normalised coordinates.

    (x_min, x_max, y_min, y_max) of the image, 5 % wider, and the radius where the radial
    distortion folds back (inf where it does not).
    """
    cam = calib.camera
    w, h = cam.width, cam.height
    t = np.linspace(0, 1, 17)
    border = np.r_[np.c_[t * (w - 1), 0 * t], np.c_[t * (w - 1), 0 * t + h - 1],
                   np.c_[0 * t, t * (h - 1)], np.c_[0 * t + w - 1, t * (h - 1)]]
    xy = cam.normalized(border)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.05 * (hi - lo)
    # the radial map r -> r (1 + k1 r^2 + k2 r^4 + k3 r^6) folds back where it stops growing;
    # rays beyond that radius are dropped whatever pixel the polynomial gives them
    k1, k2, _, _, k3 = cam.dist
    r = np.linspace(0, 5, 5001)[1:]
    r2 = r * r
    slope = 1 + 3 * k1 * r2 + 5 * k2 * r2 ** 2 + 7 * k3 * r2 ** 3
    r_fold = float(r[np.argmax(slope <= 0)]) if np.any(slope <= 0) else np.inf
    return np.r_[lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1], r_fold]


_BOUNDS: dict[tuple, np.ndarray] = {}


def project_cloud(points_lidar: np.ndarray, calib: Calibration, min_depth: float = 0.1) -> Projection:
    """Project (N, 3) ``lidar`` points [m] with the calibration, distortion included.

    Points at depth <= ``min_depth`` [m] are behind the camera and dropped. Points far outside
    the field of view are dropped before distorting: the polynomial distortion folds rays at
    large angles back into the image, which would paint them onto the wrong pixels.
    """
    cam = calib.camera
    key = (cam.K.tobytes(), cam.dist.tobytes(), cam.width, cam.height)
    if key not in _BOUNDS:
        _BOUNDS.clear()
        _BOUNDS[key] = _normalized_bounds(calib)
    x0, x1, y0, y1, r_fold = _BOUNDS[key]
    T_camera_lidar = np.linalg.inv(calib.T_lidar_camera)
    P = np.asarray(points_lidar, dtype=float) @ T_camera_lidar[:3, :3].T + T_camera_lidar[:3, 3]
    z = P[:, 2]
    front = z > min_depth
    behind = int(len(P) - front.sum())
    idx = np.flatnonzero(front)
    xy = P[idx, :2] / z[idx, None]
    fov = (xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)
    fov &= np.einsum("ij,ij->i", xy, xy) < r_fold ** 2
    idx, xy = idx[fov], xy[fov]
    uv = cam._to_pixels(cam.distort_normalized(xy))
    inside = (uv[:, 0] >= -0.5) & (uv[:, 0] < cam.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < cam.height - 0.5)
    idx, uv = idx[inside], uv[inside]
    return Projection(idx, uv, P[idx], behind, int(front.sum() - len(idx)))
