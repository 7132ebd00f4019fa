"""Multi-scan registration: each scan onto the growing model, starting from the boom's FK."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.filters.voxel import VoxelDownsample, voxel_keys
from perception.registration.icp import IcpConfig, IcpResult, PlaneTarget, point_to_plane_icp
from perception.registration.normals import estimate_normals

__all__ = ["RegistrationConfig", "ScanRegistration", "fk_priors", "register_scans"]

log = logging.getLogger(__name__)


def fk_priors(robot, joints: list, T_world_base: np.ndarray | None = None,
              frame: str = "lidar") -> list[np.ndarray]:
    """T_world_sensor at each capture from the boom's forward kinematics.

    Args:
        robot: a ``kinematics.Robot``; joints: one joint vector per capture [m, rad];
        T_world_base: 4x4 pose of ``base_link`` in ``world`` (identity: poses in base_link).

    """
    Tb = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=np.float64)
    return [Tb @ robot.T_base_frame(np.asarray(q, dtype=np.float64), frame) for q in joints]


@dataclass(frozen=True)
class RegistrationConfig:
    """Settings of the multi-scan registration.

    Attributes:
        source_voxel: [m] the scan is downsampled to this before ICP.
        model_voxel: [m] the merged model is kept at this resolution.
        normal_k: neighbours for normal estimation.
        icp: the pairwise ICP settings.
        refine_rounds: after the chain, rounds in which every scan but the anchor is registered
            again, at ``model_voxel`` resolution, onto the model of all the *other* scans (so a
            scan's pose no longer depends on the order, and later scans help the earlier ones).
            0 turns it off.
        refine_normal_k: neighbours for the normals of that model (it is denser: more neighbours
            average sensor noise out of the normals; 30 halves the error of a VLP-16 sweep).

    """

    source_voxel: float = 0.10
    model_voxel: float = 0.05
    normal_k: int = 12
    icp: IcpConfig = field(default_factory=IcpConfig)
    refine_rounds: int = 2
    refine_normal_k: int = 30

    def validate(self) -> None:
        """Positive voxels, k >= 3, refine_rounds >= 0."""
        if not self.source_voxel > 0 or not self.model_voxel > 0 or self.normal_k < 3 \
                or self.refine_rounds < 0 or self.refine_normal_k < 3:
            raise BadInput("registration", f"need positive voxels and normal_k >= 3, got {self}")

    def __post_init__(self) -> None:
        self.validate()


@dataclass(frozen=True)
class ScanRegistration:
    """Result of ``register_scans``.

    Attributes:
        poses: T_frame_scan per scan (4x4); the first equals its prior.
        results: the ICP outcome per scan after the first (None for the first).
        model: the merged cloud in the priors' frame, at ``model_voxel`` resolution, with a
            ``normal_x/y/z`` field set.
        degenerate_scans: indices of scans where some direction kept its prior.

    """

    poses: list[np.ndarray]
    results: list[IcpResult | None]
    model: PointCloud
    degenerate_scans: list[int]

    def report(self) -> list[dict]:
        """One JSON-ready record per scan: rmse, fitness, iterations, degenerate axes."""
        out = []
        for i, r in enumerate(self.results):
            if r is None:
                out.append({"scan": i, "anchor": True})
                continue
            out.append({"scan": i, "iterations": r.iterations, "rmse_m": r.rmse, "fitness": r.fitness,
                        "degenerate": r.is_degenerate,
                        "degenerate_translation_axes": r.degenerate_translation.round(4).tolist(),
                        "min_eigenvalue": float(r.eigenvalues[0])})
        return out


class GrowingModel:
    """The merged cloud with normals, kept at a voxel resolution, as an ICP target."""

    def __init__(self, voxel: float, normal_k: int) -> None:
        self.voxel = VoxelDownsample(voxel)
        self.normal_k = normal_k
        self.points = np.zeros((0, 3))
        self.normals = np.zeros((0, 3))
        self._target: PlaneTarget | None = None

    def add(self, points_frame: np.ndarray, normals_frame: np.ndarray) -> None:
        """Merge points [m] with their normals: per voxel the centroid and the mean normal.

        Signs are aligned first; the sign of a normal carries no meaning in point-to-plane ICP.
        """
        nrm = np.vstack([self.normals, normals_frame])
        nrm[nrm @ np.array([0.577, 0.577, 0.577]) < 0] *= -1
        both = np.hstack([np.vstack([self.points, points_frame]), nrm])
        keys = voxel_keys(both[:, :3], self.voxel.size)
        order = np.argsort(keys)
        k = keys[order]
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        counts = np.diff(np.r_[starts, len(k)])
        sums = np.add.reduceat(both[order], starts, axis=0)
        n = sums[:, 3:]
        self.points = sums[:, :3] / counts[:, None]
        self.normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        self._target = None

    @property
    def target(self) -> PlaneTarget:
        """The ICP target over the current model."""
        if self._target is None:
            self._target = PlaneTarget.build(self.points, self.normals)
        return self._target


def _prepare(scan: PointCloud, cfg: RegistrationConfig) -> tuple[np.ndarray, np.ndarray]:
    down = VoxelDownsample(cfg.source_voxel).apply(scan).cloud
    if len(down) < 6:
        raise BadInput("scan", f"only {len(down)} points after a {cfg.source_voxel} m voxel grid")
    return down.points, estimate_normals(down.points, cfg.normal_k)


def register_scans(scans: list[PointCloud], priors: list[np.ndarray],
                   config: RegistrationConfig = RegistrationConfig(),
                   frame: str = "world") -> ScanRegistration:
    """Register scans (each in its sensor frame) into one model, chained from the priors.

    Scan 0 is the anchor at its prior. Scan i starts from the previous estimate composed with
    the relative prior motion (prior_{i-1}^-1 prior_i) and is registered onto the model of
    the scans before it (point-to-plane ICP), then merged in. Then ``refine_rounds`` rounds
    register each scan again onto the model of all the others (leave-one-out).

    Raises:
        BadInput: different numbers of scans and priors, or fewer than one scan.

    """
    if len(scans) != len(priors) or not scans:
        raise BadInput("scans", f"expected one prior per scan and at least one scan, got {len(scans)} "
                                f"scans and {len(priors)} priors")
    model = GrowingModel(config.model_voxel, config.normal_k)
    poses: list[np.ndarray] = []
    results: list[IcpResult | None] = []
    degenerate = []
    fine: list[np.ndarray] = []  # each scan at model resolution, for the refinement
    for i, (scan, prior) in enumerate(zip(scans, priors, strict=True)):
        pts, nrm = _prepare(scan, config)
        if config.refine_rounds:
            fine.append(VoxelDownsample(config.model_voxel).apply(scan).cloud.points)
        prior = np.asarray(prior, dtype=np.float64)
        if i == 0:
            T = prior
            results.append(None)
        else:
            T_init = poses[-1] @ np.linalg.inv(priors[i - 1]) @ prior
            res = point_to_plane_icp(pts, model.target, T_init, config.icp)
            T = res.T
            results.append(res)
            if res.is_degenerate:
                degenerate.append(i)
                log.info("scan %d: degenerate along %s; kept the prior there", i,
                         res.degenerate_translation.round(3).tolist())
        poses.append(T)
        model.add(pts @ T[:3, :3].T + T[:3, 3], nrm @ T[:3, :3].T)
    for _ in range(config.refine_rounds if len(scans) > 1 else 0):
        for i in range(1, len(scans)):
            others = np.vstack([f @ P[:3, :3].T + P[:3, 3]
                                for j, (f, P) in enumerate(zip(fine, poses, strict=True)) if j != i])
            others = VoxelDownsample(config.model_voxel).apply(PointCloud(others)).cloud.points
            target = PlaneTarget.build(others, estimate_normals(others, config.refine_normal_k))
            res = point_to_plane_icp(fine[i], target, poses[i], config.icp)  # finer source too
            poses[i], results[i] = res.T, res
        degenerate = [i for i, r in enumerate(results) if r is not None and r.is_degenerate]
    if config.refine_rounds and len(scans) > 1:
        model = GrowingModel(config.model_voxel, config.normal_k)
        for f, P in zip(fine, poses, strict=True):
            model.add(f @ P[:3, :3].T + P[:3, 3], estimate_normals(f, config.normal_k) @ P[:3, :3].T)
    cloud = PointCloud(model.points, {"normal_x": model.normals[:, 0], "normal_y": model.normals[:, 1],
                                      "normal_z": model.normals[:, 2]}, frame)
    return ScanRegistration(poses, results, cloud, degenerate)
