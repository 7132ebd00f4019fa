"""sprayplan.planner: spray areas to raster paths and joint trajectories; coverage.

Part of sprayplan (tunnel shotcrete spray planning). Imports kinematics and perception records.
"""

from planner.interlock import InterlockConfig, apply_interlock
from planner.params import SprayParams
from planner.plan import BayReport, PlanResult, area_from_surface, plan_areas
from planner.raster import SprayPass, raster_passes
from planner.surface import ProfileSurface, fit_surface
from planner.trajectory import JointTrajectory
from planner.verify import VerifyReport, verify

__all__ = [
    "BayReport",
    "InterlockConfig",
    "JointTrajectory",
    "PlanResult",
    "ProfileSurface",
    "SprayParams",
    "SprayPass",
    "VerifyReport",
    "apply_interlock",
    "area_from_surface",
    "fit_surface",
    "plan_areas",
    "raster_passes",
    "verify",
]
SPRAYPLAN_PACKAGE = "planner"
