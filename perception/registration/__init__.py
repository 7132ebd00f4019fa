"""Registration: point-to-plane ICP with degeneracy handling, multi-scan chains, sensor merge."""

from perception.registration.chain import RegistrationConfig, ScanRegistration, fk_priors, register_scans
from perception.registration.icp import IcpConfig, IcpResult, PlaneTarget, point_to_plane_icp
from perception.registration.merge import merge_sensors
from perception.registration.normals import estimate_normals, orient_normals_towards

__all__ = ["IcpConfig", "IcpResult", "PlaneTarget", "RegistrationConfig", "ScanRegistration",
           "estimate_normals", "fk_priors", "merge_sensors", "orient_normals_towards", "point_to_plane_icp",
           "register_scans"]
