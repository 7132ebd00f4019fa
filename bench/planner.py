"""Planner benchmark: time to plan one bay, and spray efficiency against two baselines.

Run: `make bench` or `.venv/bin/python -m bench.planner`. Synthetic bays of the default
scene's tunnel (arch 9 m x 8 m, bay 0.85 m between 0.15 m flanges at x = 10-11 m ahead of the
rig, 2-8 cm overbreak). Baselines, timed in the same run:
- rest-to-rest: our passes, but the boom stops at every waypoint of a taught program (one
  every 10 cm along each pass), Ruckig rest-to-rest between them;
- noether-style: a raster along the tunnel axis (lines along the profile, foot over the crown
  to the other foot, stepped across the bay, snake order), timed like ours (its turnarounds do
  not spray: they are not above an arch);
- ours with spray-off turnarounds (the ablation of spraying through them).
Efficiency = physical lower bound of spray time / trajectory time (ARCHITECTURE.md).
"""

from __future__ import annotations

import statistics
import time
import warnings

import numpy as np

from kinematics import load_robot
from planner import SprayParams, plan_areas
from planner.raster import SprayPass, _smooth
from planner.seams import plan_seam_passes
from planner.timing import PassSegment, ruckig_move
from tests.planner_data import synth_bay


def noether_raster(area_id, surf, arch_x, params: SprayParams) -> list[SprayPass]:
    """Lines along the profile at fixed x, stepped across the bay, snake order, no overrun."""
    step = params.sample_step
    ns = max(int(np.ceil(surf.profile_length / step)), 1) + 1
    s = np.linspace(surf.s_range[0], surf.s_range[1], ns)
    out, forward = [], True
    for layer in range(params.layers):
        offset = params.spacing / 2 if layer % 2 == 0 else 0.0
        for x in np.arange(arch_x[0] - params.overrun + offset, arch_x[1] + params.overrun + 1e-9, params.spacing):
            P, N = surf.sample(np.full(ns, x), s, max(params.sigma_ref, 2 * step), 2 * params.sigma_ref)
            P, N = _smooth(P, N, step, params.smoothing)
            sp = SprayPass(area_id, "line", layer, P, N, params.pass_speed, float("nan"))
            out.append(sp if forward else sp.reversed())
            forward = not forward
    return out


def rest_to_rest_time(result, limits, every: float = 0.10, area_id: int | None = None) -> float:
    """Total time when the boom stops at a waypoint every ``every`` metres of each pass."""
    zero = np.zeros(len(limits.names))
    total, prev = 0.0, None
    for seg in result.segments:
        if not isinstance(seg, PassSegment) or (area_id is not None and seg.area_id != area_id):
            continue
        sig = seg.start + np.linspace(0.0, seg.length, max(int(seg.length / every), 1) + 1)
        for q in seg.spline(sig):
            if prev is not None:
                total += ruckig_move(limits, (prev, zero, zero), (q, zero, zero)).duration
            prev = q
    return total


def main() -> None:
    warnings.simplefilter("ignore")
    robot = load_robot()
    params = SprayParams()
    bays = [synth_bay(10.075 + k, 10.925 + k, k, seed=k) for k in range(3)]
    # planning time for one bay, median of 3
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        plan_areas([bays[0]], robot, params)
        times.append(time.perf_counter() - t0)
    ours = plan_areas(bays, robot, params)
    off = plan_areas(bays, robot, params.replace(spray_turnarounds=False))
    noe = plan_areas(bays, robot, params, raster=noether_raster)
    print("planner benchmark (AMV 4200H, synthetic default-scene bays), medians on this machine")
    print(f"plan one bay: median {statistics.median(times):.2f} s over 3 runs (target 2 s, goal 0.5 s)")
    print("a three-bay job (bays 0 and 2 end it: their seams take the slower embed passes, seam_embed_factor)")
    print(f"{'bay':>4}{'lower s':>10}{'ours s':>10}{'eff':>7}{'turn off s':>12}{'eff':>7}{'rest-rest s':>13}"
          f"{'eff':>7}{'noether s':>11}{'eff':>7}{'ours/rr':>9}")
    for b, f, n in zip(ours.bays, off.bays, noe.bays, strict=True):
        # the rest-to-rest baseline stops at every waypoint of our full-length lines
        rr = rest_to_rest_time(off, robot.limits, area_id=b.area_id)
        print(f"{b.area_id:>4}{b.lower_bound_s:>10.1f}{b.time_s:>10.1f}{b.efficiency:>7.3f}{f.time_s:>12.1f}"
              f"{f.efficiency:>7.3f}{rr:>13.1f}{b.lower_bound_s / rr:>7.3f}{n.time_s:>11.1f}{n.efficiency:>7.3f}"
              f"{b.time_s / rr:>9.3f}")
    print(f"whole job: ours {ours.total_time_s:.1f} s (efficiency {ours.efficiency:.3f}), spray-off turnarounds "
          f"{off.total_time_s:.1f} s ({off.efficiency:.3f}), noether-style {noe.total_time_s:.1f} s "
          f"({noe.efficiency:.3f})")
    print("note: the noether-style raster sprays the walls top-down on one side (trapping rebound) "
          "and has no arch-embedding passes")
    # the touch-up's passes along the job's two end arches, chosen on the model and checked
    # against their planned trajectory, against planning the job itself
    job_t, seam_t = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        job = plan_areas(bays, robot, params)
        job_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        seams, seam_traj = plan_seam_passes(bays, robot, params, [job.trajectory])
        seam_t.append(time.perf_counter() - t0)
    js, ss = statistics.median(job_t), statistics.median(seam_t)
    kept = [sp for sp in seams if sp.dropped is None]
    print(f"seam passes for the job: median {ss:.2f} s over 3 runs against {js:.2f} s for the job's plan "
          f"(ratio {ss / js:.2f}); {len(kept)} of {len(seams)} kept, "
          f"{0.0 if seam_traj is None else seam_traj.duration:.1f} s of touch-up; strip within +-10 % "
          + ", ".join(f"{sp.within_before:.2f} -> {sp.within_after:.2f} chosen, {sp.within_planned:.2f} planned"
                      for sp in kept))


if __name__ == "__main__":
    main()
