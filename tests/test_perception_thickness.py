import json
import subprocess
import sys

import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io import encode_pcd, read_ply
from perception.thickness import ThicknessConfig, bay_ranges, measure_thickness, thickness_summary
from tests.conftest import REPO
from tests.perception.synth import Tunnel
from tests.tolerances import TOL


def _field(x, s):
    """Applied shotcrete [m], varying over 0.05 .. 0.15."""
    return 0.10 + 0.05 * np.sin(0.9 * x + 0.3) * np.cos(0.45 * s)


def _scans(seed, n=30000, noise=0.005, thickness=_field, hole=None):
    rng = np.random.default_rng(seed)
    tun = Tunnel(seed=seed, arches=())
    bp, _, bx, bs = tun.rock(n, rng, x_range=(9.0, 12.0))
    ap, _, ax, _ = tun.rock(n, rng, x_range=(8.7, 12.3), thickness=thickness)
    if hole is not None:
        ap = ap[(ax < hole[0]) | (ax > hole[1])]
    before = PointCloud(bp + rng.normal(scale=noise, size=bp.shape), frame="world")
    after = PointCloud(ap + rng.normal(scale=noise, size=ap.shape), frame="world")
    return before, after, thickness(bx, bs)


def test_thickness_accuracy_median_3mm_p95_10mm():
    before, after, truth = _scans(61)
    res = measure_thickness(before, after)
    err = np.abs(res.thickness - truth)
    ok = np.isfinite(err)
    med, p95 = float(np.median(err[ok])), float(np.percentile(err[ok], 95))
    print(f"thickness error: median {med * 1000:.2f} mm, p95 {p95 * 1000:.2f} mm, measured {ok.mean():.4f}")
    assert ok.mean() > 0.99
    assert med <= TOL["thickness_median_m"] and p95 <= TOL["thickness_p95_m"]


def test_no_spray_reads_zero_and_holes_are_unmeasured():
    before, after, _ = _scans(62, n=15000, thickness=lambda x, s: 0.0 * x, hole=(10.0, 10.6))
    res = measure_thickness(before, after)
    x = res.points[:, 0]
    inside_hole = (x > 10.1) & (x < 10.5)
    assert np.isnan(res.thickness[inside_hole]).mean() > 0.95
    rest = np.isfinite(res.thickness) & ~inside_hole
    assert abs(np.median(res.thickness[rest])) < 0.002


def test_summary_per_bay_and_json_safe():
    before, after, truth = _scans(63, n=15000)
    res = measure_thickness(before, after)
    s = thickness_summary(res, bay_ranges(res.points[:, 0], arches=[9.0, 10.0, 11.0, 12.0]), target=0.10)
    assert [b["x_range"] for b in s["bays"]] == [[9.0, 10.0], [10.0, 11.0], [11.0, 12.0]]
    for b in s["bays"]:
        m = (res.points[:, 0] >= b["x_range"][0]) & (res.points[:, 0] < b["x_range"][1])
        assert b["count"] == int(m.sum())
        assert abs(b["mean"] - np.mean(truth[m])) < 0.002
    json.dumps(s, allow_nan=False)
    with pytest.raises(BadInput, match="frame"):
        measure_thickness(before, PointCloud(after.points, frame="lidar"))
    with pytest.raises(BadInput):
        ThicknessConfig(k_before=1)


def test_thickness_cli_writes_ply_with_property_and_json(tmp_path):
    before, after, truth = _scans(64, n=12000)
    (tmp_path / "b.pcd").write_bytes(encode_pcd(before))
    (tmp_path / "a.pcd").write_bytes(encode_pcd(after))
    out = tmp_path / "run" / "thickness.ply"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "thickness", "--before", str(tmp_path / "b.pcd"),
                        "--after", str(tmp_path / "a.pcd"), "--out", str(out), "--target-thickness", "0.1",
                        "--arches", "9,10,11,12"],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    ply = read_ply(out)
    assert len(ply) == len(before) and ply.fields["thickness"].dtype == np.float32
    assert {"red", "green", "blue"} <= set(ply.fields)
    err = np.abs(ply.fields["thickness"] - truth)
    assert np.nanmedian(err) < 0.003
    summary = json.loads((tmp_path / "run" / "thickness.json").read_text())
    assert summary["all"]["count"] == len(before) and len(summary["bays"]) == 3


