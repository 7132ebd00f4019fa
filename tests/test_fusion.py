"""Camera-LiDAR fusion (perception.fusion) on simulated captures with unseen seeds.

Most accuracy tests take the arch boxes from the simulator's truth (TRUTH BOXES, a test-only
fallback written before the shipped detector was committed, and a check of fusion apart from
the detector); ``test_frontal_with_the_shipped_detector`` runs the production path.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.camera import Calibration, CameraModel
from perception.fusion import (
    FusionConfig,
    euclidean_clusters,
    merge_captures,
    overlap_precision,
    perceive_capture,
    project_cloud,
    voxel_merge,
)
from tests.fusion_scores import pooled_scores
from tests.tolerances import TOL

SEED = 11  # not the seed of any example scene or training default


@pytest.fixture(scope="module")
def scenes(boom):
    """Frontal and inclined captures (seed 11) with fusion results: boxes only, lines, ours."""
    import sim

    out = {}
    for name in ("frontal", "inclined"):
        scene = sim.load_scene(f"sim/scenes/{name}.yaml").replace(seed=SEED)
        cs = sim.simulate(scene)
        cfgs = {"boxes": FusionConfig(refine_lines=False, refine_scan=False),  # the seed without LSD
                "lines": FusionConfig(refine_scan=False),  # line refinement, selection in the image only
                "ours": FusionConfig()}  # and the refinement in the whole scan
        runs = {mode: [_perceive(cs, k, boom, cfg) for k in range(len(cs.scans))] for mode, cfg in cfgs.items()}
        out[name] = (cs, runs)
    return out


def _calib(cs) -> Calibration:
    c = cs.calib
    return Calibration(CameraModel(c["K"], c["dist"], c["width"], c["height"]), c["T_lidar_camera"])


def _perceive(cs, k, robot, cfg):
    im = cs.images[k]
    # TRUTH BOXES (test-only fallback for the detector, see the module docstring)
    return perceive_capture(cs.scans[k].points, im.image, _calib(cs), boxes=im.boxes,
                            T_frame_lidar=robot.T_base_frame(cs.joints[k], "lidar"), frame="base_link",
                            config=cfg)


def test_frontal_overlap_and_precision_meet_the_targets(scenes):
    cs, runs = scenes["frontal"]
    for mode in ("lines", "ours"):
        overlap, precision = pooled_scores(cs, runs[mode])
        assert overlap >= TOL["fusion_frontal_overlap"] and precision >= TOL["fusion_frontal_precision"], mode


def test_ours_finds_each_bay_over_the_whole_profile(scenes):
    """The rings run round the profile; the camera sees a part: ours takes the bay from foot to foot."""
    cs, runs = scenes["frontal"]
    overlap, precision = pooled_scores(cs, runs["ours"], whole_scan=True)
    assert overlap >= 0.95 and precision >= 0.95
    o_img, _ = pooled_scores(cs, runs["lines"], whole_scan=True)
    assert o_img < 0.5  # the image alone sees well under half of each bay's rock in the scan
    areas, _ = merge_captures(runs["ours"])
    for a in areas[:2]:
        z = a.points[:, 2]
        assert z.min() < 0.3 and z.max() > 7.8  # from the foot (floor z = 0) over the crown (z ~ 8)
        y = a.points[:, 1]
        assert y.min() < -4.4 and y.max() > 4.4  # both walls


def test_inclined_overlap_and_precision(scenes):
    cs, runs = scenes["inclined"]
    overlap, precision = pooled_scores(cs, runs["lines"])
    # issue 6 asks 0.90 overlap here; the image selection alone reaches about 0.84 (docs/fusion.md)
    assert overlap >= 0.80 and precision >= TOL["fusion_inclined_precision"]
    # the refinement in the scan, trusted only where it confirms the image's planes, meets the
    # issue's inclined targets (0.964 / 0.967 here, truth boxes); the merged planes lie within
    # 0.7 cm over the whole arch (the bound below is the arch_x at the bay)
    o_ours, p_ours = pooled_scores(cs, runs["ours"])
    assert o_ours >= 0.90 and p_ours >= 0.95
    assert o_ours > overlap and p_ours >= precision - 0.01  # at least as good as the image selection
    areas, _ = merge_captures(runs["ours"])
    arch_x = np.array([a["x"] for a in cs.truth["arches"]])
    assert [a.id for a in areas] == [0, 1]  # no arch invented beyond those the images show
    for a in areas:
        for x in a.arch_x:
            assert np.min(np.abs(arch_x - x)) <= 0.025
    # oblique views: no next arch is searched for (grazing rock looks like hits there)
    assert not any("beyond the image" in n for r in runs["ours"] for n in r.notes)


def _over_the_arch(name: str, cs, areas, boom) -> np.ndarray:
    """Distances [m] of the true arches' design lines (every 0.2 m, foot to foot) to the merged planes."""
    import sim

    return _arch_errors(sim.SimWorld(sim.load_scene(f"sim/scenes/{name}.yaml").replace(seed=SEED), robot=boom),
                        cs, areas)


def _arch_errors(world, cs, areas, per_plane: bool = False):
    """``_over_the_arch`` in ``world``: each plane against the true arch nearest a point of it (in the world).

    All distances in one array, or with ``per_plane`` one array per plane."""
    T = np.linalg.inv(world.T_world_base)
    arch_x = np.array([a["x"] for a in cs.truth["arches"]])
    out = []
    for a in areas:
        for row in a.arch_planes:
            xw = (world.T_world_base @ np.r_[-row[3] * row[:3], 1.0])[0]
            line = world.tunnel.design_line(0.2, x=float(arch_x[np.argmin(np.abs(arch_x - xw))]))[0]
            out.append(np.abs((line @ T[:3, :3].T + T[:3, 3]) @ row[:3] + row[3]))
    return out if per_plane else np.concatenate(out)


@pytest.mark.parametrize("name", ["frontal", "inclined"])
def test_merged_planes_lie_within_2cm_over_the_whole_arch(scenes, boom, name):
    """The issue's 2 cm over the arch from foot to crown, not at one point: a plane tilted by half a
    degree is 5 cm off at the crown of a 6 m arch. The normal comes from the scan's hits on the
    arches pooled over every capture (each sees a piece of the ring), the offsets from the inner
    flange's face. Measured here: 1.05 cm frontal (0.69 with the detector), 0.68 cm inclined; with
    the mean of the captures' normals (rock seen from one side tilts each) and their offsets it
    was 3.4 and 5.4 cm."""
    cs, runs = scenes[name]
    areas, _ = merge_captures(runs["ours"])
    err = _over_the_arch(name, cs, areas, boom)
    assert len(areas) >= 2 and err.max() <= TOL["fusion_arch_plane_m"]
    if name == "frontal":  # the production path too: the shipped detector's boxes
        err = _over_the_arch(name, cs, merge_captures(_with_shipped_detector(cs, boom))[0], boom)
        assert err.max() <= TOL["fusion_arch_plane_m"]


