"""sprayplan: automatic shotcrete spraying for tunnel rigs; the application package."""

from sprayplan.errors import BadInput, FrameNotFound, SprayplanError, Unreachable

__all__ = ["BadInput", "FrameNotFound", "SprayplanError", "Unreachable", "__version__"]
__version__ = "0.1.0"
SPRAYPLAN_PACKAGE = "sprayplan"
