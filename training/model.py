"""The Darknet-style one-stage detector (seed 000, III.B.2 and Fig. 6), in PyTorch.

Successive 3x3 and 1x1 convolutions (DBL: conv, batch norm, leaky ReLU) with one residual
unit per stage, no pooling and no upsampling: a lower stage (stride 8) is brought down to
the output stride (16) by a stride-2 DBL and concatenated with stage 4. Each of the (rows x columns) cells
predicts B anchors with N + 5 values (x, y, w, h, confidence, N class probabilities).
``Decode`` turns that into boxes and the class-specific score of equation (4),
Pr(class | object) * confidence; it is part of the exported graph.
"""

from __future__ import annotations

from training import require_torch
from training.config import DetectorConfig

torch = require_torch()
nn = torch.nn

__all__ = ["DBL", "Decode", "Detector", "ExportWrapper", "Residual"]


class DBL(nn.Sequential):
    """Conv (no bias) + BatchNorm + LeakyReLU(0.1)."""

    def __init__(self, c_in: int, c_out: int, k: int, stride: int = 1) -> None:
        super().__init__(nn.Conv2d(c_in, c_out, k, stride, k // 2, bias=False), nn.BatchNorm2d(c_out),
                         nn.LeakyReLU(0.1))


class Residual(nn.Module):
    """Darknet residual unit: x + DBL3x3(DBL1x1(x))."""

    def __init__(self, c: int, mid: int) -> None:
        super().__init__()
        self.reduce = DBL(c, mid, 1)
        self.expand = DBL(mid, c, 3)

    def forward(self, x):
        """X + expand(reduce(x))."""
        return x + self.expand(self.reduce(x))


class Detector(nn.Module):
    """Backbone and head; ``forward`` gives raw (batch, B, rows, cols, N + 5) predictions."""

    def __init__(self, cfg: DetectorConfig) -> None:
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.stem = DBL(1, cfg.stem, 3, 2)
        downs, res = [], []
        c = cfg.stem
        for w, m, st in zip(cfg.stages, cfg.mids, cfg.stage_strides, strict=True):
            downs.append(DBL(c, w, 3, st))
            res.append(Residual(w, m))
            c = w
        self.downs, self.res = nn.ModuleList(downs), nn.ModuleList(res)
        self.route = DBL(cfg.stages[cfg.route_from], cfg.route, 3, 2)
        self.head1 = DBL(cfg.stages[3] + cfg.route, cfg.head[0], 1)
        self.head2 = DBL(cfg.head[0], cfg.head[1], 3)
        self.B, self.N = len(cfg.anchors), len(cfg.classes)
        self.out = nn.Conv2d(cfg.head[1], self.B * (5 + self.N), 1)

    def forward(self, x):
        """x: (batch, 1, H, W) in [0, 1] -> (batch, B, rows, cols, N + 5) raw logits."""
        x = self.stem(x)
        feats = []
        for d, r in zip(self.downs, self.res, strict=True):
            x = r(d(x))
            feats.append(x)
        x = torch.cat([feats[3], self.route(feats[self.cfg.route_from])], dim=1)
        x = self.out(self.head2(self.head1(x)))
        b, _, h, w = x.shape
        return x.view(b, self.B, 5 + self.N, h, w).permute(0, 1, 3, 4, 2)


class Decode(nn.Module):
    """Raw predictions -> (batch, B * rows * cols, 4 + 1 + N).

    Per row: box [x1, y1, x2, y2] in input pixels, confidence, class-specific scores
    (equation (4)).
    """

    def __init__(self, cfg: DetectorConfig) -> None:
        super().__init__()
        cols, rows = cfg.grid
        gy, gx = torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij")
        self.register_buffer("grid", torch.stack([gx, gy], -1).float().view(1, 1, rows, cols, 2))
        self.register_buffer("anchors", torch.tensor(cfg.anchors).float().view(1, -1, 1, 1, 2))
        self.stride = float(cfg.stride)

    def boxes(self, raw):
        """(..., 4) centre-size boxes [px] from raw logits (YOLOv5-style bounded decode)."""
        s = torch.sigmoid(raw[..., :4])
        xy = (s[..., :2] * 2 - 0.5 + self.grid) * self.stride
        wh = (s[..., 2:4] * 2) ** 2 * self.anchors
        return torch.cat([xy, wh], -1)

    def forward(self, raw):
        """Decoded, flattened predictions (see the class docstring)."""
        b = self.boxes(raw)
        conf = torch.sigmoid(raw[..., 4:5])
        cls = torch.sigmoid(raw[..., 5:])
        xyxy = torch.cat([b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2], -1)
        out = torch.cat([xyxy, conf, cls * conf], -1)
        return out.reshape(out.shape[0], -1, out.shape[-1])


class ExportWrapper(nn.Module):
    """Detector + Decode as one graph for ONNX: (1, 1, H, W) -> (1, A, 5 + N)."""

    def __init__(self, model: Detector) -> None:
        super().__init__()
        self.model = model
        self.decode = Decode(model.cfg)

    def forward(self, x):
        """Decoded predictions of image batch ``x``."""
        return self.decode(self.model(x))
