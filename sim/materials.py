"""Material labels of the scene's triangles and how each looks to the camera and the LiDAR.

Labels are small integers (``Material``), stored per triangle and per mask pixel; ``NONE``
(255) marks a mask pixel where the ray hit nothing.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

__all__ = ["ALBEDO_RGB", "Material", "NONE", "REFLECTIVITY", "TEXTURE"]


class Material(IntEnum):
    """Per-triangle material label."""

    ROCK = 0
    FLOOR = 1
    ARCH = 2
    FACE = 3
    SHOTCRETE = 4
    DUCT = 5
    PIPE = 6
    CABLE = 7
    LAMP = 8
    BOARD = 9


NONE = 255  # mask value where a pixel sees nothing

# Diffuse albedo (linear RGB, 0..1) per material; the camera's grey is their mean.
ALBEDO_RGB = np.array([
    [0.42, 0.38, 0.33],  # rock: grey-brown
    [0.30, 0.27, 0.23],  # floor: muddy muck
    [0.16, 0.15, 0.15],  # arch: dark steel with mill scale
    [0.45, 0.41, 0.36],  # face: fresh rock
    [0.62, 0.62, 0.60],  # shotcrete: light grey
    [0.75, 0.65, 0.15],  # duct: yellow fabric
    [0.20, 0.25, 0.55],  # pipe: blue
    [0.08, 0.08, 0.08],  # cable: black
    [0.90, 0.90, 0.85],  # lamp housing
    [0.50, 0.50, 0.50],  # board: overridden by its squares
], dtype=np.float32)

# Relative amplitude of the procedural texture per material (0: plain).
TEXTURE = np.array([0.35, 0.30, 0.25, 0.35, 0.10, 0.08, 0.05, 0.0, 0.0, 0.0], dtype=np.float32)

# LiDAR reflectivity (0..1) at normal incidence per material.
REFLECTIVITY = np.array([0.30, 0.25, 0.60, 0.32, 0.45, 0.55, 0.40, 0.05, 0.90, 0.50],
                        dtype=np.float32)
