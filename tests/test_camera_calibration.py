"""Calibration on synthetic boards rendered here (independent of sim/): truth is known exactly."""

import functools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kinematics.errors import BadInput
from perception.camera import (
    BoardView,
    CameraModel,
    Chessboard,
    board_pose,
    calibrate_extrinsics,
    calibrate_intrinsics,
    find_corners,
)
from perception.camera.extrinsics import segment_board
from tests.tolerances import TOL

TRUE_CAM = CameraModel([[457.0, 0, 322.0], [0, 457.0, 241.0], [0, 0, 1]], [-0.12, 0.03, 0.0005, -0.0003, 0.0],
                       640, 480)
BOARD = Chessboard((8, 6), 0.10, border=0.05)
# camera_optical (z forward, x right, y down) to lidar (x forward, z up), offset and slightly turned
R_OPT = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
T_LIDAR_CAMERA = np.eye(4)
T_LIDAR_CAMERA[:3, :3] = Rotation.from_euler("xyz", [0.02, -0.03, 0.015]).as_matrix() @ R_OPT
T_LIDAR_CAMERA[:3, 3] = [0.12, -0.18, -0.07]


@functools.lru_cache(maxsize=2)
def _subpixel_rays(cam_key):
    cam = TRUE_CAM
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    rays = []
    for du, dv in ((-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)):
        rays.append(cam.backproject(np.c_[u.ravel() + du, v.ravel() + dv]))
    return rays