def test_least_eigvec_matches_eigh():
    from perception.fusion.scan3d import least_eigvec

    rng = np.random.default_rng(3)
    X = rng.normal(size=(500, 12, 3)) * [1.0, 0.5, 0.02]  # flat neighbourhoods, like rock
    R = np.linalg.qr(rng.normal(size=(500, 3, 3)))[0]
    A = np.einsum("nki,nkj->nij", X @ R, X @ R)
    ref = np.linalg.eigh(A)[1][:, :, 0]
    got = least_eigvec(A)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", ref, got)), 1.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(got, axis=1), 1.0)


@pytest.mark.parametrize("name", ["frontal", "inclined"])
def test_line_refinement_beats_the_boxes(scenes, name):
    cs, runs = scenes[name]
    o_box, p_box = pooled_scores(cs, runs["boxes"])
    o_line, p_line = pooled_scores(cs, runs["lines"])
    assert o_line > o_box + 0.1  # boxes of curved arches cut into the bays
    assert p_box > 0.95 and p_line > 0.95


def test_frontal_areas_for_the_planner(scenes):
    cs, runs = scenes["frontal"]
    areas, reason = merge_captures(runs["ours"])
    assert reason is None and [a.id for a in areas][:2] == [0, 1]
    arch_x = np.array([a["x"] for a in cs.truth["arches"]])  # rig at the world origin: base = world
    sensors = [np.asarray(s.T_world_lidar)[:3, 3] for s in cs.scans]
    assert [a.id for a in areas] == [0, 1, 2]  # the third bay's far arch (12 m) from the scan
    for a in areas:
        a.validate()
        assert a.frame == "base_link" and 0 < a.score <= 1
        c = a.points.mean(axis=0)
        for row, x in zip(a.arch_planes, a.arch_x, strict=True):
            true_x = arch_x[np.argmin(np.abs(arch_x - x))]
            assert abs(x - true_x) <= TOL["fusion_arch_plane_m"]
            q = np.r_[true_x, c[1:]]
            assert abs(row[:3] @ q + row[3]) <= TOL["fusion_arch_plane_m"]  # the plane where the bay is
            assert abs(row[0]) > 0.99  # across the tunnel
        # normals out of the rock: toward the inside of the tunnel, where the sensors were
        inward = np.r_[0.0, 0.0, 3.5] - a.points
        inward[:, 0] = 0
        assert np.mean(np.einsum("ij,ij->i", a.normals, inward) > 0) > 0.97
        assert min(np.linalg.norm(a.points - s, axis=1).min() for s in sensors) > 1.0
    assert areas[0].arch_x[1] == pytest.approx(areas[1].arch_x[0], abs=0.02)  # shared arch


def test_normals_at_the_wall_feet_are_the_walls(scenes):
    # The frontal scene's walls stand vertical up to 3.5 m. At their feet the rock normals'
    # neighbourhood also held the floor, which tilted them 25-40 deg up (nz 0.42-0.66 in the
    # demo's bays): the planner then aimed at the feet from above, 30-60 deg off the wall.
    cs, runs = scenes["frontal"]
    areas, _ = merge_captures(runs["ours"])
    for a in areas:
        foot = a.points[:, 2] < 0.3
        assert foot.sum() > 30
        nz = np.abs(a.normals[foot, 2])
        assert np.median(nz) < math.sin(math.radians(8)) and np.percentile(nz, 90) < math.sin(math.radians(20))


def test_detector_path_and_stage_times(scenes):
    from perception.detection import Detection

    cs, runs = scenes["frontal"]

    class StandIn:
        def __init__(self, boxes):
            self.boxes = boxes

        def detect(self, image):
            return [Detection(tuple(map(float, b)), 0.9, 0, "arch") for b in self.boxes]

    im = cs.images[2]
    r = perceive_capture(cs.scans[2].points, im.image, _calib(cs), detector=StandIn(im.boxes))
    ref = runs["ours"][2]
    assert r.frame == "lidar" and len(r.bays) == len(ref.bays) > 0
    assert all(0 < b.score <= 0.9 for b in r.bays)
    assert set(r.times) == {"detect", "lines", "project", "select", "cluster", "normals", "planes", "scan",
                           "transform"}


def test_bad_input_and_empty_results(scenes):
    cs, _ = scenes["frontal"]
    calib = _calib(cs)
    pts, im = cs.scans[2].points, cs.images[2]
    r = perceive_capture(pts, im.image, calib, boxes=np.zeros((0, 4)), source="camera/002.png")
    assert not r.bays and "no arch detected" in r.reason and "camera/002.png" in r.reason
    r = perceive_capture(pts, im.image, calib, boxes=im.boxes[:1])
    assert not r.bays and "one arch only" in r.reason and len(r.arches) == 1
    areas, reason = merge_captures([r])
    assert areas == [] and "one arch only" in reason
    ahead = np.eye(4)
    ahead[2, 3] = 500.0  # the camera 500 m ahead along its axis (a wrong sign or unit): all behind
    behind = Calibration(calib.camera, calib.T_lidar_camera @ ahead)
    with pytest.raises(BadInput, match="behind the camera") as e:
        perceive_capture(pts, im.image, behind, boxes=im.boxes, calib_source="calib.yaml")
    assert "calib.yaml" in str(e.value)
    with pytest.raises(BadInput, match="640x480"):
        perceive_capture(pts, im.image[:240, :320], calib, boxes=im.boxes)
    far = perceive_capture(pts[:0], im.image, calib, boxes=im.boxes)
    assert not far.bays and "no LiDAR point" in far.reason
    with pytest.raises(BadInput, match="d_th"):
        FusionConfig(d_th=0).validate()


def test_projection_matches_opencv_and_drops_points_behind_and_folded():
    import cv2

    rng = np.random.default_rng(3)
    cam = CameraModel.from_fov(640, 480, np.radians(70), dist=[-0.12, 0.03, 0.0005, -0.0003, 0.0])
    T_lidar_camera = np.array([[0, 0, 1, 0], [-1, 0, 0, -0.12], [0, -1, 0, 0], [0, 0, 0, 1]], float)
    calib = Calibration(cam, T_lidar_camera)
    P = rng.uniform([-5, -6, -4], [8, 6, 4], (5000, 3))
    pr = project_cloud(P, calib)
    T_cl = np.linalg.inv(T_lidar_camera)
    Pc = P @ T_cl[:3, :3].T + T_cl[:3, 3]
    ref, _ = cv2.projectPoints(Pc[pr.index], np.zeros(3), np.zeros(3), cam.K, cam.dist)
    assert np.max(np.abs(pr.uv - ref.reshape(-1, 2))) < TOL["camera_pixel_px"] * 10
    assert pr.behind == np.count_nonzero(Pc[:, 2] <= 0.1) and np.all(Pc[pr.index, 2] > 0.1)
    assert len(pr.index) + pr.behind + pr.outside == len(P)
    # strong barrel distortion folds a ray at 56 deg back into the image; it must not be kept
    folded = Calibration(CameraModel(cam.K, [-0.5, 0, 0, 0, 0], 640, 480), np.eye(4))
    p = np.array([[1.5, 0.0, 1.0]])
    assert 0 <= folded.camera.project(p)[0, 0] < 640
    assert len(project_cloud(p, folded).index) == 0


