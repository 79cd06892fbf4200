"""The energy model: masked bidirectional transformer, its heads and the trajectory energy."""

from adaptformer.model.transformer import (
    EnergyTransformer,
    ModelConfig,
    ModelOutput,
    check_compatible,
)

__all__ = ["EnergyTransformer", "ModelConfig", "ModelOutput", "check_compatible"]
