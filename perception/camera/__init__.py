"""Camera model, calib.yaml, and intrinsic and camera-LiDAR calibration (seed 000, III.B.1)."""

from perception.camera.board import Chessboard
from perception.camera.calib_file import Calibration, load_calib
from perception.camera.extrinsics import BoardView, ExtrinsicResult, board_pose, calibrate_extrinsics
from perception.camera.intrinsics import IntrinsicResult, calibrate_intrinsics, find_corners
from perception.camera.model import CameraModel

__all__ = [
    "BoardView",
    "Calibration",
    "CameraModel",
    "Chessboard",
    "ExtrinsicResult",
    "IntrinsicResult",
    "board_pose",
    "calibrate_extrinsics",
    "calibrate_intrinsics",
    "find_corners",
    "load_calib",
]
