"""Putting the motion capture on the IMU's clock: cross-correlation of how fast the forearm turns.

Both systems see the forearm rotate: the wrist band's gyroscope measures its angular velocity w,
and the elbow and wrist markers give the rate at which the forearm's direction u turns,
|du/dt| = |w x u|: the same rotation without its part about the forearm itself. A coarse search
over the whole session lines up |w| with |du/dt| (they rise and fall together in every reach, if
not in exactly the same shape, as the forearm also pronates). Lined up that roughly, the forearm's
axis in the sensor's frame follows by least squares from |w|^2 - |du/dt|^2 = (w . u)^2; with it the
gyroscope gives |w x u| itself, which matches the markers' rate sample by sample. A fine search of
that identity around each episode measures the offset there, and a straight line through those
(offset and drift, for clocks that run at slightly different rates) maps mocap times to Unix times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from imureach.errors import InputError
from imureach.stream.onset import WRIST_GYRO

MAX_RATE_RAD_S = 17.5  # an MPU-9250 at +/-1000 deg/s


@dataclass(frozen=True)
class AlignConfig:
    grid_hz: float = 240.0  # both envelopes are compared on a grid this fine
    max_offset_s: float | None = None  # search within this of the take's start time, where the file gives one
    refine_range_s: float = 0.08  # the fine search per episode, about the coarse offset
    refine_margin_s: float = 1.0  # the fine search looks this far beyond each episode
    max_marker_gap_s: float = 0.25  # shorter occlusions are bridged
    min_correlation: float = 0.5
    min_drift_span_s: float = 60.0  # a drift is fitted only from episodes spread over this long
    forearm_axis: bool = True  # fit the forearm's axis and compare |w x u|; False: |w| alone (coarser)

    def __post_init__(self) -> None:
        if self.grid_hz <= 0 or self.refine_range_s <= 0 or self.refine_margin_s < 0:
            raise InputError("align: grid_hz and refine_range_s must be positive, refine_margin_s not negative")


@dataclass(frozen=True)
class ClockFit:
    """unix = unix_at_ref_s + rate * (mocap - ref_mocap_s): the mocap clock on the Unix clock."""

    unix_at_ref_s: float
    ref_mocap_s: float
    rate: float  # 1 + drift
    correlation: float  # of the two envelopes at the coarse offset
    residual_s: float  # rms of the per-episode offsets about the line
    episodes_used: int

    @property
    def drift_ppm(self) -> float:
        """How much faster the mocap clock runs than the Unix clock, parts per million."""
        return (1.0 / self.rate - 1.0) * 1e6

    def to_unix(self, mocap_s: np.ndarray) -> np.ndarray:
        return self.unix_at_ref_s + self.rate * (np.asarray(mocap_s) - self.ref_mocap_s)

    def to_mocap(self, unix_s: np.ndarray) -> np.ndarray:
        return self.ref_mocap_s + (np.asarray(unix_s) - self.unix_at_ref_s) / self.rate

    def to_dict(self) -> dict:
        return {"unix_at_ref_s": self.unix_at_ref_s, "ref_mocap_s": self.ref_mocap_s, "drift_ppm": self.drift_ppm,
                "correlation": self.correlation, "residual_ms": self.residual_s * 1000.0,
                "episodes_used": self.episodes_used}


def wrist_gyro(values: np.ndarray) -> np.ndarray:
    """(N, 3) rad/s, sensor frame: the wrist gyroscope about its resting offset (the median: the
    arm rests most of a session), of (N, 18) samples."""
    gyro = values[:, WRIST_GYRO].astype(np.float64)
    return np.nan_to_num(gyro - np.nanmedian(gyro, axis=0))


def gyro_activity(gyro: np.ndarray, forearm_axis: np.ndarray | None = None) -> np.ndarray:
    """(N,) rad/s: |w|, or |w x u| (the rate the forearm's direction turns) given its axis u."""
    if forearm_axis is not None:
        gyro = np.cross(gyro, forearm_axis)
    return np.minimum(signal.medfilt(np.linalg.norm(gyro, axis=1), 5), MAX_RATE_RAD_S)


def forearm_axis(gyro: np.ndarray, swing_rad_s: np.ndarray) -> np.ndarray | None:
    """(3,) unit forearm axis in the sensor frame, from (N, 3) gyro rates and the markers' (N,)
    swing rates at the same times: least squares of w^T (u u^T) w = |w|^2 - swing^2 over the
    moving samples, u the principal axis of the fitted matrix. None with too little motion."""
    moving = (np.linalg.norm(gyro, axis=1) > 0.5) & np.isfinite(swing_rad_s)  # NaN: the markers were not seen
    if moving.sum() < 30:
        return None
    w = gyro[moving]
    products = np.stack([w[:, 0] ** 2, w[:, 1] ** 2, w[:, 2] ** 2, 2 * w[:, 0] * w[:, 1], 2 * w[:, 0] * w[:, 2],
                         2 * w[:, 1] * w[:, 2]], axis=1)
    target = (w ** 2).sum(axis=1) - swing_rad_s[moving] ** 2
    m = np.linalg.lstsq(products, target, rcond=None)[0]
    matrix = np.array([[m[0], m[3], m[4]], [m[3], m[1], m[5]], [m[4], m[5], m[2]]])
    values, vectors = np.linalg.eigh(matrix)
    return vectors[:, -1]


def bridge_gaps(time_s: np.ndarray, positions: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(N, 3) positions with occlusions up to ``max_gap_s`` filled linearly; longer ones stay NaN."""
    seen = ~np.isnan(positions).any(axis=1)
    if seen.all() or not seen.any():
        return positions
    filled = np.stack([np.interp(time_s, time_s[seen], positions[seen, i]) for i in range(3)], axis=1)
    seen_times = time_s[seen]
    after = np.clip(np.searchsorted(seen_times, time_s), 1, len(seen_times) - 1)
    gap = seen_times[after] - seen_times[after - 1]
    outside = (time_s < seen_times[0]) | (time_s > seen_times[-1])
    filled[(~seen) & ((gap > max_gap_s) | outside)] = np.nan
    return filled


def swing_rate(time_s: np.ndarray, elbow_m: np.ndarray, wrist_m: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(N,) rad/s: how fast the forearm's direction turns; NaN where a marker is lost."""
    forearm = bridge_gaps(time_s, wrist_m, max_gap_s) - bridge_gaps(time_s, elbow_m, max_gap_s)
    direction = forearm / np.linalg.norm(forearm, axis=1, keepdims=True)
    return np.linalg.norm(np.gradient(direction, time_s, axis=0), axis=1)


def mocap_activity(time_s: np.ndarray, elbow_m: np.ndarray, wrist_m: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(N,) rad/s: ``swing_rate`` cleaned for correlation (0 where the markers are lost)."""
    rate = swing_rate(time_s, elbow_m, wrist_m, max_gap_s)
    # a glitching or swapped marker jumps for a frame or two: a median over 60 ms removes it, and
    # no forearm turns faster than the gyroscope's range
    kernel = 2 * max(2, round(0.03 / np.median(np.diff(time_s)))) + 1
    return np.minimum(signal.medfilt(np.nan_to_num(rate), kernel), MAX_RATE_RAD_S)


def _on_grid(time_s: np.ndarray, values: np.ndarray, start_s: float, count: int, grid_hz: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """``values`` resampled on a grid, and where the grid has data: not NaN, and not in a gap
    between samples longer than three sample periods (a lost link, a restarted recording)."""
    grid = start_s + np.arange(count) / grid_hz
    seen = np.isfinite(values)
    if not seen.any():
        return np.zeros(count), np.zeros(count, dtype=bool)
    times = time_s[seen]
    resampled = np.interp(grid, times, values[seen])
    after = np.clip(np.searchsorted(times, grid), 1, len(times) - 1)
    gap = times[after] - times[after - 1]
    period = np.median(np.diff(time_s)) if len(time_s) > 1 else 1.0
    valid = (gap <= 3.0 * period) & (grid >= times[0]) & (grid <= times[-1])
    return np.where(valid, resampled, 0.0), valid


def coarse_offset(imu_unix_s: np.ndarray, imu_act: np.ndarray, mocap_s: np.ndarray, mocap_act: np.ndarray,
                  config: AlignConfig, nominal_offset_s: float | None = None) -> tuple[float, float]:
    """(unix - mocap offset in s, correlation) from the whole session's envelopes: the lag with the
    highest Pearson correlation over the two signals' overlap (at least half the shorter one), so
    a take that covers only part of the session lines up with that part, not the busiest one."""
    f = config.grid_hz
    a, seen_a = _on_grid(imu_unix_s, imu_act, imu_unix_s[0], int((imu_unix_s[-1] - imu_unix_s[0]) * f) + 1, f)
    b, seen_b = _on_grid(mocap_s, mocap_act, mocap_s[0], int((mocap_s[-1] - mocap_s[0]) * f) + 1, f)
    correlation = _lagged_pearson(a, seen_a, b, seen_b)
    lags = signal.correlation_lags(len(a), len(b), mode="full")
    offsets = imu_unix_s[0] - mocap_s[0] + lags / f  # a[n] ~ b[n - lag]
    if nominal_offset_s is not None and config.max_offset_s is not None:
        correlation = np.where(np.abs(offsets - nominal_offset_s) <= config.max_offset_s, correlation, -np.inf)
    best = int(np.argmax(correlation))
    return float(offsets[best]), float(max(correlation[best], 0.0))


def _lagged_pearson(a: np.ndarray, seen_a: np.ndarray, b: np.ndarray, seen_b: np.ndarray) -> np.ndarray:
    """Pearson correlation of a[n] with b[n - lag] over the samples both have (``seen_*``), for
    every lag of ``signal.correlation_lags``; -inf where they share under half the shorter one's
    samples. Every sum is a cross-correlation of masked signals (masked normalised cross-correlation)."""
    ma, mb = seen_a.astype(np.float64), seen_b.astype(np.float64)
    a, b = a * ma, b * mb

    def xcorr(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return signal.correlate(x, y, mode="full", method="fft")

    count = np.round(xcorr(ma, mb))
    sum_a, sum_b = xcorr(a, mb), xcorr(ma, b)
    sum_aa, sum_bb, products = xcorr(a * a, mb), xcorr(ma, b * b), xcorr(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        covariance = products - sum_a * sum_b / count
        spread = np.sqrt(np.maximum(sum_aa - sum_a ** 2 / count, 0.0) * np.maximum(sum_bb - sum_b ** 2 / count, 0.0))
        correlation = covariance / spread
    enough = count >= 0.5 * min(ma.sum(), mb.sum())
    usable = enough & (spread > 1e-6 * max(float(spread[enough].max(initial=0.0)), 1e-12)) & np.isfinite(correlation)
    return np.where(usable, correlation, -np.inf)


def local_offset(imu_unix_s: np.ndarray, imu_act: np.ndarray, mocap_s: np.ndarray, mocap_act: np.ndarray,
                 window: tuple[float, float], around_s: float, config: AlignConfig) -> float | None:
    """The offset (s) that best lines up the envelopes within ``window`` (Unix s), searched within
    ``refine_range_s`` of ``around_s``; None when the window shows no motion to line up."""
    f = config.grid_hz
    start, stop = window[0] - config.refine_margin_s, window[1] + config.refine_margin_s
    grid = start + np.arange(int((stop - start) * f)) / f
    a = np.interp(grid, imu_unix_s, imu_act, left=np.nan, right=np.nan)
    if np.isnan(a).any() or a.std() < 1e-6:
        return None
    shifts = np.arange(-round(config.refine_range_s * f), round(config.refine_range_s * f) + 1) / f
    scores = np.array([_pearson(a, np.interp(grid - around_s - s, mocap_s, mocap_act, left=0.0, right=0.0))
                       for s in shifts])
    if np.isnan(scores).all():
        return None  # the markers were hidden throughout
    best = int(np.nanargmax(scores))
    if best in (0, len(shifts) - 1) or scores[best] < config.min_correlation:
        return None  # the peak is at the search's edge, or weak: no trustworthy measurement here
    left, centre, right = scores[best - 1:best + 2]
    step = 0.5 * (left - right) / (left - 2 * centre + right)  # parabola through the peak
    return around_s + shifts[best] + step / f


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if b.std() < 1e-9:
        return np.nan
    return float(np.corrcoef(a, b)[0, 1])


def fit_clock(imu_unix_s: np.ndarray, gyro: np.ndarray, mocap_s: np.ndarray, elbow_m: np.ndarray,
              wrist_m: np.ndarray, episodes: list[tuple[float, float]], config: AlignConfig,
              nominal_offset_s: float | None = None) -> ClockFit:
    """The mocap clock on the Unix clock, from (N, 3) wrist gyro rates at (N,) Unix times (see
    ``wrist_gyro``), the take's (M,) times and (M, 3) elbow and wrist markers, and the episodes'
    Unix windows."""
    mocap_act = mocap_activity(mocap_s, elbow_m, wrist_m, config.max_marker_gap_s)
    swing = swing_rate(mocap_s, elbow_m, wrist_m, config.max_marker_gap_s)
    coarse_act = np.where(np.isnan(swing), np.nan, mocap_act)  # lost markers are missing, not still
    imu_act = gyro_activity(gyro)
    offset, correlation = coarse_offset(imu_unix_s, imu_act, mocap_s, coarse_act, config, nominal_offset_s)
    if correlation < config.min_correlation:
        raise InputError(f"cannot line up the motion capture with the IMU: the forearm's motion correlates only "
                         f"{correlation:.2f} at best (needs {config.min_correlation}); check that the take covers "
                         "this recording and that --markers names the elbow and wrist markers")
    axis = None
    if config.forearm_axis:
        axis = forearm_axis(gyro, np.interp(imu_unix_s - offset, mocap_s, swing, left=np.nan, right=np.nan))
    if axis is not None:
        imu_act = gyro_activity(gyro, axis)
        offset, correlation = coarse_offset(imu_unix_s, imu_act, mocap_s, coarse_act, config, nominal_offset_s)
    unix, mocap = [], []
    for window in episodes:
        measured = local_offset(imu_unix_s, imu_act, mocap_s, mocap_act, window, offset, config)
        if measured is not None:
            middle = 0.5 * (window[0] + window[1])
            unix.append(middle)
            mocap.append(middle - measured)
    return _line(np.array(unix), np.array(mocap), offset, correlation, config.min_drift_span_s)


def _line(unix: np.ndarray, mocap: np.ndarray, coarse_s: float, correlation: float,
          min_drift_span_s: float) -> ClockFit:
    """Robust straight line unix(mocap); an offset alone when the episodes span too short a time
    for a drift to show above the measurement noise; the coarse offset when none measured."""
    if not len(unix):
        return ClockFit(coarse_s, 0.0, 1.0, correlation, 0.0, 0)
    reference = float(np.mean(mocap))
    fit_drift = len(unix) >= 3 and np.ptp(mocap) >= min_drift_span_s
    keep = np.ones(len(unix), dtype=bool)
    for _ in range(3):  # fit, drop the outliers, fit again
        if fit_drift:
            slope, intercept = np.polyfit(mocap[keep] - reference, unix[keep], 1)
        else:
            slope, intercept = 1.0, float(np.median(unix[keep] - mocap[keep]) + reference)
        residual = unix - (intercept + slope * (mocap - reference))
        spread = 1.4826 * np.median(np.abs(residual[keep] - np.median(residual[keep])))
        inliers = np.abs(residual) <= max(4.0 * spread, 0.002)
        if (inliers == keep).all() or inliers.sum() < min(3, len(unix)):
            break
        keep = inliers
    residual_s = float(np.sqrt(np.mean(residual[keep] ** 2)))
    return ClockFit(float(intercept), reference, float(slope), correlation, residual_s, int(keep.sum()))
