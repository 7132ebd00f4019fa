import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kinematics.errors import BadInput
from perception.camera import Calibration, CameraModel, load_calib
from tests.tolerances import TOL

CAM = CameraModel([[520.0, 0, 321.5], [0, 518.0, 238.2], [0, 0, 1]], [-0.12, 0.03, 0.0005, -0.0003, 0.001],
                  640, 480)


def _points(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(2, 8, n)]


def test_project_matches_opencv():
    P = _points()
    ours = CAM.project(P)
    ref = cv2.projectPoints(P, np.zeros(3), np.zeros(3), CAM.K, CAM.dist)[0].reshape(-1, 2)
    assert np.max(np.abs(ours - ref)) < TOL["camera_pixel_px"]


def test_undistort_matches_opencv_and_inverts_projection():
    P = _points(seed=1)
    uv = CAM.project(P)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), CAM.K, CAM.dist, P=CAM.K).reshape(-1, 2)
    ideal = P[:, :2] / P[:, 2:] @ np.diag([CAM.K[0, 0], CAM.K[1, 1]]) + CAM.K[:2, 2]
    ours = CAM.undistort_points(uv)
    assert np.max(np.abs(ours - ideal)) < TOL["camera_pixel_px"]
    assert np.max(np.abs(ref - ideal)) < 0.05  # OpenCV's own iteration is coarser than ours


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.5, 20))
def test_backproject_project_roundtrip(u, v, z):
    p = CAM.backproject(np.array([[u, v]]), depth=z)
    assert p[0, 2] == pytest.approx(z)
    assert np.max(np.abs(CAM.project(p) - [u, v])) < TOL["camera_pixel_px"]
    ray = CAM.backproject(np.array([[u, v]]))
    assert np.linalg.norm(ray) == pytest.approx(1.0)


def test_behind_camera_is_nan():
    uv = CAM.project(np.array([[0, 0, -1.0], [0, 0, 1.0]]))
    assert np.isnan(uv[0]).all() and np.isfinite(uv[1]).all()


def test_record_is_frozen_and_validated():
    with pytest.raises(ValueError):
        CAM.K[0, 0] = 1.0
    with pytest.raises(BadInput, match="fx, fy > 0"):
        CameraModel([[-1, 0, 0], [0, 1, 0], [0, 0, 1]], [0] * 5, 10, 10).validate()
    with pytest.raises(BadInput, match="5 finite"):
        CameraModel(np.eye(3), [0] * 4, 10, 10).validate()


def test_calib_yaml_roundtrip(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.2, 0.3]
    c = Calibration(CAM, T, {"reprojection_error_px": 0.1})
    f = tmp_path / "calib.yaml"
    f.write_text(c.to_yaml())
    back = load_calib(f)
    assert np.allclose(back.camera.K, CAM.K) and np.allclose(back.T_lidar_camera, T)
    assert back.extra["reprojection_error_px"] == 0.1
    f.write_text("K: [1, 2]\n")
    with pytest.raises(BadInput, match="missing keys"):
        load_calib(f)
    bad = c.to_dict()
    bad["T_lidar_camera"] = (2 * np.eye(4)).tolist()
    import yaml

    f.write_text(yaml.safe_dump(bad))
    with pytest.raises(BadInput, match="rigid"):
        load_calib(f)


def test_public_api_is_sorted_and_importable():
    import perception.camera as pkg

    assert list(pkg.__all__) == sorted(pkg.__all__)
    assert all(getattr(pkg, n) is not None for n in pkg.__all__)
