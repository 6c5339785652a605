"""Calibrate a generic camera (seed section 3): one ray per pixel, central and/or non-central.

With no input it simulates a calibration session of a built-in device (the fisheye: a flat
grid moved across its 190 degree field of view), calibrates it with both models, prints the
seed's Table 3 for them beside the errors against the ground truth, and writes the results.

SYNOPSIS
    $ raycam calibrate                                   # simulated fisheye, both models
    $ raycam calibrate --device spherical-mirror --images 24 --noise-px 0.3
    $ raycam calibrate --input corr.npz --model central --out results/

OUTPUT (in --out, default ./raycam-calibration)
    camera_<model>.json + .npz   the calibrated GenericCamera (rays in the reference object frame)
    report.json                  Table 3 statistics, per-image RMS, history, ground-truth errors,
                                 and (--model both) the central/non-central model selection
    coverage.png                 the regions covered by the object in each image (seed Fig. 2)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

NAME = "calibrate"
HELP = "calibrate a camera generically (simulated device by default, or a correspondence file)"


# the simulation's options: (flag, type, default, help); None on the command line means "not given"
_SIM_OPTIONS = (
    ("--images", int, 20, "images of the target (default 20)"),
    ("--step", int, 4, "calibrate every STEP-th pixel (default 4)"),
    ("--noise-px", float, 0.2, "pixel (decoding) noise sigma (default 0.2)"),
    ("--target", str, "grid", "calibration object: grid or object3d (default grid)"),
    ("--seed", int, 0, "random seed (default 0)"),
)


def _resolve_source(args: argparse.Namespace) -> None:
    """--input excludes --device and the simulation options; fill in the simulation defaults."""
    given = [f for f, *_ in _SIM_OPTIONS if getattr(args, f[2:].replace("-", "_")) is not None]
    if args.input is not None:
        if args.device is not None or given:
            extra = ["--device"] * (args.device is not None) + given
            raise ValueError(f"--input conflicts with {', '.join(extra)}: those describe a simulation; "
                             "give either --input or a simulated --device")
        return
    if args.device is None:
        args.device = "fisheye"
    for flag, _, default, _ in _SIM_OPTIONS:
        name = flag[2:].replace("-", "_")
        if getattr(args, name) is None:
            setattr(args, name, default)


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_argument_group("input (one of)")
    src.add_argument("--device", help="simulated device (default fisheye); see raycam.sim.DEVICES")
    src.add_argument("--input", help="correspondence file written by raycam.capture.save_correspondences")
    p.add_argument("--model", choices=("central", "noncentral", "both"), default="both", help="camera model (default both)")
    sim = p.add_argument_group("simulation (not with --input)")
    for flag, kind, default, text in _SIM_OPTIONS:
        if flag == "--target":
            sim.add_argument(flag, choices=("grid", "object3d"), help=text)
        else:
            sim.add_argument(flag, type=kind, help=text)
    p.add_argument("--out", default="raycam-calibration", help="output folder (default ./raycam-calibration)")
    p.add_argument("--no-figure", action="store_true", help="do not draw coverage.png")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _input_size(corr) -> tuple[int, int]:
    """Image size of a correspondence file: its width/height metadata, else its pixel positions."""
    meta = corr.metadata
    if "width" in meta or "height" in meta:
        w, h = meta.get("width"), meta.get("height")
        if any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in (w, h)):
            raise ValueError(f"--input: metadata width and height must be positive integers, got {w!r} and {h!r}")
        return w, h
    pp = corr.pixel_positions
    if pp is None:
        raise ValueError("--input: the file has neither width/height metadata nor pixel_positions, so the image "
                         "size is unknown; save it with metadata={'width': ..., 'height': ...}")
    return int(np.max(pp[:, 0])) + 1, int(np.max(pp[:, 1])) + 1


def _check_input_grid(corr, width: int, height: int) -> None:
    """Refuse, before any work, sample pixels that the camera file cannot hold: off the image,
    or off the regular grid (spacing: the smallest gap between distinct u or v) it stores."""
    pp = corr.pixel_positions
    if pp is None:
        raise ValueError("--input: the file has no pixel_positions; the calibrated camera needs the image "
                         "position of every pixel id")
    bad = np.flatnonzero(~np.all((pp >= -0.5) & (pp < [width - 0.5, height - 0.5]), axis=1))
    if bad.size:
        raise ValueError(f"--input: pixel_positions row {bad[0]} {tuple(pp[bad[0]].tolist())} lies outside the "
                         f"{width}x{height} image")
    gaps = [np.diff(np.unique(pp[:, k])) for k in (0, 1)]
    step = min([float(g.min()) for g in gaps if g.size] or [1.0])
    node = (pp - pp.min(axis=0)) / step
    off = np.flatnonzero(np.any(np.abs(node - np.rint(node)) > 1e-9, axis=1))
    if off.size:
        raise ValueError(f"--input: pixel_positions row {off[0]} {tuple(pp[off[0]].tolist())} is not on a regular grid of "
                         f"step {step:g} px; the camera file stores rays on a grid of sample pixels")


def _simulate(args):
    from .. import sim
    from ..capture.simulated import correspondences_from_observations
    from ..experiments.sessions import calibration_session

    if args.images < 3:
        raise ValueError(f"--images must be >= 3, got {args.images}")
    if args.step < 1:
        raise ValueError(f"--step must be >= 1, got {args.step}")
    if not args.noise_px >= 0:
        raise ValueError(f"--noise-px must be non-negative, got {args.noise_px}")
    rng = np.random.default_rng(args.seed)
    dev = sim.device(args.device)
    target = sim.PlanarGrid(12, 9, 0.03) if args.target == "grid" else sim.Object3D.three_planes()
    poses = calibration_session(dev, target, args.images, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=args.step, pixel_noise_px=args.noise_px)
    meta = {"device": args.device, "target": args.target, "noise_px": args.noise_px, "step": args.step,
            "seed": args.seed, "width": dev.width, "height": dev.height}
    corr = correspondences_from_observations(obs, dev.width, planar=args.target == "grid", metadata=meta)
    return corr, dev, poses, dev.width, dev.height


def _model_selection(cals: dict, corr, *, quiet: bool) -> tuple[str, dict] | None:
    """Central versus non-central (raycam.calib.select_camera_model_from) from the better-fitting
    successful calibration: the table to print and the report.json entry; None if neither worked."""
    from ..calib import format_model_selection, select_camera_model_from

    from ._output import usable

    ok = [c for c in (cals["noncentral"], cals["central"]) if usable(c)[0]]
    if not ok:
        return None
    start = ok[0]
    if not quiet:
        print(f"[raycam calibrate] model selection from the {start.model} calibration", file=sys.stderr, flush=True)
    try:
        res = select_camera_model_from(start, corr)
    except ValueError as exc:  # too few usable images
        return f"not available: {exc}", {"success": False, "diagnosis": str(exc)}
    size = start.statistics.scene_size
    entry = {"success": True, "start": start.model, "by_prediction": res.by_prediction, "by_bic": res.by_bic,
             "by_aic": res.by_aic, "holdout_observations": res.holdout_observations,
             "skipped_folds": list(res.skipped_folds), "scene_size": size}
    for s in (res.central, res.non_central):
        entry[s.model] = {"n_params": s.n_params, "n_residuals": s.n_residuals, "rss": s.rss, "rms": s.rms,
                          "holdout_rms": s.holdout_rms, "aic": s.aic, "bic": s.bic}
    return format_model_selection(res, scene_size=size), entry


def run(args: argparse.Namespace) -> int:
    from .. import __version__
    from ..calib.pipeline import CalibrationOptions, calibrate
    from ..capture import load_correspondences
    from ..experiments.evaluation import calibration_errors

    from .._atomic import check_output_folder, output_folder
    from ._output import save_cameras, usable, write_json

    t0 = time.perf_counter()
    _resolve_source(args)
    out = check_output_folder("--out", args.out)  # before any work
    if args.input:
        corr = load_correspondences(args.input)
        dev = poses = None
        width, height = _input_size(corr)
        _check_input_grid(corr, width, height)
        label = Path(args.input).stem
    else:
        corr, dev, poses, width, height = _simulate(args)
        label = args.device
        if not args.quiet:
            print(f"simulated {dev}", file=sys.stderr)
            print(f"  {corr.n_images} images of a {args.target}, {corr.n_pixels} pixels observed "
                  f"(every {args.step}th), noise {args.noise_px} px", file=sys.stderr)
    models = ("central", "noncentral") if args.model == "both" else (args.model,)
    opts = CalibrationOptions(progress=not args.quiet)
    report = {"generated_by": f"raycam {__version__} on {time.strftime('%Y-%m-%d %H:%M:%S')}: "
                                        f"{' '.join(sys.argv)}", "input": dict(corr.metadata), "models": {}}
    last = None
    cals = {}
    cameras = {}
    # a simulated rig: its pixels labelled by sub-camera give the non-central model a per-camera start
    rig_cameras = None
    if dev is not None and hasattr(dev, "camera_of"):
        rig_cameras = dev.camera_of(corr.pixel_positions)
    for model in models:
        cal = cals[model] = calibrate(corr, model=model, options=opts,
                                      rig_cameras=rig_cameras if model == "noncentral" else None)
        ok, status, diagnosis = usable(cal)
        entry = {"success": ok, "status": status, "diagnosis": diagnosis, "summary": cal.summary(),
                 "warnings": list(cal.warnings), "history": list(cal.history)}
        if ok:
            s = cal.statistics
            entry.update(images=s.images, rays=s.rays, points=s.points, rms=s.rms, scene_size=s.scene_size,
                         rms_percent=s.rms_percent, rms_per_image=s.rms_per_image, order=list(cal.order),
                         reference_image=cal.reference_image, pose_sigma_deg=cal.pose_sigma_deg,
                         translation_sigma=cal.translation_sigma)
            cameras[model] = cal.to_camera(corr, width, height)
            last = cal
        if dev is not None:
            entry["errors_vs_truth"] = calibration_errors(cal, corr, dev, poses)
        report["models"][model] = entry
    selection = _model_selection(cals, corr, quiet=args.quiet) if args.model == "both" else None
    if selection is not None:
        report["model_selection"] = selection[1]
    figure = last is not None and not args.no_figure
    with output_folder("--out", out) as stage:  # written whole at the end, or not at all
        save_cameras(stage, cameras, report)
        write_json(stage / "report.json", report)
        if figure:
            try:
                from ..viz.coverage import coverage_figure

                coverage_figure(corr.pixel_positions, corr.dense()[1], width, height, stage / "coverage.png",
                                calibrated=last.valid, mask=None if dev is None else dev.mask(),
                                title=f"{label}: regions covered by the calibration object in {corr.n_images} images")
            except ImportError as exc:
                figure = False
                print(f"coverage.png skipped: {exc}", file=sys.stderr)

    print("\nBundle adjustment statistics (seed Table 3; RMS ray-point distance in % of the scene size)")
    print(f"{'camera':<28}{'images':>8}{'rays':>8}{'points':>8}{'RMS (%)':>10}")
    for model in models:
        e = report["models"][model]
        tag = "C" if model == "central" else "NC"
        if e["success"]:
            print(f"{label + ' (' + tag + ')':<28}{e['images']:>8d}{e['rays']:>8d}{e['points']:>8d}{e['rms_percent']:>10.3f}")
        else:
            print(f"{label + ' (' + tag + ')':<28}  failed: {e['status']}")
    if selection is not None:
        print("\nModel selection (RMS ray-point distance of held-out images with re-estimated poses; "
              "AIC/BIC of the full fit; lower is better)")
        print(selection[0])
    if dev is not None:
        print(f"\nErrors against the ground truth of the simulated {label}")
        print(f"{'model':<12}{'rays':>7}{'posed':>7}{'ray angle (deg)':>22}{'ray-point dist':>18}{'pose rot (deg)':>18}{'pose trans':>14}")
        print(f"{'':<12}{'':>7}{'':>7}{'median / p90':>22}{'median / p90':>18}{'median / max':>18}{'median':>14}")
        for model in models:
            e = report["models"][model].get("errors_vs_truth", {})
            if not e.get("success"):
                continue
            a, dd, r, tt = e["ray_angle_deg"], e["ray_distance"], e["rotation_deg"], e["translation"]
            print(f"{model:<12}{e['rays']:>7d}{e['images_posed']:>7d}{a['median']:>12.4f} / {a['p90']:<7.4f}"
                  f"{dd['median']:>9.2e} / {dd['p90']:<7.1e}{r['median']:>9.4f} / {r['max']:<7.4f}{tt['median']:>12.2e}")
    for model in models:
        e = report["models"][model]
        print(f"\n{model}: {e['diagnosis']}")
    print(f"\nwrote {out}/ (report.json{', coverage.png' if figure else ''}"
          f"{''.join(', camera_' + m + '.json' for m in models if report['models'][m]['success'])}) "
          f"in {time.perf_counter() - t0:.1f} s")
    return 0 if any(report["models"][m]["success"] for m in models) else 1
