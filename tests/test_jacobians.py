"""Every frame Jacobian against central finite differences."""

import numpy as np
from scipy.spatial.transform import Rotation

from tests.tolerances import TOL


def fd_jacobian(robot, q, frame, h=1e-6):
    J = np.zeros((6, robot.nq))
    for i in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[i] = h
        Tp, Tm = robot.T_base_frame(q + dq, frame), robot.T_base_frame(q - dq, frame)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        J[3:, i] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
    return J


def _check(robot, seed):
    rng = np.random.default_rng(seed)
    lim = robot.limits
    for frame in robot.frames:
        for _ in range(5):
            q = rng.uniform(lim.lower + 1e-3, lim.upper - 1e-3)
            J = robot.jacobian(q, frame)
            assert J.shape == (6, robot.nq)
            assert np.allclose(J, fd_jacobian(robot, q, frame), atol=TOL["jacobian_fd_abs"]), frame


def test_boom_jacobians(boom):
    _check(boom, 1)


def test_robetarme_jacobians(robetarme):
    _check(robetarme, 2)
