"""The one place where files and output folders are written, so a crash never leaves half of one.

Files: :func:`write_atomic` writes to a temporary name beside the target, flushes it to disk
and renames it over the target (``os.replace``, atomic on POSIX).

Folders: :func:`atomic_directory` stages a whole output folder beside the target (empty, or
holding the previous files as hard links) and swaps it in at the end, atomically on Linux. The
folder after a run is either exactly what it was before or exactly what the run made, never a
mix of two runs. :func:`write_folder_atomic` writes a folder of files through it, and
:func:`check_output_folder` is the one check of an ``--out`` before any work.

Temporary names carry the writer's process id (``.<name>.tmp-<pid>-<random>``); a ``kill -9``
cannot clean up after itself, so every later write to the same target first removes the
temporaries of processes that no longer exist.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fnmatch
import io
import os
import re
import shutil
import tempfile
from pathlib import Path, PurePosixPath
from typing import Iterator, Mapping, Sequence

__all__ = ["atomic_directory", "check_output_folder", "save_figure_atomic", "sweep_temporaries", "write_atomic",
           "write_folder_atomic"]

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
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path.

    Raises IsADirectoryError when ``path`` is a folder and FileNotFoundError when its folder
    does not exist, both naming ``path`` (they named the temporary file)."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not parent.is_dir():
        raise FileNotFoundError(errno.ENOENT, f"the folder {str(parent)!r} does not exist", str(path))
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


def check_output_folder(out: str | os.PathLike[str], patterns: Sequence[str] | None = None, *,
                        option: str = "--out") -> Path:
    """``out`` as a Path if a command may write its output folder there, else ValueError naming
    the problem; call it before any work (issue 12: one line, exit status 2).

    Args:
        out: the ``--out`` argument (named so in the messages, which the CLI prefixes with
            the command's name).
        patterns: glob patterns of the names the command writes, for a folder that
            :func:`atomic_directory` replaces whole: an existing folder holding any other name is
            someone else's and is refused. None for a folder that keeps its previous files
            (``keep_previous=True``): any content is accepted.
        option: the option's name in the messages.

    Raises:
        ValueError: ``out`` is the working or home folder, an existing file, lies under a file,
            is in a folder that does not exist (the commands make their output folder, never
            its parents, as :func:`raycam.cli._output.check_output_file` for files), is not
            writable, or (with ``patterns``) holds a name no pattern matches.
    """
    path = Path(out)
    if str(out) in ("", ".", "..") or path.resolve() == Path.cwd().resolve() or path.resolve() == Path.home():
        raise ValueError(f"{option} must name a folder of its own, got {str(out)!r}")
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {str(out)!r} exists and is not a folder")
    for anc in path.parents:
        if anc.exists():
            if not anc.is_dir():
                raise ValueError(f"{option} {str(out)!r} lies under {str(anc)!r}, which is not a folder")
            if anc != path.parent:  # the folder is made, never its parents: a typo makes no tree
                raise ValueError(f"{option} {str(out)!r}: the folder {str(path.parent)!r} does not exist; "
                                 "create it first")
            if not os.access(anc, os.W_OK | os.X_OK):
                raise ValueError(f"{option} {str(out)!r}: cannot write in {str(anc)!r}")
            break
    if patterns is not None and path.is_dir():
        other = sorted(p.name for p in path.iterdir() if not any(fnmatch.fnmatch(p.name, pat) for pat in patterns))
        if other:
            raise ValueError(f"{option} {str(out)!r} holds files this command does not write "
                             f"({', '.join(other[:3])}{', ...' if len(other) > 3 else ''}); it would be replaced: "
                             f"choose a new folder")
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
def atomic_directory(path: str | os.PathLike[str], *, keep_previous: bool = False) -> Iterator[Path]:
    """Stage a folder beside ``path``; on a clean exit it replaces ``path`` whole, on an error it
    vanishes and ``path`` is left as it was.

    Yields the staging folder (with the user's umask). It starts empty, or with
    ``keep_previous=True`` holding the previous folder's files as hard links (a command that adds
    to a folder, such as ``reproduce`` run one experiment at a time: rewriting a file with
    :func:`write_atomic` leaves the linked old one intact until the swap). At the end everything
    is flushed to disk and the staging folder is swapped in: atomically on Linux
    (``renameat2(RENAME_EXCHANGE)``), elsewhere by two renames, with the previous folder put back
    by the next run should a crash fall between them. Readers therefore see the old folder or the
    new one, never a mix of two runs. Temporary names are ``.<name>.tmp-<pid>-...``, swept like
    :func:`write_atomic`'s.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    _restore_interrupted_swap(path)
    sweep_temporaries(parent, path.name)  # what a killed earlier writer left
    stage = Path(tempfile.mkdtemp(dir=parent, prefix=_tmp_prefix(path), suffix=".tmp"))
    try:
        os.chmod(stage, 0o777 & ~_umask())
        if keep_previous and path.is_dir():
            shutil.copytree(path, stage, symlinks=True, dirs_exist_ok=True, copy_function=_link_or_copy)
        yield stage
        for p in sorted(stage.rglob("*"), reverse=True):  # files, then their folders
            _fsync(p)
        _fsync(stage)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if not (path.exists() or path.is_symlink()):
        os.rename(stage, path)
    elif _exchange(stage, path):  # stage now holds the previous folder
        shutil.rmtree(stage, ignore_errors=True)
    else:
        old = Path(str(stage)[: -len(".tmp")] + ".old")
        os.rename(path, old)
        try:
            os.rename(stage, path)
        except BaseException:
            os.rename(old, path)  # put the previous folder back
            shutil.rmtree(stage, ignore_errors=True)
            raise
        shutil.rmtree(old, ignore_errors=True)
    _fsync(parent)


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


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
