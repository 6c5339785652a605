"""The one place where files are written: to a temporary name beside the target, flushed to
disk, then renamed over it, so a crash never leaves half a file (DESIGN.md). A folder
likewise: built under a temporary name beside the target, then renamed to it."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
import uuid
from pathlib import Path, PurePosixPath
from typing import Iterator, Mapping


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask would, for a moment, for all threads)
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:  # pragma: no cover
        pass
    mask = os.umask(0o022)  # pragma: no cover
    os.umask(mask)  # pragma: no cover
    return mask  # pragma: no cover


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the user's umask
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_figure_atomic(fig, path: str | os.PathLike[str], **savefig_kwargs) -> Path:
    """``fig.savefig`` into memory, then :func:`write_atomic` (format from the file name)."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", **savefig_kwargs)
    return write_atomic(path, buf.getvalue())


def _fsync(path: Path) -> None:
    """Flush a file or a folder (its entries) to disk."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory descriptors
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Build a folder under a temporary name beside ``path``; on success it becomes ``path``.

    Yields the temporary folder (created with the user's umask). When the block ends without an
    exception, everything in it is flushed to disk and the folder is renamed to ``path``: a
    previous ``path`` is moved aside first and removed after, so readers see the old folder,
    for a moment none, or the new one, never half of one (if the last rename fails, the old
    folder is put back). On an exception the temporary folder is removed and ``path`` is left
    as it was. Temporary names start with ``.<name>.`` and end in ``.tmp`` / ``.old``.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}.", suffix=".tmp"))
    old = None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        for p in sorted(tmp.rglob("*"), reverse=True):  # files, then their folders
            _fsync(p)
        _fsync(tmp)
        if path.exists() or path.is_symlink():
            old = parent / f".{path.name}.{uuid.uuid4().hex[:12]}.old"
            os.replace(path, old)
        os.replace(tmp, path)
        _fsync(parent)
    except BaseException:
        if old is not None and old.exists() and not path.exists():
            os.replace(old, path)  # put the previous folder back
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_folder_atomic(path: str | os.PathLike[str], files: Mapping[str, bytes | str]) -> Path:
    """Write a folder of files (name -> bytes, or text as UTF-8) that exists complete or not
    at all (:func:`atomic_directory`); returns its path. Names are relative POSIX paths
    (sub-folders allowed) that stay inside; the folders get the user's umask.

    Raises:
        ValueError: a file name that is empty, absolute or climbs out with ``..``.
    """
    names = {}
    for name in files:
        rel = PurePosixPath(name)
        if not rel.parts or rel.is_absolute() or ".." in rel.parts:
            raise ValueError(f"write_folder_atomic: file names must be relative and stay inside, got {name!r}")
        names[name] = rel
    mode = 0o777 & ~_umask()
    with atomic_directory(path) as tmp:
        for name, rel in names.items():
            data = files[name]
            target = tmp.joinpath(*rel.parts)
            if not target.parent.exists():
                target.parent.mkdir(mode=mode, parents=True)
            target.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(path)
