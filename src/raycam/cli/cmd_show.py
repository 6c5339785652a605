"""Draw a figure of a calibration: corner coverage, residuals, board poses.

DIR is a calibration output folder (camera.json, report.json; corners.json is also used
when present). WHAT is one of: coverage (each view's corners and board outline over the
image), residuals (residual vectors over the image), residuals-per-image (RMS and max per
image; --view NAME for one image's), poses (the boards and a fan of rays in the camera
frame, 3D), or all. PNG by default,
written to DIR/<what>.png unless --out.

SYNOPSIS
    $ raycam show residuals out/
    $ raycam show residuals out/ --view Image7.tif --out image7.png
    $ raycam show all out/ --out-dir figures/
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "show"
HELP = "figures of a calibration: coverage, residuals (over the image, per image), poses in 3D"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..viz.calib_figures import FIGURES

    p.add_argument("what", choices=list(FIGURES) + ["all"])
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--out", metavar="FILE", help="the image file (one figure); the suffix sets the format")
    p.add_argument("--out-dir", metavar="DIR", help="where to write (default DIR)")
    p.add_argument("--view", metavar="NAME", help="residuals: only this image's corners")


def run(args: argparse.Namespace) -> int:
    from ..viz.calib_data import load_calibration_dir
    from ..viz.calib_figures import FIGURES, draw

    data = load_calibration_dir(args.dir)
    for w in data.warnings:
        print(f"warning: {w}")
    names = list(FIGURES) if args.what == "all" else [args.what]
    if args.out and len(names) > 1:
        raise ValueError("--out names one file; use --out-dir with 'all'")
    folder = Path(args.out_dir or args.dir)
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = Path(args.out) if args.out else folder / f"{name}.png"
        try:
            print(draw(name, data, path, view=args.view if name == "residuals" else None))
        except ValueError as exc:
            if args.what != "all":
                raise
            print(f"{name}: skipped ({exc})")
    return 0
