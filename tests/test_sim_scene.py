"""Scene files: defaults, validation messages, round trips, the shipped examples."""

from pathlib import Path

import pytest
import yaml

from kinematics.errors import BadInput
from sim import load_scene
from tests.conftest import REPO

SCENES = sorted((REPO / "sim/scenes").glob("*.yaml"))


def test_defaults_are_architecture_md():
    s = load_scene(None)
    assert s.seed == 1
    t = s.tunnel
    assert (t.profile, t.width, t.wall_height, t.length, t.overbreak, t.roughness) == \
        ("arch", 9.0, 3.5, 16.0, 0.10, 0.02)
    a = s.arches
    assert (a.first_x, a.spacing, a.count, a.flange_width, a.depth) == (9.0, 1.0, 4, 0.15, 0.15)
    assert s.rig.base_pose == (0.0, 0.0, 0.0, 0.0)
    assert s.sensors.dust == 0.0
    assert s.sensors.lidar.rings == 16 and s.sensors.lidar.azimuth_step_deg == 0.2
    assert s.sensors.lidar.max_range == 100.0 and s.sensors.lidar.range_noise == 0.03
    sp = s.spray
    assert (sp.target_thickness, sp.flow_rate_m3_h, sp.rebound, sp.standoff, sp.sigma_ref,
            sp.layer_max) == (0.10, 10.0, 0.10, 1.5, 0.15, 0.07)
    assert not any(vars(s.clutter).values())
    assert s.arch_x == (9.0, 10.0, 11.0, 12.0)


def _write(tmp_path: Path, data) -> Path:
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


@pytest.mark.parametrize("data, words", [
    ({"tunel": {}}, ["unknown key 'tunel'", "tunnel", "arches", "sensors"]),
    ({"tunnel": {"widht": 9}}, ["unknown key 'tunnel.widht'", "width, wall_height"]),
    ({"arches": {"spacing": -1.0}}, ["arches.spacing", "-1.0", "out of range", "(0.0, 20.0]"]),
    ({"arches": {"spacing": 0}}, ["arches.spacing", "out of range"]),
    ({"arches": {"first_x": 15.0}}, ["outside the tunnel", "tunnel.length"]),
    ({"arches": {"count": 30}}, ["outside the tunnel"]),
    ({"tunnel": {"profile": "oval"}}, ["tunnel.profile", "'oval'", "arch, circle, horseshoe"]),
    ({"tunnel": {"width": "wide"}}, ["tunnel.width", "expected a number"]),
    ({"arches": {"count": 2.5}}, ["arches.count", "integer"]),
    ({"seed": -1}, ["seed", "out of range"]),
    ({"rig": {"base_pose": [0, 0, 0]}}, ["rig.base_pose", "4 numbers"]),
    ({"rig": {"scan_joints": [[0, 0, 8]]}}, ["rig.scan_joints[0]", "5 numbers"]),
    ({"sensors": {"lidar": {"preset": "hdl64"}}}, ["sensors.lidar.preset", "vlp16, os1-32, os1-64"]),
    ({"sensors": {"dust": 1.5}}, ["sensors.dust", "[0.0, 1.0]"]),
    ({"sensors": {"camera": {"dist": [0.1, 0.0]}}}, ["sensors.camera.dist", "5 numbers"]),
    ({"tunnel": {"profile": "circle", "wall_height": 4.4}}, ["tunnel.wall_height", "circle"]),
    ({"clutter": {"duct": "yes"}}, ["clutter.duct", "true or false"]),
    ([1, 2], ["expected a mapping"]),
])
def test_bad_scenes_name_key_value_and_what_is_allowed(tmp_path, data, words):
    p = _write(tmp_path, data)
    with pytest.raises(BadInput) as e:
        load_scene(p)
    msg = str(e.value)
    assert msg.startswith(str(p) + ": ")
    for w in words:
        assert w in msg, msg


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(BadInput, match="cannot read"):
        load_scene(tmp_path / "missing.yaml")
    with pytest.raises(BadInput, match="not valid YAML"):
        load_scene(_write(tmp_path, "tunnel: {width: [1, \n"))


def test_lidar_preset_and_override():
    s = load_scene({"sensors": {"lidar": {"preset": "os1-64", "rings": 48}}})
    li = s.sensors.lidar
    assert li.rings == 48 and li.fov_up_deg == 22.5 and li.azimuth_step_deg == pytest.approx(360 / 1024)


def test_round_trip_and_replace():
    s = load_scene({"seed": 4, "tunnel": {"profile": "horseshoe"},
                    "rig": {"scan_joints": [[0, 0.1, 8, 0, -1]]}})
    again = load_scene(yaml.safe_load(s.to_yaml()))
    assert again == s
    r = s.replace(seed=9, **{"tunnel.width": 8.0})
    assert r.seed == 9 and r.tunnel.width == 8.0 and r.tunnel.profile == "horseshoe"
    with pytest.raises(BadInput, match="unknown key 'tunnel.wdth'"):
        s.replace(**{"tunnel.wdth": 1})


def test_example_scenes_exist_and_load():
    names = {p.stem for p in SCENES}
    assert {"frontal", "inclined", "dusty", "circular", "large_overbreak"} <= names
    for p in SCENES:
        s = load_scene(p)
        assert s.source == str(p)
    assert load_scene(REPO / "sim/scenes/frontal.yaml").tunnel == load_scene(None).tunnel
