"""Named training profiles: one registry that the demo, the study, the rendezvous models and tuning read."""

from __future__ import annotations

import pytest

from imureach.errors import InputError
from imureach.study import profiles as study_profiles
from imureach.train.profiles import PROFILES, TrainingProfile, training_profile
from imureach.train.target import TargetTrainConfig
from imureach.train.wrist import WristTrainConfig
from imureach.tune.models import tunable


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_every_profile_is_found_by_its_name(name: str) -> None:
    profile = training_profile(name)
    assert isinstance(profile, TrainingProfile) and profile.name == name
    assert isinstance(profile.wrist, WristTrainConfig) and isinstance(profile.target, TargetTrainConfig)


def test_an_unknown_profile_names_the_choices() -> None:
    with pytest.raises(InputError, match=r"^unknown training profile 'fast'; choose from tiny, quick, full$"):
        training_profile("fast")


def test_with_seed_reseeds_both_models_and_nothing_else() -> None:
    quick = training_profile("quick")
    seeded = quick.with_seed(5)
    assert (seeded.wrist.seed, seeded.target.seed) == (5, 5)
    assert seeded.with_seed(quick.wrist.seed) == quick


def test_with_patience_stops_both_models_early_and_changes_nothing_else() -> None:
    quick = training_profile("quick")
    patient = quick.with_patience(2)
    assert (patient.wrist.patience, patient.target.patience) == (2, 2)
    assert (quick.wrist.patience, quick.target.patience) == (0, 0)  # the profiles themselves train every epoch
    assert patient.with_patience(0) == quick


@pytest.mark.parametrize("name", sorted(study_profiles.PROFILES))
def test_each_study_profile_trains_on_the_training_profile_of_its_name(name: str) -> None:
    assert study_profiles.PROFILES[name]().training == training_profile(name)


def test_tuning_trials_train_on_the_quick_profile() -> None:
    quick = training_profile("quick")
    assert tunable("wrist").trial_train == quick.wrist and tunable("target").trial_train == quick.target


def test_the_profiles_train_for_longer_in_order() -> None:
    tiny, quick, full = (training_profile(name) for name in ("tiny", "quick", "full"))
    assert tiny.wrist.epochs < quick.wrist.epochs < full.wrist.epochs
    assert tiny.target.epochs <= quick.target.epochs < full.target.epochs
