"""Export a calibrated central camera to OpenCV, COLMAP or mrcal files (OPENCV8 or splined).

The camera's rays are fitted by the format's parametric model over the calibrated region,
and the fit's RMS and maximum pixel error are printed (a poor fit also warns). A non-central
camera is refused unless --central-approximation. CAMERA is a raycam camera file or a
calibration output folder holding camera.json.

SYNOPSIS
    $ raycam export out/camera.json --format opencv --out camera.yaml
    $ raycam export out --format colmap --colmap-model OPENCV_FISHEYE --out cameras.txt
    $ raycam export out --format mrcal --out camera.cameramodel
    $ raycam export out --format mrcal-splined --splined-nx 16 --out camera.cameramodel
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

NAME = "export"
HELP = "write a camera as OpenCV YAML, COLMAP cameras.txt or an mrcal .cameramodel"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..io.export import COLMAP_MODELS, EXPORT_FORMATS

    p.add_argument("camera", metavar="CAMERA", help="camera file, or a folder with camera.json")
    p.add_argument("--format", required=True, choices=list(EXPORT_FORMATS))
    p.add_argument("--out", required=True, metavar="FILE")
    p.add_argument("--colmap-model", default="FULL_OPENCV", choices=list(COLMAP_MODELS))
    p.add_argument("--warn-rms-px", type=float, default=0.25, help="warn above this fit RMS (default 0.25)")
    p.add_argument("--central-approximation", action="store_true",
                   help="export a non-central camera as its best central approximation")
    p.add_argument("--splined-nx", type=int, default=16, metavar="NX",
                   help="mrcal-splined: knots across (default 16); Ny and the field of view follow from the camera")


def load_camera_arg(path: str):
    """A camera from a file, or from DIR/camera.json."""
    from ..models import load_camera

    p = Path(path)
    if p.is_dir():
        others = sorted(q.name for q in p.glob("camera_*.json"))
        if others and not (p / "camera.json").is_file():  # a per-pixel folder: camera_central.json, ...
            raise FileNotFoundError(f"{p} holds no camera.json but {', '.join(others)}: name one of them")
        p = p / "camera.json"
    if not p.exists():  # a pipe or a device: load_camera refuses it by name (it was "no camera file")
        raise FileNotFoundError(f"no camera file {p}")
    return load_camera(p)


def run(args: argparse.Namespace) -> int:
    from ..io.export import export_camera
    from ._output import check_output_file

    check_output_file(args.out)  # before any work
    camera = load_camera_arg(args.camera)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # printed below from the result
        res = export_camera(camera, args.format, args.out, colmap_model=args.colmap_model,
                            warn_rms_px=args.warn_rms_px, central_approximation=args.central_approximation,
                            splined_nx=args.splined_nx)
    print(res)
    return 0
