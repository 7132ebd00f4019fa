"""Channel pruning by filter importance, as seed 000 does it (III.B.2, Fig. 7).

A filter's importance is the mean of three normalised figures: the L1 and the L2 norm of
its weights (scaled by its batch norm, so that they measure what reaches the output), and
how often its output is non-zero (positive after the leaky ReLU's knee) over a few
batches of images; each figure is divided by its layer's largest. Filters that must keep
the same channels (a stage's downsampling conv and its residual unit's last conv, which
are added) are ranked together. Each call keeps the ``ratio`` most important filters of
every group (at least 4); the seed prunes with ratio 0.9, twice, fine-tuning after each.
"""

from __future__ import annotations

import dataclasses
import math

from training import require_torch
from training.model import Detector

torch = require_torch()

__all__ = ["channel_importance", "prune"]


def _groups(m: Detector) -> dict[str, list]:
    g = {"stem": [m.stem]}
    for s in range(4):
        g[f"stage{s}"] = [m.downs[s], m.res[s].expand]
        g[f"mid{s}"] = [m.res[s].reduce]
    g["route"] = [m.route]
    g["head0"] = [m.head1]
    g["head1"] = [m.head2]
    return g


def channel_importance(model: Detector, images) -> dict[str, torch.Tensor]:
    """Importance per output channel of every prunable group (module docstring).

    images: an iterable of (batch, 1, H, W) float tensors.
    """
    groups = _groups(model)
    counts: dict[int, torch.Tensor] = {}
    total = [0]
    hooks = []

    def hook(mod, inp, out):
        c = (out > 0).float().mean(dim=(0, 2, 3))
        counts[id(mod)] = counts.get(id(mod), 0) + c

    for dbls in groups.values():
        for d in dbls:
            hooks.append(d.register_forward_hook(hook))
    model.eval()
    with torch.no_grad():
        for x in images:
            model(x)
            total[0] += 1
    for h in hooks:
        h.remove()
    out = {}
    for name, dbls in groups.items():
        score = 0
        for d in dbls:
            conv, bn = d[0], d[1]
            scale = (bn.weight.abs() / torch.sqrt(bn.running_var + bn.eps)).detach()
            w = conv.weight.detach().flatten(1) * scale[:, None]
            l1, l2 = w.abs().sum(1), w.norm(dim=1)
            act = counts[id(d)] / max(total[0], 1)
            parts = [v / v.max().clamp(min=1e-12) for v in (l1, l2, act)]
            score = score + sum(parts) / 3
        out[name] = score / len(dbls)
    return out


def _take_dbl(dst, src, out_idx, in_idx) -> None:
    w = src[0].weight.detach()
    if in_idx is not None:
        w = w[:, in_idx]
    dst[0].weight.data.copy_(w[out_idx])
    for attr in ("weight", "bias", "running_mean", "running_var"):
        getattr(dst[1], attr).data.copy_(getattr(src[1], attr).detach()[out_idx])


def prune(model: Detector, images, ratio: float = 0.9) -> Detector:
    """A smaller copy of ``model`` keeping ``ratio`` of every group's filters (by importance)."""
    imp = channel_importance(model, images)
    keep = {}
    for name, s in imp.items():
        k = max(4, math.ceil(ratio * len(s)))
        keep[name] = torch.sort(torch.argsort(s, descending=True)[:k]).values
    cfg = model.cfg
    new_cfg = dataclasses.replace(
        cfg, stem=len(keep["stem"]), stages=tuple(len(keep[f"stage{s}"]) for s in range(4)),
        mids=tuple(len(keep[f"mid{s}"]) for s in range(4)), route=len(keep["route"]),
        head=(len(keep["head0"]), len(keep["head1"])))
    new = Detector(new_cfg)
    _take_dbl(new.stem, model.stem, keep["stem"], None)
    prev = keep["stem"]
    for s in range(4):
        ks, km = keep[f"stage{s}"], keep[f"mid{s}"]
        _take_dbl(new.downs[s], model.downs[s], ks, prev)
        _take_dbl(new.res[s].reduce, model.res[s].reduce, km, ks)
        _take_dbl(new.res[s].expand, model.res[s].expand, ks, km)
        prev = ks
    _take_dbl(new.route, model.route, keep["route"], keep[f"stage{cfg.route_from}"])
    head_in = torch.cat([keep["stage3"], cfg.stages[3] + keep["route"]])
    _take_dbl(new.head1, model.head1, keep["head0"], head_in)
    _take_dbl(new.head2, model.head2, keep["head1"], keep["head0"])
    new.out.weight.data.copy_(model.out.weight.detach()[:, keep["head1"]])
    new.out.bias.data.copy_(model.out.bias.detach())
    return new
