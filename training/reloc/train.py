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


def _validate(model, source, val: tuple) -> tuple[float, float]:
    """Median xy error [m] and median yaw error [deg] of ``model`` on the validation scans ``val``."""
    torch = require_torch()
    model.eval()
    with torch.no_grad():
        pred = np.concatenate([model(torch.from_numpy(val[0][i:i + 8])).numpy() for i in range(0, len(val[0]), 8)])
    model.train()
    dyaw = (pred[:, 3] - val[1][:, 3] + np.pi) % (2 * np.pi) - np.pi
    return float(np.median(np.hypot(*(pred[:, :2] - val[1][:, :2]).T))), float(np.degrees(np.median(np.abs(dyaw))))


def train(source, steps: int, batch_size: int = 16, seed: int = 0, lr: float = 1e-3, decay: float = 2e-4,
          widths=(8, 12, 24, 32, 48, 64), minutes: float | None = None, log=print,
          checkpoint: Path | None = None, checkpoint_every: int = 200, validation: int = 0, beta: float = 20.0):
    """Train a ``RelocNet`` on ``source`` for ``steps`` steps or until ``minutes`` have passed.

    ``checkpoint``: a file the model, optimiser and step are saved to every ``checkpoint_every``
    steps and at the end; if it exists, training resumes from it (same seeds per step, so a
    resumed run sees the scans an uninterrupted one would). ``validation``: that many scans at
    validation seeds (800 and 800_000 + k: neither training nor the bench's held-out drive) are
    scored every ``checkpoint_every`` steps; the returned model is the checkpoint with the lowest
    validation median error (the last one without validation).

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
    hist, vals, start, best, before = [], [], 0, None, 0.0
    checkpoint = None if checkpoint is None else Path(checkpoint)
    if checkpoint is not None and checkpoint.is_file():
        st = torch.load(checkpoint, weights_only=False)
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        sched.load_state_dict(st["sched"])
        hist, vals, start, best = st["hist"], st["vals"], st["step"], st["best"]
        before = st.get("seconds", 0.0)
        if lr != st.get("lr", 1e-3):  # a resumed run with another base rate continues the decay from there
            sched.base_lrs = [lr for _ in sched.base_lrs]
            for g in opt.param_groups:
                g["lr"] = lr / (1.0 + decay * sched.last_epoch)
        log(f"resumed from {checkpoint} at step {start} (base lr {lr:g})")
    val = None
    if validation:
        vp = source.poses(validation, 800)
        val = (batch(source, vp, 800_000), vp.astype(np.float32))

    def save(step: int) -> None:
        nonlocal best
        if val is not None:
            xy, yaw = _validate(model, source, val)
            vals.append((step, xy, yaw))
            score = xy / 1.0 + yaw / 2.0  # in units of the targets (1 m, 2 deg)
            log(f"step {step} validation median {xy:.3f} m, {yaw:.2f} deg")
            if best is None or score <= best["val"]:
                best = {"val": score, "step": step,
                        "model": {k: v.clone() for k, v in model.state_dict().items()}}
        if checkpoint is not None:
            checkpoint.parent.mkdir(parents=True, exist_ok=True)
            tmp = checkpoint.with_suffix(".tmp")
            torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                        "hist": hist, "vals": vals, "step": step, "best": best, "lr": lr,
                        "seconds": before + time.time() - t0}, tmp)
            tmp.replace(checkpoint)

    t0 = time.time()
    model.train()
    step = start
    for step in range(start, steps):
        poses = source.poses(batch_size, (seed, step))
        x = torch.from_numpy(batch(source, poses, seed * 1_000_003 + step))
        y = torch.from_numpy(poses.astype(np.float32))
        loss = reloc_loss(model(x), y, beta=beta)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        hist.append(float(loss.detach()))
        out_of_time = minutes is not None and time.time() - t0 > 60 * minutes
        if step % 25 == 0 or step == steps - 1 or out_of_time:
            log(f"step {step}/{steps} loss {np.mean(hist[-25:]):.4f} ({time.time() - t0:.0f} s)")
        if (step + 1) % checkpoint_every == 0 and (val is not None or checkpoint is not None):
            save(step + 1)
        if out_of_time:
            break
    if (val is not None or checkpoint is not None) and len(hist) > start and (not vals or vals[-1][0] != len(hist)):
        save(len(hist))
    if best is not None:
        model.load_state_dict(best["model"])
        log(f"kept the checkpoint of step {best['step']} (validation m / 1 m + deg / 2 deg = {best['val']:.3f})")
    model.eval()
    model.validation = vals
    model.train_seconds = before + time.time() - t0  # over all resumed runs
    model.best_step = None if best is None else best["step"]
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
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1: the machine is shared)")
    ap.add_argument("--checkpoint", type=Path, default=None, help="save here every 200 steps; resume if it exists")
    ap.add_argument("--validation", type=int, default=32, help="validation scans (seed 800), scored per checkpoint")
    ap.add_argument("--minutes", type=float, default=None, help="stop training after this many minutes")
    ap.add_argument("--beta", type=float, default=20.0, help="yaw weight of the loss [m/rad] (20)")
    ap.add_argument("--lr", type=float, default=1e-3, help="base learning rate (1e-3, the seed's; a resumed run "
                                                           "may lower it)")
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
    model, hist = train(src, a.steps, a.batch, a.seed, lr=a.lr, minutes=a.minutes, checkpoint=a.checkpoint,
                        validation=a.validation, beta=a.beta)
    minutes = model.train_seconds / 60
    onnx_path = a.out / f"{a.name}.onnx"
    sha = export_onnx(model, onnx_path)
    meta = {"model": a.name, "map_sha256": rmap.sha256, "map_sample": rmap.sample(),
            "map": "sim.long_tunnel.LongTunnel().build_map()",
            "input": "slices (B, 9, 448, 448) float32, perception.reloc.project_slices",
            "output": "pose (B, 4): x, y, z [m], yaw [rad] of the LiDAR in the map frame",
            "pose_box": {"lo": src.lo.tolist(), "hi": src.hi.tolist()},
            "training": {"steps": len(hist), "max_steps": a.steps, "minutes_budget": a.minutes, "batch": a.batch,
                         "seed": a.seed, "scans": len(hist) * a.batch,
                         "minutes": round(minutes, 1), "threads": a.threads, "final_loss": float(np.mean(hist[-50:])),
                         "validation_median_m_deg": [[int(v[0])] + [round(x, 3) for x in v[1:]]
                                                     for v in model.validation],
                         "kept_step": model.best_step,
                         "command": f"python -m training.reloc.train --steps {a.steps} --batch {a.batch} "
                                    f"--seed {a.seed} --threads {a.threads} --validation {a.validation} --lr {a.lr:g} "
                                    f"--beta {a.beta:g}"
                                    + (f" --minutes {a.minutes}" if a.minutes else "")},
            "widths": list(model.widths), "sha256": sha, "bytes": onnx_path.stat().st_size}
    (a.out / f"{a.name}.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps(meta, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
