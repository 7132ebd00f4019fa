"""Train, prune, fine-tune, export and quantise the arch detector: ``python -m training.train``.

Steps (seed 000, III.B.2): render the simulator sets when missing (training/render.py,
seeds below), train the full Darknet-style model, prune it with ratio 0.9 and fine-tune,
twice, export the full and the pruned model to ONNX, quantise the pruned one to 8 bit,
then measure mAP@0.5 on the test sets, size and median latency of all three and write
them to ``<out>/<name>.metrics.json`` for the model card. Each stage keeps the weights of
its epoch with the best mean mAP@0.5 on the validation sets (their own render seeds, never
used for training or test); the test sets only measure. ``--from FOLDER`` trains or
fine-tunes on a user's VOC XML or YOLO TXT folder instead of (or after, with
``--init MODEL.pt``) the simulator data.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np

from training import require_torch

__all__ = ["TEST_SETS", "TRAIN_SETS", "VAL_SETS", "kmeans_anchors", "load_arrays", "main", "train_epochs",
           "train_step"]

TRAIN_SETS = (("sim_train", 720, 1, "train"),  # folder, images, seed, condition
              ("sim_train_s2", 720, 2, "train"),
              ("sim_train_s3", 720, 3, "train"))
VAL_SETS = (("sim_val_frontal", 120, 3001, "frontal"),
            ("sim_val_inclined_dusty", 120, 4001, "inclined_dusty"))
TEST_SETS = (("sim_test_frontal", 120, 1001, "frontal"),
             ("sim_test_inclined_dusty", 120, 2001, "inclined_dusty"))


def load_arrays(items, size: tuple[int, int]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Letterboxed (n, H, W) uint8 images and per image (K, 5) [class, x1, y1, x2, y2] [input px]."""
    import cv2

    from perception.detection.letterbox import letterbox, to_gray

    imgs, targets = [], []
    for it in items:
        img = cv2.imread(str(it.path), cv2.IMREAD_UNCHANGED)
        canvas, s, (px, py) = letterbox(to_gray(img), size)
        imgs.append(canvas)
        b = np.asarray(it.boxes, float).reshape(-1, 4) * s + [px, py, px, py]
        targets.append(np.c_[it.classes, b])
    return np.stack(imgs), targets


def kmeans_anchors(targets: list[np.ndarray], k: int = 3, seed: int = 0, iters: int = 50) -> tuple:
    """K anchors (w, h) [input px] by k-means with 1 - IoU distance (YOLOv2), sorted by area."""
    wh = np.concatenate([t[:, 3:5] - t[:, 1:3] for t in targets if len(t)])
    rng = np.random.default_rng(seed)
    c = wh[rng.choice(len(wh), k, replace=False)]
    for _ in range(iters):
        inter = np.minimum(wh[:, None], c[None]).prod(-1)
        iou = inter / (wh.prod(-1)[:, None] + c.prod(-1)[None] - inter)
        a = iou.argmax(1)
        c = np.array([np.median(wh[a == j], 0) if np.any(a == j) else c[j] for j in range(k)])
    c = c[np.argsort(c.prod(-1))]
    return tuple((round(float(w), 1), round(float(h), 1)) for w, h in c)


def _batch(imgs, targets, idx, rng, augment_on: bool):
    torch = require_torch()
    from training.augment import augment

    xs, ts = [], []
    for i in idx:
        img, b = imgs[i], targets[i]
        cls = b[:, 0]
        boxes = b[:, 1:]
        if augment_on:
            img, nb = augment(img, boxes, rng)
            if len(nb) != len(boxes):  # translation dropped boxes: classes of the kept ones
                cls = np.zeros(len(nb))
            boxes = nb
        xs.append(torch.from_numpy(np.ascontiguousarray(img)).float()[None] / 255.0)
        cxcywh = np.c_[cls, (boxes[:, :2] + boxes[:, 2:]) / 2, boxes[:, 2:] - boxes[:, :2]]
        ts.append(torch.from_numpy(cxcywh).float())
    return torch.stack(xs), ts


def train_step(model, optimizer, loss_fn, x, targets) -> float:
    """One optimisation step; returns the loss."""
    model.train()
    optimizer.zero_grad()
    loss, _ = loss_fn(model(x), targets)
    loss.backward()
    optimizer.step()
    return float(loss)


