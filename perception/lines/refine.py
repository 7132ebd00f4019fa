"""Refine an arch's detector box to the arch's two edges (seed 000, III.B.2, steps i-iv).

Boxes are brought to the seed's orientation first (the arch running along the rows): a box
wider than tall holds an arch running across the image, as in the boom's views of the wall,
and is transposed. The arch is curved in the image (perspective, lens distortion), and one
straight line per edge fits a short piece of it only, so a long box is cut into tiles of about
``tile_px`` along the arch, and each tile keeps its own two longest lines (``tile_px`` larger
than the box: the seed's single pair of lines).

Coordinates of the result are "canonical" image pixels: ``a`` along the arch and ``c`` across
it; (a, c) = (u, v) for an arch running across the image (``horizontal``), (v, u) otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.lines.edges import edge_image, veil
from perception.lines.segments import Line, detect_segments, line_arrays, merge_arrays, nms_arrays, x_at_rows

__all__ = ["ArchEdges", "LineConfig", "TileDebug", "box_edges", "refine_box"]


@dataclass(frozen=True)
class LineConfig:
    """Parameters of the line refinement (pixels of the full image).

    tile_px: tile length along the arch [px]; margin_px: pixels added around the box on each
    side across the arch (the detector's box may cut an edge); max_tilt: largest angle of a
    line to the arch direction [rad]; rho_tol, theta_tol: merge tolerances [px], [rad] (LSD
    outlines the kernels' 2 px ridge on both flanks, 3 px apart: merged, they give its middle);
    nms_px: lines closer than this across the arch are one edge; min_width_px: the two edges
    must be at least this far apart; min_cover: a tile's two lines must together span this
    share of its length, else the tile falls back on its neighbours. pick: ``"longest"``
    keeps the two longest lines (the seed); ``"outer"`` (default) the outermost two of the
    lines at least ``outer_share`` as long as the longest: an I-section shows a third long
    line inside its band (inner flange against web and outer flange), which the two-longest
    rule takes for an edge in about one tile in ten. stretch_retry: in an image veiled by dust
    (``edges.veil`` at least ``stretch_veil``), a tile whose two edges are not found is tried
    again on its brightness contrast-stretched (``edge_image``'s ``stretch``). Not in clear
    images: there, stretched rock texture shows lines where no arch is (the inclined scene's
    dim views and a false box on bare rock both lost precision).
    """

    tile_px: float = 160.0
    margin_px: int = 4
    max_tilt: float = float(np.radians(30))
    rho_tol: float = 3.5
    theta_tol: float = float(np.radians(4))
    nms_px: float = 5.0
    min_width_px: float = 3.0
    min_cover: float = 0.3
    pick: str = "outer"
    outer_share: float = 0.4
    stretch_retry: bool = True
    stretch_veil: float = 0.75


@dataclass(frozen=True)
class TileDebug:
    """Intermediate results of one tile, for debug images (canonical pixels)."""

    a_range: tuple[float, float]
    segments: np.ndarray          # (S, 4) LSD segments [c1, a1, c2, a2]
    merged: list[Line]            # after merging, longest first
    kept: list[Line]              # after NMS, the two longest (fewer where the tile failed)


@dataclass(frozen=True)
class ArchEdges:
    """The two edges of one arch in one image.

    box: the detector box ``[x1, y1, x2, y2]`` [px]; horizontal: the arch runs across the image
    (a = u); tiles: (T, 2) a-ranges [px]; lo, hi: per tile the edge with the smaller and larger
    c as a ``Line`` in canonical pixels (x = c, y = a); refined: per tile, True where the lines
    came from LSD (False: box edges or a neighbour's lines); score: the detector's score.
    """

    box: tuple[float, float, float, float]
    horizontal: bool
    tiles: np.ndarray
    lo: list[Line]
    hi: list[Line]
    refined: np.ndarray
    score: float = 1.0
    debug: list[TileDebug] = field(default_factory=list, compare=False, repr=False)

    @property
    def a_range(self) -> tuple[float, float]:
        """Extent along the arch [px]."""
        return float(self.tiles[0, 0]), float(self.tiles[-1, 1])

    def bounds(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c_lo, c_hi) [px] of the arch at canonical a (clamped to the box's extent)."""
        a = np.asarray(a, dtype=float)
        t = np.clip(np.searchsorted(self.tiles[:, 1], a), 0, len(self.tiles) - 1)
        lo = np.empty_like(a)
        hi = np.empty_like(a)
        for k in range(len(self.tiles)):
            m = t == k
            if m.any():
                lo[m] = self.lo[k].x_at(a[m])
                hi[m] = self.hi[k].x_at(a[m])
        return lo, hi

    def to_image(self, a: np.ndarray, c: np.ndarray) -> np.ndarray:
        """(N, 2) image pixels (u, v) of canonical (a, c)."""
        return np.c_[a, c] if self.horizontal else np.c_[c, a]

    def from_image(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Canonical (a, c) of (N, 2) image pixels."""
        uv = np.asarray(uv, dtype=float)
        return (uv[:, 0], uv[:, 1]) if self.horizontal else (uv[:, 1], uv[:, 0])


def _canonical_box(box, horizontal: bool) -> tuple[float, float, float, float]:
    x1, y1, x2, y2 = (float(v) for v in box)
    return (x1, x2, y1, y2) if horizontal else (y1, y2, x1, x2)  # a0, a1, c0, c1


def _tiles(a0: float, a1: float, tile_px: float) -> np.ndarray:
    n = max(1, int(round((a1 - a0) / tile_px)))
    edges = np.linspace(a0, a1, n + 1)
    return np.c_[edges[:-1], edges[1:]]


def _pick(lines: np.ndarray, a_mid: float, cfg: LineConfig) -> np.ndarray:
    """The two edges among (L, 5) line rows after NMS (longest first)."""
    if cfg.pick == "longest" or len(lines) <= 2:
        return lines[:2]
    long = lines[lines[:, 2] >= cfg.outer_share * lines[0, 2]]
    if len(long) < 2:
        return lines[:2]
    long = long[np.argsort(x_at_rows(long, a_mid), kind="stable")]
    return long[[0, -1]]


def _line(row: np.ndarray) -> Line:
    return Line(*map(float, row))


def box_edges(box, horizontal: bool, score: float = 1.0) -> ArchEdges:
    """The box's own sides as the arch's edges (the ablation without line refinement)."""
    a0, a1, c0, c1 = _canonical_box(box, horizontal)
    tiles = np.array([[a0, a1]])
    return ArchEdges(tuple(float(v) for v in box), horizontal, tiles, [Line(c0, 0.0, 0.0, a0, a1)],
                     [Line(c1, 0.0, 0.0, a0, a1)], np.array([False]), float(score))


def refine_box(image: np.ndarray, box, horizontal: bool | None = None, score: float = 1.0,
               config: LineConfig | None = None, keep_debug: bool = False) -> ArchEdges:
    """The two edges of the arch in ``box`` of ``image`` (grey or BGR uint8).

    ``horizontal`` None: from the box's shape (wider than tall). A tile where LSD finds fewer
    than two usable lines takes its nearest refined neighbour's lines; if none is refined the
    box's sides are used (``refined`` all False).
    """
    cfg = config or LineConfig()
    h_img, w_img = image.shape[:2]
    x1, y1, x2, y2 = (float(v) for v in box)
    if horizontal is None:
        horizontal = (x2 - x1) >= (y2 - y1)
    a0, a1, c0, c1 = _canonical_box(box, horizontal)
    c_max = h_img if horizontal else w_img
    ci0 = int(max(0, np.floor(c0) - cfg.margin_px))
    ci1 = int(min(c_max, np.ceil(c1) + cfg.margin_px))
    tiles = _tiles(a0, a1, cfg.tile_px)
    lo: list[Line | None] = []
    hi: list[Line | None] = []
    debug = []
    veiled = None  # whether dust veils the image: found when a tile first needs it
    for ta0, ta1 in tiles:
        ai0, ai1 = int(max(0, np.floor(ta0))), int(np.ceil(ta1))
        roi = image[ci0:ci1, ai0:ai1] if horizontal else image[ai0:ai1, ci0:ci1]
        if horizontal:  # to the seed's orientation: arch along the rows
            roi = np.swapaxes(roi, 0, 1)
        roi = np.ascontiguousarray(roi)
        a_mid = 0.5 * (ta0 + ta1)
        # a tile whose edges are not found is tried once more contrast-stretched where a veil of
        # dust lies over the image (edges.py)
        for stretch in (False, True) if cfg.stretch_retry else (False,):
            if stretch:
                if veiled is None:
                    veiled = veil(image) >= cfg.stretch_veil
                if not veiled:
                    break
            seg = detect_segments(edge_image(roi, stretch=stretch))
            merged = merge_arrays(line_arrays(seg, cfg.max_tilt, ci0, ai0), cfg.rho_tol, cfg.theta_tol)
            kept = _pick(nms_arrays(merged, cfg.nms_px, a_mid), a_mid, cfg)
            ok = len(kept) == 2 and kept[0, 2] + kept[1, 2] >= cfg.min_cover * (ta1 - ta0)
            if ok:
                kept = kept[np.argsort(x_at_rows(kept, a_mid), kind="stable")]
                x = x_at_rows(kept, a_mid)
                ok = float(x[1] - x[0]) >= cfg.min_width_px
            if ok:
                break
        lo.append(_line(kept[0]) if ok else None)
        hi.append(_line(kept[1]) if ok else None)
        if keep_debug:
            segs = seg.copy()
            segs[:, [0, 2]] += ci0
            segs[:, [1, 3]] += ai0
            debug.append(TileDebug((float(ta0), float(ta1)), segs, [_line(r) for r in merged],
                                   [_line(r) for r in kept]))
    refined = np.array([v is not None for v in lo])
    if not refined.any():
        e = box_edges(box, horizontal, score)
        return ArchEdges(e.box, horizontal, tiles, [e.lo[0]] * len(tiles), [e.hi[0]] * len(tiles),
                         np.zeros(len(tiles), bool), float(score), debug)
    good = np.flatnonzero(refined)
    for k in range(len(tiles)):
        if lo[k] is None:
            j = good[np.argmin(np.abs(good - k))]
            lo[k], hi[k] = lo[j], hi[j]
    return ArchEdges(tuple(float(v) for v in box), horizontal, tiles, lo, hi, refined, float(score), debug)
