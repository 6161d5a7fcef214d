"""Model kinds by name: the one place where a kind of model plugs in.

A checkpoint's ``kind`` names an entry here, and the checkpoint loader, the ONNX exporter,
evaluation and the streaming predictor take everything that differs between kinds from it: the
config class, how to build the module, how many inputs it reads, how to export it and run it
online, how evaluation gets its batch predictions. A new kind is one :func:`register` call; the
tests (tests/models/test_registry.py) build, save, load, export and stream every registered kind.

Every kind serves one family, the part it plays for everything downstream:

- ``"wrist"``, a wrist-position estimator: one IMU sample of its ``channels`` -> the wrist
  position (m, board frame). Its graph's first output is (B, 3) positions for (B, C) samples
  (outputs after it, such as an arm vector and a shoulder estimate, are free); its batch predict
  gives (E, T, 3). A target checkpoint's ``wrist/`` holds one. A kind that
  keeps the shoulder's place separate (``armvec``, ``takes_shoulder``): its graph's second input
  is the shoulder, (B, 3) m, board frame, the one place where a run time replaces the model's own
  estimate (rows of NaN keep the estimate).
- ``"target"``, a target predictor: the reach's final wrist position from per-step inputs, the
  config's raw channels (``uses_raw``, of ``feature_set``) and then, if ``uses_positions``, the
  wrist estimate (``input`` names the choice, e.g. "raw+positions"); its batch predict gives
  (E, T, 3) with NaN before its first prediction, and its stepper runs it online
  (:mod:`imureach.models.stepper`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
from torch import nn

from imureach.errors import InputError
from imureach.features.sets import feature_channels
from imureach.models.armvec import ArmVecMLP, ArmVecModelConfig, SeparatedGraph
from imureach.models.body import BODY_FIELDS
from imureach.models.inference import predict_targets, predict_wrist, step_inputs
from imureach.models.posterior import CellPosterior, PosteriorModelConfig, PosteriorStep
from imureach.models.recurrent import RecurrentModelConfig, RecurrentTarget, Step, predict_from_start
from imureach.models.stepper import Run, StateStepper, Stepper, WindowStepper
from imureach.models.target import TargetLSTM, TargetModelConfig
from imureach.models.wrist import WristMLP, WristModelConfig

if TYPE_CHECKING:
    from imureach.models.checkpoint import Checkpoint

WRIST, TARGET = "wrist", "target"
FAMILIES = (WRIST, TARGET)
INPUT_NAME, OUTPUT_NAME = "inputs", "outputs"  # the graph's names for a model of one input and one output


class Predict(nn.Module):
    """The graph of a kind with one input and one output: the module's ``predict``."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, inputs):
        return self.model.predict(inputs)


