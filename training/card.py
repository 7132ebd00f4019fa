"""Write the model card (perception/models/<name>.md) from ``<name>.metrics.json``.

``python -m training.card [--models perception/models] [--name arch_darknet_tiny]``; the
training run writes the metrics, this turns them into the card, so that every figure in the
card is one the run measured.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["card_text", "main"]

COMMAND = ("make train   # = .venv/bin/python -m training.train (defaults: --train-sets 3 --epochs 40 "
           "--lr 0.002 --anchors 5 --finetune 6 --ratio 0.9 --prunings 2 --seed 1 --threads 2)")


def card_text(m: dict) -> str:
    """Markdown of the card for the metrics mapping ``m``."""
    rows = m["models"]
    q = rows["quantised"]
    tests = m["test_sets"]
    lines = [
        f"# Model card: {m['model']}",
        "",
        "Steel-arch detector for tunnel camera images (seed 000, III.B.2): a Darknet-style one-stage",
        "network (3x3 and 1x1 DBL convolutions, residual units, no upsampling: a stride-8 stage is",
        "brought down by a stride-2 DBL and concatenated with the last stage), B = "
        f"{len(m['config']['anchors'])} anchors and N + 5 outputs per cell of a "
        f"{m['config']['input_size'][0] // m['config']['stride']}x"
        f"{m['config']['input_size'][1] // m['config']['stride']} grid, one class (`arch`), score =",
        "Pr(class | object) x confidence (eq. 4). Input: grey, letterboxed to "
        f"{m['config']['input_size'][0]}x{m['config']['input_size'][1]}.",
        "",
        "**Synthetic data only.** Trained and tested on images of sprayplan's simulator (sim/), not on",
        "real tunnels; the seed's 91.4 % / 86.8 % are on a real tunnel and are not comparable.",
        "",
        "## Data and seeds",
    ]
    for t in m["train_sets"]:
        if "seed" not in t:
            lines.append(f"- Training: user folder `{t['folder']}`, {t['images']} images.")
            continue
        lines.append(f"- Training: `{t['folder']}`, {t['images']} images, render seed {t['seed']}, condition "
                     f"`{t['condition']}`.")
    lines += [
        "- Training images (training/render.py) randomise profile, span, wall height, overbreak, roughness, "
        "arch spacing/flange/depth, clutter, FOV, distortion, exposure, noise, vignetting, dust, texture; "
        "camera 2-4.5 m off the wall, inclined up to 35 deg along the tunnel, arches across or along the "
        "image; plus flips, shifts and photometric jitter while training (training/augment.py, seed "
        f"{m['seed']}).",
        "- Labels: one box per arch around its visible pixels, without the few scattered pixels where the "
        "lens distortion folds back in the corners (training/render.py `arch_boxes`).",
    ]
    for t in m.get("val_sets", []):
        lines.append(f"- Validation (chooses each stage's epoch, never trained on): `{t['folder']}`, "
                     f"{t['images']} images, render seed {t['seed']}, condition `{t['condition']}`.")
    for t in tests:
        lines.append(f"- Test: `{t['folder']}`, {t['images']} images, render seed {t['seed']}, condition "
                     f"`{t['condition']}`.")
    lines += [
        "- Render seeds of training, validation and test sets are disjoint: every image follows from "
        "(set seed, scene index), and the scene seed is set seed x 100003 + scene index.",
        "",
        "## Training command",
        "```",
        COMMAND,
        "```",
        f"Full model {m['epochs']} epochs from "
        f"{'the weights of ' + m['init'] if m.get('init') else 'random weights'} "
        f"(AdamW, one-cycle lr {m.get('lr', 2e-3):g}, "
        f"batch 16, {len(m['config']['anchors'])} anchors by k-means on the training boxes); then "
        f"{m['prunings']} x [prune keeping {m['ratio']} of every layer's filters by importance "
        "(mean of normalised L1, L2 and non-zero activation share), fine-tune "
        f"{m['finetune_epochs']} epochs]; each stage keeps its epoch of best mean validation mAP@0.5; "
        "export ONNX; int8 static QDQ quantisation of the "
        f"convolutions (onnxruntime.quantization, MinMax calibration on 64 training images). "
        f"Wall time {m['wall_time_s'] / 60:.0f} min on {m['threads']} CPU threads.",
        "",
        "## Metrics (measured by the training run; layout of the seed's Table 1)",
        "",
        f"| Model | Backbone | mAP@0.5 {tests[0]['condition']} | mAP@0.5 {tests[1]['condition']} | "
        "Model volume | Median ms / 640x480 (FPS) |",
        "|---|---|---|---|---|---|",
    ]
    names = {"full": "full size, float32", "pruned": f"pruned {m['ratio']} x{m['prunings']}, float32",
             "quantised": f"pruned {m['ratio']} x{m['prunings']}, int8 (shipped)"}
    for key in ("full", "pruned", "quantised"):
        r = rows[key]
        a, b = r[tests[0]["folder"]], r[tests[1]["folder"]]
        lines.append(f"| {names[key]} | Darknet-style, {len(m['config']['stages'])} stages | "
                     f"{a['map50'] * 100:.1f} % | {b['map50'] * 100:.1f} % | {r['size_bytes'] / 1e6:.2f} MB | "
                     f"{r['median_ms_640x480']:.2f} ({1000 / r['median_ms_640x480']:.0f}) |")
    lines += [
        "",
        "Median time: `ArchDetector.detect` (letterbox, onnxruntime, decode, NMS) on one 640x480 "
        f"image, {m['threads']} threads, on the training machine's 2 shared CPU cores (1-minute load "
        f"average when each was timed: "
        f"{', '.join(str(rows[k].get('load_average_1min', '?')) for k in ('full', 'pruned', 'quantised'))}); "
        "`make bench` (bench/detect.py) measures it again side by side. Precision / recall of the "
        "shipped model at its default score threshold 0.3:",
        "",
    ]
    for t in tests:
        r = q[t["folder"]]
        lines.append(f"- {t['condition']}: precision {r['precision']:.3f}, recall {r['recall']:.3f} "
                     f"({r['boxes']} boxes in {r['images']} images)")
    vals = [t for t in m.get("val_sets", []) if t["folder"] in q]
    if vals:
        lines.append("- validation sets (the epoch choice saw these): " + ", ".join(
            f"{t['condition']} mAP@0.5 {q[t['folder']]['map50'] * 100:.1f} %" for t in vals))
    lines += [
        "",
        "## File",
        f"- `{q['file']}`: {q['size_bytes']} bytes, sha256 `{q['sha256']}`",
        f"- widths after pruning: stem {m['config']['stem']}, stages {m['config']['stages']}, "
        f"residual {m['config']['mids']}, route {m['config']['route']}, head {m['config']['head']} "
        f"(full: stages {m['full_config']['stages']}); anchors {m['config']['anchors']} [input px]",
        "- metadata `detector_config` in the ONNX file; `perception.detection.ArchDetector` reads it.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Command line entry."""
    ap = argparse.ArgumentParser(prog="python -m training.card", description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", type=Path, default=Path("perception/models"))
    ap.add_argument("--name", default="arch_darknet_tiny")
    args = ap.parse_args(argv)
    m = json.loads((args.models / f"{args.name}.metrics.json").read_text())
    (args.models / f"{args.name}.md").write_text(card_text(m))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
