"""sprayplan.sim: synthetic tunnels and sensor models with ground truth.

Part of sprayplan (tunnel shotcrete spray planning). Imports kinematics. Entry points:
``load_scene`` -> ``Scene``; ``build_tunnel(scene)`` -> ``Tunnel`` (labelled mesh, design
line, rock surface, ``sprayed``); ``SimWorld(scene)`` renders LiDAR frames and images at
boom poses; ``simulate(scene, out_dir)`` writes a capture folder. See docs/sim.md.
"""

from sim.capture import CaptureSet, simulate, write_capture_folder
from sim.materials import Material
from sim.pcd import pcd_bytes, read_pcd
from sim.profile import Profile, arch_profile, design_profile
from sim.scene import Scene, load_scene
from sim.sensors import Board, CameraImage, CameraModel, LidarModel, LidarScan, default_scan_joints
from sim.tunnel import ClutterItem, Tunnel, build_tunnel
from sim.world import SimWorld

__all__ = [
    "Board",
    "CameraImage",
    "CameraModel",
    "CaptureSet",
    "ClutterItem",
    "LidarModel",
    "LidarScan",
    "Material",
    "Profile",
    "Scene",
    "SimWorld",
    "Tunnel",
    "arch_profile",
    "build_tunnel",
    "default_scan_joints",
    "design_profile",
    "load_scene",
    "pcd_bytes",
    "read_pcd",
    "simulate",
    "write_capture_folder",
]
SPRAYPLAN_PACKAGE = "sim"
