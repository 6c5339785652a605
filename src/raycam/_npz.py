"""The one place where NPZ archives are read: sizes checked against the data before allocating.

``numpy.load`` trusts an archive: a member's ``.npy`` header declaring a shape of 1e12 elements
allocates for it, and a damaged archive raises whatever the zip, zlib or pickle layers raise
(``BadZipFile``, ``zlib.error``, ``EOFError``, ``KeyError``, ...). :func:`read_npz` parses each
member's header itself, checks that the bytes it declares are the bytes the member holds (and
that a compressed member cannot inflate beyond what deflate allows), refuses object arrays,
and turns every failure into a ``ValueError`` naming the file and the member.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
import zlib
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

__all__ = ["arrays_digest", "read_npz"]

_DEFLATE_MAX_RATIO = 1032  # the most a deflate stream can expand (zlib's technical bound)


class _Bad(ValueError):
    pass


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> NDArray[Any]:
    if info.compress_type != zipfile.ZIP_STORED and info.file_size > _DEFLATE_MAX_RATIO * info.compress_size + 1024:
        raise _Bad(f"declares {info.file_size} bytes from {info.compress_size} compressed: not a deflate stream")
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise _Bad(f"unsupported .npy version {version}")
        if dtype.hasobject:
            raise _Bad("holds Python objects (pickles are never loaded)")
        if any(int(s) < 0 for s in shape):
            raise _Bad(f"declares a negative shape {shape}")
        count = 1
        for s in shape:
            count *= int(s)
        nbytes = count * dtype.itemsize
        payload = info.file_size - f.tell()
        if nbytes != payload:
            raise _Bad(f"declares shape {tuple(shape)} of {dtype} ({nbytes} bytes) but holds {payload} bytes")
        raw = f.read(nbytes)
        if len(raw) != nbytes:
            raise _Bad(f"is truncated ({len(raw)} of {nbytes} bytes)")
    arr = np.frombuffer(raw, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C")


def read_npz(func: str, what: str, data: bytes) -> dict[str, NDArray[Any]]:
    """The arrays of an NPZ archive held in ``data`` (bytes), name -> read-only array.

    Raises:
        ValueError: the bytes are not a well-formed NPZ archive of plain arrays (the message
            names ``func``, ``what`` and the offending member).
    """
    out: dict[str, NDArray[Any]] = {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            infos = zf.infolist()
            for info in infos:
                name = info.filename
                if not name.endswith(".npy"):
                    raise _Bad(f"member {name!r} is not an .npy array")
                key = name[:-4]
                if key in out:
                    raise _Bad(f"member {name!r} appears twice")
                try:
                    out[key] = _member(zf, info)
                except _Bad as exc:
                    raise _Bad(f"member {name!r} {exc}") from None
    except _Bad as exc:
        raise ValueError(f"{func}: {what} is corrupted: {exc}") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, KeyError, IndexError,
            OverflowError, ValueError, TypeError, NotImplementedError, RuntimeError, UnicodeDecodeError,
            OSError, SyntaxError, MemoryError) as exc:
        # the damage surfaces wherever the zip, zlib or .npy-header parser trips over it
        raise ValueError(f"{func}: {what} is not a readable NPZ archive ({type(exc).__name__}: {exc})") from None
    return out


def arrays_digest(arrays: Mapping[str, NDArray[Any]]) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of ``arrays`` (sorted by name)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()
