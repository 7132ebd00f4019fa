"""Camera-LiDAR extrinsic calibration from a chessboard seen by both sensors.

As in seed 000 (section III.B.1), the LiDAR is the origin of the world coordinates: the
result is ``T_lidar_camera``. Per board view the camera gives the board pose from its
corners (``board_pose``); the LiDAR gives the board's points (``segment_board``: its plane,
found by RANSAC near where the current estimate puts the board). ``calibrate_extrinsics``
starts from the closed-form plane-to-plane alignment (rotation from the board normals,
translation from the plane offsets; needs three boards with different tilts) or from a given
guess, then refines all six parameters by robust least squares on two residuals: each board
point's distance to the camera's board plane, and each scan line's end points' distance to
the board's physical edges (the "edges in the cloud").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput, SprayplanError
from perception.camera.board import Chessboard
from perception.camera.model import CameraModel

__all__ = ["BoardView", "ExtrinsicResult", "board_pose", "calibrate_extrinsics", "segment_board"]


@dataclass(frozen=True)
class BoardView:
    """One board capture: its pose from the camera and its points from the LiDAR.

    T_camera_board: (4, 4) [m]; points_lidar: (N, 3) board points in ``lidar`` [m];
    rings: (N,) scan-line index of each point, or None (then no edge residuals).
    """

    T_camera_board: np.ndarray
    points_lidar: np.ndarray
    rings: np.ndarray | None = None


@dataclass(frozen=True)
class ExtrinsicResult:
    """``T_lidar_camera`` (4, 4) [m] and the fit's residuals.

    plane_rms_m: RMS distance of board points to the camera's board planes [m];
    edge_rms_m: RMS distance of scan-line ends to the board edges [m] (NaN without rings);
    views, points: how many board views and LiDAR points were used.
    """

    T_lidar_camera: np.ndarray
    plane_rms_m: float
    edge_rms_m: float
    views: int
    points: int


def board_pose(camera: CameraModel, corners: np.ndarray, board: Chessboard) -> np.ndarray:
    """``T_camera_board`` (4, 4) from the (M, 2) detected inner corners [px] (solvePnP)."""
    import cv2

    obj = board.object_points()
    corners = np.asarray(corners, dtype=float).reshape(-1, 2)
    if len(corners) != len(obj):
        raise BadInput("corners", f"expected {len(obj)} corners for pattern {board.pattern}, "
                                  f"got {len(corners)}")
    try:
        ok, r, t = cv2.solvePnP(obj, corners, camera.K, camera.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    except cv2.error as e:
        raise SprayplanError(f"OpenCV solvePnP failed: {e}") from e
    if not ok:
        raise SprayplanError("solvePnP found no board pose; check the corners and the intrinsics")
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(r)[0]
    T[:3, 3] = t.ravel()
    return T


def _fit_plane(P: np.ndarray) -> tuple[np.ndarray, float]:
    c = P.mean(axis=0)
    n = np.linalg.svd(P - c, full_matrices=False)[2][-1]
    return n, float(-n @ c)


def segment_board(points_lidar: np.ndarray, T_lidar_camera: np.ndarray, T_camera_board: np.ndarray,
                  board: Chessboard, margin: float = 0.3, threshold: float = 0.06,
                  seed: int = 0) -> np.ndarray:
    """Indices of the board's points in a scan.

    Keeps the points within ``margin`` [m] of where ``T_lidar_camera`` (a guess is enough:
    the nominal mount) puts the board, then the largest plane among them (RANSAC,
    ``threshold`` [m]), then those whose projection falls inside the board's outline grown
    by the scan's noise. Raises ``BadInput`` when fewer than 10 points remain.
    """
    P = np.asarray(points_lidar, dtype=float).reshape(-1, 3)
    T_lidar_board = np.asarray(T_lidar_camera) @ np.asarray(T_camera_board)
    T_board_lidar = np.linalg.inv(T_lidar_board)
    q = P @ T_board_lidar[:3, :3].T + T_board_lidar[:3, 3]
    lo, hi = board.outline().min(axis=0), board.outline().max(axis=0)
    near = np.flatnonzero(np.all(q[:, :2] > lo - margin, axis=1) & np.all(q[:, :2] < hi + margin, axis=1)
                          & (np.abs(q[:, 2]) < margin))
    if len(near) < 10:
        raise BadInput("lidar", f"only {len(near)} points near the board's expected place; check the "
                                "initial T_lidar_camera or the capture")
    rng = np.random.default_rng(seed)
    Q = P[near]
    best = None
    for _ in range(200):
        n, d = _fit_plane(Q[rng.choice(len(Q), 3, replace=False)])
        inl = np.abs(Q @ n + d) < threshold
        if best is None or inl.sum() > best.sum():
            best = inl
    n, d = _fit_plane(Q[best])
    inl = np.abs(Q @ n + d) < threshold
    idx = near[inl]
    if len(idx) < 10:
        raise BadInput("lidar", f"only {len(idx)} points on the board plane; is the board in view?")
    return idx


def _edge_distance(xy: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """Distance of 2-D points to the nearest side of an axis-aligned rectangle."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    d = np.c_[np.abs(xy[:, 0] - lo[0]), np.abs(xy[:, 0] - hi[0]), np.abs(xy[:, 1] - lo[1]),
              np.abs(xy[:, 1] - hi[1])]
    return d.min(axis=1)


