"""Coverage benchmark: the deposition model over a job's surface, against touching every point.

Run: `make bench` or `.venv/bin/python -m bench.coverage`. Synthetic: the three-bay job of
bench/planner.py (the default scene's tunnel, bays at x = 10-13 m), planned with the defaults,
and its coverage on the same bays sampled 10 cm apart (the demo judges on the simulated rock's
0.1 m grid; a denser surface costs as many more points per footprint). Ours: `simulate_coverage`, which touches
only the surface points within 4 footprint sigmas of where each spray sample's axis meets the
surface (a k-d tree). Baseline, timed in the same run: the same model evaluated at every surface
point for every sample (`deposit` with an unbounded reach), on every STRIDE-th spray sample, its
time scaled by STRIDE; the thickness of both on that subset shows what the 4-sigma reach leaves
out. Issue 8's goal: the default demo's coverage in under 10 s on 2 cores.

Also the area each point of a user's surface stands for (`point_areas`, `sprayplan coverage
--surface`), a cube of the cloud at a time, against each point alone from its 20 neighbours (how
it was done until the nineteenth session), on these bays and on the real Jinchuan mine roadway
map (176758 points, normals from Open3D, unoriented), timed in the same run.
"""

from __future__ import annotations

import statistics
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from kinematics import load_robot
from planner import SprayParams, plan_areas
from planner.coverage import _point_areas_alone, deposit, nozzle_poses, point_areas, simulate_coverage
from sim.profile import arch_profile
from tests.planner_data import synth_bay

STRIDE = 20  # the baseline's spray samples: every STRIDE-th
REAL_MAP = Path(__file__).resolve().parents[2] / "shared/data/real/mine_pcr_jinchuan/2025-04-21-11-04-46.pcd"


def _areas_timed(P: np.ndarray, N: np.ndarray, runs: int) -> tuple[np.ndarray, float, np.ndarray, float]:
    """(ours, its median s, each point alone, its median s) over ``runs`` runs each."""
    ours_t, alone_t = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        ours = point_areas(P, N)
        ours_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        unit = N / np.linalg.norm(N, axis=1, keepdims=True)
        alone = _point_areas_alone(P, unit, cKDTree(P), np.arange(len(P)), 20, 0.5)
        alone_t.append(time.perf_counter() - t0)
    return ours, statistics.median(ours_t), alone, statistics.median(alone_t)


def main() -> None:
    warnings.simplefilter("ignore")
    robot = load_robot()
    params = SprayParams()
    bays = [synth_bay(10.075 + k, 10.925 + k, k, seed=k) for k in range(3)]
    traj = plan_areas(bays, robot, params).trajectory
    grid = [synth_bay(10.075 + k, 10.925 + k, k, step=0.1, seed=k) for k in range(3)]
    P = np.concatenate([b.points for b in grid])
    N = np.concatenate([b.normals for b in grid])
    A = np.full(len(P), 0.1 ** 2)
    ranges = [(b.arch_x[0], b.arch_x[1]) for b in bays]
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        cov = simulate_coverage(traj, robot, P, N, A, ranges, params.target_thickness)
        times.append(time.perf_counter() - t0)
    O, Ax, _ = nozzle_poses(traj, robot)
    sub = slice(0, None, STRIDE)
    sp = traj.spray
    args = (traj.dt, sp["flow_rate_m3_s"], sp["rebound"], sp["sigma_ref"], sp["standoff"])
    ours_t, dense_t = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        ours_sub = deposit(P, N, O[sub], Ax[sub], *args)
        ours_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        dense = deposit(P, N, O[sub], Ax[sub], *args, reach_sigmas=1e6, chunk=40)
        dense_t.append(time.perf_counter() - t0)
    ours, ours_sub_s, dense_s = statistics.median(times), statistics.median(ours_t), statistics.median(dense_t)
    print("coverage benchmark (synthetic three-bay job, AMV 4200H), medians on this machine")
    print(f"surface {len(P)} points, {len(O)} spray samples over {traj.spray_time:.0f} s of spray")
    print(f"ours (4-sigma reach, k-d tree): median {ours:.2f} s over 3 runs (goal: under 10 s on 2 cores); "
          f"within +-10 %: " + " / ".join(f"{b.within_10pct:.3f}" for b in cov.bays))
    print(f"on every {STRIDE}th spray sample, medians of 3: every point {dense_s:.2f} s, ours {ours_sub_s:.2f} s "
          f"(ratio {dense_s / ours_sub_s:.1f}); scaled to the whole job, every point would take about "
          f"{dense_s * STRIDE:.0f} s against ours {ours:.2f} s with the nozzle's forward kinematics")
    # the area each point stands for, on a user's surface (`sprayplan coverage --surface`), on
    # these bays (4 cm grid rows of 10 cm points: the true cell is known), against each point
    # alone and the median neighbour spacing squared (until the eighteenth session)
    pa, pa_s, pa_alone, alone_s = _areas_timed(P, N, 3)
    t0 = time.perf_counter()
    d, _ = cKDTree(P).query(P, k=2)
    spacing_sq = float(np.median(d[:, 1])) ** 2
    sp_s = time.perf_counter() - t0
    err = np.abs(dense - ours_sub)  # [m]
    print(f"what the reach leaves out, on those samples: at most {err.max() * 1e6:.2f} um of "
          f"{dense.max() * 1e3:.2f} mm ({err.max() / dense.max():.1e} of the largest thickness)")
    _, _, s_prof = arch_profile(9.0, 3.5, 0.01)
    true = 3.0 * float(s_prof[-1] - s_prof[0])  # three 1 m bays of the design profile (their rock: +2-8 cm)
    print(f"point areas of the surface, medians of 3: a cube at a time {pa_s:.2f} s, sum {pa.sum():.2f} m^2; "
          f"each point alone {alone_s:.2f} s (ratio {alone_s / pa_s:.1f}), sum {pa_alone.sum():.2f} m^2; "
          f"the median spacing squared: {sp_s:.3f} s, sum {spacing_sq * len(P):.2f} m^2; the design surface "
          f"{true:.2f} m^2 (bays sharing an arch share its row of points)")
    if REAL_MAP.is_file():
        import open3d as o3d

        from perception.io import load_cloud

        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(load_cloud(REAL_MAP).points)))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.5, max_nn=30))
        RP, RN = np.asarray(pc.points), np.asarray(pc.normals)
        ra, ra_s, ra_alone, ralone_s = _areas_timed(RP, RN, 1)
        print(f"point areas of the real mine roadway map ({len(RP)} points, unoriented normals), one run each: "
              f"a cube at a time {ra_s:.2f} s, sum {ra.sum():.0f} m^2; each point alone {ralone_s:.2f} s "
              f"(ratio {ralone_s / ra_s:.1f}), sum {ra_alone.sum():.0f} m^2")
    else:
        print(f"real mine roadway map not found ({REAL_MAP.name}): skipped")

if __name__ == "__main__":
    main()
