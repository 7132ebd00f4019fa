"""Arch planes and bays refined in the whole scan, from the image's arches (our step after the seed's).

The image finds the arches and, with the LiDAR points projected between their edges, a first
plane per arch (``pipeline._arch_planes``). The camera sees a part of the profile only, and on
oblique views its curved arch edges are the weak link. The LiDAR's rings, on the other hand,
run round the whole profile, and an arch is a slab of known thickness across the tunnel that
stands out of the rock. So, in the scan's own frame:

1. **Rock reference**: the points between the first planes, away from them by ``exclude`` [m]
   (surely not arch), as 10 cm voxel centroids with PCA normals.
2. **Arch hits**: points within ``slab`` [m] of a plane standing ``min_height`` .. ``max_height``
   out of the nearest rock voxel, along its normal (the inner flange and web stand 0.15-0.25 m
   out; rock noise a few cm).
3. **Normal**: one for all arches (they stand parallel): the least eigenvector of the scatter of
   each arch's hits about their mean (a thin slab across the tunnel) plus that of the rock
   normals (all perpendicular to the tunnel axis).
4. **Centre**: midway between the 2 % and 98 % quantiles of the hits along the normal (the
   rings cross the section obliquely and span its width); steps 1-4 run twice.
5. **Next arch**: one spacing (measured between the refined arches) beyond the outermost ones,
   a slab with at least ``min_hits`` hits spread over ``min_extent`` [m] of the profile is an arch
   the camera saw cut by its border, or not at all (the LiDAR sees farther along the tunnel).
6. **Bays**: every scan point between two adjacent planes, clear of each arch's measured half
   width by ``margin`` [m]: the bay's rock over the whole profile the rings cover, foot to foot
   and over the crown; clutter and the floor are left to the clustering and the normal filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.fusion.arch_plane import ArchPlane

__all__ = ["ScanArches", "ScanConfig", "scan_arches"]


@dataclass(frozen=True)
class ScanConfig:
    """Parameters of the refinement in the scan (metres).

    exclude: rock reference points keep this far from the first planes; slab: arch hits are
    searched this far either side of a plane; min_height, max_height: an arch hit stands this
    far out of the rock; rock_voxel: voxel of the rock reference; min_hits: fewer hits: the
    first plane is kept (``next arch``: no arch); min_extent: the hits of a next arch must span
    this much across the tunnel (clutter is compact, an arch runs round the profile); margin:
    bay points keep this far from an arch's measured half width (range noise); max_half_width:
    a measured half width is clamped to this; rounds: refinement rounds; snap: an image plane
    moves to the scan's arch peak nearest to it within this [m]; max_axis_deg: the scan's
    tunnel axis is used where it is within this of the image planes' normal; rock_height:
    within an arch's half width + margin, points standing less than this out of the rock
    reference are the bay's rock (seen beside and under the flange); next_reach: a next arch's
    hits may stand this far from the nearest rock reference (the rings reach it at grazing
    angles, beyond the rock they see); min_confirm: a next arch with fewer than ``min_hits``
    but at least this many hits is placed one measured spacing beyond (hits negative);
    max_spacing_dev: refined arches whose gaps differ from their median by more than this
    share are not trusted: the capture keeps the image's result.
    """

    exclude: float = 0.22
    slab: float = 0.3
    min_height: float = 0.07
    max_height: float = 0.45
    rock_voxel: float = 0.1
    min_hits: int = 15
    min_extent: float = 1.0
    margin: float = 0.03
    max_half_width: float = 0.15
    rounds: int = 2
    rock_height: float = 0.04
    next_reach: float = 1.0
    min_confirm: int = 5
    max_spacing_dev: float = 0.1
    snap: float = 0.45
    max_axis_deg: float = 15.0


@dataclass(frozen=True)
class ScanArches:
    """What the scan gave.

    offsets: per arch (image order, then next arches) its centre offset t along ``normal``
    (n . p = t) or NaN; half_width [m]; hits: number of arch hits (negative: a next arch placed
    by the spacing, its hits only confirming it); next_arches: how many
    arches were added beyond the image's; bays: (left, right, scan indices) between
    adjacent arches, indices into the scan.
    """

    normal: np.ndarray
    offsets: np.ndarray
    half_width: np.ndarray
    hits: np.ndarray
    next_arches: int
    bays: list[tuple[int, int, np.ndarray]]

    def plane(self, k: int, points: np.ndarray) -> ArchPlane | None:
        """Arch k's plane, its centre the mean of the scan points near it (None if unknown)."""
        t = self.offsets[k]
        if not np.isfinite(t):
            return None
        n = self.normal
        P = points[np.abs(points @ n - t) < 0.1]
        mean = P.mean(axis=0) if len(P) else n * t
        return ArchPlane(n.copy(), -float(t), mean + n * (t - mean @ n), abs(int(self.hits[k])), self.hits[k] > 0)


