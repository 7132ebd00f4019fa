"""Loading URDFs: real ones with missing meshes, and every kind of bad input."""

import warnings

import numpy as np
import pytest

from kinematics import BadInput, FrameNotFound, load_robot
from tests.conftest import ROBETARME_URDF


def test_robetarme_loads_with_one_warning_naming_missing_meshes():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(ROBETARME_URDF, tool="shotcrete_base_link")
    ours = [w for w in caught if "mesh file(s) not found" in str(w.message)]
    assert len(ours) == 1
    msg = str(ours[0].message)
    assert "shotcrete_nozzle.STL" in msg  # the absolute file:// mesh of another machine
    assert "collision/Link_1.STL" not in msg  # package:// collision meshes are here: resolved
    assert robot.nq == 6 and robot.joint_names == tuple(f"Joint_{i}" for i in range(6))
    assert robot.locked_joints == ("Joint_6",)
    assert "shotcrete_base_link" in robot.frames


def test_package_roots_mapping_resolves_meshes(tmp_path):
    urdf = tmp_path / "r.urdf"
    mesh_dir = tmp_path / "pkgroot" / "meshes"
    mesh_dir.mkdir(parents=True)
    (mesh_dir / "m.stl").write_text("solid m\nendsolid m\n")
    urdf.write_text(_tiny("package://mypkg/meshes/m.stl"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = load_robot(urdf, package_roots={"mypkg": tmp_path / "pkgroot"})
    assert str(mesh_dir / "m.stl") in robot.xml
    with pytest.warns(UserWarning, match="package://mypkg/meshes/m.stl"):
        load_robot(urdf)


def _tiny(mesh="package://x/none.stl", tool="tip"):
    return f"""<robot name="tiny">
  <link name="base"><visual><geometry><mesh filename="{mesh}"/></geometry></visual></link>
  <link name="arm"/><link name="{tool}"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="j2" type="fixed"><parent link="arm"/><child link="{tool}"/>
    <origin xyz="1 0 0"/></joint>
</robot>"""


def test_missing_file(tmp_path):
    with pytest.raises(BadInput) as exc:
        load_robot(tmp_path / "nope.urdf")
    assert "nope.urdf" in str(exc.value) and "no such" in str(exc.value)


def test_malformed_xml(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(BadInput) as exc:
        load_robot(bad)
    assert "bad.urdf" in str(exc.value) and "malformed XML" in str(exc.value)


def test_not_a_robot(tmp_path):
    bad = tmp_path / "scene.urdf"
    bad.write_text("<scene/>")
    with pytest.raises(BadInput, match="<robot>"):
        load_robot(bad)


def test_missing_tool_frame_lists_frames(tmp_path):
    urdf = tmp_path / "t.urdf"
    urdf.write_text(_tiny())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(FrameNotFound) as exc:
            load_robot(urdf, tool="nozzle")
    assert exc.value.name == "nozzle"
    assert "tip" in exc.value.available and "base" in exc.value.available


def test_frame_not_found_on_fk(boom):
    with pytest.raises(FrameNotFound, match="nozzle"):
        boom.T_base_frame(boom.neutral(), "nozle")


@pytest.mark.parametrize("q", [[0, 0, 8], [0, 0, 8, 0, 0, 0], [[0, 0, 8, 0, 0]]])
def test_wrong_length_q(boom, q):
    with pytest.raises(BadInput, match="expected 5 joint values"):
        boom.T_base_frame(q)


def test_nan_q(boom):
    with pytest.raises(BadInput, match="finite"):
        boom.jacobian([0, np.nan, 8, 0, 0])
    with pytest.raises(BadInput, match="finite"):
        boom.clamp([0, 0, np.inf, 0, 0])


def test_nan_ik_target(boom_ik):
    with pytest.raises(BadInput):
        boom_ik.solve([np.nan, 0, 0], [1, 0, 0])
    with pytest.raises(BadInput, match="zero"):
        boom_ik.solve([10, 0, 2], [0, 0, 0])


def test_clamp(boom):
    q = boom.clamp([9, -9, 100, 0, 0])
    assert np.allclose(q, [1.134464, -0.279253, 15.012, 0, 0])


def test_limits_dict(boom):
    d = boom.limits.as_dict()
    assert list(d) == list(boom.joint_names)
    assert d["telescope"]["position"] == [7.012, 15.012]
    assert set(d["slew"]) == {"position", "velocity", "acceleration", "jerk"}


def test_bad_limits_yaml(tmp_path):
    from kinematics import default_urdf

    lim = tmp_path / "limits.yaml"
    lim.write_text("joints: {slew: {acceleration: 1}}\n")
    with pytest.raises(BadInput, match="jerk"):
        load_robot(default_urdf(), limits=lim)
    lim.write_text("joints: {elbow: {acceleration: 1, jerk: 2}}\n")
    with pytest.raises(BadInput, match="unknown joints"):
        load_robot(default_urdf(), limits=lim)