def train_epochs(model, imgs, targets, epochs: int, lr: float = 2e-3, batch: int = 16, seed: int = 0,
                 label: str = "train", log=print, validate=None, val_every: int = 1,
                 checkpoint=None) -> list[float]:
    """AdamW with a one-cycle schedule over ``epochs``; returns the mean loss per epoch.

    validate: optional ``model -> score`` (higher is better), called every ``val_every``
    epochs and after the last; the model ends with the weights of the best-scoring epoch,
    which are also saved to ``checkpoint`` (a path) at each improvement when given.
    """
    torch = require_torch()
    from training.loss import YoloLoss

    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    loss_fn = YoloLoss(model.cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=5e-4)
    steps = max(1, epochs * -(-len(imgs) // batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    history = []
    best = (-1.0, None, 0)
    for ep in range(epochs):
        t0 = time.time()
        order = rng.permutation(len(imgs))
        losses = []
        for s in range(0, len(order), batch):
            x, ts = _batch(imgs, targets, order[s:s + batch], rng, True)
            losses.append(train_step(model, opt, loss_fn, x, ts))
            sched.step()
        history.append(float(np.mean(losses)))
        msg = f"{label} epoch {ep + 1}/{epochs} loss {history[-1]:.4f} ({time.time() - t0:.0f} s)"
        if validate is not None and ((ep + 1) % val_every == 0 or ep + 1 == epochs):
            score = float(validate(model))
            msg += f", validation {score:.4f}"
            if score > best[0]:
                best = (score, {k: v.detach().clone() for k, v in model.state_dict().items()}, ep + 1)
                if checkpoint is not None:
                    torch.save({"config": model.cfg.to_json(), "weights": best[1], "epoch": ep + 1,
                                "validation": score}, checkpoint)
        log(msg)
    if best[1] is not None:
        model.load_state_dict(best[1])
        log(f"{label}: kept epoch {best[2]} (validation {best[0]:.4f})")
    return history


def _ensure_sets(data: Path, workers: int, log) -> None:
    from sprayplan.progress import progress
    from training.render import render_set

    for name, n, seed, cond in (*TRAIN_SETS, *VAL_SETS, *TEST_SETS):
        folder = data / name
        have = len(list((folder / "images").glob("*.png"))) if (folder / "images").is_dir() else 0
        if have < n:
            log(f"rendering {name}: {n} images, seed {seed}, condition {cond}")
            render_set(folder, n, seed, cond, workers=workers, progress=progress)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv=None) -> int:
    """Command line entry (``python -m training.train --help``)."""
    torch = require_torch()
    import cv2

    from training.config import DetectorConfig
    from training.datasets import load_folder
    from training.evaluate import evaluate_arrays, evaluate_folder, median_latency_ms
    from training.export import export_onnx, quantize
    from training.model import Detector
    from training.prune import prune

    ap = argparse.ArgumentParser(prog="python -m training.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("training/data"), help="data and run folder")
    ap.add_argument("--out", type=Path, default=Path("perception/models"), help="where the model ships")
    ap.add_argument("--name", default="arch_darknet_tiny", help="model file stem")
    ap.add_argument("--from", dest="source", type=Path, default=None,
                    help="train on this VOC XML / YOLO TXT folder instead of the simulator set")
    ap.add_argument("--init", type=Path, default=None, help="start from these weights (.pt) to fine-tune")
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--anchors", type=int, default=5, help="B: anchors fitted to the training boxes (k-means)")
    ap.add_argument("--lr", type=float, default=2e-3, help="peak learning rate of the full model's stage")
    ap.add_argument("--train-sets", type=int, default=len(TRAIN_SETS),
                    help=f"how many of the {len(TRAIN_SETS)} rendered training sets to use")
    ap.add_argument("--val-every", type=int, default=2, help="epochs between validations of the full model")
    ap.add_argument("--finetune", type=int, default=6, help="epochs after each pruning")
    ap.add_argument("--ratio", type=float, default=0.9, help="share of filters kept per pruning")
    ap.add_argument("--prunings", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2, help="render processes")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    run = args.data / "runs" / args.name
    run.mkdir(parents=True, exist_ok=True)

    def log(msg):
        print(msg, flush=True)
        with open(run / "log.txt", "a") as f:
            f.write(msg + "\n")

    t_start = time.time()
    _ensure_sets(args.data, args.workers, log)
    train_sets = TRAIN_SETS[:args.train_sets]
    items = load_folder(args.source) if args.source else [
        it for name, *_ in train_sets for it in load_folder(args.data / name)]
    cfg = DetectorConfig()
    imgs, targets = load_arrays(items, cfg.input_size)
    val = [load_arrays(load_folder(args.data / name), cfg.input_size) for name, *_ in VAL_SETS]

    def validate(m):
        return np.mean([evaluate_arrays(m, vi, vt) for vi, vt in val])

    if args.init:
        state = torch.load(args.init, map_location="cpu")
        cfg = DetectorConfig.from_json(state["config"])
        model = Detector(cfg)
        model.load_state_dict(state["weights"])
    else:
        import dataclasses

        cfg = dataclasses.replace(cfg, anchors=kmeans_anchors(targets, args.anchors, args.seed))
        model = Detector(cfg)
    log(f"{len(imgs)} training images, anchors {cfg.anchors}")
    train_epochs(model, imgs, targets, args.epochs, lr=args.lr, seed=args.seed, label="full", log=log,
                 validate=validate, val_every=args.val_every, checkpoint=run / "full_best.pt")
    torch.save({"config": model.cfg.to_json(), "weights": model.state_dict()}, run / "full.pt")
    calib = [torch.from_numpy(imgs[i:i + 16]).float()[:, None] / 255.0 for i in range(0, 128, 16)]
    pruned = model
    for k in range(args.prunings):
        pruned = prune(pruned, calib, args.ratio)
        log(f"pruning {k + 1}: widths stages {pruned.cfg.stages} mids {pruned.cfg.mids} "
            f"head {pruned.cfg.head}, {sum(p.numel() for p in pruned.parameters())} parameters")
        train_epochs(pruned, imgs, targets, args.finetune, lr=1e-3, seed=args.seed + k + 1,
                     label=f"finetune{k + 1}", log=log, validate=validate, checkpoint=run / f"pruned{k + 1}_best.pt")
    torch.save({"config": pruned.cfg.to_json(), "weights": pruned.state_dict()}, run / "pruned.pt")
    full_onnx = export_onnx(model.eval(), run / f"{args.name}_full.onnx")
    pruned_onnx = export_onnx(pruned.eval(), run / f"{args.name}_pruned.onnx")
    q_calib = [imgs[i][None, None].astype(np.float32) / 255.0 for i in range(0, len(imgs), max(1, len(imgs) // 64))]
    args.out.mkdir(parents=True, exist_ok=True)
    shipped = quantize(pruned_onnx, args.out / f"{args.name}_int8.onnx", q_calib, pruned.cfg)
    log(f"exported {full_onnx}, {pruned_onnx}, {shipped}")
    bench_img = cv2.imread(str(items[0].path), cv2.IMREAD_UNCHANGED)
    bench_img = cv2.resize(bench_img, (640, 480))
    rows = {}
    for label, path in (("full", full_onnx), ("pruned", pruned_onnx), ("quantised", shipped)):
        row = {"file": path.name, "size_bytes": path.stat().st_size, "sha256": _sha256(path),
               "median_ms_640x480": median_latency_ms(path, bench_img, threads=args.threads),
               "load_average_1min": round(os.getloadavg()[0], 2)}
        for name, *_ in (*VAL_SETS, *TEST_SETS):
            row[name] = evaluate_folder(path, args.data / name)
        rows[label] = row
        log(f"{label}: {json.dumps(row)}")
    metrics = {"model": shipped.name, "config": json.loads(pruned.cfg.to_json()),
               "full_config": json.loads(model.cfg.to_json()),
               "train_sets": [{"folder": n, "images": i, "seed": s, "condition": c} for n, i, s, c in train_sets]
               if not args.source else [{"folder": str(args.source), "images": len(imgs), "source": "user"}],
               "val_sets": [{"folder": n, "images": i, "seed": s, "condition": c} for n, i, s, c in VAL_SETS],
               "test_sets": [{"folder": n, "images": i, "seed": s, "condition": c} for n, i, s, c in TEST_SETS],
               "init": args.init.name if args.init else None, "lr": args.lr, "epochs": args.epochs,
               "finetune_epochs": args.finetune, "ratio": args.ratio,
               "prunings": args.prunings, "seed": args.seed, "threads": args.threads,
               "wall_time_s": round(time.time() - t_start, 1), "models": rows}
    (args.out / f"{args.name}.metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    from training.card import card_text

    (args.out / f"{args.name}.md").write_text(card_text(metrics))
    log(f"done in {time.time() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
