"""The armvec wrist model beside the paper's MLP: its Table 1 row, its arm-vector and shoulder
errors, and the finding computed from those numbers.

The armvec model is trained with the profile's wrist curriculum and the epoch of lowest held-out
error (imureach.train.default_models.best_wrist_training), reading the bands in the mount's frames
on all channels and with mounting augmentation on a subset (imureach.study.jobs), so it is compared
with the paper's MLP under the same every-epoch selection: the difference is the model and its
inputs, not the selection rule. Differences are paired by seed, and a run is
counted as Table 1 counts the MLP's (imureach.study.wrist_table).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from imureach.study.wrist_table import (
    SeedErrors,
    difference_cell,
    errors_cell,
    paired_differences,
    seed_errors,
    t_interval,
)

SELECTION = "every_epoch"  # the armvec model's rule, and the MLP's it is compared with
LABEL = ("{} (arm vector + shoulder head, in the mount's frames on all channels, mounting augmentation on a subset, "
         "every-epoch selection{})")
TORSO_NOTE = ", the sternum band read by the shoulder head"
# the wrist with the true shoulder given errs exactly as the arm vector does, so it is not shown twice
MEASURES = {"mean_mm": "wrist (its own shoulder)", "arm_vector_mm": "arm vector", "shoulder_mm": "shoulder"}


def seed_values(runs: list[dict[str, Any]], measure: str) -> SeedErrors:
    """One measure (mm) of each counted armvec run by seed (its evaluation's ``measure``), and the
    runs left out by status."""
    values = SeedErrors()
    for run in runs:
        if run["status"] != "complete":
            values.left_out[run["status"]] += 1
        elif measure in run["evaluations"][0]:
            values.by_seed[run["job"]["seed"]] = run["evaluations"][0][measure]
    return values


def armvec_variants(results, profile) -> list[tuple[str, bool]]:
    """(feature set, reads the torso) of each armvec row: all sensors (always: a failed run shows as
    failed; with the sternum band beside it, ``profile.torso``), then every other feature set with runs."""
    variants = [("all", False)] + ([("all", True)] if profile.torso else [])
    return variants + [(fs, torso) for torso in (False, True) for fs in profile.feature_sets
                       if fs != "all" and results.runs(kind="armvec", feature_set=fs, torso=torso)]


def variant_name(feature_set: str, torso: bool) -> str:
    return f"armvec[{feature_set}{'+torso' if torso else ''}]"


def _armvec(results, feature_set: str, measure: str = "mean_mm", torso: bool = False) -> SeedErrors:
    return seed_values(results.runs(kind="armvec", feature_set=feature_set, torso=torso), measure)


def _mlp(results, feature_set: str) -> SeedErrors:
    return seed_errors(results.runs(kind="wrist", feature_set=feature_set, curriculum=True), SELECTION)


def armvec_rows(results, profile, header: list[str]) -> list[list[str]]:
    """Table 1's armvec rows: the error under the every-epoch curriculum column, the rest blank."""
    column = header.index("ours, curriculum (every-epoch selection)")
    rows = []
    for fs, torso in armvec_variants(results, profile):
        row = [LABEL.format(variant_name(fs, torso), TORSO_NOTE if torso else "")] + [""] * (len(header) - 1)
        row[column] = errors_cell(_armvec(results, fs, torso=torso))
        rows.append(row)
    return rows


def armvec_table(results, profile) -> list[list[str]]:
    """Each armvec run's wrist, arm-vector and shoulder errors, and its difference from the paper's MLP."""
    rows = [["Model", *MEASURES.values(), "paper's MLP, curriculum (every-epoch selection)",
             "armvec minus the MLP, paired by seed"]]
    for fs, torso in armvec_variants(results, profile):
        differences = paired_differences(_armvec(results, fs, torso=torso), _mlp(results, fs))
        rows.append([variant_name(fs, torso), *(errors_cell(_armvec(results, fs, m, torso)) for m in MEASURES),
                     errors_cell(_mlp(results, fs)), difference_cell(differences)])
    return rows


def verdict(differences: list[float]) -> str:
    """"better" or "worse" where the 95 % interval of armvec minus the MLP excludes zero, else
    "not distinguishable" (also for one seed: no interval)."""
    interval = t_interval(differences)
    if interval is None or interval[0] <= 0 <= interval[1]:
        return "not distinguishable"
    return "better" if interval[1] < 0 else "worse"


def armvec_finding(results) -> str:
    """One sentence: armvec on all sensors minus the paper's MLP, paired by seed, and the verdict."""
    armvec, mlp = _armvec(results, "all"), _mlp(results, "all")
    differences = paired_differences(armvec, mlp)
    compared = ("The armvec wrist model (all sensors) minus the paper's MLP (all sensors, curriculum), both "
                "selected over every epoch")
    if not differences:
        return f"{compared}: no seed with both runs counted, so no comparison."
    interval = t_interval(differences)
    shown = (f" [95 % interval {interval[0]:+.1f} to {interval[1]:+.1f} mm]" if interval
             else " (one seed, so no interval)")
    return (f"{compared}: {np.mean(differences):+.1f} mm{shown} over {len(differences)} seed(s) "
            f"({errors_cell(armvec)} against {errors_cell(mlp)} mm): armvec is {verdict(differences)}"
            + (" than the paper's MLP." if verdict(differences) != "not distinguishable" else
               " from the paper's MLP here."))


def torso_finding(results) -> str:
    """One sentence: the armvec model (all sensors) with the sternum band minus without, paired by seed."""
    torso, two_band = _armvec(results, "all", torso=True), _armvec(results, "all")
    differences = paired_differences(torso, two_band)
    compared = "The armvec wrist model (all sensors) reading the sternum band minus the same model without it"
    if not differences:
        return f"{compared}: no seed with both runs counted, so no comparison."
    interval = t_interval(differences)
    shown = (f" [95 % interval {interval[0]:+.1f} to {interval[1]:+.1f} mm]" if interval
             else " (one seed, so no interval)")
    shoulder = paired_differences(_armvec(results, "all", "shoulder_mm", True), _armvec(results, "all", "shoulder_mm"))
    shoulder_text = f"; the shoulder's error {np.mean(shoulder):+.1f} mm" if shoulder else ""
    verdict_text = {"better": "lowers the error", "worse": "raises the error",
                    "not distinguishable": "changes the error by no more than the seeds' spread"}[verdict(differences)]
    return (f"{compared}: {np.mean(differences):+.1f} mm{shown} over {len(differences)} seed(s) "
            f"({errors_cell(torso)} against {errors_cell(two_band)} mm{shoulder_text}): the torso band "
            f"{verdict_text}.")
