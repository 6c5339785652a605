"""The one place where public inputs are checked and coerced.

Every public function validates its arguments here before touching them, so errors name the
function and the argument: ``"gp3p: points_world must have shape (3,3), got (2,3)"``.
Arrays come back as C-contiguous float64 (the native core's only dtype), without a copy when
they already are.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import math
import os
import stat
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "as_ndarray",
    "as_array",
    "as_float_array",
    "as_index_array",
    "check_choice",
    "check_finite",
    "check_options_type",
    "check_positive",
    "check_same_length",
    "finite_result",
    "fmt_shape",
    "check_input_file",
    "parse_float",
    "parse_image_side",
    "read_input_file",
    "read_input_text",
    "unit_vectors",
]


def fmt_shape(shape: Sequence[int | None | str]) -> str:
    """Render a shape like ``(N,3)`` or ``(3,)``; ``None`` entries render as ``N``."""
    parts = ["N" if s is None else str(s) for s in shape]
    return "(" + ",".join(parts) + ("," if len(parts) == 1 else "") + ")"


def _shape_ok(shape: tuple[int, ...], expected: Sequence[int | None | str]) -> bool:
    if len(shape) != len(expected):
        return False
    return all(e is None or isinstance(e, str) or s == e for s, e in zip(shape, expected))


def as_ndarray(func: str, name: str, value: ArrayLike) -> NDArray[Any]:
    """``np.asarray(value)`` with its dtype kept; TypeError for text or None, ValueError for what
    NumPy cannot make an array of (ragged lists and the like). The caller checks the dtype."""
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{func}: {name} must be a numeric array, got {type(value).__name__}")
    try:
        return np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{func}: {name} is not a valid numeric array ({exc})") from None


def as_float_array(
    func: str,
    name: str,
    value: ArrayLike,
    shape: Sequence[int | None | str] | Iterable[Sequence[int | None | str]] | None = None,
    *,
    finite: bool = True,
    min_rows: int | None = None,
) -> NDArray[np.float64]:
    """Coerce ``value`` to a C-contiguous float64 array and check its shape.

    Args:
        func, name: used in error messages.
        shape: expected shape, ``None`` entries (or names) match any size; or a list of
            alternative shapes.
        finite: reject NaN and inf, naming the first bad row.
        min_rows: minimum size of the first axis.
    """
    arr = as_ndarray(func, name, value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise TypeError(f"{func}: {name} must be a numeric array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise TypeError(f"{func}: {name} must be real, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if shape is not None:
        alternatives = [shape] if not shape or not isinstance(next(iter(shape)), (tuple, list)) else list(shape)  # type: ignore[arg-type]
        if not any(_shape_ok(arr.shape, alt) for alt in alternatives):
            want = " or ".join(fmt_shape(a) for a in alternatives)
            raise ValueError(f"{func}: {name} must have shape {want}, got {fmt_shape(arr.shape)}")
    if min_rows is not None and (arr.ndim == 0 or arr.shape[0] < min_rows):
        got = arr.shape[0] if arr.ndim else 0
        raise ValueError(f"{func}: {name} needs at least {min_rows} rows, got {got}")
    if finite:
        check_finite(func, name, arr)
    return arr


as_array = as_float_array


def check_finite(func: str, name: str, arr: NDArray[Any]) -> None:
    """Raise ValueError naming the first row of ``arr`` that holds NaN or inf."""
    if arr.size and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = f"row {bad[0]}" if arr.ndim > 1 else f"index {bad[0]}"
        if arr.ndim > 2:
            where = "index " + str(tuple(int(b) for b in bad[:-1]))
        raise ValueError(f"{func}: {name} must be finite, got NaN or inf at {where}")


def as_index_array(func: str, name: str, value: ArrayLike, n: int | None = None) -> NDArray[np.int64]:
    """Coerce to a 1-D int64 array; values must be integers (and in ``[0, n)`` if given)."""
    arr = np.asarray(value)
    if arr.ndim != 1:
        raise ValueError(f"{func}: {name} must have shape (N,), got {fmt_shape(arr.shape)}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise TypeError(f"{func}: {name} must hold integers, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr.size and arr.min() < 0:
        raise ValueError(f"{func}: {name} must be non-negative, got {int(arr.min())} at index {int(np.argmin(arr))}")
    if n is not None and arr.size and arr.max() >= n:
        raise ValueError(f"{func}: {name} must be < {n}, got {int(arr.max())} at index {int(np.argmax(arr))}")
    return arr


def check_same_length(func: str, **arrays: NDArray[Any]) -> int:
    """All arrays share their first dimension; returns it."""
    names = list(arrays)
    n0 = arrays[names[0]].shape[0]
    for nm in names[1:]:
        if arrays[nm].shape[0] != n0:
            raise ValueError(
                f"{func}: {names[0]} and {nm} must have the same length, got {n0} and {arrays[nm].shape[0]}"
            )
    return n0


def check_positive(func: str, name: str, value: float, *, allow_zero: bool = False) -> float:
    """A finite positive (or non-negative) real number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{func}: {name} must be a number, got {type(value).__name__}")
    v = float(value)
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        want = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{func}: {name} must be finite and {want}, got {value!r}")
    return v


