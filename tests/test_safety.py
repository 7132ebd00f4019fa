"""The safety branch end to end: capture folder, fusion, passable region, `sprayplan safety`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kinematics.errors import BadInput

SCENE = Path(__file__).resolve().parent.parent / "sim" / "scenes" / "person_at_wall.yaml"


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    import sim
    from sim.safety_world import SafetyWorld, write_safety_capture

    scene = sim.load_scene({"seed": 21, "obstacles": [{"kind": "person", "position": [8.0, 1.2, 0.0]},
                                                      {"kind": "machine", "position": [12.0, -2.2, 0.0]}]})
    world = SafetyWorld(scene)
    folder = tmp_path_factory.mktemp("safety_capture")
    write_safety_capture(world, folder, frames=2)
    return folder, world


def test_capture_folder_round_trip(capture):
    from perception.safety import load_safety_capture
    from sim.safety_world import safety_mounts

    folder, world = capture
    cap = load_safety_capture(folder)
    assert len(cap.frames) == 2 and cap.meta["roadway"]["width"] == 9.0
    for k, T in safety_mounts().items():
        assert np.allclose(cap.mounts[k], T, atol=1e-6)
    img, clouds = cap.frame(0)
    assert img.shape == (288, 384) and set(clouds) == {"radar_left", "radar_right"}
    f = world.frame(0)
    assert np.array_equal(img, f.infrared.image)
    assert np.allclose(clouds["radar_left"].points, f.radars["radar_left"].points, atol=1e-6)
    assert np.allclose(clouds["radar_right"].fields["doppler"], f.radars["radar_right"].doppler)
    truth = json.loads((folder / "safety" / "truth.json").read_text())
    assert [o["kind"] for o in truth["obstacles"]] == ["person", "machine"]


def test_missing_or_broken_capture_is_bad_input(tmp_path):
    from perception.safety import load_safety_capture

    with pytest.raises(BadInput, match="no safety capture"):
        load_safety_capture(tmp_path)
    (tmp_path / "safety").mkdir()
    (tmp_path / "safety" / "safety.json").write_text('{"mounts": {}}')
    with pytest.raises(BadInput):
        load_safety_capture(tmp_path)


class _TruthDetector:
    """Boxes from the simulator's truth: isolates fusion from the learned detector."""

    def __init__(self, boxes, labels):
        from perception.detection.detection import Detection

        self.dets = [Detection(tuple(map(float, b)), 0.9, 0, lab) for b, lab in zip(boxes, labels, strict=True)]

    def detect(self, image):
        return self.dets


def test_fusion_gives_each_obstacle_its_class_and_radar_distance(capture):
    from perception.safety import SafetyPipeline, load_safety_capture

    folder, world = capture
    cap = load_safety_capture(folder)
    f = world.frame(0)
    truth = world.truth()["obstacles"]
    labels = [truth[k]["class"] for k in f.infrared.box_obstacles]
    pipe = SafetyPipeline(cap.mounts, cap.K, detector=_TruthDetector(f.infrared.boxes, labels))
    res = pipe.process(*cap.frame(0))
    fused = {o.label: o for o in res.obstacles if o.source == "fused"}
    assert set(fused) == {"person", "machine"}
    for t in truth:
        o = fused[t["class"]]
        assert abs(o.distance - t["distance"]) < 0.33
        assert np.linalg.norm(np.array(o.position[:2]) - t["position_base_link"][:2]) < 1.2
    # radar alone: the same clusters, all of class obstacle
    alone = SafetyPipeline(cap.mounts, cap.K).process(*cap.frame(0))
    assert {o.source for o in alone.obstacles} == {"radar"}
    assert {o.label for o in alone.obstacles} == {"obstacle"}
    assert len(alone.obstacles) == sum(o.source != "infrared" for o in res.obstacles)


def test_infrared_only_box_gets_a_floor_distance(capture):
    from perception.detection.detection import Detection
    from perception.safety import fuse, load_safety_capture, process_radars

    folder, world = capture
    cap = load_safety_capture(folder)
    radar = process_radars(cap.frame(0)[1], cap.mounts)
    # a box whose bottom edge meets the floor 6 m ahead of the camera, where no cluster is
    K, T = cap.K, cap.mounts["infrared"]
    p_cam = np.linalg.inv(T) @ np.array([3.0 + 6.0, 3.0, 0.0, 1.0])
    u, v = K[0, 0] * p_cam[0] / p_cam[2] + K[0, 2], K[1, 1] * p_cam[1] / p_cam[2] + K[1, 2]
    det = Detection((u - 10, v - 60, u + 10, v), 0.8, 0, "person")
    out = [o for o in fuse([det], radar, K, T) if o.source == "infrared"]
    assert len(out) == 1 and out[0].label == "person"
    assert np.allclose(out[0].position[:2], [9.0, 3.0], atol=0.05)
    assert out[0].distance == pytest.approx(np.hypot(6.0, 3.0), abs=0.05)


