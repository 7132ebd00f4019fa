"""sprayplan.kinematics: robot models from URDF, frames, forward and inverse kinematics.

Part of sprayplan (tunnel shotcrete spray planning). Imports nothing else of sprayplan.
"""

from kinematics.errors import BadInput, FrameNotFound, SprayplanError, Unreachable
from kinematics.ik import IKResult, NozzleIK, PathSolution
from kinematics.limits import JointLimits
from kinematics.reachability import Reachability, reachability
from kinematics.robot import Robot, default_urdf, load_robot

__all__ = [
    "BadInput",
    "FrameNotFound",
    "IKResult",
    "JointLimits",
    "NozzleIK",
    "PathSolution",
    "Reachability",
    "Robot",
    "SprayplanError",
    "Unreachable",
    "default_urdf",
    "load_robot",
    "reachability",
]
SPRAYPLAN_PACKAGE = "kinematics"
