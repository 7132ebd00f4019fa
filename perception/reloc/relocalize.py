"""One scan to a pose in the map: the regressor's prior refined by ICP, or retrieval + ICP without a model."""

from __future__ import annotations

import numpy as np

from perception.reloc.pose import RelocPose
from perception.reloc.refine import RefineConfig, refine_pose

__all__ = ["relocalize"]

SHORTLIST, SEPARATION = None, 2.0


def relocalize(points: np.ndarray, reloc_map, regressor=None, intensity: np.ndarray | None = None,
               config: RefineConfig | None = None, retrieval_k: int = 10) -> RelocPose:
    """Pose of the LiDAR that took ``points`` (N, 3, sensor frame) in ``reloc_map``.

    With a ``PoseRegressor`` its pose is the prior (method "regressor+icp"); without one the
    ``retrieval_k`` best Scan Context candidates are, each with the axial offsets of ``config``
    (method "retrieval+icp"). When the regressor's refined pose is not localised, retrieval + ICP
    is tried too and taken if it is (method "retrieval+icp (regressor prior rejected: ...)").
    Either way the answer says whether it is localised.
    """
    config = config or RefineConfig()
    if regressor is not None:
        prior = regressor.predict(points, intensity)
        first = refine_pose(points, reloc_map, [prior], "regressor+icp", config)
        if first.localised:
            return first
        second = _retrieval(points, reloc_map, config, retrieval_k)
        if not second.localised:
            return first
        return RelocPose(**{**second.__dict__, "method": f"retrieval+icp (regressor prior rejected: {first.reason})"})
    return _retrieval(points, reloc_map, config, retrieval_k)


# RefineConfig fields for the retrieval candidates (1 m grid, Scan Context's yaw to about a degree)
RETRIEVAL = {"axial_offsets": (0.0, -1.0, 1.0), "lateral_offsets": (0.0, -0.5, 0.5), "yaw_offsets": (0.0,),
             "flip_yaw": False, "coarse_hypotheses": 4, "icp_hypotheses": 3}


def _retrieval(points, reloc_map, config: RefineConfig, retrieval_k: int) -> RelocPose:
    priors = [p for p, _ in reloc_map.index.query(points, k=retrieval_k, shortlist=SHORTLIST, separation=SEPARATION)]
    cfg = RefineConfig(**{**config.__dict__, **RETRIEVAL})
    return refine_pose(points, reloc_map, priors, "retrieval+icp", cfg)
