"""Reading the files of the real-data sources: folders, fingerprints, tables with their schema checked, and strict
conversion of stored values (numbers, boolean masks), each failure a named error that names the file and key."""

from __future__ import annotations

import hashlib
import zlib
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from retrospect.errors import BadRecordError, CorruptFileError, DataSourceError, EmptyFileError, MissingColumnError

#: What reading a (possibly gzipped) CSV with pandas raises on a truncated, corrupt or mis-encoded file.
CSV_READ_ERRORS: tuple[type[BaseException], ...] = (
    EOFError,
    OSError,
    zlib.error,
    UnicodeDecodeError,
    pd.errors.ParserError,
    pd.errors.EmptyDataError,
)


def existing_folder(path: str, error: Callable[[Path], DataSourceError]) -> Path:
    """``path`` expanded and resolved; ``error(resolved)`` is raised when it is not a folder."""
    folder = Path(path).expanduser().resolve()
    if not folder.is_dir():
        raise error(folder)
    return folder


def file_signature(path: Path) -> dict:
    """What identifies a file's content for a cache key without reading it: path, size, modification time."""
    st = path.stat()
    return {"path": str(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def content_signature(path: Path) -> dict:
    """What identifies a file's content for a cache key by reading it: name, size, SHA-256. For data sets of a few
    GB at most (hashing runs at ~1 GB/s): unlike modification times it survives a copy of the data, which would
    otherwise rebuild the cache."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return {"name": path.name, "size": path.stat().st_size, "sha256": h.hexdigest()}


def files_digest(files: Iterable[Path]) -> str:
    """One hash of the names, sizes and modification times of many files (splits of ~10^5 files)."""
    h = hashlib.sha256()
    for p in files:
        st = p.stat()
        h.update(f"{p.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def natural_key(name: str) -> tuple[int, int, str]:
    """Sort key that puts digit strings in numeric order ("2" before "10"), then the others by text."""
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def read_csv_table(path: Path, columns: Sequence[str], schema: str, dtype: dict[str, Any] | None = None,
                   hint: str = "") -> pd.DataFrame:  # fmt: skip
    """A CSV file (plain or gzipped) with every column of ``schema``'s ``columns`` and at least one row.

    Row i of the frame is line i + 2 of the file (blank lines are kept), so errors can cite the line. A file that
    cannot be parsed is a ``CorruptFileError``, one without a column a ``MissingColumnError``, one with a header
    but no rows an ``EmptyFileError``; each message names the file and ends with ``hint`` (what to do).
    """
    tail = f"; {hint}" if hint else ""
    try:
        df = pd.read_csv(path, dtype=dtype, skip_blank_lines=False)
    except CSV_READ_ERRORS as e:
        raise CorruptFileError(
            f"{path}: cannot be read as a CSV file of the {schema} schema ({type(e).__name__}: {e}); the file is "
            f"probably truncated or corrupt{tail}"
        ) from e
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise MissingColumnError(
            f"{path}: missing column(s) {missing} of the {schema} schema {list(columns)} (found {list(df.columns)}); "
            f"this is not a file of that schema or its header is damaged{tail}"
        )
    if df.empty:
        raise EmptyFileError(f"{path}: has the {schema} header but no rows; the file is truncated{tail}")
    return df


def numeric_column(df: pd.DataFrame, column: str) -> np.ndarray:
    """A column as float64 (N,); text that is not a number becomes NaN (flagged as a missing value by callers)."""
    col = df[column] if pd.api.types.is_numeric_dtype(df[column]) else pd.to_numeric(df[column], errors="coerce")
    return col.to_numpy(np.float64)


def numeric_array(value: Any, where: str) -> np.ndarray:
    """``value`` (an array or nested list of numbers) as float64; anything else (text, None, objects) is a
    ``BadRecordError`` naming ``where`` (file and key), reason ``not_numeric``. Numbers stored as text are refused
    too: they mean the file was not written by a converter of the schema."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as e:  # ragged nested lists
        raise BadRecordError(f"{where} is not a numeric array ({e})", "not_numeric") from e
    if arr.dtype.kind not in "iuf":
        example = arr.reshape(-1)[:1].tolist()
        raise BadRecordError(
            f"{where} is not numeric (holds {arr.dtype} values such as {example!r}); the file is damaged or was not "
            "written by a converter of this schema",
            "not_numeric",
        )
    return arr.astype(np.float64)


def boolean_mask(value: Any, where: str) -> np.ndarray:
    """``value`` as a bool array: booleans, or integers/floats that are all 0 or 1; anything else (text, other
    numbers) is a ``BadRecordError`` naming ``where``, reason ``mask_not_boolean`` (``bool("False")`` is True)."""
    arr = np.asarray(value)
    if arr.dtype.kind == "b":
        return arr
    if arr.dtype.kind in "iuf" and np.isin(arr, (0, 1)).all():
        return arr.astype(bool)
    example = arr.reshape(-1)[:3].tolist()
    raise BadRecordError(
        f"{where} is not a boolean mask (holds {arr.dtype} values such as {example!r}); expected True/False or 0/1",
        "mask_not_boolean",
    )
