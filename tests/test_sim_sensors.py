"""LiDAR and camera models: hits on the scene's surfaces, beam pattern, projection, truth boxes."""

import cv2
import numpy as np
import pytest

from sim import Material, SimWorld, load_scene
from sim.sensors.chessboard import Board
from tests.conftest import REPO
from tests.tolerances import TOL

SCENES = ["frontal", "inclined", "dusty", "circular", "large_overbreak"]


@pytest.fixture(scope="module")
def worlds(boom):
    return {name: SimWorld(load_scene(REPO / f"sim/scenes/{name}.yaml"), robot=boom) for name in SCENES}


@pytest.mark.parametrize("name", SCENES)
def test_every_lidar_hit_lies_on_a_surface_of_the_scene(worlds, name):
    w = worlds[name]
    sc = w.scene
    sigma = sc.sensors.lidar.range_noise
    k = TOL["sim_noise_sigmas"]
    eps = TOL["sim_float32_m"] + TOL["sim_mesh_chord_m"]  # float32 points; chords of curved arches
    lo, hi = -sc.arches.depth - k * sigma - eps, sc.tunnel.overbreak + k * sigma + eps
    for cid, q in enumerate(w.scan_joints()):
        scan = w.scan(q, cid)
        scan.validate()
        # to world through the capture's own FK pose, independent of what the scan says
        x, y, z, yaw = sc.rig.base_pose
        T_world_base = np.eye(4)
        T_world_base[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        T_world_base[:3, 3] = (x, y, z)
        T = T_world_base @ w.robot.T_base_frame(q, "lidar")
        p = scan.points.astype(float) @ T[:3, :3].T + T[:3, 3]
        off = w.tunnel.radial_offset(p)
        on_lining = (off >= lo) & (off <= hi)
        on_floor = np.abs(p[:, 2]) <= k * sigma + TOL["sim_float32_m"]
        on_face = np.abs(p[:, 0] - sc.tunnel.length) <= k * sigma + 2 * sc.tunnel.roughness + 1e-3
        on_clutter = np.zeros(len(p), bool)
        for item in w.tunnel.clutter:
            on_clutter |= item.distance(p) <= k * sigma + 0.005  # facets of the round clutter
        ok = on_lining | on_floor | on_face | on_clutter
        assert ok.all(), f"{name} capture {cid}: {np.sum(~ok)} hits off every surface, e.g. {p[~ok][:3]}"
        # and the truth labels agree with the geometry
        assert np.all(on_floor[scan.material == Material.FLOOR])
        assert np.all(off[scan.material == Material.ARCH] <= k * sigma + 1e-3)


def test_ring_count_azimuth_spacing_and_returns(worlds):
    w = worlds["frontal"]
    q = w.scan_joints()[2]
    model = w.lidar
    assert model.n_rays == 16 * 1800
    assert np.allclose(np.degrees(model.elevations), np.linspace(-15, 15, 16))
    scan = w.scan(q)
    assert sorted(set(scan.ring.tolist())) == list(range(16))
    az = np.degrees(np.arctan2(scan.points[:, 1], scan.points[:, 0])) % 360
    steps = az / 0.2
    assert np.abs(steps - np.round(steps)).max() < 1e-3  # on the 0.2 deg grid
    el = np.degrees(np.arctan2(scan.points[:, 2], np.hypot(scan.points[:, 0], scan.points[:, 1])))
    assert np.abs(el - (-15 + 2.0 * scan.ring)).max() < 1e-3
    # returns: an independent plain Open3D cast of the same rays, minus dropout
    import open3d as o3d

    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(o3d.core.Tensor(w.tunnel.vertices.astype(np.float32)),
                     o3d.core.Tensor(w.tunnel.triangles.astype(np.uint32)))
    T = w.T_world(q, "lidar")
    d = model.directions @ T[:3, :3].T
    rays = np.c_[np.broadcast_to(T[:3, 3], d.shape), d].astype(np.float32)
    t = rs.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    expected = np.sum(np.isfinite(t) & (t >= 0.3) & (t <= 100.0))
    no_drop = SimWorld(w.scene.replace(**{"sensors.lidar.dropout": 0.0}), w.tunnel, w.robot)
    assert len(no_drop.scan(q).points) == expected
    p = w.scene.sensors.lidar.dropout
    sd = np.sqrt(expected * p * (1 - p))
    assert abs(len(scan.points) - expected * (1 - p)) < 4 * sd


@pytest.mark.parametrize("preset, rings, n_az", [("os1-32", 32, 1024), ("os1-64", 64, 1024)])
def test_other_lidars(worlds, preset, rings, n_az):
    w = worlds["frontal"]
    sc = w.scene.replace(**{"sensors.lidar": {"preset": preset}})
    w2 = SimWorld(sc, w.tunnel, w.robot)
    scan = w2.scan(w.scan_joints()[2])
    assert w2.lidar.n_rays == rings * n_az
    assert sorted(set(scan.ring.tolist())) == list(range(rings))


def test_intensity_depends_on_material_and_incidence(worlds):
    w = worlds["frontal"]
    scan = w.scan(w.scan_joints()[2])
    assert scan.intensity.min() >= 0 and scan.intensity.max() <= 255
    arch = np.median(scan.intensity[scan.material == Material.ARCH])
    rock = np.median(scan.intensity[scan.material == Material.ROCK])
    assert arch > rock * 1.3  # steel reflects more than rock


def test_projection_matches_opencv(worlds):
    cam = worlds["dusty"].camera
    rng = np.random.default_rng(0)
    p = np.c_[rng.uniform(-2, 2, (500, 2)), rng.uniform(1, 10, 500)]
    ours = cam.project(p)
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    assert np.abs(ours - ref.reshape(-1, 2)).max() < TOL["sim_projection_px"]
    # pixel rays go back through their pixel centres
    rays = cam.pixel_rays().astype(np.float64)
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    sub = slice(None, None, 97)
    back = cam.project(rays[sub])
    assert np.abs(back - np.c_[u.ravel(), v.ravel()][sub]).max() < 1e-3  # float32 rays


@pytest.mark.parametrize("name", SCENES)
def test_truth_boxes_enclose_arch_pixels(worlds, name):
    w = worlds[name]
    seen = set()
    for cid, q in enumerate(w.scan_joints()):
        img = w.image(q, cid)
        img.validate()
        assert img.image.shape[:2] == img.material.shape == (480, 640)
        arch = img.material == Material.ARCH
        assert np.array_equal(arch, img.instance >= 0)
        for box, k in zip(img.boxes, img.box_arches, strict=True):
            x1, y1, x2, y2 = box.astype(int)
            pix = img.instance == k
            inside = np.zeros_like(pix)
            inside[y1:y2, x1:x2] = True
            assert pix.any() and not np.any(pix & ~inside)
            # tight: each edge touches an arch pixel
            assert pix[y1].any() and pix[y2 - 1].any() and pix[:, x1].any() and pix[:, x2 - 1].any()
            seen.add(int(k))
        covered = np.zeros_like(arch)
        for x1, y1, x2, y2 in img.boxes.astype(int):
            covered[y1:y2, x1:x2] = True
        small = [k for k in set(img.instance[arch].tolist()) if k not in set(img.box_arches.tolist())]
        tiny = np.isin(img.instance, small)
        assert not np.any(arch & ~covered & ~tiny)
    assert seen


def test_image_effects_dust_vignetting_colour(worlds):
    clear, dusty = worlds["frontal"], worlds["dusty"]
    q = clear.scan_joints()[2]
    a = clear.image(q).image.astype(float)
    assert a.ndim == 2
    b = dusty.image(q).image
    assert b.shape == (480, 640, 3)
    g = b.astype(float).mean(axis=2)
    # dust veils: less contrast between arch and rock
    def contrast(img, w):
        m = w.image(q).material
        return np.median(img[m == Material.ROCK]) - np.median(img[m == Material.ARCH])
    assert contrast(g, dusty) < 0.8 * contrast(a, clear)
    no_vig = SimWorld(clear.scene.replace(**{"sensors.camera.vignetting": 0.0,
                                             "sensors.camera.noise": 0.0}), clear.tunnel, clear.robot)
    vig = SimWorld(clear.scene.replace(**{"sensors.camera.vignetting": 0.6,
                                          "sensors.camera.noise": 0.0}), clear.tunnel, clear.robot)
    ratio = vig.image(q).image.astype(float) / np.maximum(no_vig.image(q).image.astype(float), 1)
    assert np.median(ratio[200:280, 280:360]) > 0.97 and np.median(ratio[:40, :40]) < 0.85


def test_chessboard_seen_by_camera_and_lidar(worlds):
    w = worlds["frontal"]
    q = w.scan_joints()[2]
    T_wc = w.T_world(q, "camera_optical")
    T_cb = np.eye(4)
    T_cb[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T_cb[:3, 3] = (-0.35, 0.25, 2.0)
    board = Board(T_wc @ T_cb, (8, 6), 0.1)
    img = w.image(q, 0, (board,))
    ok, corners = cv2.findChessboardCorners(img.image, (7, 5))
    assert ok
    expected = w.camera.project(np.linalg.solve(T_wc, np.c_[board.corners_world(), np.ones(35)].T).T[:, :3])
    d = np.linalg.norm(corners.reshape(-1, 2)[:, None] - expected[None], axis=2).min(axis=1)
    assert d.max() < 1.0  # detected corners where the board's corners project
    scan = w.scan(q, 0, (board,))
    on = scan.material == Material.BOARD
    assert on.sum() > 200
    p_board = np.linalg.solve(board.T_world_board, np.c_[scan.points_world()[on], np.ones(on.sum())].T).T
    assert np.abs(p_board[:, 2]).max() <= 3 * 0.03 + 1e-3


def test_random_training_views_are_seeded_and_within_limits(worlds):
    w = worlds["frontal"]
    q = w.random_joints(6, seed=3)
    assert q.shape == (6, 5) and np.array_equal(q, w.random_joints(6, seed=3))
    assert not np.array_equal(q, w.random_joints(6, seed=4))
    lim = w.robot.limits
    assert np.all(q >= lim.lower) and np.all(q <= lim.upper)
    assert sum(len(w.image(qi, 100 + i).boxes) > 0 for i, qi in enumerate(q)) >= 3


def test_after_spraying_scan_sees_the_layer(worlds):
    w = worlds["frontal"]
    q = w.scan_joints()[0]
    in_bay = lambda p: (p[:, 0] > 9.2) & (p[:, 0] < 9.8)  # noqa: E731
    after = w.with_tunnel(w.tunnel.sprayed(lambda p: np.where(in_bay(p), 0.05, 0.0)))
    before_scan, after_scan = w.scan(q, 0), after.scan(q, 0)
    pb, pa = before_scan.points_world(), after_scan.points_world()
    ob, oa = w.tunnel.radial_offset(pb), w.tunnel.radial_offset(pa)
    rock_b = in_bay(pb) & (before_scan.material == Material.ROCK)
    shot_a = in_bay(pa) & (after_scan.material == Material.SHOTCRETE)
    assert rock_b.sum() > 100 and shot_a.sum() > 100
    assert np.median(oa[shot_a]) - np.median(ob[rock_b]) == pytest.approx(-0.05, abs=0.01)
    out = ~in_bay(pb) & (pb[:, 0] > 10.3) & (pb[:, 0] < 10.7)
    out_a = ~in_bay(pa) & (pa[:, 0] > 10.3) & (pa[:, 0] < 10.7)
    assert abs(np.median(oa[out_a]) - np.median(ob[out])) < 0.005
