"""Raster paths across a bay: lines from arch to arch, stepped along the profile, zig-zag.

Each wall is sprayed bottom-up (rebound must not be trapped): the lines of the part of the
profile below one side of the apex come first, from the foot up, then the other side from
its foot up. Layers are offset by half a line spacing, so that the ripple of one layer's
Gaussian passes falls between the passes of the next. The first layer begins with passes
along each arch edge, aimed past the flange into the gap behind it; the first layer's lines
then stop short of the arches by the strip those passes cover.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from planner.params import SprayParams
from planner.surface import ProfileSurface

__all__ = ["SprayPass", "raster_passes"]


@dataclass(frozen=True)
class SprayPass:
    """One spray-on stroke of the nozzle at constant speed.

    Attributes:
        area_id: the bay it belongs to.
        kind: "line" (across the bay) or "embed" (along an arch edge).
        layer: layer index from 0.
        surface: surface points it aims at, shape (M, 3) [m], spaced ``sample_step`` apart.
        normals: smoothed unit normals there, shape (M, 3).
        speed: nozzle speed [m/s].
        s: profile coordinate of a line [m] (NaN for embed passes).
        tilt_dir: unit direction the spray axis leans toward (embed passes lean into the
            arch), zeros for passes sprayed along the normal.

    """

    area_id: int
    kind: str
    layer: int
    surface: np.ndarray
    normals: np.ndarray
    speed: float
    s: float
    tilt_dir: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def length(self) -> float:
        """Path length of the aimed-at points [m]."""
        return float(np.sum(np.linalg.norm(np.diff(self.surface, axis=0), axis=1)))

    def piece(self, a: int, b: int) -> SprayPass:
        """Samples ``a`` to ``b`` (exclusive) as a pass of their own."""
        return SprayPass(self.area_id, self.kind, self.layer, self.surface[a:b], self.normals[a:b], self.speed,
                         self.s, self.tilt_dir)

    def reversed(self) -> SprayPass:
        """The same pass run the other way."""
        return SprayPass(self.area_id, self.kind, self.layer, self.surface[::-1].copy(),
                         self.normals[::-1].copy(), self.speed, self.s, self.tilt_dir)


_SEAM_STRIP_SHARE = 0.4  # share of a seam embed pass's extra taken from the first layer (measured)


def _smooth(P: np.ndarray, N: np.ndarray, step: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian smoothing along the pass: a nozzle path and normals free of surface noise."""
    sig = max(length / step, 1.0)
    # Odd reflection about both ends keeps the ends where they are and a path's slope there:
    # padding with the end value ("nearest") bent the last 10 cm of a pass that ends on a
    # curve (an embed pass at the apex aimed 4.7 cm off the standoff there, measured).
    return _odd_smooth(P, sig), _unit(gaussian_filter1d(N, sig, axis=0, mode="nearest"))


def _odd_smooth(X: np.ndarray, sig: float) -> np.ndarray:
    """Gaussian smoothing along axis 0, the signal continued by odd reflection about its ends."""
    n = min(len(X) - 1, int(np.ceil(4 * sig)))
    if n < 1:
        return X.copy()
    pad = np.concatenate([2 * X[0] - X[n:0:-1], X, 2 * X[-1] - X[-2:-n - 2:-1]])
    return gaussian_filter1d(pad, sig, axis=0, mode="nearest")[n:n + len(X)]


def _unit(N: np.ndarray) -> np.ndarray:
    return N / np.linalg.norm(N, axis=1, keepdims=True)


def _line_combs(surf: ProfileSurface, params: SprayParams) -> tuple[list[list[np.ndarray]], float]:
    """Line positions s [m] of every layer, per side of the apex from its foot upward.

    With two layers or more the lines of all layers form one comb, alternate lines going to
    alternate layers, so that each layer's lines are a spacing apart and the next layer's
    fall halfway between them. The comb runs ``foot_overrun`` past both feet, its pitch
    stretched or shrunk a little so that it ends exactly there on both sides. Returns the
    positions by layer and the realised spacing of one layer's lines.
    """
    s0, s1 = surf.s_range[0] - params.foot_overrun, surf.s_range[1] + params.foot_overrun
    parity = 2 if params.layers > 1 else 1
    pitch = params.spacing / parity
    n = max(int(round((s1 - s0) / pitch)), 1)
    comb = s0 + np.arange(n + 1) * ((s1 - s0) / n)
    out = []
    for layer in range(params.layers):
        s_layer = comb[(layer % parity)::parity]
        low = s_layer[s_layer <= surf.s_apex]           # foot at s0 -> apex
        high = s_layer[s_layer > surf.s_apex][::-1]     # foot at s1 -> apex
        out.append([side for side in (low, high) if len(side)])
    return out, parity * (s1 - s0) / n


