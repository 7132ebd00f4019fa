"""ICP refinement of a coarse pose against the map, with degeneracy handling and a confidence.

From each prior, hypotheses are laid along the local tunnel axis (a regressed prior is best off
along the axis, where a tunnel looks alike), scored by the scan's truncated distance to the map,
and the best ``icp_hypotheses`` are refined by ``perception.registration.point_to_plane_icp``
(a coarse pass with 1.0 m pairs, then a fine one with 0.3 m pairs). The result is
"not localised" when the fit is poor, when ICP reports the tunnel axis as degenerate (the
position along it then comes from the prior, not from the scan), or when a second, distinct
pose fits almost as well (ambiguous).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinematics.errors import BadInput
from perception.reloc.pose import RelocPose

__all__ = ["RefineConfig", "refine_pose"]


@dataclass(frozen=True)
class RefineConfig:
    """Refinement settings (lengths in m).

    voxel: scan downsampling; max_range: scan points farther are dropped; axial_offsets: the
    hypotheses along the axis from each prior; icp_hypotheses: how many are refined; inlier: a
    scan point within it of the map counts for the fitness; min_confidence: localised at or above;
    (0.7: right poses on the held-out drive and the mine map score 0.78-0.89, the wrong ones
    seen there up to 0.55); ambiguity: a runner-up farther than this from the best and within ``ambiguity_margin`` of
    its fitness makes the result ambiguous.
    """

    voxel: float = 0.35
    max_range: float = 30.0
    axial_offsets: tuple = (0.0, -1.0, 1.0, -2.0, 2.0)
    icp_hypotheses: int = 2
    inlier: float = 0.2
    min_confidence: float = 0.7
    ambiguity: float = 1.0
    ambiguity_margin: float = 0.05

    def validate(self) -> None:
        """Positive sizes, at least one hypothesis, confidence in (0, 1)."""
        if not (self.voxel > 0 and self.max_range > 1 and self.icp_hypotheses >= 1 and self.inlier > 0
                and 0 < self.min_confidence < 1 and len(self.axial_offsets) >= 1):
            raise BadInput("RefineConfig", f"need positive sizes and 0 < min_confidence < 1, got {self}")

    def __post_init__(self) -> None:
        self.validate()


def _T(pose) -> np.ndarray:
    x, y, z, yaw = (float(v) for v in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x, y, z]
    return T


def _axis(reloc_map, pose) -> np.ndarray:
    """Unit xy direction of the drift near ``pose`` (principal axis of nearby candidates)."""
    c = reloc_map.candidates[:, :2]
    near = c[np.linalg.norm(c - np.asarray(pose[:2]), axis=1) < 8.0]
    if len(near) < 5:
        return np.array([math.cos(pose[3]), math.sin(pose[3])])
    _, _, vt = np.linalg.svd(near - near.mean(0), full_matrices=False)
    return vt[0]


def _downsample(points: np.ndarray, voxel: float, max_range: float) -> np.ndarray:
    p = np.asarray(points, np.float64)
    p = p[np.linalg.norm(p, axis=1) < max_range]
    key = np.floor(p / voxel).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    return p[np.sort(first)]


def refine_pose(points: np.ndarray, reloc_map, priors: list, method: str,
                config: RefineConfig = RefineConfig()) -> RelocPose:
    """Refine the best of ``priors`` ([x, y, z, yaw] each) for scan ``points`` (N, 3) in the sensor frame."""
    from perception.registration import IcpConfig, point_to_plane_icp

    src = _downsample(points, config.voxel, config.max_range)
    if len(src) < 50:
        raise BadInput("scan", f"only {len(src)} points within {config.max_range} m after a "
                               f"{config.voxel} m voxel grid; need 50")
    target = reloc_map.target
    hyps = []
    for prior in priors:
        ax = _axis(reloc_map, prior)
        for off in config.axial_offsets:
            h = np.array(prior, float)
            h[:2] += off * ax
            hyps.append(h)
    scores = []
    for h in hyps:
        T = _T(h)
        d, _ = target.tree.query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=1.0)
        scores.append(np.minimum(d, 1.0).mean())
    order = np.argsort(scores)
    chosen = []
    for i in order:
        if all(np.linalg.norm(hyps[i][:2] - hyps[j][:2]) > 0.5 for j in chosen):
            chosen.append(i)
        if len(chosen) == config.icp_hypotheses:
            break
    coarse = IcpConfig(max_iterations=12, max_correspondence=1.0, tolerance=1e-3, huber=0.05)
    fine = IcpConfig(max_iterations=15, max_correspondence=0.3, tolerance=1e-4, huber=0.02)
    results = []
    for i in chosen:
        try:
            r1 = point_to_plane_icp(src, target, _T(hyps[i]), coarse)
            r2 = point_to_plane_icp(src, target, r1.T, fine)
        except BadInput:
            continue
        T = r2.T
        d, _ = reloc_map.tree.query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=config.inlier)
        fitness = float(np.isfinite(d).mean())
        results.append((fitness, r2))
    if not results:
        p = hyps[order[0]]
        return RelocPose(*map(float, p), confidence=0.0, localised=False, method=method,
                         reason="ICP found no overlap between the scan and the map near any prior")
    results.sort(key=lambda fr: -fr[0])
    fitness, best = results[0]
    T = best.T
    yaw = math.atan2(T[1, 0], T[0, 0])
    conf = fitness * max(0.0, 1.0 - best.rmse / 0.15)
    reason = ""
    if len(results) > 1:
        f2, r2 = results[1]
        if np.linalg.norm(r2.T[:2, 3] - T[:2, 3]) > config.ambiguity and fitness - f2 < config.ambiguity_margin:
            conf *= max(0.0, fitness - f2) / config.ambiguity_margin
            reason = f"ambiguous: a pose {np.linalg.norm(r2.T[:2, 3] - T[:2, 3]):.1f} m away fits as well"
    ax = _axis(reloc_map, [T[0, 3], T[1, 3], T[2, 3], yaw])
    if best.is_degenerate and len(best.degenerate_translation) and \
            np.max(np.abs(best.degenerate_translation[:, :2] @ ax)) > 0.7:
        reason = reason or "degenerate: the scan does not constrain the position along the tunnel axis"
        conf *= 0.5
    conf = float(min(1.0, max(0.0, conf)))
    localised = conf >= config.min_confidence and not reason
    if not localised and not reason:
        reason = f"poor fit: {fitness:.0%} of the scan within {config.inlier} m of the map, rmse {best.rmse:.3f} m"
    return RelocPose(float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), yaw, conf, localised, method,
                     rmse=float(best.rmse), fitness=fitness, reason=reason)
