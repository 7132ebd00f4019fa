"""Training of the shipped infrared obstacle detector (seed 001's lightweight YOLOv5; extra ``train``).

``python -m training.infrared.train`` renders simulated infrared sets (training/data/ir_*),
trains ``IRYolo``, exports ONNX to perception/models/ir_yolo_se.onnx and writes its model card.
Importing this package needs no torch.
"""
