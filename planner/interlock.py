"""The spray interlock: a person near the spray cone or the boom stops the spray and the boom.

At the first sample where a person stands within ``radius`` of the spray cone (apex at the
nozzle, axis its z, half angle ``cone_half_angle``, length ``cone_length``) or of the boom (the
segments between its frame origins, ``boom_mount`` to ``nozzle``), the spray goes off and the
trajectory is cut: from the state there (q, qd, qdd) Ruckig brings every joint to zero velocity
and acceleration within the velocity, acceleration and jerk limits (a state-to-state call with
Ruckig's velocity interface, no intermediate positions), and the boom stays there. It moves on
only on command: ``resume`` times a jerk-limited state-to-state move from the standstill back
onto the original trajectory's state at the cut and continues it from there.

People are points in ``base_link`` [m] (e.g. the ``position`` of ``person`` entries of
obstacles.json), each a vertical body of ``person_height`` from the floor, present from its
``appear`` time [s] on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import BadInput, SprayplanError
from planner.trajectory import JointTrajectory

__all__ = ["InterlockConfig", "InterlockResult", "apply_interlock", "person_clearance", "resume"]

BOOM_FRAMES = ("boom_mount", "slew_link", "lift_link", "telescope_link", "wrist_link", "tilt_link", "nozzle")


@dataclass(frozen=True)
class InterlockConfig:
    """Interlock settings.

    Attributes:
        radius: a person nearer than this to the cone or the boom stops the spray [m].
        cone_half_angle: half opening of the spray cone [rad]; cone_length: its reach [m].
        person_height: height of a person's body above the floor [m].
        margin: share of the joint limits the stop may use (Ruckig is given margin * limits).

    """

    radius: float = 2.0
    cone_half_angle: float = math.radians(15.0)
    cone_length: float = 3.0
    person_height: float = 1.8
    margin: float = 0.999
    boom_frames: tuple[str, ...] = field(default=BOOM_FRAMES)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Positive sizes and 0 < half angle < 90 deg; ``BadInput`` otherwise."""
        if not (self.radius > 0 and 0 < self.cone_half_angle < math.pi / 2 and self.cone_length > 0
                and self.person_height > 0 and 0 < self.margin <= 1):
            raise BadInput("interlock", f"need radius, cone_length, person_height > 0, half angle in (0, 90) deg, "
                           f"margin in (0, 1]; got {self}")


@dataclass(frozen=True)
class InterlockResult:
    """What the interlock did.

    Attributes:
        trajectory: the trajectory as run: the original up to the cut, then the stop and the
            standstill (spray off); the original itself when nobody came near.
        stopped: whether it cut; cut_index, cut_time [s]: the sample where it cut.
        stop_duration: the Ruckig stop's length [s].
        person: index of the person that triggered it; clearance: their distance [m] then;
            reason: ``cone`` or ``boom``.

    """

    trajectory: JointTrajectory
    stopped: bool
    cut_index: int = -1
    cut_time: float = float("nan")
    stop_duration: float = 0.0
    person: int = -1
    clearance: float = float("inf")
    reason: str = ""

    def to_dict(self) -> dict:
        """The report's record."""
        return {"stopped": self.stopped, "cut_time": None if not self.stopped else round(self.cut_time, 3),
                "stop_duration": round(self.stop_duration, 3), "person": self.person,
                "clearance": None if not self.stopped else round(self.clearance, 3), "reason": self.reason}


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (P,) of points p (P, 3) to segment a-b."""
    ab = b - a
    t = np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * ab - p, axis=1)


def _body(person: np.ndarray, height: float) -> np.ndarray:
    z = np.linspace(0.0, height, 7)
    return np.c_[np.full(7, person[0]), np.full(7, person[1]), person[2] + z]


def person_clearance(robot, q: np.ndarray, person: np.ndarray, cfg: InterlockConfig | None = None
                     ) -> tuple[float, float]:
    """(distance to the spray cone, distance to the boom) [m] of one person in ``base_link``."""
    cfg = cfg or InterlockConfig()
    body = _body(np.asarray(person, float), cfg.person_height)
    T = robot.T_base_frames(np.asarray(q, float), list(cfg.boom_frames))
    origins = T[:, :3, 3]
    boom = min(float(_segment_distance(body, origins[i], origins[i + 1]).min()) for i in range(len(origins) - 1))
    apex, axis = T[-1, :3, 3], T[-1, :3, 2]
    v = body - apex
    d = np.clip(v @ axis, 0.0, cfg.cone_length)
    radial = np.linalg.norm(v - d[:, None] * axis, axis=1)
    # distance to the cone surface, approximated along the radial direction (0 inside)
    cone = np.maximum(0.0, radial - d * math.tan(cfg.cone_half_angle)) * math.cos(cfg.cone_half_angle)
    beyond = v @ axis > cfg.cone_length
    cone = np.where(beyond, np.hypot(v @ axis - cfg.cone_length,
                                     np.maximum(0.0, radial - cfg.cone_length * math.tan(cfg.cone_half_angle))), cone)
    return float(cone.min()), boom


def _stop(limits, state, margin: float):
    from planner.timing.ruckig_move import ruckig_trajectory

    return ruckig_trajectory(limits, state, None, "the interlock stop", margin)


def _sample(traj, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples at dt, 2 dt, ... up to the end (the last clamped to the end state)."""
    n = max(1, int(math.ceil((traj.duration - 1e-12) / dt)))
    out = [traj.at_time(min(traj.duration, (k + 1) * dt)) for k in range(n)]
    return tuple(np.array([o[i] for o in out]) for i in range(3))


