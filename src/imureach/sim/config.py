"""Configuration of the reaching and IMU simulator: one frozen dataclass per component.

Defaults reproduce the paper's protocol (one participant, left arm, 20 training and 8 test reaches
per cell of the 42-cell board, 2 s episodes at 60 Hz) with a consumer 9-axis IMU of the
MPU-9250 class. Angles are in degrees in configs (readable), radians everywhere else.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from imureach.data.board import Board
from imureach.data.meta import Participant, check_sample_rate
from imureach.errors import InputError

# The paper's participants (Table: arm lengths). Participant 1 recorded all training data.
# Heights are not reported; these are typical for the arm lengths.
PAPER_PARTICIPANTS: dict[str, Participant] = {
    "p1": Participant("p1", upper_arm_m=0.29, forearm_m=0.285, height_m=1.75, arm="left"),
    "p2": Participant("p2", upper_arm_m=0.335, forearm_m=0.303, height_m=1.88, arm="left"),
    "p3": Participant("p3", upper_arm_m=0.25, forearm_m=0.247, height_m=1.58, arm="left"),
}


@dataclass(frozen=True)
class ProtocolConfig:
    """How many reaches, in how many donning sessions, per participant."""

    train_per_cell: int = 20
    test_per_cell: int = 8
    train_sessions: int = 6
    test_sessions: int = 3
    sample_rate_hz: float = 60.0
    episode_length: int = 120  # frames: T = 2 s at 60 Hz
    timing_jitter_s: float = 0.0006  # std of each sample's time about its nominal slot

    def __post_init__(self) -> None:
        if self.train_per_cell < 0 or self.test_per_cell < 0 or self.train_per_cell + self.test_per_cell == 0:
            raise InputError("protocol: train_per_cell and test_per_cell must be >= 0 and not both 0")
        if self.train_sessions < 1 or self.test_sessions < 1:
            raise InputError("protocol: train_sessions and test_sessions must be at least 1")
        check_sample_rate(self.sample_rate_hz)
        if self.episode_length < 30:
            raise InputError("protocol: episode_length must be >= 30 frames")

    @property
    def duration_s(self) -> float:
        return self.episode_length / self.sample_rate_hz


@dataclass(frozen=True)
class StanceConfig:
    """Where the person stands and how the torso is turned, drawn per reach."""

    p_facing: float = 0.5
    p_turned: float = 0.3  # turned towards the reaching arm's side, up to turned_max_deg
    p_sitting: float = 0.2
    facing_yaw_std_deg: float = 12.0
    turned_min_deg: float = 30.0
    turned_max_deg: float = 90.0
    # The reaching shoulder's place is not observable from arm-worn IMUs, so its spread sets a
    # floor under every wrist estimate; these ranges put the paper's models near its reported
    # accuracy. Wider ranges make a harder benchmark.
    shoulder_distance_m: tuple[float, float] = (0.30, 0.36)  # reaching shoulder to board plane
    # True: each person stands at a distance that suits their arm, the range scaled by their arm's
    # length (upper arm + forearm) over participant 1's (0.575 m), as the rendezvous study places
    # p2 and p3; the population campaign's bodies stand so. False (default): the range as given
    distance_scales_with_arm: bool = False
    shoulder_lateral_m: tuple[float, float] = (-0.05, 0.05)  # reaching shoulder x
    turned_backoff_m: float = 0.15  # shoulder x moves this far against the torso's forward x
    seat_height_m: float = 0.75  # a lab stool
    shoulder_width_m: float = 0.36
    # reaches per stance, (fewest, most), drawn uniformly per block within a session: (1, 1), a
    # new stance every reach, as the recording protocol asks (the default); a hand-over session
    # keeps one for a block (docs/simulator.md)
    block_reaches: tuple[int, int] = (1, 1)

    def __post_init__(self) -> None:
        total = self.p_facing + self.p_turned + self.p_sitting
        if abs(total - 1.0) > 1e-6:
            raise InputError(f"stance: p_facing + p_turned + p_sitting must be 1, got {total}")
        low, high = self.block_reaches
        if not 1 <= low <= high:
            raise InputError(f"stance: block_reaches must be (fewest, most) with 1 <= fewest <= most, "
                             f"got {self.block_reaches}")

    @property
    def per_reach(self) -> bool:
        return tuple(self.block_reaches) == (1, 1)


@dataclass(frozen=True)
class MotionConfig:
    """The reach: minimum-jerk hand path with curvature, corrections, trunk motion and tremor."""

    duration_s: tuple[float, float] = (0.7, 1.6)
    duration_base_s: float = 0.5
    duration_per_m_s: float = 0.9  # longer reaches take longer (Fitts-like)
    duration_jitter_s: float = 0.15
    onset_s: tuple[float, float] = (0.1, 0.5)
    min_hold_s: float = 0.15  # the hand rests at the target at least this long before T
    bow_fraction: tuple[float, float] = (0.02, 0.10)  # peak path deviation / path length
    p_corrective: float = 0.5
    corrective_error_m: float = 0.02  # std of the primary movement's end-point error
    corrective_duration_s: tuple[float, float] = (0.18, 0.32)
    hand_offset_m: tuple[float, float] = (0.03, 0.06)  # wrist in front of the touched board point
    cell_margin_m: float = 0.01  # targets keep this far from the cell edges
    comfortable_reach: float = 0.92  # of l_u + l_f; beyond it the trunk leans in
    trunk_shift_m: tuple[float, float] = (0.01, 0.04)  # trunk involvement in every reach
    tremor_amplitude_m: tuple[float, float] = (0.000005, 0.00002)  # 8-12 Hz physiological tremor
    sway_amplitude_m: tuple[float, float] = (0.001, 0.003)  # 0.2-0.6 Hz postural sway
    swivel_target_deg: tuple[float, float] = (25.0, 12.0)  # mean, std of the elbow swivel at the target
    pronation_target_deg: tuple[float, float] = (70.0, 15.0)


@dataclass(frozen=True)
class DonningConfig:
    """How each session's re-mounting of the bands differs (per band, per session)."""

    axial_std_deg: float = 12.0  # rotation of the band about the segment
    tilt_std_deg: float = 3.0
    shift_std_m: float = 0.012  # along the segment
    wrist_band_position: float = 0.88  # fraction of the forearm from the elbow
    upper_arm_band_position: float = 0.70  # fraction of the upper arm from the shoulder
    wrist_band_radius_m: float = 0.03
    upper_arm_band_radius_m: float = 0.045


