"""ScenarioNet pickles read with a restricted unpickler: only numpy array reconstruction, builtin containers and
scalars and ``collections`` dicts are allowed (ScenarioNet's own dict subclass is read as ``dict``); anything else is
refused with ``UnsafePickleError`` naming the file and the global, so a downloaded file can never run code."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from retrospect.errors import BadFileError, CorruptFileError


class UnsafePickleError(BadFileError):
    """A pickle asks for a global outside the allow-list; it was not loaded."""






_ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {}


def _allowed_globals() -> dict[tuple[str, str], Any]:
    if _ALLOWED_GLOBALS:
        return _ALLOWED_GLOBALS
    import builtins
    import codecs
    import collections

    table: dict[tuple[str, str], Any] = {}
    # numpy array / scalar reconstruction, under both numpy 1 and numpy 2 module names
    try:
        from numpy._core.multiarray import _reconstruct, scalar  # numpy >= 2
        from numpy._core.numeric import _frombuffer
    except ImportError:  # numpy 1.x
        from numpy.core.multiarray import _reconstruct, scalar  # type: ignore[no-redef]
        from numpy.core.numeric import _frombuffer  # type: ignore[no-redef]
    for mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
        table[(mod, "_reconstruct")] = _reconstruct
        table[(mod, "scalar")] = scalar
    for mod in ("numpy.core.numeric", "numpy._core.numeric"):
        table[(mod, "_frombuffer")] = _frombuffer
    table[("numpy", "ndarray")] = np.ndarray
    table[("numpy", "dtype")] = np.dtype
    for name in ("dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "str", "bytes",
                 "bytearray", "bool"):
        table[("builtins", name)] = getattr(builtins, name)
    table[("collections", "OrderedDict")] = collections.OrderedDict
    table[("collections", "defaultdict")] = collections.defaultdict
    table[("_codecs", "encode")] = codecs.encode  # protocol-2 pickles of bytes
    # ScenarioNet's ScenarioDescription is a plain dict subclass: read it as a dict, without importing metadrive.
    table[("metadrive.scenario.scenario_description", "ScenarioDescription")] = dict
    table[("scenarionet.common_utils", "ScenarioDescription")] = dict
    _ALLOWED_GLOBALS.update(table)
    return _ALLOWED_GLOBALS


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler whose ``find_class`` allows only numpy arrays, builtin containers and ScenarioNet's dict class."""

    def __init__(self, file, path: Path) -> None:
        super().__init__(file)
        self.path = path

    def find_class(self, module: str, name: str) -> Any:
        allowed = _allowed_globals()
        if (module, name) in allowed:
            return allowed[(module, name)]
        # numpy dtype classes (numpy >= 1.25 pickles some dtypes as numpy.dtypes.<X>DType)
        if module == "numpy.dtypes" and name.endswith("DType"):
            import numpy.dtypes

            return getattr(numpy.dtypes, name)
        raise UnsafePickleError(
            f"{self.path}: the pickle asks for global {module}.{name}, which is not on the allow-list "
            "(numpy arrays, builtin containers, ScenarioDescription); refusing to load it. Only load ScenarioNet "
            "files from trusted sources; if this global is harmless, extend the allow-list in "
            "retrospect.data.sources.scenarionet.pickles"
        )


def load_scenario_pickle(path: Path) -> dict:
    """Read one ScenarioNet pickle safely; a truncated/corrupt file or a refused global is a named error."""
    try:
        with open(path, "rb") as fh:
            obj = RestrictedUnpickler(fh, path).load()
    except UnsafePickleError:
        raise
    except FileNotFoundError as e:
        raise BadFileError(f"{path}: file not found") from e
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError,
            OverflowError, MemoryError) as e:
        raise CorruptFileError(
            f"{path}: not a readable ScenarioNet pickle ({type(e).__name__}: {e}); the file is truncated or "
            "corrupt: re-download or re-convert it"
        ) from e
    if not isinstance(obj, dict):
        raise BadFileError(f"{path}: top-level object is {type(obj).__name__}, expected a ScenarioDescription dict")
    return obj
