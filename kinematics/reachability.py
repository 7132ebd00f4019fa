"""Which surface points a nozzle can spray at a standoff, within an angle of the normal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput, Unreachable
from kinematics.ik import NozzleIK

__all__ = ["Reachability", "reachability"]


@dataclass(frozen=True)
class Reachability:
    """Per-point result of :func:`reachability`.

    Attributes:
        reachable: shape (N,), bool.
        angle: angle between the spray axis and the reversed normal [rad], NaN where unreachable.
        q: joint vectors, shape (N, nq), NaN rows where unreachable.

    """

    reachable: np.ndarray
    angle: np.ndarray
    q: np.ndarray

    @property
    def fraction(self) -> float:
        """Share of reachable points (0..1)."""
        return float(np.mean(self.reachable)) if len(self.reachable) else 0.0


def _cone(normal: np.ndarray, max_angle: float, rings: int, azimuths: int) -> list[tuple[float, np.ndarray]]:
    """Unit directions around ``normal``: the normal itself, then rings out to max_angle."""
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    out = [(0.0, normal)]
    for k in range(1, rings + 1):
        t = max_angle * k / rings
        for j in range(azimuths):
            phi = 2 * np.pi * j / azimuths
            u = np.cos(t) * normal + np.sin(t) * (np.cos(phi) * e1 + np.sin(phi) * e2)
            out.append((t, u))
    return out


def reachability(ik: NozzleIK, points: np.ndarray, normals: np.ndarray, standoff: float,
                 max_angle: float, q0: np.ndarray | None = None, rings: int = 2,
                 azimuths: int = 6, restarts: int = 4) -> Reachability:
    """Test each surface point for a spray pose.

    A point ``p`` with unit normal ``n`` (pointing out of the surface, toward the nozzle)
    is reachable when some direction ``u`` within ``max_angle`` [rad] of ``n`` has an IK
    solution with the nozzle at ``p + standoff * u`` spraying along ``-u``. Points are
    tried in order, each warm-started from the last solution, so pass them sorted along
    the surface. Directions tried: ``n``, then ``rings`` rings of ``azimuths`` directions.

    Args:
        ik: the nozzle IK of the robot, targets in its base frame.
        points, normals: shape (N, 3), base frame [m].
        standoff: nozzle-to-surface distance [m], > 0.
        max_angle: [rad], in [0, pi/2).

    """
    P = np.asarray(points, dtype=float)
    N = np.asarray(normals, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or N.shape != P.shape:
        raise BadInput("points/normals", f"expected two (N, 3) arrays, got {P.shape}, {N.shape}")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(N))):
        raise BadInput("points/normals", "must be finite")
    if not standoff > 0:
        raise BadInput("standoff", f"must be > 0 m, got {standoff}")
    if not 0 <= max_angle < np.pi / 2:
        raise BadInput("max_angle", f"must be in [0, pi/2) rad, got {max_angle}")
    lengths = np.linalg.norm(N, axis=1, keepdims=True)
    if np.any(lengths < 1e-12):
        raise BadInput("normals", "zero-length normal")
    N = N / lengths
    nq = ik.robot.nq
    reach = np.zeros(len(P), bool)
    angle = np.full(len(P), np.nan)
    Q = np.full((len(P), nq), np.nan)
    q_prev = q0
    for i in range(len(P)):
        for t, u in _cone(N[i], max_angle, rings if max_angle > 0 else 0, azimuths):
            try:
                res = ik.solve(P[i] + standoff * u, -u, q_prev, restarts=restarts)
            except Unreachable:
                continue
            reach[i], angle[i], Q[i] = True, t, res.q
            q_prev = res.q
            break
    return Reachability(reach, angle, Q)