def render_board(T_camera_board, board=BOARD, seed=0):
    """8-bit grey image of the board (2x2 supersampled), mid-grey background, a little noise."""
    n, o = T_camera_board[:3, 2], T_camera_board[:3, 3]
    R = T_camera_board[:3, :3]
    acc = np.zeros(TRUE_CAM.width * TRUE_CAM.height)
    lo, hi = board.outline().min(axis=0), board.outline().max(axis=0)
    for rays in _subpixel_rays("true"):
        t = (n @ o) / (rays @ n)
        q = (rays * t[:, None] - o) @ R
        inside = np.all(q[:, :2] > lo, axis=1) & np.all(q[:, :2] < hi, axis=1) & (t > 0)
        s = board.square
        cx, cy = np.floor((q[:, 0] + s) / s), np.floor((q[:, 1] + s) / s)
        in_sq = (cx >= 0) & (cx < board.squares[0]) & (cy >= 0) & (cy < board.squares[1])
        val = np.where(inside, 230.0, 110.0)
        val[inside & in_sq & ((cx + cy) % 2 == 0)] = 25.0
        acc += val / 4
    img = acc.reshape(TRUE_CAM.height, TRUE_CAM.width)
    img += np.random.default_rng(seed).normal(0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def scan_board(T_camera_board, board=BOARD, seed=0, background=True):
    """VLP-16-like scan (16 rings over +-15 deg, 0.2 deg steps, 3 cm range noise) of the board and,
    behind it, a wall and a floor; returns points in lidar, rings, and the board mask."""
    T_lidar_board = T_LIDAR_CAMERA @ T_camera_board
    n, o, R = T_lidar_board[:3, 2], T_lidar_board[:3, 3], T_lidar_board[:3, :3]
    el = np.radians(np.linspace(-15, 15, 16))
    az = np.radians(np.arange(-60, 60, 0.2))
    E, A = np.meshgrid(el, az, indexing="ij")
    rays = np.c_[(np.cos(E) * np.cos(A)).ravel(), (np.cos(E) * np.sin(A)).ravel(), np.sin(E).ravel()]
    rings = np.repeat(np.arange(16), len(az))
    t_board = (n @ o) / (rays @ n)
    q = (rays * t_board[:, None] - o) @ R
    lo, hi = board.outline().min(axis=0), board.outline().max(axis=0)
    on = np.all(q[:, :2] >= lo, axis=1) & np.all(q[:, :2] <= hi, axis=1) & (t_board > 0)
    t_wall = np.where(rays[:, 0] > 0.05, 7.0 / np.maximum(rays[:, 0], 1e-3), np.inf)
    t_floor = np.where(rays[:, 2] < -0.01, -1.5 / np.minimum(rays[:, 2], -1e-3), np.inf)
    t = np.where(on, t_board, np.minimum(t_wall, t_floor))
    keep = np.isfinite(t) & (on | background)
    rng = np.random.default_rng(seed)
    t = t + np.clip(rng.normal(0, 0.03, t.shape), -0.09, 0.09)
    return (rays * t[:, None])[keep], rings[keep], on[keep]


def board_poses(n=10, seed=3, near=2.0, far=3.5):
    """Boards ``near`` to ``far`` [m] away, tilted up to 30 deg, spread over the image."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        T = np.eye(4)
        tilt = [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)]
        T[:3, :3] = Rotation.from_euler("xyz", tilt).as_matrix()
        d = rng.uniform(near, far)
        sx, sy = [(-1, -1), (1, -1), (-1, 1), (1, 1), (0, 0)][k % 5]
        T[:3, 3] = [-0.35 + sx * 0.40 * d + rng.uniform(-0.1, 0.1),
                    -0.25 + sy * 0.28 * d + rng.uniform(-0.1, 0.1), d]
        out.append(T)
    return out


@pytest.fixture(scope="module")
def intrinsics():
    """Intrinsics from close boards (1.1 to 1.8 m) that fill the image, as one calibrates a camera."""
    images = [render_board(T, seed=k) for k, T in enumerate(board_poses(12, seed=5, near=1.1, far=1.8))]
    return calibrate_intrinsics(images, BOARD)


def test_corners_found_and_accurate():
    T = board_poses()[0]
    c = find_corners(render_board(T), BOARD)
    truth = TRUE_CAM.project(BOARD.object_points() @ T[:3, :3].T + T[:3, 3])
    err = np.linalg.norm(c - truth, axis=1)
    if err.max() > 5:  # OpenCV may number the corners from the opposite end
        err = np.linalg.norm(c[::-1] - truth, axis=1)
    assert err.max() < 0.5


@pytest.mark.slow  # renders 12 boards (10 to 25 s)
def test_intrinsics_recovered(intrinsics):
    r = intrinsics
    assert len(r.used) >= 11
    assert r.rms_px < TOL["calib_reprojection_px"]
    assert max(r.per_view_px) < TOL["calib_reprojection_px"]
    assert np.allclose(r.camera.K[[0, 1], [0, 1]], TRUE_CAM.K[[0, 1], [0, 1]], rtol=0.015)
    # angles between viewing rays (free of the pose, which absorbs a principal-point shift)
    uv = np.array([[100.0, 100.0], [540.0, 380.0], [320.0, 240.0], [600.0, 60.0]])
    for cam_rays in (r.camera.backproject(uv),):
        fit = np.degrees(np.arccos(np.clip(cam_rays @ cam_rays.T, -1, 1)))
        true_rays = TRUE_CAM.backproject(uv)
        true = np.degrees(np.arccos(np.clip(true_rays @ true_rays.T, -1, 1)))
        assert np.max(np.abs(fit - true)) < 0.1


def test_intrinsics_refuses_blank_images():
    with pytest.raises(BadInput, match="found in 0 of 3"):
        calibrate_intrinsics([np.full((480, 640), 128, np.uint8)] * 3, BOARD)


def _angle_deg(Ra, Rb):
    return np.degrees(Rotation.from_matrix(Ra.T @ Rb).magnitude())


@pytest.mark.slow
def test_extrinsics_from_estimated_poses(intrinsics):
    cam = intrinsics.camera
    views = []
    guess = np.eye(4)
    guess[:3, :3] = R_OPT  # nominal mount: no offset, no small turn
    for k, T in enumerate(board_poses(20)):
        T_cb = board_pose(cam, find_corners(render_board(T, seed=k), BOARD), BOARD)
        pts, rings, on = scan_board(T, seed=k)
        idx = segment_board(pts, guess, T_cb, BOARD)
        assert on[idx].mean() > 0.95 and len(idx) > 0.9 * on.sum()
        views.append(BoardView(T_cb, pts[idx], rings[idx]))
    r = calibrate_extrinsics(views, BOARD)
    assert np.linalg.norm(r.T_lidar_camera[:3, 3] - T_LIDAR_CAMERA[:3, 3]) < TOL["calib_translation_m"]
    assert _angle_deg(r.T_lidar_camera[:3, :3], T_LIDAR_CAMERA[:3, :3]) < TOL["calib_rotation_deg"]
    assert r.plane_rms_m < 0.04 and r.views == 20


def test_extrinsics_exact_with_true_poses_and_no_noise_gives_tiny_error():
    views = []
    for T in board_poses()[:4]:
        pts, rings, on = scan_board(T, background=False)
        T_lb = T_LIDAR_CAMERA @ T
        q = (pts - T_lb[:3, 3]) @ T_lb[:3, :3]
        q[:, 2] = 0  # remove the range noise across the board
        views.append(BoardView(T, q @ T_lb[:3, :3].T + T_lb[:3, 3], rings))
    r = calibrate_extrinsics(views, BOARD, edge_weight=0.0)
    assert np.allclose(r.T_lidar_camera, T_LIDAR_CAMERA, atol=1e-6)


def test_extrinsics_needs_tilts_or_a_guess():
    T = board_poses()[0]
    pts, rings, on = scan_board(T, background=False)
    with pytest.raises(BadInput, match="different tilts"):
        calibrate_extrinsics([BoardView(T, pts, rings)] * 2, BOARD)