def _queue_clusters(P, d_th):
    """The seed's algorithm, literally: a queue per cluster, brute-force neighbours."""
    n = len(P)
    done = np.zeros(n, bool)
    clusters = []
    for i in range(n):
        if done[i]:
            continue
        q, members = deque([i]), []
        done[i] = True
        while q:
            j = q.popleft()
            members.append(j)
            for k in np.flatnonzero((np.linalg.norm(P - P[j], axis=1) < d_th) & ~done):
                done[k] = True
                q.append(k)
        clusters.append(sorted(members))
    return sorted(clusters, key=len, reverse=True)


def test_euclidean_clusters_match_the_seed_queue_algorithm():
    rng = np.random.default_rng(7)
    P = np.r_[rng.normal(0, 0.3, (150, 3)), rng.normal(3, 0.2, (80, 3)), rng.uniform(-6, 6, (40, 3))]
    labels = euclidean_clusters(P, 0.35, min_points=3)
    ref = _queue_clusters(P, 0.35)
    got = {tuple(np.flatnonzero(labels == k)) for k in range(labels.max() + 1)}
    assert got == {tuple(c) for c in ref if len(c) >= 3}
    assert np.all(np.bincount(labels[labels >= 0])[:-1] >= np.bincount(labels[labels >= 0])[1:])
    assert np.all((labels == -1) == np.isin(np.arange(len(P)), [i for c in ref if len(c) < 3 for i in c]))


def test_union_find_components_match_scipy():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from perception.fusion.clustering import components

    rng = np.random.default_rng(5)
    for n, e in [(1, 0), (50, 0), (300, 150), (300, 900), (1000, 400)]:
        pairs = rng.integers(0, n, (e, 2))
        ref = connected_components(coo_matrix((np.ones(e), (pairs[:, 0], pairs[:, 1])), shape=(n, n)),
                                   directed=False)[1]
        assert np.array_equal(components(n, pairs), ref)  # same partition, same numbering
    path = rng.permutation(2000)  # one long chain in random order: many hooks per round
    assert np.all(components(2000, np.c_[path[:-1], path[1:]]) == 0)


def test_nearest_gap_is_the_minimum_over_all():
    from perception.fusion.scan3d import _nearest_gap

    rng = np.random.default_rng(6)
    x, t = rng.uniform(-5, 5, 400), rng.uniform(-4, 4, 7)
    assert np.array_equal(_nearest_gap(x, t), np.min(np.abs(x[:, None] - t[None, :]), axis=1))


def test_voxel_merge_and_overlap_precision():
    P = np.array([[0.01, 0.01, 0.0], [0.03, 0.02, 0.0], [0.2, 0.0, 0.0]])
    N = np.array([[0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0]])
    p, n = voxel_merge(P, N, 0.05)
    assert len(p) == 2 and np.allclose(np.linalg.norm(n, axis=1), 1)
    assert np.allclose(p[np.argmin(p[:, 0])], [0.02, 0.015, 0.0])
    found = np.array([1, 1, 0, 0, 1], bool)
    truth = np.array([1, 1, 1, 0, 0], bool)
    assert overlap_precision(found, truth) == pytest.approx((2 / 3, 2 / 3))
    with pytest.raises(BadInput):
        overlap_precision(found, truth[:3])


def test_plane_normals_fit_the_points_within_the_radius_not_the_given_normals():
    from perception.fusion.voxel import plane_normals

    rng = np.random.default_rng(3)
    # rings 0.2 m apart across a plane tilted 20 deg, 1.5 cm of range noise; the given normals
    # lean 15 deg off at random, as one capture's rings give them on rough rock
    u, v = np.meshgrid(np.arange(0, 2.0, 0.02), np.arange(0, 2.0, 0.2))
    n_true = np.array([math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))])
    e1 = np.array([n_true[2], 0.0, -n_true[0]])
    e2 = np.array([0.0, 1.0, 0.0])
    P = u.reshape(-1, 1) * e1 + v.reshape(-1, 1) * e2 + rng.normal(0, 0.015, (u.size, 1)) * n_true
    lean = rng.normal(0, 1, (u.size, 3))
    lean -= (lean @ n_true)[:, None] * n_true
    lean /= np.linalg.norm(lean, axis=1, keepdims=True)
    N = math.cos(math.radians(15)) * n_true + math.sin(math.radians(15)) * lean
    N[::2] *= -1  # the side comes from the given normal, point by point
    out = plane_normals(P, N, 0.45)
    assert np.allclose(np.linalg.norm(out, axis=1), 1)
    assert np.all(np.einsum("ij,ij->i", out, N) > 0)
    off = np.degrees(np.arccos(np.clip(np.abs(out @ n_true), -1, 1)))
    given = np.degrees(np.arccos(np.clip(np.abs(N @ n_true), -1, 1)))
    assert np.median(given) > 14 and np.median(off) < 1.0 and off.max() < 3.0
    # a point alone keeps its own normal
    lone = plane_normals(np.r_[P, [[30.0, 30.0, 30.0]]], np.r_[N, [[1.0, 0, 0]]], 0.45)
    assert np.allclose(lone[-1], [1.0, 0, 0])


@pytest.mark.slow
def test_area_normals_follow_the_rough_rock(boom, monkeypatch):
    """large_overbreak's rock leans off its design line by up to 0.4 m of overbreak. Each
    capture's rings gave its bays normals 5.8 deg (median) and 13 deg (p90) off the rock's own
    over a footprint; the areas' normals are now the planes of every capture's points."""
    from scipy.spatial import cKDTree

    import sim
    from perception.fusion import merge
    from sprayplan.pipeline import rock_surface

    scene = sim.load_scene("sim/scenes/large_overbreak.yaml").replace(seed=SEED)
    world = sim.SimWorld(scene, robot=boom)
    cs = sim.simulate(scene, world=world)
    results = [_perceive(cs, k, boom, FusionConfig()) for k in range(len(cs.scans))]
    R, Nr, _ = rock_surface(world.tunnel, np.linalg.inv(world.T_world_base), mesh_normals=True)
    rock = cKDTree(R)

    def off_rock(areas):  # [deg] the areas' mean normal within a footprint (2 sigma_ref) off the rock's
        P = np.concatenate([a.points for a in areas])
        N = np.concatenate([a.normals for a in areas])
        X = P[::5]
        X = X[rock.query(X)[0] < 0.12]  # on the rock (3 % of the points are arch steel left in the bays)

        def mean(tree, normals):
            m = np.array([normals[i].sum(axis=0) for i in tree.query_ball_point(X, 0.3)])
            return m / np.linalg.norm(m, axis=1, keepdims=True)

        c = np.einsum("ij,ij->i", mean(rock, Nr), mean(cKDTree(P), N))
        return np.percentile(np.degrees(np.arccos(np.clip(c, -1, 1))), [50, 90])

    ours = off_rock(merge_captures(results)[0])
    monkeypatch.setattr(merge, "AREA_NORMAL_RADIUS", 0.0)
    captures = off_rock(merge_captures(results)[0])
    assert captures[0] > 4.5 and captures[1] > 10.0, captures  # the captures' own normals
    assert ours[0] < 3.5 and ours[1] < 8.0, (ours, captures)
    print("footprint normals off the rock, median / p90 [deg]: captures", captures, "ours", ours)


