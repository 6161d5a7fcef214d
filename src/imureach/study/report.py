"""The reproduction report: tables and figures beside the paper's values, as HTML, Markdown and JSON."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from imureach.data.board import Board
from imureach.eval import paper
from imureach.eval.evaluate import Evaluation
from imureach.features.sets import FEATURE_SET_LABELS
from imureach.study.armvec_table import armvec_finding, armvec_rows, armvec_table, torso_finding
from imureach.study.jobs import Job
from imureach.study.profiles import StudyProfile
from imureach.study.wrist_table import (
    SHORT_LABELS,
    curriculum_finding,
    curriculum_verdict,
    t_interval,
    wrist_rows,
)
from imureach.train.loop import SELECTIONS
from imureach.viz.evaluation import (
    plot_error_over_time,
    plot_error_vs_window,
    plot_heatmaps,
)


def wrist_label(profile: StudyProfile) -> str:
    """The wrist model the target tables stand on, in words."""
    if profile.wrist_kind == "armvec":
        torso = ", reading the sternum band" if profile.torso else ""
        return ("the armvec wrist model (arm vector + shoulder head, in the mount's frames, every-epoch selection"
                f"{torso})")
    return f"the paper's wrist MLP (curriculum-trained, {SHORT_LABELS[profile.training.wrist.selection]})"


def _signature(job: dict[str, Any]) -> tuple:
    return tuple(sorted((k, v) for k, v in job.items() if k != "seed"))


class Results:
    """Study results indexed by job (all seeds together); target and baselines jobs are looked up
    on the wrist model ``wrist_kind`` (an armvec one reading the sternum band where ``torso``)
    unless a query names one."""

    def __init__(self, results: list[dict[str, Any]], wrist_kind: str = "wrist", torso: bool = False) -> None:
        self.all = results
        self.wrist_kind = wrist_kind
        self.torso = torso and wrist_kind == "armvec"
        self.by_job: dict[tuple, list[dict[str, Any]]] = {}
        for result in results:
            self.by_job.setdefault(_signature(Job(**result["job"]).record()), []).append(result)

    def runs(self, **job: Any) -> list[dict[str, Any]]:
        """The job's runs that did not fail, one per seed."""
        return [r for r in self.by_job.get(self._key(job), []) if r["status"] != "failed"]

    def _key(self, job: dict[str, Any]) -> tuple:
        query = Job(**{"seed": 0, **job})
        if query.stands_on_a_wrist and "wrist" not in job:
            query = Job(**{**query.__dict__, "wrist": self.wrist_kind, "torso": self.torso})
        return _signature(query.record())

    def evaluations(self, **job: Any) -> list[Evaluation]:
        """One Evaluation per seed for the job (first evaluation of each run), [] if failed or absent."""
        return [Evaluation.from_dict(r["evaluations"][0]) for r in self.runs(**job)]

    def baselines(self) -> dict[str, list[Evaluation]]:
        out: dict[str, list[Evaluation]] = {}
        for runs in (v for k, v in self.by_job.items()
                     if dict(k)["kind"] == "baselines" and dict(k).get("wrist", "wrist") == self.wrist_kind
                     and dict(k).get("torso", False) == self.torso):
            for run in runs:
                if run["status"] == "failed":
                    continue
                for e in run["evaluations"]:
                    out.setdefault(e["name"], []).append(Evaluation.from_dict(e))
        return out

    @property
    def failures(self) -> list[dict[str, Any]]:
        return [r for r in self.all if r["status"] == "failed"]


def _cell(evaluations: list[Evaluation]) -> str:
    """Mean ± within-run std over the counted runs; disqualified runs are counted beside, never averaged."""
    counted = [e for e in evaluations if e.info.get("status") != "disqualified"]
    disqualified = len(evaluations) - len(counted)
    if not counted:
        return f"none counted ({disqualified} disqualified)" if disqualified else "failed"
    means = [e.summary.mean_mm for e in counted]
    text = f"{np.mean(means):.1f} ± {np.mean([e.summary.std_mm for e in counted]):.1f}"
    text += f" (seeds: ±{np.std(means):.1f})" if len(means) > 1 else ""
    marks = [f"{disqualified} disqualified"] if disqualified else []
    marks += sorted({e.info.get("status") for e in counted} - {None, "complete"})
    return text + (f" ({', '.join(marks)})" if marks else "")


def _paper(value: tuple[float, float] | None) -> str:
    return "-" if value is None else f"{value[0]:.2f} ± {value[1]:.2f}"


