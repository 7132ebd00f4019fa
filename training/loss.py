"""The training loss: GIoU box loss, objectness with an IoU target, class BCE.

Objectness is trained toward the IoU of the predicted box with its ground truth where an
anchor is responsible (seed 000, eq. (3): confidence = Pr(object) * IoU) and toward 0
elsewhere. Each ground-truth box is assigned, in the cell holding its centre, to every
anchor whose width and height ratios to it are within 4 (the best one if none is), and
likewise in the two neighbouring cells nearest to that centre (YOLOv5), so that each box
has up to three times as many positive predictions.
"""

from __future__ import annotations

from training import require_torch
from training.model import Decode

torch = require_torch()

__all__ = ["YoloLoss", "giou"]


def giou(a, b):
    """Generalised IoU of centre-size boxes (..., 4)."""
    a1, a2 = a[..., :2] - a[..., 2:] / 2, a[..., :2] + a[..., 2:] / 2
    b1, b2 = b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2
    inter = (torch.min(a2, b2) - torch.max(a1, b1)).clamp(min=0).prod(-1)
    union = a[..., 2:].prod(-1) + b[..., 2:].prod(-1) - inter + 1e-9
    iou = inter / union
    hull = (torch.max(a2, b2) - torch.min(a1, b1)).clamp(min=0).prod(-1) + 1e-9
    return iou - (hull - union) / hull


class YoloLoss:
    """Loss of raw predictions against per-image targets.

    targets: list (per image) of (K, 5) tensors ``[class, cx, cy, w, h]`` in input pixels.
    Weights: box, obj, cls (YOLOv5's balance for a 256 px input and one class).
    """

    def __init__(self, cfg, box: float = 0.05, obj: float = 0.2, cls: float = 0.05) -> None:
        self.cfg = cfg
        self.decode = Decode(cfg)
        self.w = (box, obj, cls)
        self.bce = torch.nn.BCEWithLogitsLoss()

    def __call__(self, raw, targets):
        """(total, parts dict) for one batch."""
        dev = raw.device
        B, A, rows, cols, C = raw.shape
        anchors = self.decode.anchors.view(-1, 2).to(dev)
        stride = float(self.cfg.stride)
        bi, ai, gy, gx, tbox, tcls = [], [], [], [], [], []
        for b, t in enumerate(targets):
            if not len(t):
                continue
            wh = t[:, 3:5]
            r = wh[:, None, :] / anchors[None]
            ratio = torch.max(r, 1 / r).max(-1).values  # (K, A)
            ok = ratio < 4.0
            ok[torch.arange(len(t)), ratio.argmin(1)] = True
            k, a = ok.nonzero(as_tuple=True)
            gxy = t[k, 1:3] / stride
            frac = gxy - gxy.floor()
            base = gxy.long()
            for off, use in (((0, 0), torch.ones_like(k, dtype=torch.bool)),
                             ((-1, 0), (frac[:, 0] < 0.5) & (base[:, 0] > 0)),
                             ((1, 0), (frac[:, 0] >= 0.5) & (base[:, 0] < cols - 1)),
                             ((0, -1), (frac[:, 1] < 0.5) & (base[:, 1] > 0)),
                             ((0, 1), (frac[:, 1] >= 0.5) & (base[:, 1] < rows - 1))):
                kk = k[use]
                bi.append(torch.full_like(kk, b))
                ai.append(a[use])
                gx.append((base[use, 0] + off[0]).clamp(0, cols - 1))
                gy.append((base[use, 1] + off[1]).clamp(0, rows - 1))
                tbox.append(t[kk, 1:5])
                tcls.append(t[kk, 0].long())
        tobj = torch.zeros(raw.shape[:4], device=dev)
        lbox = torch.zeros((), device=dev)
        lcls = torch.zeros((), device=dev)
        if bi:
            bi, ai, gy, gx = (torch.cat(v) for v in (bi, ai, gy, gx))
            tbox, tcls = torch.cat(tbox), torch.cat(tcls)
            p = raw[bi, ai, gy, gx]
            s = torch.sigmoid(p[:, :4])
            grid = torch.stack([gx, gy], -1).float()
            pxy = (s[:, :2] * 2 - 0.5 + grid) * stride
            pwh = (s[:, 2:4] * 2) ** 2 * anchors[ai]
            g = giou(torch.cat([pxy, pwh], -1), tbox)
            lbox = (1 - g).mean()
            tobj[bi, ai, gy, gx] = g.detach().clamp(0).to(tobj.dtype)
            onehot = torch.zeros_like(p[:, 5:])
            onehot[torch.arange(len(tcls)), tcls] = 1
            lcls = self.bce(p[:, 5:], onehot)
        lobj = self.bce(raw[..., 4], tobj)
        wb, wo, wc = self.w
        total = (wb * lbox + wo * lobj + wc * lcls) * B
        return total, {"box": float(lbox.detach()), "obj": float(lobj.detach()), "cls": float(lcls.detach())}
