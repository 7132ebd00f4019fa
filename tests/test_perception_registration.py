import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io import load_cloud
from perception.registration import (
    PlaneTarget,
    estimate_normals,
    fk_priors,
    merge_sensors,
    point_to_plane_icp,
    register_scans,
)
from tests.conftest import SHARED
from tests.perception.synth import Tunnel, perturb, pose, pose_error, scan
from tests.tolerances import TOL


def _world(tunnel, seed):
    rng = np.random.default_rng(seed)
    return np.vstack([tunnel.rock(90000, rng)[0], tunnel.ribs(4000, rng), tunnel.floor(12000, rng)])


TRUTH = [pose(6 + 0.7 * i, 0.3 * np.sin(i), 2.5, 0.02 * i, 0.1 * i, 0.05 * i) for i in range(4)]


def test_icp_recovers_a_known_motion():
    rng = np.random.default_rng(7)
    pts = _world(Tunnel(seed=2, length=10.0, arches=(4.0, 5.0, 6.0)), 7)
    target = PlaneTarget.build(pts, estimate_normals(pts))
    T_true = pose(0.05, -0.04, 0.03, 0.01, -0.02, 0.015)
    src = (pts[::4] - T_true[:3, 3]) @ T_true[:3, :3] + rng.normal(scale=0.003, size=pts[::4].shape)
    res = point_to_plane_icp(src, target, np.eye(4))
    e_t, e_r = pose_error(res.T, T_true)
    assert e_t < 2e-3 and e_r < np.radians(0.05), (e_t, e_r)
    assert not res.is_degenerate and res.fitness > 0.99


def test_multiscan_from_perturbed_priors_to_1cm_01deg():
    rng = np.random.default_rng(31)
    world = _world(Tunnel(seed=5), 31)
    scans = [scan(world, T, rng, max_range=10.0) for T in TRUTH]
    priors = [TRUTH[0]] + [perturb(T, rng, 0.10, 2.0) for T in TRUTH[1:]]
    reg = register_scans(scans, priors)
    errs = [pose_error(T, Tt) for T, Tt in zip(reg.poses, TRUTH, strict=True)]
    print("registration errors [m, deg]:", [(round(a, 4), round(np.degrees(b), 4)) for a, b in errs])
    assert reg.degenerate_scans == []
    for e_t, e_r in errs:
        assert e_t <= TOL["registration_m"] and e_r <= TOL["registration_rad"]
    assert all(r["degenerate"] is False for r in reg.report()[1:])


def test_degenerate_stretch_keeps_prior_along_axis_and_says_so():
    rng = np.random.default_rng(32)
    smooth = Tunnel(seed=5, overbreak=0.0, arches=())  # no arches, no relief: featureless along x
    world = _world(smooth, 32)
    scans = [scan(world, T, rng, max_range=10.0) for T in TRUTH]
    priors = [TRUTH[0]] + [perturb(T, rng, 0.10, 2.0) for T in TRUTH[1:]]
    reg = register_scans(scans, priors)
    assert reg.degenerate_scans == [1, 2, 3]
    for r in reg.results[1:]:
        axis = r.degenerate_translation
        assert len(axis) == 1 and abs(axis[0][0]) > 0.99  # the tunnel axis, world x
    for i in range(1, 4):
        d = reg.poses[i][:3, 3] - TRUTH[i][:3, 3]
        assert np.hypot(d[1], d[2]) < 0.01  # across the axis: corrected
        T_init = reg.poses[i - 1] @ np.linalg.inv(priors[i - 1]) @ priors[i]
        c = scans[i].points.mean(axis=0)  # ICP turns about the scan's centroid
        moved = (reg.poses[i][:3, :3] @ c + reg.poses[i][:3, 3]) - (T_init[:3, :3] @ c + T_init[:3, 3])
        prior_err = TRUTH[i][:3, :3] @ c + TRUTH[i][:3, 3] - (T_init[:3, :3] @ c + T_init[:3, 3])
        # along it: ICP leaves (most of) the prior's error, it does not invent a correction
        # (within 2.5 cm: the null direction mixes in some rotation, re-linearised each step)
        assert abs(moved[0]) < 0.025, (moved, prior_err)
        assert np.linalg.norm(moved[1:]) > 0.02 or i == 0  # while ICP did correct across the axis
    assert all(r["degenerate"] for r in reg.report()[1:])


def test_fk_priors_follow_the_boom(boom):
    q = [np.zeros(5), np.array([0.2, 0.1, 1.0, 0.0, 0.1])]
    T_wb = pose(3.0, 0.0, 0.0, yaw=0.1)
    priors = fk_priors(boom, q, T_wb)
    for qi, T in zip(q, priors, strict=True):
        assert np.allclose(T, T_wb @ boom.T_base_frame(qi, "lidar"))


