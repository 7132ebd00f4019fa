"""The infrared detector's training code: SE-C3 network, decode, CIoU, the focal loss's dynamic weights."""

import numpy as np
import pytest
import torch


@pytest.fixture(scope="module")
def model():
    from training.infrared.config import IRConfig
    from training.infrared.model import IRYolo

    torch.manual_seed(0)
    return IRYolo(IRConfig()).eval()


def test_one_channel_input_three_scales_and_se_in_every_c3(model):
    from training.infrared.model import C3SE, SE

    with torch.no_grad():
        outs = model(torch.rand(1, 1, 288, 384))
    assert [tuple(o.shape) for o in outs] == [(1, 3, 8, 36, 48), (1, 3, 8, 18, 24), (1, 3, 8, 9, 12)]
    c3 = [m for m in model.modules() if isinstance(m, C3SE)]
    assert len(c3) == 8 and all(isinstance(m.se, SE) for m in c3)
    assert model.stem[0].in_channels == 1 and model.stem[0].out_channels == model.cfg.widths[0]
    se = SE(8, 4)
    y = torch.rand(1, 8, 5, 5)
    s = se.fc(y)
    assert torch.allclose(se(y), y * s) and s.shape == (1, 8, 1, 1)
    assert 0 <= float(s.min()) <= float(s.max()) <= 1


def test_decode_rows_and_onnx_agree(model, tmp_path):
    import onnxruntime as ort

    from training.infrared.model import ExportWrapper

    w = ExportWrapper(model).eval()
    x = torch.rand(1, 1, 288, 384)
    with torch.no_grad():
        rows = w(x).numpy()
    assert rows.shape == (1, 3 * (36 * 48 + 18 * 24 + 9 * 12), 8)
    r = rows[0]
    assert np.all(r[:, 2] >= r[:, 0]) and np.all(r[:, 3] >= r[:, 1])
    assert np.all(r[:, 5:] <= r[:, 4:5] + 1e-6)  # class scores are conf * p(class)
    path = tmp_path / "m.onnx"
    torch.onnx.export(w, x, str(path), input_names=["image"], output_names=["detections"], opset_version=17,
                      dynamo=False)
    out = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"image": x.numpy()})[0]
    assert np.abs(out - rows).max() < 1e-3


def test_ciou_and_the_loss():
    from training.infrared.config import IRConfig
    from training.infrared.loss import IRLoss, ciou
    from training.infrared.model import IRYolo

    a = torch.tensor([[10.0, 10.0, 4.0, 6.0]])
    assert float(ciou(a, a)) == pytest.approx(1.0, abs=1e-6)
    far = torch.tensor([[30.0, 10.0, 4.0, 6.0]])
    assert float(ciou(a, far)) < 0  # disjoint: IoU 0 minus the centre-distance penalty
    cfg = IRConfig()
    torch.manual_seed(1)
    m = IRYolo(cfg)
    loss_fn = IRLoss(cfg)
    x = torch.rand(2, 1, 96, 128)
    t = torch.tensor([[0, 0, 50.0, 45.0, 30.0, 70.0], [1, 1, 80.0, 50.0, 60.0, 40.0]])
    got = loss_fn.assign(t, 0, (12, 16))
    assert got is not None and len(got[0]) >= 3  # the centre cell and two neighbours at least
    loss, parts = loss_fn(m(x), t)
    loss.backward()
    assert np.isfinite(float(loss)) and all(np.isfinite(parts))
    # dynamic weights: alpha = N_neg / N, beta = N_pos / N, smoothed
    f = IRLoss(cfg)
    a1, b1 = f._dynamic(10, 990)
    assert a1 == pytest.approx(0.99) and b1 == pytest.approx(0.01)
    a2, b2 = f._dynamic(110, 890)
    assert b1 < b2 < 0.11 and a2 + b2 == pytest.approx(1.0)


def test_a_few_steps_reduce_the_loss():
    from training.infrared.config import IRConfig
    from training.infrared.loss import IRLoss
    from training.infrared.model import IRYolo

    torch.manual_seed(2)
    cfg = IRConfig()
    m = IRYolo(cfg).train()
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    loss_fn = IRLoss(cfg)
    x = torch.full((2, 1, 96, 128), 0.3)
    x[0, :, 20:80, 30:50] = 0.7  # a warm person-shaped blob
    x[1, :, 30:80, 60:110] = 0.9
    t = torch.tensor([[0, 0, 40.0, 50.0, 20.0, 60.0], [1, 1, 85.0, 55.0, 50.0, 50.0]])
    losses = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # on a loaded 2-core machine two threads spin against each other
    try:
        for _ in range(15):
            opt.zero_grad()
            loss, _ = loss_fn(m(x), t)
            loss.backward()
            opt.step()
            losses.append(float(loss))
    finally:
        torch.set_num_threads(threads)
    assert min(losses[-3:]) < 0.8 * losses[0], losses