def test_thickness_cli_too_few_points_names_the_files_exit_2(tmp_path):
    before, after, _ = _scans(65, n=12000)
    (tmp_path / "b.pcd").write_bytes(encode_pcd(before))
    (tmp_path / "few.pcd").write_bytes(encode_pcd(PointCloud(after.points[:20], frame="world")))
    out = tmp_path / "run" / "thickness.ply"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "thickness", "--before", str(tmp_path / "b.pcd"),
                        "--after", str(tmp_path / "few.pcd"), "--out", str(out)],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "few.pcd" in r.stderr and "50 after points" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists() and not out.parent.exists()


def test_thickness_cli_bad_input_exit_2(tmp_path):
    (tmp_path / "b.pcd").write_bytes(b"VERSION 0.7\nFIELDS x y z\n")
    r = subprocess.run([sys.executable, "-m", "sprayplan", "thickness", "--before", str(tmp_path / "b.pcd"),
                        "--after", str(tmp_path / "b.pcd"), "--out", str(tmp_path / "t.ply")],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "b.pcd" in r.stderr and "Traceback" not in r.stderr


def _layer_scans(boom, scene: str) -> tuple[np.ndarray, PointCloud]:
    """The scene's first two scans before (its mid-bay rock, away from the arches' steel and
    the floor) and after a 10 cm layer laid along the lining's normal (world frame)."""
    from sim import SimWorld, load_scene
    from sim.materials import Material

    w = SimWorld(load_scene(REPO / f"sim/scenes/{scene}.yaml"), robot=boom)
    after_w = w.with_tunnel(w.tunnel.sprayed(np.full(w.tunnel.rock_shape, 0.10)))
    b_pts, a_pts = [], []
    for cid, q in enumerate(w.scan_joints()[:2]):
        b, a = w.scan(q, cid), after_w.scan(q, cid)
        b_pts.append(b.points_world()[b.material == Material.ROCK])
        a_pts.append(a.points_world())
    before = np.concatenate(b_pts)
    frac = np.abs(before[:, 0] - np.round(before[:, 0]))
    return before[(frac > 0.25) & (before[:, 2] > 0.8)], PointCloud(np.concatenate(a_pts), frame="world")


def test_simulated_rock_layer_reads_its_thickness(boom):
    """A 10 cm layer built along the lining's normal on the simulator's rough rock.

    Rock asperities tilt a 20-point plane 15-20 deg off the lining: measured along that tilted
    normal the layer read cos(tilt) thin, and two re-centrings of the after patch left it short
    too. The earlier measurement read this layer 2.0 mm thin with a 13.6 mm median error and
    left 42 % of the points unmeasured (on the demo's perceived bays: 4.5 mm thin).
    """
    before, after = _layer_scans(boom, "frontal")
    res = measure_thickness(PointCloud(before, frame="world"), after)
    t = res.thickness[np.isfinite(res.thickness)]
    bias = float(np.median(t)) - 0.10
    print(f"10 cm layer on simulated rock: median bias {bias * 1e3:.2f} mm, |error| "
          f"{np.median(np.abs(t - 0.10)) * 1e3:.2f} mm over {len(t)} of {len(before)} points")
    assert len(t) > 0.8 * len(before)
    assert abs(bias) < 0.0015
    assert np.median(np.abs(t - 0.10)) < 0.010


def test_the_demos_second_scan_reads_a_layer_on_rough_rock_unbiased(boom):
    """The demo measures on the perceived bays' 5 cm voxels. There the thickness tool's 100
    neighbours for the normal line span 0.28 m, and on large_overbreak's rock (0.4 m of
    overbreak, 5 cm roughness) that line leans off the lining: a 10 cm layer read 0.89 mm thin
    here, and over the demo's bays 3.0 mm (seed 8), enough to call 94 mm rock thin and lay
    patches on it. The demo's ``THICKNESS_K_NORMAL`` (300, about 0.5 m) reads it 0.38 mm thin."""
    from perception.fusion.voxel import voxel_merge
    from sprayplan.pipeline import THICKNESS_K_NORMAL

    before, after = _layer_scans(boom, "large_overbreak")
    before, _ = voxel_merge(before, None, 0.05)
    bias = {}
    for k in (ThicknessConfig().k_normal, THICKNESS_K_NORMAL):
        t = measure_thickness(PointCloud(before, frame="world"), after, ThicknessConfig(k_normal=k)).thickness
        bias[k] = float(np.median(t[np.isfinite(t)])) - 0.10
    print(f"10 cm layer on large_overbreak's rock, 5 cm voxels: median bias {bias}")
    assert abs(bias[THICKNESS_K_NORMAL]) < 0.0006
