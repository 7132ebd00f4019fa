"""Point-cloud chain for one VLP-16 frame: filters, then registration into the growing model.

Ours (perception.filters + perception.registration) side by side with the same steps as
plain Open3D calls, on the real VLP-16 scans of ../shared/data/real/nebula_vlp16 (decoded
by perception.io). Prints the median time per frame of each and the ratio.
Goals: under 30 ms per frame on 2 cores, at most 1.2x the plain Open3D calls.

    .venv/bin/python -P bench/cloud.py [--repeat 15]     (-P: bench/kinematics.py must not shadow the package)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
BAG = REPO.parent / "shared/data/real/nebula_vlp16/1673400471837873222"

RANGE = (0.5, 60.0)  # [m]
VOXEL = 0.10  # [m] source voxel (= ICP input)
MODEL_VOXEL = 0.10  # [m]
RADIUS = (0.3, 2)  # [m], k
STAT = (12, 2.0)  # n, alpha
ICP_ITER = 10
MAX_CORR = 0.5  # [m]


def ours_setup():
    from perception.filters import FilterChain
    from perception.registration import IcpConfig, RegistrationConfig
    from perception.registration.chain import GrowingModel, _prepare

    chain = FilterChain.from_config([
        {"type": "range", "min_range": RANGE[0], "max_range": RANGE[1]},
        {"type": "voxel", "size": VOXEL},
        {"type": "radius", "radius": RADIUS[0], "k": RADIUS[1]},
        {"type": "statistical", "n": STAT[0], "alpha": STAT[1]},
    ])
    cfg = RegistrationConfig(source_voxel=VOXEL, model_voxel=MODEL_VOXEL,
                             icp=IcpConfig(max_iterations=ICP_ITER, max_correspondence=MAX_CORR))
    return chain, cfg, GrowingModel, _prepare


def run_ours(scans, setup):
    from perception.registration import estimate_normals, point_to_plane_icp

    chain, cfg, GrowingModel, _ = setup
    first, _ = chain.apply(scans[0])
    model = GrowingModel(cfg.model_voxel, cfg.normal_k)
    model.add(first.points, estimate_normals(first.points, cfg.normal_k))
    T = np.eye(4)
    times = []
    for s in scans[1:]:
        t0 = time.perf_counter()
        cloud, _ = chain.apply(s)
        t1 = time.perf_counter()
        nrm = estimate_normals(cloud.points, cfg.normal_k)
        t2 = time.perf_counter()
        T = point_to_plane_icp(cloud.points, model.target, T, cfg.icp).T
        t3 = time.perf_counter()
        model.add(cloud.points @ T[:3, :3].T + T[:3, 3], nrm @ T[:3, :3].T)
        _ = model.target  # the next frame's KD-tree is part of this frame's cost
        t4 = time.perf_counter()
        times.append((t4 - t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3))
    return times, T


def run_open3d(scans):
    import open3d as o3d

    reg = o3d.pipelines.registration

    def filt(p):
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
        d = np.linalg.norm(p, axis=1)
        pc = pc.select_by_index(np.flatnonzero((d >= RANGE[0]) & (d <= RANGE[1])))
        pc = pc.voxel_down_sample(VOXEL)
        pc, _ = pc.remove_radius_outlier(RADIUS[1] + 2, RADIUS[0])
        pc, _ = pc.remove_statistical_outlier(STAT[0] + 1, STAT[1])
        return pc

    model = filt(scans[0])
    model.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(12))
    T = np.eye(4)
    times = []
    crit = reg.ICPConvergenceCriteria(max_iteration=ICP_ITER)
    for s in scans[1:]:
        t0 = time.perf_counter()
        pc = filt(s)
        t1 = time.perf_counter()
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(12))
        t2 = time.perf_counter()
        T = reg.registration_icp(pc, model, MAX_CORR, T, reg.TransformationEstimationPointToPlane(),
                                 crit).transformation
        t3 = time.perf_counter()
        model += pc.transform(T)
        model = model.voxel_down_sample(MODEL_VOXEL)
        t4 = time.perf_counter()
        times.append((t4 - t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3))
    return times, T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    from perception.io import read_bag_clouds

    scans = [b.cloud for b in read_bag_clouds(BAG)]
    pts = [np.array(s.points) for s in scans]
    setup = ours_setup()
    ours, o3d_t = [], []
    for _ in range(args.repeat):
        t, T_ours = run_ours(scans, setup)
        ours += t
        t, T_o3d = run_open3d(pts)
        o3d_t += t
    mo, m3 = np.median(ours, axis=0) * 1e3, np.median(o3d_t, axis=0) * 1e3
    n = len(scans[1])
    print(f"VLP-16 frame: {n} points; {len(ours)} frames timed per side; median ms per frame")
    print(f"{'':22s}{'total':>8s}{'filters':>9s}{'normals':>9s}{'ICP':>8s}{'merge':>8s}")
    for name, m in (("sprayplan perception", mo), ("plain Open3D", m3)):
        print(f"{name:22s}" + "".join(f"{v:{w}.2f}" for v, w in zip(m, (8, 9, 9, 8, 8), strict=True)))
    print(f"ratio ours / Open3D: {mo[0] / m3[0]:.2f}  (goals: < 30 ms, <= 1.2x)")
    d = np.linalg.inv(T_o3d) @ T_ours
    print(f"final pose difference ours vs Open3D: {np.linalg.norm(d[:3, 3]) * 1000:.2f} mm")


if __name__ == "__main__":
    main()
