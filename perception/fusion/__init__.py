"""Camera-LiDAR fusion: the points between adjacent arches, clustered into spray areas (seed 000, III.B.3)."""

from perception.fusion.arch_plane import ArchPlane, arch_scatter, common_normal, fit_arch_plane, flange_plane
from perception.fusion.clustering import euclidean_clusters
from perception.fusion.folder import load_detections, perceive_folder, read_captures
from perception.fusion.merge import merge_captures, merge_reselected, merged_planes, select_between_merged
from perception.fusion.metrics import overlap_precision
from perception.fusion.pipeline import BayObservation, CaptureResult, FusionConfig, perceive_capture, reselect_capture
from perception.fusion.projection import Projection, project_cloud
from perception.fusion.voxel import voxel_merge

__all__ = [
    "ArchPlane",
    "BayObservation",
    "CaptureResult",
    "FusionConfig",
    "Projection",
    "arch_scatter",
    "common_normal",
    "euclidean_clusters",
    "fit_arch_plane",
    "flange_plane",
    "load_detections",
    "merge_captures",
    "merge_reselected",
    "merged_planes",
    "overlap_precision",
    "perceive_capture",
    "perceive_folder",
    "project_cloud",
    "read_captures",
    "reselect_capture",
    "select_between_merged",
    "voxel_merge",
]
