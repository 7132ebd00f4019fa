"""Relocalization training (issue 10): loss, model, one short training run, ONNX export, train-reloc CLI."""

import json
import math

import numpy as np
import pytest
import torch

from tests.test_reloc import SHORT
from tests.tolerances import TOL


def test_loss_is_zero_at_the_truth_and_wraps_yaw():
    from training.reloc.loss import reloc_loss

    y = torch.tensor([[10.0, 1.0, 2.0, 3.1]])
    assert float(reloc_loss(y, y)) == 0.0
    wrapped = y + torch.tensor([[0.0, 0.0, 0.0, 2 * math.pi]])
    assert float(reloc_loss(wrapped, y)) < 1e-9
    dz = float(reloc_loss(y + torch.tensor([[0.0, 0.0, 0.5, 0.0]]), y, lam=0.5))
    dx = float(reloc_loss(y + torch.tensor([[0.5, 0.0, 0.0, 0.0]]), y))
    assert dz == pytest.approx(0.5 * dx)
    big = float(reloc_loss(y + torch.tensor([[10.0, 0.0, 0.0, 0.0]]), y))
    assert big == pytest.approx(10.0 - 0.5)  # Huber: linear beyond delta = 1 m


def test_model_has_the_six_blocks_of_table_1_and_stays_in_its_pose_box():
    from training.reloc.model import KERNELS, RelocNet

    assert [len(k) for k in KERNELS] == [1, 2, 2, 3, 3, 3] and KERNELS[0] == (7,)
    m = RelocNet(center=(50.0, 0.0, 2.0, 0.0), scale=(50.0, 1.5, 0.2, 0.3)).eval()
    with torch.no_grad():
        out = m(torch.rand(2, 9, 448, 448))
    assert out.shape == (2, 4)
    assert (out[:, 0] >= 0).all() and (out[:, 0] <= 100).all() and (out[:, 3].abs() <= 0.3).all()
    assert len(m.blocks) == 6 and sum(p.numel() for p in m.parameters()) < 2_000_000


@pytest.mark.slow  # about 10 s of CPU; over 20 s on the shared machine
def test_one_training_step_and_onnx_export_agree(tmp_path):
    import onnxruntime as ort

    from sim.long_tunnel import LongTunnel
    from training.reloc.data import SimSource, batch
    from training.reloc.train import export_onnx, train

    src = SimSource(LongTunnel(SHORT))
    model, hist = train(src, steps=2, batch_size=2, seed=3, log=lambda s: None)
    assert len(hist) == 2 and all(np.isfinite(hist))
    path = tmp_path / "m.onnx"
    sha = export_onnx(model, path)
    assert len(sha) == 64 and path.stat().st_size < 8 * 2**20
    x = batch(src, src.poses(2, 1), seed=1)
    with torch.no_grad():
        ref = model(torch.from_numpy(x)).numpy()
    got = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"slices": x})[0]
    assert np.abs(got - ref).max() < TOL["reloc_onnx_vs_torch_m"]


def test_cli_train_reloc_makes_the_map_use_its_model(tmp_path, capsys):
    from perception.reloc import RelocMap, find_model
    from sim.long_tunnel import LongTunnel
    from sim.pcd import pcd_bytes
    from sprayplan.cli import main

    tunnel = LongTunnel(SHORT)
    P, I = tunnel.build_map()
    (tmp_path / "map.pcd").write_bytes(pcd_bytes(P, I, np.zeros(len(P), np.uint16)))
    assert main(["train-reloc", "--map", str(tmp_path / "map.pcd"), "--steps", "1", "--batch", "2"]) == 0
    model = tmp_path / "map.reloc.onnx"
    meta = json.loads(model.with_suffix(".json").read_text())
    assert meta["map_sha256"] == RelocMap(P).sha256 and RelocMap(P).matches(meta["map_sample"])
    assert find_model(RelocMap.load(tmp_path / "map.pcd")) == model
    sc = tunnel.scan_at([30.0, 0.0, 2.0, 0.0], seed=2)
    (tmp_path / "scan.pcd").write_bytes(pcd_bytes(sc.points, sc.intensity, sc.ring))
    out = tmp_path / "pose.json"
    assert main(["relocalize", str(tmp_path / "scan.pcd"), "--map", str(tmp_path / "map.pcd"),
                 "--out", str(out)]) == 0
    pose = json.loads(out.read_text())
    assert pose["model"].endswith("map.reloc.onnx")  # a one-step model's prior is usually rejected:
    assert pose["method"] == "regressor+icp" or "regressor prior rejected" in pose["method"]
    assert "falling back" not in capsys.readouterr().err
    assert main(["train-reloc", "--map", str(tmp_path / "map.pcd"), "--steps", "0"]) == 2


def test_training_resumes_from_its_checkpoint_and_keeps_the_best_validation(tmp_path):
    from sim.long_tunnel import LongTunnel
    from training.reloc.data import SimSource
    from training.reloc.train import train

    src = SimSource(LongTunnel(SHORT))
    ck = tmp_path / "ck.pt"
    _, h1 = train(src, steps=1, batch_size=1, seed=3, log=lambda s: None, checkpoint=ck, checkpoint_every=1,
                  validation=1)
    assert ck.is_file() and len(h1) == 1
    model, h2 = train(src, steps=2, batch_size=1, seed=3, lr=5e-4, log=lambda s: None, checkpoint=ck,
                      checkpoint_every=1, validation=1)
    assert len(h2) == 2 and h2[:1] == h1  # the first step comes from the checkpoint, not again
    steps = [k for k, _, _ in model.validation]
    assert steps == [1, 2]
    best = min(model.validation, key=lambda v: v[1] / 1.0 + v[2] / 2.0)  # in units of the targets
    assert model.best_step == best[0]
    st = torch.load(ck, weights_only=False)
    assert st["step"] == 2 and st["lr"] == 5e-4 and st["seconds"] > 0
