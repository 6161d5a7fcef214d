"""Evaluate trained models and baselines on a dataset split, all on the same metric."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imureach.data.dataset import Dataset
from imureach.eval.metrics import ErrorSummary, errors_mm, summarize
from imureach.models.baselines import TARGET_BASELINES, FilterForwardKinematics
from imureach.models.checkpoint import Checkpoint, check_compatible
from imureach.models.inference import predict_separated
from imureach.models.registry import TARGET, WRIST, model_kind, predict
from imureach.train.data import EpisodeArrays, episode_arrays


@dataclass
class Evaluation:
    name: str
    kind: str  # the family: "wrist" (an estimator) | "target" (a predictor)
    summary: ErrorSummary
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, **self.info, **self.summary.to_dict()}

    @classmethod
    def from_dict(cls, data: dict) -> "Evaluation":
        summary_keys = set(ErrorSummary.__dataclass_fields__)
        summary = ErrorSummary(**{k: v for k, v in data.items() if k in summary_keys})
        info = {k: v for k, v in data.items() if k not in summary_keys | {"name", "kind"}}
        return cls(data["name"], data["kind"], summary, info)


def _summarize(errors: np.ndarray, arrays: EpisodeArrays, dataset: Dataset, split: str) -> ErrorSummary:
    onset, end = motion_labels(dataset, split)
    return summarize(errors, arrays.target_cell, dataset.meta.board, dataset.meta.sample_rate_hz,
                     onset_s=onset, motion_end_s=end)


def motion_labels(dataset: Dataset, split: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(E,) onset and motion end of each episode (s from its first sample), or None where the
    dataset does not label the motion."""
    if not (dataset.has("onset_s") and dataset.has("motion_end_s")):
        return None, None
    labels = dataset.frames(("onset_s", "motion_end_s"), split)[:, 0].astype(np.float64)
    return labels[:, 0], labels[:, 1]


def evaluate_checkpoint(checkpoint: Checkpoint, dataset: Dataset, split: str = "test",
                        name: str | None = None) -> Evaluation:
    """Any checkpoint, through its kind's batch predictions: a wrist estimator against the wrist at
    every frame, a target predictor against the final wrist position."""
    check_compatible(checkpoint, dataset.meta, where=f"dataset split {split!r}")
    arrays = episode_arrays(dataset, split)
    kind, config = model_kind(checkpoint.kind), checkpoint.model.config
    start = time.perf_counter()
    truth = arrays.wrist if kind.family == WRIST else arrays.final_wrist
    # each episode's body, and its torso band for a wrist model that reads it (None in a two-band dataset)
    errors = errors_mm(predict(checkpoint, arrays.imu, arrays.body_m, arrays.torso, arrays.donnings), truth)
    info = {"parameter_count": checkpoint.parameter_count, "seconds": time.perf_counter() - start,
            "status": checkpoint.metrics.get("status"),
            "window": kind.history(config) if kind.family == TARGET else None}
    if kind.takes_shoulder:
        info.update(shoulder_errors(checkpoint, dataset, split, arrays))
    if checkpoint.kind == "posterior":  # a distribution over the cells: how good it is, beside the point's error
        from imureach.eval.posterior import posterior_scores

        info["posterior"] = posterior_scores(checkpoint, arrays, *motion_labels(dataset, split), dataset.meta.board)
    return Evaluation(name or kind.label(config), kind.family, _summarize(errors, arrays, dataset, split), info)


def shoulder_errors(checkpoint: Checkpoint, dataset: Dataset, split: str, arrays: EpisodeArrays) -> dict:
    """For a model that keeps the shoulder separate: its arm-vector error, its wrist error with the
    true shoulder given (standing in for calibration) and its own shoulder estimate's error, mean
    mm over all frames; the summary's wrist error is the one with the model's own estimate."""
    shoulder = dataset.frames(("shoulder_x", "shoulder_y", "shoulder_z"), split)
    own, arm = predict_separated(checkpoint, arrays.imu, body=arrays.body_m, torso=arrays.torso,
                                 session=arrays.donnings)  # one pass
    return {"arm_vector_mm": float(errors_mm(arm, arrays.wrist - shoulder).mean()),
            "wrist_true_shoulder_mm": float(errors_mm(shoulder + arm, arrays.wrist).mean()),
            "shoulder_mm": float(errors_mm(own - arm, shoulder).mean())}


