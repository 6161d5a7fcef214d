"""The data-only unpickler: real data of every protocol loads as the standard unpickler loads it;
pickles that would exhaust memory or time, or that are not pickles, are refused quickly, naming the file."""

from __future__ import annotations

import pickle
import struct
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

from imureach.data.safe_pickle import DamagedPickleError, UnsafePickleError, load_data_pickle

try:
    from numpy._core.multiarray import _reconstruct
except ImportError:  # numpy 1.x
    from numpy.core.multiarray import _reconstruct

HUGE = 10**12


class _Reduce:
    """Pickles as ``func(*args)`` (with ``state`` set after), as a crafted file would ask."""

    def __init__(self, func, args, state=None) -> None:
        self.reduced = (func, args) if state is None else (func, args, state)

    def __reduce__(self):
        return self.reduced


def _write(tmp_path: Path, data: bytes) -> Path:
    path = tmp_path / "episode.pkl"
    path.write_bytes(data)
    return path


def _refused(path: Path, message: str, error: type = UnsafePickleError) -> None:
    start = time.perf_counter()
    with pytest.raises(error) as raised:
        load_data_pickle(path)
    assert time.perf_counter() - start < 2.0
    assert str(raised.value).startswith(f"{path}: ") and message in str(raised.value), str(raised.value)


DATA = {"a": [1, 2.5, "x", (None, True)], "b": np.arange(6, dtype=np.float32).reshape(2, 3), "c": np.float64(3.5),
        "d": {1, 2}, "e": np.array(["s", "t"]), "f": frozenset({3}), "g": OrderedDict(a=1), "h": complex(1, 2),
        "i": slice(1, 5), "j": range(3), "k": bytearray(b"xy"), "l": b"ab", "m": 10**40,
        "n": np.arange(4, dtype=">f8"), "o": np.asfortranarray(np.ones((3, 2))),
        "p": np.array([1, "a"], dtype=object), "q": np.array(["2020-01-01"], dtype="M8[ns]"),
        "r": np.zeros(300_000), "s": [np.int32(4)] * 10}


@pytest.mark.parametrize("protocol", range(6))
def test_data_of_every_protocol_loads_as_pickle_loads_it(tmp_path: Path, protocol: int) -> None:
    path = _write(tmp_path, pickle.dumps(DATA, protocol=protocol))
    loaded, expected = load_data_pickle(path), pickle.loads(path.read_bytes())
    assert loaded.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, np.ndarray):
            assert loaded[key].dtype == value.dtype and loaded[key].flags.f_contiguous == value.flags.f_contiguous
            np.testing.assert_array_equal(loaded[key], value)
        else:
            assert loaded[key] == value and type(loaded[key]) is type(value), key


@pytest.mark.parametrize("protocol", [2, 4])
@pytest.mark.parametrize("bomb, message", [
    (_Reduce(bytearray, (HUGE,)), "refusing bytearray, 1,000,000,000,000 bytes: more than a file of"),
    (_Reduce(bytes, (HUGE,)), "refusing bytes, 1,000,000,000,000 bytes"),
    (_Reduce(list, (range(HUGE),)), "refusing a list, 8,000,000,000,000 bytes"),
    (_Reduce(frozenset, (range(HUGE),)), "refusing a frozenset"),
    (_Reduce(tuple, (range(10**40),)), "refusing tuple of a range without a size that fits"),
    (_Reduce(_reconstruct, (np.ndarray, (10**6, 10**6), b"b")), "refusing an empty array of shape (1000000, 1000000)"),
    (_Reduce(np.ndarray, ((HUGE,),)), "refusing an empty array of shape (1000000000000,)"),
    (_Reduce(_reconstruct, (np.ndarray, (0,), b"b"), (1, (10**5, 10**5), np.dtype("O"), False, [])),
     "an array of shape (100000, 100000) and dtype object without its 80,000,000,000 bytes of data"),
    (_Reduce(_reconstruct, (np.ndarray, (0,), b"b"), (1, (10**6,), np.dtype("f8"), False, b"xx")),
     "without its 8,000,000 bytes of data"),
    (_Reduce(str, ([[0] * 10] * 10,)), "refusing str of a list"),
    (_Reduce(list, (_Reduce(pickle.loads, (b"",)),)), "pickle.loads: these files may hold only dicts"),
])
@pytest.mark.hostile("hostile pickle")
def test_bombs_are_refused_before_they_are_built(tmp_path: Path, bomb, message: str, protocol: int) -> None:
    _refused(_write(tmp_path, pickle.dumps({"imu_data": bomb}, protocol=protocol)), message)


