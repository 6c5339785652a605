"""The output folder of a CLI command, checked before any work (issue 12: one line, exit 2).

A command builds its folder under a temporary name and renames it over ``--out`` at the end
(:func:`raycam._atomic.atomic_directory`), which replaces a previous run's folder. A folder
holding anything the command does not write (``--out .``, a data folder) is never replaced.
"""

from __future__ import annotations

import fnmatch
import os
from pathlib import Path
from typing import Sequence

__all__ = ["check_output_folder"]


def check_output_folder(command: str, out: str | os.PathLike[str], patterns: Sequence[str]) -> Path:
    """``out`` as a Path if the command may (re)place it, else ValueError naming the problem.

    Args:
        command: the command's name, for the message.
        out: the ``--out`` argument.
        patterns: glob patterns of the names the command writes in the folder.

    Raises:
        ValueError: ``out`` is an existing file, lies under a file, is not writable, or is an
            existing folder that holds a name no pattern matches (it is someone else's).
    """
    path = Path(out)
    if str(out) in ("", ".", "..") or path.resolve() == Path.cwd().resolve() or path.resolve() == Path.home():
        raise ValueError(f"{command}: --out must name a folder of its own (it is replaced), got {str(out)!r}")
    if path.exists() and not path.is_dir():
        raise ValueError(f"{command}: --out {str(out)!r} exists and is not a folder")
    parent = path.parent
    for anc in (parent, *parent.parents):
        if anc.exists():
            if not anc.is_dir():
                raise ValueError(f"{command}: --out {str(out)!r} lies under {str(anc)!r}, which is not a folder")
            if not os.access(anc, os.W_OK | os.X_OK):
                raise ValueError(f"{command}: --out {str(out)!r}: cannot write in {str(anc)!r}")
            break
    if path.is_dir():
        other = sorted(p.name for p in path.iterdir() if not any(fnmatch.fnmatch(p.name, pat) for pat in patterns))
        if other:
            raise ValueError(f"{command}: --out {str(out)!r} holds files this command does not write "
                             f"({', '.join(other[:3])}{', ...' if len(other) > 3 else ''}); it would be replaced: "
                             f"choose a new folder")
    return path
