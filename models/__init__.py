"""Training-only code for the ASRN (spec §5–§8, §11): network, torch kinematics, generated data, training,
ONNX export and evaluation. Needs the ``[train]`` extra (PyTorch); the service never imports this package.
"""