def test_invisible_boxes_are_set_aside_as_voc_difficult():
    from perception.metrics import mean_average_precision
    from training.infrared.evaluate import map_with_difficult

    # image a: one visible and one invisible box of class 0; image b: one visible box
    truth = {"a": [([0, 0, 10, 10], 0), ([50, 50, 60, 60], 0)], "b": [([0, 0, 10, 10], 0)]}
    hard = {"a": [False, True], "b": [False]}
    dets = {"a": [([0, 0, 10, 10], 0.9, 0), ([50, 50, 60, 60], 0.8, 0), ([100, 100, 110, 110], 0.7, 0)],
            "b": [([0, 0, 10, 10], 0.6, 0)]}
    m, per = map_with_difficult(dets, truth, hard)
    # by hand: the detection on the invisible box is ignored; TP 0.9, FP 0.7, TP 0.6 over 2
    # positives: precision 1 at recall 0.5, 2/3 at recall 1 -> AP = 0.5 + 0.5 * 2/3
    assert m == pytest.approx(0.5 + 0.5 * 2 / 3) and per[0]["positives"] == 2 and per[0]["ignored"] == 1
    # without difficult boxes it is the plain VOC mAP
    plain, _ = mean_average_precision(dets, truth)
    same, _ = map_with_difficult(dets, truth, {"a": [False, False], "b": [False]})
    assert same == pytest.approx(plain)
    # plain VOC: 3 positives, TP TP FP TP -> AP = 1/3 + 1/3 + 1/3 * 3/4
    assert plain == pytest.approx(2 / 3 + 0.25)


def test_box_contrast_and_set_concatenation(tmp_path):
    from training.infrared.data import box_contrast, concat_ir_sets, load_ir_meta, load_ir_set

    clean = np.full((40, 40), 90, np.uint8)
    inst = np.full((40, 40), -1, np.int16)
    inst[10:20, 10:14] = 0
    inst[25:35, 25:30] = 1
    clean[10:20, 10:14] = 91  # one grey level: invisible
    clean[25:35, 25:30] = 130  # a warm thing
    assert box_contrast(clean, inst, 0) == pytest.approx(1.0)
    assert box_contrast(clean, inst, 1) == pytest.approx(40.0)
    for i, n in enumerate((2, 3)):
        np.savez_compressed(tmp_path / f"{i}.npz", images=np.full((n, 4, 4), i, np.uint8),
                            boxes=np.ones((n, 4), np.float32), classes=np.full(n, i), counts=np.ones(n, int),
                            kinds=np.zeros(n, int), contrast=np.full(n, 5.0 * i, np.float32))
    out = concat_ir_sets([tmp_path / "0.npz", tmp_path / "1.npz"], tmp_path / "all.npz")
    imgs, boxes, classes = load_ir_set(out)
    kinds, contrast = load_ir_meta(out)
    assert len(imgs) == 5 and [int(c[0]) for c in classes] == [0, 0, 1, 1, 1]
    assert [float(c[0]) for c in contrast] == [0, 0, 5, 5, 5] and len(kinds) == 5


def test_model_card_names_one_command_per_stage():
    from training.infrared.card import card_text

    t = {"map50": 0.9, "ap50": {"person": 1.0}, "positives": {"person": 3}, "images": 2, "latency_ms_median": 4.0,
         "cpu_ms_median": 4.0, "threads": 1}
    m = {"config": {"input_size": [384, 288], "widths": [8, 16, 32, 64, 128], "se_ratio": 4, "strides": [8, 16, 32],
                    "classes": ["person"], "smooth_l1": 0.5, "gamma": 2.0, "ema": 0.9},
         "test": t, "train_subset": {"map50": 0.95}, "parameters": 1, "train_images": 2100, "epochs": 56,
         "full_epochs": 8, "train_time_s": 1, "sha256": "x",
         "schedule": [{"epochs": 36, "full_epochs": 4, "lr": 0.003, "neg_floor": 0.0},
                      {"epochs": 20, "full_epochs": 4, "lr": 0.001, "neg_floor": 0.25, "val_every": 4,
                       "train_set": "ir_train_250_100.npz"}]}
    card = card_text(m)
    assert "python -m training.infrared.train --train-scenes 100 --obstacle-scenes 0 --epochs 36" in card
    assert ("--init training/data/runs/ir_yolo_se/ir_yolo_se.pt --train-scenes 250 --obstacle-scenes 100 "
            "--epochs 20 --full-epochs 4 --lr 0.001 --val-every 4 --neg-floor 0.25") in card
