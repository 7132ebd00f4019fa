"""sprayplan.perception: sensor data to spray areas, obstacles and the rig pose.

Part of sprayplan (tunnel shotcrete spray planning). Imports no planner, sim or sprayplan.
"""

from perception.area import SprayArea, areas_from_json, areas_to_json

__all__ = ["SprayArea", "areas_from_json", "areas_to_json"]
SPRAYPLAN_PACKAGE = "perception"
