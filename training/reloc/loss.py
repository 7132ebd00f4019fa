"""The seed's loss (eq. 2 and 3) with Huber terms: position error, lambda-weighted z, beta-weighted yaw."""

from __future__ import annotations

from training import require_torch

torch = require_torch()

__all__ = ["reloc_loss"]


def reloc_loss(pred, target, lam: float = 0.5, beta: float = 20.0, delta: float = 1.0):
    """Mean over the batch of H(dx) + H(dy) + lam H(dz) + beta H(dyaw).

    H is the Huber function of width ``delta`` (metres; radians for yaw, wrapped to (-pi, pi]);
    seed: the squared 2-norms of eq. 2 and 3 with "Huber loss" (4.1), which we read as Huber in
    place of the squares. beta = 20 m/rad makes 1 deg weigh like 0.35 m in the gradient of the
    linear range only; below delta the terms are quadratic and 1 deg weighs like 0.08 m there
    (20 x 0.0175^2 = 0.35^2 / 20): the 55-minute run with it learnt no yaw. The shipped model's
    second run used beta = 200 (1 deg like 0.25 m).
    """
    d = pred - target
    dyaw = torch.atan2(torch.sin(d[:, 3]), torch.cos(d[:, 3]))
    h = torch.nn.functional.huber_loss
    z = torch.zeros_like(dyaw)
    return (h(d[:, 0], z, delta=delta) + h(d[:, 1], z, delta=delta) + lam * h(d[:, 2], z, delta=delta)
            + beta * h(dyaw, z, delta=delta))