def test_merge_two_sensors_with_known_mounts():
    rng = np.random.default_rng(3)
    world = _world(Tunnel(seed=1, length=10.0), 3)
    mounts = {"left": pose(2.0, 0.5, 1.8, yaw=0.4), "right": pose(2.0, -0.5, 1.8, yaw=-0.4)}
    clouds = {k: scan(world, T, rng, max_range=6.0, noise=0.0) for k, T in mounts.items()}
    merged = merge_sensors(clouds, mounts, "world")
    assert len(merged) == sum(len(c) for c in clouds.values())
    from scipy.spatial import cKDTree

    assert cKDTree(world).query(merged.points)[0].max() < 1e-9
    assert set(np.unique(merged.fields["sensor"]).tolist()) == {0, 1}
    with pytest.raises(BadInput, match="no mount"):
        merge_sensors(clouds, {"left": mounts["left"]})


def test_register_rejects_mismatched_priors():
    with pytest.raises(BadInput, match="one prior per scan"):
        register_scans([PointCloud(np.zeros((10, 3)))], [])


def test_real_mine_map_cut_displaced_and_registered_back():
    """The 04-21 Jinchuan map, x in [0, 30] m, cut into 3 overlapping pieces, each displaced by a
    known transform (0.3 m / 3 deg) and registered back from priors perturbed by 10 cm / 2 deg."""
    cloud = load_cloud(SHARED / "data/real/mine_pcr_jinchuan/2025-04-21-11-04-46.pcd")
    p = cloud.points
    rng = np.random.default_rng(77)
    pieces = [(0.0, 13.0), (8.0, 21.0), (16.0, 29.0)]
    truth, scans = [], []
    for x0, x1 in pieces:
        sel = p[(p[:, 0] >= x0) & (p[:, 0] < x1) & (np.abs(p[:, 1]) < 8) & (p[:, 2] > -5)]
        T = perturb(np.eye(4), rng, 0.3, 3.0)  # T_map_piece
        truth.append(T)
        scans.append(PointCloud((sel - T[:3, 3]) @ T[:3, :3]))
    priors = [truth[0]] + [perturb(T, rng, 0.10, 2.0) for T in truth[1:]]
    reg = register_scans(scans, priors)
    errs = [pose_error(T, Tt) for T, Tt in zip(reg.poses, truth, strict=True)]
    print("mine pieces: errors [m, deg]", [(round(a, 4), round(np.degrees(b), 4)) for a, b in errs],
          "degenerate", reg.degenerate_scans, "rmse", [r and round(r.rmse, 4) for r in reg.results])
    for (e_t, e_r), r in zip(errs[1:], reg.results[1:], strict=True):
        assert e_r <= np.radians(0.3)
        assert e_t <= (0.15 if r.is_degenerate else 0.03)


def test_sim_vlp16_sweep_registered_from_fk_priors():
    """The simulator's default scene (VLP-16 preset: 16 rings, 3 cm range noise) at its scan sweep;
    priors from the boom's FK, perturbed by 10 cm / 2 deg. The 1 cm / 0.1 deg target holds for the
    dense, 5 mm-noise scans above; with 16 rings and 3 cm range noise the chain alone ends at about
    1.5 cm / 0.4 deg (pairwise ICP started *at the truth* drifts as far: the cost is flat), the
    leave-one-out refinement brings it to about 5 mm / 0.2 deg; we check 1 cm / 0.3 deg."""
    from sim import SimWorld, load_scene

    world = SimWorld(load_scene(None))
    qs = world.scan_joints()
    scans = [world.scan(q, i) for i, q in enumerate(qs)]
    fk = fk_priors(world.robot, qs, world.T_world_base)
    truth = [s.T_world_lidar for s in scans]
    assert max(np.abs(a - b).max() for a, b in zip(fk, truth, strict=True)) < 1e-9
    rng = np.random.default_rng(5)
    priors = [fk[0]] + [perturb(T, rng, 0.10, 2.0) for T in fk[1:]]
    reg = register_scans([PointCloud(s.points) for s in scans], priors)
    errs = [pose_error(T, Tt) for T, Tt in zip(reg.poses, truth, strict=True)]
    print("sim VLP-16 sweep errors [m, deg]:", [(round(a, 4), round(np.degrees(b), 3)) for a, b in errs])
    for e_t, e_r in errs:
        assert e_t <= 0.01 and e_r <= np.radians(0.3)
