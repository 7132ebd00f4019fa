"""Perception of one capture (one VLP-16 scan, one 640x480 image) after loading, per stage.

Run ``taskset -c 0,1 python -m bench.perceive`` (2 cores; ``--truth-boxes``: the simulator's
boxes instead of the detector's). Each variant has a wall-clock row (median and slowest run,
the load average when it ran, per-stage medians) and a CPU row (the process's CPU time, both
cores, per stage: less sensitive to the other jobs on the machine than wall time). Four variants side by side
in one run, on the same capture of the default (frontal) scene and of the inclined scene
(seed 11): the seed's "without LSD" (the detector's boxes are the arches' edges), the seed's
line refinement (one pair of lines per box, the two longest), ours in the image (tiles along
the arch, the outermost long lines) and ours refined in the whole scan
(perception/fusion/scan3d.py). Also the ablation of Tables 2 and 3: overlap TN / (TN + FN) and
precision over every capture, bays found, the merged arch_x errors and the merged planes' errors
over the whole arch (the true arch's design line against each perceived plane). Last, the
dusty scene (seeds 3-6) without and with the line refinement's stretched retry in veiled
images, side by side.

Boxes: the shipped detector when perception/models/ holds it (its time is the ``detect``
stage), else the simulator's truth boxes (TRUTH BOXES; ``detect`` is then ~0).
"""

from __future__ import annotations

import os
import time

import numpy as np

from tests.fusion_scores import pooled_scores

RUNS = 30


def _calib(cs):
    from perception.camera import Calibration, CameraModel

    c = cs.calib
    return Calibration(CameraModel(c["K"], c["dist"], c["width"], c["height"]), c["T_lidar_camera"])


def _plane_errors(areas, arches_x: np.ndarray, world) -> np.ndarray:
    """Distances [m] of the true arches' profile points (design line, every 0.2 m) to the perceived planes.

    ``arch_x`` is a plane's position at one point; a plane that is tilted is off by more at the
    feet and the crown, which is what the issue's "within 2 cm" is about.
    """
    T_base_world = np.linalg.inv(world.T_world_base)
    out = []
    for a in areas:
        for plane in a.arch_planes:
            # the true arch nearest a point of the plane, in the world (a rig off the origin)
            x = (world.T_world_base @ np.r_[-plane[3] * plane[:3], 1.0])[0]
            xw = float(arches_x[np.argmin(np.abs(arches_x - x))])
            pts, _, _ = world.tunnel.design_line(0.2, x=xw)
            pb = pts @ T_base_world[:3, :3].T + T_base_world[:3, 3]
            out.append(np.abs(pb @ plane[:3] + plane[3]))
    return np.concatenate(out) if out else np.zeros(0)


