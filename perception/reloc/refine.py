"""ICP refinement of coarse poses against the map, with degeneracy handling and a confidence.

From each prior, hypotheses are laid along the local tunnel axis (a regressed prior is worst off
along the axis, where a tunnel looks alike), optionally also turned by 180 deg (a symmetric
section seen backwards looks alike), and all are ranked by the scan's mean truncated distance to
the map, read from the map's distance field (``RelocMap.distance_field``: one array lookup per
point, so hundreds of hypotheses cost a few milliseconds). Only the best distinct hypothesis goes
through ``perception.registration.point_to_plane_icp`` (a coarse pass on a sparser scan with
1.0 m pairs, then a fine one with 0.3 m pairs); the next ones only while no pose is localised,
or when one ranks close enough behind the best to make the answer ambiguous. The result is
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

    voxel: scan downsampling for the fine ICP pass and the fitness; coarse_voxel: for the coarse
    pass; score_points: scan points the hypotheses are ranked with; max_range: scan points
    farther are dropped; axial_offsets, lateral_offsets, yaw_offsets [rad]: the hypotheses along
    and across the axis and turned from each prior;
    flip_yaw: also try each prior turned by 180 deg; coarse_hypotheses: the best distinct
    hypotheses by the distance field that get the coarse ICP pass (``coarse_iterations`` steps
    at most); icp_hypotheses: at most this many of them, re-ranked, get the fine pass;
    runner_up_margin: once a pose is localised, a distinct runner-up is refined too (to check
    for ambiguity) only if its share of scan points within ``inlier`` of the map (distance
    field, after the coarse pass) is within this of the best's; inlier: a scan point within it of the
    map counts for the fitness; min_confidence: localised at or above (0.7: right poses on the
    held-out drive and the mine map score 0.78-0.89, the wrong ones seen there up to 0.55);
    ambiguity: a runner-up farther than this from the best (or turned by more than
    ``ambiguity_yaw`` rad) and within ``ambiguity_margin`` of its fitness makes the result
    ambiguous.
    """

    voxel: float = 0.35
    coarse_voxel: float = 1.0
    score_points: int = 200
    max_range: float = 30.0
    axial_offsets: tuple = (0.0, -1.0, 1.0, -2.0, 2.0, -3.0, 3.0, -4.0, 4.0)  # a regressed prior is metres off
    lateral_offsets: tuple = (0.0, -0.5, 0.5)
    yaw_offsets: tuple = (0.0, -0.09, 0.09, -0.18, 0.18)  # and degrees: 5 and 10 deg
    flip_yaw: bool = False
    coarse_hypotheses: int = 3
    coarse_iterations: int = 8
    icp_hypotheses: int = 2
    runner_up_margin: float = 0.15
    inlier: float = 0.2
    min_confidence: float = 0.7
    ambiguity: float = 1.0
    ambiguity_yaw: float = 0.3
    ambiguity_margin: float = 0.05

    def validate(self) -> None:
        """Positive sizes, at least one hypothesis, confidence in (0, 1)."""
        if not (self.voxel > 0 and self.coarse_voxel >= self.voxel and self.score_points >= 20
                and self.max_range > 1 and self.icp_hypotheses >= 1 and self.inlier > 0
                and 0 < self.min_confidence < 1 and len(self.axial_offsets) >= 1 and len(self.lateral_offsets) >= 1
                and len(self.yaw_offsets) >= 1):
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
    """The first point of each ``voxel`` m cell within ``max_range`` m (in input order)."""
    p = np.asarray(points, np.float64)
    p = p[np.einsum("ij,ij->i", p, p) < max_range ** 2]
    k = np.floor(p / voxel).astype(np.int64) + 2 ** 20  # one int64 key per cell: 21 bits per axis
    key = (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]
    _, first = np.unique(key, return_index=True)
    return p[np.sort(first)]