def check_choice(func: str, name: str, value: str, choices: Iterable[str]) -> str:
    """An option string from a fixed set; the error lists the choices."""
    choices = list(choices)
    if value not in choices:
        raise ValueError(f"{func}: {name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_options(obj: Any) -> None:
    """Run in ``__post_init__`` of frozen option dataclasses: numbers must be finite."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{type(obj).__name__}: {f.name} must be finite, got {v!r}")


def check_options_type(func: str, options: Any, cls: type, name: str = "options") -> Any:
    """``options`` if it is a ``cls``, ``cls()`` (the defaults) for None, else TypeError naming
    ``func`` and the argument: ``"calibrate: options must be a CalibrationOptions, got dict"``."""
    if options is None:
        return cls()
    if not isinstance(options, cls):
        article = "an" if cls.__name__[:1] in "AEIOU" else "a"
        raise TypeError(f"{func}: {name} must be {article} {cls.__name__}, got {type(options).__name__}")
    return options


def resolve_threads(func: str, name: str, value: Any) -> int:
    """A ``threads`` option as a count: None means every core this process may run on."""
    if value is None:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # not on Linux
            return max(1, os.cpu_count() or 1)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{func}: {name} must be a positive integer or None (all cores), got {value!r}")
    return int(value)


def _where(bad: NDArray[Any]) -> str:
    return f"row {bad[0]}" if len(bad) == 1 else "index " + str(tuple(int(b) for b in bad))


def unit_vectors(func: str, name: str, v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vectors (...,3) scaled to unit length without overflow or underflow.

    Each vector is divided by its largest absolute component before its norm is taken, so
    lengths from 1e-320 to 1e308 give exact unit vectors (a plain norm squares them to 0 or
    inf). Only an all-zero vector is refused: ``ValueError`` naming its row.
    """
    scale = np.max(np.abs(v), axis=-1, keepdims=True)
    zero = scale[..., 0] == 0
    if zero.any():
        raise ValueError(f"{func}: {name} must be non-zero, got a zero vector at {_where(np.argwhere(zero)[0])}")
    w = v / scale
    return w / np.linalg.norm(w, axis=-1, keepdims=True)


def finite_result(func: str, what: str, arr: NDArray[np.float64], hint: str) -> NDArray[np.float64]:
    """Refuse a result that overflowed from finite inputs, with a message saying which input was too large."""
    if arr.size and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0][:-1] if arr.ndim > 1 else np.argwhere(~np.isfinite(arr))[0]
        where = _where(bad) if len(bad) else "the input"
        raise ValueError(f"{func}: {what} overflows the float64 range at {where}; {hint}")
    return arr


#: the most a text input file (corners, a camera model, another tool's files) may hold: refused before reading
MAX_TEXT_BYTES = 1 << 30
#: the largest image side a corner set or a file may name (a larger one is a typo or a unit mix-up)
MAX_IMAGE_SIDE = 1 << 20


