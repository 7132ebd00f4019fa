"""perception.detection: letterbox, NMS, the record; the shipped model on fresh renders and a real image."""

import json

import cv2
import numpy as np
import pytest

from kinematics.errors import BadInput
from perception.detection import ArchDetector, Detection, default_model_path, letterbox, nms, unletterbox
from sprayplan.cli import main
from tests.conftest import SHARED

REAL = SHARED / "data/real/bjsubway_natm_tunnel/tunnel.png"
MAP_FLOOR = 0.9  # measured 0.971 on these 18 images (earlier models: 0.972, 0.922); a broken model gives ~0


@pytest.fixture(scope="module")
def detector():
    return ArchDetector()


def test_letterbox_roundtrip():
    img = np.zeros((480, 640), np.uint8)
    canvas, s, pad = letterbox(img, (256, 256))
    assert canvas.shape == (256, 256) and s == pytest.approx(0.4) and pad == (0.0, 32.0)
    boxes = np.array([[10.0, 20.0, 300.0, 400.0]])
    back = unletterbox(boxes * s + [pad[0], pad[1], pad[0], pad[1]], s, pad, img.shape)
    assert np.allclose(back, boxes)


def test_nms_hand_case():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 0, 30, 10], [0, 0, 10, 9.5]])
    scores = np.array([0.9, 0.8, 0.7, 0.95])
    assert nms(boxes, scores, 0.5).tolist() == [3, 2]
    assert nms(boxes, scores, 0.99).tolist() == [3, 0, 1, 2]


def test_detection_record():
    d = Detection((1.0, 2.0, 3.0, 4.0), 0.5).validate()
    assert d.to_dict() == {"box": [1.0, 2.0, 3.0, 4.0], "score": 0.5, "class": "arch"}
    with pytest.raises(BadInput, match="x1 <= x2"):
        Detection((3.0, 2.0, 1.0, 4.0), 0.5).validate()


def test_shipped_model_is_small_and_loads_once(detector):
    assert default_model_path().stat().st_size <= 2.5e6
    assert detector.classes == ("arch",)
    s = detector.session
    detector.detect(np.zeros((480, 640), np.uint8))
    assert detector.session is s


def test_bad_model_file(tmp_path):
    with pytest.raises(BadInput, match="not found"):
        ArchDetector(tmp_path / "none.onnx")
    (tmp_path / "bad.onnx").write_bytes(b"nonsense")
    with pytest.raises(BadInput, match="onnxruntime cannot load"):
        ArchDetector(tmp_path / "bad.onnx")


def test_shipped_model_map_on_fresh_renders(tmp_path, detector):
    """mAP@0.5 on 18 frontal images rendered now with seed 777 (never used in training)."""
    from training.evaluate import evaluate_folder
    from training.render import render_set

    folder = render_set(tmp_path / "fresh", 18, seed=777, condition="frontal", per_scene=6)
    r = evaluate_folder(default_model_path(), folder)
    assert r["boxes"] > 18
    assert r["map50"] >= MAP_FLOOR, r


def test_real_tunnel_image_runs(detector):
    img = cv2.imread(str(REAL), cv2.IMREAD_UNCHANGED)
    assert img is not None, f"shared data missing: {REAL}"
    dets = detector.detect(img)
    h, w = img.shape[:2]
    for d in dets:
        d.validate()
        assert 0 <= d.box[0] <= d.box[2] <= w and 0 <= d.box[1] <= d.box[3] <= h


def test_detect_cli(tmp_path):
    from training.render import render_set

    folder = render_set(tmp_path / "set", 2, seed=778, condition="frontal", per_scene=2)
    cap = tmp_path / "cap"
    (cap / "camera").mkdir(parents=True)
    names = sorted(p.name for p in (folder / "images").iterdir())
    for k, n in enumerate(names):
        (cap / "camera" / f"{k:03d}.png").write_bytes((folder / "images" / n).read_bytes())
    (cap / "captures.json").write_text(json.dumps({"captures": [
        {"id": k, "image": f"camera/{k:03d}.png"} for k in range(len(names))]}))
    out = tmp_path / "detections.json"
    assert main(["detect", str(cap), "--out", str(out), "--overlay", str(tmp_path / "ov")]) == 0
    data = json.loads(out.read_text())
    assert [i["file"] for i in data["images"]] == ["camera/000.png", "camera/001.png"]
    assert all(set(d) == {"box", "score", "class"} for i in data["images"] for d in i["detections"])
    assert sum(len(i["detections"]) for i in data["images"]) >= 2
    assert (tmp_path / "ov" / "000_overlay.png").is_file()


def test_detect_cli_bad_input(tmp_path, capsys):
    assert main(["detect", str(tmp_path / "missing"), "--out", str(tmp_path / "d.json")]) == 2
    assert "not a folder" in capsys.readouterr().err
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "captures.json").write_text("{}")
    assert main(["detect", str(tmp_path / "c"), "--out", str(tmp_path / "d.json")]) == 2


def test_public_api_is_sorted_and_importable():
    import perception.detection as pkg

    assert list(pkg.__all__) == sorted(pkg.__all__)
    assert all(getattr(pkg, n) is not None for n in pkg.__all__)