def wrist_table(results: Results, profile: StudyProfile) -> list[list[str]]:
    """Table 1 over the profile's seeds (imureach.study.wrist_table), with filter_fk as a reference row."""
    rows = wrist_rows(results, profile)
    reference = _cell(results.baselines().get("filter_fk", []))
    return rows + armvec_rows(results, profile, rows[0]) + [
        ["filter_fk (AHRS + eq. 1-3), reference", reference, *[""] * (len(rows[0]) - 2)]]


def target_table(results: Results, profile: StudyProfile) -> list[list[str]]:
    rows = [["Features", "ours, LSTM", "ours, LSTM-Pos", "paper, LSTM", "paper, LSTM-Pos"]]
    for fs in profile.feature_sets:
        rows.append([FEATURE_SET_LABELS[fs],
                     _cell(results.evaluations(kind="target", feature_set=fs, input="raw", window=profile.window)),
                     _cell(results.evaluations(kind="target", feature_set=fs, input="raw+positions",
                                               window=profile.window)),
                     _paper(paper.TARGET_TABLE[fs]["lstm"]), _paper(paper.TARGET_TABLE[fs]["lstm_pos"])])
    rows.append(["Approx. wrist position only", "-", _cell(results.evaluations(kind="target", window=profile.window)),
                 "-", _paper(paper.TARGET_TABLE["positions"]["lstm_pos"])])
    for name, evaluations in results.baselines().items():
        if evaluations[0].kind == "target":
            rows.append([f"{name} (baseline)", "", _cell(evaluations), "-", "-"])
    return rows


def time_table(results: Results, profile: StudyProfile) -> list[list[str]]:
    rows = [["Model", *(f"t = {t} s" for t in paper.TARGET_AT_TIMES)]]
    models = {
        "LSTM-Pos, positions only": results.evaluations(kind="target", window=profile.window),
        "LSTM-Pos, all sensors + positions": results.evaluations(kind="target", input="raw+positions",
                                                                 window=profile.window),
        "LSTM, all sensors": results.evaluations(kind="target", input="raw", window=profile.window),
        **{f"{k} (baseline)": v for k, v in results.baselines().items() if v[0].kind == "target"},
    }
    for name, evaluations in models.items():
        rows.append([name, *(f"{np.mean([e.summary.at_times_mm[t] for e in evaluations]):.1f}" if evaluations
                             else "failed" for t in paper.TARGET_AT_TIMES)])
    rows.append(["paper, LSTM-Pos (all sensors)", *(f"{v:.2f}" for v in paper.TARGET_AT_TIMES.values())])
    return rows


def window_table(results: Results, profile: StudyProfile) -> list[list[str]]:
    rows = [["H (samples)", "first prediction at (s)", "LSTM-Pos, positions only"]]
    for window in sorted(set(profile.windows) | {profile.window}):
        rows.append([str(window), f"{window / profile.simulator.protocol.sample_rate_hz:.2f}",
                     _cell(results.evaluations(kind="target", window=window))])
    return rows


def make_figures(results: Results, profile: StudyProfile, board: Board, folder: Path) -> dict[str, Path]:
    rate = profile.simulator.protocol.sample_rate_hz
    figures: dict[str, Path] = {}
    over_time = [e[0] for e in (results.evaluations(kind="target", window=profile.window),
                                results.evaluations(kind="target", input="raw+positions", window=profile.window),
                                results.evaluations(kind="target", input="raw", window=profile.window)) if e]
    over_time += [v[0] for v in results.baselines().values() if v[0].kind == "target"]
    if over_time:
        path = folder / "fig8_error_over_time.png"
        figures["Fig. 8: target error over time"] = plot_error_over_time(over_time, rate, path)
    by_window = [e[0] for w in sorted(set(profile.windows) | {profile.window})
                 if (e := results.evaluations(kind="target", window=w))]
    if len(by_window) > 1:
        path = folder / "fig7_error_vs_window.png"
        figures["Fig. 7: target error against window length"] = plot_error_vs_window(by_window, path)
    pos_all = results.evaluations(kind="target", input="raw+positions", window=profile.window)
    if pos_all:
        path = folder / "fig10_heatmaps_lstm_pos.png"
        figures["Fig. 10: LSTM-Pos (all sensors) error over the board"] = plot_heatmaps(pos_all[0], board, path)
    lstm = results.evaluations(kind="target", input="raw", window=profile.window)
    if lstm:
        path = folder / "fig9_heatmaps_lstm.png"
        figures["Fig. 9: plain LSTM error over the board"] = plot_heatmaps(lstm[0], board, path)
    return figures