@pytest.mark.hostile("hostile pickle")
def test_many_bounded_calls_share_one_budget(tmp_path: Path) -> None:
    items = list(range(100_000))  # memoised once; each copy of it costs a few bytes of the file
    path = _write(tmp_path, pickle.dumps([_Reduce(tuple, (items,)) for _ in range(2000)], protocol=4))
    assert path.stat().st_size < 400_000
    _refused(path, "refusing a tuple, 800,000 bytes: more than a file of")


@pytest.mark.hostile("hostile pickle")
def test_shared_parts_cannot_expand_into_gigabytes(tmp_path: Path) -> None:
    rows = [[0.0] * 1000] * 1000
    path = _write(tmp_path, pickle.dumps({"imu_data": [rows] * 1000}, protocol=4))  # 10**9 floats, ~20 kB
    assert path.stat().st_size < 30_000
    _refused(path, "refusing data of more than 1,0")
    nested: list = []
    nested.append(nested)
    _refused(_write(tmp_path, pickle.dumps(nested)),
             "refusing data nested deeper than 64 levels (or that holds itself)")


@pytest.mark.parametrize("data", [
    b"\x80\x04K\x01r\xff\xff\xff\x7f.",  # memo index 2**32 - 1 (the C unpickler allocates 32 GB for it)
    b"I1\np99999999999\n.",  # memo index 10**11, protocol 0
    b"\x80\x04\x95" + struct.pack("<Q", HUGE) + b"K\x01.",  # a frame of 10**12 bytes
])
@pytest.mark.hostile("hostile pickle")
def test_memo_indices_and_frame_lengths_allocate_nothing(tmp_path: Path, data: bytes) -> None:
    start = time.perf_counter()
    assert load_data_pickle(_write(tmp_path, data)) == 1
    assert time.perf_counter() - start < 1.0


@pytest.mark.hostile("hostile pickle")
@pytest.mark.parametrize("opcode", [b"\x96", b"\x8e", b"\x8d"])  # BYTEARRAY8, BINBYTES8, BINUNICODE8
def test_counted_lengths_are_not_allocated_before_the_bytes_are_there(tmp_path: Path, opcode: bytes) -> None:
    path = _write(tmp_path, b"\x80\x05" + opcode + struct.pack("<Q", HUGE) + b"xyz.")
    _refused(path, "not a readable pickle", DamagedPickleError)


@pytest.mark.hostile("hostile pickle")
def test_items_go_only_into_their_own_container(tmp_path: Path) -> None:
    # a list's slice assigned a shared list again and again would grow it without bound
    _refused(_write(tmp_path, b"\x80\x02]K\x00K\x01s."), "refusing to set items of a list")
    _refused(_write(tmp_path, b"\x80\x02}K\x01a."), "refusing to append to a dict")
    _refused(_write(tmp_path, b"\x80\x04]K\x01b."), "refusing to set the state of a list")


@pytest.mark.hostile("hostile pickle")
def test_a_hash_flood_is_refused(tmp_path: Path) -> None:
    keys = {i * (2**61 - 1): 0 for i in range(200)}  # every key hashes to 0: insertion would be quadratic
    _refused(_write(tmp_path, pickle.dumps(keys, protocol=4)), "more than 64 keys of one dict or set with one hash")
    _refused(_write(tmp_path, pickle.dumps(set(keys), protocol=2)), "with one hash")


@pytest.mark.hostile("hostile pickle")
def test_a_structured_dtype_state_is_refused(tmp_path: Path) -> None:
    array = np.zeros(2, dtype=[("a", "f8")])
    _refused(_write(tmp_path, pickle.dumps(array, protocol=4)), "(structured dtypes are not read)")


@pytest.mark.parametrize("data, message", [
    (pickle.dumps({"imu_data": np.zeros((18, 4))})[:-20], "not a readable pickle (UnpicklingError: pickle exhausted"),
    (b"", "not a readable pickle (EOFError"),
    (b"this is not a pickle at all", "not a readable pickle ("),
    (b"\x80\x04\x95\x00", "not a readable pickle"),
])
@pytest.mark.hostile("hostile pickle")
def test_truncated_or_garbage_files_name_the_file(tmp_path: Path, data: bytes, message: str) -> None:
    path = _write(tmp_path, data)
    _refused(path, message, DamagedPickleError)
    with pytest.raises(DamagedPickleError, match="the file is truncated or damaged: copy it again"):
        load_data_pickle(path)
