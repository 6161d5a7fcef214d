"""What a study trains on when no dataset is given: the quick campaign, as the quick study's (so that tuned
errors compare with the quick report's), simulated into the output folder, and, for the target
model, a wrist model trained on it with the quick training profile."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from imureach.data.dataset import Dataset, read_dataset, write_dataset
from imureach.data.meta import DatasetMeta
from imureach.data.summary import summarize
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.wrist import WristModelConfig
from imureach.outputs import WRIST, check_replace
from imureach.sim.campaigns import campaign
from imureach.sim.simulator import simulate_dataset
from imureach.train.profiles import training_profile
from imureach.train.wrist import train_wrist


def default_dataset(out: Path, seed: int) -> Path:
    """``out/dataset``: simulated once, then reused for the same seed (a restarted study trains on the same data)."""
    path = out / "dataset"
    if (path / "dataset.json").exists():
        made = DatasetMeta.from_json((path / "dataset.json").read_text(), str(path / "dataset.json")).source.get("seed")
        if made != seed:
            raise InputError(f"{path} was simulated with seed {made}, not --seed {seed}; choose another --out for "
                             f"this seed, or pass --data {path} to tune on that dataset")
    else:
        config = campaign("quick", seed=seed)
        print(f"simulating the quick campaign into {path} (seed {seed}) ...")
        write_dataset(simulate_dataset(config), path)
        print("\n".join("    " + line for line in summarize(read_dataset(path), str(path))))
    return path


def default_wrist(dataset: Dataset, out: Path, seed: int, progress: bool = True) -> Path:
    """``out/wrist``: the default wrist MLP on the quick training profile, for tuning the target model;
    reused when it was trained with this seed on this dataset."""
    path = out / "wrist"
    if (path / "checkpoint.json").exists():
        made = load_checkpoint(path)  # refuses a damaged one now rather than in every worker
        if made.train_config.get("seed") != seed or made.data_hash != dataset.meta.content_hash:
            raise InputError(f"{path} was trained with seed {made.train_config.get('seed')} on dataset "
                             f"{made.data_hash}, not --seed {seed} on {dataset.meta.content_hash}; choose another "
                             f"--out, or pass --wrist {path} to use that model")
    else:
        check_replace(path, WRIST, overwrite=False, command="tune")  # new or empty: nothing of the user's is lost
        print(f"training the default wrist model into {path} (the target model reads its estimates) ...")
        config = dataclasses.replace(training_profile("quick").wrist, seed=seed)
        checkpoint: Checkpoint = train_wrist(dataset, WristModelConfig(), config, progress=progress)
        save_checkpoint(checkpoint, path)
    return path
