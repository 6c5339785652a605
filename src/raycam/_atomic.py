"""The one place where files and output folders are written, so a crash never leaves half of one.

Files: :func:`write_atomic` writes to a temporary name beside the target, flushes it to disk
and renames it over the target (``os.replace``, atomic on POSIX).

Folders: :func:`output_folder` stages a whole output folder beside the target (holding the
target's previous files as hard links, so unrelated files survive) and swaps it in at the end,
atomically on Linux (``renameat2(RENAME_EXCHANGE)``; elsewhere two renames, with the previous
folder restored by the next run should a crash fall between them). The folder after a run is
therefore either exactly what it was before, or the previous files plus everything the run
wrote, never a mix of two runs.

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
from pathlib import Path
from typing import Iterator

__all__ = ["check_output_folder", "output_folder", "save_figure_atomic", "sweep_temporaries", "write_atomic"]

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
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; a file gets the user's umask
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
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(stage, 0o777 & ~umask)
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
