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

COMMAND = ("make train   # = .venv/bin/python -m training.train "
           "(defaults: --epochs 24 --finetune 6 --ratio 0.9 --prunings 2 --seed 0)")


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
        f"- Training: `{m['train_set']['folder']}`, {m['train_set']['images']} images, render seed "
        f"{m['train_set']['seed']}, condition `{m['train_set']['condition']}` (training/render.py: "
        "profile, span, wall height, overbreak, roughness, arch spacing/flange/depth, clutter, FOV, "
        "distortion, exposure, noise, vignetting, dust, texture; camera 2-4.5 m off the wall, inclined "
        "up to 35 deg along the tunnel, arches across or along the image), plus flips, shifts and "
        "photometric jitter while training (training/augment.py, seed "
        f"{m['seed']}).",
    ]
    for t in tests:
        lines.append(f"- Test: `{t['folder']}`, {t['images']} images, render seed {t['seed']}, condition "
                     f"`{t['condition']}`.")
    lines += [
        "- Render seeds of training and test sets are disjoint: every image follows from "
        "(set seed, scene index), and the scene seed is set seed x 100003 + scene index.",
        "",
        "## Training command",
        "```",
        COMMAND,
        "```",
        f"Full model {m['epochs']} epochs (AdamW, one-cycle lr 2e-3, batch 16); then "
        f"{m['prunings']} x [prune keeping {m['ratio']} of every layer's filters by importance "
        "(mean of normalised L1, L2 and non-zero activation share), fine-tune "
        f"{m['finetune_epochs']} epochs]; export ONNX; int8 static QDQ quantisation of the "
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
        f"image, {m['threads']} threads, on the training machine's 2 shared CPU cores; "
        "`make bench` (bench/detect.py) measures it again side by side. Precision / recall of the "
        "shipped model at its default score threshold 0.3:",
        "",
    ]
    for t in tests:
        r = q[t["folder"]]
        lines.append(f"- {t['condition']}: precision {r['precision']:.3f}, recall {r['recall']:.3f} "
                     f"({r['boxes']} boxes in {r['images']} images)")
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
