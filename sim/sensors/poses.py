"""Default scan poses: the boom sweeps the arches like an operator, right wall -> crown -> left.

For each station along the tunnel (one per 3 m of arches, at least one) the nozzle is put
``view_standoff`` off the design line at five points of the profile (15, 30, 50, 70 and 85 %
of its arc length from the right foot), spraying along the inward normal, so that camera and
LiDAR look square at the wall. A point the boom cannot reach at that standoff is retried
nearer (2.5, 2.0 m) and dropped if still out of reach. Poses are solved by placo IK, each
warm-started from the previous one, so the sweep is continuous.
"""

from __future__ import annotations

import numpy as np

from kinematics.errors import Unreachable

__all__ = ["default_scan_joints", "T_world_base"]

FRACTIONS = (0.15, 0.30, 0.50, 0.70, 0.85)
VIEW_STANDOFF = 3.0  # [m] camera 3 m off the wall sees 4.2 m along x with a 70 deg lens
STATION_SPAN = 3.0  # [m] along x covered by one station


def T_world_base(base_pose) -> np.ndarray:
    """4x4 pose of ``base_link`` in ``world`` from [x, y, z, yaw] [m, rad]."""
    x, y, z, yaw = (float(v) for v in base_pose)
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def stations(scene) -> list[float]:
    """World x of the sweep stations [m]: spread over the arches (or mid-reach without any)."""
    xs = scene.arch_x
    if not xs:
        return [float(T_world_base(scene.rig.base_pose)[0, 3] + 11.0)]
    lo, hi = min(xs), max(xs)
    n = max(1, int(np.ceil((hi - lo) / STATION_SPAN - 1e-9)))
    return [float(lo + (hi - lo) * (k + 0.5) / n) for k in range(n)]


def default_scan_joints(scene, robot, ik=None) -> list[np.ndarray]:
    """The default sweep of a scene's rig (see the module docstring): joint vectors (5,)."""
    from kinematics.ik import NozzleIK

    ik = ik or NozzleIK(robot)
    from sim.profile import Profile

    tc = scene.tunnel
    prof = Profile(tc.profile, tc.width, tc.wall_height)
    T_base_world = np.linalg.inv(T_world_base(scene.rig.base_pose))
    out: list[np.ndarray] = []
    q0 = None
    for x in stations(scene):
        for frac in FRACTIONS:
            yz, nrm = prof.evaluate(np.array([frac * prof.length]))
            wall = np.r_[x, yz[0]]
            n = np.r_[0.0, nrm[0]]
            for standoff in (VIEW_STANDOFF, 2.5, 2.0):
                p_world = wall + n * standoff
                p = T_base_world[:3, :3] @ p_world + T_base_world[:3, 3]
                a = T_base_world[:3, :3] @ -n
                try:
                    res = ik.solve(p, a, q0)
                except Unreachable:
                    continue
                out.append(res.q)
                q0 = res.q
                break
    if not out:
        raise Unreachable({"stations_x": stations(scene)}, (np.inf, np.inf),
                          "no default scan pose reaches the arches; give rig.scan_joints")
    return out
