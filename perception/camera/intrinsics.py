"""Intrinsic calibration from chessboard images with OpenCV (Zhang's method)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput, SprayplanError
from perception.camera.board import Chessboard
from perception.camera.model import CameraModel

__all__ = ["IntrinsicResult", "calibrate_intrinsics", "find_corners"]


@dataclass(frozen=True)
class IntrinsicResult:
    """What ``calibrate_intrinsics`` found.

    camera: the fitted camera; rms_px: RMS reprojection error over all corners [px];
    per_view_px: RMS per used image [px]; T_camera_board: (4, 4) board pose per used image
    [m]; used: indices of the images whose corners were found; corners: (M, 2) corners per
    used image [px].
    """

    camera: CameraModel
    rms_px: float
    per_view_px: tuple[float, ...]
    T_camera_board: tuple[np.ndarray, ...]
    used: tuple[int, ...]
    corners: tuple[np.ndarray, ...]


def _gray(image: np.ndarray) -> np.ndarray:
    import cv2

    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return img


def find_corners(image: np.ndarray, board: Chessboard) -> np.ndarray | None:
    """(M, 2) sub-pixel inner corners of ``board`` in ``image`` [px], or None when not found."""
    import cv2

    gray = _gray(image)
    try:
        ok, c = cv2.findChessboardCornersSB(gray, board.pattern, flags=cv2.CALIB_CB_ACCURACY)
        if not ok:
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            ok, c = cv2.findChessboardCorners(gray, board.pattern, flags=flags)
            if not ok:
                return None
            c = cv2.cornerSubPix(gray, c, (5, 5), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4))
    except cv2.error as e:
        raise SprayplanError(f"OpenCV chessboard search failed: {e}; check the image is 8-bit") from e
    return c.reshape(-1, 2).astype(float)


def _T(rvec, tvec) -> np.ndarray:
    import cv2

    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, dtype=float).reshape(3)
    return T


def calibrate_intrinsics(images: Sequence[np.ndarray], board: Chessboard, min_views: int = 3,
                         fix_k3: bool = False) -> IntrinsicResult:
    """Fit K and ``[k1, k2, p1, p2, k3]`` to the chessboard corners found in ``images``.

    Images where the pattern is not found, or whose corners the first fit explains three
    times worse than the median view (and worse than 0.5 px), are left out (``used`` lists
    the others); fewer
    than ``min_views`` usable images raise ``BadInput``. ``fix_k3`` holds k3 at 0 (for few,
    near-centre views).
    """
    board.validate()
    if not images:
        raise BadInput("images", "no calibration images given")
    h, w = np.asarray(images[0]).shape[:2]
    obj = board.object_points().astype(np.float32)
    used, corners = [], []
    for i, img in enumerate(images):
        if np.asarray(img).shape[:2] != (h, w):
            raise BadInput(f"images[{i}]", f"size {np.asarray(img).shape[:2]} differs from the first "
                                           f"image's {(h, w)}")
        c = find_corners(img, board)
        if c is not None:
            used.append(i)
            corners.append(c)
    if len(used) < min_views:
        raise BadInput("images", f"chessboard {board.pattern} inner corners found in {len(used)} of "
                                 f"{len(images)} images; need at least {min_views}")
    result = _fit(obj, used, corners, (w, h), fix_k3)
    # leave out views whose corners the fit cannot explain (a misread corner near the border)
    worst = np.asarray(result.per_view_px)
    bad = (worst > max(0.5, 3 * float(np.median(worst))))
    if bad.any() and len(used) - bad.sum() >= min_views:
        keep = np.flatnonzero(~bad)
        result = _fit(obj, [used[i] for i in keep], [corners[i] for i in keep], (w, h), fix_k3)
    return result


def _fit(obj, used, corners, size, fix_k3) -> IntrinsicResult:
    import cv2

    w, h = size
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    try:
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
            [obj] * len(used), [c.astype(np.float32).reshape(-1, 1, 2) for c in corners], (w, h),
            None, None, flags=flags,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    except cv2.error as e:
        raise SprayplanError(f"OpenCV calibrateCamera failed: {e}; use more, more varied board views") from e
    cam = CameraModel(K, np.asarray(dist, dtype=float).ravel()[:5], w, h)
    poses, per_view = [], []
    for c, r, t in zip(corners, rvecs, tvecs, strict=True):
        T = _T(r, t)
        poses.append(T)
        pts = (T[:3, :3] @ obj.T.astype(float)).T + T[:3, 3]
        per_view.append(float(np.sqrt(np.mean(np.sum((cam.project(pts) - c) ** 2, axis=1)))))
    return IntrinsicResult(cam, float(rms), tuple(per_view), tuple(poses), tuple(used), tuple(corners))
