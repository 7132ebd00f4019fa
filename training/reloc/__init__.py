"""Training of the relocalization regressor (issue 10, seed 002); needs the ``train`` extra (torch).

``python -m training.reloc.train`` trains the DenseNet-style regressor on scans of the simulated
long tunnel (``sim.long_tunnel``), exports ONNX and writes the metrics and the model card.
Importing this package needs no torch.
"""

__all__ = []
