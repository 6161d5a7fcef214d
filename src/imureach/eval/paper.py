"""The paper's reported results (Kahanowich & Sintov), for side-by-side comparison.

All from one participant's real recordings (840 training / 336 test reaches); errors in mm.
"""

from __future__ import annotations

# Table 1: wrist position error, mean +/- std, without and with the reverse curriculum.
WRIST_TABLE: dict[str, dict[str, tuple[float, float]]] = {
    "all": {"direct": (58.24, 4.79), "curriculum": (48.62, 5.07)},
    "accel": {"direct": (99.71, 18.43), "curriculum": (63.78, 14.73)},
    "accel_mag": {"direct": (76.1, 5.63), "curriculum": (58.81, 5.83)},
    "gyro": {"direct": (144.08, 17.24), "curriculum": (124.79, 20.32)},
    "mag": {"direct": (93.79, 11.87), "curriculum": (65.55, 8.43)},
    "wrist_only": {"direct": (64.51, 5.19), "curriculum": (55.76, 5.86)},
    "upper_arm_only": {"direct": (149.1, 14.39), "curriculum": (59.78, 10.8)},
}

# Table 2: target error, mean and std, plain LSTM (raw features) and LSTM-Pos (raw + positions).
TARGET_TABLE: dict[str, dict[str, tuple[float, float] | None]] = {
    "all": {"lstm": (194.63, 73.07), "lstm_pos": (61.46, 11.26)},
    "accel": {"lstm": (195.42, 70.03), "lstm_pos": (66.27, 12.42)},
    "accel_mag": {"lstm": (195.37, 69.96), "lstm_pos": (65.53, 12.56)},
    "gyro": {"lstm": (195.41, 70.02), "lstm_pos": (71.58, 14.04)},
    "mag": {"lstm": (195.43, 69.99), "lstm_pos": (72.71, 19.12)},
    "positions": {"lstm": None, "lstm_pos": (59.99, 12.01)},  # approximated wrist positions only
    "wrist_only": {"lstm": (195.39, 69.99), "lstm_pos": (67.56, 13.9)},
    "upper_arm_only": {"lstm": (195.42, 70.03), "lstm_pos": (69.04, 17.26)},
}

# Fig. 10: LSTM-Pos (all sensors) error at times in the motion, s -> mm.
TARGET_AT_TIMES: dict[str, float] = {"1": 116.98, "1.33": 62.41, "1.65": 46.86, "2": 44.47}

# Table: rendezvous success within 60 mm, 15 reaches each (participant 1 trained the models).
RENDEZVOUS_SUCCESS: dict[str, float] = {"p1": 0.933, "p2": 0.800, "p3": 0.866}

CHOSEN_TARGET_PARAMETERS = 42_291
