"""FK of urdf/amv4200h.urdf against an independent DH implementation from the facts file."""

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import REPO, SHARED
from tests.tolerances import TOL

FACTS = SHARED / "facts/amv4200h_boom.yaml"


def _expr(v, q):
    if isinstance(v, (int, float)):
        return float(v)
    return float(eval(v, {"__builtins__": {}}, {"q": q, "pi": math.pi}))  # facts-file formulas


def dh_fk(q, facts):
    """T_boom_mount_nozzle by standard DH: T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    T = np.eye(4)
    for row in facts["dh"]:
        th, d, a, al = (_expr(row[k], q) for k in ("theta", "d", "a", "alpha"))
        ct, st_, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
        T = T @ np.array([[ct, -st_ * ca, st_ * sa, a * ct],
                          [st_, ct * ca, -ct * sa, a * st_],
                          [0, sa, ca, d],
                          [0, 0, 0, 1]])
    return T


def rot_angle(Ra, Rb):
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return math.acos(max(-1.0, min(1.0, c)))


@pytest.fixture(scope="module")
def facts():
    return yaml.safe_load(FACTS.read_text())


def test_fk_matches_dh_at_200_random_configurations(boom, facts):
    rng = np.random.default_rng(20261213)
    lim = facts["joint_limits"]
    lo = np.array([lim[n][0] for n in boom.joint_names])
    hi = np.array([lim[n][1] for n in boom.joint_names])
    T_base_mount = np.eye(4)
    T_base_mount[:3, 3] = (2.0, 0.0, 1.6)
    for _ in range(200):
        q = rng.uniform(lo, hi)
        T_dh = T_base_mount @ dh_fk(q, facts)
        T = boom.T_base_frame(q, "nozzle")
        assert np.linalg.norm(T[:3, 3] - T_dh[:3, 3]) < TOL["fk_position_m"]
        assert rot_angle(T[:3, :3], T_dh[:3, :3]) < TOL["fk_rotation_rad"]
        assert np.allclose(boom.T_a_b(q, "boom_mount", "nozzle"), dh_fk(q, facts), atol=1e-9)


def test_published_check_point(boom):
    T = boom.T_a_b([0, 0, 7.012, 0, 0], "boom_mount", "nozzle")
    assert np.allclose(T[:3, 3], (7.47, -0.008, 0.314), atol=1e-3)
    assert np.allclose(T[:3, 2], (1, 0, 0), atol=1e-9)  # spraying along +x0


def test_joint_names_order_and_limits(boom, facts):
    assert boom.joint_names == ("slew", "lift", "telescope", "wrist_roll", "nozzle_tilt")
    assert boom.prismatic == (False, False, True, False, False)
    for i, n in enumerate(boom.joint_names):
        assert boom.limits.lower[i] == pytest.approx(facts["joint_limits"][n][0])
        assert boom.limits.upper[i] == pytest.approx(facts["joint_limits"][n][1])
    assert np.all(boom.limits.velocity > 0)
    # hydraulic boom: proximal joints slower than the wrist
    assert boom.limits.velocity[0] < boom.limits.velocity[3]
    assert boom.limits.acceleration[1] < boom.limits.acceleration[4]


def test_sensor_frames_look_along_spray_axis(boom):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(boom.limits.lower, boom.limits.upper)
        T_n = boom.T_base_frame(q, "nozzle")
        T_l = boom.T_base_frame(q, "lidar")
        T_c = boom.T_base_frame(q, "camera_optical")
        assert np.allclose(T_l[:3, 0], T_n[:3, 2], atol=1e-12)  # lidar x forward
        assert np.allclose(T_c[:3, 2], T_n[:3, 2], atol=1e-12)  # camera z forward
        assert np.allclose(T_c[:3, 1], -T_l[:3, 2], atol=1e-12)  # camera y down = -lidar z up
        assert 0.2 < np.linalg.norm(T_l[:3, 3] - T_n[:3, 3]) < 0.6  # near the wrist


def test_urdf_is_what_the_generator_writes():
    import runpy

    mod = runpy.run_path(str(REPO / "urdf/make_amv4200h.py"), run_name="check")
    assert mod["build"]() == (REPO / "urdf/amv4200h.urdf").read_text()


def test_collision_geometry_present(boom):
    import xml.etree.ElementTree as ET

    root = ET.fromstring(boom.xml)
    shapes = {c.find("geometry")[0].tag for c in root.iter("collision")}
    assert shapes == {"box", "cylinder"}
    links = {lk.get("name") for lk in root.iter("link") if lk.find("collision") is not None}
    assert {"base_link", "lift_link", "telescope_link", "tilt_link"} <= links


def test_limits_yaml_has_units_and_rationale():
    text = (REPO / "urdf/limits.yaml").read_text()
    doc = yaml.safe_load(text)
    assert "acceleration" in doc["units"] and "jerk" in doc["units"]
    for name in ("slew", "lift", "telescope", "wrist_roll", "nozzle_tilt"):
        assert doc["joints"][name]["acceleration"] > 0 and doc["joints"][name]["jerk"] > 0
    for line in text.splitlines():
        if line.strip().startswith(("acceleration:", "jerk:")):
            assert "#" in line, f"no rationale on: {line}"


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=5, max_size=5))
def test_transform_round_trip(boom, u):
    lim = boom.limits
    q = lim.lower + np.array(u) * (lim.upper - lim.lower)
    T_ab = boom.T_a_b(q, "lidar", "camera_optical")
    T_ba = boom.T_a_b(q, "camera_optical", "lidar")
    assert np.allclose(T_ab @ T_ba, np.eye(4), atol=TOL["transform_roundtrip"])
    # the mount is rigid: T_lidar_camera does not depend on q
    assert np.allclose(T_ab, boom.T_a_b(boom.neutral(), "lidar", "camera_optical"), atol=1e-12)


def test_collision_shapes_follow_the_boom(boom):
    """The outer and inner boom cylinders lie along the telescope axis; the nozzle arm ends at the tip."""
    shapes = {link: (T, kind, size) for link, T, kind, size in boom.collision_shapes()}
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(boom.limits.lower, boom.limits.upper)
        d = boom.jacobian(q, "telescope_link")[:3, 2]  # direction the telescope extends
        d /= np.linalg.norm(d)
        for link in ("lift_link", "telescope_link"):
            T = boom.T_base_frame(q, link) @ shapes[link][0]
            assert abs(T[:3, 2] @ d) > 1 - 1e-9, link
        T_arm = boom.T_base_frame(q, "tilt_link") @ shapes["tilt_link"][0]
        tip = T_arm[:3, 3] + T_arm[:3, 2] * shapes["tilt_link"][2][1] / 2
        ends = [tip, T_arm[:3, 3] - T_arm[:3, 2] * shapes["tilt_link"][2][1] / 2]
        assert min(np.linalg.norm(e - boom.T_base_frame(q, "nozzle")[:3, 3]) for e in ends) < 1e-3
        # the outer boom starts near the lift axis and the inner boom ends at the wrist
        T_in = boom.T_base_frame(q, "telescope_link") @ shapes["telescope_link"][0]
        far = T_in[:3, 3] + T_in[:3, 2] * shapes["telescope_link"][2][1] / 2
        assert np.linalg.norm(far - boom.T_base_frame(q, "telescope_link")[:3, 3]) < 1e-6
