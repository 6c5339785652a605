"""The one place where files and output folders are written, so a crash never leaves half of one.

Files: :func:`write_atomic` writes to a temporary name beside the target, flushes it to disk
and renames it over the target (``os.replace``, atomic on POSIX).

Folders: :func:`output_folder` stages a whole output folder beside the target (holding the
target's previous files as hard links, so unrelated files survive) and swaps it in at the end,
atomically on Linux (``renameat2(RENAME_EXCHANGE)``; elsewhere two renames, with the previous
folder restored by the next run should a crash fall between them). The folder after a run is
therefore either exactly what it was before, or the previous files plus everything the run
wrote, never a mix of two runs. :func:`atomic_directory` (and :func:`write_folder_atomic` on
it) instead builds a folder from nothing and replaces the previous one whole: the fleet's
per-camera folders and the experiments' report, whose previous files must not survive.

Temporary names carry the writer's process id (``.<name>.tmp-<pid>-<random>``); a ``kill -9``
cannot clean up after itself, so every later write to the same target first removes the
temporaries of processes that no longer exist.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import io
import os
import re
import shutil
import tempfile
import uuid
from pathlib import Path, PurePosixPath
from typing import Iterator, Mapping

__all__ = ["atomic_directory", "check_output_folder", "output_folder", "save_figure_atomic", "sweep_temporaries",
           "write_atomic", "write_folder_atomic"]

_TMP = ".tmp-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def sweep_temporaries(parent: Path, name: str, *, pattern: str | None = None) -> None:
    """Remove ``.<target>.tmp-<pid>-*`` left in ``parent`` by processes that no longer run.

    The target is ``name``, or every name matching the regular expression ``pattern``.
    """
    rx = re.compile(pattern if pattern is not None else re.escape(name))
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return
    for e in entries:
        m = re.fullmatch(r"\.(.+)" + re.escape(_TMP) + r"(\d+)-.*", e.name)
        if m is None or not rx.fullmatch(m.group(1)) or _alive(int(m.group(2))):
            continue
        try:
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path, ignore_errors=True)
            else:
                os.unlink(e.path)
        except OSError:
            pass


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


def _tmp_prefix(path: Path) -> str:
    return f".{path.name}{_TMP}{os.getpid()}-"


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    parent = path.parent if str(path.parent) else Path(".")
    sweep_temporaries(parent, path.name)
    fd, tmp = tempfile.mkstemp(dir=parent, prefix=_tmp_prefix(path), suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a file gets the user's umask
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


def check_output_folder(option: str, path: str | os.PathLike[str]) -> Path:
    """Check, before any work, that ``path`` can become an output folder.

    Raises:
        NotADirectoryError: ``path`` or one of its parents is an existing file.
        ValueError: ``path`` is an existing folder holding subfolders (not an output folder
            of raycam: it would not be replaced whole).
        PermissionError: the folder that would hold it is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{option} {path} is an existing file, not a folder")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(f"{option} {path} is under {parent}, which is a file")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise PermissionError(f"{option} {path}: cannot write in {parent}")
            break
    if path.is_dir():
        sub = [e.name for e in os.scandir(path) if e.is_dir(follow_symlinks=False)]
        if sub:
            raise ValueError(f"{option} {path} holds folders ({', '.join(sorted(sub)[:3])}); an output folder "
                             "holds only files: choose a new or empty folder")
    return path


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths with renameat2(RENAME_EXCHANGE); False where unsupported."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


def _restore_interrupted_swap(path: Path) -> None:
    """A crash between the two renames of the fallback swap left the previous folder aside."""
    if path.exists():
        return
    prefix = f".{path.name}{_TMP}"
    for e in sorted(os.scandir(path.parent), key=lambda e: e.name):
        if e.name.startswith(prefix) and e.name.endswith(".old"):
            pid = e.name[len(prefix):].split("-", 1)[0]
            if pid.isdigit() and not _alive(int(pid)):
                os.rename(e.path, path)
                return


@contextlib.contextmanager
def output_folder(option: str, path: str | os.PathLike[str]) -> Iterator[Path]:
    """Stage an output folder; on a clean exit it replaces ``path`` whole, on an error it vanishes.

    Write every output into the yielded staging folder (which starts with the previous files of
    ``path`` as hard links, so rewriting one with :func:`write_atomic` leaves the old one
    intact until the swap). The folder gets the user's umask.
    """
    path = check_output_folder(option, path)
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    _restore_interrupted_swap(path)
    sweep_temporaries(parent, path.name)
    stage = Path(tempfile.mkdtemp(dir=parent, prefix=_tmp_prefix(path)))
    try:
        os.chmod(stage, 0o777 & ~_umask())
        if path.is_dir():
            for e in os.scandir(path):
                if e.is_file(follow_symlinks=False):
                    try:
                        os.link(e.path, stage / e.name)
                    except OSError:
                        shutil.copy2(e.path, stage / e.name)
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if not path.exists():
        os.rename(stage, path)
        return
    if _exchange(stage, path):  # stage now holds the previous folder
        shutil.rmtree(stage, ignore_errors=True)
        return
    old = Path(str(stage) + ".old")
    os.rename(path, old)
    os.rename(stage, path)
    shutil.rmtree(old, ignore_errors=True)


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
    as it was. Temporary names are ``.<name>.tmp-<pid>-...`` (``.tmp`` / ``.old``), swept like
    :func:`write_atomic`'s.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    sweep_temporaries(parent, path.name)  # what a killed earlier writer left
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=_tmp_prefix(path), suffix=".tmp"))
    old = None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        for p in sorted(tmp.rglob("*"), reverse=True):  # files, then their folders
            _fsync(p)
        _fsync(tmp)
        if path.exists() or path.is_symlink():
            old = parent / f"{_tmp_prefix(path)}{uuid.uuid4().hex[:12]}.old"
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