def test_passable_region_keeps_the_carrier_clear(capture):
    from perception.safety import SafetyPipeline, load_safety_capture
    from perception.safety.passable import CELL

    folder, world = capture
    cap = load_safety_capture(folder)
    res = SafetyPipeline(cap.mounts, cap.K).process(*cap.frame(1))
    reg = res.passable
    assert abs(reg.walls[0] - 4.5) < 0.3 and abs(reg.walls[1] + 4.5) < 0.3
    assert reg.area > 5.0 and len(reg.polygon) >= 3
    # the carrier's centre never comes within half its width of an obstacle point
    free = np.argwhere(reg.grid == CELL["passable"])
    xy = np.c_[reg.x0 + (free[:, 0] + 0.5) * reg.resolution, reg.y0 + (free[:, 1] + 0.5) * reg.resolution]
    pts = np.vstack([res.radar.kept.points[idx][:, :2] for idx in res.radar.clusters])
    d = np.linalg.norm(xy[:, None] - pts[None], axis=2).min(1)
    assert d.min() >= 1.3 - reg.resolution
    assert np.all(np.abs(xy[:, 1]) < 4.5 - 1.3 + reg.resolution)
    for o in res.obstacles:
        r, c = reg.cell_of(np.array(o.nearest)[None])
        assert reg.grid[r[0], c[0]] == CELL["obstacle"]
    img = reg.to_image()
    assert img.shape[2] == 3 and (img == (60, 200, 60)).all(2).any()
    j = reg.to_json()
    assert len(j["grid_rows"]) == reg.grid.shape[0] and j["frame"] == "base_link"


def test_safety_command_writes_obstacles_and_passable(tmp_path):
    out = tmp_path / "out" / "obstacles.json"
    cap = tmp_path / "cap"
    run = subprocess.run([sys.executable, "-m", "sprayplan", "safety", str(cap), "--out", str(out),
                          "--simulate", str(SCENE), "--no-detector"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    data = json.loads(out.read_text())
    assert data["frame"] == "base_link" and len(data["obstacles"]) >= 2
    truth = json.loads((cap / "safety" / "truth.json").read_text())["obstacles"]
    for t in truth:
        near = min(data["obstacles"], key=lambda o: np.hypot(*(np.array(o["position"][:2]) -
                                                              t["position_base_link"][:2])))
        assert abs(near["distance"] - t["distance"]) < 0.33
    assert (out.parent / "passable.png").stat().st_size > 100
    assert "polygon" in json.loads((out.parent / "passable.json").read_text())
    bad = subprocess.run([sys.executable, "-m", "sprayplan", "safety", str(tmp_path / "nothing"), "--out",
                          str(out), "--no-detector"], capture_output=True, text=True)
    assert bad.returncode == 2 and "safety" in bad.stderr
    helped = subprocess.run([sys.executable, "-m", "sprayplan", "safety", "--help"], capture_output=True, text=True)
    assert helped.returncode == 0 and "passable" in helped.stdout


def test_obstacles_scene_key_is_validated():
    import sim

    s = sim.load_scene(SCENE)
    assert [o.kind for o in s.obstacles] == ["person", "board"] and s.obstacles[0].label == "person"
    assert sim.load_scene(s.to_dict()).obstacles == s.obstacles
    assert sim.load_scene(None).obstacles == ()
    for bad in ([{"kind": "cow", "position": [1, 2, 0]}], [{"kind": "person", "position": [1, 2]}],
                [{"kind": "person", "position": [1, 2, 0], "height": 2}], "person"):
        with pytest.raises(BadInput, match="obstacles"):
            sim.load_scene({"obstacles": bad})


def test_safety_api_is_sorted_and_importable():
    import perception.safety as ps
    import planner

    assert list(ps.__all__) == sorted(ps.__all__)
    for name in ps.__all__:
        assert getattr(ps, name) is not None
    assert "SafetyPipeline" in __import__("perception").__all__
    assert {"InterlockConfig", "apply_interlock"} <= set(planner.__all__)
