"""Train the relocalization regressor, export ONNX, evaluate on a held-out drive, write the card.

``python -m training.reloc.train`` (the shipped ``perception/models/reloc_long_tunnel.onnx``):
scans ray-cast in ``sim.long_tunnel`` with fresh seeded poses and noise every step (seeds
(seed, step)); held-out drive: seed 900 + (never a training seed). Optimiser as the seed (4.1):
Adam, learning rate 1e-3 with Keras-style inverse-time decay 2e-4 per step, batch 16, and the
Huber loss of ``training.reloc.loss``. ``sprayplan train-reloc --map MAP`` calls ``train`` with
scans cut from that map instead (``MapSource``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from training import require_torch

__all__ = ["export_onnx", "main", "train"]

MODELS = Path(__file__).resolve().parents[2] / "perception" / "models"


def train(source, steps: int, batch_size: int = 16, seed: int = 0, lr: float = 1e-3, decay: float = 2e-4,
          widths=(8, 12, 24, 32, 48, 64), minutes: float | None = None, log=print):
    """Train a ``RelocNet`` on ``source`` for ``steps`` steps or until ``minutes`` have passed.

    Returns (model, loss history).
    """
    torch = require_torch()
    from training.reloc.data import batch
    from training.reloc.loss import reloc_loss
    from training.reloc.model import RelocNet

    torch.manual_seed(seed)
    center = (source.lo + source.hi) / 2
    scale = (source.hi - source.lo) / 2 * 1.1
    model = RelocNet(tuple(center), tuple(scale), widths=widths)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda it: 1.0 / (1.0 + decay * it))
    hist = []
    t0 = time.time()
    model.train()
    for step in range(steps):
        poses = source.poses(batch_size, (seed, step))
        x = torch.from_numpy(batch(source, poses, seed * 1_000_003 + step))
        y = torch.from_numpy(poses.astype(np.float32))
        loss = reloc_loss(model(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        hist.append(float(loss.detach()))
        out_of_time = minutes is not None and time.time() - t0 > 60 * minutes
        if step % 25 == 0 or step == steps - 1 or out_of_time:
            log(f"step {step}/{steps} loss {np.mean(hist[-25:]):.4f} ({time.time() - t0:.0f} s)")
        if out_of_time:
            break
    model.eval()
    return model, hist


def export_onnx(model, path: Path) -> str:
    """Write ``model`` as ONNX (input ``slices`` (B, 9, 448, 448), output ``pose`` (B, 4)); sha256."""
    torch = require_torch()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, 9, 448, 448)
    torch.onnx.export(model, (dummy,), str(path), input_names=["slices"], output_names=["pose"],
                      dynamic_axes={"slices": {0: "batch"}, "pose": {0: "batch"}}, opset_version=17,
                      dynamo=False)
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv=None) -> int:
    """Train on the simulated long tunnel and ship the model with its metrics and card."""
    ap = argparse.ArgumentParser(prog="python -m training.reloc.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=None, help="stop training after this many minutes")
    ap.add_argument("--out", type=Path, default=MODELS)
    ap.add_argument("--name", default="reloc_long_tunnel")
    a = ap.parse_args(argv)
    torch = require_torch()
    torch.set_num_threads(a.threads)
    from perception.reloc.map import RelocMap
    from sim.long_tunnel import LongTunnel
    from training.reloc.data import SimSource

    tunnel = LongTunnel()
    P, I = tunnel.build_map()
    rmap = RelocMap(P, I)
    src = SimSource(tunnel)
    t0 = time.time()
    model, hist = train(src, a.steps, a.batch, a.seed, minutes=a.minutes)
    minutes = (time.time() - t0) / 60
    onnx_path = a.out / f"{a.name}.onnx"
    sha = export_onnx(model, onnx_path)
    meta = {"model": a.name, "map_sha256": rmap.sha256, "map": "sim.long_tunnel.LongTunnel().build_map()",
            "input": "slices (B, 9, 448, 448) float32, perception.reloc.project_slices",
            "output": "pose (B, 4): x, y, z [m], yaw [rad] of the LiDAR in the map frame",
            "pose_box": {"lo": src.lo.tolist(), "hi": src.hi.tolist()},
            "training": {"steps": len(hist), "max_steps": a.steps, "minutes_budget": a.minutes, "batch": a.batch,
                         "seed": a.seed, "scans": len(hist) * a.batch,
                         "minutes": round(minutes, 1), "threads": a.threads, "final_loss": float(np.mean(hist[-50:])),
                         "command": f"python -m training.reloc.train --steps {a.steps} --batch {a.batch} "
                                    f"--seed {a.seed}" + (f" --minutes {a.minutes}" if a.minutes else "")},
            "widths": list(model.widths), "sha256": sha, "bytes": onnx_path.stat().st_size}
    (a.out / f"{a.name}.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps(meta, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
