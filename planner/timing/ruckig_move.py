"""Time-optimal, jerk-limited state-to-state moves with Ruckig (Community Version).

Only state-to-state calls: no intermediate waypoints (those go to a cloud service in the
Community Version). Chains of moves are built by the caller.
"""

from __future__ import annotations

import numpy as np

from kinematics.errors import SprayplanError
from kinematics.limits import JointLimits
from planner.timing.segment import Segment

__all__ = ["RuckigMove", "can_stop", "leaves_limits", "ruckig_move", "ruckig_trajectory"]


class RuckigMove(Segment):
    """A Ruckig trajectory between two joint states (spray off)."""

    def __init__(self, trajectory, nq: int, area_id: int, kind: str) -> None:
        self._traj = trajectory
        self.nq = nq
        self.duration = float(trajectory.duration)
        self.spray_on = False
        self.area_id = area_id
        self.kind = kind

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations at local times ``t`` [s]."""
        out = np.empty((3, len(t), self.nq))
        for k, tk in enumerate(np.asarray(t, float)):
            p, v, a = self._traj.at_time(float(tk))
            out[0, k], out[1, k], out[2, k] = p, v, a
        return out[0], out[1], out[2]

    def position_extrema(self) -> tuple[np.ndarray, np.ndarray]:
        """Least and greatest position of each joint over the move.

        Ruckig's own extrema are combined with the positions every 10 ms: on a move that
        starts at speed, Ruckig 0.19 reported a telescope minimum of 7.029 m where the
        trajectory itself reached 7.001 m, 11 mm past the limit it was checked against.
        """
        ext = self._traj.position_extrema
        lo, hi = np.array([e.min for e in ext]), np.array([e.max for e in ext])
        q, _, _ = self.evaluate(np.linspace(0.0, self.duration, max(int(self.duration / 0.01), 1) + 1))
        return np.minimum(lo, q.min(axis=0)), np.maximum(hi, q.max(axis=0))


def ruckig_trajectory(limits: JointLimits, start: tuple, target: tuple | None, what: str,
                      margin: float = 0.999):
    """One Ruckig state-to-state calculation; ``target=None`` brakes to rest (velocity interface).

    ``start`` and ``target`` are ``(q, qd, qdd)``; the limits are scaled by ``margin``. Raises
    ``SprayplanError`` naming ``what`` when Ruckig fails.
    """
    from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

    nq = len(limits.names)
    otg = Ruckig(nq)
    inp = InputParameter(nq)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (list(map(float, v)) for v in start)
    if target is None:
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = [0.0] * nq
        inp.target_acceleration = [0.0] * nq
    else:
        inp.target_position, inp.target_velocity, inp.target_acceleration = (list(map(float, v)) for v in target)
    inp.max_velocity = list(limits.velocity * margin)
    inp.max_acceleration = list(limits.acceleration * margin)
    inp.max_jerk = list(limits.jerk * margin)
    traj = Trajectory(nq)
    try:
        result = otg.calculate(inp, traj)
    except RuntimeError as e:
        raise SprayplanError(f"Ruckig rejected {what}: {e}") from e
    if result not in (Result.Working, Result.Finished):
        raise SprayplanError(f"Ruckig could not time {what}: {result}")
    return traj


def ruckig_move(limits: JointLimits, start: tuple, target: tuple, area_id: int = -1,
                kind: str = "move", margin: float = 0.999) -> RuckigMove:
    """Time-optimal move from ``start`` to ``target``, each ``(q, qd, qdd)``.

    Uses ``margin`` times the velocity, acceleration and jerk limits so that sampled
    finite differences stay inside them. Raises ``SprayplanError`` when Ruckig fails or the
    move would leave the position limits.
    """
    nq = len(limits.names)
    traj = ruckig_trajectory(limits, start, target, f"a {kind} move", margin)
    move = RuckigMove(traj, nq, area_id, kind)
    lo, hi = move.position_extrema()
    if leaves_limits(limits, lo, hi):
        raise SprayplanError(f"the {kind} move would leave the joint position limits "
                             f"(extrema {lo.round(3).tolist()} .. {hi.round(3).tolist()})")
    return move


def can_stop(limits: JointLimits, state: tuple, margin: float = 0.999) -> bool:
    """Whether the boom in ``state`` ``(q, qd, qdd)`` can brake to rest within the position limits.

    The time-optimal brake (Ruckig's velocity interface to zero velocity), whose travel every
    move from that state has to cover first: a pass that ends moving fast toward a limit leaves
    no move after it, not even a stop (large_overbreak seed 8's touch-up: the telescope at 7.143
    m, moving at -0.478 m/s, braked to 6.981 m against its 7.012 m limit).
    """
    try:
        traj = ruckig_trajectory(limits, state, None, "a brake", margin)
    except SprayplanError:
        return False
    # sampled every 5 ms: under the velocity interface Ruckig's own position extrema are not
    # the trajectory's (a telescope minimum of 0.0 m on every brake)
    brake = RuckigMove(traj, len(limits.names), -1, "brake")
    q, _, _ = brake.evaluate(np.linspace(0.0, brake.duration, max(int(brake.duration / 0.005), 1) + 1))
    return not leaves_limits(limits, q.min(axis=0), q.max(axis=0))


def leaves_limits(limits: JointLimits, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether per-joint extrema ``lo`` .. ``hi`` leave the position limits."""
    return bool(np.any(lo < limits.lower - 1e-9) or np.any(hi > limits.upper + 1e-9))
