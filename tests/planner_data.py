"""Synthetic spray areas with known geometry for planner and coverage tests."""

import numpy as np

from perception.area import SprayArea
from sim.profile import arch_profile


def synth_bay(x0, x1, area_id=0, step=0.04, seed=0, noise=0.005, width=9.0, wall_height=3.5):
    """Points of an arch-profile bay between the flange faces x0 < x1 [m], base_link frame.

    Its arch planes are the centre planes of 0.15 m flanges standing on either side (x0 - 0.075,
    x1 + 0.075), as perception reports them; the rock runs from one centre plane to the other
    (perception sees it under the flanges too).

    The rock lies outside the design line by a smooth 2-8 cm field; normals are the design
    normals (into the tunnel).
    """
    rng = np.random.default_rng(seed)
    yz, nrm, s = arch_profile(width, wall_height, step)
    c0, c1 = x0 - 0.075, x1 + 0.075
    xs = np.arange(c0, c1 + 1e-9, step)
    X = np.repeat(xs, len(yz))
    YZ = np.tile(yz, (len(xs), 1))
    N2 = np.tile(nrm, (len(xs), 1))
    off = 0.05 + 0.03 * np.sin(X * 2.0 + 3 * np.tile(s, len(xs)) / 10)
    P = np.c_[X, YZ - N2 * off[:, None]] + rng.normal(0, noise, (len(X), 3))
    N = np.c_[np.zeros(len(X)), N2]
    planes = np.array([[1, 0, 0, -c0], [1, 0, 0, -c1]], float)
    return SprayArea(area_id, P, N, (c0, c1), planes, 1.0)
