"""Relocalization (issue 10): projection, Scan Context, the long tunnel, ICP refinement, pose, CLI."""

import importlib
import json
import math

import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.reloc import (
    RefineConfig,
    RelocMap,
    RelocPose,
    cut_scan,
    project_slices,
    refine_pose,
    relocalize,
    scan_context,
)
from perception.reloc.projection import SLICES
from sim.long_tunnel import LongTunnel, LongTunnelConfig, drive_poses, pose_matrix
from tests.tolerances import TOL

SHORT = LongTunnelConfig(length=60.0, sections=((0.0, 7.0, 3.2), (30.0, 8.5, 3.6)),
                         niches=((12.0, 3.0, -1, 1.5, 2.6), (44.0, 3.0, 1, 1.6, 2.6)),
                         passages=((24.0, 5.0, 1, 9.0, 3.0),), equipment=((38.0, -2.3, 7.0, 2.4, 2.8, 0.05),),
                         duct_end=50.0)


@pytest.fixture(scope="module")
def short():
    tunnel = LongTunnel(SHORT)
    P, I = tunnel.build_map()
    return tunnel, RelocMap(P, I)


def test_all_is_sorted_and_importable():
    mod = importlib.import_module("perception.reloc")
    assert list(mod.__all__) == sorted(mod.__all__)
    for name in mod.__all__:
        assert getattr(mod, name) is not None


def test_projection_puts_points_in_their_slice_pixel_and_channel():
    pts = np.array([[1.0, 0.0, 1.0], [0.0, 2.0, 0.0], [-3.0, -1.0, -1.0], [0.0, 0.0, 2.0], [30.0, 0.0, 0.0]])
    img = project_slices(pts, np.array([10.0, 20.0, 40.0, 40.0, 40.0]))
    assert img.shape == (9, 448, 448) and img.dtype == np.float32
    assert 0.0 <= img.min() and img.max() <= 1.0
    # x = 1 m -> row 234, y = 0 -> column 224; top slice [0.5, 1.5): height (1 - 0.5) / 1 = 0.5
    assert img[0, 234, 224] == pytest.approx(0.25) and img[1, 234, 224] == pytest.approx(0.5)
    assert img[3, 224, 244] > 0 and img[0, 224, 244] == 0 and img[6, 224, 244] == 0  # middle slice only
    assert img[6, 194, 214] > 0 and img[7, 194, 214] == pytest.approx(0.5)  # z = -1: bottom slice, middle
    assert img[::3].sum() == pytest.approx(3 * 0.25)  # z = 2 (above 1.5) and x = 30 (outside) dropped
    assert img[2, 234, 224] < img[8, 194, 214]  # reflectance follows intensity
    assert SLICES[0] == (0.5, 1.5) and SLICES[2] == (-1.5, -0.5)


def test_projection_guards_shapes():
    with pytest.raises(BadInput):
        project_slices(np.zeros((5, 2)))
    with pytest.raises(BadInput):
        project_slices(np.zeros((5, 3)), np.zeros(4))


def test_pose_record_validates_and_writes_the_contract_keys():
    p = RelocPose(1.0, 2.0, 2.0, 0.1, 0.9, True, "regressor+icp", rmse=0.02, fitness=0.9)
    assert {"x", "y", "z", "yaw", "confidence", "localised"} <= set(p.to_json())
    assert np.allclose(p.T, pose_matrix([1.0, 2.0, 2.0, 0.1]))
    with pytest.raises(BadInput):
        RelocPose(0, 0, 0, 0, 1.5, True, "x")
    with pytest.raises(BadInput):
        RelocPose(0, 0, 0, 0, 0.1, False, "x")  # not localised needs a reason
    with pytest.raises(BadInput):
        RelocPose(math.nan, 0, 0, 0, 0.1, True, "x")
    json.dumps(RelocPose(0, 0, 0, 0, 0.0, False, "x", reason="r").to_json(), allow_nan=False)


def test_long_tunnel_config_is_checked_and_profile_ramps():
    with pytest.raises(BadInput):
        LongTunnelConfig(length=10.0)
    with pytest.raises(BadInput):
        LongTunnelConfig(niches=((200.0, 3.0, 1, 1.0, 2.0),))
    w, h = SHORT.profile_at(np.array([10.0, 33.0, 40.0]))
    assert w[0] == 7.0 and 7.0 < w[1] < 8.5 and w[2] == 8.5 and h[2] == 3.6


