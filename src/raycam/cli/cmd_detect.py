"""Detect a calibration board in images and write the corners file (raycam-corners JSON).

Boards: chessboard:COLSxROWS:SQUARE (inner corners), charuco:COLSxROWS:SQUARE:MARKER:DICT
(squares), circles:COLSxROWS:SPACING, acircles:COLSxROWS:SPACING; lengths in mm unless
suffixed cm or m. Prints, per image, the number of corners or why the board was not found.
Images where it was not found are left out of the file. Quote a glob to let raycam expand it.

SYNOPSIS
    $ raycam detect --board chessboard:12x13:30mm Image*.tif --out corners.json
    $ raycam detect --board charuco:11x8:20mm:15mm:DICT_5X5_100 'shots/*.png' --out corners.json
"""

from __future__ import annotations

import argparse
import glob
import re
import sys
from pathlib import Path

NAME = "detect"
HELP = "detect a chessboard / ChArUco / circle grid in images -> corners.json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files or quoted globs")
    p.add_argument("--board", required=True, metavar="SPEC", help="e.g. chessboard:9x6:25mm")
    p.add_argument("--out", required=True, metavar="FILE", help="the corners file to write (JSON)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no per-image lines")


def _natural_key(name: str) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def expand_images(patterns: list[str]) -> list[Path]:
    """Files named or matched by the patterns, in order (a glob's matches in natural order:
    Image2 before Image10), each once (a file named again, e.g. by a glob and by name, is
    dropped). Two files of one name in different folders are refused before any work: each
    image is known by its file name (a view in the corners file, an undistorted image in
    ``--out``); they were refused after the detection, or written over one another."""
    out = _expand(patterns)
    unique = list(dict.fromkeys(out))  # the same path twice: once
    seen: dict[str, Path] = {}
    for p in unique:
        if p.name in seen:
            raise ValueError(f"IMAGE: {seen[p.name]} and {p} have the same file name {p.name!r}; each image is "
                             "known by its file name: rename one, or run once per folder")
        seen[p.name] = p
    return unique


def _expand(patterns: list[str]) -> list[Path]:
    out: list[Path] = []
    for pat in patterns:
        if any(ch in pat for ch in "*?["):
            # regular files only: a pipe (it would block the reader) or a folder matched is no image
            hits = sorted((h for h in glob.glob(pat) if Path(h).is_file()), key=_natural_key)
            if not hits:
                raise ValueError(f"no image matches {pat!r}")
            out.extend(Path(h) for h in hits)
        elif not Path(pat).is_file():  # refused before any work, not one unreadable image among many
            raise FileNotFoundError(2, "No such file" if not Path(pat).exists() else "Not a file", pat)
        else:
            out.append(Path(pat))
    return out


def run(args: argparse.Namespace) -> int:
    from ..capture.boards import detect_corners, parse_board
    from ..io.corners import save_corners
    from ._output import check_output_file

    board = parse_board(args.board)
    check_output_file(args.out)  # before any work
    images = expand_images(args.images)
    corners, report = detect_corners(images, board, names=[p.name for p in images], progress=not args.quiet)
    if not args.quiet:
        for r in report:
            print(r)
    save_corners(args.out, corners)
    n_found = sum(r.found for r in report)
    print(f"{board.spec}: found in {n_found} of {len(report)} images, {corners.n_corners} corners -> {args.out}",
          file=sys.stderr if args.quiet else sys.stdout)
    return 0
