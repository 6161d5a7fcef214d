"""Reading foreign pickles without running them and without letting them exhaust memory or time.

Only plain containers, numbers, strings and numpy arrays may be built. The file is read by the
pure-Python unpickler with its opcodes restricted to what a pickle of such data uses: a global
the file names becomes an inert token, and only tokens of the allowed constructors can be called,
each through a wrapper that charges what it would build against a budget proportional to the
file's size (``bytearray(10**12)`` or ``list(range(10**12))`` is refused before it is made). A
counted length is read as bytes before any buffer is made for it, the memo is a dict (an index of
2**32 costs nothing), items go only into the container type that holds them (no slice assignment
can grow a list), numpy array and dtype states are checked against the bytes they bring, and
numeric keys that share a hash are bounded (no quadratic dict). The result is walked once: shared
parts counted each time they appear, it must stay within a budget too, so aliasing cannot make a
small file expand into gigabytes in the caller's ``np.asarray``.
"""

from __future__ import annotations

import _compat_pickle
import io
import math
import pickle
import struct
from collections import Counter, OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NoReturn

import numpy as np

from imureach.errors import ImureachError, InputError

# What one file may build, in bytes (8 per container item): a fixed allowance plus a multiple of its
# size. Real data files build about their own size; a bomb asks for thousands of times it.
_BASE_BYTES = 64 << 20
_BYTES_PER_FILE_BYTE = 16
# Items in the loaded value with shared parts counted each time they appear, and its nesting depth.
_BASE_ITEMS = 1_000_000
_ITEMS_PER_FILE_BYTE = 4
_MAX_DEPTH = 64
# Keys of one dict or set that are not strings (whose hashes are not randomised) sharing one hash.
_MAX_SAME_HASH = 64
_TEXT_ENCODINGS = frozenset({"latin1", "latin-1", "latin_1", "iso-8859-1", "iso8859-1", "utf-8", "utf8", "ascii"})
_DAMAGE = (pickle.UnpicklingError, EOFError, ValueError, TypeError, KeyError, IndexError, AttributeError,
           OverflowError, UnicodeError, struct.error)


class UnsafePickleError(ImureachError, pickle.UnpicklingError):
    """A pickle that asks for something other than data, or for more of it than the file holds."""


class DamagedPickleError(InputError, pickle.UnpicklingError):
    """A file that is not a complete pickle: truncated, garbage or not a pickle at all."""


@dataclass(frozen=True, eq=False)
class _Constructor:
    """An allowed global, as the unpickler hands it out: inert until called through ``build``."""

    name: str
    build: Callable[..., Any]  # (unpickler, *args) -> value

    def __repr__(self) -> str:
        return self.name


def _constructors() -> dict[tuple[str, str], _Constructor]:
    try:
        from numpy._core import multiarray, numeric
    except ImportError:  # numpy 1.x
        from numpy.core import multiarray, numeric

    table = {
        ("builtins", "list"): _container(list), ("builtins", "tuple"): _container(tuple),
        ("builtins", "set"): _container(set, keyed=True), ("builtins", "frozenset"): _container(frozenset, keyed=True),
        ("builtins", "dict"): _container(dict, keyed=True),
        ("collections", "OrderedDict"): _container(OrderedDict, keyed=True),
        ("builtins", "bytes"): _binary(bytes), ("builtins", "bytearray"): _binary(bytearray),
        ("builtins", "str"): _text,
        **{("builtins", t.__name__): _plain(t) for t in (int, float, complex, bool, slice, range)},
        ("_codecs", "encode"): _encode,  # how protocol 2 writes bytes (array buffers among them)
        ("numpy", "ndarray"): _new_array, ("numpy", "dtype"): _plain(np.dtype),
        ("copyreg", "_reconstructor"): _copyreg_array,
    }
    for module in ("numpy.core", "numpy._core"):  # numpy 1.x and 2.x module names
        table[(f"{module}.multiarray", "_reconstruct")] = _reconstruct
        table[(f"{module}.multiarray", "scalar")] = _scalar(multiarray.scalar)
        table[(f"{module}.numeric", "_frombuffer")] = _plain(numeric._frombuffer)  # protocol 5: a view, no copy
    return {key: _Constructor(".".join(key), build) for key, build in table.items()}


