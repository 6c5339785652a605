"""Calibrate a generic camera (seed section 3): one ray per pixel, central and/or non-central.

With no input it simulates a calibration session of a built-in device (the fisheye: a flat
grid moved across its 190 degree field of view), calibrates it with both models, prints the
seed's Table 3 for them beside the errors against the ground truth, and writes the results.
``--model auto`` (the default; ``both`` is a synonym) compares the two by cross-validated
held-out error and chooses central unless non-central predicts clearly better
(raycam.calib.selection.choose_model); ``--model central`` or ``noncentral`` calibrates one.

From a corners file (``raycam-corners`` JSON, see raycam.io.corners) it calibrates a central
parametric camera from the corners of every view (raycam.calibrate_corners): ``--model auto``
(the default there) compares OpenCV's rational and 5-coefficient models, Kannala-Brandt, the
unified model with and without distortion and a central B-spline camera by cross-validated
held-out error, then the axial and non-central B-spline cameras and the per-pixel model where
a screen says they can be chosen (raycam.calib.corners.DEFAULT_CANDIDATES); every candidate
is printed and in report.json with its held-out RMS, standard error, corners scored / total,
time and why it was not chosen. (Forced non-central splines are in the Python API:
raycam.calibrate_corners(model="spline-axial").) The file's units are mm, cm, m or in (any
case; docs/corner_calibration.md, "The corners file").

With --rig the corners file is a rig's: every view names its "camera", and views taken at the
same instant share a "frame" (a string or an integer). Every camera has the file's
"image_size" unless "cameras" gives it its own ("cameras": {"left": {"image_size": [1280,
1024]}, "right": {"image_size": [640, 480]}}; a camera with neither is an error). One central
model per camera (--model spline, the default, or opencv8, opencv5, kannala-brandt, unified,
unified-nodist) and every cam_from_rig are adjusted jointly (raycam.calibrate_rig_corners);
camera 0, the first named, gives the rig frame.

SYNOPSIS
    $ raycam calibrate                                   # simulated fisheye, model auto
    $ raycam calibrate --device spherical-mirror --images 24 --noise-px 0.3
    $ raycam calibrate --input corr.npz --model central --out results/
    $ raycam calibrate --corners corners.json --out results/          # model auto
    $ raycam calibrate --corners rig.json --rig --out results/      # a rig: views name camera and frame
    $ raycam calibrate --images 'shots/*.png' --board chessboard:9x6:25mm --out results/

OUTPUT of --corners (in --out, written atomically)
    camera.json                  the camera (raycam.load_camera) with its calibration block: the
                                 camera frame and every view's cam_from_target (rotation vector,
                                 t; raycam.load_calibration); its metadata holds the image size,
                                 units, chosen model and status
    report.json                  status, warnings, per-view poses and residuals, every
                                 candidate's held-out error and the chosen model, and the
                                 ray uncertainty over the image (ray_uncertainty: 1 sigma in
                                 degrees on a grid; a non-central or axial model also the
                                 lines' position 1 sigma at the corners' median distance, in
                                 the corners' unit; raycam show uncertainty)
    corners.json                 the corners calibrated from (detected with --images/--board)

OUTPUT of --corners FILE --rig (in --out, written atomically)
    camera_<name>.json           one per camera (camera_<k>.json where a name is not a plain file
                                 name), in its own frame, with its views' cam_from_target and the
                                 rig's cam_from_rig (raycam.load_calibration)
    report.json                  status, each camera's cam_from_rig and start, each frame's
                                 rig_from_target, each view's RMS
    corners.json                 the rig corners file

OUTPUT (in --out, default ./raycam-calibration)
    camera_<model>.json + .npz   the calibrated GenericCamera (rays in the reference object frame)
                                 with its calibration block: that frame, every image's
                                 cam_from_target and, for a rig, cam_from_rig per camera
    report.json                  Table 3 statistics, per-image RMS, history, ground-truth errors,
                                 and (--model auto) the central/non-central model selection:
                                 both models' held-out errors, the chosen model and why
                                 (model_selection; chosen_model names its camera file)
    coverage.png                 the regions covered by the object in each image (seed Fig. 2)
    The folder is built under a temporary name and renamed at the end (complete or absent); an
    existing --out is replaced only if it holds nothing but these files. Its parent folder must
    exist. A calibration that fails (exit status 1) writes nothing, on either route: the status
    and its diagnosis are printed, and an existing --out (an earlier result) is left as it was.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ._args import check_step, check_threads, seed

NAME = "calibrate"
#: a corners file larger than this is announced before it is read (1e6 corners: 61 MB, 15 s)
READ_NOTE_BYTES = 5_000_000
CORNER_CHOICES = ("auto", "opencv8", "opencv5", "kannala-brandt", "unified", "unified-nodist", "spline",
                  "kannala-brandt-axial")
#: the per-pixel route's models (``both``: the same as ``auto``, kept for existing scripts)
PIXEL_CHOICES = ("auto", "central", "noncentral", "both")
HELP = "calibrate a camera: from board corners (--corners), images (--images --board), a correspondence file, or a simulated device (the default)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..sim import DEVICES

    src = p.add_argument_group("input (one of)")
    src.add_argument("--device", help=f"simulated device (default fisheye): {', '.join(DEVICES)}")
    src.add_argument("--input", help="correspondence file written by raycam.capture.save_correspondences")
    src.add_argument("--corners", help="corners file (raycam-corners JSON, raycam.io.save_corners)")
    p.add_argument("--rig", action="store_true",
                   help="with --corners: the file is a rig's (every view names its \"camera\", \"frame\" groups the "
                        "views of one instant; a camera's own size in \"cameras\": {NAME: {\"image_size\": [W, H]}}, "
                        "else the file's image_size): one camera file per camera and the rig poses in report.json")
    src.add_argument("--board", metavar="SPEC",
                     help="detect this board in --images first (e.g. chessboard:9x6:25mm; see raycam detect --help)")
    p.add_argument("--model", choices=PIXEL_CHOICES + CORNER_CHOICES[1:], default=None,
                   help="camera model: auto (default: both, the better one by held-out error; both is a "
                        "synonym), central or noncentral for the per-pixel route; auto (default) or one of "
                        + ", ".join(CORNER_CHOICES[1:]) + " with --corners; with --rig, each camera's: spline (default) or a "
                        "parametric one")
    sim = p.add_argument_group("simulation")
    sim.add_argument("--images", nargs="+", metavar="N | IMAGE",
                     help="simulation: the number of images of the target (default 20); with --board: "
                          "image files or quoted globs to detect the board in")
    sim.add_argument("--step", type=int, help="calibrate every STEP-th pixel (default 4)")
    sim.add_argument("--noise-px", type=float, help="pixel (decoding) noise sigma (default 0.2)")
    sim.add_argument("--target", choices=("grid", "object3d"), help="calibration object (default grid)")
    sim.add_argument("--seed", type=seed, help="random seed (default 0)")
    p.add_argument("--side", choices=("auto", "-z", "+z"), default="auto",
                   help="per-pixel route, planar boards: the side of the boards the camera is on (default: as the "
                        "input states, else from the image orientation; a mirrored image needs it stated)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="per-pixel route: threads of the bundle adjustments (default: all cores; the result "
                        "does not depend on it)")
    p.add_argument("--out", default="raycam-calibration", help="output folder (default ./raycam-calibration)")
    p.add_argument("--no-figure", action="store_true", help="do not draw coverage.png")
    p.add_argument("--quiet", action="store_true", help="no progress lines (by default on stderr: each stage, and with --corners or --images a line at least every 10 s of a long fit, with the elapsed time)")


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

    if not 4 <= args.images <= MAX_SIMULATED_IMAGES:  # the session poses 4 images about one pixel first
        raise ValueError(f"--images must be from 4 to {MAX_SIMULATED_IMAGES}, got {args.images}")
    check_step(args.step)
    if not args.noise_px >= 0:
        raise ValueError(f"--noise-px must be non-negative, got {args.noise_px}")
    rng = np.random.default_rng(args.seed)
    dev = sim.device(args.device)
    target = sim.PlanarGrid(12, 9, 0.03) if args.target == "grid" else sim.Object3D.three_planes()
    poses = calibration_session(dev, target, args.images, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=args.step, pixel_noise_px=args.noise_px)
    meta = {"device": args.device, "target": args.target, "noise_px": args.noise_px, "step": args.step,
            "seed": args.seed, "width": dev.width, "height": dev.height}
    corr = correspondences_from_observations(obs, dev.width, height=dev.height, planar=args.target == "grid", metadata=meta)
    return corr, dev, poses, dev.width, dev.height


def _write_json(path: Path, payload: dict) -> None:
    from ._output import write_json

    write_json(path, payload)  # strict JSON: NaN and inf become null


def _model_selection(cal) -> tuple[str, dict]:
    """The model choice of a ``model="auto"`` calibration: the table to print and the
    report.json entry (raycam.calib.selection.ModelChoice)."""
    from ..calib import format_model_selection

    choice = cal.model_selection
    entry = choice.to_dict()
    res = choice.selection
    if res is None:
        return f"not available: {choice.reason}", entry
    start = next(c for c in (choice.candidates["noncentral"], choice.candidates["central"]) if c.success)
    entry.update(start=start.model, scene_size=start.statistics.scene_size)
    table = format_model_selection(res, scene_size=start.statistics.scene_size)
    return f"{table}\nchosen: {choice.reason}", entry


def run(args: argparse.Namespace) -> int:
    from .._atomic import atomic_directory
    from ..capture import load_correspondences
    from .._atomic import check_output_folder

    t0 = time.perf_counter()
    if args.rig and not (args.board or args.corners):
        raise ValueError("--rig needs --corners FILE: a rig corners file whose views name their camera and frame")
    if args.board or args.corners:
        return _run_corners(args, t0)
    given = [f"--{k.replace('_', '-')}" for k in _SIM_DEFAULTS if getattr(args, k) is not None]
    if args.input and given:
        raise ValueError(f"--input conflicts with {', '.join(given)}: those describe a simulation")
    for k, v in _SIM_DEFAULTS.items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if len(args.images) != 1 or not args.images[0].isdigit():
        raise ValueError(f"--images must be one number of simulated images (or image files with --board), "
                         f"got {' '.join(args.images)}")
    args.images = int(args.images[0])
    check_threads("--threads", args.threads)  # before the simulation, not after it
    if args.model is None or args.model == "both":
        args.model = "auto"
    if args.model not in PIXEL_CHOICES:
        raise ValueError(f"--model {args.model} needs --corners (the per-pixel route takes auto, central or noncentral)")
    if args.input and args.device is not None:
        raise ValueError("--input conflicts with --device: give either a correspondence file or a simulated device")
    args.device = args.device or "fisheye"
    dest = check_output_folder(args.out, OUTPUT_FILES)  # before any work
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
    try:
        with atomic_directory(dest) as out:  # the folder appears complete or not at all
            rc = _calibrate_into(args, corr, dev, poses, width, height, label, out, dest, t0)
            if rc:
                raise _Failed(rc)  # a failed run writes nothing (see _Failed)
    except _Failed as failed:
        return failed.rc
    return rc


class _Failed(Exception):
    """A calibration that ran but produced no usable camera (exit status 1): its staging folder
    is dropped, so --out is not created, and an existing --out (an earlier result) is left as it
    was. The status and diagnosis were printed; a folder holding only a failure report would
    look like a result and replace the earlier one."""

    def __init__(self, rc: int) -> None:
        super().__init__(rc)
        self.rc = rc


#: the most images a simulated session may have (a million ran for minutes without output)
MAX_SIMULATED_IMAGES = 1000
#: the simulation's options and their defaults (None on the command line: not given)
_SIM_DEFAULTS = {"images": ["20"], "step": 4, "noise_px": 0.2, "target": "grid", "seed": 0}
#: what the per-pixel route writes in --out (an existing folder holding anything else is not replaced)
OUTPUT_FILES = ("report.json", "coverage.png", "camera_*.json", "camera_*.npz")
#: what the corner route writes (and `raycam show` adds)
CORNER_OUTPUT_FILES = ("camera.json", "camera.*.npz", "report.json", "corners.json", "*.png")
#: what the rig route writes (one camera file per camera)
RIG_OUTPUT_FILES = ("camera_*.json", "camera_*.npz", "report.json", "corners.json", "*.png")


def _calibrate_into(args, corr, dev, poses, width: int, height: int, label: str, out: Path, dest: Path,
                    t0: float) -> int:
    """The per-pixel calibration of ``corr``, written into the temporary folder ``out`` (``dest`` when done)."""
    from .. import __version__
    from ..calib.pipeline import CalibrationOptions, calibrate
    from ..experiments.evaluation import calibration_errors

    opts = CalibrationOptions(progress=not args.quiet, board_side=getattr(args, "side", "auto"),
                              threads=getattr(args, "threads", None))
    report = {"generated_by": f"raycam {__version__} on {time.strftime('%Y-%m-%d %H:%M:%S')}: "
                                        f"{' '.join(sys.argv)}", "input": dict(corr.metadata), "models": {}}
    last = None
    cals = {}
    # a simulated rig: its pixels labelled by sub-camera give the non-central model a per-camera start
    rig_cameras = None
    if dev is not None and hasattr(dev, "camera_of"):
        rig_cameras = dev.camera_of(corr.pixel_positions)
    chosen = None
    if args.model == "auto":
        chosen = calibrate(corr, model="auto", options=opts, rig_cameras=rig_cameras)
        cals = dict(chosen.model_selection.candidates)
    else:
        cals = {args.model: calibrate(corr, model=args.model, options=opts,
                                      rig_cameras=rig_cameras if args.model == "noncentral" else None)}
    models = tuple(m for m in ("central", "noncentral") if m in cals)
    for model in models:
        cal = cals[model]
        entry = {"success": cal.success, "status": cal.status, "diagnosis": cal.diagnosis, "summary": cal.summary(),
                 "warnings": list(cal.warnings), "history": list(cal.history)}
        if cal.success:
            s = cal.statistics
            entry.update(images=s.images, rays=s.rays, points=s.points, rms=s.rms, scene_size=s.scene_size,
                         rms_percent=s.rms_percent, rms_per_image=s.rms_per_image, order=list(cal.order),
                         reference_image=cal.reference_image, pose_sigma_deg=cal.pose_sigma_deg,
                         translation_sigma=cal.translation_sigma)
            try:  # success means usable and saved (issue 12)
                _save_per_pixel(out / f"camera_{model}.json", cal, corr, width, height)
                last = cal
            except ValueError as exc:
                entry.update(success=False, status="NOT_SAVABLE",
                             diagnosis=f"the calibrated camera cannot be saved: {exc}")
        if dev is not None:
            entry["errors_vs_truth"] = calibration_errors(cal, corr, dev, poses)
        report["models"][model] = entry
    selection = _model_selection(chosen) if chosen is not None else None
    if selection is not None:
        report["model_selection"] = selection[1]
        report["chosen_model"] = chosen.model
        report["camera"] = f"camera_{chosen.model}.json"
        last = cals[chosen.model] if report["models"][chosen.model]["success"] else last
    _write_json(out / "report.json", report)
    figure = last is not None and not args.no_figure
    if figure:
        try:
            from ..viz.coverage import coverage_figure

            coverage_figure(corr.pixel_positions, corr.dense()[1], width, height, out / "coverage.png",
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
        if not report["models"][chosen.model]["success"]:
            print(f"the chosen {chosen.model} camera could not be saved: {report['models'][chosen.model]['diagnosis']}")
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
    if chosen is not None:
        rc = 0 if report["models"][chosen.model]["success"] else 1
    else:
        rc = 0 if any(report["models"][m]["success"] for m in models) else 1
    if rc:
        print(f"\ncalibration failed: nothing written ({dest} {'left as it was' if dest.exists() else 'not created'}) "
              f"in {time.perf_counter() - t0:.1f} s")
        return rc
    print(f"\nwrote {dest}/ (report.json{', coverage.png' if figure else ''}"
          f"{''.join(', camera_' + m + '.json' for m in models if report['models'][m]['success'])}) "
          f"in {time.perf_counter() - t0:.1f} s")
    return rc


def _image_names(corr) -> list[str]:
    """The correspondence file's image names (metadata ``image_names``), else image0, image1, ..."""
    names = corr.metadata.get("image_names")
    if isinstance(names, list) and len(names) == corr.n_images and len(set(map(str, names))) == len(names):
        return [str(n) for n in names]
    return [f"image{j}" for j in range(corr.n_images)]


