"""sprayplan.sim: synthetic tunnels and sensor models with ground truth.

Part of sprayplan (tunnel shotcrete spray planning). Imports kinematics.
"""

from sim.profile import arch_profile

__all__ = ["arch_profile"]
SPRAYPLAN_PACKAGE = "sim"
