"""Training windows and batches: what each task feeds the loop at a given curriculum stage."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import torch

from imureach.data.dataset import Dataset
from imureach.models.inference import windows_of
from imureach.train.data import episode_arrays
from imureach.train.target import TargetTask
from imureach.train.wrist import WristTask

E, T, C, H = 4, 12, 2, 4


def encoded(n_episodes: int = E, n_frames: int = T, channels: int = C, offset: int = 0) -> np.ndarray:
    """value = episode * 1000 + frame * 10 + channel: every entry says where it came from."""
    e, t, c = np.meshgrid(np.arange(n_episodes) + offset, np.arange(n_frames), np.arange(channels), indexing="ij")
    return (e * 1000 + t * 10 + c).astype(np.float32)


def decode(value: float) -> tuple[int, int, int]:
    value = int(round(float(value)))
    return value // 1000, (value % 1000) // 10, value % 10


def test_windows_of_known_values() -> None:
    windows = windows_of(torch.from_numpy(encoded()), H)
    assert windows.shape == (E, T - H + 1, H, C)
    for e in range(E):
        for w in range(T - H + 1):
            expected = [[e * 1000 + (w + i) * 10 + c for c in range(C)] for i in range(H)]
            np.testing.assert_array_equal(windows[e, w].numpy(), expected)
            assert decode(windows[e, w, -1, 0]) == (e, w + H - 1, 0)  # window w ends at frame w + H - 1
            assert {decode(v)[0] for v in windows[e, w].flatten()} == {e}  # never crosses episodes


def test_window_as_long_as_the_episode_is_the_whole_episode() -> None:
    inputs = torch.from_numpy(encoded())
    windows = windows_of(inputs, T)
    assert windows.shape == (E, 1, T, C)
    torch.testing.assert_close(windows[:, 0], inputs, rtol=0, atol=0)


def target_task(val_stride: int = 1) -> tuple[TargetTask, np.ndarray]:
    labels = np.stack([np.arange(E), -np.arange(E), np.full(E, 0.5)], axis=1).astype(np.float32)
    val_labels = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=np.float32)
    return TargetTask(encoded(), labels, encoded(2, offset=50), val_labels, H, val_stride), labels


@pytest.mark.parametrize("admitted", [1, 3, T - H + 1])
def test_target_batches_admit_each_early_window_once(admitted: int) -> None:
    task, labels = target_task()
    assert task.n_steps == T - H + 1
    seen = Counter()
    for batch in task.batches(admitted, batch_size=5, rng=np.random.default_rng(0)):
        assert set(batch) == {"windows", "target"}
        assert batch["windows"].shape[1:] == (H, C) and len(batch["windows"]) <= 5
        for window, target in zip(batch["windows"], batch["target"]):
            e, w, _ = decode(window[0, 0])
            np.testing.assert_array_equal(window.numpy(), windows_of(torch.from_numpy(encoded()), H)[e, w].numpy())
            np.testing.assert_array_equal(target.numpy(), labels[e])  # label: the episode's own target
            seen[(e, w)] += 1
    assert seen == Counter({(e, w): 1 for e in range(E) for w in range(admitted)})


def test_target_batches_are_shuffled_across_episodes() -> None:
    task, _ = target_task()
    batch = next(task.batches(task.n_steps, batch_size=E * task.n_steps, rng=np.random.default_rng(1)))
    order = [decode(w[0, 0])[:2] for w in batch["windows"]]
    assert order != sorted(order)


def test_target_validation_windows_follow_the_stride() -> None:
    task, _ = target_task(val_stride=2)
    per_episode = len(range(0, T - H + 1, 2))
    assert task.val_windows.shape == (2 * per_episode, H, C)
    assert [decode(w[0, 0])[:2] for w in task.val_windows] == [(50 + e, w) for e in range(2)
                                                               for w in range(0, T - H + 1, 2)]
    np.testing.assert_array_equal(task.val_labels.numpy(), np.repeat([[1, 2, 3], [4, 5, 6]], per_episode, axis=0))

    class Shifted(torch.nn.Module):  # predicts each window's label plus 3 mm along x
        def predict(self, windows: torch.Tensor) -> torch.Tensor:
            episode = torch.div(windows[:, 0, 0], 1000, rounding_mode="floor") - 50
            return torch.tensor([[1.003, 2.0, 3.0], [4.003, 5.0, 6.0]])[episode.long()]

    assert task.validation_error_mm(Shifted()) == pytest.approx(3.0, abs=1e-3)


def test_target_labels_are_the_final_wrist_position(small_dataset: Dataset) -> None:
    arrays = episode_arrays(small_dataset, "train")
    np.testing.assert_array_equal(arrays.final_wrist, arrays.wrist[:, -1])
    final = small_dataset.frames(("wrist_x", "wrist_y", "wrist_z"), "train")[:, -1]
    np.testing.assert_array_equal(arrays.final_wrist, final.astype(np.float32))
    # over the episode, the wrist moves: the label is not the wrist at an arbitrary frame
    assert np.linalg.norm(arrays.wrist[:, 0] - arrays.final_wrist, axis=-1).min() > 0.05


def wrist_task() -> WristTask:
    features = encoded(E, T, 5)
    e, t = np.meshgrid(np.arange(E), np.arange(T), indexing="ij")
    wrist = np.stack([e, t, e * t], axis=-1).astype(np.float32)
    return WristTask(features, wrist, encoded(2, T, 5), wrist[:2] + 0.004)


@pytest.mark.parametrize("admitted", [1, 5, T])
def test_wrist_batches_admit_each_early_frame_once(admitted: int) -> None:
    task = wrist_task()
    assert task.n_steps == T
    seen = Counter()
    for batch in task.batches(admitted, batch_size=7, rng=np.random.default_rng(0)):
        assert set(batch) == {"imu", "wrist"}
        assert batch["imu"].shape[1:] == (5,) and len(batch["imu"]) <= 7
        for sample, wrist in zip(batch["imu"], batch["wrist"]):
            e, t, _ = decode(sample[0])
            np.testing.assert_array_equal(sample.numpy(), encoded(E, T, 5)[e, t])
            np.testing.assert_array_equal(wrist.numpy(), [e, t, e * t])  # the same frame's wrist
            seen[(e, t)] += 1
    assert seen == Counter({(e, t): 1 for e in range(E) for t in range(admitted)})


def test_wrist_validation_is_over_every_frame() -> None:
    task = wrist_task()
    assert task.val_features.shape == (2 * T, 5)

    class Exact(torch.nn.Module):  # returns the training-style wrist of each sample's own frame
        def predict(self, samples: torch.Tensor) -> torch.Tensor:
            e = torch.div(samples[:, 0], 1000, rounding_mode="floor")
            t = torch.div(samples[:, 0] % 1000, 10, rounding_mode="floor")
            return torch.stack([e, t, e * t], dim=-1)

    # the validation wrist is offset by 4 mm on every axis: error sqrt(3) * 4 mm
    assert task.validation_error_mm(Exact()) == pytest.approx(4.0 * np.sqrt(3.0), rel=1e-3)
