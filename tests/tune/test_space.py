"""The search spaces: every corner of every space is a valid configuration, the declared
default point is the models' actual default, and a sampled trial's parameters all lie in the space."""

from __future__ import annotations

import itertools

import optuna
import pytest
import torch
from optuna.distributions import CategoricalDistribution

from imureach.models.target import TargetLSTM, TargetModelConfig
from imureach.models.wrist import WristMLP, WristModelConfig
from imureach.tune.models import TUNABLES
from imureach.tune.objective import suggest

DEFAULT_MODELS = {"wrist": WristModelConfig(), "target": TargetModelConfig()}


def _inside(distribution, value) -> bool:
    if isinstance(distribution, CategoricalDistribution):
        return value in distribution.choices
    return distribution.low <= value <= distribution.high


def _extremes(distribution) -> list:
    if isinstance(distribution, CategoricalDistribution):
        return [distribution.choices[0], distribution.choices[-1]]
    return [distribution.low, distribution.high]


@pytest.mark.parametrize("name", sorted(TUNABLES))
def test_the_default_point_is_the_default_configuration(name):
    tunable = TUNABLES[name]
    base = tunable.train_class()
    model, train = tunable.configs(tunable.default, "all", base)
    assert model == DEFAULT_MODELS[name]
    assert train == base  # batch size, learning rate and weight decay at the training defaults
    for key, value in tunable.default.items():
        assert _inside(tunable.space[key], value), key


@pytest.mark.parametrize("name", sorted(TUNABLES))
def test_every_corner_of_the_space_builds_a_model(name):
    tunable = TUNABLES[name]
    names = list(tunable.space)
    corners = list(itertools.product(*(_extremes(tunable.space[n]) for n in names)))
    for values in corners[:: max(1, len(corners) // 64)]:  # an even spread of the 2^d corners
        params = dict(zip(names, values))
        model_config, train_config = tunable.configs(params, "all", tunable.trial_train)
        assert train_config.learning_rate == params["learning_rate"] and train_config.batch_size == params["batch_size"]
        if name == "wrist":
            model = WristMLP(model_config, 18)
            assert model({"imu": torch.zeros(4, 18), "wrist": torch.zeros(4, 3)})[0].shape == ()
            assert len(model_config.hidden_sizes) == params["layers"]
        else:
            model = TargetLSTM(model_config, 3)
            batch = {"windows": torch.zeros(2, model_config.window, 3), "target": torch.zeros(2, 3)}
            assert model(batch)[0].shape == ()


@pytest.mark.parametrize("name", sorted(TUNABLES))
def test_suggest_draws_every_parameter_inside_the_space(name):
    space = TUNABLES[name].space
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(5):
        trial = study.ask()
        params = suggest(trial, space)
        assert set(params) == set(space)
        for key, value in params.items():
            assert _inside(space[key], value), (key, value)
        study.tell(trial, 1.0)
