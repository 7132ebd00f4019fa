"""``simulate`` and ``sprayplan simulate``: the capture folder, determinism, bad input, coverage."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from sim import Material, SimWorld, load_scene, read_pcd, simulate
from sim.sensors.poses import default_scan_joints
from tests.conftest import REPO

FAST = {"calibration": {"boards": 2}, "sensors": {"camera": {"width": 320, "height": 240}}}


def sprayplan(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "sprayplan", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("cap") / "capture"
    r = sprayplan("simulate", "--scene", REPO / "sim/scenes/frontal.yaml", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "5 captures" in r.stdout
    return out


def test_capture_folder_is_the_architecture_layout(folder):
    files = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())
    for name in ("scene.yaml", "calib.yaml", "captures.json", "truth.json", "lidar/000.pcd",
                 "camera/000.png", "truth/000_material.png", "calib/captures.json",
                 "calib/lidar/000.pcd", "calib/camera/000.png"):
        assert name in files
    assert not [f for f in files if f.startswith(".") or ".tmp" in f]
    cap = json.loads((folder / "captures.json").read_text())
    assert cap["joint_names"] == ["slew", "lift", "telescope", "wrist_roll", "nozzle_tilt"]
    assert cap["rig_pose"] == [0.0, 0.0, 0.0, 0.0]
    assert len(cap["captures"]) == 5
    for i, c in enumerate(cap["captures"]):
        assert set(c) == {"id", "joints", "lidar", "image", "time"} and c["id"] == i
        assert len(c["joints"]) == 5 and (folder / c["lidar"]).is_file() and (folder / c["image"]).is_file()
    calib = yaml.safe_load((folder / "calib.yaml").read_text())
    assert set(calib) == {"K", "dist", "width", "height", "T_lidar_camera"}
    assert np.array(calib["K"]).shape == (3, 3) and len(calib["dist"]) == 5
    T = np.array(calib["T_lidar_camera"])
    assert np.allclose(T[:3, 3], [0, -0.12, 0]) and np.allclose(T[:3, :3] @ [0, 0, 1], [1, 0, 0])
    truth = json.loads((folder / "truth.json").read_text())
    assert [a["x"] for a in truth["arches"]] == [9.0, 10.0, 11.0, 12.0]
    assert truth["arches"][0] == {"x": 9.0, "flange_width": 0.15, "depth": 0.15}
    assert truth["bays"] == [{"id": 0, "x_range": [9.0, 10.0]}, {"id": 1, "x_range": [10.0, 11.0]},
                             {"id": 2, "x_range": [11.0, 12.0]}]
    assert set(truth["boxes"]) == {c["image"] for c in cap["captures"]}
    assert load_scene(folder / "scene.yaml").rig.scan_joints  # resolved poses, reloadable


def test_pcd_and_png_files(folder):
    raw = (folder / "lidar/000.pcd").read_bytes()
    header = raw[:400].decode("ascii", "replace")
    assert "FIELDS x y z intensity ring" in header and "DATA binary" in header
    assert "TYPE F F F F U" in header
    pcd = read_pcd(folder / "lidar/000.pcd")
    n = len(pcd["x"])
    assert 20000 < n <= 28800 and pcd["ring"].dtype == np.uint16 and pcd["ring"].max() == 15
    assert len(raw) == raw.index(b"DATA binary\n") + len(b"DATA binary\n") + 18 * n
    import open3d as o3d

    cloud = o3d.t.io.read_point_cloud(str(folder / "lidar/000.pcd"))
    assert np.allclose(cloud.point.positions.numpy()[:, 0], pcd["x"])
    img = cv2.imread(str(folder / "camera/000.png"), cv2.IMREAD_UNCHANGED)
    assert img.shape == (480, 640) and img.dtype == np.uint8
    mask = cv2.imread(str(folder / "truth/000_material.png"), cv2.IMREAD_UNCHANGED)
    truth = json.loads((folder / "truth.json").read_text())
    covered = np.zeros(mask.shape, bool)
    for x1, y1, x2, y2 in truth["boxes"]["camera/000.png"]:
        covered[int(y1):int(y2), int(x1):int(x2)] = True
    assert np.any(mask == Material.ARCH) and not np.any((mask == Material.ARCH) & ~covered)


def test_same_seed_byte_identical_other_seed_different(tmp_path):
    sc = load_scene(FAST)
    a = simulate(sc, tmp_path / "a")
    b = simulate(sc, tmp_path / "b")
    fa = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    fb = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert fa == fb
    for rel in fa:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    assert a.files.keys() == b.files.keys()
    # the resolved scene.yaml reproduces the folder
    again = simulate(tmp_path / "a" / "scene.yaml")
    assert all(again.files[k] == a.files[k] for k in a.files if k != "scene.yaml")
    c = simulate(sc.replace(seed=2))
    assert c.files["lidar/000.pcd"] != a.files["lidar/000.pcd"]
    assert c.files["camera/000.png"] != a.files["camera/000.png"]


def test_bad_scene_exits_2_with_one_line_and_writes_nothing(tmp_path):
    cases = {"unknown": {"tunnel": {"lenght": 16}}, "negative": {"arches": {"spacing": -1.0}},
             "outside": {"arches": {"first_x": 14.0, "count": 4}},
             "limits": {"rig": {"scan_joints": [[0.0, 0.2, 20.0, 0.0, -1.0]]}},
             "far": {"rig": {"base_pose": [-12.0, 0.0, 0.0, 0.0]}}}
    for name, data in cases.items():
        scene = tmp_path / f"{name}.yaml"
        scene.write_text(yaml.safe_dump(data))
        out = tmp_path / f"out_{name}"
        r = sprayplan("simulate", "--scene", scene, "--out", out)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and str(scene) in lines[0], r.stderr
        assert not out.exists()
        assert not list(tmp_path.glob(f".out_{name}*"))
    r = sprayplan("simulate", "--scene", tmp_path / "limits.yaml", "--out", tmp_path / "x")
    assert "rig.scan_joints[0]: telescope = 20 is outside its limits" in r.stderr
    r = sprayplan("simulate", "--scene", tmp_path / "far.yaml", "--out", tmp_path / "x")
    assert "no default scan pose reaches the arches" in r.stderr
    assert "lenght" in sprayplan("simulate", "--scene", tmp_path / "unknown.yaml", "--out",
                                 tmp_path / "x").stderr


def test_out_folder_that_is_not_a_capture_is_refused(tmp_path):
    out = tmp_path / "precious"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    r = sprayplan("simulate", "--out", out)
    assert r.returncode == 2 and "not a capture folder" in r.stderr
    assert (out / "notes.txt").read_text() == "keep me"


def test_default_poses_see_every_bay_with_both_sensors(boom):
    """Each bay gets LiDAR points over its whole profile and camera pixels, from some capture."""
    small = {"sensors.camera.width": 320, "sensors.camera.height": 240}
    for scene in (load_scene(None), load_scene(REPO / "sim/scenes/circular.yaml"),
                  load_scene(REPO / "sim/scenes/large_overbreak.yaml")):
        w = SimWorld(scene.replace(**small), robot=boom)
        joints = default_scan_joints(scene, boom)
        assert len(joints) >= 5
        bays = w.tunnel.bays()
        prof = w.tunnel.profile
        seg = np.zeros((len(bays), 10), bool)  # LiDAR: a point in every tenth of the arc
        pix = np.zeros(len(bays), int)
        for cid, q in enumerate(joints):
            scan = w.scan(q, cid)
            p = scan.points_world()[scan.material == Material.ROCK]
            img = w.image(q, cid)
            rays = w.camera.pixel_rays().astype(float) @ img.T_world_camera[:3, :3].T
            hit = img.material.ravel() == Material.ROCK
            pc = img.T_world_camera[:3, 3] + rays[hit] * img.depth.ravel()[hit, None]
            for b, (x0, x1) in enumerate(bays):
                m = (p[:, 0] > x0 + 0.1) & (p[:, 0] < x1 - 0.1)
                tenth = (prof.arclength(p[m, 1:]) / prof.length * 10).astype(int)
                seg[b, np.clip(tenth, 0, 9)] = True
                pix[b] += np.sum((pc[:, 0] > x0 + 0.1) & (pc[:, 0] < x1 - 0.1))
        assert seg.all(), f"{scene.source}: LiDAR misses profile tenths {np.argwhere(~seg).tolist()}"
        assert (pix > 1500).all(), f"{scene.source}: camera pixels per bay {pix.tolist()}"


def test_chessboard_captures_are_usable_for_calibration(folder):
    cal = json.loads((folder / "calib/captures.json").read_text())
    assert cal["board"]["inner_corners"] == [7, 5]
    assert len(cal["captures"]) == 6
    K = np.array(yaml.safe_load((folder / "calib.yaml").read_text())["K"])
    for c in cal["captures"]:
        img = cv2.imread(str(folder / c["image"]), cv2.IMREAD_GRAYSCALE)
        ok, corners = cv2.findChessboardCorners(img, (7, 5))
        assert ok, c["image"]
        assert c["board_points_in_scan"] > 200
        T = np.array(c["T_camera_board"])
        assert 1.4 < T[2, 3] < 2.6 + 0.5 and np.linalg.det(T[:3, :3]) == pytest.approx(1)
        assert K[0, 0] > 0