@dataclass(frozen=True)
class ImuConfig:
    """A consumer 9-axis IMU (MPU-9250 class: MPU-6500 gyro/accel + AK8963 magnetometer).

    Noise densities and initial offsets follow the MPU-9250 datasheet's typical values; per-sample
    white-noise std is density * sqrt(sample_rate / 2). Offsets are drawn once per device
    (factory) and once per session (turn-on repeatability); the bias also random-walks in a run.
    """

    adc_bits: int = 16
    gyro_range_dps: float = 1000.0
    gyro_noise_density_dps_rthz: float = 0.01
    gyro_offset_std_dps: float = 1.5
    gyro_turn_on_std_dps: float = 0.2
    gyro_bias_walk_dps_rts: float = 0.01  # rate random walk, deg/s per sqrt(s)
    accel_range_g: float = 8.0
    accel_noise_density_ug_rthz: float = 300.0
    accel_offset_std_mg: float = 20.0
    accel_turn_on_std_mg: float = 2.0
    accel_scale_std: float = 0.01
    mag_range_uT: float = 4912.0
    mag_lsb_uT: float = 0.15
    mag_noise_std_uT: float = 0.6
    hard_iron_std_uT: float = 15.0
    soft_iron_std: float = 0.03
    enabled: bool = True  # False gives ideal, noise-free signals (for tests)


