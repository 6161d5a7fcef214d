"""Named feature sets, channel selection and the fitted normaliser."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.data.schema import IMU_CHANNELS
from imureach.features import (
    FEATURE_SETS,
    Normalizer,
    feature_channels,
    select_channels,
)
from imureach.features.sets import FEATURE_SET_LABELS

EXPECTED_COUNTS = {"all": 18, "accel": 6, "accel_mag": 12, "gyro": 6, "mag": 6, "wrist_only": 9, "upper_arm_only": 9}


def band_sensor(channel: str) -> tuple[str, str]:
    band, sensor, _ = channel.rsplit("_", 2)
    return band, sensor


def test_the_named_sets_and_their_sizes() -> None:
    assert set(FEATURE_SETS) == set(EXPECTED_COUNTS) == set(FEATURE_SET_LABELS)
    assert {name: len(channels) for name, channels in FEATURE_SETS.items()} == EXPECTED_COUNTS


@pytest.mark.parametrize(
    ("name", "bands", "sensors"),
    [
        ("all", {"wrist", "upper_arm"}, {"gyro", "accel", "mag"}),
        ("accel", {"wrist", "upper_arm"}, {"accel"}),
        ("accel_mag", {"wrist", "upper_arm"}, {"accel", "mag"}),
        ("gyro", {"wrist", "upper_arm"}, {"gyro"}),
        ("mag", {"wrist", "upper_arm"}, {"mag"}),
        ("wrist_only", {"wrist"}, {"gyro", "accel", "mag"}),
        ("upper_arm_only", {"upper_arm"}, {"gyro", "accel", "mag"}),
    ],
)
def test_membership(name: str, bands: set[str], sensors: set[str]) -> None:
    channels = feature_channels(name)
    expected = [c for c in IMU_CHANNELS if band_sensor(c)[0] in bands and band_sensor(c)[1] in sensors]
    assert list(channels) == expected  # exactly these, in IMU_CHANNELS order
    assert len(set(channels)) == len(channels)


def test_all_is_the_device_order() -> None:
    assert FEATURE_SETS["all"] == IMU_CHANNELS
    assert IMU_CHANNELS[:3] == ("wrist_gyro_x", "wrist_gyro_y", "wrist_gyro_z")
    assert IMU_CHANNELS[9:12] == ("upper_arm_gyro_x", "upper_arm_gyro_y", "upper_arm_gyro_z")
    # band names are matched whole: wrist_only takes no upper-arm channel
    assert not any(c.startswith("upper_arm") for c in FEATURE_SETS["wrist_only"])


@pytest.mark.parametrize("name", sorted(FEATURE_SETS))
def test_select_channels_picks_the_named_columns(name: str) -> None:
    rng = np.random.default_rng(0)
    imu = rng.normal(size=(3, 5, 18)).astype(np.float32)
    selected = select_channels(imu, name)
    index = [IMU_CHANNELS.index(c) for c in FEATURE_SETS[name]]
    assert selected.shape == (3, 5, len(index))
    np.testing.assert_array_equal(selected, imu[..., index])
    # and on a single sample, with values that name their column
    columns = np.arange(18, dtype=np.float32)
    np.testing.assert_array_equal(select_channels(columns, name), index)


def test_accel_mag_columns() -> None:
    assert list(select_channels(np.arange(18), "accel_mag")) == [3, 4, 5, 6, 7, 8, 12, 13, 14, 15, 16, 17]
    assert list(select_channels(np.arange(18), "upper_arm_only")) == list(range(9, 18))


def test_unknown_feature_set_names_the_choices() -> None:
    expected = f"unknown feature set 'elbow'; choose from {sorted(FEATURE_SETS)}"
    with pytest.raises(ValueError) as error:
        feature_channels("elbow")
    assert str(error.value) == expected
    with pytest.raises(ValueError) as error:
        select_channels(np.zeros((2, 18)), "elbow")
    assert str(error.value) == expected


def test_normalizer_learns_each_feature_mean_and_std() -> None:
    rng = np.random.default_rng(1)
    values = rng.normal([1.0, -20.0, 300.0], [0.5, 3.0, 40.0], size=(2000, 3))
    normalizer = Normalizer().fit(values)
    np.testing.assert_allclose(normalizer.mean_, values.mean(axis=0))
    np.testing.assert_allclose(normalizer.scale_, values.std(axis=0))
    z = (values - normalizer.mean_) / normalizer.scale_  # as the model standardises
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=1e-9)


def test_normalizer_statistics_over_every_axis_but_the_last() -> None:
    rng = np.random.default_rng(2)
    values = rng.normal(size=(4, 30, 5))
    a, b = Normalizer().fit(values), Normalizer().fit(values.reshape(-1, 5))
    np.testing.assert_allclose(a.mean_, b.mean_)
    np.testing.assert_allclose(a.scale_, b.scale_)
    assert a.mean_.shape == a.scale_.shape == (5,)


def test_normalizer_refit_forgets_earlier_data() -> None:
    rng = np.random.default_rng(3)
    train, other = rng.normal(0.0, 1.0, (500, 2)), rng.normal(5.0, 3.0, (500, 2))
    normalizer = Normalizer().fit(other).fit(train)
    np.testing.assert_array_equal(normalizer.mean_, Normalizer().fit(train).mean_)  # no running statistics
    np.testing.assert_array_equal(normalizer.scale_, Normalizer().fit(train).scale_)


def test_normalizer_constant_feature_does_not_divide_by_zero() -> None:
    values = np.c_[np.full(10, 7.0), np.arange(10.0)]
    normalizer = Normalizer(min_scale=1e-3).fit(values)
    assert normalizer.scale_[0] == 1e-3 and normalizer.scale_[1] == pytest.approx(np.arange(10.0).std())
