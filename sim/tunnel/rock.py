"""The rock surface: the design line pushed outward by a smooth overbreak field plus roughness."""

from __future__ import annotations

import numpy as np

from sim.profile import Profile

__all__ = ["overbreak_field", "rock_grid"]


def overbreak_field(s: np.ndarray, x: np.ndarray, rng: np.random.Generator,
                    modes: int = 24, wavelengths: tuple[float, float] = (1.0, 6.0)) -> np.ndarray:
    """A smooth random field on the (s, x) grid, scaled to exactly [0, 1].

    A sum of ``modes`` plane cosine waves with wavelengths uniform in ``wavelengths`` [m],
    random directions and phases, amplitudes falling with frequency.

    Args:
        s: arc lengths along the design line [m], shape (ns,); x: along the tunnel [m], (nx,).

    Returns:
        Shape (ns, nx), min 0 and max 1 (all zeros if the field is flat).

    """
    lam = rng.uniform(*wavelengths, modes)
    theta = rng.uniform(0, np.pi, modes)
    phase = rng.uniform(0, 2 * np.pi, modes)
    k = 2 * np.pi / lam
    amp = lam / lam.max()
    S, X = np.meshgrid(s, x, indexing="ij")
    f = np.zeros_like(S)
    for i in range(modes):
        f += amp[i] * np.cos(k[i] * (np.cos(theta[i]) * S + np.sin(theta[i]) * X) + phase[i])
    span = f.max() - f.min()
    return (f - f.min()) / span if span > 0 else np.zeros_like(f)


def rock_grid(profile: Profile, length: float, grid: float, overbreak: float, roughness: float,
              rng: np.random.Generator) -> dict:
    """Vertices of the rock surface on a regular (s, x) grid.

    The offset outside the design line is ``overbreak * field + roughness * N(0, 1)``,
    clipped to [0, overbreak] (so with overbreak 0 the rock is the design line).

    Returns:
        dict with ``s`` (ns,), ``x`` (nx,) [m], ``offset`` (ns, nx) [m], ``points`` (ns, nx, 3)
        in ``world`` [m], ``normals`` (ns, nx, 3): the design line's inward unit normals.

    """
    ns = max(int(np.ceil(profile.length / grid)), 2) + 1
    nx = max(int(np.ceil(length / grid)), 2) + 1
    s = np.linspace(0.0, profile.length, ns)
    x = np.linspace(0.0, length, nx)
    field = overbreak_field(s, x, rng)
    noise = rng.standard_normal((ns, nx))
    offset = np.clip(overbreak * field + roughness * noise, 0.0, overbreak)
    yz, nrm = profile.evaluate(s)
    pts = np.empty((ns, nx, 3))
    pts[..., 0] = x[None, :]
    pts[..., 1:] = yz[:, None, :] - nrm[:, None, :] * offset[..., None]
    normals = np.zeros((ns, nx, 3))
    normals[..., 1:] = nrm[:, None, :]
    return {"s": s, "x": x, "offset": offset, "points": pts, "normals": normals}


def grid_triangles(ns: int, nx: int, start: int = 0) -> np.ndarray:
    """Triangles (2 (ns-1)(nx-1), 3) of a vertex grid stored row-major as (ns, nx)."""
    i, j = np.meshgrid(np.arange(ns - 1), np.arange(nx - 1), indexing="ij")
    a = (i * nx + j).ravel() + start
    b, c, d = a + 1, a + nx, a + nx + 1
    return np.concatenate([np.c_[a, c, b], np.c_[b, c, d]]).astype(np.int32)
