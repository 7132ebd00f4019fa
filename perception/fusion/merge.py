"""Captures at several boom poses into one ``SprayArea`` per bay.

Arch planes of every capture (already in one frame, ``base_link``) are grouped by their
position along the mean arch normal: planes closer than ``merge_gap`` are one arch. A group's
plane has the weighted mean normal of all arches (they stand parallel) through the weighted
mean of its centres (weight: edge samples; planes whose depth came from the rock, not the
arch, count 5 %). Arches are numbered along the normal (oriented toward +x of the frame),
and bay k lies between arch groups k and k + 1: its points are those of every observation of
that bay, voxel-averaged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from perception.area import SprayArea
from perception.fusion.pipeline import CaptureResult
from perception.fusion.voxel import voxel_merge

__all__ = ["merge_captures"]

ROCK_DEPTH_WEIGHT = 0.05


def merge_captures(results: Sequence[CaptureResult], merge_gap: float = 0.3,
                   voxel: float = 0.05) -> tuple[list[SprayArea], str | None]:
    """(areas ordered by bay id, reason when there are none)."""
    obs = [(r, j, p) for r, res in enumerate(results) for j, p in enumerate(res.planes) if p is not None
           and any(j in (b.left, b.right) for b in res.bays)]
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
    s_all = np.array([n_mean @ p.centre for _, _, p in obs])
    order = np.argsort(s_all)
    group = np.empty(len(obs), dtype=int)
    g = 0
    for k, o in enumerate(order):
        if k and s_all[o] - s_all[order[k - 1]] > merge_gap:
            g += 1
        group[o] = g
    planes = [np.r_[n_mean, -np.average(s_all[group == gi], weights=w_all[group == gi])] for gi in range(g + 1)]
    where = {(r, j): group[k] for k, (r, j, _) in enumerate(obs)}
    bays: dict[int, list] = {}
    for r, res in enumerate(results):
        for b in res.bays:
            gl, gr = where.get((r, b.left)), where.get((r, b.right))
            if gl is None or gr is None or abs(gr - gl) != 1:
                continue
            bays.setdefault(min(gl, gr), []).append(b)
    areas = []
    for k in sorted(bays):
        bs = bays[k]
        P = np.concatenate([b.points for b in bs])
        N = np.concatenate([b.normals for b in bs])
        P, N = voxel_merge(P, N, voxel)
        ok = np.linalg.norm(N, axis=1) > 0.5  # normals that contradict each other: not one surface
        P, N = P[ok], N[ok]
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
    reason = None if areas else "arch planes found, but no bay between two adjacent ones"
    return areas, reason
