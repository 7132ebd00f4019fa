import subprocess
import sys

import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io import (
    decode_vlp16_packets,
    encode_pcd,
    encode_ply,
    load_cloud,
    read_bag_clouds,
    read_pcd,
)
from tests.conftest import REPO, SHARED
from tests.tolerances import TOL

NEBULA = SHARED / "data/real/nebula_vlp16"
NEBULA_BAG = NEBULA / "1673400471837873222"
NEBULA_REF = NEBULA / "1673400472138016708.pcd"
MINE = SHARED / "data/real/mine_pcr_jinchuan"


def _cloud(n=50, seed=3):
    rng = np.random.default_rng(seed)
    return PointCloud(rng.normal(size=(n, 3)), {"intensity": rng.uniform(0, 100, n).astype(np.float32),
                                                "ring": rng.integers(0, 16, n).astype(np.uint16)})


def test_nebula_vlp16_scan_matches_reference_point_for_point():
    scans = list(read_bag_clouds(NEBULA_BAG))
    assert len(scans) == 4
    ours = scans[-1].cloud
    ref = read_pcd(NEBULA_REF)
    assert len(ours) == len(ref) == 14831
    err = np.abs(ours.points - ref.points).max()
    assert err <= TOL["vlp16_match_m"], err
    assert np.array_equal(ours.fields["ring"], ref.fields["channel"])
    assert np.array_equal(ours.fields["return_type"], ref.fields["return_type"])
    assert np.array_equal(ours.fields["intensity"], ref.fields["intensity"])
    assert np.allclose(ours.fields["azimuth"], ref.fields["azimuth"], atol=1e-6)


def test_vlp16_single_return_packet_geometry():
    # one synthetic strongest-return packet: every laser at 10 m, azimuth 90 deg
    pkt = bytearray(1206)
    for b in range(12):
        o = b * 100
        pkt[o:o + 2] = b"\xff\xee"
        pkt[o + 2:o + 4] = (9000 + 20 * b).to_bytes(2, "little")
        for k in range(32):
            pkt[o + 4 + 3 * k:o + 6 + 3 * k] = (5000).to_bytes(2, "little")  # 5000 * 2 mm
            pkt[o + 6 + 3 * k] = k
    pkt[1204], pkt[1205] = 55, 0x22
    dec = decode_vlp16_packets([(bytes(pkt), 0.0)] * 3 + [(bytes(pkt), 0.1)])
    assert dec == []  # no wrap, no complete scan
    from perception.io.velodyne import _decode

    d = _decode(np.frombuffer(bytes(pkt), np.uint8)[None], 0.3, 300.0, 0, 35900)
    assert len(d.distance) == 384
    assert np.allclose(np.linalg.norm(d.xyz, axis=1), 10.0, atol=1e-5)
    assert np.all(d.xyz[:, 1] < -9.0 * np.cos(np.radians(15)))  # azimuth 90 deg is -y (clockwise)
    assert set(d.return_type.tolist()) == {3}


def test_vlp16_rejects_short_packet():
    with pytest.raises(BadInput, match="1206"):
        decode_vlp16_packets([(b"\x00" * 100, 0.0)])


@pytest.mark.parametrize("mode", ["ascii", "binary", "binary_compressed"])
def test_pcd_modes_keep_fields(tmp_path, mode):
    c = _cloud()
    import open3d as o3d

    t = o3d.t.geometry.PointCloud()
    t.point.positions = o3d.core.Tensor(c.points.astype(np.float32))
    t.point.intensity = o3d.core.Tensor(c.fields["intensity"][:, None])
    p = tmp_path / f"c_{mode}.pcd"
    o3d.t.io.write_point_cloud(str(p), t, write_ascii=mode == "ascii", compressed=mode == "binary_compressed")
    assert mode in p.read_bytes()[:400].decode("ascii", "replace")
    back = load_cloud(p)
    assert np.allclose(back.points, c.points, atol=1e-6)
    assert np.allclose(back.fields["intensity"], c.fields["intensity"], atol=1e-4)


def test_pcd_real_binary_compressed_matches_open3d():
    import open3d as o3d

    p = MINE / "2025-04-21-11-04-46.pcd"
    ours = read_pcd(p)
    ref = o3d.t.io.read_point_cloud(str(p))
    assert len(ours) == 176758
    assert np.array_equal(ours.points.astype(np.float32), ref.point.positions.numpy())
    assert np.array_equal(ours.fields["intensity"], ref.point.intensity.numpy()[:, 0])


