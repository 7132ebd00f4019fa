"""The planner on real surfaces: a mine roadway section with our boom, a lab panel with the RoBétArmé arm."""

import warnings

import numpy as np
import pytest

from planner import SprayParams, area_from_surface, plan_areas, verify
from tests.conftest import SHARED

MINE = SHARED / "data/real/mine_pcr_jinchuan/2025-04-21-11-04-46.pcd"
PANEL = SHARED / "data/real/robetarme_wp5_realsense/transformed_pointcloud2.ply"


def mine_section(x0=9.5, x1=11.5):
    """Walls and roof of the 04-21 roadway between x0 and x1, in a base_link on its floor."""
    import open3d as o3d

    from perception.io import load_cloud

    P = np.array(load_cloud(MINE).points)
    P = P[(P[:, 0] > x0 - 0.3) & (P[:, 0] < x1 + 0.3)]
    floor = np.percentile(P[:, 2], 2)
    P = P[P[:, 2] > floor + 0.35]  # walls and roof: the floor is driven on, not sprayed
    y_mid = 0.5 * (np.percentile(P[:, 1], 2) + np.percentile(P[:, 1], 98))
    # base_link 10.5 m behind the section's middle, on the floor, on the centre line
    offset = np.array([0.5 * (x0 + x1) - 10.5, y_mid, floor])
    P = P - offset
    # The lining surface only: drop what stands inside the roadway (equipment, pipes, debris)
    # by keeping points far from the section's centre.
    z_mid = 0.5 * (np.percentile(P[:, 2], 2) + np.percentile(P[:, 2], 98))
    r = np.hypot(P[:, 1], P[:, 2] - z_mid)
    P = P[r > 0.8 * np.median(r)]
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.5, max_nn=30))
    N = np.asarray(pc.normals)
    centre = np.array([P[:, 0].mean(), 0.0, np.median(P[:, 2])])
    N[np.sum(N * (centre - P) * [0, 1, 1], axis=1) < 0] *= -1  # toward the roadway's axis
    return P, N, (x0 - offset[0], x1 - offset[0])


@pytest.mark.slow
def test_mine_section_with_two_arch_planes(boom):
    P, N, (a, b) = mine_section()
    area = area_from_surface(P, N, 0, (a + 0.5, b - 0.5))  # a 1 m bay between two arch planes
    # a 5.3 m roadway leaves the nozzle a narrow corridor: spray at 1.2 m (practice: 1.0-1.5 m)
    res = plan_areas([area], boom, SprayParams(standoff=1.2), keep_off_points=P)
    bay = res.bays[0]
    rep = verify(res.trajectory, boom, area.points, area.normals, standoff=1.2, geometry_stride=4)
    assert rep.violations["velocity"] == rep.violations["acceleration"] == rep.violations["jerk"] == 0
    assert rep.violations["position"] == 0 and rep.violations["keep_off"] == 0
    # Raw, unsprayed rock is rougher than the footprint: on the last 1.5 m of the lower walls
    # the footprints are blobs of rubble (points scatter 8-10 cm about their plane), and the
    # nozzle, following the smoothed surface, meets some of them off the band or at a steep
    # facet, some in planned leans up the wall (measured: 4.4 % off the band, 3.0 % over 10 deg
    # or over a planned lean + 10 deg, 0.69 of 12.8 m^2 unreachable; 9.3 % and 13.9 % before
    # the normals faced the rig across the axis and the verifier's footprint planes left out
    # the normals facing elsewhere). Those parts are sprayed, not cut: see planner/plan.py.
    assert rep.violations["standoff"] <= 0.06 * rep.spray_samples, rep.summary()
    assert rep.violations["angle"] <= 0.05 * rep.spray_samples, rep.summary()
    assert rep.spray_samples > 500
    lost = bay.unreachable_m2
    assert lost < 0.15 * bay.area_m2  # nearly all of the real roadway section is sprayed
    assert 12.0 < bay.area_m2 < 20.0  # 1 m of a ~5.3 x 5.5 m roadway's walls and roof
    # With skip_out_of_tolerance the spray is off where the jet would leave the tolerances:
    # the trajectory verifies on every sample, and what is left unsprayed is reported (measured:
    # 1.27 of 12.75 m^2 unreachable with 1403 samples off, 0.69 without).
    res2 = plan_areas([area], boom, SprayParams(standoff=1.2, skip_out_of_tolerance=True), keep_off_points=P)
    rep2 = verify(res2.trajectory, boom, area.points, area.normals, standoff=1.2)
    assert rep2.ok, rep2.summary()
    b2 = res2.bays[0]
    assert b2.out_of_tolerance and all(p["z_range"][0] < 1.5 for p in b2.out_of_tolerance)  # the rubble feet
    assert lost < b2.unreachable_m2 < 0.15 * b2.area_m2
    assert b2.lower_bound_s < bay.lower_bound_s


