"""to_dict / from_dict of the typed configs: lossless round trip and precise errors."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

from imureach.config import ConfigError, from_dict, to_dict
from imureach.data.board import Board
from imureach.data.meta import Participant
from imureach.sim.config import (
    PAPER_PARTICIPANTS,
    FieldConfig,
    ImuConfig,
    ProtocolConfig,
    SimulatorConfig,
    StanceConfig,
)

SIMULATOR_KEYS = sorted(f.name for f in dataclasses.fields(SimulatorConfig))
PROTOCOL_KEYS = sorted(f.name for f in dataclasses.fields(ProtocolConfig))


def custom_config() -> SimulatorConfig:
    """Every nesting level changed from its default."""
    return SimulatorConfig(
        seed=123,
        participants=(PAPER_PARTICIPANTS["p1"], Participant("ana", 0.31, 0.27, height_m=1.66, arm="right")),
        heldout_participants=(PAPER_PARTICIPANTS["p3"],),
        board=Board(columns=5, rows=4, cell_size_m=0.08),
        protocol=ProtocolConfig(train_per_cell=3, test_per_cell=1, train_sessions=2, sample_rate_hz=100.0),
        stance=StanceConfig(p_facing=0.6, p_turned=0.2, p_sitting=0.2, shoulder_distance_m=(0.2, 0.4)),
        imu=ImuConfig(enabled=False, adc_bits=14),
        magnetic_field=FieldConfig(intensity_uT=50.0),
        mocap_noise_m=0.001,
    )


@pytest.mark.parametrize("config", [SimulatorConfig(), custom_config()], ids=["default", "custom"])
def test_round_trip_through_json(config: SimulatorConfig) -> None:
    data = to_dict(config)
    restored = from_dict(SimulatorConfig, json.loads(json.dumps(data)))
    assert restored == config
    assert to_dict(restored) == data


def test_to_dict_is_plain_json() -> None:
    data = to_dict(custom_config())
    # Tuples become lists, dataclasses become dicts: nothing json would change.
    assert json.loads(json.dumps(data)) == data
    assert data["participants"][1] == {
        "name": "ana", "upper_arm_m": 0.31, "forearm_m": 0.27, "height_m": 1.66, "arm": "right"
    }
    assert data["stance"]["shoulder_distance_m"] == [0.2, 0.4]
    assert data["board"] == {"columns": 5, "rows": 4, "cell_size_m": 0.08, "centre_height_m": 1.2}
    assert data["protocol"]["sample_rate_hz"] == 100.0
    assert sorted(data) == SIMULATOR_KEYS


def test_from_dict_rebuilds_nested_types() -> None:
    restored = from_dict(SimulatorConfig, json.loads(json.dumps(to_dict(custom_config()))))
    assert isinstance(restored.participants, tuple)
    assert all(isinstance(p, Participant) for p in restored.participants + restored.heldout_participants)
    assert restored.participants[1].arm == "right"
    assert isinstance(restored.board, Board) and restored.board.columns == 5
    assert isinstance(restored.stance.shoulder_distance_m, tuple)
    assert isinstance(restored.protocol, ProtocolConfig)


def test_missing_keys_take_defaults() -> None:
    config = from_dict(SimulatorConfig, {"seed": 5, "protocol": {"train_per_cell": 4}})
    assert config == dataclasses.replace(
        SimulatorConfig(seed=5), protocol=ProtocolConfig(train_per_cell=4)
    )


def test_integer_accepted_for_float() -> None:
    config = from_dict(SimulatorConfig, {"mocap_noise_m": 0, "protocol": {"sample_rate_hz": 60}})
    assert type(config.mocap_noise_m) is float and config.mocap_noise_m == 0.0
    assert type(config.protocol.sample_rate_hz) is float


def _error(data, where: str = "") -> str:
    with pytest.raises(ConfigError) as info:
        from_dict(SimulatorConfig, data, where)
    return str(info.value)


def test_unknown_top_level_key() -> None:
    message = f"SimulatorConfig: unknown key(s) ['sede']; known keys are {SIMULATOR_KEYS}"
    assert _error({"sede": 3}) == message


def test_unknown_keys_are_sorted_and_located() -> None:
    message = f"run.json: unknown key(s) ['a', 'zz']; known keys are {SIMULATOR_KEYS}"
    assert _error({"zz": 1, "a": 2, "seed": 1}, "run.json") == message


def test_unknown_nested_key() -> None:
    message = f"protocol: unknown key(s) ['train_per_cel']; known keys are {PROTOCOL_KEYS}"
    assert _error({"protocol": {"train_per_cel": 3}}) == message
    located = f"cfg.json.protocol: unknown key(s) ['train_per_cel']; known keys are {PROTOCOL_KEYS}"
    assert _error({"protocol": {"train_per_cel": 3}}, "cfg.json") == located


def test_unknown_key_inside_tuple_of_participants() -> None:
    people = [{"name": "p1", "upper_arm_m": 0.29, "forearm_m": 0.285, "lenght": 1}]
    message = (
        "participants[0]: unknown key(s) ['lenght']; known keys are "
        "['arm', 'forearm_m', 'height_m', 'name', 'upper_arm_m']"
    )
    assert _error({"participants": people}) == message


@pytest.mark.parametrize(
    "data, message",
    [
        ({"seed": "7"}, "seed: expected an integer, got '7'"),
        ({"seed": 7.0}, "seed: expected an integer, got 7.0"),
        ({"seed": True}, "seed: expected an integer, got True"),
        ({"mocap_noise_m": "0.3 mm"}, "mocap_noise_m: expected a number, got '0.3 mm'"),
        ({"gravity_m_s2": False}, "gravity_m_s2: expected a number, got False"),
        ({"imu": {"enabled": 1}}, "imu.enabled: expected true or false, got 1"),
        ({"imu": {"adc_bits": 16.5}}, "imu.adc_bits: expected an integer, got 16.5"),
        ({"protocol": 5}, "protocol: expected an object, got int"),
        ({"participants": "p1"}, "participants: expected a list, got 'p1'"),
        (
            {"participants": [{"name": 1, "upper_arm_m": 0.29, "forearm_m": 0.285}]},
            "participants[0].name: expected a string, got 1",
        ),
        (
            {"heldout_participants": [{"name": "p2", "upper_arm_m": "long", "forearm_m": 0.3}]},
            "heldout_participants[0].upper_arm_m: expected a number, got 'long'",
        ),
        ({"stance": {"shoulder_distance_m": [0.2, 0.3, 0.4]}}, "stance.shoulder_distance_m: expected 2 values, got 3"),
        ({"stance": {"shoulder_distance_m": [0.2, "far"]}},
         "stance.shoulder_distance_m[1]: expected a number, got 'far'"),
        ({"board": {"columns": "7"}}, "board.columns: expected an integer, got '7'"),
    ],
)
def test_wrong_type(data: dict, message: str) -> None:
    assert _error(data) == message


def test_wrong_type_located_in_file() -> None:
    with pytest.raises(ConfigError,
                       match=re.escape("sim.json.protocol.episode_length: expected an integer, got '120'")):
        from_dict(SimulatorConfig, {"protocol": {"episode_length": "120"}}, "sim.json")


def test_top_level_not_an_object() -> None:
    assert _error([1, 2]) == "SimulatorConfig: expected an object, got list"
    assert _error([1, 2], "x.json") == "x.json: expected an object, got list"
