"""sprayplan.planner: spray areas to raster paths and joint trajectories; coverage.

Part of sprayplan (tunnel shotcrete spray planning). Imports kinematics and perception records.
"""

__all__: list[str] = []
SPRAYPLAN_PACKAGE = "planner"