def test_a_capture_off_on_the_arches_others_place_is_off_on_the_one_it_alone_places():
    from perception.fusion.merge import _off_captures

    # captures 0-3 see arches 0-2 (groups); capture 3 alone places arch 3 by its hits
    obs = [(r, j, None) for r in range(4) for j in range(3)] + [(3, 3, None)]
    group = np.array([j for _, j, _ in obs])
    placed = np.ones(len(obs), bool)
    off = np.zeros(len(obs), bool)
    off[[9, 10]] = True  # capture 3's arches 0 and 1 lie off the others'
    off[0] = True  # capture 0 off on one arch only
    sus = _off_captures(obs, group, placed, off)
    assert sus.tolist() == [False] * 9 + [True] * 4  # all of capture 3's, its own arch 3 too
    off[10] = False  # off on one arch of three: not a capture that misplaces what it sees
    assert not _off_captures(obs, group, placed, off).any()


def _with_shipped_detector(cs, boom):
    """Every capture of a simulated capture set perceived with the shipped detector's boxes."""
    from perception.detection import ArchDetector

    det = ArchDetector()
    calib = _calib(cs)
    return [perceive_capture(s.points, i.image, calib, detector=det, frame="base_link",
                             T_frame_lidar=boom.T_base_frame(q, "lidar"))
            for s, i, q in zip(cs.scans, cs.images, cs.joints, strict=True)]


def test_frontal_with_the_shipped_detector(scenes, boom):
    """The production path: boxes from the shipped int8 detector, not the truth."""
    cs, _ = scenes["frontal"]
    results = _with_shipped_detector(cs, boom)
    overlap, precision = pooled_scores(cs, results)
    assert overlap >= TOL["fusion_frontal_overlap"] and precision >= TOL["fusion_frontal_precision"]
    areas, _ = merge_captures(results)
    arch_x = np.array([a["x"] for a in cs.truth["arches"]])
    assert len(areas) >= 2
    for a in areas:
        for x in a.arch_x:
            assert np.min(np.abs(arch_x - x)) <= TOL["fusion_arch_plane_m"]


def test_a_false_arch_is_rejected_by_the_scan(scenes, boom):
    """A box on bare rock between two true arches (a false detection): no slab stands out of the
    rock at its plane, so the scan drops it and its bays instead of trusting them."""
    from perception.fusion.scan3d import ScanConfig

    cs, _ = scenes["inclined"]
    calib = _calib(cs)
    out = {}
    for reject in (True, False):
        res = []
        for s, im, q in zip(cs.scans, cs.images, cs.joints, strict=True):
            b = np.asarray(im.boxes, float)
            b = b[np.argsort(b[:, 1])]
            gaps = b[1:, 1] - b[:-1, 3]
            g = int(np.argmax(gaps))  # a false arch in the middle of the widest gap between true ones
            fake = [0.0, b[g, 3] + 0.3 * gaps[g], 640.0, b[g, 3] + 0.7 * gaps[g]]
            cfg = FusionConfig(scan=ScanConfig(reject_unsupported=reject))
            res.append(perceive_capture(s.points, im.image, calib, boxes=np.r_[b, [fake]], config=cfg,
                                        T_frame_lidar=boom.T_base_frame(q, "lidar"), frame="base_link"))
        out[reject] = (pooled_scores(cs, res), res)
    (o, p), res = out[True]
    (o_old, p_old), _ = out[False]
    assert p >= 0.95 and o >= 0.75 and o > o_old + 0.15  # without the check: 0.54 / 0.96
    assert any("not supported by the scan" in n for r in res for n in r.notes)


def test_inclined_with_the_shipped_detector(scenes, boom):
    """Oblique views, the production path: the detector's false arches on them are rejected by the
    scan (no slab standing out of the rock at their planes), so no merged plane is metres off."""
    cs, _ = scenes["inclined"]
    results = _with_shipped_detector(cs, boom)
    overlap, precision = pooled_scores(cs, results)
    assert overlap >= 0.90 and precision >= 0.90  # before the scan's support check: 0.82 / 0.85
    # each capture's bays again between the merged planes: the targets (0.974 / 0.965)
    o2, p2 = pooled_scores(cs, _second_pass(cs, results, boom)[1])
    assert o2 >= TOL["fusion_inclined_overlap"] and p2 >= TOL["fusion_inclined_precision"]
    areas, _ = merge_captures(results)
    arch_x = np.array([a["x"] for a in cs.truth["arches"]])
    assert len(areas) >= 2
    for a in areas:
        for x in a.arch_x:
            assert np.min(np.abs(arch_x - x)) <= TOL["fusion_arch_plane_m"]  # was 132 cm before the support check


def test_pooled_normal_needs_hits_that_span_the_ring():
    """The merge's common normal from the arches' hits: a ring's points pin it; a straight piece of
    wall (hits along one line) does not, and the captures' mean normal is kept."""
    from perception.fusion.arch_plane import ArchPlane
    from perception.fusion.merge import _pooled_normal

    rng = np.random.default_rng(5)
    tilt = np.array([1.0, 0.003, 0.002]) / np.linalg.norm([1.0, 0.003, 0.002])
    a = np.linspace(0.2, np.pi - 0.2, 4000)
    ring = np.c_[rng.uniform(-0.075, 0.075, 4000), 5 * np.cos(a), 5 * np.sin(a)]
    u = np.cross([0.0, 0.0, 1.0], tilt)
    u /= np.linalg.norm(u)
    v = np.cross(tilt, u)  # (tilt, u, v): the tilted plane's normal and axes

    def arch(x0, yz):  # hits of an arch at x0 in the plane whose normal is ``tilt``
        return ArchPlane(tilt, -x0, tilt * x0, len(yz), True, tilt * x0 + np.outer(yz[:, 0], tilt)
                         + np.outer(yz[:, 1], u) + np.outer(yz[:, 2], v))

    obs = [(0, 0, arch(10.0, ring)), (0, 1, arch(11.0, ring[::-1]))]
    n = _pooled_normal([[(0, p)] for _, _, p in obs], np.array([1.0, 0.0, 0.0]))
    assert n is not None and np.degrees(np.arccos(min(1.0, n @ tilt))) < 0.1  # 0.2 deg tilt found
    line = np.c_[rng.uniform(-0.075, 0.075, 400), np.zeros(400), np.linspace(0, 3, 400)]  # a straight wall
    obs = [(0, 0, arch(10.0, line)), (0, 1, arch(11.0, line))]
    assert _pooled_normal([[(0, p)] for _, _, p in obs], np.array([1.0, 0.0, 0.0])) is None


