"""``simulate_dataset``: the whole simulated recording campaign, vectorised over episodes."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

import imureach
from imureach.config import to_dict
from imureach.data.dataset import Dataset
from imureach.data.meta import DatasetMeta, Participant
from imureach.data.schema import AXES, TORSO_BAND
from imureach.sim.body import Bodies, sample_bodies, sample_rest, stance_blocks, step_back_from_board
from imureach.sim.config import SimulatorConfig
from imureach.sim.imu import (
    BAND_NAMES,
    DeviceErrors,
    Mounts,
    earth_field_uT,
    ideal_signals,
    measure,
    sample_device,
    sample_mounts,
)
from imureach.sim.protocol import EpisodeTable, plan_protocol
from imureach.sim.reach import ArmState, ReachPlan, arm_state, sample_plan
from imureach.sim.rotations import to_quat_wxyz
from imureach.sim.torso import TORSO_STREAMS, TorsoPlan, sample_sternum_mounts, sample_torso, sternum_poses

DIFFERENCE_STEP_S = 1e-3  # h of the central differences for angular velocity and acceleration
STREAMS = ("protocol", "targets", "bodies", "rest", "motion", "donning", "device", "noise", "timing", "mocap")


@dataclass(frozen=True)
class Simulation:
    """Everything the simulator drew and computed; the dataset is built from it."""

    config: SimulatorConfig
    episodes: EpisodeTable
    plan: ReachPlan
    timestamps_s: np.ndarray  # (E, K)
    arm: ArmState  # at the timestamps, before motion-capture noise
    sensor_rotation: dict[str, np.ndarray]  # band -> (E, K, 3, 3), sensor to board
    mounts: dict[str, Mounts]
    device: dict[str, DeviceErrors]
    imu: dict[str, np.ndarray]  # "{band}_{sensor}" -> (E, K, 3) measured, sensor frame
    markers: dict[str, np.ndarray]  # "shoulder" | "elbow" | "wrist" -> (E, K, 3) m, with mocap noise
    torso: TorsoPlan | None = None  # the trunk's motion where the torso band is worn


def streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators per concern, so changing one option leaves the other draws alone."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, children)}


def torso_streams(seed: int) -> dict[str, np.random.Generator]:
    """The torso band's own generators: spawned after the arm's, so drawing them changes none of its draws."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS) + len(TORSO_STREAMS))[len(STREAMS):]
    return {name: np.random.default_rng(child) for name, child in zip(TORSO_STREAMS, children)}


