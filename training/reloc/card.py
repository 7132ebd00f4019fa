"""Write the relocalization model card (perception/models/<name>.md) from the run's JSON and the bench's.

``python -m training.reloc.card [--name reloc_long_tunnel] [--bench out/bench_reloc.json]``: every
figure in the card is one the training run or ``python -m bench.reloc`` measured.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["card_text", "main"]

MODELS = Path(__file__).resolve().parents[2] / "perception" / "models"


def _row(name: str, s: dict) -> str:
    lm = "-" if s.get("median_m_localised") is None else f"{s['median_m_localised']:.3f}"
    loc = "-" if s["localised"] is None else f"{s['localised']:.0%}"
    wc = "-" if s["wrong_confident"] is None else s["wrong_confident"]
    return (f"| {name} | {s['median_m']:.3f} | {s['median_deg']:.2f} | {s['within_0.5m']:.0%} | {loc} "
            f"| {lm} | {wc} | {s['median_ms']:.1f} | {s['median_cpu_ms']:.1f} |")


def card_text(meta: dict, bench: dict | None) -> str:
    """Markdown of the card."""
    t = meta["training"]
    lines = [
        f"# Model card: {meta['model']}",
        "",
        "LiDAR relocalization regressor (seed 002): one VLP-16 scan, projected to three height slices",
        "(perception.reloc.project_slices, 9 x 448 x 448), to the LiDAR's [x, y, z, yaw] in the map of",
        "`sim.long_tunnel.LongTunnel()` (160 m; profile changes, niches, cross passages, duct end, lamps,",
        "parked equipment). DenseNet-style: Table 1's six blocks and kernels, dense connections through",
        "resize modules, three fully connected layers; narrowed for 2 CPU cores (training/reloc/model.py).",
        "",
        "**Synthetic data only, and only for this map.** `sprayplan relocalize` uses it only for a map whose",
        f"fingerprint (sha256 of the float32 points) is `{meta['map_sha256'][:16]}...`, or that holds the",
        "card's 2000 sample points within 0.2 m (the same map built on another machine); any other map falls",
        "back to Scan Context retrieval + ICP, or gets its own model from `sprayplan train-reloc`.",
        "",
        "## Data and seeds",
        f"- Training: {t['steps']} steps x {t['batch']} scans = {t['scans']} scans, each ray-cast fresh at a",
        "  seeded pose (x uniform over [4, 156] m, y +-1.2 m, height 2.0 +- 0.1 m, yaw +-12 deg) with seeded",
        f"  noise (seeds (seed, step), seed {t['seed']}); no scan is repeated.",
        "- Held-out drive (bench): pose seed 900 and noise seeds 900000 + k, never used in training.",
        "",
        "## Training",
        *([f"- Commands, resumed from one checkpoint ({t['minutes']} min in all on {t['threads']} shared CPU "
            "thread(s)):"] + [f"  `{c}`" for c in t["runs"]] if t.get("runs") else
          [f"- Command: `{t['command']}` ({t['minutes']} min on {t['threads']} shared CPU threads)."]),
        "- Loss: Huber terms of eq. 2 and 3 (lambda 0.5 on z, beta on yaw: 20 m/rad unless `--beta` says",
        "  otherwise, delta 1). Adam, lr 1e-3 unless `--lr` says otherwise, inverse-time decay 2e-4 per step",
        "  (continued over a resumed run), batch 16 (as the seed).",
        f"- Final training loss (mean of the last steps): {t['final_loss']:.3f}.",
    ]
    if t.get("validation_median_m_deg"):
        v = ", ".join(f"{e[0]}: {e[1]:.2f}" + (f" / {e[2]:.1f}" if len(e) > 2 else "")
                      for e in t["validation_median_m_deg"])
        lines += ["- Validation (32 scans, pose seed 800, noise seeds (800000, k)), median xy error [m] / yaw",
                  f"  error [deg] by step (yaw from the second run on): {v}; the exported weights are those of",
                  f"  step {t['kept_step']} (lowest m / 1 m + deg / 2 deg)."]
    lines += [
        "",
        "## Size",
        f"- `{meta['model']}.onnx`: {meta['bytes'] / 2**20:.2f} MiB, sha256 `{meta['sha256']}`.",
        f"- Widths {meta['widths']} (Table 1: 9, 64, 128, 256, 512, 512).",
    ]
    if bench:
        sim = bench["sim"]
        lines += ["", f"## Metrics (held-out drive, {next(iter(sim['methods'].values()))['scans']} scans; "
                  "`python -m bench.reloc`)", "",
                  "| method | median m | median deg | <= 0.5 m | localised | localised median m | wrong confident "
                  "| wall ms | CPU ms |", "|---|---|---|---|---|---|---|---|---|"]
        lines += [_row(m, s) for m, s in sim["methods"].items()]
        lines += ["", "Wall times on a shared 2-core machine carry other processes' load; CPU ms is the process's",
                  "CPU time (all threads) per scan."]
        reg, ref = sim["methods"].get("regressor"), sim["methods"].get("regressor+icp")
        if reg and ref:
            okm, okd = reg["median_m"] <= 1.0, reg["median_deg"] <= 2.0
            lines += ["", "## Targets (issue 10)",
                      f"- Regressor alone, median <= 1.0 m: **{'met' if okm else 'not met'}** "
                      f"({reg['median_m']:.2f} m); <= 2 deg: **{'met' if okd else 'not met'}** "
                      f"({reg['median_deg']:.2f} deg).",
                      f"- Regressor + ICP within 0.5 m for >= 95 %: {ref['within_0.5m']:.0%}; wrong confident "
                      f"poses: {ref['wrong_confident']} (failures are reported as not localised).",
                      f"- Regressor <= 20 ms: {reg['median_cpu_ms']:.1f} CPU ms; with refinement <= 100 ms: "
                      f"{ref['median_cpu_ms']:.1f} CPU ms."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    """Write the card."""
    ap = argparse.ArgumentParser(prog="python -m training.reloc.card", description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", default="reloc_long_tunnel")
    ap.add_argument("--models", type=Path, default=MODELS)
    ap.add_argument("--bench", type=Path, default=Path("out/bench_reloc.json"))
    a = ap.parse_args(argv)
    meta = json.loads((a.models / f"{a.name}.json").read_text())
    bench = json.loads(a.bench.read_text()) if a.bench.is_file() else None
    (a.models / f"{a.name}.md").write_text(card_text(meta, bench))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
