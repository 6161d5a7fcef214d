"""`imureach calibrate` from a dataset, and the profile where the commands load it: the same fit as
the library's, refused for another person or model in one line, learnt from in the study."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imureach.calibration.apply import fit_profile
from imureach.calibration.profile import read_profile
from imureach.cli import main
from imureach.data.dataset import read_dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.models.checkpoint import load_checkpoint
from imureach.robot.panda import Panda
from imureach.robot.planner import RendezvousPlanner
from imureach.robot.study import StudyConfig, make_predictor, run_participant
from imureach.sim.reaches import study_reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor


def test_calibrate_from_a_dataset_writes_the_libraries_fit(saved_target_dir: Path, small_dataset_dir: Path,
                                                          tmp_path: Path, capsys) -> None:
    out = tmp_path / "p1.json"
    assert main(["calibrate", "--model", str(saved_target_dir), "--participant", "p1", "--out", str(out),
                 "--source", f"replay:{small_dataset_dir}", "--touches", "3"]) == 0
    assert f"-> {out} (use it with --profile {out})" in capsys.readouterr().out
    profile = read_profile(out)
    dataset = read_dataset(small_dataset_dir)
    cells = list(dataset.episodes().target_cell[:3])
    checkpoint = load_checkpoint(saved_target_dir)
    expected = fit_profile(StreamingPredictor(checkpoint, PredictorConfig(onset="none")), checkpoint, "p1",
                           [(c, dataset.frames(IMU_CHANNELS)[e]) for e, c in enumerate(cells)], 60.0)
    assert [t.cell for t in profile.touches] == cells
    assert np.allclose(profile.value_m, expected.value_m, atol=1e-6)


def test_calibrate_refuses_what_it_cannot_use(saved_target_dir: Path, small_dataset_dir: Path, tmp_path: Path,
                                              capsys) -> None:
    def error(*args: str) -> str:
        assert main(["calibrate", "--model", str(saved_target_dir), *args]) == 2
        return capsys.readouterr().err.strip()

    out = str(tmp_path / "p.json")
    assert error("--participant", "p9", "--out", out, "--source", f"replay:{small_dataset_dir}") == (
        f"imureach: error: {small_dataset_dir} has no participant 'p9' (it has p1); use --participant with one of them")
    assert error("--participant", "p1", "--out", str(tmp_path / "p.txt"), "--source", "replay:x") == (
        f"imureach: error: --out {tmp_path / 'p.txt'}: a profile is a JSON file; give it a .json name")
    assert error("--participant", "p1", "--out", out) == ("imureach: error: --source is needed for touches: "
                                                          "serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET")
    assert error("--participant", "p1", "--out", out, "--source", "tcp:x") == (
        "imureach: error: --source 'tcp:x': use serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET")


def test_stream_loads_a_profile_and_refuses_another_persons(saved_target_dir: Path, small_dataset_dir: Path,
                                                            tmp_path: Path, capsys) -> None:
    profile = tmp_path / "p1.json"
    assert main(["calibrate", "--model", str(saved_target_dir), "--participant", "p1", "--out", str(profile),
                 "--touches", "0"]) == 0
    assert read_profile(profile).value_m is None
    person = tmp_path / "p2.json"
    person.write_text(json.dumps({"name": "p2", "height_m": 1.88, "upper_arm_m": 0.335, "forearm_m": 0.303}))
    capsys.readouterr()
    code = main(["stream", "--source", f"replay:{small_dataset_dir}", "--model", str(saved_target_dir),
                 "--sink", f"jsonl:{tmp_path / 'out.jsonl'}", "--profile", str(profile), "--participant", str(person),
                 "--count", "5"])
    assert code == 2
    assert capsys.readouterr().err.strip() == (f"imureach: error: {profile} is 'p1''s, not 'p2''s; use their own "
                                               "profile or calibrate them (`imureach calibrate --participant NAME`)")


@pytest.mark.slow
def test_the_study_calibrates_then_learns_from_hand_overs(saved_target_dir: Path) -> None:
    checkpoint = load_checkpoint(saved_target_dir)
    config = StudyConfig(reaches=4, touches=2, self_calibrate=True, contact_mm=2000.0, participants=("p2",))
    session = study_reaches("p2", 6, config.seed, "handover")
    predictor = make_predictor(checkpoint, config)
    trials = run_participant(predictor, RendezvousPlanner(Panda(), config.planner), session, config,
                             checkpoint=checkpoint)
    predictive = [t for t in trials if t.robot == "predictive"]
    assert len(trials) == 8 and [t.reach for t in predictive] == [0, 1, 2, 3]
    # every reach ends in a hand-over (the robot is always within 2 m); the tiny model is so far off that some
    # imply more than the gate allows; only the predictive robot's hand-overs teach
    assert any(t.learned for t in predictive) and not any(t.learned for t in trials if t.robot == "reactive")
    assert predictor.offset_m is not None  # the MLP's correction lives in an offset, set by the touches
    assert predictive[0].in_stance == 0


@pytest.mark.slow
def test_calibrate_with_the_simulated_band_on_a_pseudo_terminal(saved_target_dir: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    from imureach.calibration.fit import touch_label
    from imureach.data.board import Board
    from imureach.record.calibrate import touches_from_recording
    from imureach.record.plan import read_plan
    from imureach.record.recording import read_recording
    from tests.record.test_cli_record import finished, imureach

    plan = ["record", "--out", str(tmp_path / "plan"), "--write-plan", "--cells", "A0,G5", "--repeats", "1"]
    assert main(plan) == 0
    cells = ",".join(p.cell for p in read_plan(tmp_path / "plan" / "plan.json"))  # the band reaches them in this order
    link, truth, out = tmp_path / "band", tmp_path / "truth.jsonl", tmp_path / "p1.json"
    # 0.8 s rests: the first reach's onset comes over 1.1 s after the first sample (the reach starts still too),
    # so the burst of samples the band sends once it has simulated its reaches (it falls about 0.3 s behind
    # meanwhile) cannot bring it before the 0.3 s countdown's 'go'
    device = imureach("device", "simulate", "--protocol", "framed", "--link", str(link), "--plan",
                      str(tmp_path / "plan" / "plan.json"), "--rest", "0.8", "--truth", str(truth))
    # both start at once: the band waits for its reader, and calibrate, should it look first, for the band
    calibrate = subprocess.Popen([sys.executable, "-m", "imureach.cli", "calibrate", "--model", str(saved_target_dir),
                                  "--participant", "p1", "--out", str(out), "--source", f"serial:{link}",
                                  "--protocol", "framed", "--cells", cells, "--countdown", "0.3"],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert "simulated device on" in device.stdout.readline()
    finished(device, 60.0)
    log = finished(calibrate, 20.0)
    assert calibrate.returncode == 0, log
    assert "too early" not in log and "again:" not in log, log  # each reach came after its prompt's 'go'
    profile = read_profile(out)
    assert [t.cell for t in profile.touches] == cells.split(",")
    # the touches were recorded beside the profile, and fitting them again gives the profile
    recording = read_recording(tmp_path / "p1-touches")
    checkpoint = load_checkpoint(saved_target_dir)
    refit = fit_profile(StreamingPredictor(checkpoint, PredictorConfig(onset="none")), checkpoint, "p1",
                        [(t.cell, t.imu) for t in touches_from_recording(recording)], 60.0)
    assert np.allclose([t.implied_m for t in refit.touches], [t.implied_m for t in profile.touches], atol=1e-6)
    assert [t.used for t in refit.touches] == [t.used for t in profile.touches]
    assert (refit.value_m is None) == (profile.value_m is None)  # a tiny model's touches may all disagree
    assert refit.value_m is None or np.allclose(refit.value_m, profile.value_m, atol=1e-6)
    # each label lies where the simulated hand went: in the cell (5 cm either way), 3-6 cm in front of the board
    reached = [json.loads(line)["final_wrist_m"] for line in truth.read_text().splitlines()]
    for cell, wrist in zip(cells.split(","), reached):
        assert np.abs(np.array(wrist) - touch_label(Board(), cell, 0.045)).max() < 0.05


def test_calibrate_with_measures_alone_scales_the_arm_and_moves_the_shoulder(tiny_armvec, tmp_path: Path,
                                                                            capsys) -> None:
    from imureach.models.checkpoint import save_checkpoint

    model = save_checkpoint(tiny_armvec, tmp_path / "armvec")
    out = tmp_path / "p2.json"
    assert main(["calibrate", "--model", str(model), "--participant", "p2", "--out", str(out), "--touches", "0",
                 "--body", "1.88,0.335,0.303"]) == 0
    assert "arm scale 1.110" in capsys.readouterr().out
    profile = read_profile(out)
    assert profile.arm_scale == pytest.approx(0.638 / 0.575) and profile.body_m == pytest.approx((1.88, 0.335, 0.303))
    assert np.allclose(profile.value_m, [0.0, 0.0, 0.818 * 0.13], atol=1e-6)


def test_a_known_shoulder_takes_the_place_of_the_measures_shoulder_shift_and_keeps_their_arm_scale(
        tiny_armvec) -> None:
    config = StudyConfig(reaches=1, shoulder="known", measured_body=True, participants=("p2",))
    session = study_reaches("p2", 1, config.seed, "handover")
    predictor = make_predictor(tiny_armvec, config)
    run_participant(predictor, RendezvousPlanner(Panda(), config.planner), session, config, checkpoint=tiny_armvec)
    assert predictor.offset_m is None  # the measures' shoulder height is not added on top of the true shoulder
    np.testing.assert_allclose(predictor.shoulder_m, session.shoulder[0, 0], atol=1e-6)
    assert predictor.arm_scale == pytest.approx(0.638 / 0.575)  # p2's arm over the training bodies' mean


def test_calibrate_an_armvec_model_prints_the_body_the_touches_measure(tiny_armvec, small_dataset_dir: Path,
                                                                      tmp_path: Path, capsys) -> None:
    from imureach.models.checkpoint import load_checkpoint, save_checkpoint

    brief = save_checkpoint(tiny_armvec, tmp_path / "brief")  # its touch slope (3.1) is no model's: refused
    assert main(["calibrate", "--model", str(brief), "--participant", "p1", "--out", str(tmp_path / "b.json"),
                 "--touches", "3", "--source", f"replay:{small_dataset_dir}", "--fit-body"]) == 0
    assert "note: this model records no usable touch slope" in capsys.readouterr().out
    assert read_profile(tmp_path / "b.json").body_source is None
    copy = load_checkpoint(brief)
    copy.metrics["touch_slope"]["slope"] = 1.1  # a trained model's
    model = save_checkpoint(copy, tmp_path / "armvec")
    for touches in ("1", "5"):
        out = tmp_path / f"p1-{touches}.json"
        assert main(["calibrate", "--model", str(model), "--participant", "p1", "--out", str(out), "--touches",
                     touches, "--source", f"replay:{small_dataset_dir}", "--fit-body"]) == 0
        printed, profile = capsys.readouterr().out, read_profile(out)
        assert profile.body_source == "touches" and len(profile.touches) == int(touches)
        value = "none" if profile.value_m is None else "(" + ", ".join(f"{1000 * v:+.0f}" for v in profile.value_m)
        assert f"p1's offset correction {value}" in printed
        assert (f"their body from the touches: arm scale {profile.arm_scale:.3f} (their arm over the model's "
                f"training arm), about {profile.body_m[0]:.2f} m tall by where the touches put the shoulder") in printed
        stance = "(" + ", ".join(f"{1000 * v:+.0f}" for v in profile.touched_m) + ") mm"
        assert f"  the stance of the touches: {stance}; the person in every stance is the prior moved" in printed
    # one touch says nothing of the arm: the training arm; the correction is the prior moved towards the touch's
    one, trained = read_profile(tmp_path / "p1-1.json"), copy.metrics["training_body_m"]
    assert one.arm_scale == 1.0 and np.allclose(one.body_m[1:], trained[1:])
    assert 0 < np.linalg.norm(one.value_m) < np.linalg.norm(one.touched_m)
