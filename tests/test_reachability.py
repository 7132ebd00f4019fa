"""Reachability of surface points at a standoff within an angle of the normal."""

import math

import numpy as np
import pytest

from kinematics import BadInput, reachability
from sim.profile import arch_profile


def _section(x, spacing=1.0):
    yz, nrm, _ = arch_profile(9.0, 3.5, spacing)
    return np.c_[np.full(len(yz), x), yz], np.c_[np.zeros(len(yz)), nrm]


def test_design_line_normals_point_into_tunnel():
    yz, nrm, s = arch_profile(9.0, 3.5, 0.25)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1)
    centre = np.array([0.0, 3.5])
    inward = (centre - yz) @ np.array([[1, 0], [0, 1]])
    assert np.all(np.sum(inward * nrm, axis=1) > 0)
    assert s[-1] == pytest.approx(2 * 3.5 + math.pi * 4.5)


def test_mid_reach_section_fully_reachable_and_poses_valid(boom, boom_ik):
    P, N = _section(11.0)
    res = reachability(boom_ik, P, N, 1.5, math.radians(10))
    assert res.reachable.all() and res.fraction == 1.0
    for i in range(len(P)):
        T = boom.T_base_frame(res.q[i])
        v = P[i] - T[:3, 3]
        assert np.linalg.norm(v) == pytest.approx(1.5, abs=1e-3)
        assert np.degrees(np.arccos(-N[i] @ T[:3, 2])) <= 10 + 1e-3
        assert np.degrees(np.arccos(v @ T[:3, 2] / np.linalg.norm(v))) < 0.05


def test_near_section_out_of_reach(boom_ik):
    P, N = _section(4.0, spacing=2.0)
    res = reachability(boom_ik, P, N, 1.5, math.radians(10))
    assert not res.reachable.any() and np.all(np.isnan(res.q))


def test_bad_arguments(boom_ik):
    P, N = _section(11.0)
    with pytest.raises(BadInput):
        reachability(boom_ik, P, N[:-1], 1.5, 0.1)
    with pytest.raises(BadInput):
        reachability(boom_ik, P, N, -1.0, 0.1)
    with pytest.raises(BadInput):
        reachability(boom_ik, P, N * 0, 1.5, 0.1)