def _normals(P: np.ndarray, k: int) -> np.ndarray:
    from scipy.spatial import cKDTree

    k = min(k, len(P))
    _, idx = cKDTree(P).query(P, k=k)
    nb = P[idx.reshape(len(P), k)]
    d = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", d, d)
    n = np.linalg.eigh(cov)[1][:, :, 0]
    n[np.einsum("ij,ij->i", -P, n) < 0] *= -1  # toward the sensor at the origin
    return n


def _voxel_centroids(P: np.ndarray, size: float) -> np.ndarray:
    g = np.floor(P / size).astype(np.int64)
    g -= g.min(axis=0)
    dims = g.max(axis=0) + 1
    key = (g[:, 0] * dims[1] + g[:, 1]) * dims[2] + g[:, 2]
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    return np.stack([np.bincount(inv, weights=P[:, j]) for j in range(3)], axis=1) / counts[:, None]


def tunnel_axis(points: np.ndarray, guess: np.ndarray, voxel: float = 0.1, sample: int = 1500,
                seed: int = 0) -> np.ndarray:
    """The tunnel axis (unit, oriented like ``guess``): perpendicular to the rock's normals.

    PCA normals of a sample of 10 cm voxel centroids; the least eigenvector of their scatter,
    twice more with the normals far from perpendicular to it left out (the face, arch sides).
    """
    from scipy.spatial import cKDTree

    C = _voxel_centroids(points, voxel)
    if len(C) < 50:
        return guess
    q = C[np.random.default_rng(seed).choice(len(C), min(sample, len(C)), replace=False)]
    _, idx = cKDTree(C).query(q, k=10)
    d = C[idx] - C[idx].mean(axis=1, keepdims=True)
    N = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))[1][:, :, 0]
    a = guess / np.linalg.norm(guess)
    for _ in range(3):
        M = N[np.abs(N @ a) < 0.3]
        if len(M) < 20:
            return guess
        a_new = np.linalg.eigh(M.T @ M)[1][:, 0]
        a = a_new if a_new @ a >= 0 else -a_new
    return a


def arch_peaks(points: np.ndarray, axis: np.ndarray, theta_deg: float = 2.0, t_bin: float = 0.1,
               window: int = 3, min_height: float = 0.09, min_hits: int = 15,
               min_gap: float = 0.5) -> np.ndarray:
    """Offsets t (along ``axis``) of the arches the scan shows, strongest first.

    Points in cylinder coordinates about the sensor's line along the axis: the rock's radius r
    at a fixed angle varies slowly along t, and an arch is a dip of 0.15-0.25 m, 0.15 m long.
    Per (angle, t) cell the largest r; the rock's radius is the median of those over
    +-``window`` cells along t; a point more than ``min_height`` inside it is an arch hit. The
    hits' histogram along t (5 cm bins, smoothed) peaks at the arches; peaks closer than
    ``min_gap`` [m] keep the stronger.
    """
    a = axis / np.linalg.norm(axis)
    e1 = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    t = points @ a
    u, v = points @ e1, points @ e2
    r = np.hypot(u, v)
    th = np.floor((np.degrees(np.arctan2(v, u)) + 180.0) / theta_deg).astype(np.int64)
    ti = np.floor((t - t.min()) / t_bin).astype(np.int64)
    nt = int(ti.max()) + 1
    nth = int(np.ceil(360.0 / theta_deg)) + 1
    M = np.full((nth, nt), -np.inf)
    np.maximum.at(M, (th, ti), r)
    M[~np.isfinite(M)] = np.nan
    pad = np.pad(M, ((0, 0), (window, window)), constant_values=np.nan)
    stack = np.stack([pad[:, k:k + nt] for k in range(2 * window + 1)])
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            E = np.nanmedian(stack, axis=0)
    h = E[th, ti] - r
    hit = h > min_height
    if hit.sum() < min_hits:
        return np.zeros(0)
    hb = 0.05
    tb = np.floor((t[hit] - t.min()) / hb).astype(np.int64)
    hist = np.bincount(tb, minlength=int((t.max() - t.min()) / hb) + 1).astype(float)
    sm = np.convolve(hist, np.array([1.0, 2, 3, 2, 1]) / 9, mode="same")
    floor = max(min_hits / 3.0, 3.0 * float(np.median(sm[sm > 0])) if (sm > 0).any() else 0.0)
    cand = np.flatnonzero((sm >= floor) & (sm >= np.r_[sm[1:], 0]) & (sm >= np.r_[0, sm[:-1]]))
    cand = cand[np.argsort(-sm[cand])]
    peaks: list[int] = []
    for c in cand:
        if all(abs(c - p) * hb >= min_gap for p in peaks):
            peaks.append(int(c))
    return np.array([t.min() + (p + 0.5) * hb for p in peaks])