def _refuse_kind(func: str, path, st: os.stat_result, max_bytes: int | None) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not stat.S_ISREG(st.st_mode):
        raise OSError(errno.EINVAL, f"{func}: not a regular file (a pipe, a socket or a device)", str(path))
    if max_bytes is not None and st.st_size > max_bytes:
        raise ValueError(f"{func}: {path} is {st.st_size} bytes, more than the {max_bytes} such a file can be")


def check_input_file(func: str, path: str | os.PathLike[str], *, max_bytes: int | None = None) -> None:
    """Refuse, before any work, a path that :func:`read_input_file` would refuse (a missing
    file, a folder, a pipe, a device, a file larger than ``max_bytes``), with its errors."""
    _refuse_kind(func, path, os.stat(path), max_bytes)  # FileNotFoundError, PermissionError as they are


def read_input_file(func: str, path: str | os.PathLike[str], *, max_bytes: int | None = None) -> bytes:
    """The bytes of an input file, refusing what would hang or exhaust memory.

    A named pipe blocks ``open`` until a writer comes and a device (``/dev/zero``) reads
    forever: both were a hang. The file is opened without blocking and what was opened is
    checked (``fstat`` of the descriptor, not a look at the name before opening it: a name
    swapped for a pipe in between was read). Raises FileNotFoundError (no such path),
    IsADirectoryError, or OSError ``"<func>: not a regular file (a pipe, a socket or a
    device)"`` with the path as ``filename``; ValueError when the file is larger than ``max_bytes``.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:  # a socket cannot be opened (ENXIO): refuse it as the other kinds
        if exc.errno != errno.ENXIO:
            raise
        raise OSError(errno.EINVAL, f"{func}: not a regular file (a pipe, a socket or a device)", str(path)) from None
    try:
        _refuse_kind(func, path, os.fstat(fd), max_bytes)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read()
    finally:
        os.close(fd)


def read_input_text(func: str, path: str | os.PathLike[str], *, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The text of an input file (:func:`read_input_file`), UTF-8: ValueError naming ``func``
    and the file when it is empty, or not UTF-8 (where the first bad byte is)."""
    raw = read_input_file(func, path, max_bytes=max_bytes)
    if not raw.strip():
        raise ValueError(f"{func}: {path} is empty")
    try:
        return raw.decode("utf-8-sig")  # a byte-order mark some editors write is not content
    except UnicodeDecodeError as exc:
        raise ValueError(f"{func}: {path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None


def read_input_json(func: str, path: str | os.PathLike[str], *, max_bytes: int = MAX_TEXT_BYTES,
                    parse_constant=None):
    """The JSON document of an input file (:func:`read_input_text`): ValueError naming ``func``
    and the file when it is not valid JSON (the parser's message and line) or nested too
    deeply to parse; ``parse_constant`` as :func:`json.loads` (e.g. to refuse NaN)."""
    text = read_input_text(func, path, max_bytes=max_bytes)
    try:
        return json.loads(text, parse_constant=parse_constant)
    except RecursionError:
        raise ValueError(f"{func}: {path} is nested too deeply to parse") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{func}: {path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None


def parse_float(func: str, where: str, text: str) -> float:
    """A finite number written in a file: ValueError naming ``where`` for text that is not a
    number and for one that overflows (``1e999``) or is NaN."""
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{func}: {where} must be a number, got {str(text)[:40]!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{func}: {where} must be a finite number, got {str(text)[:40]!r}")
    return x


def parse_image_side(func: str, where: str, value: Any) -> int:
    """An image width or height written in a file (text or a number): a whole number from 1 to
    :data:`MAX_IMAGE_SIDE`, else ValueError naming ``where``."""
    try:
        n = int(value) if isinstance(value, str) else value
    except ValueError:
        n = None
    if isinstance(n, float) and n.is_integer():
        n = int(n)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 < n <= MAX_IMAGE_SIDE:
        raise ValueError(f"{func}: {where} must be a whole number of pixels from 1 to {MAX_IMAGE_SIDE}, "
                         f"got {str(value)[:40]!r}")
    return int(n)
