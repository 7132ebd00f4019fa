"""The deposition model and coverage statistics."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.coverage import deposit
from tests.conftest import REPO


def _plane(n=61, half=0.6):
    g = np.linspace(-half, half, n)
    X, Y = np.meshgrid(g, g)
    P = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    return P, N, (g[1] - g[0]) ** 2


def test_stationary_nozzle_matches_the_gaussian():
    P, N, a = _plane()
    O = np.array([[0.0, 0.0, 1.5]])
    A = np.array([[0.0, 0.0, -1.0]])
    t = deposit(P, N, O, A, dt=1.0, flow_rate_m3_s=0.003, rebound=0.1, sigma_ref=0.15, standoff=1.5)
    peak = (1 - 0.1) * 0.003 / (2 * math.pi * 0.15**2)
    assert t.max() == pytest.approx(peak, rel=1e-9)
    # the deposited volume is the delivered volume (the footprint lies inside the plane patch)
    assert (t * a).sum() == pytest.approx((1 - 0.1) * 0.003, rel=0.02)
    # about one sigma off the axis: exp(-r^2 / 2 sigma^2) of the peak, times cos theta
    k = np.argmin(np.linalg.norm(P - [0.15, 0, 0], axis=1))
    r = float(np.linalg.norm(P[k]))
    cos_t = 1.5 / math.hypot(1.5, r)
    assert t[k] == pytest.approx(peak * math.exp(-r * r / (2 * 0.15**2)) * cos_t, rel=1e-6)


def test_footprint_grows_with_distance_and_behind_is_dry():
    P, N, _ = _plane()
    A = np.array([[0.0, 0.0, -1.0]])
    near = deposit(P, N, np.array([[0, 0, 1.5]]), A, 1.0, 0.003, 0.1, 0.15, 1.5)
    far = deposit(P, N, np.array([[0, 0, 3.0]]), A, 1.0, 0.003, 0.1, 0.15, 1.5)
    assert far.max() == pytest.approx(near.max() / 4, rel=1e-6)  # sigma doubles
    away = deposit(P, N, np.array([[0, 0, 1.5]]), -A, 1.0, 0.003, 0.1, 0.15, 1.5)
    assert away.max() == 0.0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.booleans(), min_size=20, max_size=20))
def test_more_passes_never_lower_coverage(keep):
    P, N, _ = _plane(31)
    rng = np.random.default_rng(3)
    O = np.c_[rng.uniform(-0.4, 0.4, (20, 2)), np.full(20, 1.5)]
    A = np.tile([0.0, 0.0, -1.0], (20, 1))
    full = deposit(P, N, O, A, 0.5, 0.003, 0.1, 0.15, 1.5)
    keep = np.array(keep)
    part = deposit(P, N, O[keep], A[keep], 0.5, 0.003, 0.1, 0.15, 1.5) if keep.any() else np.zeros(len(P))
    assert np.all(part <= full + 1e-15)


@pytest.mark.slow
def test_coverage_cli(tmp_path):
    from perception.area import areas_to_json
    from tests.planner_data import synth_bay

    bay = synth_bay(11.075, 11.925)
    areas = tmp_path / "areas.json"
    areas.write_text(json.dumps(areas_to_json([bay])))
    traj = tmp_path / "trajectory.json"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "plan", str(areas), "--out", str(traj),
                        "--target-thickness", "0.05"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    # the surface: the bay's own points as an ASCII PLY with normals
    ply = tmp_path / "surface.ply"
    head = ["ply", "format ascii 1.0", f"element vertex {len(bay.points)}", "property float x", "property float y",
            "property float z", "property float nx", "property float ny", "property float nz", "end_header"]
    body = [" ".join(f"{v:.5f}" for v in (*p, *n)) for p, n in zip(bay.points, bay.normals, strict=True)]
    ply.write_text("\n".join(head + body) + "\n")
    out = tmp_path / "coverage.json"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "coverage", str(traj), "--surface", str(ply),
                        "--out", str(out), "--areas", str(areas)], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    cov = json.loads(out.read_text())
    assert set(cov) >= {"target_thickness", "bays", "total_time_s", "efficiency"}
    b = cov["bays"][0]
    assert set(b) >= {"id", "area_m2", "mean", "min", "max", "within_10pct", "spray_time_s", "lower_bound_s"}
    assert b["mean"] == pytest.approx(0.05, rel=0.15)
    assert out.with_suffix(".ply").is_file()
    # more trajectory files run after the first, each from where the one before ends: the same
    # job twice (it ends at rest where it starts) lays twice the lining
    twice = tmp_path / "twice.json"
    r = subprocess.run([sys.executable, "-m", "sprayplan", "coverage", str(traj), str(traj), "--surface", str(ply),
                        "--out", str(twice), "--areas", str(areas)], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    b2 = json.loads(twice.read_text())["bays"][0]
    assert b2["mean"] == pytest.approx(2 * b["mean"], rel=1e-6)
    # one that does not start where the first ends: exit 2, the file and why, nothing written
    moved = json.loads(traj.read_text())
    for pt in moved["points"]:
        pt["positions"][0] += 0.01
    bad = tmp_path / "moved.json"
    bad.write_text(json.dumps(moved))
    r = subprocess.run([sys.executable, "-m", "sprayplan", "coverage", str(traj), str(bad), "--surface", str(ply),
                        "--out", str(tmp_path / "no.json")], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "moved.json" in r.stderr and "cannot run after" in r.stderr, r.stderr
    assert not (tmp_path / "no.json").exists()


def test_bay_share_counts_a_boundary_point_half_in_each_bay():
    from planner.coverage import bay_share

    x = np.round(np.arange(0.0, 2.0 + 1e-9, 0.1), 6)  # a grid with points on the boundaries
    a = bay_share(x, 0.0, 1.0)
    b = bay_share(x, 1.0, 2.0)
    assert a[x == 1.0] == 0.5 and b[x == 1.0] == 0.5 and a[x == 0.0] == 0.5
    # neighbouring bays tile the surface: no point counted twice
    assert np.all(a + b <= 1.0) and (a + b).sum() == pytest.approx(len(x) - 1)


def test_efficiency_credits_a_bay_no_more_than_the_time_aimed_into_it():
    """One perceived bay across two true ones (the dusty scene's demo): the job's spray time split
    between them must not credit both bays' whole bounds (it read 1.14 when a bay counted whole
    from half its bound); an unsprayed bay gets nothing."""
    from planner.coverage import BayCoverage, Coverage

    def bay(i, t):
        return BayCoverage(i, (i, i + 1.0), 21.2, 0.05, 0.0, 0.1, 0.1, t, 849.5)

    cov = Coverage(np.zeros(3), (bay(0, 440.8), bay(1, 866.8), bay(2, 0.0)), 0.1, 1487.06)
    assert cov.efficiency == pytest.approx((440.8 + 849.5) / 1487.06) and cov.efficiency <= 1.0
    full = Coverage(np.zeros(3), (bay(0, 922.2), bay(1, 874.5)), 0.1, 1900.0)
    assert full.efficiency == pytest.approx(2 * 849.5 / 1900.0)  # sprayed bays: their whole bounds


def test_bays_of_a_turned_rig_are_cut_along_the_tunnel_axis():
    # large_overbreak's carrier is turned 0.02 rad: an arch plane x_world = 9 crosses base x
    # 9 cm apart at the two walls; along the axis every point of it reads the bay's edge
    from planner.coverage import bay_share
    from sprayplan.pipeline import bays_along_axis

    yaw, t = 0.02, np.array([0.5, 0.15, 0.0])
    T_wb = np.eye(4)
    T_wb[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    T_wb[:3, 3] = t
    T_bw = np.linalg.inv(T_wb)
    axis, bays = bays_along_axis([(9.0, 9.8), (9.8, 10.6)], T_bw)
    wall = np.array([[9.0, 4.5, 1.0, 1.0], [9.0, -4.5, 1.0, 1.0], [9.0, 0.0, 7.0, 1.0]]) @ T_bw.T
    assert np.ptp(wall[:, 0]) > 0.15  # base x: 18 cm between the walls
    assert np.allclose(wall[:, :3] @ axis, bays[0][0], atol=1e-9)
    inside = np.array([[9.05, 4.5, 1.0, 1.0], [9.75, -4.5, 1.0, 1.0]]) @ T_bw.T
    assert (bay_share(inside[:, :3] @ axis, *bays[0]) == 1.0).all()
    assert (bay_share(inside[:, :3] @ axis, *bays[1]) == 0.0).all()


def test_the_rock_areas_hold_the_volume_sprayed_on_overbroken_rock():
    """The model's thickness over the demo's rock areas is the volume the nozzle lays. On
    large_overbreak's rock, up to 0.4 m behind the design line, the design line's own cells
    held 1-6 % less (the bays' lower bounds were that much short)."""
    import sim
    from sprayplan.pipeline import rock_surface

    tunnel = sim.build_tunnel(sim.load_scene("sim/scenes/large_overbreak.yaml"))
    P, N, A = rock_surface(tunnel, np.eye(4))
    design = (np.gradient(tunnel.rock_s)[:, None] * np.gradient(tunnel.rock_x)[None, :]).reshape(-1)
    smooth = sim.build_tunnel(sim.load_scene(None).replace(**{"tunnel.overbreak": 0.0, "tunnel.roughness": 0.0}))
    cells = np.gradient(smooth.rock_s)[:, None] * np.gradient(smooth.rock_x)[None, :]
    assert np.allclose(smooth.rock_areas[1:-1], cells[1:-1], rtol=0.01)  # on the design line: its cells
    assert A.sum() > 1.04 * design.sum()
    q = 0.9 * 10.0 / 3600  # (1 - rebound) Q of 10 m3/h, for 1 s
    rng = np.random.default_rng(5)
    held, held_design = [], []
    for k in rng.choice(np.flatnonzero((P[:, 2] > 1.5) & (P[:, 2] < 3.0)
                                       & (P[:, 0] > 4.0) & (P[:, 0] < 12.0)), 8, replace=False):
        # the nozzle 1.5 m off the rock along the design normal, aimed back at it
        O, Ax = P[k] + 1.5 * N[k], -N[k]
        t = deposit(P, N, O[None], Ax[None], 1.0, 10.0 / 3600, 0.1, 0.15, 1.5)
        held.append((t * A).sum() / q)
        held_design.append((t * design).sum() / q)
    assert np.all(np.abs(np.array(held) - 1) < 0.03), held
    print("volume held over the rock areas / the design cells:", np.round(held, 3), np.round(held_design, 3))
    assert np.median(held_design) < 0.97, held_design  # the design cells miss the rock's extra area


def test_the_thickness_check_reports_the_rock_it_has_no_reading_of():
    """Rock the second scan does not measure (behind an obstacle) is reported per bay, with its
    height: neither the touch-up nor the report knows how thick the lining is there."""
    from planner import SprayParams
    from planner.surface import fit_surface
    from sprayplan.pipeline import thickness_unmeasured
    from tests.planner_data import synth_bay

    params = SprayParams()
    a0, a1 = synth_bay(9.075, 9.925, area_id=0), synth_bay(10.075, 10.925, area_id=1, seed=1)
    whole = np.ones(len(a0.points) + len(a1.points))
    rep = thickness_unmeasured([a0, a1], whole, params)
    assert [r["area"] for r in rep] == [0, 1]
    assert all(r["area_m2"] == 0.0 and r["z_range"] is None for r in rep)
    # no reading over 1.5 m of the second bay's left crown, across the bay between its flanges
    surf = fit_surface(a1.points, a1.normals, a1.arch_planes)
    s0 = surf.s_apex - 3.0
    hole = np.abs(surf.s_of_point - s0) < 0.75
    m = whole.copy()
    m[len(a0.points):][hole] = np.nan
    rep = thickness_unmeasured([a0, a1], m, params)
    assert rep[0]["area_m2"] == 0.0  # the first bay's readings are its own
    # 1.5 m less the 0.3 m within which the readings beside it still count, at each edge, times the
    # 0.85 m between the flange faces
    assert 0.6 < rep[1]["area_m2"] < 1.0, rep[1]
    z = surf.points[hole, 2]
    assert z.min() - 0.1 < rep[1]["z_range"][0] < rep[1]["z_range"][1] < z.max() + 0.1
    # a bay without one reading is unmeasured all over
    rep = thickness_unmeasured([a0], np.full(len(a0.points), np.nan), params)
    assert 0.85 * 21.0 * 0.9 < rep[0]["area_m2"] < 0.85 * 21.7, rep[0]


def test_perceived_bays_are_judged_against_the_true_bay_they_lie_in():
    """The report's perception table: arch plane errors along the tunnel, the true rock found
    within a footprint, and the points that are not the bay's rock."""
    from perception.area import SprayArea
    from sprayplan.pipeline import areas_against_truth
    from tests.planner_data import synth_bay

    rock = synth_bay(10.075, 10.925, noise=0.0)
    c0, c1 = rock.arch_x
    R, A = rock.points, np.full(len(rock.points), 0.04 ** 2)
    axis = np.array([1.0, 0.0, 0.0])
    bays = [(c0 - 1.0, c0), (c0, c1)]
    exact = areas_against_truth([synth_bay(10.075, 10.925, area_id=3)], R, A, axis, bays, 0.3)[0]
    assert exact["area"] == 3 and exact["bay"] == 1
    assert exact["arch_error_m"] == pytest.approx([0.0, 0.0], abs=1e-6)
    assert exact["rock_found"] == 1.0 and exact["points_off"] < 0.01  # 5 mm of noise
    # planes 5 cm late along the tunnel, a tenth more points on the floor, half the bay seen
    a = synth_bay(10.075, 10.925)
    planes = a.arch_planes.copy()
    planes[:, 3] -= 0.05
    floor = np.c_[np.linspace(c0, c1, len(a.points) // 10), np.zeros(len(a.points) // 10),
                  np.full(len(a.points) // 10, -0.5)]
    seen = a.points[:, 0] < 0.5 * (c0 + c1)
    P = np.r_[a.points[seen], floor]
    N = np.r_[a.normals[seen], np.tile([0.0, 0.0, 1.0], (len(floor), 1))]
    odd = SprayArea(0, P, N, (c0 + 0.05, c1 + 0.05), planes, 1.0)
    q = areas_against_truth([odd], R, A, axis, bays, 0.3)[0]
    assert q["arch_error_m"] == pytest.approx([0.05, 0.05], abs=1e-6)
    assert q["points_off"] == pytest.approx(len(floor) / len(P), abs=0.01)
    # the rock found: the half seen and a footprint beyond it
    assert q["rock_found"] == pytest.approx((0.5 * (c1 - c0) + 0.3) / (c1 - c0), abs=0.05)


def test_point_areas_hold_a_grid_cell_a_ring_scan_and_no_gap():
    """The area each surface point stands for (`sprayplan coverage --surface`): a regular grid's cell,
    a ring-like scan's row spacing times its point spacing (the median neighbour spacing squared,
    used until the eighteenth session, took it for the point spacing alone: 20 times too small), and
    nothing of a gap wider than `max_edge`."""
    from planner.coverage import point_areas

    g = np.arange(0.0, 2.0001, 0.1)
    X, Y = np.meshgrid(g, g, indexing="ij")
    P = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    A = point_areas(P, N)
    inner = (P[:, 0] > 0.05) & (P[:, 0] < 1.95) & (P[:, 1] > 0.05) & (P[:, 1] < 1.95)
    assert A[inner] == pytest.approx(0.01, rel=1e-6)
    assert A.sum() == pytest.approx(4.0, rel=0.01)  # the grid's hull, 2 m x 2 m
    # rings: rows 0.2 m apart, points 1 cm along them, on a tilted plane (its own normal)
    xr, yr = np.meshgrid(np.arange(0.0, 3.0001, 0.01), np.arange(0.0, 2.0001, 0.2), indexing="ij")
    R = np.c_[xr.ravel(), yr.ravel(), 0.5 * yr.ravel()]
    nr = np.tile(np.array([0.0, -0.5, 1.0]) / np.hypot(0.5, 1.0), (len(R), 1))
    ar = point_areas(R, nr)
    mid = (R[:, 0] > 0.5) & (R[:, 0] < 2.5) & (R[:, 1] > 0.3) & (R[:, 1] < 1.7)
    assert np.median(ar[mid]) == pytest.approx(0.01 * 0.2 * np.hypot(1.0, 0.5), rel=0.05)
    # a gap 0.7 m wide (no point at x 0.7-1.2 m) across the grid stands for no area
    gap = (P[:, 0] > 0.65) & (P[:, 0] < 1.25)
    assert point_areas(P[~gap], N[~gap]).sum() == pytest.approx(4.0 - 0.7 * 2.0, rel=0.01)  # x 0.6-1.3 m


def test_point_areas_cube_by_cube_hold_a_curved_random_scan_and_a_corner():
    """`point_areas` triangulates the cloud a cube at a time (nineteenth session; each point alone
    from its 20 neighbours before, 4-5 times slower on a real roadway map): on a tunnel-like
    cylinder sampled at random and on a wall meeting the floor (whose points face two ways in the
    corner's cubes) the areas add up to the true surface, whatever the cube size."""
    from planner.coverage import point_areas

    rng = np.random.default_rng(0)
    R, n = 4.5, 8000
    x, th = rng.uniform(0.0, 4.0, n), rng.uniform(0.0, np.pi, n)
    P = np.c_[x, R * np.cos(th), R * np.sin(th)]
    N = -np.c_[np.zeros(n), np.cos(th), np.sin(th)]
    inner = (x > 0.8) & (x < 3.2) & (th > 0.3) & (th < np.pi - 0.3)
    true = 2.4 * R * (np.pi - 0.6)  # (the random points' cells straddle its edge: 0.7 % less here)
    sums = [point_areas(P, N, tile=tile)[inner].sum() for tile in (0.7, 1.0, 2.5)]
    assert sums == pytest.approx([true] * 3, rel=0.01)
    assert sums == pytest.approx([sums[1]] * 3, rel=0.001)
    # normals of either sign (an unoriented cloud) stand for the same area
    flip = np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    assert point_areas(P, N * flip)[inner].sum() == pytest.approx(sums[1], rel=0.001)
    m = 6000
    wall = np.c_[rng.uniform(0.0, 3.0, m), np.zeros(m), rng.uniform(0.0, 2.5, m)]
    floor = np.c_[rng.uniform(0.0, 3.0, m), rng.uniform(0.0, 2.5, m), np.zeros(m)]
    C = np.r_[wall, floor]
    NC = np.r_[np.tile([0.0, 1.0, 0.0], (m, 1)), np.tile([0.0, 0.0, 1.0], (m, 1))]
    keep = (C[:, 0] > 0.5) & (C[:, 0] < 2.5) & (C[:, 1] < 2.0) & (C[:, 2] < 2.0)
    assert point_areas(C, NC)[keep].sum() == pytest.approx(2.0 * 2.0 * 2.0, rel=0.015)
