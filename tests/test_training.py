"""The training code runs end to end on a few images, so that it cannot rot."""

import numpy as np
import pytest
import torch

from kinematics.errors import BadInput
from tests.tolerances import TOL
from training.config import DetectorConfig
from training.datasets import load_folder, load_voc, load_yolo, write_yolo
from training.model import Detector, ExportWrapper
from training.prune import prune

SMALL = DetectorConfig(stem=8, stages=(8, 16, 16, 24), mids=(4, 8, 8, 12), route=8, head=(16, 16))


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    from training.render import render_set

    return render_set(tmp_path_factory.mktemp("sim") / "set", 4, seed=424242, condition="train", per_scene=4)


def test_rendered_set_has_boxes(rendered):
    items = load_yolo(rendered)
    assert len(items) == 4
    assert sum(len(i.boxes) for i in items) >= 4
    for it in items:
        b = it.boxes
        assert np.all(b[:, 2] > b[:, 0]) and np.all(b[:, 3] > b[:, 1])
        assert np.all(b >= -0.01) and np.all(b[:, [0, 2]] <= 640.01) and np.all(b[:, [1, 3]] <= 480.01)


def test_arch_boxes_leave_out_corner_specks():
    from training.render import arch_boxes

    inst = np.full((48, 64), -1, np.int16)
    inst[10:20, 5:30] = 0  # an arch split by a pipe in front: two large pieces, one box
    inst[10:20, 34:60] = 0
    inst[0, 0] = inst[47, 63] = inst[46, 1] = 0  # specks in the corners
    inst[45:48, 60:64] = 1  # an arch seen only as a few corner pixels: no box
    inst[30:40, 10:20] = 2
    inst[47, 0] = 2
    assert arch_boxes(inst).tolist() == [[5, 10, 60, 20], [10, 30, 20, 40]]


def test_train_step_prune_export_quantize(rendered, tmp_path):
    from perception.detection import ArchDetector
    from training.export import export_onnx, quantize
    from training.loss import YoloLoss
    from training.train import _batch, load_arrays, train_step

    torch.manual_seed(0)
    items = load_yolo(rendered)
    imgs, targets = load_arrays(items, SMALL.input_size)
    model = Detector(SMALL)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    loss_fn = YoloLoss(SMALL)
    x, ts = _batch(imgs, targets, range(len(imgs)), np.random.default_rng(0), False)
    losses = [train_step(model, opt, loss_fn, x, ts) for _ in range(8)]
    assert np.all(np.isfinite(losses)) and losses[-1] < losses[0]
    small = prune(model, [x], 0.9)
    assert small.cfg.stages == (8, 15, 15, 22)
    f = export_onnx(small.eval(), tmp_path / "m.onnx")
    q = quantize(f, tmp_path / "q.onnx", [x[:1].numpy()], small.cfg)
    for path in (f, q):
        det = ArchDetector(path, score_threshold=0.0)
        assert det.classes == ("arch",) and det.input_size == SMALL.input_size
        out = det.raw(x[:1].numpy())
        assert out.shape == (len(SMALL.anchors) * 16 * 12, 6)


def test_prune_keeping_everything_is_the_same_network():
    torch.manual_seed(1)
    model = Detector(SMALL).eval()
    for m in model.modules():  # non-trivial batch-norm statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    x = torch.rand(2, 1, 192, 256)
    same = prune(model, [x], 1.0).eval()
    assert same.cfg == model.cfg
    assert torch.allclose(same(x), model(x), atol=1e-5)
    pruned = prune(model, [x], 0.5).eval()
    assert pruned.cfg.stages == (4, 8, 8, 12) and pruned(x).shape == model(x).shape


def test_onnx_matches_torch(tmp_path):
    import onnxruntime as ort

    from training.export import export_onnx

    torch.manual_seed(2)
    model = Detector(SMALL).eval()
    f = export_onnx(model, tmp_path / "m.onnx")
    x = torch.rand(1, 1, 192, 256)
    ours = ort.InferenceSession(str(f)).run(None, {"image": x.numpy()})[0]
    ref = ExportWrapper(model).eval()(x).detach().numpy()
    assert np.max(np.abs(ours - ref)) < TOL["onnx_vs_torch"]


def test_head_allows_more_classes():
    import dataclasses

    cfg = dataclasses.replace(SMALL, classes=("arch", "lattice_girder"))
    out = ExportWrapper(Detector(cfg).eval())(torch.rand(1, 1, 192, 256))
    assert out.shape[-1] == 5 + 2


def test_yolo_and_voc_readers(tmp_path):
    img = np.full((100, 200), 90, np.uint8)
    write_yolo(tmp_path / "y", "a", img, np.array([[10, 20, 110, 60]]))
    (items,) = load_folder(tmp_path / "y")
    assert np.allclose(items.boxes, [[10, 20, 110, 60]], atol=1e-3)
    voc = tmp_path / "v"
    voc.mkdir()
    import cv2

    cv2.imwrite(str(voc / "b.jpg"), img)
    (voc / "b.xml").write_text("<annotation><filename>b.jpg</filename><object><name>arch</name><bndbox>"
                               "<xmin>11</xmin><ymin>21</ymin><xmax>110</xmax><ymax>60</ymax></bndbox>"
                               "</object></annotation>")
    (v,) = load_folder(voc)
    assert np.allclose(v.boxes, [[10, 20, 110, 60]]) and v.classes.tolist() == [0]
    (voc / "b.xml").write_text("<annotation><filename>b.jpg</filename><object><name>bolt</name>"
                               "<bndbox><xmin>1</xmin><ymin>1</ymin><xmax>5</xmax><ymax>5</ymax></bndbox>"
                               "</object></annotation>")
    with pytest.raises(BadInput, match="'bolt' is not one of arch"):
        load_voc(voc)
    (tmp_path / "y" / "labels" / "a.txt").write_text("0 0.5 0.5\n")
    with pytest.raises(BadInput, match="line 1"):
        load_yolo(tmp_path / "y")


def test_config_roundtrip_and_guards():
    assert DetectorConfig.from_json(SMALL.to_json()) == SMALL
    with pytest.raises(BadInput, match="multiples"):
        DetectorConfig(input_size=(250, 192)).validate()


def test_training_all_is_importable():
    import training

    assert training.__all__ == sorted(training.__all__)
    assert training.require_torch() is torch
