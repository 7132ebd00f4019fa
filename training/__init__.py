"""Reproducible training of the shipped arch detector (optional extra ``train``: PyTorch).

``python -m training.train`` (``make train``) renders the simulator data sets, trains the
Darknet-style detector, prunes it twice, fine-tunes, exports ONNX and quantises it to 8 bit;
docs/detector.md and the model card say what comes out. Importing this package needs no
torch; the modules that do call ``require_torch()``.
"""

from __future__ import annotations

from kinematics.errors import SprayplanError

__all__ = ["require_torch"]


def require_torch():
    """The ``torch`` module, or a ``SprayplanError`` that says how to install it."""
    try:
        import torch
    except ImportError as e:
        raise SprayplanError("training needs PyTorch: install the 'train' extra, "
                             "pip install -e '.[train]' (torch==2.13.0)") from e
    return torch