def findings(results: Results, profile: StudyProfile) -> list[str]:
    """Short statements computed from the numbers: what agrees with the paper and what does not."""
    verdicts = {rule: curriculum_verdict(results, profile, rule) for rule in SELECTIONS}
    lines = [curriculum_finding(verdicts[rule], rule) for rule in SELECTIONS]
    lines.append(armvec_finding(results))
    if profile.torso:
        lines.append(torso_finding(results))
    lines += _collapse_finding(results, profile)
    early = _positions_early(results, profile)
    falls = _error_falls(results, profile)
    if early is not None:
        lines.append(early[1])
    helps = verdicts[SELECTIONS[0]].helps
    trends = [f"the curriculum lowered the error in {'most' if helps else 'at most half of the'} feature sets "
              "(paper's selection)"]
    if early is not None:
        trends.append(f"positions {'helped' if early[0] else 'did not help'} early in the motion")
    if falls is not None:
        trends.append(f"the target error {'fell' if falls else 'did not fall'} as the reach proceeded")
    lines.append(
        "These numbers come from simulated reaches, not the paper's recordings: the simulator's stance spread, "
        "donning variation and sensor errors set how hard the problem is, and its stance spread was chosen so that "
        "the wrist MLP lands near the paper's accuracy. Trends, not millimetres, are the meaningful comparison "
        f"(the paper: the curriculum helps, positions help early, the error falls); here {', '.join(trends)}."
    )
    return lines


def _collapse_finding(results: Results, profile: StudyProfile) -> list[str]:
    pos = results.evaluations(kind="target", window=profile.window)
    lstm = results.evaluations(kind="target", input="raw", window=profile.window)
    mean_target = results.baselines().get("mean_target", [])
    if not (pos and lstm and mean_target):
        return []
    ratio = np.mean([e.summary.mean_mm for e in lstm]) / np.mean([e.summary.mean_mm for e in mean_target])
    return [
        f"LSTM-Pos on positions only: {_cell(pos)} mm (paper 59.99 ± 12.01). The plain LSTM reaches "
        f"{_cell(lstm)} mm, {ratio:.0%} of always predicting the mean target: it "
        + ("collapses to the board's centre, as in the paper." if ratio > 0.9 else
           "does not collapse to the board's centre here (the paper's did, at ~195 mm); with per-channel "
           "standardisation and the reverse curriculum it learns the task from raw signals.")
    ]


def _at_time(evaluations: list[Evaluation], time: str) -> dict[int, float]:
    """Error (mm) at ``time`` s into the motion, by seed, over the runs that are not disqualified."""
    return {e.info["seed"]: e.summary.at_times_mm[time] for e in evaluations
            if e.info.get("status") != "disqualified" and e.summary.at_times_mm.get(time) is not None}


def _positions_early(results: Results, profile: StudyProfile) -> tuple[bool, str] | None:
    """Whether LSTM-Pos (all sensors + positions) errs less than the plain LSTM at the earliest time."""
    first = next(iter(paper.TARGET_AT_TIMES))
    pos = _at_time(_with_seeds(results, kind="target", input="raw+positions", window=profile.window), first)
    lstm = _at_time(_with_seeds(results, kind="target", input="raw", window=profile.window), first)
    differences = [pos[s] - lstm[s] for s in sorted(pos) if s in lstm]
    if not differences:
        return None
    interval = t_interval(differences)
    unclear = interval is not None and interval[0] <= 0 <= interval[1]  # seeds disagree on the sign
    helps = bool(np.mean(differences) < 0) and not unclear
    shown = f" (95 % interval {interval[0]:+.1f} to {interval[1]:+.1f} mm)" if interval else ""
    verdict = ("help early in the motion, as in the paper." if helps else
               "are not distinguishably better early in the motion here (the interval includes zero)." if unclear
               else "do not help early in the motion here.")
    text = (f"At t = {first} s, LSTM-Pos (all sensors + positions) minus the plain LSTM: "
            f"{np.mean(differences):+.1f} mm{shown} over {len(differences)} seed(s): positions " + verdict)
    return helps, text


def _error_falls(results: Results, profile: StudyProfile) -> bool | None:
    """Whether LSTM-Pos (positions only) errs less at the last of the paper's times than at the first."""
    times = list(paper.TARGET_AT_TIMES)
    evaluations = _with_seeds(results, kind="target", window=profile.window)
    first, last = _at_time(evaluations, times[0]), _at_time(evaluations, times[-1])
    seeds = [s for s in first if s in last]
    return bool(np.mean([last[s] for s in seeds]) < np.mean([first[s] for s in seeds])) if seeds else None


def _with_seeds(results: Results, **job: Any) -> list[Evaluation]:
    """The job's evaluations, each with its run's seed in ``info``."""
    return [Evaluation(e.name, e.kind, e.summary, {**e.info, "seed": r["job"]["seed"]})
            for r in results.runs(**job) for e in [Evaluation.from_dict(r["evaluations"][0])]]


