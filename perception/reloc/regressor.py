"""The trained pose regressor, run with onnxruntime on the CPU, and how a map finds its model.

A model is ``NAME.onnx`` (input ``slices`` (B, 9, 448, 448) float32 from ``project_slices``,
output ``pose`` (B, 4): x, y, z [m] and yaw [rad] of the LiDAR in the map frame) with
``NAME.json`` beside it holding at least ``map_sha256``, the fingerprint of the map it was
trained for, and ``map_sample`` (``RelocMap.sample``). ``find_model(reloc_map)`` looks for
``<map file stem>.reloc.onnx`` next to the map (what ``sprayplan train-reloc`` writes), then for
a shipped model in ``perception/models/`` whose ``map_sha256`` matches, or whose ``map_sample``
the map matches (``RelocMap.matches``: the simulated map built on another machine).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput, SprayplanError
from perception.reloc.projection import project_slices

__all__ = ["MODELS", "PoseRegressor", "find_model"]

MODELS = Path(__file__).resolve().parent.parent / "models"


class PoseRegressor:
    """An ONNX pose regressor (``threads`` intra-op threads, 2 by default: the rig's budget)."""

    def __init__(self, path: str | Path, threads: int = 2) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise BadInput(self.path, "no such ONNX model")
        meta = self.path.with_suffix(".json")
        self.meta = json.loads(meta.read_text()) if meta.is_file() else {}
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        # no busy-waiting of the pool's threads after a run: they would take the cores the ICP
        # that follows needs (on 2 cores the refinement's CPU time rose by a third)
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own Fail / InvalidGraph types
            raise BadInput(self.path, f"onnxruntime could not load it ({e}); re-export it with "
                                      "sprayplan train-reloc") from e
        self.input = self.session.get_inputs()[0].name

    def predict_slices(self, slices: np.ndarray) -> np.ndarray:
        """(B, 4) poses for (B, 9, 448, 448) inputs."""
        x = np.ascontiguousarray(slices, np.float32)
        if x.ndim == 3:
            x = x[None]
        if x.shape[1:] != (9, 448, 448):
            raise BadInput("slices", f"expected (B, 9, 448, 448), got {x.shape}")
        try:
            return self.session.run(None, {self.input: x})[0]
        except Exception as e:
            raise SprayplanError(f"onnxruntime failed on {self.path}: {e}") from e

    def predict(self, points: np.ndarray, intensity: np.ndarray | None = None) -> np.ndarray:
        """Pose [x, y, z, yaw] of one scan (points (N, 3) in the sensor frame)."""
        return self.predict_slices(project_slices(points, intensity))[0].astype(float)


def find_model(reloc_map, models: Path = MODELS) -> Path | None:
    """The ONNX model trained for ``reloc_map``, or None."""
    if reloc_map.path is not None:
        side = reloc_map.path.with_name(reloc_map.path.stem + ".reloc.onnx")
        if side.is_file():
            return side
    cards = []
    for meta in sorted(Path(models).glob("reloc*.json")):
        try:
            card = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(card, dict) and meta.with_suffix(".onnx").is_file():
            cards.append((meta, card))
    for meta, card in cards:
        if card.get("map_sha256") == reloc_map.sha256:
            return meta.with_suffix(".onnx")
    for meta, card in cards:
        if isinstance(card.get("map_sample"), dict) and reloc_map.matches(card["map_sample"]):
            return meta.with_suffix(".onnx")
    return None
