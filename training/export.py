"""ONNX export (detector + decode in one graph) and 8-bit quantisation with onnxruntime.

The exported graph: input ``image`` (1, 1, H, W) float32 grey in [0, 1]; output
``detections`` (1, A, 5 + N) (perception/detection/detector.py). Metadata
``detector_config`` holds the ``DetectorConfig`` JSON. Quantisation is onnxruntime's static
QDQ quantisation of the convolutions (weights int8 per channel, activations uint8),
calibrated on training images; the decode stays in float.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinematics.errors import SprayplanError
from training import require_torch

__all__ = ["export_onnx", "quantize"]


def _set_meta(path: Path, cfg, extra: dict | None = None) -> None:
    import onnx

    m = onnx.load(str(path))
    del m.metadata_props[:]
    for k, v in {"detector_config": cfg.to_json(), **(extra or {})}.items():
        p = m.metadata_props.add()
        p.key, p.value = k, str(v)
    onnx.save(m, str(path))


def export_onnx(model, path: str | Path, extra: dict | None = None) -> Path:
    """Write ``model`` (a training.model.Detector) as ONNX to ``path``."""
    torch = require_torch()
    from training.model import ExportWrapper

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = model.cfg.input_size
    wrapper = ExportWrapper(model).eval()
    try:
        torch.onnx.export(wrapper, torch.zeros(1, 1, h, w), str(path), input_names=["image"],
                          output_names=["detections"], opset_version=17, dynamo=False)
    except Exception as e:
        raise SprayplanError(f"ONNX export failed: {e}") from e
    _set_meta(path, model.cfg, extra)
    return path


class _Reader:
    def __init__(self, batches: list[np.ndarray]) -> None:
        self.it = iter(batches)

    def get_next(self):
        x = next(self.it, None)
        return None if x is None else {"image": x}


def quantize(src: str | Path, dst: str | Path, calibration: list[np.ndarray], cfg) -> Path:
    """Static int8 quantisation of ``src`` into ``dst``, calibrated on (1, 1, H, W) inputs."""
    try:
        from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process
    except ImportError as e:
        raise SprayplanError("quantisation needs the 'onnx' package: install the 'train' extra") from e
    src, dst = Path(src), Path(dst)
    pre = dst.with_suffix(".pre.onnx")
    try:
        quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
        quantize_static(str(pre), str(dst), _Reader(calibration), quant_format=QuantFormat.QDQ,
                        per_channel=True, weight_type=QuantType.QInt8, activation_type=QuantType.QUInt8,
                        op_types_to_quantize=["Conv"], calibrate_method=CalibrationMethod.MinMax)
    except Exception as e:
        raise SprayplanError(f"onnxruntime quantisation failed: {e}") from e
    finally:
        pre.unlink(missing_ok=True)
    _set_meta(dst, cfg, {"quantized": "int8 QDQ (Conv), onnxruntime.quantization"})
    return dst