def test_long_tunnel_scans_hit_the_mesh_and_map_is_deterministic(short):
    tunnel, rmap = short
    sc = tunnel.scan_at([20.0, 0.3, 2.0, 0.1], seed=3)
    assert len(sc.points) > 8000
    again = LongTunnel(SHORT).build_map()[0]
    assert rmap.sha256 == RelocMap(again).sha256
    # the niche at x = 12 .. 15 on the right pushes the wall out by 1.5 m
    pts = LongTunnel(SHORT).scan_at([13.5, 0.0, 2.0, 0.0], seed=1).points
    right = pts[(np.abs(pts[:, 0]) < 1.0) & (pts[:, 2] < -0.5) & (pts[:, 1] < 0)]
    assert right[:, 1].min() < -3.5 - 1.4


def test_drive_poses_are_seeded_and_inside_the_box():
    a, b = drive_poses(SHORT, 20, seed=5), drive_poses(SHORT, 20, seed=5)
    assert np.array_equal(a, b) and not np.array_equal(a, drive_poses(SHORT, 20, seed=6))
    assert a[:, 0].min() >= 4 and a[:, 0].max() <= SHORT.length - 4 and np.abs(a[:, 1]).max() <= 1.2


def test_scan_context_yaw_shift_is_recovered():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-20, 20, (4000, 2)), rng.uniform(-2, 3, 4000)]
    pts = pts[np.abs(pts[:, 1]) > 3 * np.abs(np.sin(pts[:, 0] / 3))]  # some structure
    yaw = math.radians(42.0)
    c, s = math.cos(yaw), math.sin(yaw)
    rotated = pts @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])  # the same world seen from a sensor turned by yaw
    d0, d1 = scan_context(pts), scan_context(rotated)
    assert d0.shape == (20, 60)
    shifts = [np.abs(np.roll(d1, k, axis=1) - d0).sum() for k in range(60)]  # sensor sector j = world j + k
    assert abs(int(np.argmin(shifts)) * 6 - 42) <= TOL["reloc_scan_context_yaw_deg"]


def test_cut_scan_hides_what_lies_behind_a_wall():
    y = np.linspace(-5, 5, 1000)  # 0.1 deg apart seen from 5 m: every 0.4 deg azimuth bin has one
    z = np.linspace(-1, 1, 50)
    Y, Z = np.meshgrid(y, z)
    near = np.c_[np.full(Y.size, 5.0), Y.ravel(), Z.ravel()]
    far = near + [5.0, 0, 0]
    pts, _ = cut_scan(np.vstack([near, far]), [0, 0, 0, 0], np.random.default_rng(0), range_noise=0.0)
    assert len(pts) > 100 and pts[:, 0].max() < 5.5  # the far wall is occluded
    with pytest.raises(BadInput):
        cut_scan(np.zeros((4, 2)), [0, 0, 0, 0], np.random.default_rng(0))


def test_refinement_from_a_rough_prior_reaches_centimetres(short):
    tunnel, rmap = short
    for k, truth in enumerate(drive_poses(SHORT, 3, seed=77)):
        sc = tunnel.scan_at(truth, seed=77_000 + k)
        prior = truth + [0.8, -0.3, 0.05, math.radians(3.0)]
        r = refine_pose(sc.points, rmap, [prior], "test")
        assert r.localised, r.reason
        assert math.hypot(r.x - truth[0], r.y - truth[1]) < TOL["reloc_refined_m"]
        assert abs(math.degrees(r.yaw - truth[3])) < TOL["reloc_refined_deg"]


def test_a_scan_of_another_place_is_not_localised(short):
    _, rmap = short
    other = LongTunnel(LongTunnelConfig(length=40.0, sections=((0.0, 12.0, 5.0),), niches=(), passages=(),
                                        equipment=(), duct_end=0.0, relief=0.0))
    sc = other.scan_at([20.0, 0.0, 2.0, 0.0], seed=1)
    r = refine_pose(sc.points, rmap, [[20.0, 0.0, 2.0, 0.0]], "test")
    assert not r.localised and r.reason and r.confidence < RefineConfig().min_confidence


def test_fallback_retrieval_plus_icp_never_confidently_wrong(short):
    tunnel, rmap = short
    good = 0
    for k, truth in enumerate(drive_poses(SHORT, 4, seed=88)):
        sc = tunnel.scan_at(truth, seed=88_000 + k)
        r = relocalize(sc.points, rmap)
        err = math.hypot(r.x - truth[0], r.y - truth[1])
        assert r.method == "retrieval+icp"
        if r.localised:
            assert err < TOL["reloc_within_m"]
            good += 1
    assert good >= 2


