"""IK round trips, limits, warm starts, path IK and unreachable targets."""

import numpy as np
import pytest

from kinematics import NozzleIK, Unreachable
from tests.tolerances import TOL


def _round_trip(robot, ik, seed, n=200):
    rng = np.random.default_rng(seed)
    lim = robot.limits
    for _ in range(n):
        q_true = rng.uniform(lim.lower, lim.upper)
        T = robot.T_base_frame(q_true)
        res = ik.solve(T[:3, 3], T[:3, 2])
        T_sol = robot.T_base_frame(res.q)
        assert np.linalg.norm(T_sol[:3, 3] - T[:3, 3]) < TOL["ik_position_m"]
        ang = np.arccos(np.clip(T_sol[:3, 2] @ T[:3, 2], -1, 1))
        assert ang < TOL["ik_axis_rad"]
        assert res.position_error < TOL["ik_position_m"] and res.axis_error < TOL["ik_axis_rad"]
        assert lim.contains(res.q, TOL["limits_slack"])


def test_boom_round_trip_200(boom, boom_ik):
    _round_trip(boom, boom_ik, 11)


def test_robetarme_round_trip_200(robetarme, robetarme_ik):
    _round_trip(robetarme, robetarme_ik, 12)


def test_roll_about_axis_is_free(boom, boom_ik):
    # Same position and axis from configurations differing in wrist roll: both solvable.
    T = boom.T_base_frame([0.2, 0.3, 10.0, 0.5, -0.4])
    res = boom_ik.solve(T[:3, 3], T[:3, 2])
    assert res.position_error < 1e-4


def test_unreachable_raises_with_best_residual(boom_ik):
    with pytest.raises(Unreachable) as exc:
        boom_ik.solve([40.0, 0.0, 2.0], [1.0, 0.0, 0.0])
    pos_err, axis_err = exc.value.best_error
    assert pos_err > 20.0  # the boom reaches ~17 m from the mount at most
    assert "unreachable" in str(exc.value)


def test_warm_start_is_cheaper_than_cold(boom, boom_ik):
    q = np.array([0.1, 0.4, 11.0, 0.3, -0.6])
    T = boom.T_base_frame(q)
    cold = boom_ik.solve(T[:3, 3], T[:3, 2])
    T2 = boom.T_base_frame(q + [0.002, 0.001, 0.01, 0.0, 0.002])
    warm = boom_ik.solve(T2[:3, 3], T2[:3, 2], q0=cold.q)
    assert warm.iterations < cold.iterations
    assert np.max(np.abs(warm.q - cold.q)) < 0.05


def test_start_outside_limits_is_clamped(boom, boom_ik):
    T = boom.T_base_frame([0.0, 0.2, 9.0, 0.0, 0.0])
    res = boom_ik.solve(T[:3, 3], T[:3, 2], q0=[5.0, -3.0, 30.0, 9.0, -9.0])
    assert np.all(np.isfinite(res.q)) and boom.limits.contains(res.q)
    assert res.position_error < 1e-4


def _crown_path(n=300, step=0.02, x=11.0, standoff=1.5):
    r = 4.5 - standoff
    phi = 0.4 + np.arange(n) * step / r
    P = np.c_[np.full(n, x), -r * np.cos(phi), 3.5 + r * np.sin(phi)]
    A = np.c_[np.zeros(n), -np.cos(phi), np.sin(phi)]  # spray outward, onto the rock
    return P, A


def test_path_ik_follows_path_without_jumps(boom, boom_ik):
    P, A = _crown_path()
    sol = boom_ik.solve_path(P, A, max_jump=0.05)
    assert sol.q.shape == (len(P), 5)
    assert np.max(sol.position_error) < 1e-4
    assert np.max(np.abs(np.diff(sol.q, axis=0))) <= 0.05
    for i in (0, 150, 299):
        T = boom.T_base_frame(sol.q[i])
        assert np.linalg.norm(T[:3, 3] - P[i]) < 1e-4


def test_path_ik_refuses_jumps(boom_ik):
    P, A = _crown_path(n=20)
    P[10:] += [1.5, 0, 0]  # a 1.5 m step along the tunnel between two waypoints
    with pytest.raises(Unreachable) as exc:
        boom_ik.solve_path(P, A, max_jump=0.05)
    assert exc.value.target["index"] == 10
    assert "jump" in exc.value.reason


def test_path_ik_reports_unreachable_index(boom_ik):
    P, A = _crown_path(n=10)
    P[5] = [40.0, 0.0, 2.0]
    with pytest.raises(Unreachable) as exc:
        boom_ik.solve_path(P, A)
    assert exc.value.target["index"] == 5


def test_custom_tool_axis(robetarme):
    ik = NozzleIK(robetarme, tool_axis=(1, 0, 0))
    q = robetarme.neutral() + 0.1
    T = robetarme.T_base_frame(q)
    res = ik.solve(T[:3, 3], T[:3, 0])
    assert np.arccos(np.clip(robetarme.T_base_frame(res.q)[:3, 0] @ T[:3, 0], -1, 1)) < 1e-3
