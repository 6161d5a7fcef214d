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

A take whose file gives its start time is searched near it: a short session's reaches look alike,
so a take of another session can correlate well at some lag, but not where its start time says.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError
from imureach.stream.onset import WRIST_GYRO

MAX_RATE_RAD_S = 17.5  # an MPU-9250 at +/-1000 deg/s
RECHECK_S = 0.5  # the second coarse pass (with the forearm axis) stays this close to the first, s


@dataclass(frozen=True)
class AlignConfig:
    grid_hz: float = 240.0  # both envelopes are compared on a grid this fine
    # where the file gives the take's start time (Motive's Capture Start Time), the coarse search
    # stays within this of it: the mocap computer's wall clock may be off by this much, s
    max_offset_s: float = 5.0
    # a take lines up farther than max_offset_s from its start time only with a correlation this
    # high (a mocap computer's clock far off); a take of another session can reach 0.97 on a
    # short session, so below this it is refused
    overwhelming_correlation: float = 0.98
    refine_range_s: float = 0.08  # the fine search per episode, about the coarse offset
    refine_margin_s: float = 1.0  # the fine search looks this far beyond each episode
    max_marker_gap_s: float = 0.25  # shorter occlusions are bridged
    min_correlation: float = 0.5
    min_drift_span_s: float = 60.0  # a drift is fitted only from episodes spread over this long
    forearm_axis: bool = True  # fit the forearm's axis and compare |w x u|; False: |w| alone (coarser)

    def __post_init__(self) -> None:
        if self.grid_hz <= 0 or self.refine_range_s <= 0 or self.refine_margin_s < 0 or not self.max_offset_s > 0:
            raise InputError("align: grid_hz, refine_range_s and max_offset_s must be positive, refine_margin_s "
                             "not negative")


@dataclass(frozen=True)
class ClockFit:
    """unix = unix_at_ref_s + rate * (mocap - ref_mocap_s): the mocap clock on the Unix clock."""

    unix_at_ref_s: float
    ref_mocap_s: float
    rate: float  # 1 + drift
    correlation: float  # of the two envelopes at the coarse offset
    residual_s: float  # rms of the per-episode offsets about the line
    episodes_used: int  # episodes whose own offset was measured and kept in the line
    episodes_checked: int = 0  # episodes the take covers, each checked for its own offset
    episodes_measured: int = 0  # of those, the ones that lined up on their own (some may be outliers)
    start_error_s: float | None = None  # how far the take's written start time was off, s (None: not given)

    @property
    def offset_s(self) -> float:
        """Unix minus mocap time at the mocap clock's zero, s (what ``--clock-offset`` gives)."""
        return float(self.to_unix(0.0))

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
                "episodes_used": self.episodes_used, "episodes_checked": self.episodes_checked,
                "episodes_measured": self.episodes_measured,
                "offset_s": self.offset_s, "start_error_s": self.start_error_s}


class StartTimeMismatch(InputError):
    """The take's motion does not line up near where its written start time puts it: most likely
    a take of another session. ``build`` names the times; here they are offsets (Unix - mocap, s)."""

    def __init__(self, nominal_s: float, best_s: float, best_correlation: float, near_correlation: float,
                 config: "AlignConfig") -> None:
        self.nominal_s, self.best_s = nominal_s, best_s
        self.best_correlation, self.near_correlation = best_correlation, near_correlation
        near = (f"at most {near_correlation:.2f}, needs {config.min_correlation}" if near_correlation > -np.inf
                else "no overlap with the recording")
        shift = best_s - nominal_s
        super().__init__(
            f"the take's motion lines up best {abs(shift):.1f} s {'later' if shift > 0 else 'earlier'} than its start "
            f"time says, with a correlation of only {max(best_correlation, 0.0):.2f} (that far off it needs "
            f"{config.overwhelming_correlation}; within {config.max_offset_s:g} s of its start time: {near})")


def _signal():
    """scipy.signal, imported on first use: it takes over half a second, and `imureach calibrate`
    loads this module (through imureach.record.build) without aligning any clock."""
    from scipy import signal

    return signal


