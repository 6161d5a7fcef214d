"""The wrist MLP and LSTM-Pos trained as a pair on a named profile, and the rendezvous study's default model."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import imureach
from imureach.config import to_dict
from imureach.errors import InputError
from imureach.models.checkpoint import load_checkpoint
from imureach.train import default_models
from imureach.train.default_models import DEMO_MODEL, best_wrist_training, default_model, train_pair
from imureach.train.profiles import training_profile


def test_the_pair_trains_with_the_profiles_configs(written_dataset, tmp_path: Path) -> None:
    profile = training_profile("tiny").with_seed(3)
    wrist, target = train_pair(written_dataset, profile, tmp_path, progress=False)
    assert wrist.train_config == to_dict(profile.wrist) and target.train_config == to_dict(profile.target)
    assert load_checkpoint(tmp_path / "wrist").weights_hash == wrist.weights_hash
    saved = load_checkpoint(tmp_path / "lstm_pos")
    assert saved.weights_hash == target.weights_hash and saved.wrist.weights_hash == wrist.weights_hash


def test_the_best_pair_is_armvec_in_the_mount_frame_with_every_epoch_selection(written_dataset, tmp_path: Path) -> None:
    profile = training_profile("tiny")
    wrist, target = train_pair(written_dataset, profile, tmp_path, progress=False, wrist_kind="armvec")
    assert (wrist.kind, target.wrist.kind) == ("armvec", "armvec")
    assert wrist.model.config.mount_frame and wrist.metrics["mount"]["donnings"] == 2
    assert wrist.train_config == to_dict(best_wrist_training(profile.wrist))
    # the mount is fitted, not augmented: turning the bands in training would put back what the fit took out
    assert wrist.train_config["selection"] == "every_epoch" and not wrist.train_config["mount_augment"]["enabled"]
    assert best_wrist_training(profile.wrist, mount_frame=False).mount_augment.enabled
    assert load_checkpoint(tmp_path / "lstm_pos_armvec").wrist.weights_hash == wrist.weights_hash
    with pytest.raises(InputError, match="^unknown wrist kind 'gru'; choose from wrist, armvec$"):
        train_pair(written_dataset, profile, tmp_path, progress=False, wrist_kind="gru")


def _touch_model(folder: Path) -> None:
    folder.mkdir(parents=True)
    (folder / "model.safetensors").write_bytes(b"")


def test_the_default_model_is_the_demos_then_an_earlier_one_then_one_trained_now(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    trained = []
    monkeypatch.setattr(default_models, "train_default_models", lambda *args: trained.append(args))
    out = Path("study")
    assert default_model(out, seed=4, wrist_kind="wrist") == (
        out / "models" / "lstm_pos", "study/models/lstm_pos (trained now on the quick profile: the default campaign "
        "of p1, seed 4)")
    assert trained == [(out / "models", "quick", 4, "wrist")]
    _touch_model(out / "models" / "lstm_pos")
    assert default_model(out, wrist_kind="wrist") == (out / "models" / "lstm_pos",
                                                      "study/models/lstm_pos (trained earlier, quick profile)")
    _touch_model(DEMO_MODEL)
    assert default_model(out, wrist_kind="wrist") == (DEMO_MODEL, f"the demo's model {DEMO_MODEL}")
    assert len(trained) == 1
    best = DEMO_MODEL.parent / "lstm_pos_armvec"  # the default: LSTM-Pos on the armvec wrist model
    assert default_model(out)[0] == out / "models" / "lstm_pos_armvec" and len(trained) == 2
    _touch_model(best)
    assert default_model(out) == (best, f"the demo's model {best}")


@pytest.mark.parametrize("path", sorted((Path(imureach.__file__).parent / "robot").glob("*.py")), ids=lambda p: p.name)
def test_the_robot_runs_on_checkpoints_only(path: Path) -> None:
    """No module of robot/ imports training, the study, tuning or the demo."""
    imported = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:  # `from imureach import demo` names imureach.demo
            imported |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
        elif isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
    forbidden = ("imureach.train", "imureach.study", "imureach.tune", "imureach.demo")
    assert sorted(n for n in imported if any(n == f or n.startswith(f + ".") for f in forbidden)) == []
