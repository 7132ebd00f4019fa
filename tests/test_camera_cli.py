"""``sprayplan calibrate`` on a board capture folder written here, and on the simulator's."""

import json

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from perception.camera import Calibration, load_calib
from perception.cloud import PointCloud
from perception.io import encode_pcd
from sprayplan.cli import main
from tests.test_camera_calibration import BOARD, R_OPT, T_LIDAR_CAMERA, TRUE_CAM, board_poses, render_board, scan_board
from tests.tolerances import TOL


def _write_capture(folder, n=12):
    (folder / "calib" / "camera").mkdir(parents=True)
    (folder / "calib" / "lidar").mkdir(parents=True)
    caps = []
    for k, T in enumerate(board_poses(n)):
        cv2.imwrite(str(folder / f"calib/camera/{k:03d}.png"), render_board(T, seed=k))
        pts, rings, _ = scan_board(T, seed=k)
        cloud = PointCloud(pts, {"intensity": np.full(len(pts), 50.0, np.float32), "ring": rings.astype(np.uint16)})
        (folder / f"calib/lidar/{k:03d}.pcd").write_bytes(encode_pcd(cloud))
        caps.append({"id": k, "image": f"calib/camera/{k:03d}.png", "lidar": f"calib/lidar/{k:03d}.pcd"})
    (folder / "calib" / "captures.json").write_text(json.dumps({
        "board": {"squares": list(BOARD.squares), "square": BOARD.square}, "captures": caps}))
    nominal = np.eye(4)
    nominal[:3, :3] = R_OPT  # the designed mount: no offset, no small turn
    (folder / "calib.yaml").write_text(Calibration(TRUE_CAM, nominal).to_yaml())


@pytest.mark.slow  # about 15 s alone, over 20 s on a loaded machine
def test_calibrate_cli_recovers_the_mount(tmp_path):
    _write_capture(tmp_path / "cap")
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", str(tmp_path / "cap"), "--out", str(out), "--border", "0.05"]) == 0
    cal = load_calib(out)
    T = cal.T_lidar_camera
    assert np.linalg.norm(T[:3, 3] - T_LIDAR_CAMERA[:3, 3]) < TOL["calib_translation_m"]
    dR = Rotation.from_matrix(T[:3, :3].T @ T_LIDAR_CAMERA[:3, :3]).magnitude()
    assert np.degrees(dR) < TOL["calib_rotation_few_views_deg"]  # 12 views: noise-limited
    assert cal.extra["reprojection_error_px"] < TOL["calib_reprojection_px"]
    assert cal.extra["board_views"] == 12 and cal.extra["intrinsics"] == "kept"


def test_calibrate_cli_bad_input(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path), "--out", str(tmp_path / "c.yaml")]) == 2
    assert "calib/captures.json" in capsys.readouterr().err


@pytest.mark.slow
def test_calibrate_simulator_capture(tmp_path):
    """The goal of issue 5 on the simulator's default scene: < 0.5 px, < 1 cm, < 0.2 deg."""
    from sim.capture import simulate
    from sim.scene import Scene

    simulate(Scene(), tmp_path / "cap")
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", str(tmp_path / "cap"), "--out", str(out)]) == 0
    e = yaml.safe_load(out.read_text())
    assert e["reprojection_error_px"] < TOL["calib_reprojection_px"]
    assert e["truth_translation_error_m"] < TOL["calib_translation_m"]
    assert e["truth_rotation_error_deg"] < TOL["calib_rotation_deg"]