def _save_per_pixel(path: Path, cal, corr, width: int, height: int) -> None:
    """The per-pixel calibration's GenericCamera with its calibration block: the frame (the
    reference image's object frame), every image's cam_from_target (= ref_from_object: the
    camera's rays are in the reference frame) and, for a rig, each camera's cam_from_rig (the
    rig frame is the reference frame; camera k's frame is its own central calibration's)."""
    from ..io.calibration_file import save_calibration

    camera = cal.to_camera(corr, width, height)
    rig = {}
    if cal.rig is not None:
        rig = {"rig_cameras": list(range(len(cal.rig.cameras))), "cam_from_rig": cal.rig.ref_from_camera.inverse()}
    frame = (f"the object frame of calibration image {cal.reference_image} (the {cal.model} calibration's gauge); "
             "rays, centre and poses are expressed in it" + ("; the rig frame is this frame too" if rig else ""))
    save_calibration(path, camera, frame=frame, image_names=_image_names(corr), cam_from_target=cal.ref_from_object,
                     posed=cal.posed, **rig)


def _run_corners(args: argparse.Namespace, t0: float) -> int:
    """The corner route: calibrate_corners, then camera.json + report.json + corners.json in --out."""
    from .. import __version__
    from .._atomic import atomic_directory
    from ..calib.corners import calibrate_corners
    from ..io.corners import load_corners, save_corners
    from .._atomic import check_output_folder

    if args.input or (args.board and args.corners):
        raise ValueError("give one input: --corners FILE, --images ... --board SPEC, or --input FILE")
    if args.device is not None:
        raise ValueError("--device conflicts with --corners / --board: those calibrate your own camera")
    if args.board and not args.images:
        raise ValueError("--board needs --images: the image files (or quoted globs) to detect it in")
    simulation = [f"--{k.replace('_', '-')}" for k in _SIM_DEFAULTS  # they were ignored
                  if getattr(args, k) is not None and not (k == "images" and args.board)]
    if simulation:
        raise ValueError(f"--{'board' if args.board else 'corners'} conflicts with {', '.join(simulation)}: "
                         "those describe a simulation")
    per_pixel = [o for o, given in (("--side", args.side != "auto"), ("--threads", args.threads is not None)) if given]
    if per_pixel:  # they were ignored too
        raise ValueError(f"--{'board' if args.board else 'corners'} conflicts with {', '.join(per_pixel)}: "
                         "options of the per-pixel route (a simulation or --input)")
    if args.rig:
        return _run_rig(args, t0)
    model = args.model or "auto"
    if model not in CORNER_CHOICES:
        raise ValueError(f"--model with --corners or --board must be one of {', '.join(CORNER_CHOICES)}, got {model}")
    dest = check_output_folder(args.out, CORNER_OUTPUT_FILES)  # before any work
    say = _progress_printer(args.quiet, t0)
    if not args.board and Path(args.corners).is_file() and Path(args.corners).stat().st_size > READ_NOTE_BYTES:
        say(f"reading {args.corners} ({Path(args.corners).stat().st_size / 1e6:.0f} MB)")
    corners = _detect(args) if args.board else load_corners(args.corners)
    say(f"{len(corners)} views, {corners.n_corners} corners, {corners.width}x{corners.height}: calibrating (model "
        f"{model}{': every candidate model, cross-validated; this can take minutes' if model == 'auto' else ''})")
    with warnings.catch_warnings():  # the same warnings are in cal.warnings, printed by its summary below
        warnings.simplefilter("ignore", UserWarning)
        cal = calibrate_corners(corners, model=model, progress=None if args.quiet else say)
    generated = f"raycam {__version__} on {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(sys.argv)}"
    report = {"generated_by": generated, "input": str(args.corners), **cal.report()}
    if cal.camera is not None:
        say("ray uncertainty of the chosen model (covariance of the final adjustment)")
        report["ray_uncertainty"] = _ray_uncertainty(cal, corners)
    out = Path(args.out)
    if cal.success:  # a failed run writes nothing (_Failed)
        say(f"writing {out}/")
        with atomic_directory(dest) as target:  # the folder appears complete or not at all
            cal.save(target / "camera.json", generated_by=generated)
            _write_json(target / "report.json", report)
            save_corners(target / "corners.json", corners)  # the input, so the folder is self-contained
    print(cal.summary())
    for c in cal.candidates:  # every candidate: held-out RMS +- its standard error, corners scored, time, why not
        print(f"  {c.line()}")
    from ._output import print_outcome

    return print_outcome(out, dest, time.perf_counter() - t0,
                         ("camera.json", "report.json", "corners.json") if cal.success else None)