def test_an_end_arch_off_the_regular_spacing_on_rock_depth_only_is_dropped():
    """Arches stand at a regular spacing: an end arch 1.4 spacings past the last, whose every plane
    took its depth from the rock (an image's box on rock; inclined seed 14 had one), goes with its
    bay; one the arches placed, or one at the spacing, stays."""
    from perception.fusion.merge import _regular_ends

    offs = np.array([9.0, 10.0, 11.0, 12.0, 13.4])
    assert _regular_ends(offs, [False, False, False, False, True]) == [True, True, True, True, False]
    assert _regular_ends(offs, [False] * 5) == [True] * 5  # the arch itself placed it: kept
    assert _regular_ends(np.array([9.0, 10.0, 11.0, 12.0, 13.0]), [True] * 5) == [True] * 5
    assert _regular_ends(np.array([8.4, 9.0, 10.0, 11.0]), [True, False, False, False])[0] is False  # 0.6 m short
    assert _regular_ends(np.array([9.0, 10.0, 11.4]), [True, False, True]) == [True] * 3  # two gaps: no median


def test_an_inner_arch_that_cuts_a_regular_gap_on_rock_depth_only_is_dropped():
    """Dusty seed 7: one capture's box at 9.40 m, between arches at 9.02 and 9.99 that five
    captures placed by their hits, took the first bay's place; it goes, and an arch at the
    spacing, or one the scan placed that no more captures contradict than saw it, stays."""
    from perception.fusion.merge import _regular_inside

    offs = np.array([7.94, 9.02, 9.40, 9.99, 10.98, 11.95])
    weak = [True, False, True, False, False, True]
    assert _regular_inside(offs, weak) == [True, True, False, True, True, True]
    assert _regular_inside(offs, [True, False, False, False, False, True]) == [True] * 6  # placed by the scan
    assert _regular_inside(offs, [True, True, True, False, False, True]) == [True] * 6  # a weak neighbour
    regular = np.array([8.0, 9.0, 10.0, 11.0, 12.0])
    assert _regular_inside(regular, [False, False, True, False, False]) == [True] * 5  # at the spacing
    # circular seed 2: one capture's scan placed an arch at 11.46 m by its hits (not weak), where
    # five captures saw one bay from 10.70 to 11.90 m (doubtful): dropped; not doubtful, kept
    offs = np.array([8.30, 9.50, 10.70, 11.46, 11.90, 13.10])
    weak = [True, False, False, False, False, False]
    assert _regular_inside(offs, [True, False, False, True, False, False], weak) == [True] * 3 + [False] + [True] * 2
    assert _regular_inside(offs, weak, weak) == [True] * 6
    # three or four arches: too few gaps to know the spacing without it, kept
    assert _regular_inside(np.array([9.0, 10.0, 11.0]), [False, True, False]) == [True] * 3
    assert _regular_inside(np.array([9.0, 9.4, 10.0, 11.0]), [False, True, False, False]) == [True] * 4
    # between arches two spacings apart (one missed): not one gap cut in two, kept
    assert _regular_inside(np.array([8.0, 9.0, 10.4, 11.0, 12.0]), [False, False, True, False, False]) == [True] * 5


def test_an_arch_placed_beyond_the_images_by_too_few_captures_is_dropped():
    from perception.fusion.merge import _confirmed_ends

    seen = [{0, 3}, set(range(9)), set(range(10)), set(range(10)), {5, 6, 7, 8, 9}, {5, 9}]
    # circular scene: an arch before the first, placed by 2 of the 9 captures that saw its
    # neighbour (a bump of rough rock), and one past the last, by 2 of 5: both dropped
    assert _confirmed_ends(seen, [True, False, False, False, False, True]) == [False] + [True] * 4 + [False]
    # the default scene's far arch: 4 of the 5 captures place it
    assert _confirmed_ends([set(range(5))] * 3 + [{0, 1, 3, 4}], [False, False, False, True]) == [True] * 4
    # an arch the images show (not placed beyond them) is never dropped by this
    assert _confirmed_ends(seen, [False] * 6) == [True] * 6


def _wall(angles_deg, r: float = 4.5, step: float = 0.03):
    """Points and inward normals of a cylinder wall about the x axis, x 0..1 m, at these angles."""
    a = np.radians(np.asarray(angles_deg, float))
    x = np.arange(0.0, 1.0 + 1e-9, step)
    A, X = np.meshgrid(a, x, indexing="ij")
    P = np.c_[X.ravel(), r * np.cos(A).ravel(), r * np.sin(A).ravel()]
    return P, -np.c_[np.zeros(len(P)), np.cos(A).ravel(), np.sin(A).ravel()]


def test_a_body_one_capture_kept_as_rock_is_left_out_of_the_merged_bay():
    """Dusty seeds 4, 7, 8: a view that sees the duct and little rock keeps the duct as its bay
    (there it is a large cluster); merged with the captures that saw the rock, it is a small one."""
    from types import SimpleNamespace

    from perception.fusion.merge import merge_reselected
    from perception.fusion.pipeline import BayObservation

    step = np.degrees(0.03 / 4.5)
    # the rock, cut in two by a 10 deg shadow (0.8 m: two clusters, both kept)
    rock_P, rock_N = _wall(np.r_[np.arange(30, 85, step), np.arange(95, 150, step)])
    # a duct of 0.4 m radius hanging 0.6 m clear of the rock at 120 deg, a sixth of it seen
    c = 3.5 * np.array([0.0, np.cos(np.radians(120)), np.sin(np.radians(120))])
    duct_P, duct_N = _wall(np.arange(270, 330, 2.0), r=0.4)  # the side that faces the tunnel's axis
    duct_P, duct_N = duct_P + c, -duct_N
    assert np.min(np.linalg.norm(duct_P[:, None, :] - rock_P[None, ::50, :], axis=2)) > 0.3

    def bay(P, N):
        return BayObservation(0, 1, P, N, np.arange(len(P)), len(P), 0.9)

    near = np.abs(np.degrees(np.arctan2(rock_P[:, 2], rock_P[:, 1])) - 120) < 12
    sweep = SimpleNamespace(frame="base_link", bays=[bay(rock_P, rock_N)])
    look = SimpleNamespace(frame="base_link", bays=[bay(np.r_[rock_P[near], duct_P], np.r_[rock_N[near], duct_N])])
    planes = np.array([[1.0, 0, 0, 0.0], [1.0, 0, 0, -1.0]])

    def split(area):
        d_duct = np.linalg.norm(area.points[:, 1:] - c[1:], axis=1)
        return int(np.sum(d_duct < 0.45)), int(np.sum(np.abs(np.linalg.norm(area.points[:, 1:], axis=1) - 4.5) < 0.02))

    (merged,), _ = merge_reselected([sweep, look], planes)
    (unclustered,), _ = merge_reselected([sweep, look], planes, min_cluster_share=0.0)
    (alone,), _ = merge_reselected([sweep], planes)
    duct_in, rock_in = split(merged)
    print("duct / rock voxels: merged", (duct_in, rock_in), "unclustered", split(unclustered),
          "sweep alone", split(alone))
    assert split(unclustered)[0] > 100  # without the clustering the duct is in the bay
    assert duct_in == 0, duct_in
    assert rock_in == split(alone)[1] == split(unclustered)[1]  # every rock voxel, both halves


