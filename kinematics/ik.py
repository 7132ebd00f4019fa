"""Inverse kinematics of a spray nozzle with placo: position plus spray axis, roll free.

The nozzle's spray axis is a unit vector fixed in the tool frame (``z`` for the boom's
``nozzle`` frame). A target is a position [m] and a unit axis, both in the robot's base
frame; rotation about the axis is left free, which is what a round spray jet needs and
what a 5-DOF boom can do.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput, Unreachable
from kinematics.robot import Robot

__all__ = ["IKResult", "NozzleIK", "PathSolution"]


@dataclass(frozen=True)
class IKResult:
    """One IK solution.

    Attributes:
        q: joint vector, shape (nq,), within the position limits.
        position_error: distance of the tool to the target [m].
        axis_error: angle between the tool axis and the target axis [rad].
        iterations: solver iterations used, over all starts.

    """

    q: np.ndarray
    position_error: float
    axis_error: float
    iterations: int


@dataclass(frozen=True)
class PathSolution:
    """IK along a path of nozzle targets.

    Attributes:
        q: joint vectors, shape (N, nq).
        position_error: per target [m], shape (N,).
        axis_error: per target [rad], shape (N,).

    """

    q: np.ndarray
    position_error: np.ndarray
    axis_error: np.ndarray


def _unit(v: object, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise BadInput(name, f"expected 3 finite numbers, got {np.asarray(v).tolist()}")
    n = np.linalg.norm(a)
    if n < 1e-12:
        raise BadInput(name, "axis must not be the zero vector")
    return a / n


class NozzleIK:
    """Position + axis IK for ``robot``'s tool, solved with placo's kinematics QP.

    Args:
        robot: the robot model.
        tool: the nozzle frame (default ``robot.tool``).
        tool_axis: the spray axis in the tool frame (default +z).
        position_tol: success threshold [m]; axis_tol: success threshold [rad].
        max_iterations: QP steps per start.
        restarts: extra seeded starts tried when the first start does not converge.
        seed: seed of the restart configurations.

    """

    def __init__(self, robot: Robot, tool: str | None = None,
                 tool_axis: Sequence[float] = (0.0, 0.0, 1.0), position_tol: float = 1e-4,
                 axis_tol: float = 1e-4, max_iterations: int = 60, restarts: int = 48,
                 seed: int = 0, limit_margin: float = 0.0) -> None:
        import placo

        self.robot = robot
        self.tool = tool or robot.tool
        robot.frame_id(self.tool)
        self.tool_axis = _unit(tool_axis, "tool_axis")
        self.position_tol = float(position_tol)
        self.axis_tol = float(axis_tol)
        self.max_iterations = int(max_iterations)
        try:
            self._wrapper = placo.RobotWrapper("", placo.Flags.ignore_collisions, robot.xml)
        except Exception as e:  # placo raises RuntimeError with its parser's message
            raise BadInput(robot.urdf_path, f"placo cannot load the URDF: {e}") from e
        self._q_index = np.array([self._wrapper.get_joint_offset(n) for n in robot.joint_names])
        if not 0.0 <= limit_margin <= 0.2:
            raise BadInput("limit_margin", f"must be in [0, 0.2], got {limit_margin}")
        lim = robot.limits
        m = limit_margin * (lim.upper - lim.lower)
        self.lower, self.upper = lim.lower + m, lim.upper - m
        if limit_margin > 0:
            for name, lo, hi in zip(robot.joint_names, self.lower, self.upper, strict=True):
                self._wrapper.set_joint_limits(name, float(lo), float(hi))
        self._solver = placo.KinematicsSolver(self._wrapper)
        self._solver.mask_fbase(True)
        self._solver.enable_joint_limits(True)
        self._solver.enable_velocity_limits(False)
        self._pos_task = self._solver.add_position_task(self.tool, np.zeros(3))
        self._pos_task.configure("position", "soft", 1.0)
        self._axis_task = self._solver.add_axisalign_task(self.tool, self.tool_axis,
                                                          np.array([0.0, 0.0, 1.0]))
        self._axis_task.configure("axis", "soft", 1.0)
        self._solver.add_regularization_task(1e-8)
        rng = np.random.default_rng(seed)
        # Restart seeds: the middle of the range, then seeded uniform draws.
        self._seeds = [robot.neutral()] + [rng.uniform(self.lower, self.upper)
                                           for _ in range(int(restarts))]

    # -- placo state ----------------------------------------------------------------
    def _set_q(self, q: np.ndarray) -> None:
        state = self._wrapper.state.q
        state[self._q_index] = q
        self._wrapper.state.q = state
        self._wrapper.update_kinematics()

    def _get_q(self) -> np.ndarray:
        return self._wrapper.state.q[self._q_index]

    def _errors(self, p: np.ndarray, a: np.ndarray) -> tuple[float, float]:
        T = self._wrapper.get_T_world_frame(self.tool)
        d = T[:3, 3] - p
        c = float(T[:3, :3].dot(self.tool_axis).dot(a))
        return math.sqrt(float(d.dot(d))), math.acos(1.0 if c > 1.0 else (-1.0 if c < -1.0 else c))

    def _iterate(self, p: np.ndarray, a: np.ndarray, q0: np.ndarray
                 ) -> tuple[np.ndarray, float, float, int]:
        """QP steps from ``q0`` until converged or stalled; (q, e_pos, e_axis, iterations)."""
        self._set_q(q0)
        e_p, e_a = self._errors(p, a)
        it = 0
        while it < self.max_iterations and not (e_p <= self.position_tol and e_a <= self.axis_tol):
            self._solver.solve(True)
            self._wrapper.update_kinematics()
            it += 1
            new_p, new_a = self._errors(p, a)
            stalled = new_p + new_a > 0.995 * (e_p + e_a) and it > 8
            e_p, e_a = new_p, new_a
            if stalled:
                break
        q = np.minimum(np.maximum(self._get_q(), self.lower), self.upper)
        return q, e_p, e_a, it

    # -- public ---------------------------------------------------------------------
    def solve(self, position: Sequence[float], axis: Sequence[float],
              q0: Sequence[float] | None = None, restarts: bool | int = True,
              pick: str = "first") -> IKResult:
        """Joint vector that puts the tool at ``position`` [m] spraying along ``axis``.

        ``q0`` (clamped into the limits) is the warm start; without it, the middle of
        the joint ranges. When the start does not converge, seeded restarts follow:
        all of them (True), none (False) or the first ``restarts`` (an int). Raises
        ``Unreachable`` with the best residual.

        ``pick="first"`` returns the first converged start (fast, keeps a warm start's
        branch); ``pick="margin"`` tries every start and returns the converged solution
        farthest from the joint limits (relative to each range), the branch to start a
        path on.
        """
        if pick not in ("first", "margin"):
            raise BadInput("pick", f"expected 'first' or 'margin', got {pick!r}")
        p = _unit(position, "position") * np.linalg.norm(np.asarray(position, float))
        a = _unit(axis, "axis")
        self._pos_task.target_world = p
        self._axis_task.targetAxis_world = a
        starts = [np.clip(self.robot.check_q(q0, "q0"), self.lower, self.upper)] if q0 is not None else []
        if restarts is True:
            starts += self._seeds
        else:
            starts += self._seeds[: max(int(restarts), 0 if q0 is not None else 1)]
        best = None
        chosen: IKResult | None = None
        chosen_margin = -np.inf
        total = 0
        span = np.maximum(self.upper - self.lower, 1e-12)
        for start in starts:
            q, e_p, e_a, it = self._iterate(p, a, start)
            total += it
            if best is None or e_p + e_a < best[1] + best[2]:
                best = (q, e_p, e_a)
            if e_p <= self.position_tol and e_a <= self.axis_tol:
                if pick == "first":
                    return IKResult(q, e_p, e_a, total)
                margin = float(np.min(np.minimum(q - self.lower, self.upper - q) / span))
                if margin > chosen_margin:
                    chosen, chosen_margin = IKResult(q, e_p, e_a, 0), margin
        if chosen is not None:
            return IKResult(chosen.q, chosen.position_error, chosen.axis_error, total)
        assert best is not None
        raise Unreachable({"position": p.round(4).tolist(), "axis": a.round(4).tolist()},
                          (best[1], best[2]), f"{len(starts)} starts tried")

    def solve_path(self, positions: np.ndarray, axes: np.ndarray,
                   q0: Sequence[float] | None = None, max_jump: float = 0.2) -> PathSolution:
        """Solve targets in order, each warm-started from the previous solution.

        Args:
            positions, axes: shape (N, 3), base frame; axes need not be normalised.
            q0: configuration before the first target; without it the first target is
                solved from every start and the solution farthest from the joint limits
                begins the path.
            max_jump: largest allowed change of any joint between consecutive targets
                [rad or m]; a larger one means the path crosses a branch of the IK and
                raises ``Unreachable`` naming the target index.

        """
        P = np.asarray(positions, dtype=float)
        A = np.asarray(axes, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or A.shape != P.shape:
            raise BadInput("positions/axes", f"expected two (N, 3) arrays, got {P.shape} "
                           f"and {A.shape}")
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(A))):
            raise BadInput("positions/axes", "targets must be finite")
        n = len(P)
        Q = np.empty((n, self.robot.nq))
        ep, ea = np.empty(n), np.empty(n)
        if n == 0:
            return PathSolution(Q, ep, ea)
        first = self.solve(P[0], A[0], q0, pick="first" if q0 is not None else "margin")
        q_prev = first.q
        Q[0], ep[0], ea[0] = first.q, first.position_error, first.axis_error
        if q0 is not None and np.max(np.abs(first.q - self.robot.clamp(q0))) > max_jump:
            raise Unreachable({"index": 0}, (ep[0], ea[0]),
                              "the first target needs a joint jump from q0 above max_jump")
        A = A / np.linalg.norm(A, axis=1, keepdims=True)
        q_prev2 = q_prev
        for i in range(1, n):
            self._pos_task.target_world = P[i]
            self._axis_task.targetAxis_world = A[i]
            # First-order predictor: on an evenly spaced path the joints move on, so the
            # extrapolated start usually converges in one QP step instead of two.
            guess = np.minimum(np.maximum(2.0 * q_prev - q_prev2, self.lower), self.upper)
            q, e_p, e_a, _ = self._iterate(P[i], A[i], guess)
            if not (e_p <= self.position_tol and e_a <= self.axis_tol) and i > 1:
                q, e_p, e_a, _ = self._iterate(P[i], A[i], q_prev)
            if not (e_p <= self.position_tol and e_a <= self.axis_tol):
                raise Unreachable({"index": i, "position": P[i].round(4).tolist()}, (e_p, e_a),
                                  "warm-started path IK did not converge")
            jump = float(np.max(np.abs(q - q_prev)))
            if jump > max_jump:
                raise Unreachable({"index": i, "position": P[i].round(4).tolist()}, (e_p, e_a),
                                  f"joint jump {jump:.3f} > max_jump {max_jump}")
            Q[i], ep[i], ea[i] = q, e_p, e_a
            q_prev2, q_prev = q_prev, q
        return PathSolution(Q, ep, ea)
