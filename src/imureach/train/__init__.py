"""Training: curriculum schedules, the training loop, checkpoints."""