def test_map_guards_and_candidates_lie_inside(short):
    _, rmap = short
    c = rmap.candidates
    assert len(c) > 50 and np.abs(c[:, 1]).max() < 4.3 + 9.0
    assert np.mean(np.abs(c[:, 2] - 2.0) < 0.1) > 0.95  # a few stand on the parked equipment's roof
    with pytest.raises(BadInput):
        RelocMap(np.zeros((10, 3)))


def test_cli_relocalize_writes_pose_json_and_says_it_falls_back(short, tmp_path, capsys):
    from sim.pcd import pcd_bytes
    from sprayplan.cli import main

    tunnel, rmap = short
    (tmp_path / "map.pcd").write_bytes(pcd_bytes(rmap.points, rmap.intensity, np.zeros(len(rmap.points), np.uint16)))
    truth = [21.0, 0.4, 2.0, math.radians(5.0)]
    sc = tunnel.scan_at(truth, seed=5)
    (tmp_path / "scan.pcd").write_bytes(pcd_bytes(sc.points, sc.intensity, sc.ring))
    out = tmp_path / "pose.json"
    assert main(["relocalize", str(tmp_path / "scan.pcd"), "--map", str(tmp_path / "map.pcd"),
                 "--out", str(out)]) == 0
    assert "falling back" in capsys.readouterr().err
    pose = json.loads(out.read_text())
    assert {"x", "y", "z", "yaw", "confidence", "localised"} <= set(pose)
    if pose["localised"]:
        assert math.hypot(pose["x"] - truth[0], pose["y"] - truth[1]) < TOL["reloc_within_m"]
    (tmp_path / "bad.pcd").write_text("not a pcd")
    assert main(["relocalize", str(tmp_path / "bad.pcd"), "--map", str(tmp_path / "map.pcd"),
                 "--out", str(out)]) == 2


def test_shipped_model_matches_its_card_and_its_map():
    import hashlib

    from perception.reloc import PoseRegressor, find_model
    from perception.reloc.regressor import MODELS

    meta = json.loads((MODELS / "reloc_long_tunnel.json").read_text())
    onnx = MODELS / "reloc_long_tunnel.onnx"
    assert hashlib.sha256(onnx.read_bytes()).hexdigest() == meta["sha256"]
    assert onnx.stat().st_size < 8 * 2**20 and (MODELS / "reloc_long_tunnel.md").is_file()
    tunnel = LongTunnel()
    P, I = tunnel.build_map()  # the simulator must still make the map the model was trained on
    rmap = RelocMap(P, I)
    # bit for bit on the machine that trained it; elsewhere the ray caster's last bits move a few
    # hundred of its voxels' points, and the card's sample recognises it
    assert meta["map_sha256"] == rmap.sha256 or rmap.matches(meta["map_sample"])
    assert find_model(rmap) == onnx
    assert find_model(RelocMap(P + np.array([1.0, 0.0, 0.0], np.float32))) is None  # another map
    reg = PoseRegressor(onnx)
    truth = drive_poses(tunnel.config, 1, seed=901)[0]
    pose = reg.predict(tunnel.scan_at(truth, seed=901).points)
    assert pose.shape == (4,) and 0 <= pose[0] <= tunnel.config.length and abs(pose[3]) < 0.5


