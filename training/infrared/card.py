"""The infrared detector's model card (perception/models/ir_yolo_se.md) from its metrics JSON."""

from __future__ import annotations

__all__ = ["card_text"]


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
        f"Simulated infrared frames (sim/sensors/infrared.py) after the fast hybrid denoising: {m['train_images']} "
        "training images of random tunnels, obstacles, carrier poses, air temperature, mist and noise std 5-20 "
        "(training/infrared/data.py, seed 1); test set of unseen seeds (seed 77).",
        f"Trained {m['epochs']} epochs in all ({m['full_epochs']} on full frames, the rest on 256 x 192 crops) "
        f"on one CPU thread; the last run took {m['train_time_s']} s. Reproduce: `python -m training.infrared.train "
        "--epochs 36 --full-epochs 4`, then `--init training/data/runs/ir_yolo_se/ir_yolo_se.pt --neg-floor 0.25` "
        "with the epochs and learning rates of the schedule above.",
        "",
        "## Results (test set)",
        f"- mAP@0.5 (VOC all-point): **{t['map50']:.3f}**; AP@0.5 per class: {ap}; boxes: {pos}; "
        f"{t['images']} images.",
        f"- Median latency of `InfraredDetector.detect` (letterbox, onnxruntime, NMS), {t.get('threads', 2)} "
        f"thread(s): {t['latency_ms_median']:.1f} ms wall on a shared machine"
        + (f", {t['cpu_ms_median']:.1f} ms of CPU time" if "cpu_ms_median" in t else "") + ".",
        f"- Training subset (100 images): mAP@0.5 {m['train_subset']['map50']:.3f}.",
        "",
        "## Limits",
        "Trained on simulation only: real thermal video (people with varied clothing, hot spots on machines, "
        "lens vignetting) needs real frames, e.g. fine-tuning on a VOC/YOLO folder. Truth boxes are the visible "
        "pixels of each obstacle; heavily occluded ones (< 30 px) are not labelled.",
        f"sha256 {m['sha256']}",
        "",
    ])
