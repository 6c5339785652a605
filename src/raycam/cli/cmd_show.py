"""Draw a figure of a calibration: corner coverage, residuals, board poses, ray uncertainty.

DIR is a calibration output folder (camera.json, report.json; corners.json is also used
when present). WHAT is one of: coverage (each view's corners and board outline over the
image), residuals (residual vectors over the image; --view NAME for one image's),
residuals-per-image (RMS and max per image), poses (the boards and a fan of rays in the camera
frame, 3D), uncertainty (each pixel's ray-direction standard deviation over the image, from
report.json's ray_uncertainty, which the corner route of raycam calibrate writes; a non-central
or axial camera also its lines' position at the corners' depth, beside it), or all.
For a rig's folder (raycam calibrate --corners FILE --rig): rig (the cameras' centres, axes and
names in the rig frame, and the posed boards), which is also what all draws there.
PNG by default, written to DIR/<what>.png unless --out.

On screen only when asked: --display opens the figures in a window (matplotlib's interactive
backend) and writes no file unless --out or --out-dir is also given. Without a display (a
headless session) --display is a one-line error.

SYNOPSIS
    $ raycam show residuals out/
    $ raycam show residuals out/ --view Image7.tif --out image7.png
    $ raycam show uncertainty out/ --display
    $ raycam show all out/ --out-dir figures/
    $ raycam show rig rig-cal/
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "show"
HELP = ("figures of a calibration: coverage, residuals (over the image, per image), poses in 3D, ray uncertainty; "
        "a rig's cameras")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..viz.calib_figures import FIGURES

    p.add_argument("what", choices=list(FIGURES) + ["rig", "all"])
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--out", metavar="FILE", help="the image file (one figure); the suffix sets the format")
    p.add_argument("--out-dir", metavar="DIR", help="where to write (default DIR)")
    p.add_argument("--view", metavar="NAME", help="residuals: only this image's corners")
    p.add_argument("--display", action="store_true",
                   help="show on screen (writes files only with --out / --out-dir); an error without a display")


def run(args: argparse.Namespace) -> int:
    from .._atomic import save_figure_atomic
    from ._output import check_output_file
    from ..viz.calib_data import load_calibration_dir
    from ..viz.calib_figures import FIGURES, draw
    from ..viz.rig_figure import is_rig_dir, load_rig_dir, rig_figure

    names = list(FIGURES) if args.what == "all" else [args.what]
    rig = is_rig_dir(args.dir)  # its report.json read once
    if args.out and len(names) > 1 and not rig:  # a rig's 'all' is one figure
        raise ValueError("--out names one file; use --out-dir with 'all'")
    if args.view and args.what not in ("residuals", "all"):  # it was ignored
        raise ValueError(f"--view draws one image's residuals: use it with 'residuals', not {args.what!r}")
    plt = None
    if args.display:  # before any work: a headless session is an error, not a traceback
        from ..viz.display import interactive_pyplot

        plt = interactive_pyplot()
    if args.out:
        check_output_file(args.out)  # before any work, as every command's --out FILE
        from matplotlib.backend_bases import FigureCanvasBase

        formats = FigureCanvasBase.get_supported_filetypes()
        suffix = Path(args.out).suffix.lstrip(".").lower()
        if suffix and suffix not in formats:  # it was matplotlib's message, after the work
            raise ValueError(f"--out {args.out!r}: the suffix names no figure format; one of {', '.join(sorted(formats))}")
    if args.out_dir and not Path(args.out_dir).parent.is_dir():  # the folder is made, not its parents
        raise ValueError(f"--out-dir {args.out_dir!r}: the folder {str(Path(args.out_dir).parent)!r} does not exist")
    if rig and args.what not in ("rig", "all"):
        raise ValueError(f"{args.dir} is a rig calibration: raycam show rig {args.dir} draws its cameras "
                         f"({args.what!r} is a figure of one camera's calibration)")
    if args.what == "rig" and not rig:
        raise ValueError(f"{args.dir} is not a rig calibration (raycam calibrate --corners FILE --rig writes one)")
    if rig:
        names = ["rig"]
        data = load_rig_dir(args.dir)
    else:
        data = load_calibration_dir(args.dir)
        for w in data.warnings:
            print(f"warning: {w}")
    write = not args.display or args.out or args.out_dir
    folder = Path(args.out_dir or args.dir)
    if write:
        folder.mkdir(exist_ok=True)
    shown = 0
    for name in names:
        path = (Path(args.out) if args.out else folder / f"{name}.png") if write else None
        try:
            out = rig_figure(data, None if args.display else path) if rig else \
                draw(name, data, None if args.display else path, view=args.view if name == "residuals" else None)
        except ValueError as exc:
            if args.what != "all":
                raise
            print(f"{name}: skipped ({exc})")
            continue
        if args.display:
            shown += 1
            if path is not None:
                save_figure_atomic(out, path, dpi=110)
                print(path)
        else:
            print(out)
    if plt is not None and shown:
        plt.show()  # until the windows are closed
    return 0