def test_rough_rock_makes_no_arch_beyond_the_real_ones(boom):
    """The circular scene's rough rock stands out one spacing before its first arch in two of its
    ten captures, and its far end in two more: those arches (placed beyond the images, confirmed
    by a few hits) made 5 merged bays for its 3. Now the 3, each plane within 2 cm of its arch."""
    import sim

    scene = sim.load_scene("sim/scenes/circular.yaml")
    cs = sim.simulate(scene)
    res = _with_shipped_detector(cs, boom)
    areas, _ = merge_captures(res)
    arch_x = np.array([a["x"] for a in cs.truth["arches"]])  # rig at the world origin: base = world
    assert [a.id for a in areas] == [0, 1, 2]  # numbered from the first true arch
    for a in areas:
        assert np.abs(np.sort(arch_x)[:, None] - np.asarray(a.arch_x)[None]).min(axis=0).max() < 0.02


def _second_pass(cs, results, boom):
    """(merged areas, each capture's bays selected again between their planes, the areas of those)."""
    from perception.fusion import select_between_merged

    areas, _ = merge_captures(results)
    scans = [(s.points, boom.T_base_frame(q, "lidar")) for s, q in zip(cs.scans, cs.joints, strict=True)]
    return (areas, *select_between_merged(results, scans, areas, _calib(cs)))


@pytest.mark.parametrize("seed", [12, 13, 14, 15, 16])
def test_inclined_unseen_seeds_between_the_merged_planes(boom, seed):
    """Oblique views, the production path (shipped detector), on five more unseen seeds. One
    capture sees a piece of each ring; on a crown seen from below its own hits pin the arch
    normal only to degrees (7.6 deg on seed 16), so its bays took in arch steel at one end and
    left rock at the other: 0.64-0.97 overlap, 0.74-0.95 precision. Merged over the captures the
    planes lie within 2 cm over the arch; each capture's bays selected again between them meet
    the issue's inclined targets on every seed (measured: 0.966-0.978 overlap, 0.958-0.974
    precision). The merged planes lie within 0.4-1.4 cm of the arch over its whole design line;
    seed 14 read 2.6 cm at a foot before the oblique views' offsets were moved away from the
    sensor (``_oblique_shift``)."""
    import sim

    scene = sim.load_scene("sim/scenes/inclined.yaml").replace(seed=seed)
    world = sim.SimWorld(scene, robot=boom)
    cs = sim.simulate(scene, world=world)
    first = _with_shipped_detector(cs, boom)
    areas, again, areas2 = _second_pass(cs, first, boom)
    o1, p1 = pooled_scores(cs, first)
    o2, p2 = pooled_scores(cs, again)
    assert o2 >= TOL["fusion_inclined_overlap"] and p2 >= TOL["fusion_inclined_precision"], (o2, p2)
    assert o2 >= o1 - 0.01 and p2 >= p1 - 0.01  # never worse than the first selection
    assert len(areas2) == len(areas) >= 2
    for a, b in zip(areas, areas2, strict=True):
        assert np.array_equal(a.arch_planes, b.arch_planes) and len(b.points) > 0.9 * len(a.points)
    err = _arch_errors(world, cs, areas2)
    assert err.max() <= TOL["fusion_arch_plane_m"] and np.median(err) <= 0.01, err.max()


def _oblique_face(sensor_x, noise, seed=0, n=3000):
    """Hits on a 15 cm inner flange face (a ring of radius 3 m about the x axis at x = 0) seen
    from a sensor on the axis at ``sensor_x``, with Gaussian range noise along each ray."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.4, np.pi - 0.4, n)
    true = np.c_[rng.uniform(-0.075, 0.075, n), 3.0 * np.cos(a), 3.0 * np.sin(a)]
    o = np.array([sensor_x, 0.0, 0.0])
    ray = (true - o) / np.linalg.norm(true - o, axis=1)[:, None]
    return true + ray * rng.normal(0.0, noise, n)[:, None], o


def test_the_range_noise_is_read_off_the_flange_face_and_undoes_the_oblique_offset():
    """The merge moves an oblique view's offset away from the sensor by 0.42 x noise x tan(angle
    off the plane), the noise read off the face's scatter across its pieces of line."""
    from perception.fusion.arch_plane import ArchPlane
    from perception.fusion.merge import MAX_OBLIQUE_SHIFT, OBLIQUE_SHIFT, _oblique_shift, _offset, _range_noise

    n = np.array([1.0, 0.0, 0.0])
    for noise in (0.015, 0.03, 0.045):
        H, o = _oblique_face(-2.0, noise)
        plane = ArchPlane(n, 0.0, np.zeros(3), len(H), True, H, sensor=o)
        assert _range_noise([plane], n) == pytest.approx(noise, rel=0.15)
        # 2 m before the ring of 3 m: tan = 2/3; the arch lies ahead along n: moved to +n
        assert _oblique_shift(H, o, n, noise) == pytest.approx(OBLIQUE_SHIFT * noise * 2 / 3, rel=0.05)
        assert _offset(plane, n, noise) - _offset(plane, n) == pytest.approx(_oblique_shift(H, o, n, noise))
    H, o = _oblique_face(2.0, 0.03)
    assert _oblique_shift(H, o, n, 0.03) < 0  # the sensor beyond the arch: moved to -n
    H, o = _oblique_face(0.0, 0.03)
    assert abs(_oblique_shift(H, o, n, 0.03)) < 1e-3  # square on: nothing to undo
    H, o = _oblique_face(-30.0, 0.1)
    assert _oblique_shift(H, o, n, 0.1) == MAX_OBLIQUE_SHIFT
    # without the sensor (or the noise) nothing moves
    plane = ArchPlane(n, 0.0, np.zeros(3), len(H), True, H)
    assert _range_noise([plane], n) is None and _offset(plane, n, 0.03) == _offset(plane, n)


