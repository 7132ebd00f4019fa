"""``sprayplan calibrate``: camera intrinsics and ``T_lidar_camera`` from chessboard captures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["add_parser", "calibrate_folder", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "calibrate", help="camera intrinsics and camera-LiDAR extrinsics from chessboard captures",
        description="Read CAPTURE_DIR/calib/captures.json (board squares and size; per capture "
                    "an image and a LiDAR scan of the board), find the chessboard corners, fit the "
                    "camera-LiDAR transform with the LiDAR as the origin (board plane and edges in "
                    "the cloud, corners in the image) and write calib.yaml with the residuals. "
                    "On a synthetic capture (scene.yaml present) the errors against the "
                    "simulator's truth are reported too.")
    p.add_argument("capture_dir", type=Path, metavar="CAPTURE_DIR")
    p.add_argument("--out", type=Path, required=True, help="calib.yaml to write")
    p.add_argument("--intrinsics", choices=("keep", "estimate"), default="keep",
                   help="keep K and dist of CAPTURE_DIR/calib.yaml (default when it has them) or "
                        "estimate them from the board images")
    p.add_argument("--border", type=float, default=None,
                   help="board margin beyond the squares [m] (default: half a square, the simulator's)")
    p.set_defaults(run=run)


def _rot_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def calibrate_folder(folder: Path, intrinsics: str = "keep", border: float | None = None):
    """The ``Calibration`` of a capture folder (see the command's description)."""
    import cv2

    from perception.camera import (
        BoardView,
        Calibration,
        Chessboard,
        board_pose,
        calibrate_extrinsics,
        calibrate_intrinsics,
        find_corners,
        load_calib,
    )
    from perception.camera.extrinsics import segment_board
    from perception.io import read_pcd

    cap_file = folder / "calib" / "captures.json"
    if not cap_file.is_file():
        raise BadInput(cap_file, "missing; a calibration capture needs calib/captures.json with board captures")
    try:
        data = json.loads(cap_file.read_text(encoding="utf-8"))
        squares = tuple(int(v) for v in data["board"]["squares"])
        square = float(data["board"]["square"])
        caps = list(data["captures"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise BadInput(cap_file, f"expected {{'board': {{'squares', 'square'}}, 'captures': [...]}}: {e}") from e
    board = Chessboard(squares, square, square / 2 if border is None else border).validate(str(cap_file))
    prior = load_calib(folder / "calib.yaml") if (folder / "calib.yaml").is_file() else None
    images = []
    for c in caps:
        img = cv2.imread(str(folder / c["image"]), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise BadInput(folder / c["image"], "cannot read the board image")
        images.append(img)
    if intrinsics == "estimate" or prior is None:
        intr = calibrate_intrinsics(images, board)
        cam, used, corners = intr.camera, list(intr.used), list(intr.corners)
    else:
        cam = prior.camera
        used, corners = [], []
        for i, img in enumerate(images):
            c = find_corners(img, board)
            if c is not None:
                used.append(i)
                corners.append(c)
        if not used:
            raise BadInput(folder / "calib", f"no chessboard {board.pattern} found in {len(images)} images")
    T_guess = _nominal(folder, caps, prior)
    views, errs = [], []
    obj = board.object_points()
    for i, c in zip(used, corners, strict=True):
        T_cb = board_pose(cam, c, board)
        errs.append(np.sum((cam.project(obj @ T_cb[:3, :3].T + T_cb[:3, 3]) - c) ** 2, axis=1))
        cloud = read_pcd(folder / caps[i]["lidar"])
        ring = cloud.fields.get("ring")
        idx = segment_board(cloud.points, T_guess, T_cb, board)
        views.append(BoardView(T_cb, cloud.points[idx], None if ring is None else np.asarray(ring)[idx]))
    ext = calibrate_extrinsics(views, board, T_init=T_guess)
    extra = {"reprojection_error_px": round(float(np.sqrt(np.mean(np.concatenate(errs)))), 4),
             "board_views": len(views), "plane_rms_m": round(ext.plane_rms_m, 5),
             "edge_rms_m": None if np.isnan(ext.edge_rms_m) else round(ext.edge_rms_m, 5),
             "intrinsics": "estimated" if intrinsics == "estimate" or prior is None else "kept"}
    if prior is not None and (folder / "scene.yaml").is_file():
        T_true = prior.T_lidar_camera
        extra["truth_translation_error_m"] = round(float(np.linalg.norm(ext.T_lidar_camera[:3, 3]
                                                                        - T_true[:3, 3])), 5)
        extra["truth_rotation_error_deg"] = round(_rot_deg(ext.T_lidar_camera[:3, :3], T_true[:3, :3]), 4)
    return Calibration(cam, ext.T_lidar_camera, extra).validate(str(folder))


def _nominal(folder: Path, caps: list, prior) -> np.ndarray:
    """The designed mount (URDF at the board captures' joints), to find the board in the cloud."""
    q = caps[0].get("joints") if caps else None
    if q is not None:
        from kinematics.robot import load_robot

        return load_robot().T_a_b(np.asarray(q, float), "lidar", "camera_optical")
    if prior is not None:
        return prior.T_lidar_camera
    raise BadInput(folder / "calib", "no joints in calib/captures.json and no calib.yaml: give an initial "
                                     "T_lidar_camera in calib.yaml")


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from sprayplan.io import write_text_atomic

    if not args.capture_dir.is_dir():
        raise BadInput(args.capture_dir, "not a folder")
    cal = calibrate_folder(args.capture_dir, args.intrinsics, args.border)
    write_text_atomic(args.out, cal.to_yaml())
    e = cal.extra
    msg = (f"{e['board_views']} board views: reprojection {e['reprojection_error_px']:.3f} px, "
           f"board plane RMS {e['plane_rms_m'] * 100:.2f} cm")
    if "truth_translation_error_m" in e:
        msg += (f"; against simulator truth {e['truth_translation_error_m'] * 100:.2f} cm, "
                f"{e['truth_rotation_error_deg']:.3f} deg")
    print(f"{msg} -> {args.out}")
    return 0