def _hypotheses(reloc_map, priors: list, config: RefineConfig) -> tuple[np.ndarray, np.ndarray]:
    """(H, 4) hypotheses and (H,) the index of the prior each comes from.

    Each prior is moved by the axial and lateral offsets (and turned by pi with flip_yaw).
    """
    hyps, owner = [], []
    for k, prior in enumerate(priors):
        prior = np.asarray(prior, float)
        ax = _axis(reloc_map, prior)
        side = np.array([-ax[1], ax[0]])
        for off in config.axial_offsets:
            for lat in config.lateral_offsets:
                for turn in config.yaw_offsets + ((math.pi,) if config.flip_yaw else ()):
                    h = prior.copy()
                    h[:2] += off * ax + lat * side
                    h[3] = (h[3] + turn + math.pi) % (2 * math.pi) - math.pi
                    hyps.append(h)
                    owner.append(k)
    return np.asarray(hyps), np.asarray(owner)


def _score(field, pts: np.ndarray, hyps: np.ndarray, inlier: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean truncated distance [m] and share within ``inlier`` of ``pts`` at each hypothesis."""
    c, s = np.cos(hyps[:, 3]), np.sin(hyps[:, 3])
    x = c[:, None] * pts[None, :, 0] - s[:, None] * pts[None, :, 1] + hyps[:, 0, None]
    y = s[:, None] * pts[None, :, 0] + c[:, None] * pts[None, :, 1] + hyps[:, 1, None]
    z = np.broadcast_to(pts[None, :, 2], x.shape) + hyps[:, 2, None]
    d = field.query(np.stack([x, y, z], -1))
    return d.mean(axis=1), (d <= inlier).mean(axis=1)


def _distinct(a: np.ndarray, b: np.ndarray, dist: float, dyaw: float) -> bool:
    turn = abs((a[3] - b[3] + math.pi) % (2 * math.pi) - math.pi)
    return bool(np.hypot(*(a[:2] - b[:2])) > dist or turn > dyaw)


def refine_pose(points: np.ndarray, reloc_map, priors: list, method: str,
                config: RefineConfig = RefineConfig()) -> RelocPose:
    """Refine the best of ``priors`` ([x, y, z, yaw] each) for scan ``points`` (N, 3) in the sensor frame."""
    from perception.registration import IcpConfig, point_to_plane_icp

    src = _downsample(points, config.voxel, config.max_range)
    if len(src) < 50:
        raise BadInput("scan", f"only {len(src)} points within {config.max_range} m after a "
                               f"{config.voxel} m voxel grid; need 50")
    sparse = _downsample(points, config.coarse_voxel, config.max_range)
    if len(sparse) < 20:
        sparse = src
    sub = src[np.linspace(0, len(src) - 1, min(config.score_points, len(src))).astype(np.int64)]
    target = reloc_map.target
    hyps, owner = _hypotheses(reloc_map, priors, config)
    score, share = _score(reloc_map.distance_field, sub, hyps, config.inlier)
    order = np.argsort(score, kind="stable")
    # the first prior is the best by its own measure (the regressor's, Scan Context's best match):
    # its best hypothesis is always refined, whatever the distance field says of an unrefined pose
    chosen: list[int] = [int(order[owner[order] == 0][0])]
    for i in order:
        if all(_distinct(hyps[i], hyps[j], 1.0, 0.5) for j in chosen):
            chosen.append(int(i))
        if len(chosen) == config.coarse_hypotheses:
            break
    coarse = IcpConfig(max_iterations=config.coarse_iterations, max_correspondence=1.0, tolerance=2e-3, huber=0.05)
    fine = IcpConfig(max_iterations=10, max_correspondence=0.3, tolerance=3e-4, huber=0.02)
    # coarse pass on the sparse scan for each chosen hypothesis, then re-ranked by the distance field
    coarse_poses = []
    for i in chosen:
        try:
            r1 = point_to_plane_icp(sparse, reloc_map.coarse_target, _T(hyps[i]), coarse)
        except BadInput:
            continue
        coarse_poses.append(np.r_[r1.T[:3, 3], math.atan2(r1.T[1, 0], r1.T[0, 0])])
    if not coarse_poses:
        p = hyps[order[0]]
        return RelocPose(*map(float, p), confidence=0.0, localised=False, method=method,
                         reason="ICP found no overlap between the scan and the map near any prior")
    coarse_poses = np.asarray(coarse_poses)
    cscore, cshare = _score(reloc_map.distance_field, sub, coarse_poses, config.inlier)
    corder = np.argsort(cscore, kind="stable")
    results, unconverged = [], {}
    for i in corder:
        h = coarse_poses[i]
        if any(not _distinct(h, np.r_[r.T[:3, 3], math.atan2(r.T[1, 0], r.T[0, 0])], 0.5, 0.1)
               for _, r in results):
            continue  # converged where a refined one already is
        if results and max(_confidence(f, r) for f, r in results) >= config.min_confidence \
                and cshare[i] < cshare[corder[0]] - config.runner_up_margin:
            break  # a pose is localised and the next ranks far behind: nothing ambiguous
        if len(results) == config.icp_hypotheses:
            break
        try:
            r2, moving = _fine(src, target, _T(h), fine)
        except BadInput:
            continue
        T = r2.T
        d, _ = reloc_map.tree.query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=config.inlier)
        results.append((float(np.isfinite(d).mean()), r2))
        unconverged[id(r2)] = moving
    if not results:
        p = hyps[order[0]]
        return RelocPose(*map(float, p), confidence=0.0, localised=False, method=method,
                         reason="ICP found no overlap between the scan and the map near any prior")
    results.sort(key=lambda fr: -fr[0])
    fitness, best = results[0]
    T = best.T
    yaw = math.atan2(T[1, 0], T[0, 0])
    conf = _confidence(fitness, best)
    reason = ""
    ax = _axis(reloc_map, [T[0, 3], T[1, 3], T[2, 3], yaw])
    for f2, r2 in results[1:]:
        other = np.r_[r2.T[:3, 3], math.atan2(r2.T[1, 0], r2.T[0, 0])]
        # a runner-up that ICP left at its prior along the axis (degenerate there) is the flank of
        # a weakly constrained stretch, not a second minimum: it makes nothing ambiguous
        if _distinct(other, np.r_[T[:3, 3], yaw], config.ambiguity, config.ambiguity_yaw) \
                and fitness - f2 < config.ambiguity_margin and not _axis_degenerate(r2, ax):
            conf *= max(0.0, fitness - f2) / config.ambiguity_margin
            reason = f"ambiguous: a pose {np.linalg.norm(r2.T[:2, 3] - T[:2, 3]):.1f} m away fits as well"
            break
    if unconverged[id(best)] > 0.0:
        reason = reason or (f"not converged: the fine ICP still moved {unconverged[id(best)]:.2f} m in its last "
                            f"{fine.max_iterations} steps")
        conf *= 0.5
    if _axis_degenerate(best, ax):
        reason = reason or "degenerate: the scan does not constrain the position along the tunnel axis"
        conf *= 0.5
    conf = float(min(1.0, max(0.0, conf)))
    localised = conf >= config.min_confidence and not reason
    if not localised and not reason:
        reason = f"poor fit: {fitness:.0%} of the scan within {config.inlier} m of the map, rmse {best.rmse:.3f} m"
    return RelocPose(float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), yaw, conf, localised, method,
                     rmse=float(best.rmse), fitness=fitness, reason=reason)


def _fine(src, target, T0, fine, passes: int = 4, still: float = 0.01):
    """The fine ICP pass, repeated from where it stopped while it stops at its step limit.

    Along a weakly constrained tunnel axis ICP slides a few centimetres per step and can run out
    of steps tens of centimetres short (one held-out-like scan: 0.5 m, confidently). Returns the
    result and how far [m] the last pass still moved when it too ran out of steps (0.0 when
    converged or moving less than ``still``).
    """
    from perception.registration import point_to_plane_icp

    T = T0
    for _ in range(passes):
        r = point_to_plane_icp(src, target, T, fine)
        moved = float(np.linalg.norm(r.T[:3, 3] - T[:3, 3]))
        T = r.T
        if r.iterations < fine.max_iterations or moved < still:
            return r, 0.0
    return r, moved


def _axis_degenerate(result, ax: np.ndarray) -> bool:
    """Whether ICP reports a degenerate translation along the tunnel axis ``ax`` (unit xy)."""
    return bool(result.is_degenerate and len(result.degenerate_translation)
                and np.max(np.abs(result.degenerate_translation[:, :2] @ ax)) > 0.7)


def _confidence(fitness: float, result) -> float:
    """Confidence before the ambiguity and degeneracy checks: fitness x (1 - rmse / 0.15 m)."""
    return fitness * max(0.0, 1.0 - result.rmse / 0.15)
