"""``imureach stream --learn-from ADDRESS``: the live robot's contacts correct the participant's
profile while the stream runs, and every accepted one is saved at once (atomically), so a crash
loses nothing learnt."""

from __future__ import annotations

from collections import Counter, deque
from pathlib import Path

import numpy as np

from imureach.calibration.apply import OnlineCorrection, with_value
from imureach.calibration.fit import HOLD_S
from imureach.calibration.profile import Profile, write_profile
from imureach.models.checkpoint import Checkpoint
from imureach.stream.contact import contact_wrist
from imureach.stream.predictor import StreamingPredictor
from imureach.stream.wire import CONTACT_TOPIC, decode, subscriber


class ContactLearner:
    def __init__(self, address: str, predictor: StreamingPredictor, checkpoint: Checkpoint, profile: Profile,
                 path: Path) -> None:
        import zmq

        self._zmq = zmq
        self.socket = subscriber(address, (CONTACT_TOPIC,))
        self.predictor = predictor
        self.correction = OnlineCorrection(predictor, checkpoint, profile)
        self.profile, self.path = profile, Path(path)
        # contacts_accepted, contacts_rejected, contacts_malformed; stance_moves (the torso band saw the person move)
        self.counters: Counter[str] = Counter()
        # the newest samples' (values, torso): the hold before a contact, as a touch's is averaged over
        self._hold: deque = deque(maxlen=max(1, round(HOLD_S * predictor.sample_rate_hz)))
        self._newest: np.ndarray | None = None
        self._reach = predictor.reach  # a new reach: the torso band at rest tells whether the person moved

    def poll(self, values: np.ndarray | None) -> None:
        """Take every contact that arrived; ``values``: the newest sample's (18,) IMU values, the
        arm at the hand-over (None before the first sample: contacts wait), called once a sample:
        the hold's last samples are kept for the estimate."""
        if values is None:
            return
        if values is not self._newest:  # a new sample (polling again before the next one keeps the hold)
            self._newest = values
            self._hold.append((np.asarray(values, np.float32), self.predictor.last_torso))
            if self.predictor.reach != self._reach:
                self._reach = self.predictor.reach
                if self.correction.reach_started(self.predictor.rest_torso):
                    self.counters["stance_moves"] += 1
        while True:
            try:
                parts = self.socket.recv_multipart(flags=self._zmq.NOBLOCK)
            except self._zmq.Again:
                return
            decoded = decode(parts, frozenset({"contact"}))
            wrist = None if decoded is None else contact_wrist(decoded[1])
            if wrist is None:
                self.counters["contacts_malformed"] += 1
                continue
            self._learn(wrist)

    def _learn(self, wrist: list[float]) -> None:
        values = np.stack([v for v, _ in self._hold])
        torso = [t for _, t in self._hold]
        sternum = None if all(t is None for t in torso) else np.stack(
            [np.full(9, np.nan, np.float32) if t is None else t for t in torso])  # the torso where the model reads it
        update = self.correction.learn(wrist, values, sternum)
        if not update.accepted:
            self.counters["contacts_rejected"] += 1
            return
        self.counters["contacts_accepted"] += 1
        space = self.correction.space
        scale = self.correction.tracker.scale if space == "shoulder" else None  # the arm vector's, with it
        self.profile = with_value(self.profile, update.value_m, 1, 0, space, scale)
        write_profile(self.profile, self.path)

    def close(self) -> None:
        self.socket.close()
