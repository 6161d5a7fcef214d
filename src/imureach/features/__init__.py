"""Named feature sets (subsets of the 18 IMU channels) and the fitted normaliser."""

from imureach.features.normalizer import Normalizer
from imureach.features.sets import FEATURE_SETS, feature_channels, select_channels

__all__ = ["FEATURE_SETS", "Normalizer", "feature_channels", "select_channels"]
