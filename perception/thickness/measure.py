"""Sprayed thickness from a before and an after scan of the same area, along the surface normal.

At each point p of the before scan: fit a plane to its k nearest before points (p's foot on
it is the denoised surface point), take the lining's normal n from a wider neighbourhood
(oriented into the tunnel, toward the after surface), fit a plane to the k nearest after points
around where the normal line meets the after surface, and intersect the line with it, re-centring
the after patch on the hit until it settles. The thickness is the distance along n between the
two local planes, so sensor noise is averaged on both sides instead of entering once per point.
Where no after points lie within ``max_thickness`` or the after neighbourhood is not a surface
patch, the thickness is NaN (unmeasured).

Why the wider normal: rough rock tilts a 20-point plane by 15-20 deg from the lining's
direction, and a layer built along the lining's normal then reads cos(tilt) thin (5 % on the
simulator's rock). Why the settling: the first after patch is centred on the before surface,
a layer's thickness away from the hit; two re-centrings left a 3-7 mm thin bias on a 10 cm layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from perception.cloud import PointCloud

__all__ = ["ThicknessConfig", "ThicknessResult", "measure_thickness"]


@dataclass(frozen=True)
class ThicknessConfig:
    """Settings of ``measure_thickness``.

    Attributes:
        k_before: neighbours for the before plane (the foot point).
        k_normal: neighbours for the normal line (the lining's direction, not the rock's
            asperities).
        k_after: neighbours for the after plane.
        max_iter: re-centrings of the after patch on the hit, at most (it stops earlier once
            no point moves by more than 0.1 mm).
        max_thickness: [m] larger gaps are unmeasured (NaN).
        min_thickness: [m] thinner than this (negative: the after surface lies behind) is NaN.
        max_patch_radius: [m] after neighbours farther than this from the normal line make the
            point unmeasured (a hole in the after scan).

    """

    k_before: int = 30
    k_normal: int = 100
    k_after: int = 50
    max_iter: int = 8
    max_thickness: float = 0.5
    min_thickness: float = -0.05
    max_patch_radius: float = 0.3

    def validate(self) -> None:
        """Need k >= 3 and max_thickness > min_thickness."""
        if min(self.k_before, self.k_normal, self.k_after) < 3 or not self.max_thickness > self.min_thickness:
            raise BadInput("thickness", f"need k >= 3 and max_thickness > min_thickness, got {self}")
        if self.max_iter < 1:
            raise BadInput("thickness", f"need max_iter >= 1, got {self.max_iter}")

    def __post_init__(self) -> None:
        self.validate()


@dataclass(frozen=True)
class ThicknessResult:
    """Thickness at each before point.

    Attributes:
        points: (N, 3) [m] the before points (frame of the inputs).
        normals: (N, 3) unit normals, pointing from the before toward the after surface side.
        thickness: (N,) [m], NaN where unmeasured.

    """

    points: np.ndarray
    normals: np.ndarray
    thickness: np.ndarray

    def validate(self) -> None:
        """Shapes agree."""
        if self.points.shape != self.normals.shape or self.thickness.shape != (len(self.points),):
            raise BadInput("thickness", "points, normals and thickness lengths differ")

    @property
    def measured(self) -> np.ndarray:
        """Mask of the points with a thickness."""
        return np.isfinite(self.thickness)


def _planes(pts: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nb = pts[idx]
    c = nb.mean(axis=1)
    d = nb - c[:, None, :]
    _, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    return c, vec[:, :, 0]


def _axis_line(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tunnel axis: through the centroid, along the direction the normals are orthogonal to."""
    _, vec = np.linalg.eigh(normals.T @ normals)
    return points.mean(axis=0), vec[:, 0]


def measure_thickness(before: PointCloud, after: PointCloud,
                      config: ThicknessConfig = ThicknessConfig(),
                      inside: np.ndarray | None = None) -> ThicknessResult:
    """Thickness [m] along the normal of the before surface at every before point.

    Args:
        before, after: scans of the same area in one frame (register them first).
        inside: (N, 3) or (3,) points inside the tunnel that the normals face; default the
            nearest point of the tunnel axis (through the centroid, along the direction the
            surface normals are orthogonal to).

    Raises:
        BadInput: clouds in different frames or with fewer points than the neighbourhoods.

    """
    if before.frame != after.frame:
        raise BadInput("after", f"frame {after.frame!r} differs from the before scan's {before.frame!r}")
    if len(before) < config.k_before or len(after) < config.k_after:
        raise BadInput("before/after", f"need at least {config.k_before} before and {config.k_after} "
                                       f"after points, got {len(before)} and {len(after)}")
    b, a = before.points, after.points
    tb = cKDTree(b)
    # one query for both planes: the nearest come sorted by distance, so each is a prefix
    k_n = min(config.k_normal, len(b))
    _, ib = tb.query(b, k=max(config.k_before, k_n), workers=-1)
    cb, nplane = _planes(b, ib[:, :config.k_before])
    _, nb = _planes(b, ib[:, :k_n])
    if inside is None:
        c, u = _axis_line(b, nb)
        inside = c + np.outer((b - c) @ u, u)
    nb[np.einsum("ij,ij->i", np.asarray(inside) - b, nb) < 0] *= -1
    # foot of p on its before plane: the denoised surface point
    foot = b - np.einsum("ij,ij->i", b - cb, nplane)[:, None] * nplane
    ta = cKDTree(a)
    hit = foot
    t = np.zeros(len(b))
    for _ in range(config.max_iter):
        da, ia = ta.query(hit, k=config.k_after, workers=-1)
        ca, na = _planes(a, ia)
        denom = np.einsum("ij,ij->i", nb, na)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_new = np.einsum("ij,ij->i", ca - foot, na) / denom
        # the hit stays within the measurable range (a hole's NaN or a far outlier must not wander)
        t_hit = np.clip(np.nan_to_num(t_new), config.min_thickness, config.max_thickness)
        settled = np.max(np.abs(t_hit - t), initial=0.0) < 1e-4
        t = t_hit
        hit = foot + t[:, None] * nb
        if settled:
            break
    t = t_new
    bad = ~np.isfinite(t) | (np.abs(denom) < 0.5) | (t > config.max_thickness) | (t < config.min_thickness)
    bad |= da[:, -1] > config.max_patch_radius
    t[bad] = np.nan
    out = ThicknessResult(b.copy(), nb, t)
    out.validate()
    return out
