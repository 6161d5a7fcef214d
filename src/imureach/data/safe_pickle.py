"""Reading foreign pickles without running them: only plain containers, numbers, strings and
numpy arrays may be built; any other global a file asks for is refused before it is called."""

from __future__ import annotations

import _compat_pickle
import io
import pickle
from pathlib import Path
from typing import Any

from imureach.errors import ImureachError

# What numpy's own pickles of arrays, dtypes and scalars need (numpy 1.x and 2.x module names).
_ALLOWED: dict[str, frozenset[str]] = {
    "numpy.core.multiarray": frozenset({"_reconstruct", "scalar"}),
    "numpy._core.multiarray": frozenset({"_reconstruct", "scalar"}),
    "numpy.core.numeric": frozenset({"_frombuffer"}),  # protocol 5
    "numpy._core.numeric": frozenset({"_frombuffer"}),
    "numpy": frozenset({"ndarray", "dtype"}),
    "collections": frozenset({"OrderedDict"}),
    "builtins": frozenset({"dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "bool", "str",
                           "bytes", "bytearray", "slice", "range"}),
    "copyreg": frozenset({"_reconstructor"}),
    "_codecs": frozenset({"encode"}),  # how protocol 2 writes bytes (array buffers among them)
}


class UnsafePickleError(ImureachError, pickle.UnpicklingError):
    """A pickle that asks for something other than data."""


class _DataOnlyUnpickler(pickle.Unpickler):
    def __init__(self, file, where: str) -> None:
        super().__init__(file)
        self.where = where

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names, as protocols 0-2 write them (__builtin__, copy_reg): what pickle itself maps
        module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        if name in _ALLOWED.get(module, ()):
            if module == "copyreg":  # only numpy subclasses may be rebuilt through it
                return _numpy_reconstructor
            return super().find_class(module, name)
        raise UnsafePickleError(
            f"{self.where}: refusing to load {module}.{name}: these files may hold only dicts, lists, numbers, "
            "strings and numpy arrays (the file may be damaged or malicious; nothing in it was run)")

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(f"{self.where}: refusing a persistent reference; these files hold only data")


def _numpy_reconstructor(cls, base, state):
    import numpy as np

    if not (isinstance(cls, type) and issubclass(cls, np.ndarray)):
        raise UnsafePickleError(f"refusing to rebuild {cls!r}: only numpy arrays may be rebuilt")
    import copyreg

    return copyreg._reconstructor(cls, base, state)


def load_data_pickle(path: str | Path) -> Any:
    """Unpickle ``path`` allowing data only; raises UnsafePickleError for anything else."""
    path = Path(path)
    return _DataOnlyUnpickler(io.BytesIO(path.read_bytes()), str(path)).load()