def test_hits_of_an_arch_off_the_other_captures_do_not_tilt_the_merged_normal():
    """Four captures place an arch by its inner flange's hits; one of them took rock bumps at a
    grazing angle for it, 0.22 m off (inclined seed 16's crown view). Left out of the pooled
    normal and of the offset, the merged plane stays where the other three put it."""
    from perception.fusion.arch_plane import ArchPlane
    from perception.fusion.merge import _hits_off, _weighted_median
    from perception.fusion.pipeline import BayObservation, CaptureResult

    assert _weighted_median(np.array([3.0, 1.0, 2.0]), np.ones(3)) == 2.0
    assert _weighted_median(np.array([1.0, 2.0]), np.ones(2)) == 1.5
    assert _weighted_median(np.array([0.0, 10.0, 11.0]), np.array([5.0, 1.0, 1.0])) == 0.0
    rng = np.random.default_rng(2)
    a = np.linspace(0.3, np.pi - 0.3, 600)

    def hits(x0, a_lo, a_hi, tilt=0.0):
        m = (a >= a_lo) & (a <= a_hi)
        y, z = 4.5 * np.cos(a[m]), 3.5 + 4.5 * np.sin(a[m])
        return np.c_[x0 + tilt * z + rng.uniform(-0.075, 0.075, m.sum()), y, z]

    def plane(h):
        return ArchPlane(np.array([1.0, 0, 0]), -float(np.median(h[:, 0])), h.mean(axis=0), len(h), True, h)

    pieces = [(0.3, 1.2), (1.0, 2.1), (1.9, 2.8), (1.2, 2.0)]
    res = []
    for k, (lo, hi) in enumerate(pieces):
        h10 = hits(10.0, lo, hi)
        h11 = hits(11.0, lo, hi) if k != 3 else hits(10.78, lo, hi, tilt=0.05)  # bumps, tilted
        rock = np.c_[rng.uniform(10.2, 10.8, 200), rng.uniform(-4, 4, 200), np.full(200, 7.9)]
        bay = BayObservation(0, 1, rock, np.tile([0.0, 0.0, -1.0], (200, 1)), np.arange(200), 200, 1.0)
        res.append(CaptureResult("base_link", [], [plane(h10), plane(h11)], [bay], None, {}))
    obs = [(r, j, p) for r, c in enumerate(res) for j, p in enumerate(c.planes)]
    group = np.array([j for _, j, _ in obs])
    off = _hits_off(obs, group, np.ones(len(obs), bool), np.array([1.0, 0, 0]))
    assert off.tolist() == [False] * 7 + [True]
    (area,), _ = merge_captures(res)
    (three,), _ = merge_captures(res[:3])  # without the capture that took bumps for the arch
    assert np.degrees(np.arccos(min(1.0, area.arch_planes[1][:3] @ three.arch_planes[1][:3]))) < 0.02
    assert np.allclose(area.arch_planes[:, 3], three.arch_planes[:, 3], atol=0.002)


@pytest.mark.parametrize("seed", [3, 5])
def test_the_dusty_scene_is_perceived_through_its_veil(boom, seed):
    """Dust's glare veils every image and the colour camera's noise rules the grey rock's
    saturation: LSD found no arch edge in the dusty scene's 70 tiles, each capture's planes
    tilted 4-6 deg on the boxes' sides, and the merge found 1 bay of 3 (seed 3; 56.5 cm off).
    The contrast-stretched retry in veiled images finds every bay (measured here, largest /
    median distance over the whole arch: seed 3, the example scene's, 1.5 / 0.5 cm; seed 5 3.3 /
    1.1 cm, 4.9 / 1.8 cm until the fourteenth session, when cables beside a flange stopped
    widening its hits, ``test_clutter_beside_a_flange_does_not_move_its_arch``)."""
    import sim
    from perception.lines.edges import veil

    scene = sim.load_scene("sim/scenes/dusty.yaml").replace(seed=seed)
    world = sim.SimWorld(scene, robot=boom)
    cs = sim.simulate(scene, world=world)
    assert min(veil(i.image) for i in cs.images) >= 0.75  # every image veiled
    areas, _, areas2 = _second_pass(cs, _with_shipped_detector(cs, boom), boom)
    assert len(areas2) == len(cs.truth["bays"]) == 3
    err = _arch_errors(world, cs, areas2)
    assert err.max() <= 0.04 and np.median(err) <= 0.015, (err.max(), np.median(err))


def _perceived_folder(boom, scene_file: str, seed: int, folder):
    """The scene's seed simulated into a capture folder and perceived from it with the shipped
    detector: (world, captures, areas)."""
    import sim
    from perception.detection import ArchDetector
    from perception.fusion.folder import perceive_folder

    scene = sim.load_scene(f"sim/scenes/{scene_file}.yaml").replace(seed=seed)
    world = sim.SimWorld(scene, robot=boom)
    cs = sim.simulate(scene, folder, world=world)
    areas, _ = perceive_folder(folder, boom, detector=ArchDetector())
    return world, cs, areas


@pytest.mark.parametrize("scene_file, seed", [("circular", 2), ("dusty", 7)])
def test_a_false_inner_arch_does_not_split_a_bay(boom, scene_file, seed, tmp_path):
    """One capture's false arch between two true ones became an arch of the merge, and the bay
    the other captures saw across it was lost: circular seed 2, a scan that placed an arch at
    11.46 m by 153 hits of rock (the middle bay read 85.9 % within +-10 % after the touch-up);
    dusty seed 7, a box kept at 9.40 m by a capture whose scan was refused (the first bay 58.4 %),
    with the duct in that bay. Both perceive their three bays now, every plane over its arch (the
    production path: the capture folder, its PNG images, the shipped detector)."""
    world, cs, areas = _perceived_folder(boom, scene_file, seed, tmp_path)
    assert len(areas) == len(cs.truth["bays"]) == 3
    err = _arch_errors(world, cs, areas)
    assert err.max() <= 0.04, err.max()


def test_rock_behind_the_arches_profile_is_no_next_arch():
    """``_behind_profile``: seen along the arches' normal about the sensor, the innermost points
    of a candidate against those of the placed arches, sector by sector (their median)."""
    from dataclasses import replace

    from perception.fusion.scan3d import ScanConfig, _behind_profile

    rng = np.random.default_rng(1)
    n = np.array([1.0, 0.0, 0.0])

    def ring(radius, deg0, deg1, x, m=400, spread=0.0):
        a = np.radians(rng.uniform(deg0, deg1, m))
        r = radius + rng.uniform(0.0, spread, m)  # behind the innermost: side faces, rock
        return np.c_[np.full(m, x) + rng.uniform(-0.07, 0.07, m), r * np.cos(a), r * np.sin(a)]

    cfg = ScanConfig()
    known = np.r_[ring(4.0, 10, 170, 2.0, spread=0.2), ring(4.0, 10, 170, 3.0, spread=0.2)]
    arch = ring(4.0, 30, 150, 1.0, spread=0.15)  # an arch: its face on the profile, side faces behind
    rock = ring(4.2, 30, 150, 1.0, spread=0.1)  # rock standing out one spacing beyond: 0.2 m behind
    assert abs(_behind_profile(arch, known, n, cfg)) < 0.02
    assert abs(_behind_profile(rock, known, n, cfg) - 0.2) < 0.02
    narrow = ring(4.2, 30, 60, 1.0)  # 30 deg in common, under 45: undecided
    assert _behind_profile(narrow, known, n, cfg) is None
    assert abs(_behind_profile(narrow, known, n, replace(cfg, next_profile_deg=20.0)) - 0.2) < 0.02
    assert _behind_profile(ring(4.2, 190, 350, 1.0), known, n, cfg) is None  # no sector in common


