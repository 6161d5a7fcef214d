from imureach.models.wrist.config import WristModelConfig
from imureach.models.wrist.model import WristMLP

__all__ = ["WristMLP", "WristModelConfig"]
