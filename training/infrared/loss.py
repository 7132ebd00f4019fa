"""Seed 001's detection loss (section 3.2.3).

Localisation: L_loc = lambda_coord (L_CIoU + alpha L_SmoothL1) over (x, y, w, h) in grid units.
Confidence: focal loss with dynamic weights,
L_conf = -alpha (1 - C)^gamma C_hat log C - beta C^gamma (1 - C_hat) log(1 - C),
alpha = N_neg / (N_pos + N_neg), beta = N_pos / (N_pos + N_neg), the counts a sliding average
over batches; the target C_hat is the IoU of the positive's box (YOLOv5's IoU-aware
objectness), 0 elsewhere. Classes: BCE on the positives. Positives are assigned YOLOv5's way:
anchors within a 4x aspect ratio of the box, the box centre's cell and its two nearest
neighbours. ``IRConfig.neg_floor`` > 0 keeps beta from falling below it (a deviation from the seed
that the shipped model's fine-tuning used; see its model card).
"""

from __future__ import annotations

import math

from training import require_torch

torch = require_torch()

__all__ = ["IRLoss", "ciou"]


def ciou(a, b, eps: float = 1e-7):
    """Complete IoU of (N, 4) xywh boxes a and b."""
    ax1, ay1, ax2, ay2 = a[:, 0] - a[:, 2] / 2, a[:, 1] - a[:, 3] / 2, a[:, 0] + a[:, 2] / 2, a[:, 1] + a[:, 3] / 2
    bx1, by1, bx2, by2 = b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2, b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3] / 2
    inter = (torch.min(ax2, bx2) - torch.max(ax1, bx1)).clamp(0) * (torch.min(ay2, by2) - torch.max(ay1, by1)).clamp(0)
    union = a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - inter + eps
    iou = inter / union
    cw = torch.max(ax2, bx2) - torch.min(ax1, bx1)
    ch = torch.max(ay2, by2) - torch.min(ay1, by1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = (a[:, 0] - b[:, 0]) ** 2 + (a[:, 1] - b[:, 1]) ** 2
    v = (4 / math.pi ** 2) * (torch.atan(b[:, 2] / (b[:, 3] + eps)) - torch.atan(a[:, 2] / (a[:, 3] + eps))) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


class IRLoss:
    """Callable ``(raw maps, targets) -> (loss, parts)``; targets (M, 6) rows [image, class, cx, cy, w, h] px."""

    def __init__(self, cfg) -> None:
        self.cfg = cfg
        self.anchors = torch.tensor(cfg.anchors, dtype=torch.float32).view(3, 3, 2)
        self.n_pos, self.n_neg = None, None
        self.balance = (4.0, 1.0, 0.4)  # YOLOv5's per-scale objectness balance

    def _dynamic(self, pos: float, neg: float) -> tuple[float, float]:
        m = self.cfg.ema
        self.n_pos = pos if self.n_pos is None else m * self.n_pos + (1 - m) * pos
        self.n_neg = neg if self.n_neg is None else m * self.n_neg + (1 - m) * neg
        total = self.n_pos + self.n_neg
        return self.n_neg / total, max(self.n_pos / total, self.cfg.neg_floor)

    def assign(self, targets, k: int, shape):
        """Positive (image, anchor, gy, gx) indices, target xywh in grid units and classes at scale k."""
        s = self.cfg.strides[k]
        H, W = shape
        anc = self.anchors[k] / s
        if not len(targets):
            return None
        t = targets.clone()
        t[:, 2:] = t[:, 2:] / s
        r = t[None, :, 4:6] / anc[:, None]
        ok = torch.max(r, 1 / r).max(2).values < 4.0
        a_idx, t_idx = ok.nonzero(as_tuple=True)
        if not len(a_idx):
            return None
        tt = t[t_idx]
        g = tt[:, 2:4]
        frac = g % 1.0
        offs = [torch.zeros(2)]
        sel = [torch.ones(len(g), dtype=torch.bool)]
        near = (((-1, 0), (frac[:, 0] < 0.5) & (g[:, 0] > 1)), ((0, -1), (frac[:, 1] < 0.5) & (g[:, 1] > 1)),
                ((1, 0), (frac[:, 0] > 0.5) & (g[:, 0] < W - 1)), ((0, 1), (frac[:, 1] > 0.5) & (g[:, 1] < H - 1)))
        for d, m in near:
            offs.append(torch.tensor(d, dtype=torch.float32))
            sel.append(m)
        rows, cells, anchors = [], [], []
        for o, m in zip(offs, sel, strict=True):
            rows.append(tt[m])
            cells.append((g[m] + o).long())
            anchors.append(a_idx[m])
        tt, cell, a = torch.cat(rows), torch.cat(cells), torch.cat(anchors)
        cell[:, 0].clamp_(0, W - 1)
        cell[:, 1].clamp_(0, H - 1)
        b = tt[:, 0].long()
        txy = tt[:, 2:4] - cell
        return b, a, cell[:, 1], cell[:, 0], torch.cat([txy, tt[:, 4:6]], 1), tt[:, 1].long(), anc

    def __call__(self, outs, targets):
        """Total loss and its parts (loc, conf, cls)."""
        cfg = self.cfg
        loc = torch.zeros(())
        cls = torch.zeros(())
        conf = torch.zeros(())
        pos_total, all_total = 0, 0
        objs = []
        for k, raw in enumerate(outs):
            B, A, no, H, W = raw.shape
            p = raw.permute(0, 1, 3, 4, 2)
            tobj = torch.zeros(B, A, H, W)
            got = self.assign(targets, k, (H, W))
            if got is not None:
                b, a, gy, gx, tbox, tcls, anc = got
                ps = p[b, a, gy, gx]
                pxy = ps[:, :2].sigmoid() * 2 - 0.5
                pwh = (ps[:, 2:4].sigmoid() * 2) ** 2 * anc[a]
                pbox = torch.cat([pxy, pwh], 1)
                iou = ciou(pbox, tbox)
                sl1 = torch.nn.functional.smooth_l1_loss(pbox, tbox, reduction="none").sum(1)
                loc = loc + ((1 - iou) + cfg.smooth_l1 * sl1).mean()
                tobj[b, a, gy, gx] = iou.detach().clamp(0).to(tobj.dtype)
                onehot = torch.zeros_like(ps[:, 5:])
                onehot[torch.arange(len(tcls)), tcls] = 1.0
                cls = cls + torch.nn.functional.binary_cross_entropy_with_logits(ps[:, 5:], onehot)
            objs.append((p[..., 4], tobj, self.balance[k]))
            pos_total += int((tobj > 0).sum())
            all_total += tobj.numel()
        alpha, beta = self._dynamic(max(pos_total, 1), max(all_total - pos_total, 1))
        g = cfg.gamma
        for logit, t, bal in objs:
            c = logit.sigmoid().clamp(1e-6, 1 - 1e-6)
            l = -alpha * (1 - c) ** g * t * torch.log(c) - beta * c ** g * (1 - t) * torch.log(1 - c)
            conf = conf + bal * l.sum() / max(pos_total, 1)
        total = cfg.box_gain * loc + cfg.obj_gain * conf + cfg.cls_gain * cls
        return total, (float(loc), float(conf), float(cls))