@pytest.mark.parametrize("seed", [2, 8])
def test_rough_rock_one_spacing_before_the_first_arch_is_no_arch(boom, seed, tmp_path):
    """On large_overbreak's rough rock, the standing bumps in a slab one spacing before the first
    arch are spread over it, so their median lies where an arch would: three of the five captures
    that see the first arch confirmed one there, the merge kept it, and the demo sprayed a bay of
    rock that is not one (seed 8, efficiency 0.72). Such rock lies behind the arches' profile
    (``ScanConfig.next_behind``); seeds 1, 2, 5 and 8 perceive their four bays now; here every
    plane lies within 5 cm of its arch over the whole arch (measured: seed 2 1.1 cm, seed 8 1.2 cm;
    1.5 and 4.8 cm before the normal was pooled near the faces; the production path: the capture
    folder, its PNG images, the shipped detector)."""
    world, cs, areas = _perceived_folder(boom, "large_overbreak", seed, tmp_path)
    assert len(areas) == len(cs.truth["bays"]) == 4
    err = _arch_errors(world, cs, areas)
    assert err.max() <= 0.05, err.max()


def test_an_end_arch_seen_only_at_the_rocks_depth_goes_one_spacing_beyond():
    """Where no capture placed the arch beyond the last placed one by its hits, and every plane
    of it took its depth from the rock (the image's edges at the rock's depth, or a next arch on
    a few hits), the merge puts it one merged spacing beyond its placed neighbour within a
    quarter of a spacing (``merge.MAX_END_GAP_DEV``), not within ``NEXT_TOL`` only. Such planes
    scatter by 0.25 m on rough rock: large_overbreak seed 10's five put its last arch 19 cm short,
    15 cm from one spacing beyond, and the demo's last bay read 60.4 % within +-10 % before the
    touch-up and 76.6 % after (its capture folder: the next test)."""
    from perception.fusion.merge import _beyond_by_spacing

    offsets = np.array([9.0, 9.8, 10.6, 11.4, 12.05])
    placed = [True, True, True, True, False]
    assert _beyond_by_spacing(offsets, placed)[-1] == 12.05  # 15 cm off one spacing: kept
    assert _beyond_by_spacing(offsets, placed, [False] * 4 + [True])[-1] == pytest.approx(12.2)
    assert _beyond_by_spacing(offsets, placed, [False] * 5)[-1] == 12.05  # its depth from the arch
    far = offsets + [0, 0, 0, 0, 0.4]  # half a spacing past: not the next arch, kept where seen
    assert _beyond_by_spacing(far, placed, [False] * 4 + [True])[-1] == far[-1]


@pytest.mark.parametrize("seed, limit", [(6, 0.03), (10, 0.06)])
def test_rock_hits_beside_the_flanges_do_not_tilt_the_arches_normal(boom, seed, limit, tmp_path):
    """On large_overbreak's rough rock some captures' hits of an arch hold rock bumps beside the
    flange, and their scatter tilted the pooled normal: the planes lay up to 9.4 cm (seed 6) and
    10.3 cm (seed 10) from their arches over the whole arch. The normal is pooled again from the
    hits near each arch's face (``merge.POOL_SLACK``). Measured here: 2.1 and 4.8 cm, every
    plane's median distance at most 2.9 cm. Seed 10's last arch needs the quarter-spacing rule
    above as well: its median distance is 19.8 cm without it, 17.2 cm with neither."""
    world, cs, areas = _perceived_folder(boom, "large_overbreak", seed, tmp_path)
    assert len(areas) == len(cs.truth["bays"]) == 4
    err = _arch_errors(world, cs, areas, per_plane=True)
    assert max(e.max() for e in err) <= limit, [round(float(e.max()), 4) for e in err]
    assert max(float(np.median(e)) for e in err) <= 0.04


def test_clutter_beside_a_flange_does_not_move_its_arch(boom, tmp_path):
    """Cables and lamps along the wall stand out of the rock beside an arch like its flange, and
    their hits within the hit band widen the flange face's hits on one side: the dusty scene's
    first arch read 1.0-3.6 cm off in four of its five captures, its merged plane 2.4 cm (3.7 cm
    over the whole arch). Where an observation's hits span more than the face's width (the lower
    quartile of every observation's) by 2 cm, only those in its densest window of that width
    count. Measured: dusty seed 3 at most 1.6 cm over every arch, seed 5 0.3 cm (1.0 before)."""
    import sim
    from perception.detection import ArchDetector
    from perception.fusion.arch_plane import ArchPlane
    from perception.fusion.folder import perceive_folder
    from perception.fusion.merge import _offset

    # one observation: a 15 cm face and, past its upper edge, a cable's hits (8 % of them)
    rng = np.random.default_rng(0)
    n = np.array([1.0, 0.0, 0.0])
    face = np.c_[rng.uniform(-0.075, 0.075, 400), rng.uniform(2.0, 4.0, 400), np.full(400, 3.0)]
    cable = np.c_[rng.uniform(0.10, 0.16, 35), np.full(35, 4.2), rng.uniform(2.5, 3.0, 35)]
    p = ArchPlane(n, 0.0, np.zeros(3), 435, True, hits=np.r_[face, cable] + [9.0, 0.0, 0.0])
    assert abs(_offset(p, n) - 9.0) > 0.02  # the quantiles' midpoint moves with the cable
    assert abs(_offset(p, n, width=0.15) - 9.0) < 0.005
    clean = ArchPlane(n, 0.0, np.zeros(3), 400, True, hits=face + [9.0, 0.0, 0.0])
    assert _offset(clean, n, width=0.15) == _offset(clean, n)  # within the width: untouched

    scene = sim.load_scene("sim/scenes/dusty.yaml").replace(seed=3)
    world = sim.SimWorld(scene, robot=boom)
    cs = sim.simulate(scene, tmp_path / "capture", world=world)
    areas, _ = perceive_folder(tmp_path / "capture", boom, detector=ArchDetector())
    assert len(areas) == 3
    assert _arch_errors(world, cs, areas).max() <= TOL["fusion_arch_plane_m"]
