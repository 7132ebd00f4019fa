"""Median arch-detection time per 640x480 image: shipped int8 model vs the full-size float model.

Plain script (make bench). Both models run in the same process on the same image through
perception.detection.ArchDetector (letterbox + onnxruntime + decode + NMS), 2 threads. The
full-size float baseline is training/data/runs/<name>/<name>_full.onnx when `make train`
has run here, else the same architecture exported now with seeded random weights (speed does
not depend on the weight values).
"""

import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from perception.detection import ArchDetector, default_model_path

RUNS = 100
THREADS = 2


def median_ms(det, img):
    for _ in range(10):
        det.detect(img)
    t = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        det.detect(img)
        t.append(time.perf_counter() - t0)
    return float(np.median(t) * 1000), float(np.percentile(t, 90) * 1000)


def baseline(tmp):
    shipped = default_model_path()
    name = shipped.stem.removesuffix("_int8")
    run = Path(__file__).resolve().parent.parent / "training" / "data" / "runs" / name
    found = {k: run / f"{name}_{k}.onnx" for k in ("full", "pruned")}
    if all(p.is_file() for p in found.values()):
        return {"full fp32 (trained)": found["full"], "pruned fp32 (trained)": found["pruned"]}
    import torch

    from training.config import DetectorConfig
    from training.export import export_onnx
    from training.model import Detector

    torch.manual_seed(0)
    return {"full fp32 (random weights)": export_onnx(Detector(DetectorConfig()).eval(), Path(tmp) / "full.onnx")}


def main():
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 255, (480, 640), dtype=np.uint8), (0, 0), 3)
    with tempfile.TemporaryDirectory() as tmp:
        models = {**baseline(tmp), "shipped int8": default_model_path()}
        rows = []
        for label, path in models.items():
            det = ArchDetector(path, threads=THREADS)
            med, p90 = median_ms(det, img)
            rows.append((label, path.stat().st_size / 1e6, med, p90))
    base = rows[0][2]
    print(f"arch detection, 640x480 grey, {RUNS} runs, onnxruntime {THREADS} threads")
    print(f"{'model':<28}{'size MB':>9}{'median ms':>11}{'p90 ms':>9}{'vs first':>10}")
    for label, mb, med, p90 in rows:
        print(f"{label:<28}{mb:>9.2f}{med:>11.2f}{p90:>9.2f}{med / base:>9.2f}x")


if __name__ == "__main__":
    main()
