"""sprayplan.perception: sensor data to spray areas, obstacles and the rig pose.

Part of sprayplan (tunnel shotcrete spray planning). Imports no planner, sim or sprayplan.
"""

from perception.area import SprayArea, areas_from_json, areas_to_json
from perception.cloud import PointCloud
from perception.filters import FilterChain
from perception.io import load_cloud
from perception.registration import register_scans
from perception.safety import SafetyPipeline
from perception.thickness import measure_thickness

__all__ = ["FilterChain", "PointCloud", "SafetyPipeline", "SprayArea", "areas_from_json", "areas_to_json",
           "load_cloud", "measure_thickness", "register_scans"]
SPRAYPLAN_PACKAGE = "perception"
