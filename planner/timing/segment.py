"""A piece of joint trajectory with a duration, and sampling a chain of them at fixed dt."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["Segment", "sample_segments"]


class Segment:
    """Base class: ``duration`` [s], ``spray_on``, ``area_id`` and ``evaluate(t)``.

    ``lean_deg``: the planned lean of the spray axis off the surface normal [deg] where the
    planner had to lean beyond the allowed angle (0 elsewhere).

    ``evaluate`` takes local times, shape (K,), in [0, duration] and returns positions,
    velocities and accelerations, each shape (K, nq), in joint units (rad or m, per s, per s^2).
    """

    duration: float
    spray_on: bool
    area_id: int
    kind: str
    lean_deg: float = 0.0

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations at local times ``t``."""
        raise TypeError(f"{type(self).__name__} must implement evaluate()")

    def start_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at t = 0."""
        q, qd, qdd = self.evaluate(np.array([0.0]))
        return q[0], qd[0], qdd[0]

    def end_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at t = duration."""
        q, qd, qdd = self.evaluate(np.array([self.duration]))
        return q[0], qd[0], qdd[0]


def sample_segments(segments: Sequence[Segment], dt: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample a chain of segments at t_k = k dt.

    The chain must end at rest; the last sample is the final state at the first grid time
    at or after the end. Returns (t, q, qd, qdd, spray_on, segment_index).
    """
    durations = np.array([s.duration for s in segments])
    starts = np.r_[0.0, np.cumsum(durations)]
    total = starts[-1]
    n = int(np.ceil(total / dt - 1e-9)) + 1
    t = np.arange(n) * dt
    seg = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segments) - 1)
    nq = len(segments[0].start_state()[0])
    q = np.empty((n, nq))
    qd = np.empty((n, nq))
    qdd = np.empty((n, nq))
    spray = np.zeros(n, bool)
    for i, s in enumerate(segments):
        sel = np.flatnonzero(seg == i)
        if not len(sel):
            continue
        local = np.clip(t[sel] - starts[i], 0.0, s.duration)
        q[sel], qd[sel], qdd[sel] = s.evaluate(local)
        spray[sel] = s.spray_on
    return t, q, qd, qdd, spray, seg
