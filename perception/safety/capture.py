"""Reading the safety part of a capture folder: ``safety/safety.json``, infrared PNGs, radar PCDs.

Layout (docs/safety.md): ``safety.json`` holds ``mounts`` (4x4 ``T_base_link_sensor`` of
``infrared``, ``radar_left``, ``radar_right``), ``infrared`` (``K``, ``width``, ``height``),
``roadway.width`` [m], ``carrier.width`` [m] and ``frames`` (``id``, ``time``, ``infrared``,
``radar_left``, ``radar_right``: paths relative to the capture folder).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput
from perception.cloud import PointCloud
from perception.io.pcd import read_pcd

__all__ = ["SafetyCapture", "load_safety_capture"]

RADARS = ("radar_left", "radar_right")


@dataclass(frozen=True)
class SafetyCapture:
    """A loaded ``safety.json``: ``root`` folder, ``mounts``, ``K`` (3, 3), ``frames``, the rest in ``meta``."""

    root: Path
    mounts: dict
    K: np.ndarray
    frames: tuple
    meta: dict

    def frame(self, i: int) -> tuple[np.ndarray, dict[str, PointCloud]]:
        """The infrared image (H, W) uint8 and the radar clouds (each in its own frame) of frame ``i``."""
        import cv2

        f = self.frames[i]
        path = self.root / f["infrared"]
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise BadInput(path, "cannot read the infrared image (expected an 8-bit PNG)")
        clouds = {}
        for name in RADARS:
            if name in f:
                c = read_pcd(self.root / f[name])
                clouds[name] = PointCloud(c.points, c.fields, name)
        if not clouds:
            raise BadInput(self.root / "safety" / "safety.json", f"frame {i} names no radar ({', '.join(RADARS)})")
        return img, clouds


def load_safety_capture(folder: str | Path) -> SafetyCapture:
    """Load ``folder/safety/safety.json``; ``BadInput`` naming the file when it is missing or malformed."""
    root = Path(folder)
    path = root / "safety" / "safety.json"
    if not path.is_file():
        raise BadInput(path, "no safety capture here; write one with `sprayplan safety DIR --simulate SCENE` "
                       "or bring infrared PNGs and radar PCDs into this layout (docs/safety.md)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
        mounts = {k: np.asarray(v, float) for k, v in meta["mounts"].items()}
        K = np.asarray(meta["infrared"]["K"], float)
        frames = tuple(meta["frames"])
    except (ValueError, KeyError, TypeError) as e:
        raise BadInput(path, f"not a safety.json (needs mounts, infrared.K, frames): {e}") from e
    for k, T in mounts.items():
        if T.shape != (4, 4):
            raise BadInput(path, f"mounts.{k} must be a 4x4 matrix, got shape {T.shape}")
    if "infrared" not in mounts or not any(r in mounts for r in RADARS):
        raise BadInput(path, f"mounts must include infrared and a radar; got {sorted(mounts)}")
    if K.shape != (3, 3) or not frames:
        raise BadInput(path, f"infrared.K must be 3x3 and frames non-empty; got {K.shape}, {len(frames)} frames")
    return SafetyCapture(root, mounts, K, frames, meta)