def raster_passes(area_id: int, surf: ProfileSurface, arch_x: tuple[float, float],
                  params: SprayParams, x_ends: tuple[float, float] | None = None,
                  seams: tuple[bool, bool] = (True, True)) -> list[SprayPass]:
    """The ordered spray passes of one bay (before IK; poses follow from the normals).

    ``arch_x`` are the bay's edges along the axis: the arches' flange faces, ``overrun``
    inside their centre planes; the embed passes run along them. Lines run from ``x_ends[0]``
    to ``x_ends[1]`` (default: each edge plus ``overrun`` and ``seam_overlap``, that is the
    arch's centre plus the seam overlap); across the profile they reach ``foot_overrun`` past
    each foot. ``seams`` says which arch ends the job: its embed pass lays
    ``seam_embed_factor`` more.
    """
    step = params.sample_step
    radius = max(params.sigma_ref, 2 * step)
    if x_ends is None:
        reach = params.overrun + params.seam_overlap
        x_ends = (arch_x[0] - reach, arch_x[1] + reach)
    x0, x1 = x_ends
    combs, spacing = _line_combs(surf, params)
    # the speed that lays one layer with the realised spacing
    speed = (1 - params.rebound) * params.flow_rate_m3_s / (params.layer_thickness * spacing)
    # The first layer's lines leave a strip along each arch to the embed passes: an embed pass
    # lays (1 - rebound) Q / v_embed of material per metre of arch, which is the first layer's
    # thickness over a strip e wide.
    e = 0.0
    if params.embed_arches:
        e = (1 - params.rebound) * params.flow_rate_m3_s / (params.embed_speed * params.layer_thickness)
        e = min(e, 0.3 * (x1 - x0))
    out: list[SprayPass] = []
    forward = True
    for layer in range(params.layers):
        if layer == 0 and params.embed_arches:
            # Along each arch edge, the profile from each foot up to the apex.
            ns = max(int(np.ceil(surf.profile_length / step)), 1) + 1
            s_line = np.linspace(surf.s_range[0], surf.s_range[1], ns)
            for xe, lean, seam in ((arch_x[0], -surf.axis, seams[0]), (arch_x[1], surf.axis, seams[1])):
                v_embed = params.embed_speed / (1 + params.seam_embed_factor) if seam else params.embed_speed
                for side in (s_line[s_line <= surf.s_apex], s_line[s_line > surf.s_apex][::-1]):
                    if len(side) < 2:
                        continue
                    P, N = surf.sample(np.full(len(side), xe), side, radius, 2 * params.sigma_ref)
                    # a long pass along the profile: smooth over a footprint, not 10 cm, so that
                    # sensor noise does not turn into jerk that would slow the whole pass
                    P, N = _smooth(P, N, step, max(params.smoothing, params.sigma_ref))
                    out.append(SprayPass(area_id, "embed", 0, P, N, v_embed,
                                         float("nan"), tuple(float(v) for v in lean)))
        # at an arch that ends the job the first layer also leaves a share of the embed
        # pass's extra to it (measured: 40 %; the rest fills the seam the comb leaves thin)
        e0, e1 = (min((1 + _SEAM_STRIP_SHARE * params.seam_embed_factor * seam) * e, 0.4 * (x1 - x0))
                  for seam in seams)
        lx0, lx1 = (x0 + e0, x1 - e1) if layer == 0 else (x0, x1)
        nx = max(int(np.ceil((lx1 - lx0) / step)), 1) + 1
        xs = np.linspace(lx0, lx1, nx)
        # every line of the layer in one call (a sample depends only on its own (x, s))
        s_all = np.array([s for side in combs[layer] for s in side], float)
        P_all, N_all = surf.sample(np.tile(xs, len(s_all)), np.repeat(s_all, nx), radius, 2 * params.sigma_ref)
        P_all, N_all = P_all.reshape(len(s_all), nx, 3), N_all.reshape(len(s_all), nx, 3)
        for k, s in enumerate(s_all):
            P, N = _smooth(P_all[k], N_all[k], step, params.smoothing)
            p = SprayPass(area_id, "line", layer, P, N, speed, float(s))
            out.append(p if forward else p.reversed())
            forward = not forward
    return out
