"""Safety branch figures (issue 9): denoising tables, radar distance errors, detector mAP/speed, frame time.

Run: `python -m bench.safety` (writes out/bench/safety.json). All on simulated scenes with seeds
that no training or tuning used:
1. Seed 001 Tables 1-2: PSNR / SSIM / MSE of median, mean, wavelet, plain NLM and the hybrid at
   noise std 10 and 20, for empty-tunnel frames and frames with obstacles (3 of each, averaged).
2. Distance (seed 001's: radar origin to the cluster's nearest point, horizontal) against truth
   over the obstacles of 12 random scenes x 2 frames; detection share of the obstacles.
3. The shipped infrared detector: mAP@0.5 on training/data/ir_test.npz (rendered if missing)
   and its median latency (wall and CPU time, 1 onnxruntime thread).
4. A whole safety frame (denoise, detect, both radars, fusion, passable): median [ms].
"""

import json
import os
import time
from pathlib import Path

import numpy as np

OUT = Path("out/bench/safety.json")


def _noisy(clean, std, seed):
    rng = np.random.default_rng(seed)
    return np.clip(np.rint(clean + rng.normal(0, std, clean.shape)), 0, 255).astype(np.uint8)


def denoise_tables():
    import sim
    from perception.safety import HybridDenoiser
    from perception.safety.baselines import BASELINES
    from perception.safety.quality import mse, psnr, ssim
    from sim.obstacles import random_obstacles
    from sim.safety_world import SafetyWorld

    methods = {**BASELINES, "hybrid": lambda img, s: HybridDenoiser()(img, s)}
    tables = {}
    for case in ("empty tunnel", "tunnel with obstacles"):
        cleans = []
        for k in range(3):
            seed = 9000 + k + (100 if case != "empty tunnel" else 0)
            rng = np.random.default_rng(seed)
            obs = [] if case == "empty tunnel" else [
                {"kind": o.kind, "position": list(o.position), "yaw": o.yaw} for o in random_obstacles(rng, 3)]
            cleans.append(SafetyWorld(sim.load_scene({"seed": seed, "obstacles": obs})).frame(0).infrared.clean)
        rows = {}
        for std in (10, 20):
            for name, f in methods.items():
                vals = []
                for i, c in enumerate(cleans):
                    y = f(_noisy(c, std, 31 * i + std), float(std))
                    vals.append((psnr(y, c), ssim(y, c), mse(y, c)))
                m = np.mean(vals, axis=0)
                rows.setdefault(name, {})[f"std {std}"] = {"psnr": round(float(m[0]), 3), "ssim": round(float(m[1]), 4),
                                                             "mse": round(float(m[2]), 3)}
        tables[case] = rows
    return tables


def distances():
    import sim
    from perception.cloud import PointCloud
    from perception.safety import process_radars
    from sim.obstacles import random_obstacles
    from sim.safety_world import SafetyWorld

    rng = np.random.default_rng(4242)
    errs, found, total, per_kind = [], 0, 0, {}
    for s in range(12):
        obs = random_obstacles(rng, 3)
        w = SafetyWorld(sim.load_scene({"seed": 7000 + s, "obstacles": [
            {"kind": o.kind, "position": list(o.position), "yaw": o.yaw} for o in obs]}))
        truth = w.truth()["obstacles"]
        for fi in range(2):
            f = w.frame(fi, infrared=False)
            clouds = {k: PointCloud(v.points, {"doppler": v.doppler, "snr": v.snr, "label": v.label}, k)
                      for k, v in f.radars.items()}
            r = process_radars(clouds, w.mounts)
            lab = r.kept.fields["label"]
            seen = set()
            for idx, d in zip(r.clusters, r.distances, strict=True):
                ids, cnt = np.unique(lab[idx][lab[idx] >= 0], return_counts=True)
                if len(ids) and int(ids[np.argmax(cnt)]) not in seen:
                    j = int(ids[np.argmax(cnt)])
                    seen.add(j)
                    e = abs(d - truth[j]["distance"])
                    errs.append(e)
                    per_kind.setdefault(truth[j]["kind"], []).append(e)
            found += len(seen)
            total += len(truth)
            for t in truth:
                per_kind.setdefault(t["kind"] + " (total)", []).append(0)
    e = np.array(errs)
    return {"obstacles": total, "detected": found, "mean_m": round(float(e.mean()), 4),
            "max_m": round(float(e.max()), 4), "p95_m": round(float(np.percentile(e, 95)), 4),
            "per_kind_mean_m": {k: round(float(np.mean(v)), 4) for k, v in per_kind.items() if "total" not in k},
            "per_kind_detected": {k: len(per_kind.get(k, [])) for k in ("person", "machine", "board", "bottle")},
            "per_kind_total": {k: len(per_kind.get(k + " (total)", [])) for k in ("person", "machine", "board",
                                                                                 "bottle")}}


