"""ONNX Runtime inference for the ASRN (``models/asrn.onnx`` + ``models/manifest.json``)."""

from service.inference.model import (
    ASM_CHANNELS,
    OUT_CHANNELS,
    STATIC_CHANNELS,
    AsrnModel,
    ModelContractError,
)

__all__ = ["ASM_CHANNELS", "OUT_CHANNELS", "STATIC_CHANNELS", "AsrnModel", "ModelContractError"]
