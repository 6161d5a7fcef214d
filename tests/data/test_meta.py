"""dataset.json: a writer's own keys in "extra" (kept, never read), and the keys' types and hash form
named in the errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from imureach.data.dataset import DatasetError, read_dataset, write_dataset
from imureach.data.meta import DatasetMeta
from imureach.data.schema import FRAMES_FILE, META_FILE

EXTRA = {"lab": "north wing", "device": {"serial": "B-0042", "firmware": [1, 4]}, "note": None}


def _folder(original: Path, tmp_path: Path, **changes: Any) -> Path:
    """A copy of the dataset folder ``original`` whose dataset.json has ``changes`` applied."""
    folder = tmp_path / "ds"
    shutil.copytree(original, folder)
    meta = json.loads((folder / META_FILE).read_text())
    for key, value in changes.items():
        meta[key] = value
    (folder / META_FILE).write_text(json.dumps(meta))
    return folder


def _refused(folder: Path, message: str) -> None:
    with pytest.raises(DatasetError) as info:
        read_dataset(folder)
    assert str(info.value) == message


def test_extra_is_kept_through_a_read_and_a_write(small_dataset_dir, tmp_path) -> None:
    plain = read_dataset(small_dataset_dir)
    dataset = read_dataset(_folder(small_dataset_dir, tmp_path, extra=EXTRA))
    assert dataset.meta.extra == EXTRA
    assert dataset.meta.replace(extra={}) == plain.meta  # nothing else read differently
    write_dataset(dataset, tmp_path / "again")
    assert json.loads((tmp_path / "again" / META_FILE).read_text())["extra"] == EXTRA
    assert read_dataset(tmp_path / "again").meta.extra == EXTRA


def test_without_extra_dataset_json_is_written_as_before(small_dataset_dir) -> None:
    meta = read_dataset(small_dataset_dir).meta
    assert "extra" not in json.loads(meta.to_json())
    assert (small_dataset_dir / META_FILE).read_text() == meta.to_json()
    assert DatasetMeta.from_json(meta.replace(extra=EXTRA).to_json()).extra == EXTRA


@pytest.mark.hostile("damaged dataset")
@pytest.mark.parametrize("key", ["extra", "source"])
def test_extra_and_source_must_be_objects(small_dataset_dir, tmp_path, key: str) -> None:
    folder = _folder(small_dataset_dir, tmp_path, **{key: ["lab"]})
    _refused(folder, f"{folder / META_FILE}: {key} is ['lab'] (expected a JSON object, e.g. {{}})")


@pytest.mark.hostile("damaged dataset")
@pytest.mark.parametrize("splits", [[84, 42], {"train": 84.0, "test": 42}, {"train": -1}, {"train": True}])
def test_splits_must_count_episodes(small_dataset_dir, tmp_path, splits) -> None:
    folder = _folder(small_dataset_dir, tmp_path, splits=splits)
    _refused(folder, f"{folder / META_FILE}: splits is {splits!r} (expected an object of episodes per split, "
                     'e.g. {"train": 840, "test": 336})')


@pytest.mark.hostile("damaged dataset")
def test_an_unknown_key_points_to_extra(small_dataset_dir, tmp_path) -> None:
    folder = _folder(small_dataset_dir, tmp_path, session=3, lab="north")
    known = sorted(json.loads((small_dataset_dir / META_FILE).read_text()) | {"extra": {}})
    _refused(folder, f"{folder / META_FILE}: unknown key(s) ['lab', 'session']; known keys are {known}; "
                     'a writer\'s own keys go inside "extra" (an object imureach keeps and does not read)')


@pytest.mark.hostile("damaged dataset")
def test_a_hash_without_its_prefix_is_named_as_such(small_dataset_dir, tmp_path) -> None:
    digest = json.loads((small_dataset_dir / META_FILE).read_text())["content_hash"].removeprefix("sha256:")
    for written in (digest, digest.upper()):
        folder = _folder(small_dataset_dir, tmp_path / written[:3], content_hash=written)
        _refused(folder, f'{folder / META_FILE}: content_hash {written!r} lacks the "sha256:" prefix; '
                         f'set it to "sha256:{digest}"')
        folder_fixed = _folder(folder, tmp_path / f"{written[:3]}-fixed", content_hash=f"sha256:{digest}")
        assert read_dataset(folder_fixed).meta.content_hash == f"sha256:{digest}"  # the fix the message names


@pytest.mark.hostile("damaged dataset")
@pytest.mark.parametrize("written", ["sha256:abc", "md5:0123", "sha256:" + "A" * 64])
def test_a_hash_of_another_form_is_named_as_such(small_dataset_dir, tmp_path, written: str) -> None:
    folder = _folder(small_dataset_dir, tmp_path, content_hash=written)
    _refused(folder, f'{folder / META_FILE}: content_hash {written!r} is not "sha256:" and 64 lowercase hex '
                     'digits; set it to "sha256:" followed by the output of '
                     f"`sha256sum {folder / FRAMES_FILE}`")
    assert read_dataset(folder, verify_hash=False).meta.content_hash == written  # skipped with the hash check
