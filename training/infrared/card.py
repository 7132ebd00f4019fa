"""The infrared detector's model card (perception/models/ir_yolo_se.md) from its metrics JSON."""

from __future__ import annotations

__all__ = ["card_text"]


def _set_args(step: dict) -> str:
    """The data arguments of one stage: its training set's file name is ir_train_{scenes}_{obstacle scenes}."""
    name = step.get("train_set")
    if name is None:  # the first stages, before the larger set: 100 scenes of 6 frames
        return "--train-scenes 100 --obstacle-scenes 0"
    scenes, extra, *length = name.removeprefix("ir_train_").removesuffix(".npz").split("_")
    return f"--train-scenes {scenes} --obstacle-scenes {extra}" + (f" --length-scenes {length[0]}" if length else "")


def _commands(schedule: list[dict]) -> list[str]:
    out = []
    for i, h in enumerate(schedule):
        args = [_set_args(h), f"--epochs {h['epochs']} --full-epochs {h['full_epochs']} --lr {h['lr']}",
                f"--val-every {h.get('val_every', 0)}"]
        if i:
            args.insert(0, "--init training/data/runs/ir_yolo_se/ir_yolo_se.pt")
        if h.get("neg_floor"):
            args.append(f"--neg-floor {h['neg_floor']}")
        out.append("python -m training.infrared.train " + " ".join(args))
    return out


def _train_sets(m: dict) -> str:
    seen = []
    for h in m.get("schedule", []):
        a = _set_args(h)
        if a not in seen:
            seen.append(a)
    text = {"--train-scenes 100 --obstacle-scenes 0": "600 frames (100 scenes x 6, seed 1) for the first stages",
            "--train-scenes 250 --obstacle-scenes 100": "then 2100 frames (the same seed-1 scenes "
            "extended to 250, plus 100 scenes that draw boards and bottles twice as often: 3357 boxes, "
            "753 person, 766 machine, 1838 obstacle)",
            "--train-scenes 250 --obstacle-scenes 100 --length-scenes 100": "then 2700 frames (those 2100 "
            "and 100 scenes in tunnels 14-30 m long, so that the face stands at other distances than 20 m)"}
    return "; ".join(text.get(a, a) for a in seen)


def card_text(m: dict) -> str:
    """Markdown model card of ``ir_yolo_se.onnx`` from the metrics written by training/infrared/train.py."""
    c, t = m["config"], m["test"]
    ap = ", ".join(f"{k} {v:.3f}" for k, v in t["ap50"].items())
    pos = ", ".join(f"{k} {v}" for k, v in t["positives"].items())
    return "\n".join([
        "# ir_yolo_se.onnx: infrared obstacle detector",
        "",
        "Seed 001's lightweight YOLOv5 for thermal images (training/infrared/model.py): one input channel at "
        f"{c['input_size'][0]} x {c['input_size'][1]}, backbone widths {tuple(c['widths'])} "
        "(YOLOv5s halved, then halved again to reach 10 ms on 2 CPU cores), C3 blocks with SE "
        f"(r = {c['se_ratio']}), SPPF, PANet neck, three scales (strides {tuple(c['strides'])}), three "
        f"anchors each; {m['parameters']} parameters.",
        f"Classes: {', '.join(c['classes'])} (boards and bottles are `obstacle`).",
        "Loss: lambda_coord (CIoU + alpha Smooth-L1) with alpha = "
        f"{c['smooth_l1']}, focal confidence loss (gamma {c['gamma']}) with dynamic positive/negative weights "
        f"(sliding average {c['ema']}), class BCE.",
        "Schedule: " + "; then ".join(
            f"{h['epochs']} epochs ({h['full_epochs']} on full frames) at peak lr {h['lr']}, negative weight "
            + ("beta = N_pos / N (the seed's)" if not h.get("neg_floor") else f"max(N_pos / N, {h['neg_floor']})")
            for h in m.get("schedule", [])) + ". The seed's beta alone left the background at confidences of "
        "0.3-0.5 (thousands of false boxes above 0.3 on the test set although the ranking, hence AP, was good); "
        "the fine-tuning floors beta at 0.25 (RetinaNet's alpha) to calibrate the confidence.",
        "",
        "## Data",
        "Simulated infrared frames (sim/sensors/infrared.py) after the fast hybrid denoising: random tunnels "
        "(width 7-10 m), 0-4 obstacles, carrier poses, air temperature, mist and noise std 5-20 "
        "(training/infrared/data.py). Training: " + _train_sets(m) + ". Validation (choosing the epoch): 150 "
        "frames of seed 55. Test: 150 frames of seed 77 (30 scenes x 5), used for nothing but these figures.",
        f"Trained {m['epochs']} epochs in all ({m['full_epochs']} on full frames, the rest on 256 x 192 crops) "
        f"on one CPU thread (torch.set_num_threads(1)); the last run took {m['train_time_s']} s on a shared "
        "2-core machine. Reproduce, one command per stage of the schedule (each but the first with "
        "`--init training/data/runs/ir_yolo_se/ir_yolo_se.pt`, which every stage writes):",
        "",
        *[f"    {c}" for c in _commands(m.get("schedule", []))],
        "",
        "## Results (test set)",
        f"- mAP@0.5 (VOC all-point, every truth box): **{t['map50']:.3f}**; AP@0.5 per class: {ap}; boxes: {pos}; "
        f"{t['images']} images.",
        *([f"- Diagnostic, thermally invisible boxes set aside (VOC difficult; clean-image contrast below "
           f"{t['invisible_contrast']:g} grey levels: " + ", ".join(f"{k} {v}" for k, v in t["invisible"].items())
           + f" boxes): mAP@0.5 {t['map50_visible']:.3f}; "
           + ", ".join(f"{k} {v:.3f}" for k, v in t["ap50_visible"].items())
           + " (training/infrared/evaluate.py; the detector finds some of those boards from the wall foot they "
           "hide, so this can be lower as well as higher)."] if "map50_visible" in t else []),
        f"- Median latency of `InfraredDetector.detect` (letterbox, onnxruntime, NMS), {t.get('threads', 2)} "
        f"thread(s): {t['latency_ms_median']:.1f} ms wall on a shared machine"
        + (f", {t['cpu_ms_median']:.1f} ms of CPU time" if "cpu_ms_median" in t else "") + ".",
        *([f"- Validation set (seed 55, {m['validation']['images']} images): mAP@0.5 "
           f"{m['validation']['map50']:.3f}."] if "validation" in m else []),
        f"- Training subset (100 images): mAP@0.5 {m['train_subset']['map50']:.3f}.",
        *([f"- The model this one replaced ({m['previous']['sha256'][:12]}): test mAP@0.5 "
           f"{m['previous']['map50']:.3f} (" + ", ".join(f"{k} {v:.3f}" for k, v in m["previous"]["ap50"].items())
           + f"), validation {m['previous']['validation_map50']:.3f}."] if "previous" in m else []),
        *([f"- Size {m['size_bytes']} bytes."] if "size_bytes" in m else []),
        "",
        "## Limits",
        "Trained on simulation only: real thermal video (people with varied clothing, hot spots on machines, "
        "lens vignetting) needs real frames, e.g. fine-tuning on a VOC/YOLO folder. Truth boxes are the visible "
        "pixels of each obstacle; heavily occluded ones (< 30 px) are not labelled.",
        f"sha256 {m['sha256']}",
        "",
    ])
