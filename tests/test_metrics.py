import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.metrics import average_precision, box_iou, evaluate_detections, mean_average_precision
from tests.tolerances import TOL


def test_iou_hand_values():
    iou = box_iou([[0, 0, 10, 10]], [[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 10, 9]])
    assert np.allclose(iou, [[1.0, 50 / 150, 0.0, 0.9]])


def test_hand_computed_case():
    truth = {"a": [[0, 0, 10, 10], [20, 0, 30, 10]], "b": [[0, 0, 10, 10]]}
    dets = {"a": [([0, 0, 10, 10], 0.9), ([1, 0, 11, 10], 0.8)],
            "b": [([50, 50, 60, 60], 0.7), ([0, 0, 10, 9], 0.6)]}
    r = evaluate_detections(dets, truth)
    # order TP, FP (duplicate), FP, TP: recall 1/3 1/3 1/3 2/3, precision 1 1/2 1/3 1/2
    assert np.allclose(r.curve_recall, [1 / 3, 1 / 3, 1 / 3, 2 / 3])
    assert np.allclose(r.curve_precision, [1, 1 / 2, 1 / 3, 1 / 2])
    assert r.ap == pytest.approx(1 / 3 * 1 + 1 / 3 * 0.5, abs=TOL["ap_exact"])
    assert r.precision == pytest.approx(0.5) and r.recall == pytest.approx(2 / 3)
    assert evaluate_detections({}, truth).ap == 0.0
    perfect = {k: [(b, 1.0) for b in v] for k, v in truth.items()}
    assert evaluate_detections(perfect, truth).ap == pytest.approx(1.0)


def _voc_reference(dets, truth, thr=0.5):
    """Independent reference: the loop structure of the PASCAL VOC devkit's voc_eval/voc_ap."""
    image_ids, confidence, BB = [], [], []
    for k, v in dets.items():
        for b, s in v:
            image_ids.append(k)
            confidence.append(s)
            BB.append(b)
    npos = sum(len(v) for v in truth.values())
    R = {k: {"bbox": np.array(v, float).reshape(-1, 4), "det": [False] * len(v)} for k, v in truth.items()}
    order = np.argsort(-np.array(confidence), kind="stable")
    tp, fp = np.zeros(len(order)), np.zeros(len(order))
    for d, i in enumerate(order):
        r = R.get(image_ids[i], {"bbox": np.zeros((0, 4)), "det": []})
        bb = np.array(BB[i], float)
        ovmax, jmax = -np.inf, -1
        for j, g in enumerate(r["bbox"]):
            iw = max(min(g[2], bb[2]) - max(g[0], bb[0]), 0.0)
            ih = max(min(g[3], bb[3]) - max(g[1], bb[1]), 0.0)
            inter = iw * ih
            uni = (bb[2] - bb[0]) * (bb[3] - bb[1]) + (g[2] - g[0]) * (g[3] - g[1]) - inter
            ov = inter / uni
            if ov > ovmax:
                ovmax, jmax = ov, j
        if ovmax >= thr and not r["det"][jmax]:
            tp[d] = 1
            r["det"][jmax] = True
        else:
            fp[d] = 1
    fp, tp = np.cumsum(fp), np.cumsum(tp)
    rec = tp / npos
    prec = tp / np.maximum(tp + fp, np.finfo(np.float64).eps)
    mrec = np.concatenate(([0.0], rec, [1.0]))
    mpre = np.concatenate(([0.0], prec, [0.0]))
    for i in range(mpre.size - 1, 0, -1):
        mpre[i - 1] = max(mpre[i - 1], mpre[i])
    i = np.where(mrec[1:] != mrec[:-1])[0]
    return np.sum((mrec[i + 1] - mrec[i]) * mpre[i + 1])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_matches_independent_voc_implementation(seed):
    rng = np.random.default_rng(seed)
    truth, dets = {}, {}
    for k in range(rng.integers(1, 5)):
        g = rng.uniform(0, 100, (rng.integers(1, 5), 2))
        gt = np.c_[g, g + rng.uniform(5, 40, g.shape)]
        truth[k] = gt.tolist()
        d = []
        for b in gt:
            for _ in range(rng.integers(0, 3)):
                d.append((b + rng.normal(0, 4, 4), float(rng.uniform())))
        for _ in range(rng.integers(0, 3)):
            p = rng.uniform(0, 100, 2)
            d.append((np.r_[p, p + 10], float(rng.uniform())))
        dets[k] = d
    ours = evaluate_detections(dets, truth).ap
    assert ours == pytest.approx(_voc_reference(dets, truth), abs=TOL["ap_exact"])


def test_map_averages_classes():
    truth = {"a": [([0, 0, 10, 10], 0), ([20, 0, 30, 10], 1)]}
    dets = {"a": [([0, 0, 10, 10], 0.9, 0), ([50, 50, 60, 60], 0.8, 1)]}
    m, per = mean_average_precision(dets, truth)
    assert per[0].ap == pytest.approx(1.0) and per[1].ap == 0.0 and m == pytest.approx(0.5)


def test_ap_of_curves():
    assert average_precision([0.5, 1.0], [1.0, 0.5]) == pytest.approx(0.75)


def test_public_api_is_sorted_and_importable():
    import perception.metrics as pkg

    assert list(pkg.__all__) == sorted(pkg.__all__)
    assert all(getattr(pkg, n) is not None for n in pkg.__all__)


def test_difficult_boxes_are_neither_positives_nor_false_positives():
    from perception.metrics.average_precision import evaluate_detections

    truth = {"a": [[0, 0, 10, 10], [50, 50, 60, 60]]}
    dets = {"a": [([0, 0, 10, 10], 0.9), ([50, 50, 60, 60], 0.8)]}
    plain = evaluate_detections(dets, truth)
    hard = evaluate_detections(dets, truth, difficult={"a": [False, True]})
    assert plain.positives == 2 and hard.positives == 1
    assert hard.detections == 1 and hard.ap == pytest.approx(1.0)
    # without the flag, missing the second box costs half the recall
    assert evaluate_detections({"a": dets["a"][:1]}, truth).ap == pytest.approx(0.5)