def apply_interlock(traj: JointTrajectory, robot, people, cfg: InterlockConfig | None = None,
                    appear=None, hold: float = 1.0) -> InterlockResult:
    """Run the interlock over ``traj`` (whose joints are ``robot``'s).

    Args:
        people: (P, 3) positions in ``base_link`` [m].
        appear: (P,) time each person appears [s] (default 0: present from the start).
        hold: standstill kept after the stop, sampled [s].

    """
    cfg = cfg or InterlockConfig()
    P = np.asarray(people, float).reshape(-1, 3)
    t_in = np.zeros(len(P)) if appear is None else np.asarray(appear, float).reshape(-1)
    if len(t_in) != len(P):
        raise BadInput("interlock", f"{len(P)} people but {len(t_in)} appear times")
    if tuple(traj.joint_names) != tuple(robot.limits.names):
        raise BadInput("interlock", f"trajectory joints {traj.joint_names} are not the robot's {robot.limits.names}")
    if not len(P):
        return InterlockResult(traj, False)
    for k, t in enumerate(traj.time_from_start):
        present = np.flatnonzero(t_in <= t + 1e-9)
        for i in present:
            cone, boom = person_clearance(robot, traj.positions[k], P[i], cfg)
            if min(cone, boom) < cfg.radius:
                return _cut(traj, robot.limits, k, int(i), min(cone, boom), "cone" if cone <= boom else "boom",
                            cfg, hold)
    return InterlockResult(traj, False)


def _shift_leaned(leaned, t0: float, t1: float, shift: float) -> tuple:
    """The planned-lean intervals clipped to [t0, t1] of the original, moved by ``shift`` [s]."""
    out = []
    for a, b, deg in leaned:
        a, b = max(a, t0), min(b, t1)
        if b > a:
            out.append((a + shift, b + shift, deg))
    return tuple(out)


def _cut(traj, limits, k, person, clearance, reason, cfg, hold) -> InterlockResult:
    state = (traj.positions[k], traj.velocities[k], traj.accelerations[k])
    stop = _stop(limits, state, cfg.margin)
    p, v, a = _sample(stop, traj.dt)
    n_hold = int(round(hold / traj.dt))
    p = np.vstack([p, np.repeat(p[-1:], n_hold, 0)])
    v = np.vstack([v, np.zeros((n_hold, v.shape[1]))])
    a = np.vstack([a, np.zeros((n_hold, a.shape[1]))])
    K = k + 1 + len(p)
    out = JointTrajectory(traj.joint_names, traj.dt, np.arange(K) * traj.dt,
                          np.vstack([traj.positions[:k + 1], p]), np.vstack([traj.velocities[:k + 1], v]),
                          np.vstack([traj.accelerations[:k + 1], a]),
                          np.r_[traj.spray_on[:k], np.zeros(1 + len(p), bool)], traj.spray, traj.limits,
                          _shift_leaned(traj.leaned, 0.0, traj.time_from_start[k], 0.0))
    from planner.timing.ruckig_move import leaves_limits

    if leaves_limits(limits, out.positions.min(0), out.positions.max(0)):
        raise SprayplanError("the interlock stop would leave the joint position limits; the boom moves too fast "
                             "near a limit for a jerk-limited stop")
    return InterlockResult(out, True, k, float(traj.time_from_start[k]), float(stop.duration), person, clearance,
                           reason)


def resume(original: JointTrajectory, result: InterlockResult, limits, margin: float = 0.999) -> JointTrajectory:
    """On command: from the standstill back onto ``original`` at the cut, then the rest of it (spray as planned)."""
    if not result.stopped:
        return original
    from planner.timing.ruckig_move import ruckig_move

    k = result.cut_index
    held = result.trajectory
    q0 = held.positions[-1]
    start = (q0, np.zeros_like(q0), np.zeros_like(q0))
    target = (original.positions[k], original.velocities[k], original.accelerations[k])
    move = ruckig_move(limits, start, target, kind="resume", margin=margin)
    n = max(1, int(math.ceil(move.duration / original.dt - 1e-9)))
    t = np.minimum(np.arange(1, n + 1) * original.dt, move.duration)
    p, v, a = move.evaluate(t)
    tail = slice(k + 1, None)
    pos = np.vstack([held.positions, p, original.positions[tail]])
    K = len(pos)
    return JointTrajectory(original.joint_names, original.dt, np.arange(K) * original.dt, pos,
                           np.vstack([held.velocities, v, original.velocities[tail]]),
                           np.vstack([held.accelerations, a, original.accelerations[tail]]),
                           np.r_[held.spray_on, np.zeros(n, bool), original.spray_on[tail]], original.spray,
                           original.limits,
                           held.leaned + _shift_leaned(original.leaned, original.time_from_start[k], np.inf,
                                                       (len(held.positions) + n - k - 1) * original.dt))