def test_pcd_and_ply_round_trip(tmp_path):
    c = _cloud()
    for name, data in (("a.pcd", encode_pcd(c)), ("a.ply", encode_ply(c))):
        (tmp_path / name).write_bytes(data)
        back = load_cloud(tmp_path / name)
        assert np.allclose(back.points, c.points, atol=1e-6)
        assert np.array_equal(back.fields["ring"], c.fields["ring"])
        assert np.allclose(back.fields["intensity"], c.fields["intensity"])


def test_ply_open3d_ascii(tmp_path):
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(_cloud().points)))
    o3d.io.write_point_cloud(str(tmp_path / "b.ply"), pc, write_ascii=True)
    assert np.allclose(load_cloud(tmp_path / "b.ply").points, _cloud().points, atol=1e-6)


def test_xyz_and_csv_keep_extra_columns(tmp_path):
    (tmp_path / "a.csv").write_text("x,y,z,intensity,ring\n1,2,3,50,4\n4,5,6,60,5\n")
    c = load_cloud(tmp_path / "a.csv")
    assert c.points.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert c.fields["intensity"].tolist() == [50, 60] and c.fields["ring"].tolist() == [4, 5]
    (tmp_path / "b.xyz").write_text("# scan\n1 2 3 7\n4 5 6 8\n")
    assert load_cloud(tmp_path / "b.xyz").fields["f3"].tolist() == [7, 8]


def test_nan_points_dropped_and_counted(tmp_path, caplog):
    (tmp_path / "n.xyz").write_text("1 2 3\nnan 1 1\n4 5 inf\n7 8 9\n")
    with caplog.at_level("INFO"):
        c = load_cloud(tmp_path / "n.xyz")
    assert len(c) == 2
    assert "dropped 2 of 4" in caplog.text


@pytest.mark.parametrize("name,content,match", [
    ("empty.pcd", b"", "no DATA"),
    ("trunc.pcd", None, "truncated"),
    ("garbage.ply", b"hello", "not a PLY"),
    ("allnan.xyz", b"nan nan nan\n", "empty cloud"),
    ("empty.csv", b"x,y,z\n", "no data rows"),
    ("ragged.xyz", b"1 2 3\n4 5\n", "row 2"),
    ("bad.las", b"x", "unknown cloud format"),
    ("corrupt.pcd", None, "corrupt"),
])
def test_bad_files_raise_bad_input_naming_the_file(tmp_path, name, content, match):
    p = tmp_path / name
    if name == "trunc.pcd":
        content = encode_pcd(_cloud())[:-40]
    if name == "corrupt.pcd":
        head = (b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 10\nHEIGHT 1\n"
                b"POINTS 10\nDATA binary_compressed\n")
        content = head + (20).to_bytes(4, "little") + (120).to_bytes(4, "little") + b"\xff" * 20
    p.write_bytes(content)
    with pytest.raises(BadInput, match=match) as e:
        load_cloud(p)
    assert name in str(e.value)


def test_import_cli_writes_capture_folder(tmp_path):
    out = tmp_path / "cap"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "import", str(NEBULA_BAG), "--out", str(out)],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    import json

    caps = json.loads((out / "captures.json").read_text())
    assert [c["lidar"] for c in caps["captures"]] == [f"lidar/{i:03d}.pcd" for i in range(4)]
    last = load_cloud(out / caps["captures"][-1]["lidar"])
    assert len(last) == 14831 and {"intensity", "ring"} <= set(last.fields)


def test_import_cli_bad_bag_exit_2(tmp_path):
    bad = tmp_path / "x.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 10)
    r = subprocess.run([sys.executable, "-m", "sprayplan", "import", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2
    assert "x.bag" in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_nan_rows_inside_a_valid_pcd_are_dropped(tmp_path, caplog):
    c = _cloud(20)
    pts = np.array(c.points)
    pts[[3, 7]] = np.nan  # an organised cloud marks missing returns with NaN
    (tmp_path / "nan.pcd").write_bytes(encode_pcd(PointCloud(pts, dict(c.fields))))
    with caplog.at_level("INFO"):
        back = load_cloud(tmp_path / "nan.pcd")
    assert len(back) == 18 and "dropped 2 of 20" in caplog.text and "nan.pcd" in caplog.text
    assert np.array_equal(back.fields["ring"], np.delete(c.fields["ring"], [3, 7]))


@pytest.mark.parametrize("cmd", ["import", "thickness"])
def test_commands_have_help(cmd):
    r = subprocess.run([sys.executable, "-m", "sprayplan", cmd, "--help"], capture_output=True, text=True,
                       cwd=REPO)
    assert r.returncode == 0 and "--out" in r.stdout
