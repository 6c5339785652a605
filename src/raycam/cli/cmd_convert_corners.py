"""Convert another tool's corner files to a raycam corners file (raycam-corners JSON).

Formats (default from the file name): BabelCalib .orpc (several files; the target from
--dsc and --tp), mrcal corners.vnl (the board from --board, the size from --image-size),
MATLAB .mat of Mei's / Bouguet's toolbox or OCamCalib's Xp_abs/Yp_abs (--board for the
latter), and OpenCV XML/YAML with objectPoints/imagePoints (omni_calib_data.xml). Pixels are
shifted to raycam's convention ((0,0) the centre of the top-left pixel) as each tool needs.

SYNOPSIS
    $ raycam convert-corners corners.vnl --board chessboard:10x10:40mm --image-size 4000x3000 --out c.json
    $ raycam convert-corners corners/train/*.orpc --dsc ov_plane.dsc --out c.json
    $ raycam convert-corners imgParaPts.mat --image-size 1280x1024 --out c.json
"""

from __future__ import annotations

import argparse

NAME = "convert-corners"
HELP = "convert BabelCalib / mrcal / MATLAB / OpenCV corner files to corners.json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..io.corner_formats import CORNER_FORMATS

    p.add_argument("inputs", nargs="+", metavar="FILE", help="the corner file(s) to convert")
    p.add_argument("--out", required=True, metavar="FILE", help="the raycam corners file to write (JSON)")
    p.add_argument("--format", choices=CORNER_FORMATS, help="the input format (default: from the file name)")
    p.add_argument("--board", metavar="SPEC", help="board geometry (mrcal .vnl, OCamCalib .mat)")
    p.add_argument("--image-size", metavar="WxH", help="image size in pixels (mrcal .vnl, MATLAB .mat)")
    p.add_argument("--dsc", metavar="FILE", help="BabelCalib target description (.orpc)")
    p.add_argument("--tp", metavar="FILE", help="BabelCalib board poses (.orpc, multi-board targets)")


def run(args: argparse.Namespace) -> int:
    from ..io.corner_formats import corner_format_of, import_corners
    from ..io.corners import save_corners

    from ._output import check_output_file

    check_output_file(args.out)  # before any work
    from .._validate import MAX_IMAGE_SIDE, check_input_file

    for name in args.inputs:  # a missing file was reported as a missing --image-size, a pipe as "No such file"
        check_input_file("import_corners", name)
    kw: dict = {}
    if args.image_size:
        try:
            kw["image_size"] = tuple(int(x) for x in args.image_size.lower().split("x"))
        except ValueError:
            kw["image_size"] = ()
        if len(kw["image_size"]) != 2 or not all(0 < x <= MAX_IMAGE_SIDE for x in kw["image_size"]):
            raise ValueError(f"--image-size must be WxH (two positive integers up to 2^20, e.g. 1280x1024), "
                             f"got {args.image_size!r}")
    fmt = args.format or corner_format_of(args.inputs[0])
    if fmt in ("mrcal", "matlab") and not args.image_size:
        raise ValueError(f"{args.inputs[0]} ({fmt} format) does not record the image size: give --image-size WxH")
    if fmt == "mrcal" and not args.board:  # it was a TypeError naming load_mrcal_vnl's parameter
        raise ValueError(f"{args.inputs[0]} (mrcal format) does not record the board: give --board "
                         "chessboard:COLSxROWS:SPACING")
    if fmt == "orpc":
        if not args.dsc:
            raise ValueError("BabelCalib .orpc files need --dsc (the target description)")
        kw = {"dsc": args.dsc, "tp": args.tp}
    if args.board:
        kw["board"] = args.board
    inputs = args.inputs if len(args.inputs) > 1 else args.inputs[0]
    cs = import_corners(inputs, fmt, **kw)
    save_corners(args.out, cs)
    print(f"{len(cs)} views, {cs.n_corners} corners, {cs.width}x{cs.height} -> {args.out}")
    return 0
