"""The default dataset and wrist model in the output folder are reused only for the seed they were made with."""

from __future__ import annotations

import shutil

import pytest

from imureach.tune.campaign import default_dataset, default_wrist


def test_the_default_dataset_is_reused_only_for_its_seed(small_dataset_dir, written_dataset, tmp_path, capsys):
    shutil.copytree(small_dataset_dir, tmp_path / "dataset")
    seed = written_dataset.meta.source["seed"]
    assert default_dataset(tmp_path, seed) == tmp_path / "dataset"
    assert capsys.readouterr().out == ""  # reused, not simulated again
    with pytest.raises(ValueError) as error:
        default_dataset(tmp_path, seed + 1)
    assert str(error.value) == (f"{tmp_path / 'dataset'} was simulated with seed {seed}, not --seed {seed + 1}; "
                                f"choose another --out for this seed, or pass --data {tmp_path / 'dataset'} to tune "
                                "on that dataset")


def test_the_default_wrist_model_is_reused_only_for_its_seed(saved_wrist_dir, tiny_wrist, written_dataset, tmp_path,
                                                            capsys):
    shutil.copytree(saved_wrist_dir, tmp_path / "wrist")
    seed = tiny_wrist.train_config["seed"]
    assert default_wrist(written_dataset, tmp_path, seed) == tmp_path / "wrist"
    assert capsys.readouterr().out == ""  # reused, not trained again
    with pytest.raises(ValueError) as error:
        default_wrist(written_dataset, tmp_path, seed + 1)
    assert str(error.value) == (f"{tmp_path / 'wrist'} was trained with seed {seed} on dataset "
                                f"{written_dataset.meta.content_hash}, not --seed {seed + 1} on "
                                f"{written_dataset.meta.content_hash}; choose another --out, or pass --wrist "
                                f"{tmp_path / 'wrist'} to use that model")
