"""Hyper-parameter search: Optuna studies over the models' search spaces, local or across machines."""
