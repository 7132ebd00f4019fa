"""Kinematics benchmark: FK per call, one IK solve cold and warm, path IK per waypoint.

Plain script (`make bench` or `.venv/bin/python -m bench.kinematics` from the repository root; as a
module, bench/ stays off the
import path, where this file would shadow the package); prints medians on this
machine. Baselines in the same run: FK through plain Pinocchio calls, and path IK solved cold
(every waypoint from the middle of the joint ranges) against warm-started.
"""

from __future__ import annotations

import statistics
import time
import warnings

import numpy as np

from kinematics import NozzleIK, load_robot


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def crown_raster(n: int = 1000, step: float = 0.02, standoff: float = 1.5):
    """1000 nozzle targets 2 cm apart: passes over the arch crown at x = 10.5, 11.0, ... m."""
    r = 4.5 - standoff
    per_pass = int(np.pi * 0.8 * r / step)
    P, A = [], []
    k = 0
    while len(P) < n:
        phi = 0.1 * np.pi + np.arange(per_pass) * step / r
        if k % 2:
            phi = phi[::-1]
        x = 10.5 + 0.02 * k
        P += list(np.c_[np.full(per_pass, x), -r * np.cos(phi), 3.5 + r * np.sin(phi)])
        A += list(np.c_[np.zeros(per_pass), -np.cos(phi), np.sin(phi)])
        k += 1
    return np.array(P[:n]), np.array(A[:n])


def main() -> None:
    import pinocchio as pin

    warnings.simplefilter("ignore")
    robot = load_robot()
    ik = NozzleIK(robot)
    rng = np.random.default_rng(0)
    qs = rng.uniform(robot.limits.lower, robot.limits.upper, (200, robot.nq))
    fid = robot.frame_id("nozzle")

    def ours():
        for q in qs:
            robot.T_base_frame(q, "nozzle")

    def plain():
        for q in qs:
            pin.framesForwardKinematics(robot.model, robot.data, q)
            _ = robot.data.oMf[fid].homogeneous

    fk_ours = median_time(ours, 30) / len(qs)
    fk_plain = median_time(plain, 30) / len(qs)

    targets = [robot.T_base_frame(q) for q in qs[:50]]
    cold, warm = [], []
    for T, q in zip(targets, qs[:50], strict=True):
        t0 = time.perf_counter()
        ik.solve(T[:3, 3], T[:3, 2])
        cold.append(time.perf_counter() - t0)
        q_near = robot.clamp(q + rng.normal(0, 0.01, robot.nq))
        t0 = time.perf_counter()
        ik.solve(T[:3, 3], T[:3, 2], q0=q_near)
        warm.append(time.perf_counter() - t0)

    P, A = crown_raster()
    q0 = ik.solve(P[0], A[0], pick="margin").q
    path_warm = median_time(lambda: ik.solve_path(P, A, q0=q0), 5) / len(P)

    def path_cold():
        for p, a in zip(P[:100], A[:100], strict=True):
            ik.solve(p, a)

    path_cold_t = median_time(path_cold, 3) / 100

    print("kinematics benchmark (AMV 4200H boom), medians on this machine")
    print(f"{'measure':<44}{'sprayplan':>12}{'baseline':>12}{'ratio':>8}")
    print(f"{'FK nozzle per call [us] vs plain pinocchio':<44}{fk_ours * 1e6:>12.1f}"
          f"{fk_plain * 1e6:>12.1f}{fk_ours / fk_plain:>8.2f}")
    print(f"{'IK one solve [us]: warm vs cold':<44}{statistics.median(warm) * 1e6:>12.1f}"
          f"{statistics.median(cold) * 1e6:>12.1f}{statistics.median(warm) / statistics.median(cold):>8.2f}")
    print(f"{'path IK per waypoint [us], 2 cm: warm vs cold':<44}{path_warm * 1e6:>12.1f}"
          f"{path_cold_t * 1e6:>12.1f}{path_warm / path_cold_t:>8.2f}")
    goal = "met" if path_warm < 50e-6 else "NOT met"
    print(f"goal: path IK under 50 us per waypoint warm-started: {goal} ({path_warm * 1e6:.1f} us, "
          f"{len(P)} waypoints)")


if __name__ == "__main__":
    main()