def test_mine_section_from_the_command_line_verifies_with_out_of_tolerance_parts_skipped(tmp_path):
    """The user's path: the section as a PLY in base_link, two arch planes, `sprayplan plan --surface`."""
    import json
    import subprocess
    import sys

    import open3d as o3d

    from tests.conftest import REPO

    P, N, (a, b) = mine_section()
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    pc.normals = o3d.utility.Vector3dVector(N)
    ply = tmp_path / "mine_section.ply"
    o3d.io.write_point_cloud(str(ply), pc)
    out = tmp_path / "traj.json"
    seams = tmp_path / "seams.json"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "plan", "--surface", str(ply), "--arches",
                        f"{a + 0.5},{b - 0.5}", "--standoff", "1.2", "--skip-out-of-tolerance", "--out", str(out),
                        "--seam-passes", str(seams)], capture_output=True, text=True, cwd=REPO)
    # measured: 1684 samples turned off, 1.14 of 12.33 m^2 unreachable; without the switch the
    # verifier fails (672 of 12182 checked samples off the band) and the command exits 1
    assert r.returncode == 0, r.stdout + r.stderr
    assert "OK:" in r.stdout and "spray off on" in r.stdout
    report = json.loads((tmp_path / "traj_report.json").read_text())
    assert report["verify"]["ok"] and report["spray"]["skip_out_of_tolerance"] is True
    bay = report["bays"][0]
    assert bay["out_of_tolerance"] and bay["unreachable_m2"] < 0.15 * bay["area_m2"]
    # the boom keeps off the whole surface, not only the bay it sprays: checked here on the whole
    # section (until the eighteenth session the command kept off the bay's points alone, and its
    # trajectory came 12 cm into the rock beside the bay: 460 of the samples checked under 0.3 m)
    from kinematics import load_robot
    from planner import JointTrajectory

    traj = JointTrajectory.from_json(json.loads(out.read_text()))
    whole = verify(traj, load_robot(), P, N, standoff=1.2, geometry_stride=50)
    assert whole.violations["keep_off"] == 0 and whole.worst["keep_off"] >= 0.3, whole.summary()
    # and its lining, `sprayplan coverage` on the same real surface: each point's area from its
    # neighbours in its tangent plane (measured: 13.05 m^2 for the 1 m bay, where the median
    # neighbour spacing squared gave 5.67 and the planner's fitted profile 14.5; mean 76.6 mm,
    # 62 % within +-10 % before any touch-up: the rubble feet left out of tolerance and the
    # strips at both arch planes, which this job ends on)
    cov = tmp_path / "coverage.json"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "coverage", str(out), "--surface", str(ply), "--bays",
                        f"{a + 0.5},{b - 0.5}", "--out", str(cov)], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    c = json.loads(cov.read_text())["bays"][0]
    assert 12.0 < c["area_m2"] < 15.0
    assert 0.07 < c["mean"] < 0.09 and 0.55 < c["within_10pct"] < 0.8, c
    q = report["spray"]["flow_rate_m3_h"] / 3600 * (1 - report["spray"]["rebound"])
    assert c["lower_bound_s"] == pytest.approx(c["area_m2"] * 0.1 / q, rel=1e-3)
    # with the seam passes along both arch planes run after it (measured: 62 -> 71 %; they lift
    # their strips from 65-67 to 79-81 % as planned and verify on the section)
    assert report["seam_passes"]["verify"]["ok"] and len(report["seam_passes"]["passes"]) == 2
    cov2 = tmp_path / "coverage_seams.json"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "coverage", str(out), str(seams), "--surface", str(ply),
                        "--bays", f"{a + 0.5},{b - 0.5}", "--out", str(cov2)], capture_output=True, text=True,
                       cwd=REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    c2 = json.loads(cov2.read_text())["bays"][0]
    assert c2["within_10pct"] > c["within_10pct"] + 0.05 and c2["mean"] > c["mean"], (c, c2)


def test_robetarme_panel_with_the_robetarme_arm(robetarme):
    from sprayplan.commands.plan import load_surface

    P, N = load_surface(PANEL)
    area = area_from_surface(P[::4], N[::4], 0, frame=robetarme.base, margin=0.03)  # the overrun below
    assert abs(area.normals.mean(axis=0)[0]) > 0.9  # a panel facing the arm
    # a lab rig: small nozzle and flow (2 m3/h), so that the 2.9 m arm can follow the passes; a
    # free-standing panel has no floor junction and no neighbouring lining to overlap, and its
    # depth-camera edges are too rough to aim past: no foot overrun, no seam overlap
    p = SprayParams(standoff=0.35, sigma_ref=0.04, target_thickness=0.03, layer_max=0.03, flow_rate_m3_h=2.0,
                    overrun=0.03, embed_arches=False, keep_off=0.1, sample_step=0.02, smoothing=0.08,
                    foot_overrun_factor=0.0, seam_overlap_factor=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = plan_areas([area], robetarme, p)
    rep = verify(res.trajectory, robetarme, area.points, area.normals, standoff=0.35, keep_off=0.1,
                 geometry_stride=2)
    # every check holds: where the arm can only lean 9 deg (the panel's rough depth-camera
    # edges, its top), the samples that would read over 9.5 deg are left out and reported
    assert rep.ok, rep.summary()
    assert res.bays[0].passes >= 5
    # the panel top is out of the arm's reach (measured: 29 % of the panel unreachable)
    assert res.bays[0].unreachable_m2 < 0.33 * res.bays[0].area_m2
