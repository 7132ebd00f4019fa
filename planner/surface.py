"""A spray area's surface in (x, s) coordinates: along the tunnel axis and along the profile.

The profile coordinate ``s`` [m] is arc length along the area's own cross-section, found by
a robust slice fit of its points (median per angular bin about the point the normals meet),
not by an assumed cylinder, so that overbreak and real profiles are followed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial import cKDTree

from kinematics.errors import BadInput

__all__ = ["ProfileSurface", "fit_surface"]

FOOT_DEPTH = 0.05  # [m] past a cut corner, points this near the wall's line (and facing as it) are wall


@dataclass(frozen=True)
class ProfileSurface:
    """Parametrised surface of one area.

    Attributes:
        axis: unit tunnel-axis direction (line direction) in the area frame.
        u, w: unit vectors spanning the cross-section plane (w is "up" where possible).
        s_of_point: s [m] of every area point, shape (N,).
        x_of_point: coordinate along ``axis`` [m] of every point, shape (N,).
        s_range: (s_min, s_max) [m]; s_apex: s of the profile's highest point [m].
        points, normals: the area's points and normals, shape (N, 3).

    """

    axis: np.ndarray
    u: np.ndarray
    w: np.ndarray
    s_of_point: np.ndarray
    x_of_point: np.ndarray
    s_range: tuple[float, float]
    s_apex: float
    points: np.ndarray
    normals: np.ndarray
    profile_s: np.ndarray
    profile_uv: np.ndarray

    @property
    def profile_length(self) -> float:
        """Length of the profile [m]."""
        return self.s_range[1] - self.s_range[0]

    def _tree(self) -> cKDTree:
        tree = self.__dict__.get("_kd")
        if tree is None:
            ok = self.inliers
            tree = cKDTree(np.c_[self.x_of_point[ok], self.s_of_point[ok]])
            object.__setattr__(self, "_kd", tree)
        return tree

    def profile_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fitted cross-section at ``s`` [m]: (u, w) points and unit normals, shape (K, 2).

        Beyond the fitted range the profile is extended along its end tangents. Normals point
        to the side the area's normals point to (toward the nozzle).
        """
        s = np.asarray(s, float)
        sn, uv = self.profile_s, self.profile_uv
        out = np.c_[np.interp(s, sn, uv[:, 0]), np.interp(s, sn, uv[:, 1])]
        t0 = uv[1] - uv[0]
        t1 = uv[-1] - uv[-2]
        t0 /= max(np.linalg.norm(t0), 1e-12)
        t1 /= max(np.linalg.norm(t1), 1e-12)
        lo, hi = s < sn[0], s > sn[-1]
        out[lo] = uv[0] + (s[lo] - sn[0])[:, None] * t0
        out[hi] = uv[-1] + (s[hi] - sn[-1])[:, None] * t1
        tan = np.gradient(uv, sn, axis=0)
        tk = np.c_[np.interp(s, sn, tan[:, 0]), np.interp(s, sn, tan[:, 1])]
        tk /= np.maximum(np.linalg.norm(tk, axis=1, keepdims=True), 1e-12)
        return out, self._normal_sign() * np.c_[-tk[:, 1], tk[:, 0]]

    def _normal_sign(self) -> float:
        sign = self.__dict__.get("_nsign")
        if sign is None:
            tan = np.gradient(self.profile_uv, self.profile_s, axis=0)
            tk = np.c_[np.interp(self.s_of_point, self.profile_s, tan[:, 0]),
                       np.interp(self.s_of_point, self.profile_s, tan[:, 1])]
            n2 = np.c_[self.normals @ self.u, self.normals @ self.w]
            sign = 1.0 if np.sum(-tk[:, 1] * n2[:, 0] + tk[:, 0] * n2[:, 1]) >= 0 else -1.0
            object.__setattr__(self, "_nsign", sign)
        return sign

    def _depth(self) -> np.ndarray:
        """Each area point's offset from the fitted profile along its normal [m] (cached)."""
        r = self.__dict__.get("_r")
        if r is None:
            c = np.c_[self.points @ self.u, self.points @ self.w]
            prof, nrm = self.profile_at(self.s_of_point)
            r = np.sum((c - prof) * nrm, axis=1)
            object.__setattr__(self, "_r", r)
        return r

    @property
    def inliers(self) -> np.ndarray:
        """Points whose normal is within 60 deg of the fitted profile's (cached, bool (N,)).

        Points of another surface that perception let in (floor at a wall's foot, a cable)
        face elsewhere: they take no part in the samples' depth and normals.
        """
        ok = self.__dict__.get("_in")
        if ok is None:
            _, nrm = self.profile_at(self.s_of_point)
            n2 = np.c_[self.normals @ self.u, self.normals @ self.w]
            ok = np.sum(n2 * nrm, axis=1) > 0.5
            # and none from beyond a corner the profile was cut at (the floor's points there)
            ok &= (self.s_of_point >= self.profile_s[0] - 0.05) & (self.s_of_point <= self.profile_s[-1] + 0.05)
            if ok.sum() < 10:
                ok = np.ones(len(self.points), bool)
            object.__setattr__(self, "_in", ok)
        return ok

    def _points_at(self, x: np.ndarray, s: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Surface points at (x, s) and the profile normals there (3-D), shape (K, 3) each."""
        tree = self._tree()
        depth = self._depth()[self.inliers]
        lo, hi = self.x_of_point.min(), self.x_of_point.max()
        q_clamped = np.c_[np.clip(x, lo, hi), np.clip(s, *self.s_range)]
        idx_lists = tree.query_ball_point(q_clamped, radius)
        _, nearest = tree.query(q_clamped, k=min(8, len(depth)))
        nearest = np.atleast_2d(nearest.T).T if nearest.ndim == 1 else nearest
        lists = [idx if len(idx) >= 4 else list(nearest[i]) for i, idx in enumerate(idx_lists)]
        r = _segment_medians([depth[np.asarray(v, int)] for v in lists])
        prof, nrm = self.profile_at(s)
        c = prof + r[:, None] * nrm
        P = x[:, None] * self.axis + c[:, :1] * self.u + c[:, 1:] * self.w
        return P, nrm[:, :1] * self.u + nrm[:, 1:] * self.w

    def sample(self, x: np.ndarray, s: np.ndarray, radius: float,
               normal_radius: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Surface points and smoothed unit normals at exactly (x, s) [m].

        A sample is the fitted profile at ``s`` at ``x`` along the axis, moved along the
        profile normal by the median offset of the area points within ``radius`` in (x, s)
        (the nearest 8 where fewer): the rock's local depth, without the grid snapping a
        median of sparse points would bring. Beyond the area's x range the nearest data is
        extended; beyond its s range the profile continues along its end tangent. The normal
        is the mean of the area's normals within ``normal_radius`` [m] (default ``radius``) of
        the sample in 3-D (the footprint), its inliers only; where fewer than 3 lie there, the
        profile's normal (gaps in the data are bridged along the profile's tangents).
        """
        x = np.asarray(x, float)
        s = np.asarray(s, float)
        P, N_prof = self._points_at(x, s, radius)
        tree3 = self.__dict__.get("_kd3")
        ok = self.inliers
        pts, nrms = self.points[ok], self.normals[ok]
        if tree3 is None:
            tree3 = cKDTree(pts)
            object.__setattr__(self, "_kd3", tree3)
        # Normals: the mean over a footprint-sized ball in 3-D around each sample (the surface
        # the jet meets), so that folds of the (x, s) map on rough rock do not mix far points.
        # (the pairs from one sparse query, summed by bincount: no Python list per sample)
        pairs = cKDTree(P).sparse_distance_matrix(tree3, normal_radius if normal_radius else radius,
                                                  output_type="ndarray")
        i, j = pairs["i"], pairs["j"]
        few = np.bincount(i, minlength=len(P)) < 3
        N = np.stack([np.bincount(i, weights=nrms[j, k], minlength=len(P)) for k in range(3)], axis=1).astype(float)
        # Where the footprint holds (almost) no data (a far crown seen at grazing angles) the
        # fitted profile's normal there, not that of the nearest points, which may lie a metre away.
        N[few] = N_prof[few]
        N /= np.linalg.norm(N, axis=1, keepdims=True)
        return P, N


def _segment_medians(groups: list[np.ndarray]) -> np.ndarray:
    """The median of each of many small arrays, in one sort."""
    lens = np.array([len(g) for g in groups])
    vals = np.concatenate(groups)
    seg = np.repeat(np.arange(len(groups)), lens)
    order = np.lexsort((vals, seg))
    v = vals[order]
    start = np.r_[0, np.cumsum(lens)[:-1]]
    return 0.5 * (v[start + (lens - 1) // 2] + v[start + lens // 2])


def _axis_from_planes(arch_planes: np.ndarray) -> np.ndarray:
    n = np.asarray(arch_planes, float)[:, :3]
    a = n[0] if n[0] @ np.array([1.0, 0, 0]) >= 0 else -n[0]
    b = n[1] if n[1] @ a >= 0 else -n[1]
    axis = a + b
    return axis / np.linalg.norm(axis)


def fit_surface(points: np.ndarray, normals: np.ndarray, arch_planes: np.ndarray | None = None,
                bin_width: float = 0.05) -> ProfileSurface:
    """Fit the (x, s) parametrisation of an area.

    Args:
        points, normals: shape (N, 3); normals point toward the nozzle.
        arch_planes: (2, 4) bounding planes; their normals give the tunnel axis (default x).
        bin_width: profile bin length [m] of the slice fit.

    """
    P = np.asarray(points, float)
    N = np.asarray(normals, float)
    if len(P) < 10:
        raise BadInput("area", f"need at least 10 surface points, got {len(P)}")
    axis = _axis_from_planes(arch_planes) if arch_planes is not None else np.array([1.0, 0, 0])
    up = np.array([0.0, 0, 1])
    u = np.cross(up, axis)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(np.array([0.0, 1, 0]), axis)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    c = np.c_[P @ u, P @ w]
    n2 = np.c_[N @ u, N @ w]
    n2 /= np.maximum(np.linalg.norm(n2, axis=1, keepdims=True), 1e-12)
    # Point nearest to all normal lines: the profile's centre of curvature.
    M = np.eye(2)[None] - n2[:, :, None] * n2[:, None, :]
    A = M.sum(axis=0)
    b = np.einsum("nij,nj->i", M, c)
    evals = np.linalg.eigvalsh(A / len(P))
    r = c - c.mean(axis=0)
    if evals[0] > 0.05:
        centre = np.linalg.solve(A, b)
        d = c - centre
        ang = np.arctan2(d[:, 1], d[:, 0])
        mean_dir = np.arctan2(np.mean(np.sin(ang)), np.mean(np.cos(ang)))
        t = np.angle(np.exp(1j * (ang - mean_dir)))  # in (-pi, pi), cut opposite the mean
        radius = float(np.median(np.linalg.norm(d, axis=1)))
        t_len = t * radius
    else:  # nearly flat: parametrise along the principal direction
        _, _, vt = np.linalg.svd(r, full_matrices=False)
        t_len = r @ vt[0]
    order = np.argsort(t_len)
    nb = max(int(np.ceil((t_len.max() - t_len.min()) / bin_width)), 2)
    edges = np.linspace(t_len.min(), t_len.max(), nb + 1)
    which = np.clip(np.searchsorted(edges, t_len, side="right") - 1, 0, nb - 1)
    med = []
    tmid = []
    for k in range(nb):
        sel = which == k
        if sel.sum() >= 3:
            med.append(np.median(c[sel], axis=0))
            tmid.append(np.median(t_len[sel]))
    med = np.array(med)
    tmid = np.array(tmid)
    if len(med) < 2:
        raise BadInput("area", "the points do not form a profile (too few distinct slices)")
    med, tmid = _bridge_gaps(med, tmid, bin_width)
    med = uniform_filter1d(med, size=min(5, len(med)), axis=0, mode="nearest")
    seg = np.linalg.norm(np.diff(med, axis=0), axis=1)
    s_nodes = np.r_[0.0, np.cumsum(seg)]
    s_pts = np.interp(t_len, tmid, s_nodes)
    # Beyond the first/last bin centre, extend by the parameter difference.
    s_pts = np.where(t_len < tmid[0], s_nodes[0] - (tmid[0] - t_len), s_pts)
    s_pts = np.where(t_len > tmid[-1], s_nodes[-1] + (t_len - tmid[-1]), s_pts)
    s_pts = s_pts - s_pts.min()
    s_nodes = s_nodes - (s_nodes[0] - np.interp(tmid[0], t_len[order], s_pts[order]))
    heights = med @ np.array([0.0, 1.0])  # w coordinate of the profile
    s_apex = float(s_nodes[int(np.argmax(heights))])
    # A corner at an end (the foot running into the floor) is cut from the profile: past the
    # cut the profile continues straight along the wall, as far as the wall's points reach.
    _, _, keep = _cut_corners(s_nodes, med)
    surf = ProfileSurface(axis, u, w, s_pts, P @ axis, (0.0, float(s_pts.max())),
                          float(np.clip(s_apex, 0.0, s_pts.max())), P, N, s_nodes[keep], med[keep])
    # The lining ends where its wall does: past a cut corner only the points on the wall's
    # continuation (facing as the wall does, near its line) extend it, not the floor's. Until
    # the fifteenth session every point did, and a strip of floor at a foot carried the profile
    # on down the wall's line, 0.1-0.3 m under the floor (large_overbreak's first two bays: 0.36
    # and 0.46 m of phantom profile, 2 % of their area, planned and sprayed onto no rock).
    prof, nrm = surf.profile_at(s_pts)
    depth = np.sum((c - prof) * nrm, axis=1)
    faces = np.sum(n2 * nrm, axis=1) > 0.5
    beyond = (s_pts < surf.profile_s[0]) | (s_pts > surf.profile_s[-1])
    on = ~beyond | (faces & (np.abs(depth) < FOOT_DEPTH))
    lo, hi = float(s_pts[on].min()), float(s_pts[on].max())
    return dataclasses.replace(surf, s_range=(lo, hi), s_apex=float(np.clip(s_apex, lo, hi)))


def _bridge_gaps(med: np.ndarray, tmid: np.ndarray, bin_width: float,
                 min_gap_bins: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Profile nodes across gaps in the data, along a curve that keeps the tangents at both sides.

    Where the scan saw little (the crown of a far bay, seen at grazing angles), slices with
    fewer than 3 points are missing and the profile would cross the gap on its chord: 2.8 cm
    inside a 4.5 m crown over 1 m, 11 cm over 2 m, and every sample there that much off the
    standoff. A cubic Hermite curve with the tangents of the slices beside the gap (a circular
    arc to within a millimetre over such gaps) is put in its place, a node per ``bin_width``.
    """
    gaps = np.flatnonzero(np.diff(tmid) > min_gap_bins * bin_width)
    if not len(gaps) or len(med) < 4:
        return med, tmid
    out_m, out_t, last = [], [], 0
    for k in gaps:
        p0, p1 = med[k], med[k + 1]
        t0 = p0 - med[max(k - 2, 0)] if k >= 1 else p1 - p0
        t1 = med[min(k + 3, len(med) - 1)] - p1 if k + 2 < len(med) else p1 - p0
        L = float(np.linalg.norm(p1 - p0))
        t0 = t0 / max(np.linalg.norm(t0), 1e-12) * L
        t1 = t1 / max(np.linalg.norm(t1), 1e-12) * L
        n = int(np.floor((tmid[k + 1] - tmid[k]) / bin_width))
        tau = np.arange(1, n) / n
        h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
        h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2
        out_m += [med[last:k + 1], h00[:, None] * p0 + h10[:, None] * t0 + h01[:, None] * p1 + h11[:, None] * t1]
        out_t += [tmid[last:k + 1], tmid[k] + tau * (tmid[k + 1] - tmid[k])]
        last = k + 1
    out_m.append(med[last:])
    out_t.append(tmid[last:])
    return np.concatenate(out_m), np.concatenate(out_t)


def _cut_corners(s_nodes: np.ndarray, med: np.ndarray, reach: float = 0.4,
                 max_turn_deg: float = 15.0) -> tuple[float, float, np.ndarray]:
    """Where the profile's ends turn into another surface (a wall's foot into the floor).

    Within ``reach`` [m] of each end, a node whose tangent has turned more than
    ``max_turn_deg`` from the tangent ``reach`` inside is a corner (a lining's own curvature
    turns a few degrees over that length): the profile's nodes end before it.

    Where an end runs along the floor (within 30 deg of level over its last ``reach / 2``) and
    the profile still turns by more than ``max_turn_deg`` between ``reach`` and twice it inside,
    the tangent twice as far in is the wall's, and the corner may reach that far (since the
    twenty-fourth session). That is a foot rounded into a strip of floor: large_overbreak seed
    5's middle bays, where the cut fell on the floor and the wall's continuation took 0.33 m of
    floor back at each end. Steep ends keep the tangent ``reach`` in: rubble on a wall's foot
    turns the tangent too (the real mine roadway's lower walls, 62-116 deg within a metre), and
    cut so, the straight continuation left the rock (9 % of that section's spray samples off
    the standoff band, against 4.4 %). Returns the kept s range of the nodes and their mask.
    """
    if len(s_nodes) < 5 or s_nodes[-1] - s_nodes[0] < 4 * reach:
        return float(s_nodes[0]), float(s_nodes[-1]), np.ones(len(s_nodes), bool)
    tan = np.gradient(med, s_nodes, axis=0)
    ang = np.unwrap(np.arctan2(tan[:, 1], tan[:, 0]))
    lim = np.radians(max_turn_deg)

    def reference(end: float, inward: float) -> tuple[float, float]:
        """The wall's tangent angle near ``end``, and how far in [m] a corner may reach."""
        a1 = np.interp(end + inward * reach, s_nodes, ang)
        a2 = np.interp(end + 2 * inward * reach, s_nodes, ang)
        near = np.abs(s_nodes - end) <= 0.5 * reach
        level = bool(np.mean(np.abs(np.sin(ang[near]))) < 0.5) if near.any() else False
        if level and abs(a1 - a2) > lim and s_nodes[-1] - s_nodes[0] >= 8 * reach:
            return float(a2), 2 * reach
        return float(a1), reach

    lo_ref, lo_reach = reference(s_nodes[0], 1.0)
    hi_ref, hi_reach = reference(s_nodes[-1], -1.0)
    bad_lo = (s_nodes < s_nodes[0] + lo_reach) & (np.abs(ang - lo_ref) > lim)
    bad_hi = (s_nodes > s_nodes[-1] - hi_reach) & (np.abs(ang - hi_ref) > lim)
    s_lo = float(s_nodes[np.flatnonzero(bad_lo)[-1] + 1]) if bad_lo.any() else float(s_nodes[0])
    s_hi = float(s_nodes[np.flatnonzero(bad_hi)[0] - 1]) if bad_hi.any() else float(s_nodes[-1])
    keep = (s_nodes >= s_lo) & (s_nodes <= s_hi)
    return s_lo, s_hi, keep