def scan_arches(points: np.ndarray, planes: list[ArchPlane | None], pairs: list[tuple[int, int]],
                cfg: ScanConfig | None = None) -> ScanArches | None:
    """Refine the arch planes of one capture in its scan and select each bay's points in 3-D.

    points: (N, 3) the scan [m] (any frame, sensor at the origin); planes: first planes of the
    image's arches (None where unknown); pairs: (i, j) arches with a bay between them in the
    image. None where fewer than two arches have a first plane.
    """
    from scipy.spatial import cKDTree

    cfg = cfg or ScanConfig()
    pts = np.asarray(points, dtype=float)
    known = [k for k, p in enumerate(planes) if p is not None]
    if len(known) < 2 or not pairs:
        return None
    ref = max((planes[k] for k in known), key=lambda p: p.samples).normal
    n = np.zeros(3)
    for k in known:
        nk = planes[k].normal
        n += nk if nk @ ref >= 0 else -nk
    n /= np.linalg.norm(n)
    t_arch = np.full(len(planes), np.nan)
    for k in known:
        p = planes[k]
        t_arch[k] = -p.d if p.normal @ n >= 0 else p.d
    # the image's planes may be decimetres off on oblique views: snap each to the nearest arch
    # the scan shows along the scan's own tunnel axis
    n_scan = tunnel_axis(pts, n)
    if n_scan @ n > np.cos(np.radians(cfg.max_axis_deg)):
        peaks = arch_peaks(pts, n_scan)
        c_known = np.array([planes[k].centre for k in known])
        n = n_scan
        t_arch[known] = c_known @ n
        if len(peaks):
            for k in known:
                j = int(np.argmin(np.abs(peaks - t_arch[k])))
                if abs(peaks[j] - t_arch[k]) < cfg.snap:
                    t_arch[k] = peaks[j]
    half = np.full(len(planes), np.nan)
    hits = np.zeros(len(planes), dtype=int)
    spacing = np.nan
    n_next = 0
    for rnd in range(cfg.rounds + 1):
        t = pts @ n
        order = [k for k in np.argsort(t_arch) if np.isfinite(t_arch[k])]
        if len(order) >= 2:
            gaps = np.diff(t_arch[order])
            spacing = float(np.median(gaps))
        # rock reference: between adjacent arches, and one spacing beyond the outermost ones
        lo_t = t_arch[order[0]] - (spacing if rnd == cfg.rounds else 0.0)
        hi_t = t_arch[order[-1]] + (spacing if rnd == cfg.rounds else 0.0)
        ref_m = (t > lo_t) & (t < hi_t)
        for k in order:
            ref_m &= np.abs(t - t_arch[k]) > cfg.exclude
        if ref_m.sum() < 30:
            return None
        C = _voxel_centroids(pts[ref_m], cfg.rock_voxel)
        if len(C) < 10:
            return None
        NC = _normals(C, 10)
        tree = cKDTree(C)

        def hits_near(tc: float, reach: float = cfg.max_height + cfg.rock_voxel, t=t, tree=tree, C=C,
                      NC=NC) -> np.ndarray:
            sel = np.flatnonzero(np.abs(t - tc) < cfg.slab)
            if not len(sel):
                return sel
            dist, nn = tree.query(pts[sel], distance_upper_bound=reach)
            ok = np.isfinite(dist)
            sel, nn = sel[ok], nn[ok]
            h = np.einsum("ij,ij->i", pts[sel] - C[nn], NC[nn])
            return sel[(h > cfg.min_height) & (h < cfg.max_height)]

        if rnd == cfg.rounds and len(order) < 3:
            return None  # two arches: no second gap to check the first against
        if rnd == cfg.rounds:
            # the arches of a tunnel stand at a regular spacing: refined offsets that do not are
            # not to be trusted (an oblique view whose first planes snapped to the wrong arch)
            g = np.diff(t_arch[order])
            if np.any(np.abs(g - np.median(g)) > cfg.max_spacing_dev * abs(np.median(g))):
                return None
        if rnd == cfg.rounds:  # the next arches, one spacing beyond, once the known ones are refined
            if not np.isfinite(spacing) or spacing <= 2 * cfg.slab:
                break
            for end, sign in ((order[-1], 1.0), (order[0], -1.0)):
                tc = t_arch[end] + sign * spacing
                sel = hits_near(tc, cfg.next_reach)
                ts = t[sel]
                sel = sel[np.abs(ts - np.median(ts)) < cfg.max_half_width] if len(sel) else sel
                P = pts[sel]
                extent = np.linalg.norm(P.max(axis=0) - P.min(axis=0)) if len(P) else 0.0
                if len(sel) >= cfg.min_hits and extent >= cfg.min_extent:
                    q0, q1 = np.quantile(t[sel], [0.02, 0.98])
                    t_new, hw_new = 0.5 * (q0 + q1), min(0.5 * (q1 - q0), cfg.max_half_width)
                elif len(sel) >= cfg.min_confirm:
                    # a few hits (the rings graze its side face): the arch is there; its plane
                    # one measured spacing beyond (arches stand at a regular spacing)
                    t_new, hw_new = tc, np.nan
                else:
                    continue
                t_arch = np.r_[t_arch, t_new]
                half = np.r_[half, hw_new]
                hits = np.r_[hits, -len(sel) if np.isnan(hw_new) else len(sel)]
                pairs = [*pairs, (end, len(t_arch) - 1) if sign > 0 else (len(t_arch) - 1, end)]
                n_next += 1
            break
        scat, found = [], {}
        for k in order:
            sel = hits_near(t_arch[k])
            if len(sel) >= cfg.min_hits:
                ts = t[sel]
                sel = sel[np.abs(ts - np.median(ts)) < cfg.max_half_width]
            if len(sel) < cfg.min_hits:
                continue
            found[k] = sel
            P = pts[sel]
            d = P - P.mean(axis=0)
            s = d.T @ d
            scat.append(s / np.trace(s))
        if not found:
            return None
        A = sum(scat) / len(scat) + NC.T @ NC / len(NC)
        n_new = np.linalg.eigh(A)[1][:, 0]
        n = n_new if n_new @ n >= 0 else -n_new
        t = pts @ n
        for k, sel in found.items():
            q0, q1 = np.quantile(t[sel], [0.02, 0.98])
            t_arch[k] = 0.5 * (q0 + q1)
            half[k] = min(0.5 * (q1 - q0), cfg.max_half_width)
            hits[k] = len(sel)
        for k in order:  # arches without hits: their first plane's offset along the new normal
            if k not in found and planes[k] is not None:
                t_arch[k] = float(planes[k].centre @ n)
    t = pts @ n
    hw = np.where(np.isfinite(half), half, np.nanmedian(half) if np.isfinite(half).any() else 0.075)
    # next to an arch, the rock the rings see beside and under its flanges is the bay's too:
    # points there that do not stand out of the rock reference (the last round's)
    near = np.zeros(len(pts), bool)
    for k in range(len(t_arch)):
        if np.isfinite(t_arch[k]):
            near |= np.abs(t - t_arch[k]) < hw[k] + cfg.margin
    low = np.zeros(len(pts), bool)
    sel = np.flatnonzero(near)
    if len(sel):
        dist, nn = tree.query(pts[sel], distance_upper_bound=cfg.max_height + cfg.rock_voxel)
        ok = np.isfinite(dist)
        h = np.full(len(sel), np.inf)
        h[ok] = np.einsum("ij,ij->i", pts[sel[ok]] - C[nn[ok]], NC[nn[ok]])
        low[sel] = h < cfg.rock_height
    bays = []
    for i, j in pairs:
        if not (np.isfinite(t_arch[i]) and np.isfinite(t_arch[j])):
            continue
        a, b = (i, j) if t_arch[i] < t_arch[j] else (j, i)
        if t_arch[b] - t_arch[a] <= hw[a] + hw[b] + 2 * cfg.margin:
            continue
        m = (t > t_arch[a]) & (t < t_arch[b]) & (~near | low)
        bays.append((i, j, np.flatnonzero(m)))
    return ScanArches(n, t_arch, hw, hits, n_next, bays)
