"""Sensor models: LiDAR, camera, chessboard target and the default scan poses."""

from sim.sensors.camera import CameraImage, CameraModel
from sim.sensors.chessboard import Board
from sim.sensors.lidar import LidarModel, LidarScan
from sim.sensors.poses import default_scan_joints

__all__ = ["Board", "CameraImage", "CameraModel", "LidarModel", "LidarScan", "default_scan_joints"]
