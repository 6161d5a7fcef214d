"""Models: the wrist-position MLP (the paper's map Gamma), the target predictors (map Phi) and baselines."""
