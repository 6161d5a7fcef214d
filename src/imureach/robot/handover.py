"""Calibration and self-calibration in the rendezvous study.

Before a participant's session, ``touches`` of their reaches go to calibration: each is a touch of
its prompted cell, labelled by the cell (not by motion capture), and the profile is fitted from
them (imureach.calibration). During the session, with self-calibration, every trial where the
robot came within ``contact_mm`` of the hand ends in a hand-over: the person closes the last gap,
and at that moment the robot's hand, less the hand-over offset, is where the wrist is. The study's
person does not move to the robot (the simulated reach is already made), so the contact's label
is the simulated wrist when the robot was closest, plus the grasp's scatter ``grasp_noise_mm``,
with the IMU sample of that moment: what the lab's kinematics label would give.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.calibration.apply import fit_profile
from imureach.calibration.profile import Profile
from imureach.sim.reaches import Reaches
from imureach.stream.predictor import StreamingPredictor


@dataclass(frozen=True)
class Contact:
    reach: int
    sample: int  # the episode's sample at the hand-over
    label_m: np.ndarray  # (3,) m, board frame: where the wrist was, as the robot's hand tells it


def calibrate(predictor: StreamingPredictor, checkpoint, reaches: Reaches, touches: int, space: str | None = None,
              body_m=None, fit_body: bool = False) -> Profile:
    """The participant's profile from their first ``touches`` reaches, labelled by their cells;
    ``body_m``: their measures, for the arm scale; ``fit_body``: without measures, the body the
    touches measure (imureach.calibration.apply.fit_profile)."""
    torso = [None] * touches if reaches.torso is None else list(reaches.torso[:touches])
    return fit_profile(predictor, checkpoint, reaches.participant,
                       [(str(reaches.cells[e]), reaches.imu[e], torso[e]) for e in range(touches)],
                       reaches.sample_rate_hz, predictor.board, body_m=body_m, space=space, fit_body=fit_body)


def contact_of(reaches: Reaches, e: int, tcp_m: np.ndarray, contact_mm: float, grasp_noise_mm: float,
               rng: np.random.Generator) -> Contact | None:
    """The hand-over of a trial ((K, 3) m robot hand per control cycle), or None if the robot never
    came within ``contact_mm`` of the hand in the window after the motion ended."""
    rate = reaches.sample_rate_hz
    cycles = len(tcp_m)
    samples = np.minimum(np.arange(cycles) + 1, reaches.wrist.shape[1] - 1)  # the state after cycle k
    distance = 1000 * np.linalg.norm(tcp_m - reaches.wrist[e][samples], axis=1)
    window = (np.arange(cycles) + 1) / rate >= reaches.motion_end_s[e]
    if not window.any() or distance[window].min() > contact_mm:
        return None
    closest = int(np.flatnonzero(window)[np.argmin(distance[window])])
    sample = int(samples[closest])
    label = reaches.wrist[e][sample] + rng.normal(0.0, grasp_noise_mm / 1000, 3)
    return Contact(e, sample, label)