class _DataOnlyUnpickler(pickle._Unpickler):
    dispatch = dict(pickle._Unpickler.dispatch)

    def __init__(self, data: bytes, where: str) -> None:
        super().__init__(io.BytesIO(data))
        self.where = where
        self.size = len(data)
        self.budget = _BASE_BYTES + _BYTES_PER_FILE_BYTE * len(data)
        self.key_hashes: dict[int, tuple[Any, Counter]] = {}  # by container, kept alive so ids stay unique

    def refuse(self, what: str) -> NoReturn:
        raise UnsafePickleError(
            f"{self.where}: refusing {what}: these files may hold only dicts, lists, numbers, strings and "
            "numpy arrays, no bigger than the file (it may be damaged or malicious; nothing in it was run)")

    def charge(self, nbytes: int, what: str) -> None:
        self.budget -= nbytes
        if self.budget < 0:
            self.refuse(f"{what}, {nbytes:,} bytes: more than a file of {self.size:,} bytes can describe")

    def check_keys(self, keys: Any, container: Any = None) -> None:
        counts = Counter()
        if container is not None:
            counts = self.key_hashes.setdefault(id(container), (container, counts))[1]
        for key in keys:
            if not isinstance(key, (str, bytes)):
                counts[hash(key)] += 1
                if counts[hash(key)] > _MAX_SAME_HASH:
                    self.refuse(f"more than {_MAX_SAME_HASH} keys of one dict or set with one hash (a hash flood)")

    def find_class(self, module: str, name: str) -> _Constructor:
        # Python 2 names, as protocols 0-2 write them (__builtin__, copy_reg): what pickle itself maps
        module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        constructor = _CONSTRUCTORS.get((module, name))
        if constructor is None:
            self.refuse(f"to load {module}.{name}")
        return constructor

    def persistent_load(self, pid: Any) -> NoReturn:
        self.refuse("a persistent reference")

    def get_extension(self, code: int) -> NoReturn:
        self.refuse(f"extension code {code}")

    def call(self, func: Any, args: Any, kwargs: Any = None) -> Any:
        if not isinstance(func, _Constructor):
            self.refuse(f"to call {type(func).__name__} (only the allowed constructors may be called)")
        if kwargs or not isinstance(args, (tuple, list)):
            self.refuse(f"{func.name} called with {type(kwargs or args).__name__} arguments")
        return func.build(self, *args)

    def load_reduce(self) -> None:
        args = self.stack.pop()
        self.stack[-1] = self.call(self.stack[-1], args)

    def load_newobj(self) -> None:
        args = self.stack.pop()
        self.stack[-1] = self.call(self.stack[-1], args)

    def load_newobj_ex(self) -> None:
        kwargs = self.stack.pop()
        args = self.stack.pop()
        self.stack[-1] = self.call(self.stack[-1], args, kwargs)

    def _instantiate(self, klass: Any, args: list) -> None:
        self.append(self.call(klass, args))

    def load_build(self) -> None:
        state = self.stack.pop()
        inst = self.stack[-1]
        if isinstance(inst, np.ndarray):
            self.charge(_array_state_bytes(self, state), "an array's state")
        elif isinstance(inst, np.dtype):
            _check_dtype_state(self, inst, state)
        else:
            self.refuse(f"to set the state of a {type(inst).__name__}")
        inst.__setstate__(state)

    def load_append(self) -> None:
        value = self.stack.pop()
        self.target(list, "append to").append(value)

    def load_appends(self) -> None:
        items = self.pop_mark()
        self.target(list, "append to").extend(items)

    def load_setitem(self) -> None:
        value = self.stack.pop()
        key = self.stack.pop()
        target = self.target(dict, "set items of")
        self.check_keys((key,), target)
        target[key] = value

    def load_setitems(self) -> None:
        items = self.pop_mark()
        target = self.target(dict, "set items of")
        self.check_keys(items[::2], target)
        for i in range(0, len(items), 2):
            target[items[i]] = items[i + 1]

    def load_additems(self) -> None:
        items = self.pop_mark()
        target = self.target(set, "add items to")
        self.check_keys(items, target)
        target.update(items)

    def load_frozenset(self) -> None:
        items = self.pop_mark()
        self.check_keys(items)
        self.append(frozenset(items))

    def load_bytearray8(self) -> None:
        # the standard reader makes a buffer of the stated length before reading into it
        (length,) = struct.unpack("<Q", self.read(8))
        data = self.read(min(length, self.size))
        if len(data) != length:
            raise pickle.UnpicklingError(f"BYTEARRAY8 of {length} bytes, the file ends before")
        self.append(bytearray(data))

    def target(self, kind: type, what: str) -> Any:
        target = self.stack[-1]
        if not isinstance(target, kind) or type(target) not in (kind, OrderedDict):
            self.refuse(f"to {what} a {type(target).__name__}")
        return target

    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.NEWOBJ[0]] = load_newobj
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex
    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.APPEND[0]] = load_append
    dispatch[pickle.APPENDS[0]] = load_appends
    dispatch[pickle.SETITEM[0]] = load_setitem
    dispatch[pickle.SETITEMS[0]] = load_setitems
    dispatch[pickle.ADDITEMS[0]] = load_additems
    dispatch[pickle.FROZENSET[0]] = load_frozenset
    dispatch[pickle.BYTEARRAY8[0]] = load_bytearray8


