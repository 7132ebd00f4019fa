"""Load the boom, aim the nozzle at a point of the tunnel crown, and check reachability.

Run: .venv/bin/python examples/kinematics_reach.py
"""

import math

import numpy as np

from kinematics import NozzleIK, load_robot, reachability
from sim.profile import arch_profile


def main() -> None:
    # 1. The shipped AMV 4200H boom; q = [slew, lift, telescope, wrist_roll, nozzle_tilt].
    robot = load_robot()
    print(robot.summary())

    # 2. Where is the LiDAR when the boom is half extended? (T_base_link_lidar)
    q = robot.neutral()
    print("lidar in base_link:\n", robot.T_base_frame(q, "lidar").round(3))

    # 3. Spray the crown top at x = 11 m from 1.5 m below it, straight up.
    ik = NozzleIK(robot)
    target = np.array([11.0, 0.0, 8.0])
    sol = ik.solve(target - [0, 0, 1.5], [0, 0, 1])
    print("joints:", sol.q.round(3), f"residual {sol.position_error:.1e} m, {sol.axis_error:.1e} rad")

    # 4. Which points of the arch design line at x = 8 m can the nozzle reach within 10 deg?
    yz, normals, _ = arch_profile(width=9.0, wall_height=3.5, spacing=0.5)
    points = np.c_[np.full(len(yz), 8.0), yz]
    res = reachability(ik, points, np.c_[np.zeros(len(yz)), normals], 1.5, math.radians(10))
    print(f"x = 8 m: {res.fraction:.0%} reachable:", "".join("#" if r else "." for r in res.reachable))


if __name__ == "__main__":
    main()
