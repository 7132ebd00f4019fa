"""Relocalization on a held-out drive of the simulated long tunnel, methods side by side; real mine map.

``python -m bench.reloc [--scans 40] [--real 20] [--out out/bench_reloc.json]``. Sim: the map of
``sim.long_tunnel`` (scans every metre along the centre line, 0.1 m voxels), a held-out drive
of ``--scans`` poses (pose seed 900, noise seeds 900000 + k: never training seeds), each scan
relocalised by Scan Context retrieval alone, retrieval + ICP (the fallback), the shipped
regressor alone, regressor + ICP, and ``relocalize`` as the command runs it (regressor + ICP,
then retrieval + ICP when that is not localised). Errors in the map's xy plane and in yaw; "wrong
confident" counts localised poses more than 0.5 m off. Times are medians per scan in this
process (2 onnxruntime threads): wall ms and CPU ms (all threads; on a shared machine the wall
time carries the other processes' load, the CPU time does not). Real: scans cut (``cut_scan``,
3 cm range noise) from the Jinchuan mine map 2025-04-21 at ``--real`` seeded free-space poses
with random yaw, relocalised by retrieval + ICP against the same map (no model was trained on it).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from perception.reloc import PoseRegressor, RelocMap, cut_scan, find_model, refine_pose
from perception.reloc.refine import RefineConfig
from perception.reloc.relocalize import SHORTLIST, relocalize
from sim.long_tunnel import LongTunnel, drive_poses

REAL_MAP = Path(__file__).resolve().parents[2] / "shared/data/real/mine_pcr_jinchuan/2025-04-21-11-04-46.pcd"


def errors(est: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """XY position error [m] and absolute yaw error [deg]."""
    dyaw = (est[3] - truth[3] + math.pi) % (2 * math.pi) - math.pi
    return float(np.hypot(est[0] - truth[0], est[1] - truth[1])), abs(math.degrees(dyaw))


def summary(rows: list[dict]) -> dict:
    """Medians, share within 0.5 m, localised share, wrong confident count, median time."""
    e = np.array([r["err_m"] for r in rows])
    y = np.array([r["err_deg"] for r in rows])
    decides = "localised" in rows[0]  # retrieval and regressor alone give a pose, not a decision
    loc = np.array([r.get("localised", True) for r in rows])
    return {"scans": len(rows), "median_m": float(np.median(e)), "median_deg": float(np.median(y)),
            "within_0.5m": float((e <= 0.5).mean()), "localised": float(loc.mean()) if decides else None,
            "median_m_localised": float(np.median(e[loc])) if decides and loc.any() else None,
            "median_deg_localised": float(np.median(y[loc])) if decides and loc.any() else None,
            "wrong_confident": int((loc & (e > 0.5)).sum()) if decides else None,
            "median_ms": float(np.median([r["ms"] for r in rows])),
            "median_cpu_ms": float(np.median([r["cpu_ms"] for r in rows]))}


CPU_MS: list = []  # process CPU time of the last timed call (all threads) [ms]


def timed(fn):
    """(result, wall ms); the CPU ms go to CPU_MS[-1] (the machine is shared: wall times carry its load)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    CPU_MS.append(1000 * (time.process_time() - c0))
    return out, 1000 * (time.perf_counter() - t0)


