"""Seed 001's lightweight YOLOv5 for infrared: one input channel, halved channels, SE in the C3 blocks.

YOLOv5 v6 layout: a CSP backbone of Conv (conv + BN + SiLU) and C3 blocks with SPPF, a PANet
neck and three detection scales (strides 8, 16, 32), each with three anchors. Each C3 ends in a
squeeze-and-excitation block (global average pool, FC C -> C/r, ReLU, FC -> C, sigmoid, channel
scale; seed eqs. 6-8). The export graph decodes YOLOv5's way (xy = (2 sigmoid - 0.5 + cell) *
stride, wh = (2 sigmoid)^2 * anchor) and returns ``[x1, y1, x2, y2, confidence, confidence *
class probability...]`` rows, the contract of perception/detection/detector.py.
"""

from __future__ import annotations

from training import require_torch
from training.infrared.config import IRConfig

torch = require_torch()
nn = torch.nn

__all__ = ["C3SE", "Conv", "Decode", "ExportWrapper", "IRYolo", "SE"]


class Conv(nn.Sequential):
    """Conv2d + BatchNorm + SiLU."""

    def __init__(self, c_in: int, c_out: int, k: int = 1, s: int = 1, p: int | None = None) -> None:
        super().__init__(nn.Conv2d(c_in, c_out, k, s, k // 2 if p is None else p, bias=False),
                         nn.BatchNorm2d(c_out), nn.SiLU())


class SE(nn.Module):
    """Squeeze-and-excitation with reduction ratio r."""

    def __init__(self, c: int, r: int = 4) -> None:
        super().__init__()
        self.fc = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(c, max(4, c // r), 1), nn.ReLU(),
                                nn.Conv2d(max(4, c // r), c, 1), nn.Sigmoid())

    def forward(self, x):
        """Scale each channel by its excitation s_c."""
        return x * self.fc(x)


class Bottleneck(nn.Module):
    """1x1 then 3x3 conv, with a shortcut."""

    def __init__(self, c: int, shortcut: bool = True) -> None:
        super().__init__()
        self.cv1, self.cv2, self.add = Conv(c, c, 1), Conv(c, c, 3), shortcut

    def forward(self, x):
        """Residual bottleneck."""
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3SE(nn.Module):
    """YOLOv5's C3 (CSP with n bottlenecks) followed by an SE block."""

    def __init__(self, c_in: int, c_out: int, n: int = 1, shortcut: bool = True, r: int = 4) -> None:
        super().__init__()
        h = c_out // 2
        self.cv1, self.cv2 = Conv(c_in, h, 1), Conv(c_in, h, 1)
        self.m = nn.Sequential(*(Bottleneck(h, shortcut) for _ in range(n)))
        self.cv3 = Conv(2 * h, c_out, 1)
        self.se = SE(c_out, r)

    def forward(self, x):
        """CSP split, bottlenecks on one half, concat, 1x1, SE."""
        return self.se(self.cv3(torch.cat([self.m(self.cv1(x)), self.cv2(x)], 1)))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast (three chained 5x5 max pools)."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        h = c_in // 2
        self.cv1, self.cv2 = Conv(c_in, h, 1), Conv(4 * h, c_out, 1)
        self.pool = nn.MaxPool2d(5, 1, 2)

    def forward(self, x):
        """Concat of x and its pooled versions."""
        x = self.cv1(x)
        y1 = self.pool(x)
        y2 = self.pool(y1)
        return self.cv2(torch.cat([x, y1, y2, self.pool(y2)], 1))


class IRYolo(nn.Module):
    """The detector: (B, 1, H, W) in [0, 1] -> three raw maps (B, 3, 5 + N, H/s, W/s)."""

    def __init__(self, cfg: IRConfig) -> None:
        super().__init__()
        self.cfg = cfg
        w0, w1, w2, w3, w4 = cfg.widths
        n, r = cfg.depth, cfg.se_ratio
        self.stem = Conv(1, w0, 6, 2, 2)
        self.s2 = nn.Sequential(Conv(w0, w1, 3, 2), C3SE(w1, w1, n, r=r))
        self.s3 = nn.Sequential(Conv(w1, w2, 3, 2), C3SE(w2, w2, n, r=r))
        self.s4 = nn.Sequential(Conv(w2, w3, 3, 2), C3SE(w3, w3, n, r=r))
        self.s5 = nn.Sequential(Conv(w3, w4, 3, 2), C3SE(w4, w4, n, r=r), SPPF(w4, w4))
        self.lat5, self.lat4 = Conv(w4, w3, 1), Conv(w3, w2, 1)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.td4 = C3SE(2 * w3, w3, n, False, r)
        self.td3 = C3SE(2 * w2, w2, n, False, r)
        self.dn3, self.bu4 = Conv(w2, w2, 3, 2), C3SE(2 * w2, w3, n, False, r)
        self.dn4, self.bu5 = Conv(w3, w3, 3, 2), C3SE(2 * w3, w4, n, False, r)
        no = 5 + len(cfg.classes)
        self.heads = nn.ModuleList(nn.Conv2d(c, 3 * no, 1) for c in (w2, w3, w4))
        self._init_bias()

    def _init_bias(self) -> None:
        import math

        w, h = self.cfg.input_size
        no = 5 + len(self.cfg.classes)
        for head, s in zip(self.heads, self.cfg.strides, strict=True):
            b = head.bias.view(3, no).detach()
            b[:, 4] += math.log(8 / (w / s * h / s))  # about 8 objects per image
            b[:, 5:] += math.log(0.6 / (len(self.cfg.classes) - 0.99))
            head.bias = nn.Parameter(b.view(-1))

    def forward(self, x):
        """Raw head outputs per scale, each (B, 3, 5 + N, H/s, W/s)."""
        p3 = self.s3(self.s2(self.stem(x)))
        p4 = self.s4(p3)
        p5 = self.s5(p4)
        h5 = self.lat5(p5)
        n4 = self.td4(torch.cat([self.up(h5), p4], 1))
        h4 = self.lat4(n4)
        o3 = self.td3(torch.cat([self.up(h4), p3], 1))
        o4 = self.bu4(torch.cat([self.dn3(o3), h4], 1))
        o5 = self.bu5(torch.cat([self.dn4(o4), h5], 1))
        no = 5 + len(self.cfg.classes)
        out = []
        for head, f in zip(self.heads, (o3, o4, o5), strict=True):
            y = head(f)
            out.append(y.view(y.shape[0], 3, no, y.shape[2], y.shape[3]))
        return out


class Decode(nn.Module):
    """Raw maps -> (B, A, 5 + N) rows [x1, y1, x2, y2, conf, conf * p_class...] in input pixels."""

    def __init__(self, cfg: IRConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.register_buffer("anchors", torch.tensor(cfg.anchors, dtype=torch.float32).view(3, 3, 2))

    def boxes(self, raw, k: int):
        """(B, 3, H, W, 4) xywh [input px] of scale k."""
        s = self.cfg.strides[k]
        _, _, _, H, W = raw.shape
        gy, gx = torch.meshgrid(torch.arange(H, dtype=torch.float32), torch.arange(W, dtype=torch.float32),
                                indexing="ij")
        t = raw.permute(0, 1, 3, 4, 2)
        xy = (t[..., 0:2].sigmoid() * 2 - 0.5 + torch.stack([gx, gy], -1)) * s
        wh = (t[..., 2:4].sigmoid() * 2) ** 2 * self.anchors[k].view(1, 3, 1, 1, 2)
        return torch.cat([xy, wh], -1), t

    def forward(self, outs):
        """Decoded rows of all scales."""
        rows = []
        for k, raw in enumerate(outs):
            b, t = self.boxes(raw, k)
            conf = t[..., 4:5].sigmoid()
            cls = t[..., 5:].sigmoid() * conf
            xyxy = torch.cat([b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2], -1)
            r = torch.cat([xyxy, conf, cls], -1)
            rows.append(r.reshape(r.shape[0], -1, r.shape[-1]))
        return torch.cat(rows, 1)


class ExportWrapper(nn.Module):
    """Detector + decode, the exported graph."""

    def __init__(self, model: IRYolo) -> None:
        super().__init__()
        self.model, self.decode = model, Decode(model.cfg)

    def forward(self, x):
        """(1, 1, H, W) -> (1, A, 5 + N)."""
        return self.decode(self.model(x))
