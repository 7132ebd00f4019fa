"""The shipped infrared detector: its contract, detections on unseen simulated frames, its CPU cost."""

import json
import time

import numpy as np
import pytest

from tests.tolerances import TOL


@pytest.fixture(scope="module")
def detector():
    from perception.safety import InfraredDetector

    return InfraredDetector()


@pytest.fixture(scope="module")
def frames():
    import sim
    from perception.safety import HybridDenoiser
    from sim.safety_world import SafetyWorld

    den = HybridDenoiser.fast()
    out = []
    for k, (px, mx) in enumerate(((7.5, 12.0), (9.0, 6.5), (11.0, 8.0))):
        scene = sim.load_scene({"seed": 31000 + k, "obstacles": [
            {"kind": "person", "position": [px, 1.5 - k, 0.0]},
            {"kind": "machine", "position": [mx, -2.0 + k, 0.0], "yaw": 0.4 * k}]})
        w = SafetyWorld(scene)
        for i in range(2):
            f = w.frame(i, noise_std=10.0 + 10.0 * i).infrared
            labels = [w.obstacles[j].label for j in f.box_obstacles]
            out.append((den(f.image), f.boxes, labels))
    return out


def test_model_contract_and_card(detector):
    from perception.safety.detector import default_ir_model_path

    assert detector.classes == ("person", "machine", "obstacle") and detector.input_size == (384, 288)
    path = default_ir_model_path()
    card = path.with_suffix(".md").read_text()
    metrics = json.loads(path.with_suffix(".json").read_text())
    assert "SE" in card and "CIoU" in card and f"{metrics['test']['map50']:.3f}" in card
    assert path.stat().st_size < 8 * 2**20


def test_people_and_machines_found_on_unseen_frames(detector, frames):
    from perception.metrics import box_iou

    hit, total, wrong = 0, 0, 0
    for img, boxes, labels in frames:
        dets = detector.detect(img)
        for b, lab in zip(boxes, labels, strict=True):
            total += 1
            same = [d for d in dets if d.label == lab]
            if same and box_iou(np.array(b)[None], np.array([d.box for d in same])).max() >= 0.5:
                hit += 1
        for d in dets:  # a box on nothing at all is a false alarm
            if not len(boxes) or box_iou(np.array(d.box)[None], np.array(boxes)).max() < 0.1:
                wrong += 1
    assert hit / total >= 0.75, (hit, total)
    assert wrong <= len(frames) // 2


def test_cpu_cost_per_frame(detector, frames):
    img = frames[0][0]
    for _ in range(3):
        detector.detect(img)
    cpu = []
    for _ in range(15):
        c = time.process_time()
        detector.detect(img)
        cpu.append(time.process_time() - c)
    assert np.median(cpu) * 1e3 <= TOL["detector_latency_ms"]


@pytest.mark.slow  # renders 50 frames: about 15 s of CPU, more on the shared machine
def test_map_on_the_first_test_scenes_meets_the_target(tmp_path):
    """The first 10 scenes of the card's test set (seed 77), rendered afresh: mAP@0.5 >= the issue's 0.90."""
    from perception.safety.detector import default_ir_model_path
    from training.infrared.data import load_ir_set, render_ir_set
    from training.infrared.train import evaluate

    path = render_ir_set(tmp_path / "test10.npz", 10, 5, seed=77, workers=1)
    r = evaluate(default_ir_model_path(), *load_ir_set(path), latency=False)
    assert r["images"] == 50 and r["map50"] >= TOL["detector_map50_min"], r
    assert min(r["ap50"].values()) >= 0.75, r