def run_sim(n: int, log=print) -> dict:
    tunnel = LongTunnel()
    P, I = tunnel.build_map()
    rmap = RelocMap(P, I)
    rmap.target, rmap.coarse_target, rmap.index, rmap.distance_field  # noqa: B018 (built once, not timed)
    model = find_model(rmap)
    reg = PoseRegressor(model) if model else None
    poses = drive_poses(tunnel.config, n, seed=900)
    res = {"retrieval": [], "retrieval+icp": [], "regressor": [], "regressor+icp": [], "relocalize": []}
    for k, truth in enumerate(poses):
        sc = tunnel.scan_at(truth, seed=900_000 + k)
        q, ms = timed(lambda sc=sc: rmap.index.query(sc.points, k=1, shortlist=SHORTLIST)[0][0])
        res["retrieval"].append(dict(zip(("err_m", "err_deg"), errors(q, truth), strict=True), ms=ms,
                                     cpu_ms=CPU_MS[-1]))
        r, ms = timed(lambda sc=sc: relocalize(sc.points, rmap))
        res["retrieval+icp"].append(dict(zip(("err_m", "err_deg"), errors([r.x, r.y, r.z, r.yaw], truth),
                                             strict=True), ms=ms, cpu_ms=CPU_MS[-1], localised=r.localised))
        if reg is not None:
            prior, ms_reg = timed(lambda sc=sc: reg.predict(sc.points, sc.intensity))
            cpu_reg = CPU_MS[-1]
            res["regressor"].append(dict(zip(("err_m", "err_deg"), errors(prior, truth), strict=True), ms=ms_reg,
                                         cpu_ms=cpu_reg))
            r, ms = timed(lambda sc=sc, prior=prior: refine_pose(sc.points, rmap, [prior], "regressor+icp",
                                                                 RefineConfig()))
            res["regressor+icp"].append(dict(zip(("err_m", "err_deg"), errors([r.x, r.y, r.z, r.yaw], truth),
                                                 strict=True), ms=ms + ms_reg, cpu_ms=CPU_MS[-1] + cpu_reg,
                                            localised=r.localised))
            r, ms = timed(lambda sc=sc: relocalize(sc.points, rmap, reg, intensity=sc.intensity))
            res["relocalize"].append(dict(zip(("err_m", "err_deg"), errors([r.x, r.y, r.z, r.yaw], truth),
                                              strict=True), ms=ms, cpu_ms=CPU_MS[-1], localised=r.localised))
        log(f"sim scan {k + 1}/{n}")
    return {"map_points": len(P), "model": None if model is None else model.name,
            "methods": {m: summary(v) for m, v in res.items() if v}}


def run_real(n: int, log=print) -> dict:
    rmap = RelocMap.load(REAL_MAP)
    rmap.target, rmap.coarse_target, rmap.index, rmap.distance_field  # noqa: B018
    rng = np.random.default_rng(4242)
    cand = rmap.candidates
    rows = []
    for k in range(n):
        c = cand[rng.integers(len(cand))]
        truth = np.r_[c[:2] + rng.uniform(-0.4, 0.4, 2), c[2] + rng.uniform(-0.1, 0.1), rng.uniform(-np.pi, np.pi)]
        pts, inten = cut_scan(rmap.points, truth, rng, tree=rmap.tree, intensity=rmap.intensity)
        r, ms = timed(lambda pts=pts: relocalize(pts, rmap))
        rows.append(dict(zip(("err_m", "err_deg"), errors([r.x, r.y, r.z, r.yaw], truth), strict=True), ms=ms,
                         cpu_ms=CPU_MS[-1], localised=r.localised))
        log(f"real scan {k + 1}/{n}")
    return {"map": REAL_MAP.name, "map_points": len(rmap.points), "candidates": len(cand),
            "methods": {"retrieval+icp": summary(rows)}}


def table(title: str, methods: dict) -> str:
    head = f"{'method':15s} {'median m':>9s} {'median deg':>10s} {'<=0.5 m':>8s} {'localised':>9s} " \
           f"{'loc. med m':>10s} {'wrong conf':>10s} {'ms/scan':>8s} {'cpu ms':>7s}"
    lines = [title, head]
    for m, s in methods.items():
        lm = "-" if s["median_m_localised"] is None else f"{s['median_m_localised']:.3f}"
        loc = "-" if s["localised"] is None else f"{s['localised']:.0%}"
        wc = "-" if s["wrong_confident"] is None else str(s["wrong_confident"])
        lines.append(f"{m:15s} {s['median_m']:9.3f} {s['median_deg']:10.2f} {s['within_0.5m']:8.0%} "
                     f"{loc:>9s} {lm:>10s} {wc:>10s} {s['median_ms']:8.1f} "
                     f"{s['median_cpu_ms']:7.1f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.reloc", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=40)
    ap.add_argument("--real", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("out/bench_reloc.json"))
    a = ap.parse_args(argv)
    quiet = lambda s: None  # noqa: E731
    out = {"sim": run_sim(a.scans, quiet)}
    print(table(f"simulated long tunnel, held-out drive ({a.scans} scans)", out["sim"]["methods"]))
    if a.real > 0:
        out["real"] = run_real(a.real, quiet)
        print(table(f"\nreal mine map {out['real']['map']} ({a.real} cut scans)", out["real"]["methods"]))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
