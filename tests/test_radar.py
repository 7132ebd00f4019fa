"""Dual 4D radar: simulated noise kinds, registration, the seed's filters, clustering, distances."""

import numpy as np
import pytest

from kinematics.errors import BadInput
from tests.tolerances import TOL


def _clouds(frame):
    from perception.cloud import PointCloud

    return {k: PointCloud(s.points, {"doppler": s.doppler, "snr": s.snr, "label": s.label}, k)
            for k, s in frame.radars.items()}


@pytest.fixture(scope="module")
def world():
    import sim
    from sim.safety_world import SafetyWorld

    scene = sim.load_scene({"seed": 11, "obstacles": [{"kind": "person", "position": [8.0, 1.0, 0.0]},
                                                      {"kind": "machine", "position": [12.5, -2.0, 0.0]},
                                                      {"kind": "board", "position": [7.0, -2.2, 0.0], "yaw": 0.2}]})
    return SafetyWorld(scene)


def test_mounts_as_in_the_seed(world):
    from sim.safety_world import safety_mounts

    m = safety_mounts()
    left, right = m["radar_left"], m["radar_right"]
    assert np.linalg.norm(left[:3, 3] - right[:3, 3]) == pytest.approx(0.2)
    assert left[2, 3] == pytest.approx(0.4575) and right[2, 3] == pytest.approx(0.4575)
    assert np.degrees(np.arctan2(left[1, 0], left[0, 0])) == pytest.approx(10.0)
    assert np.degrees(np.arctan2(right[1, 0], right[0, 0])) == pytest.approx(-10.0)
    assert m["infrared"][2, 3] == pytest.approx(0.55)
    assert np.allclose(m["infrared"][:3, 2], [np.cos(np.radians(2)), 0, -np.sin(np.radians(2))])  # looks ahead


def test_noise_kinds_where_the_seed_says(world):
    from sim.sensors.radar import LABELS

    f = world.frame(0)
    half = world.scene.tunnel.width / 2
    for name, scan in f.radars.items():
        scan.validate()
        p = scan.points_world()
        lab = scan.label
        for kind in ("ghost", "ground", "clutter", "surface"):
            assert (lab == LABELS[kind]).sum() > 5, (name, kind)
        for k in range(3):
            assert (lab == k).sum() > 10, (name, k)
        ghost = lab == LABELS["ghost"]
        o = scan.T_world_radar[:3, 3]
        ray = p[ghost] - o
        rng_ghost = np.linalg.norm(ray, axis=1)
        hits = world.caster.cast(o, ray / rng_ghost[:, None])
        # a ghost lies behind the real surface in its direction (multipath), or beyond the wall
        assert ((rng_ghost > hits.t + 0.3) | (np.abs(p[ghost, 1]) > half)).mean() > 0.95
        ground = lab == LABELS["ground"]
        assert np.percentile(p[ground, 2], 90) < 0.15  # floor layers and below-floor mirrors
        static = lab >= LABELS["surface"]
        assert np.abs(scan.doppler[static]).max() < 0.2  # the carrier stands still
        assert scan.doppler[lab == LABELS["clutter"]].std() > 0.3  # droplets swirl


def test_range_error_grows_with_range():
    import sim
    from sim.safety_world import SafetyWorld
    from sim.sensors.radar import RadarModel

    spread = []
    for x in (6.0, 14.0):  # a board facing the carrier, 3 m and 11 m ahead of the radars
        w = SafetyWorld(sim.load_scene({"seed": 4, "obstacles": [{"kind": "board", "position": [x, 0.0, 0.0]}]}),
                        radar=RadarModel(droplets=0, outliers=0))
        front = []
        for i in range(4):
            for scan in w.frame(i, infrared=False).radars.values():
                p = scan.points_world()[scan.label == 0]
                front.append(p[p[:, 0] < x][:, 0] - (x - 0.025))
        spread.append(np.concatenate(front).std())
    assert spread[1] > 1.3 * spread[0]
    with pytest.raises(BadInput):
        RadarModel(azimuth_deg=120)


def test_doppler_of_static_things_follows_the_carrier_speed():
    import sim
    from sim.safety_world import SafetyWorld

    w = SafetyWorld(sim.load_scene({"seed": 2}), speed=1.0)
    scan = w.frame(0, infrared=False).radars["radar_left"]
    solid = scan.label == -1
    u = scan.points[solid] / np.linalg.norm(scan.points[solid], axis=1, keepdims=True)
    v_radar = w.mounts["radar_left"][:3, :3].T @ np.array([1.0, 0, 0])
    assert np.abs(scan.doppler[solid] - (-(u @ v_radar))).max() < 0.2


