"""The seed's DenseNet-style pose regressor (seed 002, 3.2 and Table 1), narrowed for a CPU.

Six convolutional blocks with the kernels of Table 1 (block0: 7; block1: 7, 5; block2: 5, 5;
block3: 5, 5, 3; block4 and block5: 3, 3, 3), each conv followed by batch norm and leaky ReLU
and each block ending in a pooling layer. Dense connections: block k takes, besides the previous
block's output, every earlier block's output through a resize module (1x1 convolution and average
pooling to block k's input size), concatenated. Three fully connected layers map the flattened
last block to [x, y, z, yaw]; the network's head turns its normalised outputs into metres and
radians with the map's pose box (``center``, ``scale`` buffers), so the ONNX graph gives SI units.

What differs from Table 1, for 2 CPU cores: widths are ``widths`` (default 8..64, Table 1's
64..512 divided by 8), block0's 7 x 7 convolution has stride ``stem_stride`` = 7 (0.7 m patches,
448 -> 64; the seed gives no strides; ``stem_pool`` can average-pool the input before it), so
that every later map is a power of two and the resize modules pool by whole factors,
the resize modules reduce to ``resize_channels`` channels, and block5 does not pool.
"""

from __future__ import annotations

from training import require_torch

torch = require_torch()
nn = torch.nn

__all__ = ["KERNELS", "RelocNet"]

KERNELS = ((7,), (7, 5), (5, 5), (5, 5, 3), (3, 3, 3), (3, 3, 3))  # Table 1


def _cbl(c_in: int, c_out: int, k: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, stride, k // 2, bias=False), nn.BatchNorm2d(c_out),
                         nn.LeakyReLU(0.1))


class RelocNet(nn.Module):
    """(B, 9, 448, 448) -> (B, 4) [x, y, z, yaw] in metres and radians."""

    def __init__(self, center=(0.0, 0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0, 1.0),
                 widths=(8, 12, 24, 32, 48, 64), resize_channels: int = 8, size: int = 448,
                 stem_pool: int = 1, stem_stride: int = 7) -> None:
        super().__init__()
        self.widths = tuple(widths)
        self.stem = nn.AvgPool2d(stem_pool) if stem_pool > 1 else nn.Identity()
        blocks, resizes = [], []
        sizes = []
        s = size // stem_pool
        c_in = 9
        for k, kernels in enumerate(KERNELS):
            layers = []
            c = c_in
            for j, kern in enumerate(kernels):
                layers.append(_cbl(c, widths[k], kern, stem_stride if (k == 0 and j == 0) else 1))
                c = widths[k]
            s = s // stem_stride if k == 0 else s
            if k < len(KERNELS) - 1:  # block5 does not pool
                layers.append(nn.MaxPool2d(2))
                s //= 2
            sizes.append(s)
            blocks.append(nn.Sequential(*layers))
            # inputs of block k + 1: block k's output plus every earlier block resized
            c_in = widths[k] + resize_channels * k
        self.blocks = nn.ModuleList(blocks)
        for k in range(1, len(KERNELS)):
            resizes.append(nn.ModuleList([nn.Sequential(nn.Conv2d(widths[j], resize_channels, 1, bias=False),
                                                        nn.AvgPool2d(sizes[j] // sizes[k - 1]))
                                          for j in range(k - 1)]))
        self.resizes = nn.ModuleList(resizes)
        flat = widths[-1] * sizes[-1] ** 2
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(flat, 256), nn.LeakyReLU(0.1), nn.Dropout(0.1),
                                nn.Linear(256, 128), nn.LeakyReLU(0.1), nn.Linear(128, 4))
        self.register_buffer("center", torch.tensor(center, dtype=torch.float32))
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))

    def forward(self, x):
        """Pose [x, y, z, yaw] per batch row."""
        outs = []
        h = self.stem(x)
        for k, block in enumerate(self.blocks):
            if k >= 2:
                h = torch.cat([h] + [r(o) for r, o in zip(self.resizes[k - 1], outs[:-1], strict=True)], 1)
            h = block(h)
            outs.append(h)
        return self.center + self.scale * torch.tanh(self.fc(h))