def _length(unpickler: _DataOnlyUnpickler, value: Any, what: str) -> int:
    try:
        return len(value)
    except (TypeError, OverflowError):
        unpickler.refuse(f"{what} of a {type(value).__name__} without a size that fits")


def _container(kind: type, keyed: bool = False) -> Callable[..., Any]:
    def build(unpickler: _DataOnlyUnpickler, *args: Any) -> Any:
        if len(args) > 1:
            unpickler.refuse(f"{kind.__name__} with {len(args)} arguments")
        if not args:
            return kind()
        unpickler.charge(8 * _length(unpickler, args[0], kind.__name__), f"a {kind.__name__}")
        if keyed:
            keys = args[0].keys() if isinstance(args[0], dict) else args[0]
            if kind in (dict, OrderedDict) and not isinstance(args[0], dict):
                keys = [pair[0] for pair in args[0] if isinstance(pair, (tuple, list)) and pair]
            unpickler.check_keys(keys)
        return kind(args[0])

    return build


def _binary(kind: type) -> Callable[..., Any]:
    def build(unpickler: _DataOnlyUnpickler, source: Any = b"", *encoding: Any) -> Any:
        size = source if isinstance(source, int) else 4 * _length(unpickler, source, kind.__name__)
        unpickler.charge(size, f"{kind.__name__}")
        return kind(source, *encoding)

    return build


def _text(unpickler: _DataOnlyUnpickler, value: Any = "", *encoding: Any) -> str:
    # str() of a container would write out every shared part of it
    if not isinstance(value, (str, bytes, bytearray, int, float, complex)):
        unpickler.refuse(f"str of a {type(value).__name__}")
    return str(value, *encoding)


def _plain(func: Callable[..., Any]) -> Callable[..., Any]:
    """A constructor whose result is no bigger than its arguments (a range stays lazy until charged)."""
    return lambda unpickler, *args: func(*args)


def _encode(unpickler: _DataOnlyUnpickler, text: Any, encoding: Any = "utf-8", *errors: Any) -> bytes:
    if not isinstance(text, str) or encoding not in _TEXT_ENCODINGS:
        unpickler.refuse(f"_codecs.encode of a {type(text).__name__} to {encoding!r}")
    unpickler.charge(4 * len(text), "encoded text")
    return text.encode(encoding, *errors)


def _array_bytes(unpickler: _DataOnlyUnpickler, shape: Any, dtype: Any) -> tuple[tuple[int, ...], np.dtype, int]:
    shape = (shape,) if isinstance(shape, int) else shape
    if not isinstance(shape, (tuple, list)) or not all(isinstance(n, int) and n >= 0 for n in shape):
        unpickler.refuse(f"an array of shape {shape!r:.60}")
    dtype = np.dtype(dtype)
    return tuple(shape), dtype, math.prod(shape) * (8 if dtype.hasobject else dtype.itemsize)


def _new_array(unpickler: _DataOnlyUnpickler, shape: Any, dtype: Any = float) -> np.ndarray:
    shape, dtype, nbytes = _array_bytes(unpickler, shape, dtype)
    unpickler.charge(nbytes, f"an empty array of shape {shape}")
    return np.ndarray(shape, dtype)


def _reconstruct(unpickler: _DataOnlyUnpickler, cls: Any, shape: Any, dtype: Any) -> np.ndarray:
    if cls is not _CONSTRUCTORS[("numpy", "ndarray")]:
        unpickler.refuse(f"to rebuild {cls!r}: only numpy arrays may be rebuilt")
    return _new_array(unpickler, shape, dtype)


def _copyreg_array(unpickler: _DataOnlyUnpickler, cls: Any, base: Any, state: Any) -> np.ndarray:
    array = _CONSTRUCTORS[("numpy", "ndarray")]
    if cls is not array or base is not array:
        unpickler.refuse(f"to rebuild {cls!r} from {base!r}: only numpy arrays may be rebuilt")
    return _new_array(unpickler, state)