def _run_rig(args: argparse.Namespace, t0: float) -> int:
    """--corners FILE --rig: the rig route (raycam.cli._rig), its options checked first."""
    from .. import __version__
    from .._atomic import check_output_folder
    from ._rig import RIG_MODELS, run_rig

    if args.board:
        raise ValueError("--rig takes --corners FILE (a rig corners file), not --images/--board: detect each "
                         "camera's images with raycam detect and name each view's camera and frame in one file")
    model = args.model or "spline"
    if model not in RIG_MODELS:
        raise ValueError(f"--model with --rig must be one of {', '.join(RIG_MODELS)} (one central model per camera; "
                         f"default spline), got {model}")
    dest = check_output_folder(args.out, RIG_OUTPUT_FILES)  # before any work
    generated = f"raycam {__version__} on {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(sys.argv)}"
    return run_rig(args, dest, model, _progress_printer(args.quiet, t0), t0, generated)


def _progress_printer(quiet: bool, t0: float):
    """The corner route's progress lines: each on stderr after the seconds elapsed since ``t0``
    (nothing with --quiet)."""
    if quiet:
        return lambda line: None

    def say(line: str) -> None:
        print(f"[raycam calibrate] {time.perf_counter() - t0:6.1f} s  {line}", file=sys.stderr, flush=True)
    return say


