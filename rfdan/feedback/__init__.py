"""Experience feedback by field spec estimation (paper section 3.3.1, Figures 7a, 7b, 8):
deploy a controller in the field, estimate the field's spec from what it saw, retrain.

``deploy.py`` and ``estimate.py`` are torch-free; ``retrain.py`` needs torch.
"""