def test_filters_clusters_and_distances_on_unseen_scenes():
    import sim
    from perception.safety import process_radars
    from sim.obstacles import random_obstacles
    from sim.safety_world import SafetyWorld

    rng = np.random.default_rng(2026)
    errors, found, total, ghosts_kept = [], 0, 0, 0
    for k in range(4):
        obs = random_obstacles(rng, 3, (5.0, 13.0), 4.5, kinds=("person", "machine", "board"))
        scene = sim.load_scene({"seed": 500 + k, "obstacles": [
            {"kind": o.kind, "position": list(o.position), "yaw": o.yaw} for o in obs]})
        w = SafetyWorld(scene)
        truth = w.truth()["obstacles"]
        r = process_radars(_clouds(w.frame(0, infrared=False)), w.mounts)
        lab = r.kept.fields["label"]
        ghosts_kept += int((lab == -2).sum())
        total += len(truth)
        seen = set()
        for idx, d in zip(r.clusters, r.distances, strict=True):
            ids, cnt = np.unique(lab[idx][lab[idx] >= 0], return_counts=True)
            if len(ids) and ids[np.argmax(cnt)] not in seen:
                j = int(ids[np.argmax(cnt)])
                seen.add(j)
                errors.append(abs(d - truth[j]["distance"]))
        found += len(seen)
    errors = np.array(errors)
    assert found / total >= TOL["radar_detected_min"]
    assert errors.mean() <= TOL["radar_distance_mean_m"] and errors.max() <= TOL["radar_distance_max_m"], errors
    assert ghosts_kept <= 3


def test_dbscan_against_brute_force():
    from perception.safety.cluster import dbscan

    rng = np.random.default_rng(1)
    pts = np.r_[rng.normal([0, 0], 0.1, (40, 2)), rng.normal([3, 1], 0.1, (25, 2)), rng.uniform(-5, 5, (15, 2))]
    eps, m = 0.3, 4
    lab = dbscan(pts, eps, m)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    core = (d <= eps).sum(1) >= m
    # brute force: flood fill over core points
    ref = -np.ones(len(pts), int)
    c = 0
    for i in np.flatnonzero(core):
        if ref[i] >= 0:
            continue
        stack = [i]
        ref[i] = c
        while stack:
            j = stack.pop()
            for n in np.flatnonzero((d[j] <= eps) & core & (ref < 0)):
                ref[n] = c
                stack.append(n)
        c += 1
    for i in np.flatnonzero(core):  # same partition of the core points
        same_ref = ref[core] == ref[i]
        same = lab[core] == lab[i]
        assert np.array_equal(same_ref, same)
    assert (lab == 0).sum() >= (lab == 1).sum() > 0  # largest first
    with pytest.raises(BadInput):
        dbscan(pts, -1.0)


def test_cluster_distance_is_the_nearest_point_in_the_horizontal_plane():
    from perception.safety.radar import cluster_distance, radar_origin
    from sim.safety_world import safety_mounts

    o = radar_origin(safety_mounts())
    assert np.allclose(o, [3.0, 0.0, 0.4575])
    pts = np.array([[8.0, 0.0, 2.0], [7.0, 0.0, 0.1], [9.0, 1.0, 0.5]])
    d, q = cluster_distance(pts, o)
    assert d == pytest.approx(4.0) and np.allclose(q, [7.0, 0.0])
    with pytest.raises(BadInput):
        radar_origin({"infrared": np.eye(4)})


def test_truth_distance_and_random_layouts():
    from sim.obstacles import Obstacle, random_obstacles
    from sim.safety_world import polygon_distance

    sq = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    assert polygon_distance(np.array([3.0, 0.0]), sq) == pytest.approx(2.0)
    assert polygon_distance(np.array([2.0, 2.0]), sq) == pytest.approx(np.sqrt(2.0))
    assert polygon_distance(np.array([0.2, 0.1]), sq) == 0.0
    person = Obstacle("person", (8.0, 0.0, 0.0))
    assert polygon_distance(np.array([3.0, 0.0]), person.footprint()) == pytest.approx(5.0 - 0.24, abs=1e-3)
    rng = np.random.default_rng(0)
    obs = random_obstacles(rng, 4)
    assert len(obs) == 4
    for i, a in enumerate(obs):
        assert np.all(np.abs(a.footprint()[:, 1]) <= 4.5 - 1.0 + 1e-9)
        for b in obs[i + 1:]:
            assert np.hypot(a.position[0] - b.position[0], a.position[1] - b.position[1]) >= 2.5