def wrist_gyro(values: np.ndarray) -> np.ndarray:
    """(N, 3) rad/s, sensor frame: the wrist gyroscope about its resting offset (the median: the
    arm rests most of a session), of (N, 18) samples."""
    gyro = values[:, WRIST_GYRO].astype(np.float64)
    return np.nan_to_num(gyro - np.nanmedian(gyro, axis=0))


def gyro_activity(gyro: np.ndarray, forearm_axis: np.ndarray | None = None) -> np.ndarray:
    """(N,) rad/s: |w|, or |w x u| (the rate the forearm's direction turns) given its axis u."""
    if forearm_axis is not None:
        gyro = np.cross(gyro, forearm_axis)
    return np.minimum(_signal().medfilt(np.linalg.norm(gyro, axis=1), 5), MAX_RATE_RAD_S)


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
    """(N, C) positions (or any readings) with gaps, rows with a NaN, up to ``max_gap_s`` filled
    linearly; longer ones stay NaN."""
    seen = ~np.isnan(positions).any(axis=1)
    if seen.all() or not seen.any():
        return positions
    filled = np.stack([np.interp(time_s, time_s[seen], positions[seen, i]) for i in range(positions.shape[1])], axis=1)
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
    return np.minimum(_signal().medfilt(np.nan_to_num(rate), kernel), MAX_RATE_RAD_S)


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
                  config: AlignConfig, around_s: float | None = None, within_s: float | None = None
                  ) -> tuple[float, float]:
    """(unix - mocap offset in s, correlation) from the whole session's envelopes: the lag with the
    highest Pearson correlation over the two signals' overlap (at least half the shorter one), so
    a take that covers only part of the session lines up with that part, not the busiest one.
    With ``around_s`` and ``within_s`` only offsets that close to ``around_s`` are searched."""
    offsets, correlation = coarse_scores(imu_unix_s, imu_act, mocap_s, mocap_act, config)
    if around_s is not None and within_s is not None:
        correlation = np.where(np.abs(offsets - around_s) <= within_s, correlation, -np.inf)
    best = int(np.argmax(correlation))
    return float(offsets[best]), float(max(correlation[best], 0.0))


def coarse_scores(imu_unix_s: np.ndarray, imu_act: np.ndarray, mocap_s: np.ndarray, mocap_act: np.ndarray,
                  config: AlignConfig) -> tuple[np.ndarray, np.ndarray]:
    """Every offset the coarse search tries (unix - mocap, s) and the envelopes' correlation at it
    (-inf where they overlap too little)."""
    f = config.grid_hz
    a, seen_a = _on_grid(imu_unix_s, imu_act, imu_unix_s[0], int((imu_unix_s[-1] - imu_unix_s[0]) * f) + 1, f)
    b, seen_b = _on_grid(mocap_s, mocap_act, mocap_s[0], int((mocap_s[-1] - mocap_s[0]) * f) + 1, f)
    correlation = _lagged_pearson(a, seen_a, b, seen_b)
    lags = _signal().correlation_lags(len(a), len(b), mode="full")
    return imu_unix_s[0] - mocap_s[0] + lags / f, correlation  # a[n] ~ b[n - lag]


def offset_near_start(imu_unix_s: np.ndarray, imu_act: np.ndarray, mocap_s: np.ndarray, mocap_act: np.ndarray,
                      config: AlignConfig, nominal_s: float | None) -> tuple[float, float, float | None]:
    """The coarse offset and its correlation, with the take's start time as a prior: ``nominal_s``
    is the offset its start time gives (None: the file gives none). The best offset within
    ``max_offset_s`` of it, when one there correlates at least ``min_correlation``; else the best
    anywhere, with (third) the best correlation near the start time, -inf where the take placed
    there does not overlap the recording (None: the offset returned is near the start time)."""
    offsets, correlation = coarse_scores(imu_unix_s, imu_act, mocap_s, mocap_act, config)
    best = int(np.argmax(correlation))
    if nominal_s is None:
        return float(offsets[best]), float(max(correlation[best], 0.0)), None
    near = np.where(np.abs(offsets - nominal_s) <= config.max_offset_s, correlation, -np.inf)
    closest = int(np.argmax(near))
    if near[closest] >= config.min_correlation:
        return float(offsets[closest]), float(near[closest]), None
    return float(offsets[best]), float(max(correlation[best], 0.0)), float(near[closest])


