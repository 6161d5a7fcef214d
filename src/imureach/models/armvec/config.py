"""Configuration of the arm-vector model: the wrist MLP's layers on the arm vector, and a shoulder
head of its own."""

from __future__ import annotations

from dataclasses import dataclass

from imureach.errors import InputError
from imureach.models.armvec.torso import TORSO_WIDTH
from imureach.models.wrist.config import WristModelConfig


@dataclass(frozen=True)
class ArmVecModelConfig(WristModelConfig):
    """An MLP from one IMU sample to the arm vector (wrist - shoulder; the same sizes and bounds as
    the wrist MLP, 3 x 512, ReLU), and a smaller MLP from the same sample to the shoulder's place
    (what the arm's pose tells of the stance: sitting, turned). ``shoulder_hidden_sizes = ()``
    keeps the shoulder at the training split's mean instead, as checkpoints made before the head
    existed do."""

    shoulder_hidden_sizes: tuple[int, ...] = (256, 256)
    shoulder_dropout: float = 0.2  # the stance is told by few cues, and the head overfits sessions without it
    # the participant's height and segment lengths (imureach.models.body) as three more inputs of
    # both networks: for training on many bodies and running on people never seen
    body_inputs: bool = False
    # the torso band's readings and a presence flag (imureach.models.armvec.torso) as inputs of the
    # shoulder head after the body's; ``torso_dropout`` of its training samples are shown without them
    # (flag 0), so that the model keeps a two-band path for a torso that drops out; with mounting
    # augmentation the torso band's vectors turn by N(0, ``torso_mount_deg``) about each of its axes
    # (the sternum strap's donning spread, 3 to 5 deg, docs/simulator.md)
    torso_inputs: bool = False
    torso_dropout: float = 0.2
    torso_mount_deg: float = 4.0
    # with torso inputs: also the trunk's lean since the reach began, from the torso band
    # (imureach.models.armvec.lean), which moves a shoulder given at run time with the trunk
    trunk_lean: bool = False
    # read the bands in the nominal mount's frames: the device's own errors taken out (fitted on the
    # training split, kept in the checkpoint) and each donning session's mount estimated from its
    # poses at rest (imureach.features.mount); needs every channel (the fit reads all three sensors)
    mount_frame: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.shoulder_hidden_sizes:
            self.shoulder_config()  # the same bounds as any wrist MLP's layers
        if not isinstance(self.torso_inputs, bool):
            raise InputError(f"armvec model: torso_inputs must be true or false, got {self.torso_inputs!r}")
        if self.torso_inputs and not self.shoulder_hidden_sizes:
            raise InputError("armvec model: torso inputs are read by the shoulder head; give it layers "
                             "(shoulder_hidden_sizes) or drop torso_inputs")
        if not isinstance(self.trunk_lean, bool):
            raise InputError(f"armvec model: trunk_lean must be true or false, got {self.trunk_lean!r}")
        if self.trunk_lean and not self.torso_inputs:
            raise InputError("armvec model: the trunk's lean is estimated from the torso band; set torso_inputs "
                             "or drop trunk_lean")
        if not isinstance(self.mount_frame, bool):
            raise InputError(f"armvec model: mount_frame must be true or false, got {self.mount_frame!r}")
        if self.mount_frame and self.feature_set != "all":
            raise InputError(f"armvec model: the mount frame is fitted from all three sensors of both bands; use "
                             f"feature_set 'all' (got {self.feature_set!r}) or drop mount_frame")
        if not (isinstance(self.torso_dropout, (int, float)) and 0.0 <= self.torso_dropout < 1.0):
            raise InputError(f"armvec model: torso_dropout must be in [0, 1), got {self.torso_dropout!r}")
        if not (isinstance(self.torso_mount_deg, (int, float)) and 0.0 <= self.torso_mount_deg <= 30.0):
            raise InputError(f"armvec model: torso_mount_deg must be 0 to 30 deg, got {self.torso_mount_deg!r}")

    @property
    def torso_width(self) -> int:
        """Inputs the torso adds after the channels and the body: its features and the flag (0 without)."""
        return TORSO_WIDTH if self.torso_inputs else 0

    def shoulder_config(self) -> WristModelConfig:
        """The shoulder head's layers, as a wrist MLP's config (an MLP of one sample to a place)."""
        return WristModelConfig(self.feature_set, self.shoulder_hidden_sizes, self.shoulder_dropout)
