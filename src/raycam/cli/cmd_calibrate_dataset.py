"""Calibrate a camera generically from a real third-party data set (corner detections).

Reads ../shared/data/real (or --root, or $RAYCAM_REAL_DATA); nothing is downloaded. The
corners are turned into per-pixel correspondences on a grid of sample pixels (every --step
pixels) by interpolating the target point each sample pixel sees (raycam.capture.real), then
calibrated with raycam.calib.pipeline.calibrate. Where the data set has a held-out split, the
calibration is fixed, the held-out poses are re-estimated from their corners and the RMS
reprojection error of the target points is reported (BabelCalib's protocol).

DATA SETS
    bouguet-mono       25 views, ordinary lens; train views 1-20, held out 21-25
    babelcalib-plane   very wide fisheye (OV plane); BabelCalib's train / test split
    babelcalib-cube    the same camera and a cube of 4 boards (a 3D object per image)
    vmrimage           catadioptric (OCamCalib sample), 10 views, no split
    mei                paracatadioptric (Mei toolbox sample), 10 views, no split
    bouguet-stereo     the stereo pair side by side as ONE non-central camera; prints the
                       distance between the centres of the two halves and Bouguet's |T|

SYNOPSIS
    $ raycam calibrate-dataset bouguet-mono
    $ raycam calibrate-dataset vmrimage --model both --step 8
    $ raycam calibrate-dataset bouguet-stereo --out stereo/

OUTPUT (in --out, default ./raycam-<name>)
    camera_<model>.json + .npz   the calibrated GenericCamera (rays in the reference object frame)
    report.json                  Table 3 statistics, held-out errors, diagnosis
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ._args import check_step

NAME = "calibrate-dataset"
HELP = "calibrate generically from a real data set in ../shared/data/real (Bouguet, OCamCalib, BabelCalib)"
DATASETS = ("bouguet-mono", "babelcalib-plane", "babelcalib-cube", "vmrimage", "mei", "bouguet-stereo")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", choices=DATASETS, help="data set")
    p.add_argument("--model", choices=("central", "noncentral", "both"), default="central",
                   help="camera model (default central; bouguet-stereo is always non-central)")
    p.add_argument("--step", type=int, default=8, help="sample pixel spacing in pixels (default 8)")
    p.add_argument("--method", choices=("poly", "homography"), default="poly", help="corner interpolation (default poly)")
    p.add_argument("--side", choices=("auto", "+z", "-z"), default="auto",
                   help="side of the planar target the camera is on (default: from the image orientation, "
                        "right for lenses; give it for mirrors, see raycam.capture.real.dataset_correspondences)")
    p.add_argument("--root", help="folder of the real data sets (default ../shared/data/real)")
    p.add_argument("--out", help="output folder (default ./raycam-<name>)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _load(name: str, root):
    """(train data set(s), train view indices, held-out views)."""
    from ..capture import datasets as D

    if name == "bouguet-mono":
        ds = D.load_bouguet_mono(root)
        return ds, list(range(20)), ds.views[20:]
    if name.startswith("babelcalib-"):
        subset = "ov_" + name.split("-")[1]
        return D.load_babelcalib(subset, "train", root), None, D.load_babelcalib(subset, "test", root).views
    if name == "bouguet-stereo":
        return list(D.load_bouguet_stereo(root)), None, []
    return D.load_ocamcalib("VMRImage" if name == "vmrimage" else "Mei_paracatadioptric", root), None, []


def run(args: argparse.Namespace) -> int:
    from .. import __version__
    from ..calib.pipeline import CalibrationOptions, calibrate
    from ..calib.pipeline import calibrate_rig
    from ..capture.real import dataset_correspondences, evaluate_held_out, rig_centres
    from ..geometry import Rays
    from ..models import GenericCamera
    from .._atomic import check_output_folder
    from ._output import usable

    check_step(args.step)
    t0 = time.perf_counter()
    out = check_output_folder(args.out or f"raycam-{args.name}")  # before any work
    data, train, held_out = _load(args.name, args.root)
    corr = dataset_correspondences(data, step=args.step, views=train, method=args.method, side=args.side)
    report = {"generated_by": f"raycam {__version__}: {' '.join(sys.argv)}", "input": dict(corr.metadata), "models": {}}
    if not args.quiet:
        print(f"{args.name}: {corr.n_images} images, {corr.n_pixels} sample pixels (every {args.step} px)", file=sys.stderr)

    if args.name == "bouguet-stereo":
        left = data[0]
        rig = calibrate_rig(data, step=args.step, method=args.method, side=args.side)
        centres, rms, n = rig_centres(rig, corr)
        T = float(np.linalg.norm(left.reference["stereo_results"]["T"]))
        base = float(np.linalg.norm(centres[1] - centres[0]))
        ok = rig.valid
        rays = Rays.__new__(Rays)
        rays.origins, rays.directions = rig.rays.origins[ok], rig.rays.directions[ok]
        cam = GenericCamera.from_rays(corr.pixel_positions[ok], rays, kind="noncentral",
                                      width=sum(d.width for d in data), height=left.height)
        report["models"]["noncentral"] = {"images": int(rig.posed.sum()), "rays": int(rig.bundle.in_bundle.sum()),
                                          "rms": rig.bundle.rms, "centres": centres, "centre_rms_distance": rms,
                                          "baseline": base, "reference_baseline": T}
        _write_outputs(out, {"noncentral": cam}, report)
        print(f"stereo pair as one non-central camera: {rig.posed.sum()}/{len(rig.posed)} pairs posed, "
              f"{int(rig.bundle.in_bundle.sum())} rays in the joint adjustment, RMS ray-point distance {rig.bundle.rms:.4f} mm")
        print(f"centres of the two halves {base:.2f} mm apart (rays {rms[0]:.2f} / {rms[1]:.2f} mm from them); "
              f"Bouguet's stereo |T| = {T:.2f} mm ({100 * (base - T) / T:+.2f} %)")
        print(f"wrote {out}/ in {time.perf_counter() - t0:.1f} s")
        return 0

    ds = data
    models = ("central", "noncentral") if args.model == "both" else (args.model,)
    print(f"\n{'model':<12}{'images':>8}{'rays':>8}{'points':>8}{'RMS':>10}{'RMS (%)':>10}{'held-out RMS (px)':>20}")
    cameras = {}
    for model in models:
        cal = calibrate(corr, model=model, options=CalibrationOptions(progress=not args.quiet))
        ok, status, diagnosis = usable(cal)
        entry = {"success": ok, "status": status, "diagnosis": diagnosis}
        if ok:
            s = cal.statistics
            cam = cameras[model] = cal.to_camera(corr, ds.width, ds.height)
            entry.update(images=s.images, rays=s.rays, points=s.points, rms=s.rms, rms_percent=s.rms_percent)
            held = ""
            if held_out:
                ev = evaluate_held_out(cam, held_out)
                entry.update(held_out_rms_px=ev.rms_px, held_out_points=ev.n_points, held_out_missing=ev.n_missing,
                             held_out_per_view={v.image: v.rms_px for v in ev.views})
                held = f"{ev.rms_px:.3f} ({ev.n_points}/{ev.n_points + ev.n_missing})"
            print(f"{model:<12}{s.images:>8d}{s.rays:>8d}{s.points:>8d}{s.rms:>10.4f}{s.rms_percent:>10.3f}{held:>20}")
        else:
            print(f"{model:<12}  failed: {status}")
        report["models"][model] = entry
    for model in models:
        print(f"\n{model}: {report['models'][model]['diagnosis']}")
    if not cameras:  # as `raycam calibrate`: a failed run writes nothing
        print(f"\ncalibration failed: nothing written ({out} {'left as it was' if out.exists() else 'not created'})")
        return 1
    _write_outputs(out, cameras, report)
    print(f"\nwrote {out}/ in {time.perf_counter() - t0:.1f} s (RMS in {ds.unit})")
    return 0 if any(report["models"][m]["success"] for m in models) else 1


def _write_outputs(out: Path, cameras: dict, report: dict) -> None:
    """The cameras and report.json, as one folder written whole (a camera that cannot be saved
    turns its model's entry into a failure)."""
    from .._atomic import atomic_directory
    from ._output import save_cameras, write_json

    with atomic_directory(out, keep_previous=True) as stage:  # other files in the folder are kept
        save_cameras(stage, cameras, report)
        write_json(stage / "report.json", report)