def detector():
    from perception.safety.detector import default_ir_model_path
    from training.infrared.data import load_ir_meta, load_ir_set, render_ir_set
    from training.infrared.train import evaluate

    model = default_ir_model_path()
    if not model.is_file():
        return {"model": None, "note": "no shipped model: python -m training.infrared.train"}
    test = Path("training/data/ir_test.npz")
    if not test.is_file():
        render_ir_set(test, 30, 5, seed=77)
    ims, bx, cl = load_ir_set(test)
    meta = load_ir_meta(test)  # None for a set rendered before kinds and contrasts were kept
    return {"model": model.name, **evaluate(model, ims, bx, cl, threads=1, contrast=meta and meta[1])}


def frame_timing(frames: int = 20):
    import sim
    from perception.cloud import PointCloud
    from perception.safety import InfraredDetector, SafetyPipeline
    from perception.safety.detector import default_ir_model_path
    from sim.obstacles import random_obstacles
    from sim.safety_world import SafetyWorld

    rng = np.random.default_rng(99)
    w = SafetyWorld(sim.load_scene({"seed": 8080, "obstacles": [
        {"kind": o.kind, "position": list(o.position), "yaw": o.yaw} for o in random_obstacles(rng, 3)]}))
    det = InfraredDetector() if default_ir_model_path().is_file() else None
    pipe = SafetyPipeline(w.mounts, w.infrared.K, detector=det)
    data = []
    for i in range(frames):
        f = w.frame(i)
        data.append((f.infrared.image, {k: PointCloud(v.points, {"doppler": v.doppler, "snr": v.snr}, k)
                                        for k, v in f.radars.items()}))
    for img, cl in data[:3]:
        pipe.process(img, cl)
    stages = []
    for img, cl in data:
        t0, c0 = time.perf_counter(), time.process_time()
        r = pipe.process(img, cl)
        stages.append({**r.timings, "wall": (time.perf_counter() - t0) * 1e3, "cpu": (time.process_time() - c0) * 1e3})
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    # on a shared machine wall time grows with the load; the process CPU time (all its threads)
    # is what the frame costs, an upper bound of its wall time on 2 free cores
    return {"frames": frames, "detector": det is not None, "load_average_1min": round(load, 2),
            "median_ms": {k: round(float(np.median([s[k] for s in stages])), 2) for k in stages[0]}}


def main():
    out = {}
    t = time.time()
    out["denoising"] = denoise_tables()
    for case, rows in out["denoising"].items():
        print(f"\n{case}: PSNR [dB] / SSIM / MSE")
        print(f"{'method':10s} {'std 10':>28s} {'std 20':>28s}")
        for name, r in rows.items():
            cells = [f"{r[s]['psnr']:7.2f} {r[s]['ssim']:.4f} {r[s]['mse']:8.2f}" for s in ("std 10", "std 20")]
            print(f"{name:10s} {cells[0]:>28s} {cells[1]:>28s}")
    out["distance"] = distances()
    d = out["distance"]
    print(f"\ndistance: {d['detected']}/{d['obstacles']} obstacles with a cluster, error mean {d['mean_m']:.3f} m, "
          f"p95 {d['p95_m']:.3f} m, max {d['max_m']:.3f} m; per kind {d['per_kind_mean_m']}")
    out["detector"] = detector()
    print(f"\ndetector: {out['detector']}")
    out["frame"] = frame_timing()
    print(f"\nsafety frame (median ms): {out['frame']['median_ms']}")
    out["bench_time_s"] = round(time.time() - t, 1)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1), encoding="utf-8")
    print(f"-> {OUT}")


if __name__ == "__main__":
    main()
