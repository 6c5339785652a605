"""Undistort images, or reproject them to an equirectangular / cylindrical / cube-map view.

CAMERA is a raycam camera file, a folder holding camera.json, or an OpenCV / COLMAP / mrcal
camera file (read by raycam.io.import_camera). Each image is written to DIR under its own
name; DIR appears complete or not at all (built in a temporary folder, then renamed over it).
Pixels the camera does not see are black.

SYNOPSIS
    $ raycam undistort out/camera.json Image*.tif --to pinhole --out undistorted/
    $ raycam undistort camera.yaml 'fisheye/*.png' --to equirectangular --size 2048x1024 --out pano/
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "undistort"
HELP = "remap images through a camera: undistorted pinhole, equirectangular, cylindrical, cube map"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..maps import MAX_MAP_SIDE, PROJECTIONS

    p.add_argument("camera", metavar="CAMERA")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files or quoted globs")
    p.add_argument("--to", default="pinhole", choices=PROJECTIONS)
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--size", metavar="WxH", help=f"output size in pixels, each side 1 to {MAX_MAP_SIDE} (e.g. "
                                                 "1280x720; cubemap: the face size S or SxS; default: from the "
                                                 "camera and --to)")
    p.add_argument("--fov", type=float, nargs="+", metavar="DEG",
                   help="field of view in degrees, in (0, 360]: one (horizontal) or two (horizontal vertical)")


def _load(path: str):
    from ..io.export import import_camera
    from .cmd_export import load_camera_arg

    p = Path(path)
    if not p.is_dir() and p.suffix.lower() in (".yaml", ".yml", ".xml", ".txt", ".cameramodel"):
        return import_camera(p)
    return load_camera_arg(path)


def _parse_size(text: str | None):
    """``--size``: ``WxH`` (or ``S``, a cube face), each a positive integer up to the largest map side."""
    if text is None:
        return None
    from ..maps import MAX_MAP_SIDE

    parts = text.lower().split("x")
    vals = [int(x) if x.isascii() and x.isdigit() and len(x) <= 6 else 0 for x in parts]  # no sign, space, 1e3
    if len(vals) > 2 or not all(0 < v <= MAX_MAP_SIDE for v in vals):
        raise ValueError(f"--size must be (width, height), two positive integers up to {MAX_MAP_SIDE}, written WxH "
                         f"(e.g. 1280x720; cubemap: the face size S or SxS), got {text!r}")
    return vals[0] if len(vals) == 1 else tuple(vals)


def _parse_fov(values: list[float] | None):
    """``--fov``: one or two angles in degrees, each in (0, 360]."""
    if values is None:
        return None
    if len(values) > 2 or not all(0 < v <= 360 for v in values):  # NaN fails the comparison
        shown = " ".join(f"{v:g}" for v in values)
        raise ValueError(f"--fov must be one or two angles in degrees in (0, 360] (horizontal, vertical), got {shown}")
    return values[0] if len(values) == 1 else tuple(values)


def _readable(cv2, path: Path) -> bool:
    """Whether OpenCV has a reader for the file's signature; a file name that is not UTF-8 (which
    ``cv2.haveImageReader`` would crash on) is decoded instead."""
    try:
        name = str(path).encode("utf-8")
    except UnicodeEncodeError:
        from ..capture.boards import read_image

        return read_image(path, cv2.IMREAD_UNCHANGED) is not None
    return bool(name) and cv2.haveImageReader(str(path))


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np
    from tqdm import tqdm

    from .._atomic import atomic_directory, check_output_folder, write_atomic
    from ..capture.boards import read_image
    from ..maps import remap
    from .cmd_detect import expand_images

    size, fov = _parse_size(args.size), _parse_fov(args.fov)  # before reading anything
    camera = _load(args.camera)
    images = expand_images(args.images)
    out = check_output_folder(args.out, [p.name for p in images])  # before any work
    map_x, map_y = remap(camera, args.to, size, fov)
    # every image's format before the first is remapped (the file's signature only)
    unreadable = [str(p) for p in images if not _readable(cv2, p)]
    if unreadable:
        raise ValueError(f"cannot read the image{'s' if len(unreadable) > 1 else ''} {', '.join(unreadable[:5])}"
                         f"{' ...' if len(unreadable) > 5 else ''} (not an image format OpenCV reads)")
    with atomic_directory(out) as target:
        for path in tqdm(images, desc="undistort", unit="image"):
            img = read_image(path, cv2.IMREAD_UNCHANGED)
            if img is None:
                raise ValueError(f"cannot read the image {path}")
            if (img.shape[1], img.shape[0]) != (camera.width, camera.height):
                raise ValueError(f"{path}: size {img.shape[1]}x{img.shape[0]} is not the camera's "
                                 f"{camera.width}x{camera.height}")
            res = cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            ok, buf = cv2.imencode(path.suffix or ".png", res)
            if not ok:
                raise ValueError(f"cannot encode {path.name}")
            write_atomic(target / path.name, np.asarray(buf).tobytes())
    print(f"{len(images)} image{'' if len(images) == 1 else 's'} -> {out}/ ({args.to}, {map_x.shape[1]}x{map_x.shape[0]})")
    return 0

