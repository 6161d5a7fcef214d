from imureach.models.target.config import TARGET_INPUTS, TargetModelConfig
from imureach.models.target.model import TargetLSTM, assemble_inputs

__all__ = ["TARGET_INPUTS", "TargetLSTM", "TargetModelConfig", "assemble_inputs"]