def main() -> None:
    """Print the timing table and the ablation."""
    import sim
    from kinematics import load_robot
    from perception.detection import ArchDetector, default_model_path
    from perception.fusion import FusionConfig, merge_captures, perceive_capture
    from perception.lines import LineConfig

    robot = load_robot()
    import sys

    use_model = default_model_path().is_file() and "--truth-boxes" not in sys.argv[1:]
    detector = ArchDetector(threads=2) if use_model else None
    load = os.getloadavg()[0]
    print(f"cores {os.cpu_count()}, load average {load:.1f} (timings scale with it); "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; boxes: "
          + ("shipped detector" if detector else "TRUTH BOXES (--truth-boxes, or no model in perception/models/)"))
    variants = {"boxes only": FusionConfig(refine_lines=False, refine_scan=False),
                "seed lines (2 longest)": FusionConfig(lines=LineConfig(tile_px=1e6, pick="longest"),
                                                       refine_scan=False),
                "tiles, outer (image)": FusionConfig(refine_scan=False),
                "ours (+ scan)": FusionConfig()}
    for name in ("frontal", "inclined"):
        scene = sim.load_scene(f"sim/scenes/{name}.yaml").replace(seed=11)
        world = sim.SimWorld(scene, robot=robot)
        cs = sim.simulate(scene, world=world)
        calib = _calib(cs)
        def kw_of(i, cs=cs):
            return {"detector": detector} if detector else {"boxes": cs.images[i].boxes}

        k = next((i for i in range(len(cs.scans))  # the first capture with a bay: every stage runs
                  if perceive_capture(cs.scans[i].points, cs.images[i].image, calib, **kw_of(i)).bays), 0)
        im, pts = cs.images[k], cs.scans[k].points
        T = robot.T_base_frame(cs.joints[k], "lidar")
        kw = kw_of(k)
        print(f"\n{name} scene, capture {k}: {len(pts)} points, median of {RUNS} runs [ms]")
        rows = {}
        for vname, cfg in variants.items():
            for _ in range(3):
                perceive_capture(pts, im.image, calib, T_frame_lidar=T, frame="base_link", config=cfg, **kw)
            tot, cpu, stages, cpus = [], [], [], []
            for _ in range(RUNS):
                t0, c0 = time.perf_counter(), time.process_time()
                r = perceive_capture(pts, im.image, calib, T_frame_lidar=T, frame="base_link", config=cfg, **kw)
                tot.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)  # both cores' CPU time: less sensitive to the load
                stages.append(r.times)
                cpus.append(r.cpu_times)
            keys = dict.fromkeys(n for t in stages for n in t)
            rows[vname] = (np.median(tot) * 1e3, np.median(cpu) * 1e3, os.getloadavg()[0],
                           {n: np.median([t.get(n, 0.0) for t in stages]) * 1e3 for n in keys},
                           {n: np.median([t.get(n, 0.0) for t in cpus]) * 1e3 for n in keys},
                           np.max(tot) * 1e3)
        names = list(dict.fromkeys(n for *_, st, _, _ in rows.values() for n in st))
        print(f"{'variant':24s} {'':4s} {'total':>7s} {'max':>7s} {'load':>5s} " + " ".join(f"{s:>9s}" for s in names))
        for vname, (tot, cpu, ld, st, sc, mx) in rows.items():
            print(f"{vname:24s} wall {tot:7.1f} {mx:7.1f} {ld:5.1f} " + " ".join(f"{st.get(s, 0):9.2f}" for s in names))
            print(f"{'':24s} cpu  {cpu:7.1f} {'':7s} {'':5s} " + " ".join(f"{sc.get(s, 0):9.2f}" for s in names))
        tot, _, _, _, _, mx = rows["ours (+ scan)"]
        print(f"ours: median {tot:.1f} ms (target 50), slowest of {RUNS} {mx:.1f} ms: a 10 Hz LiDAR "
              + ("never waits" if mx < 100 else "WAITS (over its 100 ms period)"))
        print(f"ablation over {len(cs.scans)} captures: overlap / precision; arch_x error of merged areas [cm]")
        for vname, cfg in variants.items():
            res = [perceive_capture(s.points, i.image, calib, T_frame_lidar=robot.T_base_frame(q, "lidar"),
                                    frame="base_link", config=cfg,
                                    **({"detector": detector} if detector else {"boxes": i.boxes}))
                   for s, i, q in zip(cs.scans, cs.images, cs.joints, strict=True)]
            _ablation_row(vname, cs, world, res, merge_captures(res)[0])
            if vname == "ours (+ scan)":  # and each capture's bays again between the merged planes
                again, areas = _second_pass(cs, res, robot, calib)
                _ablation_row("ours, merged planes", cs, world, again, areas)
    print("\ninclined scene, more unseen seeds (shipped detector): first selection -> between the merged planes")
    for seed in (12, 13, 14, 15, 16):
        scene = sim.load_scene("sim/scenes/inclined.yaml").replace(seed=seed)
        world = sim.SimWorld(scene, robot=robot)
        cs = sim.simulate(scene, world=world)
        calib = _calib(cs)
        res = [perceive_capture(s.points, i.image, calib, T_frame_lidar=robot.T_base_frame(q, "lidar"),
                                frame="base_link", **({"detector": detector} if detector else {"boxes": i.boxes}))
               for s, i, q in zip(cs.scans, cs.images, cs.joints, strict=True)]
        o, p = pooled_scores(cs, res)
        t0 = time.perf_counter()
        again, areas = _second_pass(cs, res, robot, calib)
        ms = (time.perf_counter() - t0) / len(res) * 1e3
        o2, p2 = pooled_scores(cs, again)
        over = _plane_errors(areas, np.array([a["x"] for a in cs.truth["arches"]]), world) * 100
        print(f"  seed {seed}: overlap {o:.3f} -> {o2:.3f}  precision {p:.3f} -> {p2:.3f}  bays {len(areas)}  "
              f"merged planes over the arch: median {np.median(over):.1f} max {np.max(over):.1f} cm; "
              f"second selection {ms:.0f} ms per capture")

    print("\ndusty scene (dust 0.7, colour camera), seeds 3-6: the line refinement without -> with the "
          "stretched retry in veiled images")
    for seed in (3, 4, 5, 6):
        scene = sim.load_scene("sim/scenes/dusty.yaml").replace(seed=seed)
        world = sim.SimWorld(scene, robot=robot)
        cs = sim.simulate(scene, world=world)
        calib = _calib(cs)
        row = []
        for retry in (False, True):
            cfg = FusionConfig(lines=LineConfig(stretch_retry=retry))
            t0 = time.perf_counter()
            res = [perceive_capture(s.points, i.image, calib, T_frame_lidar=robot.T_base_frame(q, "lidar"),
                                    frame="base_link", config=cfg,
                                    **({"detector": detector} if detector else {"boxes": i.boxes}))
                   for s, i, q in zip(cs.scans, cs.images, cs.joints, strict=True)]
            ms = (time.perf_counter() - t0) / len(res) * 1e3
            again, areas = _second_pass(cs, res, robot, calib)
            over = _plane_errors(areas, np.array([a["x"] for a in cs.truth["arches"]]), world) * 100
            row.append(f"{len(areas)}/{len(cs.truth['bays'])} bays, over the arch max "
                       + (f"{np.max(over):5.1f} cm" if len(over) else "    - cm") + f", {ms:4.0f} ms per capture")
        print(f"  seed {seed}: {row[0]}  ->  {row[1]}")


def _second_pass(cs, res, robot, calib):
    """Each capture's bays selected again between the planes merged over every capture, and the areas."""
    from perception.fusion import merge_captures, select_between_merged

    scans = [(s.points, robot.T_base_frame(q, "lidar")) for s, q in zip(cs.scans, cs.joints, strict=True)]
    return select_between_merged(res, scans, merge_captures(res)[0], calib)


def _ablation_row(vname, cs, world, res, areas) -> None:
    o, p = pooled_scores(cs, res)
    ax = np.array([a["x"] for a in cs.truth["arches"]])
    err = [abs(x - ax[np.argmin(np.abs(ax - x))]) * 100 for a in areas for x in a.arch_x]
    over = _plane_errors(areas, ax, world) * 100
    print(f"  {vname:24s} overlap {o:.3f}  precision {p:.3f}  bays {len(areas)}  arch_x err "
          + (f"median {np.median(err):.1f} max {np.max(err):.1f}" if err else "-")
          + (f"; over the arch: median {np.median(over):.1f} max {np.max(over):.1f}"
             if len(over) else ""))


if __name__ == "__main__":
    main()