def _lagged_pearson(a: np.ndarray, seen_a: np.ndarray, b: np.ndarray, seen_b: np.ndarray) -> np.ndarray:
    """Pearson correlation of a[n] with b[n - lag] over the samples both have (``seen_*``), for
    every lag of ``signal.correlation_lags``; -inf where they share under half the shorter one's
    samples. Every sum is a cross-correlation of masked signals (masked normalised cross-correlation)."""
    ma, mb = seen_a.astype(np.float64), seen_b.astype(np.float64)
    a, b = a * ma, b * mb

    correlate = _signal().correlate

    def xcorr(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return correlate(x, y, mode="full", method="fft")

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
    # the margin stops at the recording's ends: the last episode may end with the recording
    start = max(window[0] - config.refine_margin_s, float(imu_unix_s[0]))
    stop = min(window[1] + config.refine_margin_s, float(imu_unix_s[-1]))
    grid = start + np.arange(int((stop - start) * f)) / f
    a = np.interp(grid, imu_unix_s, imu_act, left=np.nan, right=np.nan)
    if len(a) < 2 or np.isnan(a).any() or a.std() < 1e-6:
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
    Unix windows; ``nominal_offset_s`` is the offset (s) the take's written start time gives, if any.
    Refuses a take that does not line up with the recording, near its start time or at all, and
    one that covers episodes of which none lines up on its own."""
    mocap_act = mocap_activity(mocap_s, elbow_m, wrist_m, config.max_marker_gap_s)
    swing = swing_rate(mocap_s, elbow_m, wrist_m, config.max_marker_gap_s)
    coarse_act = np.where(np.isnan(swing), np.nan, mocap_act)  # lost markers are missing, not still
    imu_act = gyro_activity(gyro)
    offset, correlation, near_start = offset_near_start(imu_unix_s, imu_act, mocap_s, coarse_act, config,
                                                        nominal_offset_s)
    if correlation < config.min_correlation:
        raise InputError(f"cannot line up the motion capture with the IMU: the forearm's motion correlates only "
                         f"{correlation:.2f} at best (needs {config.min_correlation}); check that the take covers "
                         "this recording and that --markers names the elbow and wrist markers")
    axis = None
    if config.forearm_axis:
        axis = forearm_axis(gyro, np.interp(imu_unix_s - offset, mocap_s, swing, left=np.nan, right=np.nan))
    if axis is not None:  # the sharper envelope refines the offset, near where |w| put it
        imu_act = gyro_activity(gyro, axis)
        offset, correlation = coarse_offset(imu_unix_s, imu_act, mocap_s, coarse_act, config, offset, RECHECK_S)
    if near_start is not None and correlation < config.overwhelming_correlation:  # far from its start time
        raise StartTimeMismatch(nominal_offset_s, offset, correlation, near_start, config)
    covered = [w for w in episodes if mocap_s[0] <= w[0] - offset and w[1] - offset <= mocap_s[-1]]
    unix, mocap = [], []
    for window in covered:
        measured = local_offset(imu_unix_s, imu_act, mocap_s, mocap_act, window, offset, config)
        if measured is not None:
            middle = 0.5 * (window[0] + window[1])
            unix.append(middle)
            mocap.append(middle - measured)
    if covered and not unix:
        raise InputError(
            f"none of the {len(covered)} episodes the take covers lines up on its own, although the whole take "
            f"correlates {correlation:.2f} at {offset:.3f} s (each episode needs a clear peak of at least "
            f"{config.min_correlation} within {config.refine_range_s * 1000:.0f} ms of that): most likely a take of "
            "another session or a wrong marker; check the take and --markers, or give the offset with "
            "--clock-offset SECONDS")
    clock = _line(np.array(unix), np.array(mocap), offset, correlation, config.min_drift_span_s)
    start_error = None if nominal_offset_s is None else float(offset - nominal_offset_s)
    return dataclasses.replace(clock, episodes_checked=len(covered), episodes_measured=len(unix),
                               start_error_s=start_error)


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
