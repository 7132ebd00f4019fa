"""sprayplan.perception: sensor data to spray areas, obstacles and the rig pose.

Part of sprayplan (tunnel shotcrete spray planning). Imports no planner, sim or sprayplan.
"""

__all__: list[str] = []
SPRAYPLAN_PACKAGE = "perception"
