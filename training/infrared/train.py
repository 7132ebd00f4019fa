"""Train, export and document the infrared detector: ``python -m training.infrared.train``.

Renders (once) the simulated sets ``training/data/ir_train.npz`` and ``ir_test.npz`` (unseen
seeds), trains ``IRYolo`` with ``IRLoss`` (AdamW, one-cycle) on random 256 x 192 crops (the
net is fully convolutional; crops make a CPU epoch 2.3x cheaper) and full frames for the last
epochs, exports ONNX with the ``detector_config`` metadata, measures mAP@0.5 on the test set
and the median latency on 2 threads, and writes the model card and metrics beside the model.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from training import require_torch

__all__ = ["evaluate", "main", "train"]

CROP = (256, 192)
# obstacle kinds of the extra training scenes: boards and bottles (class obstacle) twice as often
OBSTACLE_HEAVY = ("person", "board", "bottle", "machine", "board", "bottle")
LENGTHS = (14.0, 30.0)  # tunnel lengths [m] of the --length-scenes


def _targets(boxes, classes, idx, offsets, size, torch):
    rows = []
    W, H = size
    for bi, (i, (ox, oy)) in enumerate(zip(idx, offsets, strict=True)):
        b = boxes[i].astype(np.float64) - [ox, oy, ox, oy]
        c = b.copy()
        c[:, [0, 2]] = c[:, [0, 2]].clip(0, W)
        c[:, [1, 3]] = c[:, [1, 3]].clip(0, H)
        area = np.prod(np.maximum(b[:, 2:] - b[:, :2], 1e-6), 1)
        keep = (np.prod(np.maximum(c[:, 2:] - c[:, :2], 0), 1) / area > 0.4) & (c[:, 2] - c[:, 0] >= 2) & \
            (c[:, 3] - c[:, 1] >= 2)
        for bb, cl in zip(c[keep], classes[i][keep], strict=True):
            rows.append([bi, cl, (bb[0] + bb[2]) / 2, (bb[1] + bb[3]) / 2, bb[2] - bb[0], bb[3] - bb[1]])
    return torch.tensor(np.array(rows, np.float32).reshape(-1, 6))


def _batch(images, boxes, classes, idx, rng, crop, torch):
    imgs = images[idx].astype(np.float32)
    n, H, W = imgs.shape
    bx = [boxes[i].copy() for i in idx]
    flip = rng.random(n) < 0.5
    for j in np.flatnonzero(flip):
        imgs[j] = imgs[j][:, ::-1]
        bx[j] = bx[j][:, [2, 1, 0, 3]] * [-1, 1, -1, 1] + [W, 0, W, 0]
    imgs = imgs * rng.uniform(0.85, 1.15, (n, 1, 1)) + rng.uniform(-10, 10, (n, 1, 1))
    if crop:
        cw, ch = CROP
        ox = rng.integers(0, (W - cw) // 8 + 1, n) * 8
        oy = rng.integers(0, (H - ch) // 8 + 1, n) * 8
        imgs = np.stack([imgs[j, oy[j]:oy[j] + ch, ox[j]:ox[j] + cw] for j in range(n)])
        offsets, size = list(zip(ox, oy, strict=True)), CROP
    else:
        offsets, size = [(0, 0)] * n, (W, H)
    x = torch.from_numpy(np.clip(imgs, 0, 255)[:, None] / 255.0).float()
    boxes_local = {k: bx[j] for j, k in enumerate(range(n))}
    t = _targets([boxes_local[j] for j in range(n)], [classes[i] for i in idx], range(n), offsets, size, torch)
    return x, t


def train(model, images, boxes, classes, epochs: int, full_epochs: int, lr: float = 3e-3, batch: int = 16,
          seed: int = 0, log=print, on_epoch=None) -> list[float]:
    """AdamW + one-cycle; crops for ``epochs - full_epochs`` epochs, then full frames.

    ``on_epoch(epoch)`` (1-based), if given, runs after each epoch (checkpoints, validation).
    """
    torch = require_torch()
    from training.infrared.loss import IRLoss

    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    loss_fn = IRLoss(model.cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=5e-4)
    steps = max(1, epochs * -(-len(images) // batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    hist = []
    for ep in range(epochs):
        t0 = time.time()
        model.train()
        order = rng.permutation(len(images))
        losses = []
        crop = ep < epochs - full_epochs
        for s in range(0, len(order), batch):
            x, t = _batch(images, boxes, classes, order[s:s + batch], rng, crop, torch)
            opt.zero_grad()
            loss, parts = loss_fn(model(x), t)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            losses.append(float(loss))
        hist.append(float(np.mean(losses)))
        log(f"epoch {ep + 1}/{epochs} ({'crops' if crop else 'full'}) loss {hist[-1]:.4f} last parts "
            f"{tuple(round(p, 3) for p in parts)} ({time.time() - t0:.0f} s)")
        if on_epoch is not None:
            on_epoch(ep + 1)
    return hist


def evaluate(model_path: Path, images, boxes, classes, threads: int = 1, contrast=None, latency: bool = True) -> dict:
    """mAP@0.5 (VOC all-point) per class on a set, and the median latency of one frame [ms].

    ``contrast`` (per image, one value per box, ``training.infrared.data.load_ir_meta``) adds
    ``map50_visible`` / ``ap50_visible``: the same with the thermally invisible boxes (contrast
    below ``INVISIBLE_CONTRAST``) set aside as VOC ``difficult`` (``training.infrared.evaluate``).
    Latency is wall time and process CPU time (all threads) of ``InfraredDetector.detect``; on a
    shared, loaded machine the wall time grows with the load, the CPU time does not.
    """
    from perception.metrics import mean_average_precision
    from perception.safety.detector import InfraredDetector
    from training.infrared.evaluate import INVISIBLE_CONTRAST, map_with_difficult

    det = InfraredDetector(model_path, score_threshold=0.05, threads=threads)
    dets, truth = {}, {}
    for i, img in enumerate(images):
        dets[str(i)] = [(d.box, d.score, d.class_id) for d in det.detect(img)]
        truth[str(i)] = [(b, int(c)) for b, c in zip(boxes[i], classes[i], strict=True)]
    m, per = mean_average_precision(dets, truth, 0.5)
    out = {"map50": round(m, 4), "ap50": {det.classes[c]: round(r.ap, 4) for c, r in per.items()},
           "positives": {det.classes[c]: r.positives for c, r in per.items()}, "images": len(images)}
    if contrast is not None:
        hard = {str(i): np.asarray(c) < INVISIBLE_CONTRAST for i, c in enumerate(contrast)}
        mv, pv = map_with_difficult(dets, truth, hard, 0.5)
        out.update({"map50_visible": round(mv, 4), "ap50_visible": {det.classes[c]: round(r["ap"], 4)
                                                                    for c, r in pv.items()},
                    "invisible": {det.classes[c]: r["ignored"] for c, r in pv.items()},
                    "invisible_contrast": INVISIBLE_CONTRAST})
    if not latency:
        return out
    # latency at the operating threshold (the detector's default), after warm-up
    run = InfraredDetector(model_path, threads=threads)
    times, cpu = [], []
    for img in list(images[:40]) * 2:
        t, c = time.perf_counter(), time.process_time()
        run.detect(img)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {**out, "latency_ms_median": round(float(np.median(times[10:]) * 1e3), 2),
            "cpu_ms_median": round(float(np.median(cpu[10:]) * 1e3), 2), "threads": threads}


def _sets(args, log) -> tuple[Path, Path, Path]:
    """The training, validation and test sets, rendered where missing (about 1.5 s a scene)."""
    from training.infrared.data import concat_ir_sets, render_ir_set

    name = f"ir_train_{args.train_scenes}_{args.obstacle_scenes}"
    name += f"_{args.length_scenes}" if args.length_scenes else ""
    train = args.data / f"{name}.npz"
    val, test = args.data / "ir_val.npz", args.data / "ir_test.npz"
    if not train.is_file():
        log(f"rendering {train}")
        parts = [render_ir_set(train.with_suffix(".a.npz"), args.train_scenes, 6, seed=1)]
        if args.obstacle_scenes:
            # scenes that draw boards and bottles twice as often (the weakest class)
            parts.append(render_ir_set(train.with_suffix(".b.npz"), args.obstacle_scenes, 6, seed=1,
                                       first_scene=args.train_scenes, kinds=OBSTACLE_HEAVY))
        if args.length_scenes:
            # tunnels of 14-30 m: the face at the far end at other distances than the 20 m of the rest
            parts.append(render_ir_set(train.with_suffix(".c.npz"), args.length_scenes, 6, seed=1,
                                       first_scene=args.train_scenes + args.obstacle_scenes, lengths=LENGTHS))
        concat_ir_sets(parts, train)
        for q in parts:
            q.unlink()
    if not val.is_file():
        render_ir_set(val, 30, 5, seed=55)
    if not test.is_file():
        render_ir_set(test, args.test_scenes, 5, seed=77)
    return train, val, test


def main(argv=None) -> int:
    """Command line entry (``--help``)."""
    torch = require_torch()
    from training.export import _set_meta
    from training.infrared.card import card_text
    from training.infrared.config import IRConfig
    from training.infrared.data import load_ir_meta, load_ir_set
    from training.infrared.model import ExportWrapper, IRYolo

    ap = argparse.ArgumentParser(prog="python -m training.infrared.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("training/data"))
    ap.add_argument("--out", type=Path, default=Path("perception/models"))
    ap.add_argument("--run", type=Path, default=None, help="checkpoints and log (default DATA/runs/ir_yolo_se)")
    ap.add_argument("--epochs", type=int, default=36)
    ap.add_argument("--full-epochs", type=int, default=4)
    ap.add_argument("--train-scenes", type=int, default=250, help="scenes of 6 frames, all four kinds alike")
    ap.add_argument("--obstacle-scenes", type=int, default=100,
                    help="more scenes of 6 frames that draw boards and bottles twice as often")
    ap.add_argument("--length-scenes", type=int, default=0,
                    help="more scenes of 6 frames in tunnels 14-30 m long (the others are 20 m)")
    ap.add_argument("--test-scenes", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1: on a loaded 2-core machine 2 threads spin and run 10x slower)")
    ap.add_argument("--eval-threads", type=int, default=1, help="onnxruntime threads of the evaluation")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init", type=Path, default=None, help="start from these weights (.pt) to fine-tune")
    ap.add_argument("--lr", type=float, default=3e-3, help="peak learning rate of the one-cycle schedule")
    ap.add_argument("--neg-floor", type=float, default=None, help="IRConfig.neg_floor for this run")
    ap.add_argument("--val-every", type=int, default=4,
                    help="validation mAP (seed-55 set) every N epochs and at the end; the best is exported")
    ap.add_argument("--min-contrast", type=float, default=0.0,
                    help="training boxes of less thermal contrast [grey levels] are background (default 0: keep "
                    "all; a board at the rock's temperature still hides the wall foot behind it)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    run = args.run if args.run is not None else args.data / "runs" / "ir_yolo_se"
    run.mkdir(parents=True, exist_ok=True)

    def log(msg):
        print(msg, flush=True)
        with open(run / "log.txt", "a") as f:
            f.write(msg + "\n")

    t_start = time.time()
    train_path, val_path, test_path = _sets(args, log)
    images, boxes, classes = load_ir_set(train_path)
    meta = load_ir_meta(train_path)
    if args.min_contrast > 0 and meta is not None:
        # a box with no thermal contrast is not in the image: as a positive it would teach the net
        # to see boards in plain rock; it stays background (the test still counts it, see evaluate)
        keep = [np.asarray(c) >= args.min_contrast for c in meta[1]]
        log(f"{sum(int((~k).sum()) for k in keep)} training boxes below contrast {args.min_contrast} left as "
            "background")
        boxes = [b[k] for b, k in zip(boxes, keep, strict=True)]
        classes = [c[k] for c, k in zip(classes, keep, strict=True)]
    log(f"{len(images)} training images ({train_path.name}), {sum(len(b) for b in boxes)} boxes, "
        f"per class {np.bincount(np.concatenate(classes), minlength=3).tolist()}")
    cfg = IRConfig()
    model = IRYolo(cfg)
    history = []
    if args.init is not None:
        state = torch.load(args.init, map_location="cpu")
        cfg = IRConfig.from_json(state["config"])
        model = IRYolo(cfg)
        model.load_state_dict(state["weights"])
        history = state.get("history", [])
        log(f"fine-tuning {args.init} (after {history})")
    if args.neg_floor is not None:
        import dataclasses

        cfg = dataclasses.replace(cfg, neg_floor=args.neg_floor)
        model.cfg = cfg
    log(f"{sum(p.numel() for p in model.parameters())} parameters")
    step = {"epochs": args.epochs, "full_epochs": args.full_epochs, "lr": args.lr, "neg_floor": cfg.neg_floor,
            "train_images": len(images), "train_set": train_path.name, "seed": args.seed + len(history),
            "val_every": args.val_every, "min_contrast": args.min_contrast}
    vi, vb, vc = load_ir_set(val_path)
    w, h = cfg.input_size
    best = {"map50": -1.0, "epoch": 0}

    def export(path):
        model.eval()
        torch.onnx.export(ExportWrapper(model).eval(), torch.zeros(1, 1, h, w), str(path),
                          input_names=["image"], output_names=["detections"], opset_version=17, dynamo=False)
        _set_meta(path, cfg)

    def on_epoch(ep):
        torch.save({"config": cfg.to_json(), "weights": model.state_dict(), "history": history, "epoch": ep,
                    "step": step}, run / "last.pt")
        if ep == args.epochs or (args.val_every and ep % args.val_every == 0):
            export(run / "val.onnx")
            r = evaluate(run / "val.onnx", vi, vb, vc, args.eval_threads, latency=False)
            log(f"  validation after epoch {ep}: mAP@0.5 {r['map50']:.4f} {r['ap50']}")
            # only full-frame epochs are candidates: crops leave the border statistics untrained
            if ep > args.epochs - args.full_epochs and r["map50"] > best["map50"]:
                best.update(map50=r["map50"], epoch=ep, ap50=r["ap50"])
                torch.save({"config": cfg.to_json(), "weights": model.state_dict(), "history": history},
                           run / "best.pt")
        model.train()

    train(model, images, boxes, classes, args.epochs, args.full_epochs, lr=args.lr, seed=args.seed + len(history),
          log=log, on_epoch=on_epoch)
    if best["epoch"]:
        model.load_state_dict(torch.load(run / "best.pt", map_location="cpu")["weights"])
        log(f"best validation epoch {best['epoch']}: mAP@0.5 {best['map50']:.4f}")
    history = [*history, {**step, "chosen_epoch": best["epoch"] or args.epochs, "val_map50": best["map50"]}]
    torch.save({"config": cfg.to_json(), "weights": model.state_dict(), "history": history}, run / "ir_yolo_se.pt")
    args.out.mkdir(parents=True, exist_ok=True)
    onnx_path = args.out / "ir_yolo_se.onnx"
    export(onnx_path)
    ti, tb, tc = load_ir_set(test_path)
    meta = load_ir_meta(test_path)
    metrics = {"test": evaluate(onnx_path, ti, tb, tc, args.eval_threads, contrast=meta and meta[1]),
               "validation": evaluate(onnx_path, vi, vb, vc, args.eval_threads, latency=False),
               "train_subset": evaluate(onnx_path, images[:100], boxes[:100], classes[:100], args.eval_threads,
                                        latency=False),
               "config": json.loads(cfg.to_json()), "schedule": history,
               "epochs": sum(h["epochs"] for h in history), "full_epochs": sum(h["full_epochs"] for h in history),
               "train_images": len(images), "train_set": train_path.name,
               "parameters": sum(p.numel() for p in model.parameters()),
               "train_time_s": round(time.time() - t_start),
               "size_bytes": onnx_path.stat().st_size,
               "sha256": hashlib.sha256(onnx_path.read_bytes()).hexdigest()}
    before = args.out / "ir_yolo_se.json"
    if before.is_file():  # the model this run replaces, for the card
        b = json.loads(before.read_text())
        metrics["previous"] = {"sha256": b["sha256"], "map50": b["test"]["map50"], "ap50": b["test"]["ap50"],
                               "validation_map50": b.get("validation", {}).get("map50", float("nan"))}
    before.write_text(json.dumps(metrics, indent=1), encoding="utf-8")
    (args.out / "ir_yolo_se.md").write_text(card_text(metrics), encoding="utf-8")
    log(json.dumps(metrics["test"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
