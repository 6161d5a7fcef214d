"""The cell-posterior target model: the recurrent model's GRU with a head that gives, at every step,
a distribution over the board's cells and a Gaussian about each cell's final wrist."""

from imureach.models.posterior.config import PosteriorModelConfig
from imureach.models.posterior.model import CellPosterior, PosteriorStep, predict_distribution

__all__ = ["CellPosterior", "PosteriorModelConfig", "PosteriorStep", "predict_distribution"]
