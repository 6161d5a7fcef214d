from imureach.models.armvec.config import ArmVecModelConfig
from imureach.models.armvec.model import ArmVecMLP, SeparatedGraph

__all__ = ["ArmVecMLP", "ArmVecModelConfig", "SeparatedGraph"]
