"""Point-to-plane ICP with degeneracy detection (a tunnel is nearly featureless along its axis).

Each Gauss-Newton step linearises the point-to-plane residual r = n . (T p - q) in a twist
(v, w) about the source centroid, with the rotation scaled by the cloud's radius of gyration L
so that the 6 x 6 normal matrix H = J^T W J has comparable units (metres of motion) in all
directions. Eigen-directions of H/sum(W) below ``degeneracy_threshold`` carry (almost) no
information: the update there is set to zero ("solution remapping", Zhang, Kaess and Singh,
ICRA 2016), so the pose keeps its prior along them, and the result reports them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinematics.errors import BadInput
from perception.kdtree import workers_for

__all__ = ["IcpConfig", "IcpResult", "PlaneTarget", "point_to_plane_icp"]


@dataclass(frozen=True)
class IcpConfig:
    """Point-to-plane ICP settings.

    Attributes:
        max_iterations: Gauss-Newton steps at most (seed 000 stops at 5; from a 10 cm / 2 deg
            prior we need more, and stop early on convergence).
        max_correspondence: [m] pairs farther apart are ignored.
        degeneracy_threshold: eigenvalue of the normalised 6 x 6 information below which a
            direction counts as unconstrained (0.005: a featureless tunnel gives < 0.001 along
            its axis, one with steel arches or overbreak relief > 0.01).
        tolerance: [m] stop when the step (translation and scaled rotation) is below it (0.1 mm).
        huber: [m] Huber threshold of the residuals (floor; raised to 1.5 x the residuals' MAD).

    """

    max_iterations: int = 30
    max_correspondence: float = 0.5
    degeneracy_threshold: float = 0.005
    tolerance: float = 1e-4
    huber: float = 0.01

    def validate(self) -> None:
        """All positive."""
        if self.max_iterations < 1 or not self.max_correspondence > 0 or not self.degeneracy_threshold >= 0 \
                or not self.tolerance > 0 or not self.huber > 0:
            raise BadInput("icp", f"need positive settings, got {self}")

    def __post_init__(self) -> None:
        self.validate()


@dataclass(frozen=True)
class PlaneTarget:
    """A registration target: points [m], unit normals, and a KD-tree over the points."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree

    @classmethod
    def build(cls, points: np.ndarray, normals: np.ndarray) -> PlaneTarget:
        """Index ``points`` (N, 3) with ``normals`` (N, 3)."""
        p = np.ascontiguousarray(points, dtype=np.float64)
        n = np.ascontiguousarray(normals, dtype=np.float64)
        if p.shape != n.shape or p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
            raise BadInput("target", f"expected points and normals of one shape (N >= 3, 3), got "
                                     f"{p.shape} and {n.shape}")
        return cls(p, n, cKDTree(p))


@dataclass(frozen=True)
class IcpResult:
    """Outcome of one registration.

    Attributes:
        T: 4x4 transform target <- source found.
        iterations: Gauss-Newton steps taken.
        rmse: [m] RMS point-to-plane residual of the inlier pairs (within 3 Huber widths) at
            the last iteration.
        fitness: share of source points with a pair within ``max_correspondence`` there.
        eigenvalues: (6,) of the normalised information matrix, ascending.
        degenerate: (k, 6) unit directions (translation [m], rotation x L [m]) in the target
            frame where the prior was kept; empty when the problem is well constrained.
        degenerate_translation: (k, 3) the translation parts of those directions, normalised
            (e.g. the tunnel axis).
        scale: L [m], the rotation scale of the twist coordinates.

    """

    T: np.ndarray
    iterations: int
    rmse: float
    fitness: float
    eigenvalues: np.ndarray
    degenerate: np.ndarray
    degenerate_translation: np.ndarray
    scale: float

    @property
    def is_degenerate(self) -> bool:
        """Whether any direction kept its prior."""
        return len(self.degenerate) > 0


def _exp_so3(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K


def point_to_plane_icp(source: np.ndarray, target: PlaneTarget, T_init: np.ndarray,
                       config: IcpConfig = IcpConfig()) -> IcpResult:
    """Register ``source`` points (N, 3) onto ``target`` starting from ``T_init`` (4x4).

    Raises:
        BadInput: wrong shapes, or no source point within ``max_correspondence`` of the target.

    """
    src = np.asarray(source, dtype=np.float64)
    T = np.array(T_init, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or len(src) < 6:
        raise BadInput("source", f"expected (N >= 6, 3) points, got {src.shape}")
    if T.shape != (4, 4):
        raise BadInput("T_init", f"expected shape (4, 4), got {T.shape}")
    good = np.ones(6, dtype=bool)
    V = np.eye(6)
    lam = np.zeros(6)
    L = 1.0
    it = 0
    step = np.inf
    for it in range(1, config.max_iterations + 1):  # noqa: B007 (it is reported)
        p = src @ T[:3, :3].T + T[:3, 3]
        # far from convergence an approximate neighbour (within 1.5x the nearest) is as good
        # a pair and cheaper to find; the last steps use exact neighbours
        eps = 0.5 if step > 0.01 else 0.0
        d, j = target.tree.query(p, distance_upper_bound=config.max_correspondence, eps=eps,
                                 workers=workers_for(len(p)))
        ok = np.isfinite(d)
        n_ok = int(ok.sum())
        if n_ok < 6:
            raise BadInput("source", f"only {n_ok} of {len(src)} points within "
                                     f"{config.max_correspondence} m of the target: the prior is too far off")
        p, q, n = p[ok], target.points[j[ok]], target.normals[j[ok]]
        c = p.mean(axis=0)
        pc = p - c
        L = float(np.sqrt((pc ** 2).sum(axis=1).mean())) or 1.0
        r = np.einsum("ij,ij->i", p - q, n)
        mad = float(np.median(np.abs(r - np.median(r))))
        delta = max(config.huber, 1.5 * 1.4826 * mad)
        w = np.minimum(1.0, delta / np.maximum(np.abs(r), 1e-12))
        J = np.hstack([n, np.cross(pc, n) / L])
        Jw = J * w[:, None]
        H = Jw.T @ J
        g = Jw.T @ r
        info = H / w.sum()
        lam, V = np.linalg.eigh(info)
        good = lam >= config.degeneracy_threshold
        gs = V.T @ g
        step_s = -(V[:, good] @ (gs[good] / (lam[good] * w.sum())))
        v, ws = step_s[:3], step_s[3:]
        R = _exp_so3(ws / L)
        dT = np.eye(4)
        dT[:3, :3] = R
        dT[:3, 3] = v + c - R @ c
        T = dT @ T
        step = float(np.linalg.norm(step_s))
        if step < config.tolerance and eps == 0.0:
            break
    # figures of the last linearisation (the last step is below tolerance, or the last allowed)
    inl = np.abs(r) < 3 * delta
    rmse = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else float("nan")
    fitness = float(n_ok) / len(src)
    deg = V[:, ~good].T
    trans = deg[:, :3]
    norms = np.linalg.norm(trans, axis=1)
    dtrans = trans[norms > 0.5] / norms[norms > 0.5, None]
    return IcpResult(T, it, rmse, fitness, lam, deg, dtrans, L)