def run_simulation(config: SimulatorConfig) -> Simulation:
    rng = streams(config.seed)
    people: list[Participant] = list(config.participants + config.heldout_participants)
    episodes = plan_protocol(config, rng["protocol"])
    upper_arm = np.array([people[i].upper_arm_m for i in episodes.participant])
    forearm = np.array([people[i].forearm_m for i in episodes.participant])
    height = np.array([people[i].height_m for i in episodes.participant])
    side = np.array([1.0 if people[i].arm == "right" else -1.0 for i in episodes.participant])
    protocol = config.protocol

    target = sample_targets(episodes.cell, config, rng["targets"])
    # a stance per reach (the default) draws exactly as before stance blocks existed
    block = None if config.stance.per_reach else stance_blocks(episodes.session, config.stance.block_reaches,
                                                               rng["bodies"])
    bodies = sample_bodies(height, side, config.board, config.stance, rng["bodies"], upper_arm + forearm, block)
    rest = sample_rest(bodies, upper_arm + forearm, rng["rest"])
    bodies, rest = step_back_from_board(bodies, rest)
    plan = sample_plan(bodies, rest, target, upper_arm, forearm, side, protocol.duration_s, config.motion,
                       rng["motion"])

    timestamps = sample_times(len(episodes), protocol.episode_length, protocol.sample_rate_hz,
                              protocol.timing_jitter_s, rng["timing"])
    h = DIFFERENCE_STEP_S
    states = [arm_state(plan, timestamps + offset) for offset in (-h, 0.0, h)]
    mounts = {
        "wrist": sample_mounts(episodes.session, forearm, "wrist", config.donning, rng["donning"]),
        "upper_arm": sample_mounts(episodes.session, upper_arm, "upper_arm", config.donning, rng["donning"]),
    }
    gravity = np.array([0.0, 0.0, -config.gravity_m_s2])
    field = earth_field_uT(config.magnetic_field)
    device_rng = rng["device"] if config.device_seed is None else streams(config.device_seed)["device"]
    device = {band: sample_device(config.imu, device_rng) for band in BAND_NAMES}
    imu: dict[str, np.ndarray] = {}
    sensor_rotation: dict[str, np.ndarray] = {}
    for band in BAND_NAMES:
        rotation, position = _sensor_poses(states, mounts[band], band)
        ideal = ideal_signals(rotation, position, h, gravity, field)
        measured = measure(ideal, device[band], episodes.session, config.imu, protocol.sample_rate_hz, rng["noise"])
        sensor_rotation[band] = rotation[1]
        imu.update({f"{band}_gyro": measured.gyro, f"{band}_accel": measured.accel, f"{band}_mag": measured.mag})
    now = states[1]
    markers = {
        name: getattr(now, name) + rng["mocap"].normal(0.0, config.mocap_noise_m, getattr(now, name).shape)
        for name in ("shoulder", "elbow", "wrist")
    }
    sim = Simulation(config, episodes, plan, timestamps, now, sensor_rotation, mounts, device, imu, markers)
    if not config.torso.enabled:
        return sim
    return with_torso_band(sim, bodies, height, [timestamps + offset for offset in (-h, 0.0, h)])


def with_torso_band(sim: Simulation, bodies: Bodies, height_m: np.ndarray, times: list[np.ndarray]) -> Simulation:
    """``sim`` with the sternum band's readings added, drawn from the torso's own streams."""
    config, episodes = sim.config, sim.episodes
    rng = torso_streams(config.seed)
    # the same physical band for every campaign recorded with it, as for the arm's two
    device_rng = torso_streams(config.seed if config.device_seed is None else config.device_seed)["torso_device"]
    torso = sample_torso(bodies, sim.plan, height_m, config.board, config.stance, config.torso, rng["torso_posture"])
    mount = sample_sternum_mounts(episodes.session, height_m, config.torso, rng["torso_donning"])
    device = sample_device(config.imu, device_rng)
    rotation, position = sternum_poses(torso, sim.plan, mount, times)
    ideal = ideal_signals(rotation, position, DIFFERENCE_STEP_S, np.array([0.0, 0.0, -config.gravity_m_s2]),
                          earth_field_uT(config.magnetic_field))
    measured = measure(ideal, device, episodes.session, config.imu, config.protocol.sample_rate_hz, rng["torso_noise"])
    readings = {"gyro": measured.gyro, "accel": measured.accel, "mag": measured.mag}
    return replace(
        sim, torso=torso, sensor_rotation={**sim.sensor_rotation, TORSO_BAND: rotation[1]},
        mounts={**sim.mounts, TORSO_BAND: mount}, device={**sim.device, TORSO_BAND: device},
        imu={**sim.imu, **{f"{TORSO_BAND}_{sensor}": values for sensor, values in readings.items()}},
    )


def _sensor_poses(states: list[ArmState], mount: Mounts, band: str) -> tuple[np.ndarray, np.ndarray]:
    """Sensor orientation (3, E, K, 3, 3) and position (3, E, K, 3) at t - h, t, t + h."""
    rotations, positions = [], []
    for state in states:
        segment, origin = (state.fore, state.elbow) if band == "wrist" else (state.upper, state.shoulder)
        rotations.append(segment @ mount.rotation[:, None])
        positions.append(origin + np.einsum("ekij,ej->eki", segment, mount.offset_m))
    return np.stack(rotations), np.stack(positions)


