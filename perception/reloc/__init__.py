"""Relocalization (issue 10, seed 002): the rig's LiDAR pose in a tunnel map from one scan.

``project_slices`` makes the seed's 9-channel height-slice image; ``PoseRegressor`` runs the
trained DenseNet-style regressor (ONNX, CPU); ``ScanContextIndex`` is the descriptor retrieval
baseline and the fallback; ``refine_pose`` refines by ICP with degeneracy handling;
``relocalize`` chains them into a ``RelocPose`` (with a confidence, or "not localised").
See docs/reloc.md.
"""

from perception.reloc.map import RelocMap
from perception.reloc.pose import RelocPose
from perception.reloc.projection import project_slices
from perception.reloc.refine import RefineConfig, refine_pose
from perception.reloc.regressor import PoseRegressor, find_model
from perception.reloc.relocalize import relocalize
from perception.reloc.scan_context import ScanContextIndex, scan_context
from perception.reloc.virtual_scan import cut_scan

__all__ = ["PoseRegressor", "RefineConfig", "RelocMap", "RelocPose", "ScanContextIndex", "cut_scan", "find_model",
           "project_slices", "refine_pose", "relocalize", "scan_context"]