def _scalar(scalar: Callable[..., Any]) -> Callable[..., Any]:
    def build(unpickler: _DataOnlyUnpickler, dtype: Any, *data: Any) -> Any:
        if not isinstance(dtype, np.dtype):
            unpickler.refuse(f"a numpy scalar of {type(dtype).__name__}")
        unpickler.charge(dtype.itemsize, "a numpy scalar")
        return scalar(dtype, *data)

    return build


def _array_state_bytes(unpickler: _DataOnlyUnpickler, state: Any) -> int:
    """Bytes an ndarray's ``__setstate__`` makes, once its data is checked to be all there
    (numpy makes an object array of the stated shape before it looks at the list)."""
    if not isinstance(state, tuple) or len(state) not in (4, 5):
        unpickler.refuse("an array state that is not numpy's")
    shape, dtype, _, data = state[-4:]
    if not isinstance(dtype, np.dtype):
        unpickler.refuse(f"an array state with a dtype of {type(dtype).__name__}")
    shape, dtype, nbytes = _array_bytes(unpickler, shape, dtype)
    count = math.prod(shape)
    kind = list if dtype.hasobject else (bytes, bytearray, str)
    if not isinstance(data, kind) or len(data) != (count if dtype.hasobject else nbytes):
        unpickler.refuse(f"an array of shape {shape} and dtype {dtype} without its {nbytes:,} bytes of data")
    return nbytes


def _check_dtype_state(unpickler: _DataOnlyUnpickler, dtype: np.dtype, state: Any) -> None:
    """A dtype's state may set only its byte order (and a datetime's unit): numpy does not check
    fields and offsets set this way."""
    own = dtype.__reduce__()[2]
    same = (isinstance(state, tuple) and len(state) == len(own) and state[0] == own[0]
            and state[1] in ("<", ">", "|", "=") and state[2:8] == own[2:8])
    if same and len(own) > 8:  # datetime64 and timedelta64: (None, (unit, count, 1, 1))
        meta = state[8]
        same = (dtype.kind in "mM" and isinstance(meta, tuple) and len(meta) == 2 and meta[0] is None
                and isinstance(meta[1], tuple) and len(meta[1]) == 4 and isinstance(meta[1][0], bytes)
                and all(isinstance(n, int) for n in meta[1][1:]))
    if not same:
        unpickler.refuse(f"a dtype state {str(state)[:80]!r} (structured dtypes are not read)")


def _check_tree(value: Any, where: str, limit: int) -> None:
    """Refuse a value whose items, shared parts counted each time they appear, exceed ``limit``,
    or that nests deeper than _MAX_DEPTH (a cycle does both)."""
    count, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > _MAX_DEPTH:
            raise UnsafePickleError(f"{where}: refusing data nested deeper than {_MAX_DEPTH} levels (or that holds "
                                    "itself); the file may be damaged or malicious")
        children: Any = ()
        if isinstance(item, _Constructor):
            raise UnsafePickleError(f"{where}: refusing {item.name} as a value: these files hold data, "
                                    "not types or functions")
        if isinstance(item, dict):
            children = [*item.keys(), *item.values()]
        elif isinstance(item, (list, tuple, set, frozenset)):
            children = item
        elif isinstance(item, np.ndarray):
            children = item.ravel() if item.dtype.hasobject else ()
            count += item.size
        count += 1 + len(children)
        if count > limit:
            raise UnsafePickleError(
                f"{where}: refusing data of more than {limit:,} items (counting each shared part every time "
                "it appears): more than the file holds; it may be damaged or malicious")
        stack.extend((child, depth + 1) for child in children)


def load_data_pickle(path: str | Path) -> Any:
    """Unpickle ``path`` allowing bounded data only; raises UnsafePickleError for anything else and
    DamagedPickleError for a file that is not a complete pickle, both naming the file."""
    path = Path(path)
    data = path.read_bytes()
    try:
        value = _DataOnlyUnpickler(data, str(path)).load()
    except UnsafePickleError:
        raise
    except _DAMAGE as error:
        detail = " ".join(str(error).split())[:160] or "the file ends too early"
        raise DamagedPickleError(
            f"{path}: not a readable pickle ({type(error).__name__}: {detail}); the file is truncated or "
            "damaged: copy it again, or move it out of the folder") from None
    _check_tree(value, str(path), _BASE_ITEMS + _ITEMS_PER_FILE_BYTE * len(data))
    return value


_CONSTRUCTORS = _constructors()