def sample_targets(cells: np.ndarray, config: SimulatorConfig, rng: np.random.Generator) -> np.ndarray:
    """(E, 3) m: a uniform point inside each episode's cell, the wrist held in front of the board."""
    board, margin = config.board, config.motion.cell_margin_m
    centres = np.array([board.cell_centre(cell) for cell in cells])
    half = board.cell_size_m / 2 - margin
    n = len(cells)
    offset_x, offset_z = rng.uniform(-half, half, (2, n))
    depth = rng.uniform(*config.motion.hand_offset_m, n)
    return centres + np.stack([offset_x, -depth, offset_z], axis=1)


def sample_times(n: int, length: int, rate_hz: float, jitter_s: float, rng: np.random.Generator) -> np.ndarray:
    """(E, K) sampling times, s: nominal slots plus bounded clock jitter, always increasing."""
    period = 1.0 / rate_hz
    jitter = np.clip(rng.normal(0.0, jitter_s, (n, length)), -0.25 * period, 0.25 * period)
    return np.arange(length) * period + 0.25 * period + jitter


def simulate_dataset(config: SimulatorConfig) -> Dataset:
    """Simulate the configured recording campaign as a Dataset (not yet written)."""
    return to_dataset(run_simulation(config))


def to_dataset(sim: Simulation) -> Dataset:
    config, episodes = sim.config, sim.episodes
    people = config.participants + config.heldout_participants
    per_frame: dict[str, np.ndarray] = {
        "frame_index": np.broadcast_to(np.arange(config.protocol.episode_length), sim.timestamps_s.shape),
        "timestamp": sim.timestamps_s,
    }
    for key, values in sim.imu.items():
        per_frame.update({f"{key}_{axis}": values[..., i] for i, axis in enumerate(AXES)})
    for name, values in sim.markers.items():
        per_frame.update({f"{name}_{axis}": values[..., i] for i, axis in enumerate(AXES)})
    for band, rotation in sim.sensor_rotation.items():
        quat = to_quat_wxyz(rotation)
        per_frame.update({f"{band}_quat_{c}": quat[..., i] for i, c in enumerate("wxyz")})
    per_episode: dict[str, np.ndarray] = {
        "episode_index": np.arange(len(episodes)),
        "split": episodes.split,
        "participant": np.array([people[i].name for i in episodes.participant], dtype=object),
        "session": episodes.session,
        "target_cell": episodes.cell,
        "onset_s": sim.plan.onset_s,
        "motion_end_s": sim.plan.motion_end_s,
    }
    per_episode.update({f"target_{axis}": sim.plan.target[:, i] for i, axis in enumerate(AXES)})
    meta = DatasetMeta(
        sample_rate_hz=config.protocol.sample_rate_hz,
        episode_length=config.protocol.episode_length,
        participants=tuple(people),
        board=config.board,
        gravity_m_s2=(0.0, 0.0, -config.gravity_m_s2),
        magnetic_field_uT=tuple(float(v) for v in earth_field_uT(config.magnetic_field)),
        splits={split: int((episodes.split == split).sum())
                for split in ("train", "test") if (episodes.split == split).any()},
        source={
            "kind": "simulator",
            "imureach_version": imureach.__version__,
            "seed": config.seed,
            "config": _settings(config),
            "device": {band: errors.to_dict() for band, errors in sim.device.items()},
        },
    )
    return Dataset.from_arrays(meta, per_frame, per_episode)


def _settings(config: SimulatorConfig) -> dict:
    """The config as dataset.json records it: without the torso band's section where it was not worn,
    so a two-band campaign's dataset.json reads as it did before the band existed."""
    settings = to_dict(config)
    if not config.torso.enabled:
        del settings["torso"]
    return settings
