"""Benchmark of the simulator: one VLP-16 frame and one 640x480 image of the default scene.

Reports median wall times and, as a baseline measured in the same run, a plain Open3D
``RaycastingScene.cast_rays`` of the same rays against the same mesh (what any ray-cast
sensor must pay). Goals (issue 3): LiDAR frame < 20 ms, image < 150 ms on 2 cores.
Run: .venv/bin/python -P bench/sim.py [repeats]
"""

import os
import statistics
import sys
import time

import numpy as np
import open3d as o3d

from sim import SimWorld, load_scene


def median_ms(fn, repeats):
    fn()  # warm-up (caches, first-touch)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    t = time.perf_counter()
    world = SimWorld(load_scene(None))
    q = world.scan_joints()[2]
    setup = time.perf_counter() - t
    tun = world.tunnel
    plain = o3d.t.geometry.RaycastingScene()
    plain.add_triangles(o3d.core.Tensor(tun.vertices.astype(np.float32)),
                        o3d.core.Tensor(tun.triangles.astype(np.uint32)))

    T_l = world.T_world(q, "lidar")
    d = world.lidar.directions @ T_l[:3, :3].T
    lidar_rays = o3d.core.Tensor(np.c_[np.broadcast_to(T_l[:3, 3], d.shape), d].astype(np.float32))
    T_c = world.T_world(q, "camera_optical")
    d = world.camera.pixel_rays().astype(float) @ T_c[:3, :3].T
    cam_rays = o3d.core.Tensor(np.c_[np.broadcast_to(T_c[:3, 3], d.shape), d].astype(np.float32))

    lid = median_ms(lambda: world.scan(q), repeats)
    lid_base = median_ms(lambda: plain.cast_rays(lidar_rays), repeats)
    img = median_ms(lambda: world.image(q), repeats)
    img_base = median_ms(lambda: plain.cast_rays(cam_rays), repeats)

    print(f"sim benchmark: default scene, {len(tun.triangles)} triangles, {os.cpu_count()} CPUs, "
          f"median of {repeats} (setup {setup:.2f} s: mesh, ray caster, robot, default poses)")
    print(f"{'what':<34}{'median ms':>10}{'baseline ms':>13}{'ratio':>7}{'goal ms':>9}")
    for name, ms, base, goal in (
            (f"VLP-16 frame ({world.lidar.n_rays} rays)", lid, lid_base, 20.0),
            (f"640x480 image ({world.camera.width * world.camera.height} rays)", img, img_base, 150.0)):
        flag = "ok" if ms < goal else "MISSED"
        print(f"{name:<34}{ms:>10.1f}{base:>13.1f}{ms / base:>7.2f}{goal:>9.0f}  {flag}")
    print("baseline: plain Open3D cast_rays of the same rays on the same mesh, same run")


if __name__ == "__main__":
    main()
