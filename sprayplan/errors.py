"""The exception root and its subclasses (defined in kinematics.errors, re-exported here)."""

from kinematics.errors import BadInput, FrameNotFound, SprayplanError, Unreachable

__all__ = ["BadInput", "FrameNotFound", "SprayplanError", "Unreachable"]