def _ray_uncertainty(cal, corners) -> dict:
    """report.json's ``ray_uncertainty``: the first-order angular standard deviation of the
    rays on a grid over the image, from the final bundle adjustment's covariance
    (raycam.calib.ray_uncertainty), or why it is not available."""
    from ..calib.corners import corner_views
    from ..calib.ray_uncertainty import intrinsics_covariance, ray_uncertainty_grid
    from ..models import SplineNoncentral

    _, pixels, points, *_ = corner_views(corners)
    if cal.rejected:  # the gross outliers the fits left out would inflate the noise estimate ~10x
        pixels = [q[~r] for q, r in zip(pixels, cal.rejected)]
        points = [x[~r] for x, r in zip(points, cal.rejected)]
    lines = callable(getattr(cal.camera, "line_jacobian", None))  # non-central / axial: a line per pixel
    try:
        cov = intrinsics_covariance(cal.camera, pixels, points, cal.cam_from_target.R, cal.cam_from_target.t,
                                    smoothness=_prior_weight(cal) if lines else None)
        seen = [q for q, ok in zip(pixels, cal.posed) if ok]
        grid = ray_uncertainty_grid(cal.camera, cov.covariance, observed=np.concatenate(seen) if seen else None,
                                    depth=cov.depth if lines else None)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return {"available": False, "reason": str(exc)}
    method = ("first order: covariance of the intrinsics from the final bundle adjustment (Schur complement over "
              "the poses, corner noise estimated from the residuals), propagated to each ray's direction; 1 sigma "
              "in degrees; sigma_deg with the rotation common to the rays where corners were seen removed, "
              "sigma_camera_frame_deg without")
    if lines:
        what = ("the line field's controls from the final bundle adjustment (its pixel prior included; "
                if isinstance(cal.camera, SplineNoncentral) else "the intrinsics from the final bundle adjustment (")
        method = (f"first order: covariance of {what}Schur complement over the poses, corner noise estimated from "
                  "the residuals), propagated to each pixel's line: sigma_deg the direction's angle (1 sigma, degrees), "
                  f"position_sigma the line's displacement at reference_depth along it ({cal.units}; the corners' "
                  "median distance), both with the rigid motion of the camera frame that best "
                  "fits the lines where corners were seen removed, the *_camera_frame entries without")
    return {"available": True, "model": cal.model, "sigma_px": cov.sigma_px, "n_corners": cov.n_corners,
            "n_views": cov.n_views, "dof": cov.dof, "method": method, **grid}


def _prior_weight(cal) -> float | None:
    """The prior weight of the chosen non-central spline (``CandidateScore.smoothness``), None for a
    model fitted without one (NaN there: e.g. the axial Kannala-Brandt)."""
    for c in cal.candidates:
        if c.chosen and np.isfinite(c.smoothness):
            return float(c.smoothness)
    return None


def _detect(args: argparse.Namespace):
    """The board's corners in --images (raycam detect's route); every image's outcome printed."""
    from ..capture.boards import detect_corners, parse_board
    from .cmd_detect import expand_images

    board = parse_board(args.board)
    images = expand_images(args.images)
    corners, report = detect_corners(images, board, names=[p.name for p in images], progress=not args.quiet)
    if not args.quiet:
        for r in report:
            print(r, file=sys.stderr)
    if not len(corners):
        raise ValueError(f"the board {args.board} was found in none of the {len(images)} images")
    return corners