def _ring_ends(view: BoardView) -> np.ndarray:
    """Indices of the first and last point of each scan line on the board (by azimuth)."""
    if view.rings is None:
        return np.zeros(0, dtype=int)
    P = np.asarray(view.points_lidar)
    az = np.arctan2(P[:, 1], P[:, 0])
    ends = []
    for r in np.unique(view.rings):
        i = np.flatnonzero(view.rings == r)
        if len(i) >= 3:
            ends += [i[np.argmin(az[i])], i[np.argmax(az[i])]]
    return np.asarray(ends, dtype=int)


def _closed_form(views: Sequence[BoardView]) -> np.ndarray | None:
    """Plane-to-plane alignment (Zhang & Pless): None when the normals span too little."""
    nc, nl, dc, cl = [], [], [], []
    for v in views:
        T = np.asarray(v.T_camera_board)
        n_c = T[:3, 2]  # board z in the camera: away from the camera
        d_c = float(n_c @ T[:3, 3])  # plane n_c . x = d_c
        n_l, _ = _fit_plane(np.asarray(v.points_lidar))
        c_l = np.asarray(v.points_lidar).mean(axis=0)
        if n_l @ c_l < 0:  # orient away from the LiDAR, as n_c is from the camera
            n_l = -n_l
        nc.append(n_c)
        nl.append(n_l)
        dc.append(d_c)
        cl.append(c_l)
    A, B = np.array(nl), np.array(nc)
    if len(views) < 3 or np.linalg.svd(A, compute_uv=False)[-1] < 0.05:
        return None
    U, _, Vt = np.linalg.svd(B.T @ A)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R_cl = U @ D @ Vt  # n_c = R_cl n_l
    rhs = np.array(dc) - np.einsum("ij,ij->i", B, (R_cl @ np.array(cl).T).T)
    t_cl = np.linalg.lstsq(B, rhs, rcond=None)[0]
    T_cl = np.eye(4)
    T_cl[:3, :3], T_cl[:3, 3] = R_cl, t_cl
    return np.linalg.inv(T_cl)


def calibrate_extrinsics(views: Sequence[BoardView], board: Chessboard,
                         T_init: np.ndarray | None = None, edge_weight: float = 1.0) -> ExtrinsicResult:
    """``T_lidar_camera`` from board views (the module docstring says how).

    ``T_init`` is used when the closed form is ill-posed (fewer than three distinct board
    tilts); ``edge_weight`` scales the edge residuals against the plane residuals.
    """
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    board.validate()
    views = [v for v in views if len(v.points_lidar) >= 10]
    if not views:
        raise BadInput("views", "no board view with at least 10 LiDAR points")
    T0 = _closed_form(views)
    if T0 is None:
        if T_init is None:
            raise BadInput("views", f"{len(views)} board views with too similar tilts for the closed form; "
                                    "give at least three different tilts or an initial T_lidar_camera")
        T0 = np.asarray(T_init, dtype=float)
    outline = board.outline()
    T_board_camera = [np.linalg.inv(v.T_camera_board) for v in views]
    P = [np.asarray(v.points_lidar, dtype=float) for v in views]
    ends = [_ring_ends(v) for v in views]

    def transform(x: np.ndarray) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
        T[:3, 3] = x[3:]
        return T

    def residuals(x: np.ndarray, with_edges: bool = True) -> np.ndarray:
        T_camera_lidar = np.linalg.inv(transform(x))
        out = []
        for Tbc, p, e in zip(T_board_camera, P, ends, strict=True):
            T_bl = Tbc @ T_camera_lidar
            q = p @ T_bl[:3, :3].T + T_bl[:3, 3]
            out.append(q[:, 2])
            if with_edges and len(e):
                out.append(edge_weight * _edge_distance(q[e, :2], outline))
        return np.concatenate(out)

    x0 = np.r_[Rotation.from_matrix(T0[:3, :3]).as_rotvec(), T0[:3, 3]]
    sol = least_squares(residuals, x0, loss="huber", f_scale=0.05, x_scale=[0.1, 0.1, 0.1, 0.1, 0.1, 0.1])
    T = transform(sol.x)
    plane = residuals(sol.x, with_edges=False)
    T_cl = np.linalg.inv(T)
    edge = [_edge_distance((Tbc @ T_cl)[:3, :3].dot(p[e].T).T[:, :2] + (Tbc @ T_cl)[:3, 3][:2], outline)
            for Tbc, p, e in zip(T_board_camera, P, ends, strict=True) if len(e)]
    edge_rms = float(np.sqrt(np.mean(np.concatenate(edge) ** 2))) if edge else float("nan")
    return ExtrinsicResult(T, float(np.sqrt(np.mean(plane ** 2))), edge_rms, len(views),
                           int(sum(map(len, P))))