def normal_inputs(shape: Callable[[Any], tuple[int, ...]]) -> Callable[[nn.Module, int, np.random.Generator],
                                                                          dict[str, np.ndarray]]:
    """Example inputs for a one-input graph: (batch, *shape(config), n_in) float32 drawn around the
    module's training inputs (its input_mean and input_scale buffers)."""
    def example(model: nn.Module, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        mean, scale = model.input_mean.numpy(), model.input_scale.numpy()
        values = mean + scale * rng.standard_normal((batch, *shape(model.config)) + mean.shape)
        return {INPUT_NAME: values.astype(np.float32)}
    return example


@dataclass(frozen=True)
class ModelKind:
    """Everything kind-specific about one model kind. ``Any`` is the kind's config (``config_type``)."""

    name: str  # the checkpoint's "kind"
    family: str  # one of FAMILIES
    config_type: type  # a frozen dataclass, every field with a default
    build: Callable[[Any, int], nn.Module]  # (config, input count) -> untrained module (a NormalizedModule)
    channels: Callable[[Any], tuple[str, ...]]  # the raw IMU channels the model reads, IMU_CHANNELS order
    n_inputs: Callable[[Any, Sequence[str]], int]  # from the config and the checkpoint's channels
    # batch: (E, T, 18) IMU, and the body ((E, 3) or (3,) m, or None) -> (E, T, 3) m
    predict: Callable[["Checkpoint", np.ndarray, np.ndarray | None], np.ndarray]
    label: Callable[[Any], str]  # the name evaluation gives the model, e.g. "mlp[all]"
    example_inputs: Callable[[nn.Module, int, np.random.Generator], dict[str, np.ndarray]]  # name -> (B, ...)
    graph: Callable[[nn.Module], nn.Module] = Predict  # exported to ONNX, and what the torch runtime runs
    outputs: tuple[str, ...] = (OUTPUT_NAME,)  # the graph's outputs: the positions first, a state last
    history: Callable[[Any], int] = lambda config: 1  # samples of an episode before the first prediction
    needs_wrist: Callable[[Any], bool] = lambda config: False  # reads a wrist model's estimates
    # a target kind's online form: (run, config, n_inputs, lookback in samples) -> Stepper
    stepper: Callable[[Run, Any, int, int], Stepper] | None = None
    # a stateful kind whose graph's first input is a block of consecutive samples, (B, L, n_in) with
    # L free (the export names that axis too), and whose outputs are those after the block's last
    step_blocks: bool = False
    # a wrist kind whose graph takes the shoulder as its second input, (B, 3) m, board frame: a
    # run time's knowledge of it, or NaN to keep the model's own estimate
    takes_shoulder: bool = False
    # a wrist kind whose inputs end with the participant's body (imureach.models.body), by config
    takes_body: Callable[[Any], bool] = lambda config: False
    # a wrist kind that reads the torso band (after the body; imureach.models.armvec.torso), by config:
    # its batch predict then takes ``torso=``, (E, T, 9) TORSO_CHANNELS order or None (absent)
    takes_torso: Callable[[Any], bool] = lambda config: False
    # a checkpoint's model_config as written by an older version -> as this one reads it (a field
    # added since, with the value that keeps the old model's meaning)
    upgrade_config: Callable[[Any], Any] = lambda data: data

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise InputError(f"model kind {self.name!r}: family must be one of {FAMILIES}, "
                             f"got {self.family!r}")
        if (self.stepper is None) != (self.family == WRIST):
            raise InputError(f"model kind {self.name!r}: a target kind has a stepper, a wrist kind none")
        default = self.config_type()
        if (self.takes_shoulder or self.takes_body(default)) and self.family != WRIST:
            raise InputError(f"model kind {self.name!r}: only a wrist kind takes a shoulder or a body")
        if self.takes_torso(default) and self.family != WRIST:
            raise InputError(f"model kind {self.name!r}: only a wrist kind reads the torso band")
        if self.step_blocks and self.family != TARGET:
            raise InputError(f"model kind {self.name!r}: only a target kind steps blocks of samples")


MODEL_KINDS: dict[str, ModelKind] = {}


def register(kind: ModelKind) -> ModelKind:
    if kind.name in MODEL_KINDS:
        raise InputError(f"model kind {kind.name!r} is registered already")
    MODEL_KINDS[kind.name] = kind
    return kind


def model_kind(name: str) -> ModelKind:
    try:
        return MODEL_KINDS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown model kind {name!r} (expected {kind_names()})") from None


def kind_names() -> str:
    """The registered kinds as text: "'wrist' or 'target'", or "one of 'a', 'b', 'c'"."""
    names = [repr(name) for name in MODEL_KINDS]
    return " or ".join(names) if len(names) <= 2 else "one of " + ", ".join(names)


def predict(checkpoint: "Checkpoint", imu: np.ndarray, body: np.ndarray | None = None,
            torso: np.ndarray | None = None, session: np.ndarray | None = None) -> np.ndarray:
    """(E, T, 3) m batch predictions of any checkpoint for (E, T, 18) IMU values (IMU_CHANNELS order);
    ``body``: (E, 3) or (3,) m (imureach.models.body), for a wrist model that takes it (default its
    reference body), ignored by one that does not; ``torso``: (E, T, 9) the torso band
    (TORSO_CHANNELS order; None or NaN: absent), for a wrist model that reads it and a target model
    whose wrist model does (trained on those estimates), ignored by any other; ``session``: (E,)
    donning-session labels, for a wrist model that reads the bands in the nominal mount's frames (its
    mount is fitted per session; None: the episodes are one session), ignored by any other."""
    kind = model_kind(checkpoint.kind)
    extra = {"session": session} if reads_mount(checkpoint) else {}
    if reads_torso(checkpoint):
        extra["torso"] = torso
    return kind.predict(checkpoint, imu, body, **extra)


def reads_mount(checkpoint: "Checkpoint") -> bool:
    """Whether the checkpoint's wrist model (itself, or a target model's) reads the bands in the
    nominal mount's frames (``ArmVecModelConfig.mount_frame``)."""
    wrist = checkpoint if model_kind(checkpoint.kind).family == WRIST else checkpoint.wrist
    return wrist is not None and bool(getattr(wrist.model.config, "mount_frame", False))


def reads_torso(checkpoint: "Checkpoint") -> bool:
    """Whether the checkpoint reads the torso band: a wrist model with torso inputs, or a target
    model on one."""
    wrist = checkpoint if model_kind(checkpoint.kind).family == WRIST else checkpoint.wrist
    return wrist is not None and model_kind(wrist.kind).takes_torso(wrist.model.config)


# --- the built-in kinds ---------------------------------------------------------------------------


def _wrist_label(config: WristModelConfig) -> str:
    return f"mlp[{config.feature_set}]"


def _target_channels(config: TargetModelConfig) -> tuple[str, ...]:
    return feature_channels(config.feature_set) if config.uses_raw else ()


def _target_inputs(config: TargetModelConfig, channels: Sequence[str]) -> int:
    return (len(channels) if config.uses_raw else 0) + (3 if config.uses_positions else 0)


def _window_targets(checkpoint: "Checkpoint", imu: np.ndarray, body: np.ndarray | None = None,
                    torso: np.ndarray | None = None, session: np.ndarray | None = None) -> np.ndarray:
    config = checkpoint.model.config
    estimates = predict(checkpoint.wrist, imu, body, torso, session) if config.uses_positions else None
    return predict_targets(checkpoint, imu, estimates)


def _target_label(config: TargetModelConfig) -> str:
    return f"{config.name}[{config.input}{'' if config.input == 'positions' else ':' + config.feature_set}]"


register(ModelKind(
    name="wrist", family=WRIST, config_type=WristModelConfig, build=WristMLP,  # the paper's wrist MLP
    channels=lambda config: feature_channels(config.feature_set),
    n_inputs=lambda config, channels: len(channels),
    predict=predict_wrist, label=_wrist_label, example_inputs=normal_inputs(lambda config: ()),
))
register(ModelKind(
    name="target", family=TARGET, config_type=TargetModelConfig, build=TargetLSTM,  # LSTM-Pos, the plain LSTM
    channels=_target_channels, n_inputs=_target_inputs, predict=_window_targets, label=_target_label,
    example_inputs=normal_inputs(lambda config: (config.window,)), history=lambda config: config.window,
    needs_wrist=lambda config: config.uses_positions,
    stepper=lambda run, config, n_inputs, lookback: WindowStepper(run, config.window, n_inputs),
))


def _separated_examples(model: ArmVecMLP, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Samples around the training inputs; shoulders around the training mean (10 cm where it has
    no spread), every other row NaN (the model's own estimate); with torso inputs the torso present
    (flag 1) in every other row from the second, absent (flag 0, features NaN) in the others."""
    mean, std = model.shoulder_mean.numpy(), model.shoulder_std.numpy()
    shoulder = mean + np.where(std > 0, std, 0.1) * rng.standard_normal((batch, 3))
    shoulder[::2] = np.nan
    inputs = normal_inputs(lambda config: ())(model, batch, rng)
    width = model.config.torso_width
    if width:
        samples = inputs[INPUT_NAME]
        samples[:, -1] = np.arange(batch) % 2
        samples[::2, -width:-1] = np.nan
    return {**inputs, "shoulder_m": shoulder.astype(np.float32)}


def _armvec_label(config: ArmVecModelConfig) -> str:
    extras = ("+body" if config.body_inputs else "") + ("+torso" if config.torso_inputs else "")
    return f"armvec[{config.feature_set}{extras}]"


register(ModelKind(
    name="armvec", family=WRIST, config_type=ArmVecModelConfig, build=ArmVecMLP,  # arm vector and shoulder apart
    channels=lambda config: feature_channels(config.feature_set),
    n_inputs=lambda config, channels: (len(channels) + (len(BODY_FIELDS) if config.body_inputs else 0)
                                       + config.torso_width),
    predict=predict_wrist, label=_armvec_label,
    example_inputs=_separated_examples, graph=SeparatedGraph, outputs=("wrist", "arm_vector", "shoulder"),
    takes_shoulder=True, takes_body=lambda config: config.body_inputs, takes_torso=lambda config: config.torso_inputs,
    # written before the shoulder head: the training mean is the shoulder
    upgrade_config=lambda data: {"shoulder_hidden_sizes": [], **data} if isinstance(data, dict) else data,
))


# --- the recurrent target model: one GRU step per sample from the reach's start -------------------


def _recurrent_targets(checkpoint: "Checkpoint", imu: np.ndarray, body: np.ndarray | None = None,
                       torso: np.ndarray | None = None, session: np.ndarray | None = None) -> np.ndarray:
    config = checkpoint.model.config
    estimates = predict(checkpoint.wrist, imu, body, torso, session) if config.uses_positions else None
    return predict_from_start(checkpoint.model, step_inputs(config, imu, estimates))


EXAMPLE_BLOCK = 3  # samples per block in a stateful graph's example inputs (the export's probe)


def _recurrent_examples(model: RecurrentTarget, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Blocks of inputs around the training inputs; states of GRU values in (-1, 1) and any sample count."""
    state = rng.uniform(-1.0, 1.0, (batch, model.config.state_size))
    state[:, -1] = rng.integers(0, model.config.time_horizon + 1, batch)
    return {**normal_inputs(lambda config: (EXAMPLE_BLOCK,))(model, batch, rng), "state": state.astype(np.float32)}


def _stateful_label(name: str) -> Callable[[RecurrentModelConfig], str]:
    """A stateful kind's label, e.g. "recurrent[raw+positions:all]"."""
    return lambda config: f"{name}[{config.input}{'' if config.input == 'positions' else ':' + config.feature_set}]"


def _state_stepper(run: Run, config: RecurrentModelConfig, n_inputs: int, lookback: int) -> StateStepper:
    """A stateful kind online: its state starts at zeros, its graph takes blocks of samples."""
    return StateStepper(run, np.zeros((1, config.state_size), np.float32), n_inputs, lookback, blocks=True)


register(ModelKind(
    name="recurrent", family=TARGET, config_type=RecurrentModelConfig, build=RecurrentTarget,
    channels=_target_channels, n_inputs=_target_inputs, predict=_recurrent_targets,
    label=_stateful_label("recurrent"), example_inputs=_recurrent_examples, graph=Step,
    outputs=(OUTPUT_NAME, "next_state"), needs_wrist=lambda config: config.uses_positions, stepper=_state_stepper,
    step_blocks=True,
))


# --- the cell-posterior target model: the recurrent model's GRU, a distribution over the cells ----

POSTERIOR_OUTPUTS = (OUTPUT_NAME, "cell_probs", "cell_means", "cell_sds", "next_state")

register(ModelKind(
    name="posterior", family=TARGET, config_type=PosteriorModelConfig, build=CellPosterior,
    channels=_target_channels, n_inputs=_target_inputs, predict=_recurrent_targets,
    label=_stateful_label("posterior"), example_inputs=_recurrent_examples, graph=PosteriorStep,
    outputs=POSTERIOR_OUTPUTS, needs_wrist=lambda config: config.uses_positions, stepper=_state_stepper,
    step_blocks=True,
))
