"""Baselines on the same data and metric: what the learned models must beat.

Target predictors (``predict`` returns (E, T, 3) m predictions of the final wrist position at
every frame, NaN where none is made): ``mean_target``, ``min_jerk``, ``nearest_neighbour``.
Wrist estimator: ``filter_fk`` (an AHRS filter, a static calibration and the paper's eq. 1-3).
"""

from imureach.models.baselines.filter_fk import FilterForwardKinematics
from imureach.models.baselines.target import MeanTarget, MinimumJerk, NearestNeighbour

TARGET_BASELINES = {"mean_target": MeanTarget, "min_jerk": MinimumJerk, "nearest_neighbour": NearestNeighbour}
WRIST_BASELINES = {"filter_fk": FilterForwardKinematics}

__all__ = ["FilterForwardKinematics", "MeanTarget", "MinimumJerk", "NearestNeighbour", "TARGET_BASELINES",
           "WRIST_BASELINES"]
