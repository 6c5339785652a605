"""Classify a camera in the camera hierarchy of seed Table 1: a simulated device or a camera file.

A simulated device (``--device``): its exact rays at every K-th valid pixel, each re-drawn
through its origin and the point DISTANCE further along it, both displaced by N(0, SIGMA^2) per
axis (the noise a calibration leaves). A camera file (``--camera``, e.g. a calibration's
camera.json): its rays at every K-th pixel, as calibrated; SIGMA is then the uncertainty of
those rays in the file's length unit (e.g. from ``ray_uncertainty``), DISTANCE the scene scale.
Prints the selected class, its fitted entities and the residual of every candidate class
(docs/classify.md).

SYNOPSIS
    $ raycam classify --device spherical-mirror
    $ raycam classify --device hyperbolic-mirror-misaligned --noise 1e-4 --step 8 --seed 1
    $ raycam classify --camera cal/camera.json --noise 0.05 --distance 500
"""

from __future__ import annotations

import argparse

import numpy as np

from ._args import check_step, seed

NAME = "classify"
HELP = "tell the class (central, axial, x-slit, ...) of a simulated device or a camera file from its rays"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..sim import DEVICES

    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--device", metavar="NAME", help=f"a simulated device: {', '.join(DEVICES)}")
    src.add_argument("--camera", metavar="FILE", help="a camera file (or a calibration folder holding camera.json)")
    p.add_argument("--noise", type=float, default=None, metavar="SIGMA",
                   help="ray noise sigma in scene units: metres for raycam.sim (default 1e-4); for --camera "
                        "required, in the file's length unit")
    p.add_argument("--step", type=int, default=8, metavar="K", help="use every K-th pixel (default 8)")
    p.add_argument("--distance", type=float, default=1.0,
                   help="where the second point of each ray is measured, also the scene scale (default 1.0)")
    p.add_argument("--seed", type=seed, default=0, help="random seed of the noise (default 0)")


def _fmt(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x: .6g}" for x in v) + ")"


def format_result(res, true_class: str | None = None) -> str:
    """The report printed by the command: class, entities, candidates' residuals."""
    lines = [f"class: {res.name}" + (f"   (true class: {true_class})" if true_class else "")]
    for p in res.points:
        lines.append(f"  point               {_fmt(p)}")
    for e in res.points_at_infinity:
        lines.append(f"  point at infinity   direction {_fmt(e)}")
    for L in res.lines:
        if np.any(L[:3]):
            lines.append(f"  line  d {_fmt(L[:3])}  m {_fmt(L[3:])}")
        else:
            lines.append(f"  line at infinity of the planes with normal {_fmt(L[3:])}")
    lines.append(f"summary: {res}")
    lines.append("")
    lines.append(f"{'candidate':20s} {'RMS residual':>13s} {'RMS/sigma':>10s} {'noise only':>10s} {'chi2/dof':>9s}  accepted")
    for c in res.candidates:
        if c.name == "noncentral":
            lines.append(f"{c.name:20s} {'-':>13s} {'-':>10s} {'-':>10s} {'-':>9s}  yes (no constraint)")
            continue
        acc = "yes" if c.accepted else ("no (degenerate fit)" if not c.valid else "no")
        lines.append(f"{c.name:20s} {c.rms:13.4g} {c.rms_sigma:10.2f} {c.expected_rms_sigma:10.2f} {c.chi2 / c.dof:9.3g}  {acc}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    check_step(args.step, "a positive integer up to")
    if args.noise is not None and not (np.isfinite(args.noise) and args.noise > 0):
        raise ValueError(f"--noise must be a positive number, got {args.noise}")
    if args.camera is not None:
        return _classify_camera(args)
    try:
        from .. import sim
    except ImportError:  # pragma: no cover - the simulator is part of raycam
        raise ValueError("--device needs raycam.sim, which is not available") from None
    from ..classify.devices import classify_device

    noise = 1e-4 if args.noise is None else args.noise
    dev = sim.device(args.device)
    res = classify_device(dev, noise, np.random.default_rng(args.seed), step=args.step, distance=args.distance)
    print(f"device: {args.device} ({dev.width}x{dev.height} px, every {args.step}th pixel: {res.n_rays} rays), "
          f"noise sigma {noise:g}, scene scale {args.distance:g}")
    print(format_result(res, dev.true_class))
    return 0


def _classify_camera(args: argparse.Namespace) -> int:
    """The class of a camera file's rays at every ``--step``-th pixel (no noise added)."""
    from ..classify import classify
    from .cmd_export import load_camera_arg

    if args.noise is None:
        raise ValueError("--noise is required with --camera: the uncertainty of the calibrated rays "
                         "in the camera file's length unit (the test weighs residuals by it)")
    if not (np.isfinite(args.distance) and args.distance > 0):
        raise ValueError(f"--distance must be a positive number, got {args.distance}")
    camera = load_camera_arg(args.camera)
    v, u = np.mgrid[0:camera.height:args.step, 0:camera.width:args.step]
    rays, valid = camera.rays(np.c_[u.ravel(), v.ravel()].astype(np.float64))
    rays = rays[np.asarray(valid, dtype=bool)]
    res = classify(rays, args.noise, scene_scale=args.distance)
    print(f"camera: {args.camera} ({type(camera).__name__}, {camera.width}x{camera.height} px, every "
          f"{args.step}th pixel: {res.n_rays} rays), noise sigma {args.noise:g}, scene scale {args.distance:g}")
    print(format_result(res))
    return 0
