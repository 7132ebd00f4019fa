"""The pinhole camera with OpenCV's five-coefficient distortion, as a frozen record.

Frame: ``camera_optical`` (OpenCV: z forward, x right, y down). Pixels: (u, v) with the
origin at the centre of the top-left pixel, as OpenCV. Distortion ``[k1, k2, p1, p2, k3]``
(OpenCV's order): radial k1 k2 k3 and tangential p1 p2, applied to normalised coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput

__all__ = ["CameraModel"]


def _frozen(a, shape, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype, copy=True)
    a = a.reshape(shape) if shape else a
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera.

    K: (3, 3) camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] [px].
    dist: (5,) ``[k1, k2, p1, p2, k3]`` (dimensionless).
    width, height: image size [px].
    """

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _frozen(self.K, None))
        object.__setattr__(self, "dist", _frozen(self.dist, None))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    def validate(self, path: str = "camera") -> CameraModel:
        """Raise ``BadInput`` unless the record is usable; returns self.

        K must be an upper-triangular camera matrix with positive focal lengths, dist 5
        finite values, the size positive.
        """
        if self.K.shape != (3, 3) or not np.all(np.isfinite(self.K)):
            raise BadInput(path, f"K: expected a finite 3x3 matrix, got shape {self.K.shape}")
        if not (self.K[0, 0] > 0 and self.K[1, 1] > 0) or not np.allclose(self.K[2], [0, 0, 1]) \
                or self.K[1, 0] != 0 or self.K[2, 0] != 0:
            raise BadInput(path, f"K: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                                 f"got {self.K.tolist()}")
        if self.dist.shape != (5,) or not np.all(np.isfinite(self.dist)):
            raise BadInput(path, f"dist: expected 5 finite numbers [k1, k2, p1, p2, k3], got "
                                 f"{self.dist.tolist()}")
        if self.width <= 0 or self.height <= 0:
            raise BadInput(path, f"width/height: must be positive, got {self.width}x{self.height}")
        return self

    @classmethod
    def from_fov(cls, width: int, height: int, hfov: float, dist=(0, 0, 0, 0, 0)) -> CameraModel:
        """Square pixels, principal point at the image centre, horizontal FOV ``hfov`` [rad]."""
        f = width / 2 / np.tan(hfov / 2)
        K = [[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]]
        return cls(K, dist, width, height)

    # -- normalised <-> pixel -------------------------------------------------------------
    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply the distortion to (N, 2) ideal normalised coordinates (x/z, y/z)."""
        k1, k2, p1, p2, k3 = self.dist
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.c_[xd, yd]

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """(N, 3) points in ``camera_optical`` [m] -> (N, 2) distorted pixels; NaN behind the camera."""
        P = np.asarray(points_camera, dtype=float).reshape(-1, 3)
        z = P[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = P[:, :2] / z[:, None]
        uv = self._to_pixels(self.distort_normalized(xy))
        uv[~(z > 0)] = np.nan
        return uv

    def _to_pixels(self, xy: np.ndarray) -> np.ndarray:
        K = self.K
        return np.c_[K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2], K[1, 1] * xy[:, 1] + K[1, 2]]

    def normalized(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) distorted pixels -> (N, 2) ideal normalised coordinates.

        OpenCV's iterative undistortion, refined by Newton steps to 1e-12.
        """
        import cv2

        uv = np.asarray(pixels, dtype=float).reshape(-1, 2)
        if len(uv) == 0:
            return np.zeros((0, 2))
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist,
                                 criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
        xy = xy.reshape(-1, 2)
        Kinv = np.linalg.inv(self.K)
        target = (Kinv @ np.c_[uv, np.ones(len(uv))].T).T[:, :2]
        for _ in range(5):  # Newton on the distortion map with a numeric Jacobian
            r = self.distort_normalized(xy) - target
            if np.max(np.abs(r)) < 1e-12:
                break
            h = 1e-7
            jx = (self.distort_normalized(xy + [h, 0]) - self.distort_normalized(xy)) / h
            jy = (self.distort_normalized(xy + [0, h]) - self.distort_normalized(xy)) / h
            det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
            dx = (jy[:, 1] * r[:, 0] - jy[:, 0] * r[:, 1]) / det
            dy = (-jx[:, 1] * r[:, 0] + jx[:, 0] * r[:, 1]) / det
            xy = xy - np.c_[dx, dy]
        return xy

    def undistort_points(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) distorted pixels -> (N, 2) pixels of the ideal pinhole with the same K."""
        return self._to_pixels(self.normalized(pixels))

    def backproject(self, pixels: np.ndarray, depth: np.ndarray | float | None = None) -> np.ndarray:
        """(N, 2) distorted pixels -> (N, 3) unit rays in ``camera_optical``.

        With ``depth`` (z [m], scalar or (N,)): the points at that depth instead.
        """
        xy = self.normalized(pixels)
        rays = np.c_[xy, np.ones(len(xy))]
        if depth is None:
            return rays / np.linalg.norm(rays, axis=1, keepdims=True)
        return rays * np.asarray(depth, dtype=float).reshape(-1, 1)

    def pixel_rays(self) -> np.ndarray:
        """(height, width, 3) unit rays of every pixel centre (for renderers)."""
        v, u = np.mgrid[0:self.height, 0:self.width]
        return self.backproject(np.c_[u.ravel(), v.ravel()]).reshape(self.height, self.width, 3)

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The image as the ideal pinhole with the same K would see it (bilinear)."""
        import cv2

        return cv2.undistort(image, self.K, self.dist)

    def to_dict(self) -> dict:
        """``{"K", "dist", "width", "height"}`` as plain lists (calib.yaml keys)."""
        return {"K": self.K.tolist(), "dist": self.dist.tolist(), "width": self.width,
                "height": self.height}