@dataclass(frozen=True)
class FieldConfig:
    """The Earth's magnetic field at the board: a mid-latitude field by default."""

    intensity_uT: float = 45.0
    inclination_deg: float = 45.0  # below the horizon
    north_heading_deg: float = 30.0  # magnetic north, from the board's +y towards +x


@dataclass(frozen=True)
class TorsoConfig:
    """The optional third band, on the sternum, and the trunk's rotation it sees (docs/simulator.md).

    Off by default: a two-band campaign is drawn and written exactly as before the band existed.
    On, it draws from its own random streams, so the arm's bands, markers and targets stay the same
    reaches. Fractions are of body height H (Drillis & Contini, in Winter 2009, Fig. 4.1)."""

    enabled: bool = False
    hip_height: float = 0.530  # the trunk's pivot, the hip joint (greater trochanter), of H
    sternum_height: float = 0.720  # the band, at chest (nipple) height, of H
    ankle_height: float = 0.039  # the pivot of standing sway, of H
    chest_depth_m: float = 0.10  # the band's face in front of the hip joints' frontal plane
    # share of the shoulder's forward shift made by axial rotation of the trunk; the rest is flexion
    axial_share: tuple[float, float] = (0.2, 0.4)
    rest_tilt_std_deg: float = 3.0  # upright posture between reaches, about each horizontal axis
    mount_turn_std_deg: float = 3.0  # donning: the band turned on the chest, about the trunk's axis (x)
    mount_slant_std_deg: float = 5.0  # donning: the strap's slant, about the band's normal (z)
    mount_tilt_std_deg: float = 3.0  # donning: the sternum's inclination under it, about y
    mount_shift_std_m: float = 0.01  # donning: up or down the sternum

    def __post_init__(self) -> None:
        low, high = self.axial_share
        if not 0.0 <= low <= high <= 1.0:
            raise InputError(f"torso: axial_share must be (low, high) with 0 <= low <= high <= 1, "
                             f"got {self.axial_share}")
        if not 0.0 <= self.ankle_height < self.hip_height < self.sternum_height < 0.818:
            raise InputError("torso: heights must rise 0 <= ankle_height < hip_height < sternum_height < 0.818 "
                             f"(fractions of body height; 0.818 is the shoulder), got {self.ankle_height}, "
                             f"{self.hip_height}, {self.sternum_height}")
        stds = (self.rest_tilt_std_deg, self.mount_turn_std_deg, self.mount_slant_std_deg, self.mount_tilt_std_deg,
                self.mount_shift_std_m, self.chest_depth_m)
        if min(stds) < 0.0:
            raise InputError("torso: spreads (std) and chest_depth_m must be >= 0")


@dataclass(frozen=True)
class SimulatorConfig:
    seed: int = 0
    # the physical band's sensor errors are drawn from this seed (None: from ``seed``), so
    # campaigns with other seeds can be recorded with the same band, as a lab would
    device_seed: int | None = None
    participants: tuple[Participant, ...] = (PAPER_PARTICIPANTS["p1"],)
    heldout_participants: tuple[Participant, ...] = ()  # test split only, never in training
    board: Board = field(default_factory=Board)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    stance: StanceConfig = field(default_factory=StanceConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    donning: DonningConfig = field(default_factory=DonningConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    magnetic_field: FieldConfig = field(default_factory=FieldConfig)
    torso: TorsoConfig = field(default_factory=TorsoConfig)  # the optional sternum band (off)
    mocap_noise_m: float = 0.0003  # std per axis of each motion-capture marker
    gravity_m_s2: float = 9.80665

    def __post_init__(self) -> None:
        names = [p.name for p in self.participants + self.heldout_participants]
        if not self.participants and not self.heldout_participants:
            raise InputError("simulator: at least one participant is needed")
        if len(set(names)) != len(names):
            raise InputError(f"simulator: participant names must be unique, got {names}")
