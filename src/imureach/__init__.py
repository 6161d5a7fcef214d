"""imureach: wrist position and reach-target prediction from two wearable IMUs."""

__version__ = "0.1.0"
