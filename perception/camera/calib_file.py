"""``calib.yaml``: the camera intrinsics and ``T_lidar_camera`` (docs/ARCHITECTURE.md).

Keys: ``K`` (3x3), ``dist`` ``[k1, k2, p1, p2, k3]``, ``width``, ``height`` [px],
``T_lidar_camera`` (4x4, maps ``camera_optical`` to ``lidar``). Extra keys (reports such as
``reprojection_error_px``) are kept as they are and ignored on reading.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.camera.model import CameraModel

__all__ = ["Calibration", "load_calib"]


@dataclass(frozen=True)
class Calibration:
    """A camera and its pose in the ``lidar`` frame.

    camera: the intrinsics; T_lidar_camera: (4, 4) rigid transform [m];
    extra: report values written beside them (errors, counts), plain JSON-like values.
    """

    camera: CameraModel
    T_lidar_camera: np.ndarray
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        T = np.array(self.T_lidar_camera, dtype=float, copy=True)
        T.setflags(write=False)
        object.__setattr__(self, "T_lidar_camera", T)

    def validate(self, path: str = "calib.yaml") -> Calibration:
        """Raise ``BadInput`` unless the camera is valid and T is rigid; returns self."""
        self.camera.validate(path)
        T = self.T_lidar_camera
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise BadInput(path, f"T_lidar_camera: expected a finite 4x4 matrix, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or not np.isclose(np.linalg.det(R), 1, atol=1e-6) \
                or not np.allclose(T[3], [0, 0, 0, 1]):
            raise BadInput(path, "T_lidar_camera: not a rigid transform (rotation must be orthonormal "
                                 "with det +1, last row [0, 0, 0, 1])")
        return self

    def to_dict(self) -> dict:
        """The calib.yaml mapping (plain lists and numbers)."""
        return {**self.camera.to_dict(), "T_lidar_camera": self.T_lidar_camera.tolist(), **self.extra}

    def to_yaml(self) -> str:
        """calib.yaml text."""
        import yaml

        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)


def load_calib(path: str | Path) -> Calibration:
    """Read and validate a calib.yaml; ``BadInput`` names the file and the bad key."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise BadInput(path, f"cannot read: {e.strerror or e}") from e
    except yaml.YAMLError as e:
        raise BadInput(path, f"not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise BadInput(path, "expected a mapping with K, dist, width, height, T_lidar_camera")
    missing = [k for k in ("K", "dist", "width", "height") if k not in data]
    if missing:
        raise BadInput(path, f"missing keys {', '.join(missing)}; expected K, dist, width, height, "
                             "T_lidar_camera")
    try:
        cam = CameraModel(data["K"], data["dist"], data["width"], data["height"])
        T = np.array(data.get("T_lidar_camera", np.eye(4)), dtype=float)
    except (TypeError, ValueError) as e:
        raise BadInput(path, f"K/dist/width/height/T_lidar_camera must be numbers: {e}") from e
    extra = {k: v for k, v in data.items() if k not in ("K", "dist", "width", "height", "T_lidar_camera")}
    return Calibration(cam, T, extra).validate(str(path))
