"""Arch planes and bays refined in the whole scan, from the image's arches (our step after the seed's).

The image finds the arches and, with the LiDAR points projected between their edges, a first
plane per arch (``pipeline._arch_planes``). The camera sees a part of the profile only; the
LiDAR's rings run round all of it, and an arch is a slab of known thickness across the tunnel
that stands out of the rock. So, in the scan's own frame, on one 5 cm voxel grid of the scan
(built once; every step below works on its centroids, and a bay's points are the scan points
of its voxels):

1. **Rock reference**: the voxels farther than ``exclude`` [m] from every first plane (surely not
   arch), within one spacing beyond the outermost arches, as ``rock_voxel`` centroids with PCA
   normals of their ``rock_k`` nearest (one Kd-tree, closed-form 3x3 eigenvectors). A voxel of
   the reference takes its own coarse voxel as its rock; every other voxel (near an arch) the
   nearest coarse voxel, one tree query for all. Height: along that rock normal.
2. **Arch hits**: voxels within ``slab`` [m] of a plane standing ``min_height`` .. ``max_height``
   out of their rock (the inner flange and web stand 0.15-0.25 m out; rock noise a few cm).
3. **Normal**: one for all arches (they stand parallel): the least eigenvector of the scatter of
   each arch's hits about their mean (a thin slab across the tunnel) plus that of the rock
   normals (all perpendicular to the tunnel axis). **Centre**: midway between the 2 % and 98 %
   quantiles of the hits along the normal (the rings cross the section obliquely and span its
   width); twice.
4. **Support** (``reject_unsupported``): a detected arch is steel only where the scan shows a
   slab standing out of the rock at its plane. One with fewer than ``min_support`` hits there
   while the rings see ``min_rock`` or more voxels of rock flush with the reference (so the
   scan did look) is a false detection; on oblique views, where the detector makes them, so is
   one whose hits lie farther than ``agree`` off its first plane (the scan contradicts it).
   Such arches are dropped with their bays (a bay the false arch split in the image is bounded
   by its two true neighbours again), also from the image's selection when the scan is not
   trusted otherwise. Frontal views keep the rule below for ``agree``.
5. **Trust**: the scan's plane is used only where it confirms the image's: every remaining
   refined arch within ``agree`` [m] of its first plane (about a flange width; a first plane
   farther off may be on the wrong arch, and the scan would then be searched in the wrong
   place), the normal within ``max_tilt_deg``, and with three or more arches their gaps
   regular. Otherwise the capture keeps the image's selection.
6. **Next arch** (frontal views only: the camera axis within ``frontal_deg`` of the arch plane;
   an oblique view sees rock at grazing angles, whose bumps look like hits): one spacing beyond
   the outermost arches, ``min_confirm`` hits centred within ``next_tol`` of there confirm an
   arch the camera saw cut by its border; the rings see its near side face only, so it is
   placed one measured spacing beyond (its side face would put it half a flange short). The
   arches are one shape along the tunnel: seen about the sensor across the arches' normal, the
   innermost hits of a next arch lie where those of the capture's placed arches lie, sector by
   sector; rough rock standing out one spacing beyond lies behind them, by about the arches'
   depth. Where the two share ``next_profile_deg`` of sectors or more and the candidate's
   innermost hits lie more than ``next_behind`` behind (median over the sectors), it is rock.
7. **Bays**: every voxel between two adjacent planes, clear of each arch's measured half width
   by ``margin`` [m] (or, beside and under a flange, not standing ``rock_height`` out of the
   rock): the bay's rock over the whole profile the rings cover, foot to foot. The floor (rock
   normal facing ``up``) is dropped (slivers of flange and web are not between the planes); the
   seed's Euclidean clustering (d_th) runs on the bay's coarse rock voxels. Normals: the rock
   reference's, except beside the floor: there the wall's cells are fitted again on their
   nearest cells that are not floor (``_without_floor``; the floor tilted them 25-40 deg up).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from perception.fusion.arch_plane import ArchPlane
from perception.fusion.clustering import euclidean_clusters

__all__ = ["ScanArches", "ScanConfig", "least_eigvec", "pca_normals", "scan_arches", "voxel_grid"]


@dataclass(frozen=True)
class ScanConfig:
    """Parameters of the refinement in the scan (metres).

    exclude: rock reference voxels keep this far from the first planes; slab: arch hits are
    searched this far either side of a plane; min_height, max_height: an arch hit stands this
    far out of the rock; rock_voxel: voxel of the rock reference; rock_k: neighbours of a rock
    normal; min_hits: fewer hit voxels: the first plane is kept; margin: bay points keep this far from an arch's
    measured half width (range noise); max_half_width: a measured half width is clamped to this;
    rounds: refinement rounds; agree: a refined arch farther than this from its first plane
    makes the capture keep the image's result; max_tilt_deg: likewise for the normal;
    rock_height: within an arch's half width + margin, voxels standing less than this out of
    the rock are the bay's rock (seen beside and under the flange); reach: a voxel's rock is
    the nearest coarse rock voxel within this (a next arch's hits stand far from the rock the
    rings see, at grazing angles); min_confirm: a next arch needs this many hits (it is placed
    one measured spacing beyond; its hits, negative, only confirm it);
    max_spacing_dev: refined arches whose gaps differ from their median by more than this share
    are not trusted; frontal_deg: next arches are searched only where the camera axis is within
    this of the arch plane; max_spread: on other views, where an arch is placed by its hits
    standing within ``hit_band`` of their 95 % height (its inner flange's face), an arch whose
    such hits spread more than this either side of their centre keeps its first plane (rock at
    grazing angles among its hits); next_tol: the hits of a next arch have their median within this of one spacing
    beyond (rock bumps at the edge of the reference do not); reject_unsupported, min_support,
    min_rock: the support check of step 4 (hits at a first plane, and voxels of flush rock
    within ``slab`` of it; true arches show 50-650 hits in the simulated inclined scenes, the
    detector's false ones 5-22); hit_band: the scan points kept with each arch's plane
    (``ArchPlane.hits``, for ``merge_captures``) are those of hit voxels standing within this
    of the hits' 95 % height: the inner flange's face; min_axis_angle_deg: a bay's rock cell beside
    the floor whose normal lies within this of the arches' normal (the tunnel axis) is left out:
    it faces along the tunnel, not the nozzle; next_sector_deg, next_profile_deg, next_behind:
    the profile test of step 6 (sectors about the sensor). Measured over the 134 next arches the
    scan accepted without it in 27 simulated capture folders (large_overbreak seeds 1-10,
    frontal 1-5, dusty 3-9, circular 1-5): of the 31 false ones sharing 45 deg of sectors, 30
    lay 0.12-0.44 m behind, one 0.01 m; of the 53 true ones 51 within 0.065 m, two 0.18 and
    0.23 m (the arch nearest the second sweep's captures, which others place by its hits).
    """

    exclude: float = 0.25
    slab: float = 0.3
    min_height: float = 0.07
    max_height: float = 0.45
    rock_voxel: float = 0.15
    rock_k: int = 16
    min_hits: int = 15
    margin: float = 0.03
    max_half_width: float = 0.15
    max_spread: float = 0.125
    rounds: int = 2
    agree: float = 0.15
    max_tilt_deg: float = 15.0
    rock_height: float = 0.04
    reach: float = 1.0
    min_confirm: int = 5
    max_spacing_dev: float = 0.1
    frontal_deg: float = 20.0
    next_tol: float = 0.1
    reject_unsupported: bool = True
    min_rock: int = 100
    min_support: int = 30
    hit_band: float = 0.12
    min_axis_angle_deg: float = 20.0
    next_sector_deg: float = 3.0
    next_profile_deg: float = 45.0
    next_behind: float = 0.1


@dataclass(frozen=True)
class ScanArches:
    """What the scan gave.

    normal: the arches' common unit normal; offsets: per arch (image order, then next arches)
    its centre offset t along ``normal`` (n . p = t) or NaN; half_width [m]; hits: number of hit
    voxels (negative: a next arch placed by the spacing, its hits only confirming it);
    next_arches: how many arches were added beyond the image's; bays: (left, right, scan
    indices, candidates, voxel centroids, normals) between adjacent arches; grid: the scan's
    voxel centroids (for ``plane``); samples, from_arch: of each arch's plane (the hits and True
    where the scan placed it by its hits; the first plane's where the scan kept it); grid_offsets:
    ``grid @ normal`` (computed by ``plane`` where not given); rejected: the image's arches the
    scan showed false (no plane, no bays).
    """

    normal: np.ndarray
    offsets: np.ndarray
    half_width: np.ndarray
    hits: np.ndarray
    next_arches: int
    bays: list[tuple[int, int, np.ndarray, int, np.ndarray, np.ndarray]]
    grid: np.ndarray
    samples: np.ndarray
    from_arch: np.ndarray
    grid_offsets: np.ndarray | None = None
    rejected: tuple[int, ...] = ()
    hit_points: dict | None = None

    def plane(self, k: int) -> ArchPlane | None:
        """Arch k's plane, its centre the mean of the scan's voxels near it (None if unknown)."""
        t = self.offsets[k]
        if not np.isfinite(t):
            return None
        n = self.normal
        tg = self.grid @ n if self.grid_offsets is None else self.grid_offsets
        P = self.grid[np.abs(tg - t) < 0.1]
        mean = P.mean(axis=0) if len(P) else n * t
        hp = (self.hit_points or {}).get(k)
        return ArchPlane(n.copy(), -float(t), mean + n * (t - mean @ n), int(self.samples[k]), bool(self.from_arch[k]),
                         None if hp is None else hp.copy(), k >= len(self.offsets) - self.next_arches,
                         None if hp is None else np.zeros(3))  # the scan's frame: the sensor at its origin


def least_eigvec(A: np.ndarray) -> np.ndarray:
    """(M, 3) unit eigenvectors of the least eigenvalue of (M, 3, 3) symmetric matrices.

    Closed form (the trigonometric eigenvalue of a 3x3, then the largest cross product of two
    rows of A - lambda I): no LAPACK call per matrix, about 10x faster than ``numpy.linalg.eigh``
    on many small matrices. Where the least eigenvalue is double (points on a line) any vector
    of its plane may come back.
    """
    A = np.asarray(A, dtype=float)
    q = np.trace(A, axis1=1, axis2=2) / 3.0
    p1 = A[:, 0, 1] ** 2 + A[:, 0, 2] ** 2 + A[:, 1, 2] ** 2
    p2 = (A[:, 0, 0] - q) ** 2 + (A[:, 1, 1] - q) ** 2 + (A[:, 2, 2] - q) ** 2 + 2 * p1
    p = np.sqrt(p2 / 6.0)
    ps = np.where(p > 0, p, 1.0)
    B = (A - q[:, None, None] * np.eye(3)) / ps[:, None, None]
    r = np.clip(np.linalg.det(B) / 2.0, -1.0, 1.0)
    lam = q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)
    M = A - lam[:, None, None] * np.eye(3)
    c = np.stack([np.cross(M[:, 0], M[:, 1]), np.cross(M[:, 0], M[:, 2]), np.cross(M[:, 1], M[:, 2])], axis=1)
    nrm = np.linalg.norm(c, axis=2)
    best = np.argmax(nrm, axis=1)
    v = c[np.arange(len(A)), best]
    s = nrm[np.arange(len(A)), best]
    v = np.where(s[:, None] > 1e-300, v / np.where(s > 1e-300, s, 1.0)[:, None], np.array([0.0, 0.0, 1.0]))
    return v


def voxel_grid(P: np.ndarray, size: float, weights: np.ndarray | None = None):
    """(voxel index per point, centroids, counts) of cubic voxels of edge ``size`` [m].

    ``weights``: per point (the counts of finer voxels), for weighted centroids and counts.
    """
    g = np.floor(P / size).astype(np.int64)
    g -= g.min(axis=0)
    dims = g.max(axis=0) + 1
    key = (g[:, 0] * dims[1] + g[:, 1]) * dims[2] + g[:, 2]
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if weights is None:
        cent = np.stack([np.bincount(inv, weights=P[:, j]) for j in range(3)], axis=1) / counts[:, None]
        return inv, cent, counts
    w = np.asarray(weights, dtype=float)
    cw = np.bincount(inv, weights=w)
    cent = np.stack([np.bincount(inv, weights=w * P[:, j]) for j in range(3)], axis=1) / cw[:, None]
    return inv, cent, cw


def scatter_matrices(d: np.ndarray) -> np.ndarray:
    """(N, 3, 3) sums of outer products over axis 1 of (N, K, 3) offsets.

    Six products of (N, K) columns: several times faster than one 3-D einsum or matmul of tiny
    matrices, and the same sums.
    """
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    xx, yy, zz = (np.einsum("nk,nk->n", u, u) for u in (x, y, z))
    xy, xz, yz = np.einsum("nk,nk->n", x, y), np.einsum("nk,nk->n", x, z), np.einsum("nk,nk->n", y, z)
    return np.stack([xx, xy, xz, xy, yy, yz, xz, yz, zz], axis=1).reshape(-1, 3, 3)


PARALLEL_QUERIES = 2000


def _workers(n: int) -> int:
    """Threads of a Kd-tree query of n points: both cores from ``PARALLEL_QUERIES`` on.

    The same neighbours either way; the scan's rock normals and rock query take 11 of its 23 ms
    on one core, and a thread start costs more than the smaller queries take.
    """
    return 2 if n >= PARALLEL_QUERIES else 1


def pca_normals(P: np.ndarray, k: int, tree=None, towards: np.ndarray | None = None,
                return_index: bool = False):
    """PCA normals (N, 3) of the ``k`` nearest points, flipped toward ``towards`` (origin by default).

    ``tree``: a cKDTree of P (built when not given); with ``return_index`` also the (N, k)
    neighbour indices.
    """
    from scipy.spatial import cKDTree

    P = np.asarray(P, dtype=float)
    k = min(k, len(P))
    tree = tree if tree is not None else cKDTree(P)
    _, idx = tree.query(P, k=k, workers=_workers(len(P)))
    idx = idx.reshape(len(P), k)
    nb = P[idx]
    n = least_eigvec(scatter_matrices(nb - nb.mean(axis=1, keepdims=True)))
    o = np.zeros(3) if towards is None else np.asarray(towards, dtype=float)
    n[np.einsum("ij,ij->i", o - P, n) < 0] *= -1
    return (n, idx) if return_index else n


def _without_floor(C: np.ndarray, NC: np.ndarray, floor: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Rock normals with the floor left out of the PCA of the wall cells beside it.

    At a wall's foot the ``k`` nearest coarse cells take in the floor, which tilts the wall's
    normal up by 30-60 deg (measured on the demo's bays): the nozzle would then aim at the
    foot from above and meet the wall at that angle. Those cells are fitted again on their
    neighbours of the first fit (``idx``, (N, k)) that are not floor (at least 3); everything
    else keeps its normal.
    """
    k = idx.shape[1]
    if not floor.any() or (~floor).sum() < max(k, 3):
        return NC
    touched = np.flatnonzero(~floor & floor[idx].any(axis=1))
    if not len(touched):
        return NC
    # the first fit's neighbours less the floor's (no second tree: this runs in every capture)
    nb = C[idx[touched]]
    w = (~floor[idx[touched]]).astype(float)[..., None]
    enough = w[:, :, 0].sum(axis=1) >= 3
    mu = (w * nb).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)
    d = (nb - mu[:, None, :]) * np.sqrt(w)
    n = least_eigvec(scatter_matrices(d))
    n[np.einsum("ij,ij->i", NC[touched], n) < 0] *= -1  # the side the first fit faced
    out = NC.copy()
    out[touched[enough]] = n[enough]
    return out


def _hits(tv, cand, tc, cfg):
    """Indices of hit voxels near offset tc, the robust core of them (within max_half_width of their median).

    cand: (ascending) indices of the voxels standing ``min_height`` .. ``max_height`` out of their rock.
    """
    sel = cand[np.abs(tv[cand] - tc) < cfg.slab]
    if len(sel):
        sel = sel[np.abs(tv[sel] - np.median(tv[sel])) < cfg.max_half_width]
    return sel


class ScanRefused(str):
    """Why the scan's refinement is not to be trusted (a ``str``), and the image's arches it showed false.

    unsupported: indices of image arches where the rings see rock flush with the reference but no
    slab standing out of it (or, on oblique views, the arch's hits lie off its plane): their bays
    are dropped from the image's selection too.
    """

    unsupported: tuple[int, ...]

    def __new__(cls, reason: str, unsupported=()):
        obj = super().__new__(cls, reason)
        obj.unsupported = tuple(int(k) for k in unsupported)
        return obj


def _nearest_gap(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """min_k |x - t_k| for each x (t unsorted, not empty), by one sorted search instead of all pairs."""
    ts = np.sort(t)
    i = np.searchsorted(ts, x)
    return np.minimum(np.abs(x - ts[np.maximum(i - 1, 0)]), np.abs(x - ts[np.minimum(i, len(ts) - 1)]))


def scan_arches(points: np.ndarray, planes: list[ArchPlane | None], pairs: list[tuple[int, int]],
                cfg: ScanConfig | None = None, *, voxel: float = 0.05, view: np.ndarray | None = None,
                up: np.ndarray | None = None, max_up: float = 0.8, d_th: float = 0.3,
                min_cluster_share: float = 0.2, min_points: int = 30,
                grid: tuple | None = None, fixed: bool = False) -> ScanArches | str:
    """Refine the arch planes of one capture in its scan and select each bay's points in 3-D.

    points: (N, 3) the scan [m] (any frame, sensor at the origin); planes: first planes of the
    image's arches (None where unknown); pairs: (i, j) arches with a bay between them in the
    image; voxel: the output spacing; view: the camera's optical axis in the scan's frame
    (None: frontal); up: the frame's up direction in the scan's frame (None: no floor test).
    grid: ``voxel_grid(points, voxel)`` when already computed (perceive_capture builds it while
    the image is refined). fixed: the planes are final (one common normal, e.g. merged over
    captures): only the bays are selected between them, nothing is refined, rejected or added.
    Returns a string saying why where the scan is not to be trusted.
    """
    from scipy.spatial import cKDTree

    cfg = cfg or ScanConfig()
    if fixed:
        cfg = replace(cfg, rounds=0, reject_unsupported=False, max_spacing_dev=np.inf)
    pts = np.asarray(points, dtype=float)
    known = [k for k, p in enumerate(planes) if p is not None]
    if len(known) < 2 or not pairs:
        return "fewer than two arch planes"
    ref = max((planes[k] for k in known), key=lambda p: p.samples).normal
    n = np.zeros(3)
    for k in known:
        nk = planes[k].normal
        n += nk if nk @ ref >= 0 else -nk
    n /= np.linalg.norm(n)
    n_img = n.copy()
    t_img = np.full(len(planes), np.nan)
    for k in known:
        t_img[k] = float(planes[k].centre @ n)
    order = sorted(known, key=lambda k: t_img[k])
    spacing = float(np.median(np.diff(t_img[order])))
    frontal = view is None or abs(float(np.asarray(view) @ n)) < np.sin(np.radians(cfg.frontal_deg))
    ends = [t_img[order[-1]] + spacing, t_img[order[0]] - spacing] if frontal else []

    # one 5 cm grid of the scan; everything below works on its voxels
    inv, V, cnt = grid if grid is not None else voxel_grid(pts, voxel)
    tv = V @ n
    span = (tv > t_img[order[0]] - spacing - cfg.slab) & (tv < t_img[order[-1]] + spacing + cfg.slab)
    in_span = np.flatnonzero(span)
    ref_m = np.zeros(len(V), bool)
    ref_m[in_span] = _nearest_gap(tv[in_span], np.r_[t_img[order], ends]) > cfg.exclude
    if ref_m.sum() < 30:
        return "too few rock points between the arches"
    g_inv, C, _ = voxel_grid(V[ref_m], cfg.rock_voxel, weights=cnt[ref_m])
    if len(C) < 10:
        return "too few rock points between the arches"
    tree = cKDTree(C)
    NC, NC_idx = pca_normals(C, cfg.rock_k, tree, return_index=True)
    rock = np.full(len(V), -1)
    rock[ref_m] = g_inv
    need = np.flatnonzero(span & ~ref_m)
    if len(need):
        # (a distance_upper_bound makes cKDTree slower here)
        dist, nn = tree.query(V[need], workers=_workers(len(need)))
        ok = dist < cfg.reach
        rock[need[ok]] = nn[ok]
    has = rock >= 0
    h = np.full(len(V), np.nan)
    r_has = rock[has]
    D = V[has] - C[r_has]
    h[has] = np.einsum("ij,ij->i", D, NC[r_has])
    near_rock = np.zeros(len(V), bool)  # known arches: hits within reach of the rock like before
    near_rock[has] = np.linalg.norm(D, axis=1) < cfg.max_height + cfg.rock_voxel
    standing = (h > cfg.min_height) & (h < cfg.max_height)  # NaN (no rock): False
    cand_known = np.flatnonzero(standing & near_rock)
    flush = near_rock & (np.abs(h) < cfg.min_height)  # NaN: False

    rock_scatter = NC.T @ NC / len(NC)
    t_arch = t_img.copy()
    half = np.full(len(planes), np.nan)
    hits = np.zeros(len(planes), dtype=int)
    found: dict[int, np.ndarray] = {}
    for _ in range(cfg.rounds):
        found = {}
        scat = []
        for k in order:
            sel = _hits(tv, cand_known, t_arch[k], cfg)
            if len(sel) < cfg.min_hits:
                continue
            found[k] = sel
            d = V[sel] - V[sel].mean(axis=0)
            s = d.T @ d
            scat.append(s / np.trace(s))
        if not found:
            return "no arch hits in the scan near the image's planes"
        A = sum(scat) / len(scat) + rock_scatter
        n_new = np.linalg.eigh(A)[1][:, 0]
        n = n_new if n_new @ n >= 0 else -n_new
        tv = V @ n
        for k in order:
            t_arch[k] = float(planes[k].centre @ n)
        for k, sel in list(found.items()):
            if not frontal:
                # an oblique view sees the web's and the flanges' side faces and rock bumps at
                # grazing angles among the hits: the inner flange's face (the hits standing
                # highest) places the arch
                hs = h[sel]
                sel = found[k] = sel[hs > np.quantile(hs, 0.95) - cfg.hit_band]
            q0, q1 = np.quantile(tv[sel], [0.02, 0.98])
            if not frontal and 0.5 * (q1 - q0) > cfg.max_spread:  # rock at grazing angles among the hits
                del found[k]
                continue
            t_arch[k] = 0.5 * (q0 + q1)
            half[k] = min(0.5 * (q1 - q0), cfg.max_half_width)
            hits[k] = len(sel)
    tilt = np.degrees(np.arccos(min(1.0, abs(float(n @ n_img)))))
    if tilt > cfg.max_tilt_deg:
        return f"the scan's arch normal is {tilt:.1f} deg from the image's"
    moved = {k: t_arch[k] - float(planes[k].centre @ n) for k in found}
    hits_at, rock_at = {}, {}  # at each first plane: hits, and rock flush with the reference
    for k in order:
        t0 = float(planes[k].centre @ n)
        hits_at[k] = len(_hits(tv, cand_known, t0, cfg))
        rock_at[k] = int(np.count_nonzero((np.abs(tv - t0) < cfg.slab) & flush))
    rejected: list[int] = []
    if cfg.reject_unsupported:
        # a detected arch is steel only where the scan shows a slab standing out of the rock at
        # its plane: one where the rings see rock flush with the reference but no slab is a false
        # detection; on oblique views (where the detector makes them) also one whose hits lie
        # farther than ``agree`` off (the scan contradicts the image). Either is dropped with its
        # bays instead of being trusted
        rejected = [k for k in order if (not frontal and k in found and abs(moved[k]) > cfg.agree)
                    or (hits_at[k] < cfg.min_support and rock_at[k] >= cfg.min_rock)]
        if len(order) - len(rejected) < 2:
            return ScanRefused("fewer than two of the image's arches are supported by the scan", rejected)
        order = [k for k in order if k not in rejected]
        t_arch[rejected] = np.nan
    for k in order:
        if k in found and abs(moved[k]) > cfg.agree:
            return ScanRefused(f"arch {k} lies {moved[k]:+.2f} m from its plane in the image", rejected)
    g = np.diff(t_arch[order])
    spacing = float(np.median(g))
    if len(order) >= 3 and np.any(np.abs(g - spacing) > cfg.max_spacing_dev * abs(spacing)):
        return ScanRefused("the refined arches are not regularly spaced", rejected)
    if rejected:
        # a false arch between two true ones split their bay in the image: the two bound it now
        have = {frozenset(p) for p in pairs}
        paired = {k for p in pairs for k in p}
        t_rej = t_img[rejected]
        for a, b in zip(order[:-1], order[1:], strict=True):
            split = np.any((t_rej > min(t_img[a], t_img[b])) & (t_rej < max(t_img[a], t_img[b])))
            if split and a in paired and b in paired and frozenset((a, b)) not in have:
                pairs = [*pairs, (a, b)]

    n_next = 0
    placed_hits = [found[k] for k in order if k in found]  # the profile a next arch must lie on
    if frontal and len(found) >= 2 and spacing > 2 * cfg.slab:
        cand_all = np.flatnonzero(standing)
        for end, sign in ((order[-1], 1.0), (order[0], -1.0)):
            tc = t_arch[end] + sign * spacing
            sel = _hits(tv, cand_all, tc, cfg)
            if len(sel) and abs(np.median(tv[sel]) - tc) > cfg.next_tol:
                continue  # not where an arch one spacing beyond would stand (rock at the reference's edge)
            if len(sel) < cfg.min_confirm:
                continue
            behind = _behind_profile(V[sel], V[np.concatenate(placed_hits)], n, cfg) if placed_hits else None
            if behind is not None and behind > cfg.next_behind:
                continue  # rough rock one spacing beyond, behind the arches' profile
            # the rings see its near side face only (the camera saw it cut by its border): the hits
            # confirm it, its plane stands one measured spacing beyond (arches stand at a regular
            # spacing; the side face would put it half a flange short)
            t_new, hw_new = tc, np.nan
            t_arch = np.r_[t_arch, t_new]
            half = np.r_[half, hw_new]
            hits = np.r_[hits, -len(sel) if np.isnan(hw_new) else len(sel)]
            pairs = [*pairs, (end, len(t_arch) - 1) if sign > 0 else (len(t_arch) - 1, end)]
            n_next += 1

    hw = np.where(np.isfinite(half), half, np.nanmedian(half) if np.isfinite(half).any() else 0.075)
    fin = np.isfinite(t_arch)
    t_fin, clear = t_arch[fin], hw[fin] + cfg.margin
    good = has.copy()
    NB = NC  # the bays' normals
    if up is not None:
        up = np.asarray(up, dtype=float)
        floor = NC @ up > max_up
        good &= ~floor[np.maximum(rock, 0)]  # facing up: the floor
        NB = _without_floor(C, NC, floor, NC_idx)
        # at a wall's foot, a cell whose normal lies along the arches' normal faces along the
        # tunnel, not the nozzle: a far view's one ring across the foot and the floor, fitted
        # as the plane through that ring (the default demo's look-again view: 29 points of
        # floor in a bay, whose profile then ran 0.4 m along the floor)
        along = (np.abs(NB @ n) > np.cos(np.radians(cfg.min_axis_angle_deg))) & floor[NC_idx].any(axis=1)
        good &= ~along[np.maximum(rock, 0)]
    low = has & (np.nan_to_num(h, nan=np.inf) < cfg.rock_height)
    bays = []
    for i, j in pairs:
        if not (np.isfinite(t_arch[i]) and np.isfinite(t_arch[j])):
            continue
        a, b = (i, j) if t_arch[i] < t_arch[j] else (j, i)
        if t_arch[b] - t_arch[a] <= hw[a] + hw[b] + 2 * cfg.margin:
            continue
        between = np.flatnonzero((tv > t_arch[a]) & (tv < t_arch[b]))
        # only arches whose clearance reaches into (a, b) can make its voxels near one
        reach_in = (t_fin + clear > t_arch[a]) & (t_fin - clear < t_arch[b])
        near = np.min(np.abs(tv[between, None] - t_fin[None, reach_in]) - clear[None, reach_in], axis=1) < 0
        between = between[~near | low[between]]
        ncand = int(cnt[between].sum())
        sel = between[good[between]]
        if cnt[sel].sum() < min_points:
            continue
        # the seed's Euclidean clustering, on the bay's coarse rock voxels
        cells, cinv = np.unique(rock[sel], return_inverse=True)
        labels = euclidean_clusters(C[cells], d_th)
        sizes = np.bincount(labels, weights=np.bincount(cinv, weights=cnt[sel], minlength=len(cells)))
        sel = sel[(sizes[labels] >= min_cluster_share * sizes.max())[cinv]]
        if cnt[sel].sum() < min_points:
            continue
        keep = np.zeros(len(V), bool)
        keep[sel] = True
        raw = np.flatnonzero(keep[inv])  # the scan points of those voxels
        bays.append((i, j, raw, ncand, V[sel], NB[rock[sel]]))
    samples = np.array([hits[k] if hits[k] > 0 else (abs(hits[k]) if k >= len(planes) or planes[k] is None
                        else planes[k].samples) for k in range(len(t_arch))])
    from_arch = np.array([hits[k] > 0 or (k < len(planes) and planes[k] is not None and hits[k] == 0
                                          and planes[k].from_arch) for k in range(len(t_arch))])
    return ScanArches(n, t_arch, hw, hits, n_next, bays, V, samples, from_arch, tv, tuple(int(k) for k in rejected),
                      _raw_hits(pts, inv, len(V), {k: sel for k, sel in found.items() if k in order}, h,
                                cfg.hit_band))


def _behind_profile(cand: np.ndarray, known: np.ndarray, n: np.ndarray, cfg: ScanConfig) -> float | None:
    """How far the innermost of ``cand`` lie behind the innermost of ``known`` about the sensor [m].

    Both (N, 3) in the scan's frame (the sensor at its origin), seen along the arches' normal
    ``n`` in sectors of ``next_sector_deg``: per sector both have, the distance from the sensor
    of the nearest candidate minus that of the nearest known point; their median, or None where
    they share fewer than ``next_profile_deg`` of sectors.
    """
    u = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    nb = int(np.ceil(360.0 / cfg.next_sector_deg))

    def innermost(X: np.ndarray) -> np.ndarray:
        a, b = X @ u, X @ v
        sector = np.minimum((np.degrees(np.arctan2(b, a)) + 180.0) // cfg.next_sector_deg, nb - 1).astype(int)
        r = np.full(nb, np.inf)
        np.minimum.at(r, sector, np.hypot(a, b))
        return r

    rc, rk = innermost(cand), innermost(known)
    both = np.isfinite(rc) & np.isfinite(rk)
    if both.sum() * cfg.next_sector_deg < cfg.next_profile_deg:
        return None
    return float(np.median(rc[both] - rk[both]))


def _raw_hits(pts: np.ndarray, inv: np.ndarray, nv: int, found: dict, h: np.ndarray, band: float) -> dict:
    """Per arch, the scan points of its hit voxels standing within ``band`` of their 95 % height.

    Those are the inner flange's face, which spans the flange's width evenly; lower hits (the
    web's and the flanges' side faces, the outer flange) are the sensor's side of the arch
    only and pull a centre toward the sensor (measured: 0.6-0.9 cm at 1 m either side of it).
    One gather over the scan for all arches.
    """
    lab = np.full(nv, -1, dtype=np.int32)
    for k, sel in found.items():
        hs = h[sel]
        lab[sel[hs > np.quantile(hs, 0.95) - band]] = k
    per_point = lab[inv]
    return {k: pts[per_point == k] for k in found}
