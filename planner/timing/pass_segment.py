"""A spray pass in joint space: IK at fine spacing, a spline in path length, constant speed."""

from __future__ import annotations

import copy

import numpy as np
from scipy.interpolate import CubicSpline

from kinematics.limits import JointLimits
from planner.timing.segment import Segment

__all__ = ["PassSegment", "pass_segment"]


class PassSegment(Segment):
    """Joint motion along a pass at constant footprint speed ``speed`` [m/s] (spray on).

    ``q(sigma)`` is a natural cubic spline through the IK solutions at the path lengths
    ``sigma`` [m] of the aimed-at surface points; the time is t = sigma / speed, so qd = q' v, qdd = q'' v^2 and
    the jerk is q''' v^3. Natural end conditions give zero acceleration at both ends.
    """

    def __init__(self, sigma: np.ndarray, Q: np.ndarray, speed: float, area_id: int,
                 kind: str, layer: int, requested_speed: float) -> None:
        self.spline = CubicSpline(sigma, Q, axis=0, bc_type="natural")
        self.length = float(sigma[-1])
        self.speed = float(speed)
        self.requested_speed = float(requested_speed)
        self.duration = self.length / self.speed
        self.spray_on = True
        self.area_id = area_id
        self.kind = kind
        self.layer = layer
        self.waypoints = Q

    start: float = 0.0  # path length [m] where the segment begins on its spline

    def trimmed(self, head: float, tail: float) -> PassSegment:
        """The same pass, ``head`` [m] shorter at its start and ``tail`` [m] at its end.

        Trims are clipped so that at least a quarter of the pass remains.
        """
        total = self.length
        keep = 0.25 * total
        head = float(np.clip(head, 0.0, total - keep))
        tail = float(np.clip(tail, 0.0, total - keep - head))
        out = copy.copy(self)
        out.start = self.start + head
        out.length = total - head - tail
        out.duration = out.length / out.speed
        return out

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations at local times ``t`` [s]."""
        sig = self.start + np.clip(np.asarray(t, float) * self.speed, 0.0, self.length)
        v = self.speed
        return self.spline(sig), self.spline(sig, 1) * v, self.spline(sig, 2) * v * v


def pass_segment(path_points: np.ndarray, Q: np.ndarray, speed: float, limits: JointLimits,
                 area_id: int, kind: str, layer: int, margin: float = 0.97) -> PassSegment:
    """Build a pass at ``speed``, slowed only as far as joint limits force it.

    Args:
        path_points: (M, 3) the surface points aimed at [m]: the speed is the footprint's
            speed over the surface, which sets the thickness (on a curved surface it differs
            from the nozzle's own speed); Q: (M, nq) joint solutions there.
        speed: requested footprint speed [m/s]; limits: the robot's joint limits.

    """
    sigma = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path_points, axis=0), axis=1))]
    keep = np.r_[True, np.diff(sigma) > 1e-9]
    sigma, Q = sigma[keep], Q[keep]
    seg = PassSegment(sigma, Q, speed, area_id, kind, layer, speed)
    s_dense = np.linspace(0.0, seg.length, max(int(seg.length / 0.005), 2) + 1)
    d1 = np.abs(seg.spline(s_dense, 1)).max(axis=0)
    d2 = np.abs(seg.spline(s_dense, 2)).max(axis=0)
    # q''' is piecewise constant: evaluate at the interval midpoints.
    mid = 0.5 * (sigma[1:] + sigma[:-1]) if len(sigma) > 1 else sigma
    d3 = np.abs(seg.spline(mid, 3)).max(axis=0)
    caps = [speed]
    with np.errstate(divide="ignore"):
        caps.append(float(np.min(margin * limits.velocity / d1)))
        caps.append(float(np.min(np.sqrt(margin * limits.acceleration / d2))))
        caps.append(float(np.min(np.cbrt(margin * limits.jerk / d3))))
    v = min(caps)
    if v < speed:
        seg = PassSegment(sigma, Q, v, area_id, kind, layer, speed)
    return seg