def evaluate_baselines(dataset: Dataset, wrist: Checkpoint, split: str = "test", window: int = 60,
                       include_filter_fk: bool = True) -> list[Evaluation]:
    """Every target baseline on the wrist model's estimates, and the filter_fk wrist baseline."""
    train, test = episode_arrays(dataset, "train"), episode_arrays(dataset, split)
    train_estimates = predict(wrist, train.imu, train.body_m, session=train.donnings)
    test_estimates = predict(wrist, test.imu, test.body_m, session=test.donnings)
    results = []
    for name, baseline_type in TARGET_BASELINES.items():
        start = time.perf_counter()
        baseline = baseline_type(window=window).fit(train.final_wrist, train_estimates)
        errors = errors_mm(baseline.predict(test_estimates), test.final_wrist)
        results.append(Evaluation(name, "target", _summarize(errors, test, dataset, split),
                                  {"seconds": time.perf_counter() - start, "window": window}))
    if include_filter_fk:
        start = time.perf_counter()
        baseline = FilterForwardKinematics().fit(train.imu, dataset.meta)
        markers = {m: dataset.frames((f"{m}_x", f"{m}_y", f"{m}_z"), split) for m in ("shoulder", "elbow", "wrist")}
        estimates = baseline.predict(test.imu, markers, test.session, test.participant)
        summary = _summarize(errors_mm(estimates, test.wrist), test, dataset, split)
        results.append(Evaluation("filter_fk", "wrist", summary, {"seconds": time.perf_counter() - start}))
    return results


PHASE_COLUMNS_PCT = (25.0, 50.0, 75.0)  # the table's points of the motion
GOOD_COLUMN_MM = "87.5"  # the table's threshold for the earliest good time


def results_table(results: list[Evaluation], times: tuple[str, ...] = ("1", "1.33", "1.65", "2")) -> list[str]:
    """Plain-text table: mean +/- std, for target predictors the error at the paper's times, and for
    every row the mean error at 25, 50 and 75 % of the motion (with, in brackets, the share of
    reaches it is over where not every reach has a prediction yet) and the earliest phase / time
    from onset from which the mean stays below 87.5 mm ("never"; "-" where the dataset labels no
    motion)."""
    width = max([34, *(len(r.name) for r in results)])  # the model's name, as long as the longest
    header = (f"{'model':{width}s} {'kind':6s} {'mean +/- std (mm)':>18s}"
              + "".join(f" {'t=' + t + 's':>8s}" for t in times)
              + "".join(f" {f'p={p:g}%':>9s}" for p in PHASE_COLUMNS_PCT) + f" {'stays<' + GOOD_COLUMN_MM + 'mm':>13s}")
    lines = [header, "-" * len(header)]
    for r in results:
        row = f"{r.name:{width}s} {r.kind:6s} {r.summary.mean_mm:8.1f} +/- {r.summary.std_mm:5.1f}"
        if r.kind == "target":
            row += "".join(f" {r.summary.at_times_mm[t]:8.1f}" for t in times)
        else:
            row += " " * 9 * len(times)
        row += _motion_cells(r.summary)
        if "arm_vector_mm" in r.info:  # the mean is with the model's own shoulder estimate
            row += (f"  arm vector {r.info['arm_vector_mm']:.1f}, shoulder {r.info['shoulder_mm']:.1f}, "
                    f"wrist with the true shoulder {r.info['wrist_true_shoulder_mm']:.1f}")
        lines.append(row)
        if "posterior" in r.info:
            lines.append(" " * 4 + _posterior_cells(r.info["posterior"]))
    return lines


def _posterior_cells(scores: dict) -> str:
    """'cell top-1 / top-3 at 25/50/75 %: 12/30 35/61 52/80 %; 50 % / 90 % regions hold 49 / 88 % of the targets'."""
    regions = scores["regions"]["pooled"]
    text = f"50 % / 90 % regions hold {regions[0]:.0%} / {regions[1]:.0%} of the targets"
    cells = scores.get("cells")
    if cells is None:
        return text
    at = [cells["phase_pct"].index(p) for p in PHASE_COLUMNS_PCT]
    shares = " ".join("-" if cells["top1"][k] is None else f"{cells['top1'][k]:.0%}/{cells['top3'][k]:.0%}"
                      for k in at)
    return f"cell top-1/top-3 at {'/'.join(f'{p:g}' for p in PHASE_COLUMNS_PCT)} %: {shares}; {text}"


def _motion_cells(summary: ErrorSummary) -> str:
    return "".join(f" {_at_phase(summary, p):>9s}" for p in PHASE_COLUMNS_PCT) + f" {_earliest(summary):>13s}"


def _at_phase(summary: ErrorSummary, pct: float) -> str:
    """'104.0'; '394(62%)' where only 62 % of the reaches are predicted by then: a mean over the
    long reaches alone (whose phase comes late) that does not compare with a full one."""
    value = summary.at_phase_mm(pct)
    if value is None:
        return "-"
    covered = summary.by_phase_covered[summary.phase_pct.index(pct)]
    return f"{value:.1f}" if covered == 1.0 else f"{value:.0f}({covered:.0%})"


def _earliest(summary: ErrorSummary) -> str:
    """'45%/0.55s': the first phase and the first time from onset from which the mean stays good."""
    if GOOD_COLUMN_MM not in summary.earliest_phase_pct:
        return "-"
    pct, onset_s = summary.earliest_phase_pct[GOOD_COLUMN_MM], summary.earliest_from_onset_s[GOOD_COLUMN_MM]
    if pct is None and onset_s is None:
        return "never"
    return ("never" if pct is None else f"{pct:g}%") + "/" + ("never" if onset_s is None else f"{onset_s:.2f}s")


def write_results(results: list[Evaluation], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([r.to_dict() for r in results], indent=1) + "\n")
    return path
