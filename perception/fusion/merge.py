"""Captures at several boom poses into one ``SprayArea`` per bay.

Arch planes of every capture (already in one frame, ``base_link``) are grouped by their
position along the mean arch normal: planes closer than ``merge_gap`` are one arch. All
groups share one normal (the arches stand parallel): where the scan placed arches by their
hits (``ArchPlane.hits``, the inner flange's face), the least direction of those hits pooled
over every capture, arch by arch (``_pooled_normal``: each capture sees a piece of the ring,
all of them together its whole span), pooled again, once the offsets are known, from each
observation's hits near its arch's face (``_near_faces``: within the face's half width +
``POOL_SLACK``, twice; rock bumps beside a flange had tilted it); else the weighted mean of the
captures' normals. A
group's offset along it is the weighted median of its observations' (weight: samples; planes
whose depth came from the rock, not the arch, and, in a group the scan placed, planes it did
not, count 5 %); a placed plane's offset is midway between its hits' 2 and 98 % quantiles
(within their densest window of the flange face's width where clutter beside the flange put
hits past its edge, ``_offset``),
moved away from the sensor by 0.42 x the scan's range noise x the tangent of the view's angle
off the arch plane (``_oblique_shift``: oblique views read short toward the sensor). An
end arch no scan placed (seen cut by the image border, placed one spacing beyond by each
capture) goes one merged spacing beyond its placed neighbour (``_beyond_by_spacing``: within
``NEXT_TOL`` of there, or a quarter of the spacing where its every plane took its depth from
the rock); an end
arch off the regular spacing by more than a quarter, whose every plane took its depth from
the rock, is dropped with its bay (``_regular_ends``), as is such an inner arch, or one that
more captures saw a bay across than saw, that cuts one regular gap in two
(``_regular_inside``), and so is an end arch every capture
placed beyond its image's arches (``ArchPlane.beyond``) when fewer than half the captures that
saw its neighbour placed it (``_confirmed_ends``: rough rock standing out one spacing beyond).
A capture whose hits of an arch lie over ``HITS_AGREE`` off the others' (three or more placed
it) is left out of the pooled normal and counts as not placed (``_hits_off``). ``merge_reselected``
builds the areas again from ``reselect_capture``'s selections between the merged planes.
Arches are numbered along the normal (oriented toward +x of the frame), and bay k lies
between arch groups k and k + 1: its points are those of every observation of that bay,
voxel-averaged, and clustered again as each capture's were (``_areas``: a body one view kept as
rock is a small cluster beside the rock the others saw).

Measured on the simulated scenes (shipped detector), the merged planes' largest distance from
the true arch over its whole design line: frontal seeds 11-16 0.2-1.1 cm, inclined seeds 11-16
0.4-1.4 cm, the default scene 1.3 cm, circular 0.3 cm (with each oblique view's offset moved
away from the sensor, ``_oblique_shift``; without it inclined seed 14 read 2.6 cm); with the
mean of the captures' normals and their planes' offsets it was 3.0-6.4 cm (frontal 11-13),
7.4 / 18.2 cm (inclined 11 / 13) and 5.5 cm (default) (bench/perceive.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from perception.area import SprayArea
from perception.fusion.pipeline import CaptureResult, FusionConfig, main_clusters, reselect_capture
from perception.fusion.voxel import plane_normals, voxel_merge

__all__ = ["merge_captures", "merge_reselected", "merged_planes", "select_between_merged"]

ROCK_DEPTH_WEIGHT = 0.05
OFFSET_TAIL = 0.02
POOLED_MIN_HITS = 50
POOLED_MAX_RATIO = 0.1
POOLED_MAX_TURN_DEG = 3.0
NEXT_TOL = 0.1
MAX_END_GAP_DEV = 0.25
MIN_END_CONFIRM = 0.5
HITS_AGREE = 0.06
# hits spanning the flange face's width (the lower quartile of the observations' spans) by more
# than TRIM_EXCESS: only those in its densest window, TRIM_SLACK wider, count
FACE_Q = 0.25
TRIM_EXCESS = 0.02
TRIM_SLACK = 0.01
OBLIQUE_SHIFT = 0.42
MAX_OBLIQUE_SHIFT = 0.03
NOISE_CELL = 0.25
NOISE_MIN = 10
# a capture off on this many arches that others place (and on half those it shares) is off on all
OFF_CAPTURE_MIN = 2
# the pooled normal taken again from the hits near each arch's face (``merge_captures``)
POOL_SLACK = 0.05
POOL_PASSES = 2
SUSPECT_WEIGHT = 1e-3  # its planes count only where nothing else sees the arch
# a spray area's normals: the rock's plane over 3 sigma_ref of the default footprint
AREA_NORMAL_RADIUS = 0.45


def merge_captures(results: Sequence[CaptureResult], merge_gap: float = 0.3, voxel: float = 0.05,
                   d_th: float | None = None, min_cluster_share: float | None = None
                   ) -> tuple[list[SprayArea], str | None]:
    """(areas ordered by bay id, reason when there are none).

    d_th, min_cluster_share: the seed's clustering run again on each merged bay (``_areas``;
    default ``FusionConfig``'s).
    """
    obs = [(r, j, p) for r, res in enumerate(results) for j, p in enumerate(res.planes) if p is not None
           and (p.hits is not None or any(j in (b.left, b.right) for b in res.bays))]
    if not obs:
        reasons = [res.reason for res in results if res.reason]
        return [], "; ".join(reasons) if reasons else "no capture"
    frames = {res.frame for res in results}
    frame = results[0].frame
    if len(frames) > 1:
        raise ValueError(f"captures in different frames: {sorted(frames)}")
    ref = max(obs, key=lambda o: o[2].samples)[2].normal.copy()
    if ref[0] < 0:
        ref = -ref
    w_all = np.array([p.samples * (1.0 if p.from_arch else ROCK_DEPTH_WEIGHT) for _, _, p in obs])
    n_all = np.array([p.normal if p.normal @ ref >= 0 else -p.normal for _, _, p in obs])
    n_mean = (w_all[:, None] * n_all).sum(axis=0)
    n_mean /= np.linalg.norm(n_mean)  # arches stand parallel: one normal for all
    n_mean0 = n_mean  # the captures' own: how far a pooled normal may turn from it
    s_all = np.array([n_mean @ p.centre for _, _, p in obs])
    order = np.argsort(s_all)
    group = np.empty(len(obs), dtype=int)
    g = 0
    for k, o in enumerate(order):
        if k and s_all[o] - s_all[order[k - 1]] > merge_gap:
            g += 1
        group[o] = g
    members = [[(r, p) for (r, _, p), gk in zip(obs, group, strict=True) if gk == gi] for gi in range(g + 1)]
    n_fit = _pooled_normal(members, n_mean)
    placed = np.array([p.hits is not None for _, _, p in obs])
    noise = None if n_fit is None else _range_noise([p for _, _, p in obs], n_fit)
    width = None if n_fit is None else _face_width([p for _, _, p in obs], n_fit)
    if n_fit is not None:
        # A capture whose hits of an arch lie off the other captures' (rock bumps at grazing
        # angles taken for the arch: inclined seed 16's crown view, 22 cm) tilts the pooled
        # normal: it is left out of it, and its plane counts as one the scan did not place.
        off = _hits_off(obs, group, placed, n_fit, noise)
        suspect = _off_captures(obs, group, placed, off)
        off |= suspect & placed
        if off.any():
            placed &= ~off
            skip = {id(p) for (_, _, p), o in zip(obs, off, strict=True) if o}
            n_again = _pooled_normal(members, n_mean, skip)
            n_fit = n_fit if n_again is None else n_again
    placed_g = [bool(placed[group == gi].any()) for gi in range(g + 1)]

    def group_offsets(s: np.ndarray) -> np.ndarray:
        return np.array([_weighted_median(s[group == gi], w_all[group == gi]) for gi in range(g + 1)])

    if n_fit is not None:
        n_mean = n_fit
        s_all = np.array([_offset(p, n_mean, noise, width) for _, _, p in obs])
        # where the scan placed an arch by its hits, other observations of it count little
        w_all = np.where(placed | ~np.array(placed_g)[group], w_all, w_all * ROCK_DEPTH_WEIGHT)
        w_all = np.where(suspect, w_all * SUSPECT_WEIGHT, w_all)
    offsets = group_offsets(s_all)
    if n_fit is not None and width is not None:
        # Rock bumps and clutter beside a flange that passed the hit band tilt the pooled normal
        # (large_overbreak seed 6: 9.4 cm at an arch's crown). Pooled again from each placed
        # observation's hits within the face's half width + POOL_SLACK of its arch's offset,
        # twice (the first pass moves the offsets the second cuts about).
        not_placed = {id(p) for (_, _, p), pl in zip(obs, placed, strict=True) if not pl}
        for _ in range(POOL_PASSES):
            n_near = _pooled_normal(_near_faces(members, n_mean, offsets, 0.5 * width + POOL_SLACK, not_placed),
                                    n_mean0)
            if n_near is None:
                break
            n_mean = n_near
            offsets = group_offsets(np.array([_offset(p, n_mean, noise, width) for _, _, p in obs]))
    weak = [not any(p.from_arch for _, p in m) for m in members]
    if n_fit is not None:
        offsets = _beyond_by_spacing(offsets, placed_g, weak)
    beyond = [all(p.beyond for _, p in m) for m in members]
    seen_by = [{r for r, _ in m} for m in members]
    # captures whose bay spans a group: their arches on either side of it, none at it (rock there)
    group_of = {(r, j): int(group[k]) for k, (r, j, _) in enumerate(obs)}
    spanned_by = [set() for _ in members]
    for r, res in enumerate(results):
        for b in res.bays:
            gl, gr = group_of.get((r, b.left)), group_of.get((r, b.right))
            if gl is not None and gr is not None and abs(gr - gl) == 2:
                spanned_by[min(gl, gr) + 1].add(r)
    doubtful = [w or len(sp) > len(sb) for w, sp, sb in zip(weak, spanned_by, seen_by, strict=True)]
    inner = [i for i, ok in enumerate(_regular_inside(offsets, doubtful, weak)) if ok]
    ends_ok = [a and b for a, b in zip(_regular_ends(offsets[inner], [weak[i] for i in inner]),
                                       _confirmed_ends([seen_by[i] for i in inner], [beyond[i] for i in inner]),
                                       strict=True)]
    keep_g = [False] * len(offsets)
    for i, ok in zip(inner, ends_ok, strict=True):
        keep_g[i] = ok
    # the arches kept, numbered again from the first; a capture's bay across a dropped inner arch
    # is then one between adjacent arches again
    renum = np.cumsum(keep_g) - 1
    planes = [np.r_[n_mean, -t] for t, kept in zip(offsets, keep_g, strict=True) if kept]
    where = {(r, j): int(renum[group[k]]) for k, (r, j, _) in enumerate(obs) if keep_g[group[k]]}
    bays: dict[int, list] = {}
    for r, res in enumerate(results):
        for b in res.bays:
            gl, gr = where.get((r, b.left)), where.get((r, b.right))
            if gl is None or gr is None or abs(gr - gl) != 1:
                continue
            bays.setdefault(min(gl, gr), []).append(b)
    areas = _areas(bays, planes, frame, voxel, d_th=d_th, min_cluster_share=min_cluster_share)
    reason = None if areas else "arch planes found, but no bay between two adjacent ones"
    return areas, reason


def select_between_merged(results: Sequence[CaptureResult], scans: Sequence[tuple[np.ndarray, np.ndarray]],
                          areas: Sequence[SprayArea], calib, config: FusionConfig | None = None,
                          progress=None) -> tuple[list[CaptureResult], list[SprayArea]]:
    """Every capture's bays selected again between the planes of the merged ``areas``, and the areas of those.

    scans: per capture its (points in ``lidar``, ``T_frame_lidar``). Returns the captures'
    second selections (``reselect_capture``) and the areas built from them (``merge_reselected``;
    empty where no scan shows a bay between the merged planes). progress: as ``perceive_folder``'s
    (``progress(iterable, total, label)``), wrapped around the captures.
    """
    planes = merged_planes(areas)
    pairs = list(zip(scans, results, strict=True))
    if progress is not None:
        pairs = progress(pairs, len(pairs), "between merged planes")
    again = [reselect_capture(P, r, planes, calib, T_frame_lidar=T, config=config) for (P, T), r in pairs]
    cfg = config or FusionConfig()
    return again, merge_reselected(again, planes, voxel=cfg.voxel, d_th=cfg.d_th,
                                   min_cluster_share=cfg.min_cluster_share)[0]


def merge_reselected(results: Sequence[CaptureResult], planes: np.ndarray, voxel: float = 0.05,
                     d_th: float | None = None, min_cluster_share: float | None = None
                     ) -> tuple[list[SprayArea], str | None]:
    """Areas from captures whose bays were selected again between the merged ``planes`` (K, 4).

    ``results`` are ``reselect_capture``'s: bay k of each lies between planes k and k + 1.
    d_th, min_cluster_share: as ``merge_captures``'.
    """
    bays: dict[int, list] = {}
    for res in results:
        for b in res.bays:
            bays.setdefault(b.left, []).append(b)
    frame = results[0].frame if results else "base_link"
    areas = _areas(bays, [np.asarray(p, dtype=float) for p in planes], frame, voxel, d_th=d_th,
                   min_cluster_share=min_cluster_share)
    return areas, None if areas else "no capture's scan shows a bay between the merged arch planes"


def merged_planes(areas: Sequence[SprayArea]) -> np.ndarray:
    """(K, 4) the arch planes of merged areas by arch number (bay k between rows k and k + 1; NaN: unknown)."""
    rows: dict[int, np.ndarray] = {}
    for a in areas:
        rows[a.id], rows[a.id + 1] = a.arch_planes[0], a.arch_planes[1]
    out = np.full((max(rows) + 1 if rows else 0, 4), np.nan)
    for k, r in rows.items():
        out[k] = r
    return out


def _areas(bays: dict[int, list], planes: list, frame: str, voxel: float,
           normal_radius: float | None = None, d_th: float | None = None,
           min_cluster_share: float | None = None) -> list[SprayArea]:
    """One area per bay k: its observations' points voxel-averaged, between planes k and k + 1.

    The seed's clustering (``d_th``, ``min_cluster_share``: ``FusionConfig``'s by default) runs
    again on the merged points: a body standing clear of the rock that one capture kept as its
    bay's (the rock behind it hidden there, so its cluster was large among what that capture
    saw) is a small cluster beside the rock every capture saw. On the dusty scene's seeds 4, 7
    and 8 the ventilation duct came into a bay so (107-522 points, each cluster all duct), and
    the planner's profile followed it (seed 7: 26.8 m against 21.7); the rock's own clusters
    (a bay cut in two by the duct's shadow) held 33-100 % of the largest.

    Normals: each point's plane over every bay's points within ``normal_radius`` [m]
    (``plane_normals``; default ``AREA_NORMAL_RADIUS``; 0: the voxels' mean normals of the
    captures).
    """
    normal_radius = AREA_NORMAL_RADIUS if normal_radius is None else normal_radius
    d_th = FusionConfig.d_th if d_th is None else d_th
    share = FusionConfig.min_cluster_share if min_cluster_share is None else min_cluster_share
    merged = {}
    for k in sorted(bays):
        P = np.concatenate([b.points for b in bays[k]])
        N = np.concatenate([b.normals for b in bays[k]])
        P, N = voxel_merge(P, N, voxel)
        ok = np.linalg.norm(N, axis=1) > 0.5  # normals that contradict each other: not one surface
        ok &= main_clusters(P, d_th, share)[0]
        merged[k] = (P[ok], N[ok])
    if normal_radius and merged:
        # every bay's normals again from all the bays' points (a bay's plane at its edge takes
        # the rock beyond its arch too), over the scale of a footprint
        sizes = np.cumsum([len(P) for P, _ in merged.values()])[:-1]
        refit = plane_normals(np.concatenate([P for P, _ in merged.values()]),
                              np.concatenate([N for _, N in merged.values()]), normal_radius)
        merged = {k: (P, Nk) for (k, (P, _)), Nk in zip(merged.items(), np.split(refit, sizes), strict=True)}
    areas = []
    for k, (P, N) in merged.items():
        bs = bays[k]
        w = np.array([len(b.raw_index) for b in bs], dtype=float)
        score = float(np.average([b.score for b in bs], weights=w))
        pl, pr = planes[k], planes[k + 1]
        # x of each plane where it passes the bay (at the bay's mean y, z): a plane tilted by
        # a fraction of a degree would put its x at the base_link axis centimetres away
        yz = P.mean(axis=0)[1:]
        xs = [-(p[3] + p[1:3] @ yz) / p[0] if abs(p[0]) > 1e-9 else -p[3] for p in (pl, pr)]
        if not xs[0] < xs[1] or len(P) < 3:
            continue
        areas.append(SprayArea(k, P, N, (xs[0], xs[1]), np.array([pl, pr]), score, frame))
    return areas


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The weighted median of ``x`` (midway where the weight splits exactly in two)."""
    o = np.argsort(x)
    x, c = x[o], np.cumsum(w[o])
    half = 0.5 * c[-1]
    k = int(np.searchsorted(c, half))
    if np.isclose(c[k], half) and k + 1 < len(x):
        return float(0.5 * (x[k] + x[k + 1]))
    return float(x[k])


def _hits_off(obs: list, group: np.ndarray, placed: np.ndarray, n: np.ndarray,
              noise: float | None = None) -> np.ndarray:
    """Which observations the scan placed lie more than ``HITS_AGREE`` [m] off their arch's weighted median."""
    s = np.array([_offset(p, n, noise) for _, _, p in obs])
    w = np.array([p.samples for _, _, p in obs], dtype=float)
    off = np.zeros(len(obs), bool)
    for gi in np.unique(group):
        m = (group == gi) & placed
        if m.sum() >= 3:
            off[m] = np.abs(s[m] - _weighted_median(s[m], w[m])) > HITS_AGREE
    return off


def _off_captures(obs: list, group: np.ndarray, placed: np.ndarray, off: np.ndarray) -> np.ndarray:
    """Per observation: whether its capture's hits lie off (``off``) on most arches others place too.

    Such a capture misplaces what it sees (the dusty scene's rescan view up the crown on a 9.7 m
    telescope: all three of its arches 17-22 cm short); where it alone placed an arch by its
    hits (the job's end arch, which the other captures saw beyond their images by rock depth
    only) its plane won the arch (11.86 m for 12.0). It needs ``OFF_CAPTURE_MIN`` arches off,
    and at least half of those it shares.
    """
    caps = np.array([r for r, _, _ in obs])
    shared = np.zeros(len(obs), bool)
    for gi in np.unique(group):
        m = (group == gi) & placed
        if m.sum() >= 3:
            shared |= m
    out = np.zeros(len(obs), bool)
    for r in np.unique(caps):
        m = caps == r
        n_off, n_shared = int((off & m).sum()), int((shared & m).sum())
        if n_off >= OFF_CAPTURE_MIN and n_off >= 0.5 * n_shared:
            out |= m
    return out


def _pooled_normal(members: list[list], n_mean: np.ndarray, skip: set | None = None) -> np.ndarray | None:
    """The arches' common normal from the scan's hits on them, pooled over every capture.

    One capture sees a piece of each arch's ring, whose hits (a slab 0.15 m thick, 0.2 m deep)
    pin the normal only with the rock normals' help, and the rock seen from one side tilts it
    by 0.2-0.8 deg (5 cm at the crown of a 6 m arch). Pooled over the captures, an arch's hits
    span its ring from foot over the crown: the least direction of their scatter is its
    normal. Each arch (group) counts alike (scatter over its trace). None when fewer than
    ``POOLED_MIN_HITS`` hits of any arch are pooled, when the least direction is not clearly
    least (its eigenvalue over the next above ``POOLED_MAX_RATIO``: a straight piece of
    wall), or when it turns more than ``POOLED_MAX_TURN_DEG`` from the captures' mean.
    members: per arch group, its (capture, ArchPlane) observations.
    """
    A = np.zeros((3, 3))
    for m in members:
        H = [p.hits for _, p in m if p.hits is not None and id(p) not in (skip or ())]
        P = np.concatenate(H) if H else np.zeros((0, 3))
        if len(P) < POOLED_MIN_HITS:
            continue
        d = P - P.mean(axis=0)
        S = d.T @ d
        A += S / np.trace(S)
    if not A.any():
        return None
    w, v = np.linalg.eigh(A)
    if w[0] > POOLED_MAX_RATIO * w[1]:
        return None
    n = v[:, 0] if v[:, 0] @ n_mean >= 0 else -v[:, 0]
    if np.degrees(np.arccos(min(1.0, float(n @ n_mean)))) > POOLED_MAX_TURN_DEG:
        return None
    return n


def _near_faces(members: list[list], n: np.ndarray, offsets: np.ndarray, band: float, skip: set) -> list[list]:
    """Per arch group, its observations placed by hits, each with only its hits near the face.

    Near: within ``band`` of the group's offset along n. An observation without hits, left with
    fewer than 10 near ones, or in ``skip`` (ids), is left out.
    """
    out = []
    for m, t in zip(members, offsets, strict=True):
        near = []
        for r, p in m:
            if p.hits is None or id(p) in skip:
                continue
            keep = np.abs(p.hits @ n - t) <= band
            if keep.sum() >= 10:
                near.append((r, replace(p, hits=p.hits[keep])))
        out.append(near)
    return out


def _offset(p, n: np.ndarray, noise: float | None = None, width: float | None = None) -> float:
    """A capture's plane's offset along the common normal n (n . x on it).

    Midway between its hits' ``OFFSET_TAIL`` and 1 - ``OFFSET_TAIL`` quantiles along n (the
    inner flange's face spans the flange's width evenly), moved away from the sensor by
    ``_oblique_shift`` where the scan's range ``noise`` [m] is known; without hits, n . its centre.
    Where those quantiles span more than ``width`` (the arches' flange face as the captures
    see it, ``_face_width``) by over ``TRIM_EXCESS``, only the hits in the window of ``width``
    + ``TRIM_SLACK`` that holds the most of them count (``_densest_window``): something standing
    beside the flange (a cable, a lamp) put hits past its edge.
    """
    if p.hits is not None and len(p.hits) >= 10:
        s = p.hits @ n
        q0, q1 = np.quantile(s, [OFFSET_TAIL, 1 - OFFSET_TAIL])
        if width is not None and q1 - q0 > width + TRIM_EXCESS:
            q0, q1 = np.quantile(_densest_window(s, width + TRIM_SLACK), [OFFSET_TAIL, 1 - OFFSET_TAIL])
        t = 0.5 * (q0 + q1)
        if noise is not None and p.sensor is not None:
            t += _oblique_shift(p.hits, p.sensor, n, noise)
        return float(t)
    return float(n @ p.centre)


def _densest_window(s: np.ndarray, w: float) -> np.ndarray:
    """The values of ``s`` in the window ``w`` wide that holds the most of them (the middle one of equals)."""
    s = np.sort(s)
    end = np.searchsorted(s, s + w, side="right")
    count = end - np.arange(len(s))
    best = np.flatnonzero(count == count.max())
    i = int(best[len(best) // 2])
    return s[i:end[i]]


def _face_width(planes, n: np.ndarray) -> float | None:
    """The lower quartile (``FACE_Q``) of the spans [m] along n of the planes' hits (their ``OFFSET_TAIL`` quantiles).

    The inner flange's face as the rings see it (every arch of a tunnel has the same section);
    a quartile, not the median, since the spans that clutter beside a flange widened are many
    in a cluttered heading (dusty seed 3: 5 of 15, 19-22 cm against 14-16). None without hits.
    """
    spans = [float(np.subtract(*np.quantile(p.hits @ n, [1 - OFFSET_TAIL, OFFSET_TAIL])))
             for p in planes if p.hits is not None and len(p.hits) >= 10]
    return float(np.quantile(spans, FACE_Q)) if spans else None


def _oblique_shift(hits: np.ndarray, sensor: np.ndarray, n: np.ndarray, noise: float) -> float:
    """How far [m] along n an obliquely seen arch's hits read short toward the sensor, with the sign to undo it.

    Seen at an angle off its plane, an arch's hits lean toward the sensor: the flange's near
    side face (its plate's edge) is seen, the far one is not, and of the face's points those
    that the range noise pushed away from the sensor, which also moves them along n away from
    it, more often fall out of the hit band (``ScanConfig.hit_band``; docs/fusion.md, eighth
    session). Measured on simulated scans (80 observations of inclined seeds 11-13 with 1.5, 3
    and 4.5 cm of range noise, the noise as ``_range_noise`` reads it): the offset reads
    ``OBLIQUE_SHIFT`` x noise x k short, k the tangent of the rays' median angle off the arch
    plane (0.42; the observations' scatter about it 0.43 cm, 0.58 about no shift; a noise-free
    scan reads 0.1-0.25 cm short at any k). At most ``MAX_OBLIQUE_SHIFT``.
    """
    ray = hits - sensor
    c = (ray @ n) / np.linalg.norm(ray, axis=1)
    k = float(np.median(np.abs(c) / np.sqrt(np.maximum(1.0 - c * c, 1e-9))))
    side = 1.0 if float(n @ hits.mean(axis=0) - n @ sensor) >= 0 else -1.0
    return side * min(OBLIQUE_SHIFT * noise * k, MAX_OBLIQUE_SHIFT)


def _range_noise(planes, n: np.ndarray) -> float | None:
    """The scan's range noise std [m] seen on the arches' inner flange faces (None without hits).

    Per plane with hits, within the arch plane: the hits ordered along the ring (by angle about
    the circle through them, or along their main axis where they lie nearly straight), cut into
    pieces ``NOISE_CELL`` long (at least ``NOISE_MIN`` hits each), the face's scatter across each
    piece's line (median absolute deviation, so the web's and side faces' deeper hits do not
    count) over the rays' median cosine to that line's normal; the hits-weighted median over the
    planes.
    """
    b1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(n, b1)
    est, wts = [], []
    for p in planes:
        if p.hits is None or p.sensor is None or len(p.hits) < 2 * NOISE_MIN:
            continue
        H = p.hits
        X = np.c_[H @ b1, H @ b2]
        s = _along_ring(X)
        piece = np.floor((s - s.min()) / NOISE_CELL).astype(int)
        ray = (H - p.sensor) / np.linalg.norm(H - p.sensor, axis=1)[:, None]
        res, cos = [], []
        for c in np.flatnonzero(np.bincount(piece) >= NOISE_MIN):
            m = piece == c
            d = X[m] - X[m].mean(axis=0)
            e = np.linalg.eigh(d.T @ d)[1][:, 0]  # across the piece's line
            r = d @ e
            res.append((r - np.median(r)) * np.sqrt(len(r) / (len(r) - 2.0)))  # the line took two degrees
            cos.append(np.abs(ray[m] @ (e[0] * b1 + e[1] * b2)))
        if not res:
            continue
        c_med = float(np.median(np.concatenate(cos)))
        if c_med < 0.1:
            continue
        est.append(1.4826 * float(np.median(np.abs(np.concatenate(res)))) / c_med)
        wts.append(len(H))
    return _weighted_median(np.array(est), np.array(wts, dtype=float)) if est else None


def _along_ring(X: np.ndarray) -> np.ndarray:
    """(M,) arc length of 2-D points along the ring they lie on.

    About their least-squares circle, or along their main axis where that circle's radius is
    over 50 m (a straight piece of wall).
    """
    A = np.c_[X, np.ones(len(X))]
    D, E, F = np.linalg.lstsq(A, -(X * X).sum(axis=1), rcond=None)[0]
    c = -0.5 * np.array([D, E])
    r2 = float(c @ c - F)
    if 0 < r2 < 50.0**2:
        V = X - c
        m = V.mean(axis=0)
        ang = np.arctan2(V[:, 1] * m[0] - V[:, 0] * m[1], V @ m)  # about the mean direction: no wrap
        return np.sqrt(r2) * ang
    d = X - X.mean(axis=0)
    return d @ np.linalg.eigh(d.T @ d)[1][:, 1]


def _beyond_by_spacing(offsets: np.ndarray, placed: list[bool], weak: list[bool] | None = None) -> np.ndarray:
    """Arches at the ends that no scan placed by its hits, one spacing beyond the placed ones.

    A capture sees the arch beyond its outermost ones cut by the image border and the rings
    only on its near side face; it places that arch one spacing (its own, measured on its
    pieces of arch) beyond. Merged, the spacing of the arches placed by their hits over every
    capture is surer. Kept where the captures put it more than ``NEXT_TOL`` [m] from there
    (not one spacing beyond) or where fewer than two adjacent arches were placed. Where every
    plane of it took its depth from the rock (``weak``: the image's edges at the rock's depth,
    or a next arch on a few hits), the tolerance is a quarter of the spacing
    (``MAX_END_GAP_DEV``, as ``_regular_ends`` drops such an arch beyond it): those planes
    scatter by 0.25 m on rough rock (large_overbreak seed 10: five put its last arch 19 cm
    short, 15 cm from one spacing beyond; placed by the spacing it reads 4.6 cm short).
    """
    idx = [i for i, ok in enumerate(placed) if ok]
    gaps = [offsets[b] - offsets[a] for a, b in zip(idx[:-1], idx[1:], strict=True) if b == a + 1]
    if not gaps:
        return offsets
    spacing = float(np.median(gaps))
    out = offsets.copy()
    for end, nxt in ((idx[-1], idx[-1] + 1), (idx[0], idx[0] - 1)):
        if 0 <= nxt < len(out) and not placed[nxt]:
            t = offsets[end] + np.sign(nxt - end) * spacing
            tol = MAX_END_GAP_DEV * abs(spacing) if weak is not None and weak[nxt] else NEXT_TOL
            if abs(out[nxt] - t) < tol:
                out[nxt] = t
    return out


def _regular_inside(offsets: np.ndarray, doubtful: list[bool], weak: list[bool] | None = None) -> list[bool]:
    """Which arch groups to keep: not an inner arch that splits one regular gap on doubtful evidence.

    An arch between two the scan placed (``weak`` False for both), which is ``doubtful`` (every
    observation took its depth from the rock: an image's box, from a capture whose scan was not
    trusted; or more captures saw a bay across it, rock where it would stand, than saw it), and
    which cuts what would be one regular gap (within ``MAX_END_GAP_DEV`` of the median gap of
    the arches without it) into two that are not, is dropped; the captures' bays across it are
    then bays between adjacent arches again. Measured: the dusty scene's seed 7, one capture's
    box at 9.40 m between arches at 9.02 and 9.99 m that five captures placed by their hits (the
    merge had kept only that capture's bay, 0.6 m of the 1 m bay); the circular scene's seed 2,
    one capture's scan placing an arch at 11.46 m by 153 hits of rock, where five captures saw
    one bay from 10.70 to 11.90 m. It needs three gaps or more without the arch (the median
    must not be the gap in question). ``weak`` defaults to ``doubtful``.
    """
    weak = doubtful if weak is None else weak
    keep = [True] * len(offsets)
    if len(offsets) < 5:
        return keep
    for i in range(1, len(offsets) - 1):
        if not doubtful[i] or weak[i - 1] or weak[i + 1]:
            continue
        rest = np.delete(offsets, i)
        med = float(np.median(np.diff(rest)))
        g1, g2 = offsets[i] - offsets[i - 1], offsets[i + 1] - offsets[i]
        if abs(g1 + g2 - med) <= MAX_END_GAP_DEV * med and min(abs(g1 - med), abs(g2 - med)) > MAX_END_GAP_DEV * med:
            keep[i] = False
    return keep


def _regular_ends(offsets: np.ndarray, weak: list[bool]) -> list[bool]:
    """Which arch groups to keep: not an end arch that breaks the arches' regular spacing on weak evidence.

    Arches stand at a regular spacing. An arch at either end whose gap to its neighbour differs
    from the median gap by more than ``MAX_END_GAP_DEV`` of it, and whose every observation has
    its depth from the rock, not from the arch (``from_arch`` False: an image's box on rock, its
    plane from the edges at the rock's depth), is dropped with its bay (measured: inclined seed
    14, one capture's such arch 1.39 m past the last, 10 samples, a bay of rock 1.4 m long). It
    needs three gaps or more (the median must not be the gap itself).
    """
    keep = [True] * len(offsets)
    gaps = np.diff(offsets)
    if len(gaps) < 3:
        return keep
    med = float(np.median(gaps))
    for end, gap in ((0, gaps[0]), (len(offsets) - 1, gaps[-1])):
        if weak[end] and abs(gap - med) > MAX_END_GAP_DEV * med:
            keep[end] = False
    return keep


def _confirmed_ends(seen_by: list[set], beyond: list[bool]) -> list[bool]:
    """Which arch groups to keep: not an end arch placed beyond the images that too few captures confirm.

    A capture places an arch one spacing beyond its outermost where a few hits stand out of the
    rock there (the camera saw that arch cut by its border, ``ArchPlane.beyond``); on rough rock
    the hits can be a bump. An end arch whose every plane is such is kept only if at least
    ``MIN_END_CONFIRM`` of the captures that saw its neighbour placed it too. Measured on the
    simulated scenes: true such arches 4 or 5 of 5 captures (default, frontal seeds 11-15),
    false ones 1 or 2 of 5 (large_overbreak seeds 7, 3, 4; circular seeds 3, 4) and 2 of 9
    (circular's default seed).
    """
    keep = [True] * len(seen_by)
    if len(seen_by) < 3:
        return keep
    for end, nb in ((0, 1), (len(seen_by) - 1, len(seen_by) - 2)):
        if beyond[end] and len(seen_by[end]) < MIN_END_CONFIRM * len(seen_by[nb]):
            keep[end] = False
    return keep