def test_a_map_built_again_with_noise_matches_its_card_and_another_layout_does_not():
    """The shipped model's map, built on another machine, differs in its float32 bits (the ray
    caster): 1e-6 m of noise on its scans changes 330 of its 474930 points and its sha256. The card's
    sample still finds it; the map one metre along, or without three of its four niches, does not."""
    from dataclasses import replace
    from types import SimpleNamespace

    tunnel = LongTunnel()
    P, _ = tunnel.build_map()
    card = RelocMap(P).sample()
    assert card["points"] == len(P) and len(card["sample"]) == 2000
    cast = tunnel.scan_at
    rng = np.random.default_rng(1)

    def noisy(pose, seed):
        sc = cast(pose, seed)
        return SimpleNamespace(points=sc.points + 1e-6 * rng.standard_normal(sc.points.shape), intensity=sc.intensity)

    tunnel.scan_at = noisy
    Q, _ = tunnel.build_map()
    again = RelocMap(Q)
    assert again.sha256 != RelocMap(P).sha256 and again.matches(card)
    assert not RelocMap(P + np.array([1.0, 0.0, 0.0], np.float32)).matches(card)
    cfg = replace(LongTunnelConfig(), niches=LongTunnelConfig().niches[:1])
    assert not RelocMap(LongTunnel(cfg).build_map()[0]).matches(card)
    assert not RelocMap(P[: len(P) // 2]).matches(card)
    assert not RelocMap(P).matches({"points": len(P)}) and not RelocMap(P).matches({"sample": []})


def test_distance_field_matches_the_kd_tree_within_half_a_cell():
    from scipy.spatial import cKDTree

    from perception.reloc.distance import DistanceField

    rng = np.random.default_rng(3)
    pts = np.c_[rng.uniform(0, 20, 3000), rng.uniform(-3, 3, 3000), rng.uniform(0, 4, 3000)]
    pts[:, 1] = np.where(pts[:, 1] > 0, 3.0, -3.0)  # two walls
    field = DistanceField(pts, cell=0.2, trunc=1.0)
    q = np.c_[rng.uniform(-5, 25, 20000), rng.uniform(-6, 6, 20000), rng.uniform(-2, 6, 20000)]
    d, _ = cKDTree(pts).query(q)
    got = field.query(q)
    assert got.shape == (20000,) and got.dtype == np.float32
    assert np.abs(got - np.minimum(d, 1.0)).max() <= 0.2 * math.sqrt(3) / 2 + 1.0 / 255 + 1e-6
    assert np.all(got[d > 1.2] == pytest.approx(1.0))  # far from the map, and outside its blocks
    assert field.query(q.reshape(100, 200, 3)).shape == (100, 200)
    with pytest.raises(BadInput):
        DistanceField(pts, cell=0.1, block=4, trunc=1.0)  # truncation beyond one block


def test_scan_context_yaw_is_finer_than_a_sector(short):
    tunnel, rmap = short
    errs = []
    for k, truth in enumerate(drive_poses(SHORT, 6, seed=55)):
        c = rmap.candidates[np.argmin(np.hypot(*(rmap.candidates[:, :2] - truth[:2]).T))]
        truth = np.r_[c[:3], truth[3]]  # at a database pose: only the yaw differs
        pose, _ = rmap.index.query(tunnel.scan_at(truth, seed=55_000 + k).points, k=1, shortlist=None)[0]
        errs.append(abs(math.degrees((pose[3] - truth[3] + math.pi) % (2 * math.pi) - math.pi)))
    assert np.median(errs) < 0.7, errs  # the 6 deg sectors alone: a median near 1.5 deg


def test_a_featureless_stretch_is_not_localised_rather_than_wrong():
    plain = LongTunnel(LongTunnelConfig(length=60.0, sections=((0.0, 7.0, 3.2),), niches=(), passages=(),
                                        equipment=(), duct_end=0.0, relief=0.0, lamp_spacing=1000.0))
    P, I = plain.build_map()
    rmap = RelocMap(P, I)
    for k, x in enumerate((24.0, 33.0)):
        truth = [x, 0.3, 2.0, math.radians(4.0)]
        r = relocalize(plain.scan_at(truth, seed=40 + k).points, rmap)
        assert not r.localised, r  # the scan cannot tell where along the tunnel it is
        assert r.reason.startswith(("degenerate", "ambiguous", "poor fit")) and r.confidence < 0.7


def test_fine_icp_that_runs_out_of_steps_is_repeated_or_reported(short):
    from perception.registration import IcpConfig
    from perception.reloc.refine import _downsample, _fine

    tunnel, rmap = short
    truth = np.array([27.0, 0.2, 2.0, 0.05])
    src = _downsample(tunnel.scan_at(truth, seed=9).points, 0.35, 30.0)
    start = pose_matrix(truth + [0.4, 0.1, 0.0, 0.02])
    one = IcpConfig(max_iterations=1, max_correspondence=0.5, tolerance=1e-4, huber=0.02)
    r, moving = _fine(src, rmap.target, start, one, passes=1)
    assert moving > 0.01  # one step, still on its way: reported, not taken as converged
    r, moving = _fine(src, rmap.target, start, IcpConfig(max_iterations=10, max_correspondence=0.5,
                                                         tolerance=3e-4, huber=0.02))
    assert moving == 0.0 and math.hypot(*(r.T[:2, 3] - truth[:2])) < TOL["reloc_refined_m"]
