"""The one place where files are written: to a temporary name beside the target, flushed to
disk, then renamed over it, so a crash never leaves half a file (DESIGN.md). A folder of
files likewise: written in a temporary folder beside the target, then renamed to it."""

from __future__ import annotations

import io
import os
import shutil
import tempfile
import uuid
from pathlib import Path, PurePosixPath
from typing import Mapping


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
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


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory descriptors
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_folder_atomic(path: str | os.PathLike[str], files: Mapping[str, bytes | str]) -> Path:
    """Write a folder of files that exists complete or not at all; returns its path.

    The files (relative POSIX names, sub-folders allowed, no ``..``) are written and flushed in
    a temporary folder beside ``path``, which is then renamed to ``path``. A folder already at
    ``path`` is renamed aside first and removed once the new one is in place, so a reader sees
    the old folder, for a moment none, or the new one: never a mix. The folders get the user's
    umask (a temporary folder alone would be private). The temporary names start with
    ``.<name>.`` and end in ``.tmp`` / ``.old``: what a crash leaves behind is easy to find.

    Raises:
        ValueError: a file name that is empty, absolute or climbs out with ``..``.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    names = {}
    for name in files:
        rel = PurePosixPath(name)
        if not rel.parts or rel.is_absolute() or ".." in rel.parts:
            raise ValueError(f"write_folder_atomic: file names must be relative and stay inside, got {name!r}")
        names[name] = rel
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}.", suffix=".tmp"))
    old = None
    try:
        mode = 0o777 & ~_umask()
        os.chmod(tmp, mode)
        for name, rel in names.items():
            data = files[name]
            target = tmp.joinpath(*rel.parts)
            if not target.parent.exists():
                target.parent.mkdir(mode=mode, parents=True)
            with open(target, "wb") as f:
                f.write(data.encode() if isinstance(data, str) else data)
                f.flush()
                os.fsync(f.fileno())
        _fsync_dir(tmp)
        if path.exists() or path.is_symlink():
            old = parent / f".{path.name}.{uuid.uuid4().hex[:12]}.old"
            os.rename(path, old)
        os.rename(tmp, path)
        _fsync_dir(parent)
    except BaseException:
        if old is not None and old.exists() and not path.exists():
            os.rename(old, path)  # put the previous folder back
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return path
