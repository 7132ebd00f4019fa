"""The tunnel model: triangle mesh, cross-section profiles, overbreak/underbreak against design."""

from perception.surface.design import ArchDesign
from perception.surface.mesh import TriangleMesh, reconstruct_mesh
from perception.surface.profile import OverbreakMap, ProfileSlice, fit_design, overbreak_map, slice_profile

__all__ = ["ArchDesign", "OverbreakMap", "ProfileSlice", "TriangleMesh", "fit_design", "overbreak_map",
           "reconstruct_mesh", "slice_profile"]
