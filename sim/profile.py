"""Tunnel design lines: the cross-section a lining is sprayed to (ARCHITECTURE.md).

A profile lies in the (y, z) plane of ``world``: y to the left, z up, the floor at z = 0.
"""

from __future__ import annotations

import numpy as np

from kinematics.errors import BadInput

__all__ = ["arch_profile"]


def arch_profile(width: float, wall_height: float,
                 spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample the ``arch`` design line from the right wall's foot over the crown to the left.

    Vertical walls at y = -/+ width/2 from z = 0 to z = wall_height, then a semicircular
    crown of radius width/2 centred at (0, wall_height).

    Args:
        width: [m] > 0; wall_height: [m] >= 0; spacing: arc length between samples [m] > 0.

    Returns:
        (yz, normals, s): points shape (N, 2), unit normals pointing into the tunnel
        (out of the rock, toward a nozzle) shape (N, 2), and arc length from the start [m].

    """
    if not width > 0 or not wall_height >= 0 or not spacing > 0:
        raise BadInput("profile", f"need width > 0, wall_height >= 0, spacing > 0; got "
                       f"{width}, {wall_height}, {spacing}")
    r = width / 2
    wall = wall_height
    crown = np.pi * r
    total = 2 * wall + crown
    n = max(int(np.ceil(total / spacing)), 1) + 1
    s = np.linspace(0.0, total, n)
    yz = np.empty((n, 2))
    nrm = np.empty((n, 2))
    right = s <= wall
    left = s >= wall + crown
    mid = ~right & ~left
    yz[right] = np.c_[np.full(right.sum(), -r), s[right]]
    nrm[right] = (1.0, 0.0)
    yz[left] = np.c_[np.full(left.sum(), r), total - s[left]]
    nrm[left] = (-1.0, 0.0)
    phi = (s[mid] - wall) / r  # 0 at the right springline, pi at the left
    yz[mid] = np.c_[-r * np.cos(phi), wall + r * np.sin(phi)]
    nrm[mid] = np.c_[np.cos(phi), -np.sin(phi)]
    return yz, nrm, s