def write_report(results_list: list[dict[str, Any]], profile: StudyProfile, board: Board, out: Path,
                 command: str, dataset_hash: str, wall_s: float | None = None) -> Path:
    results = Results(results_list, profile.wrist_kind, profile.torso)
    out.mkdir(parents=True, exist_ok=True)
    figures = make_figures(results, profile, board, out / "figures")
    on = "" if profile.wrist_kind == "wrist" else f", on the {profile.wrist_kind} wrist model"
    tables = {
        "Table 1: wrist position error (mm), test split": wrist_table(results, profile),
        "The armvec wrist model beside the paper's MLP (mm), test split": armvec_table(results, profile),
        f"Table 2: target prediction error (mm), over the motion{on}": target_table(results, profile),
        f"Target error at times in the motion (mm), cf. Fig. 10{on}": time_table(results, profile),
        f"Target error against window length H (mm), cf. Fig. 7{on}": window_table(results, profile),
    }
    notes = findings(results, profile)
    seeds = sorted({r["job"]["seed"] for r in results_list})
    header = (f"Profile `{profile.name}`, seeds {seeds}, dataset {dataset_hash[:19]}; command: `{command}`. "
              "Errors: mean over all test frames or windows ± standard deviation across test episodes. Table 1: "
              "the mean over seeds [95 % t-interval across seeds]; a difference is curriculum minus direct, paired "
              "by seed [its interval]; curriculum runs disqualified or incomplete are counted beside the numbers, "
              "never averaged in; disqualified runs elsewhere likewise. The armvec rows: the armvec wrist model "
              "(arm vector + shoulder head) trained with the same curriculum and every-epoch selection, in "
              "the mount's frames on all channels and with mounting augmentation on a subset, compared with the "
              "paper's MLP under that selection. Tables 2-4 (target models and "
              f"baselines) stand on {wrist_label(profile)}; a raw+positions row on that wrist model "
              "for its own feature set.")
    if wall_s is not None:
        header += f" Study wall time {wall_s / 60:.1f} min (runs reused from the cache take none)."
    failures = [f"{r['name']}: {r.get('error')}" for r in results.failures]
    (out / "results.json").write_text(json.dumps({"profile": profile.name, "seeds": seeds, "command": command,
                                                  "wrist_kind": profile.wrist_kind, "torso": profile.torso,
                                                  "dataset": dataset_hash, "wall_s": wall_s, "runs": results_list,
                                                  "tables": tables, "findings": notes, "failures": failures},
                                                 indent=1) + "\n")
    (out / "report.md").write_text(_markdown(header, tables, figures, notes, failures, out))
    (out / "index.html").write_text(_html(header, tables, figures, notes, failures))
    return out / "index.html"


def _markdown(header, tables, figures, notes, failures, out: Path) -> str:
    parts = ["# imureach: reproduction of the paper's study", "", header, ""]
    for title, rows in tables.items():
        parts += [f"## {title}", "", "| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
        parts += ["| " + " | ".join(r) + " |" for r in rows[1:]] + [""]
    for title, path in figures.items():
        parts += [f"## {title}", "", f"![{title}]({path.relative_to(out).as_posix()})", ""]
    parts += ["## What agrees and what does not", "", *(f"- {n}" for n in notes), ""]
    if failures:
        parts += ["## Failed runs", "", *(f"- {f}" for f in failures), ""]
    return "\n".join(parts)


def _html(header, tables, figures, notes, failures) -> str:
    def table(rows):
        head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>imureach reproduction</title><style>",
             "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}"
             "td:first-child,th:first-child{text-align:left}img{max-width:100%}.fail{color:#b00}",
             "</style></head><body><h1>imureach: reproduction of the paper's study</h1>",
             f"<p>{html.escape(header)}</p>"]
    for title, rows in tables.items():
        parts += [f"<h2>{html.escape(title)}</h2>", table(rows)]
    for title, path in figures.items():
        data = base64.b64encode(path.read_bytes()).decode()
        image = f"<img alt='{html.escape(title)}' src='data:image/png;base64,{data}'>"
        parts += [f"<h2>{html.escape(title)}</h2>", image]
    parts += ["<h2>What agrees and what does not</h2><ul>", *(f"<li>{html.escape(n)}</li>" for n in notes), "</ul>"]
    if failures:
        items = [f"<li class='fail'>{html.escape(f)}</li>" for f in failures]
        parts += ["<h2 class='fail'>Failed runs</h2><ul>", *items, "</ul>"]
    parts.append("</body></html>")
    return "\n".join(parts)
