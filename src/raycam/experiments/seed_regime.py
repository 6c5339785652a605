"""The seed's experimental regime: its devices, sessions that cover the image, comparable C / NC runs.

The seed calibrated real devices with the central (C) and the non-central (NC) model and
compared the bundle adjustment residuals (Table 3). Three things make such a comparison
meaningful, and this module provides them for the simulators:

* devices whose measurable properties match the seed's (``raycam.sim.SEED_DEVICES``: the
  spherical mirror clearly non-central at the scale of its scene, the fisheye and the
  hyperbolic mirror close to central), with the sessions of :data:`SESSIONS`;
* sessions that cover most of the image, as the seed's Fig. 2 shows (:func:`coverage`);
* the same images and the same rays for both models: the non-central calibration starts
  from the central solution (:func:`calibrate_pair`) and both residuals are measured on the
  same observations (:func:`common_residual`), so the non-central one cannot exceed the
  central one (a least-squares refinement of a feasible start only goes down).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .common import GRID, REACH, simulate_calibration

__all__ = ["Session", "SESSIONS", "simulate", "coverage", "calibrate_pair", "common_residual"]


@dataclass(frozen=True)
class Session:
    """How a seed-regime device is calibrated.

    Attributes:
        images: images in the session (the seed's count).
        grid: ``PlanarGrid`` arguments of the calibration grid.
        distance_radii: grid distance along its centre pixel's ray, in grid radii.
        why: what the choice reproduces.
        step: pixel step of the dense correspondences when the session fixes it (the seed's
            ray count), else None (the experiment's).
    """

    images: int
    grid: dict
    distance_radii: tuple[float, float]
    why: str
    step: int | None = None


#: the session of each seed-regime device (raycam.sim.SEED_DEVICES). Grids close to the
#: device: they cover most of the image (seed Fig. 2) and, for the mirror ball, make the scene
#: a few ball radii across, where the caustic of the sphere is large against the scene
SESSIONS = {
    "seed-fisheye": Session(23, dict(GRID), (0.5, 1.2), "23 images (seed Fig. 2 left); grid 0.2-0.5 m away"),
    "seed-spherical-mirror": Session(24, dict(nx=12, ny=9, spacing=0.02), (0.3, 0.6),
                                     "24 images (seed Fig. 2 right); a 0.22 m grid 4-8 cm from a 16 cm mirror ball"),
    "seed-hyperbolic-mirror": Session(24, dict(GRID), (0.4, 1.0), "24 images (seed Table 3); grid 0.1-0.25 m away"),
    "omnivergent": Session(16, dict(GRID), (0.5, 1.5), "no seed numbers (Fig. 1d only): 16 images of the 3 cm grid "
                                                       "0.1-0.4 m from the circle of the rays"),
    "seed-eye-pinhole": Session(3, dict(nx=12, ny=9, spacing=0.01), (1.0, 2.0),
                                "3 images (seed Table 3); a 0.11 m grid 7-14 cm from the cornea; every "
                                "20th pixel: the seed's 29 rays", step=20),
}


def simulate(name: str, rng: np.random.Generator, *, noise_px: float = 0.2, step: int = 6,
             images: int | None = None):
    """A :class:`~raycam.experiments.common.SimulatedRun` of a seed-regime device with its session.

    Args:
        name: a key of :data:`SESSIONS`.
        rng: the random generator.
        noise_px: pixel (decoding) noise.
        step: calibrate every ``step``-th pixel.
        images: fewer images than the session's (small runs for the tests).
    """
    from .._validate import check_choice

    check_choice("seed_regime.simulate", "name", name, SESSIONS)
    s = SESSIONS[name]
    return simulate_calibration(name, s.images if images is None else images, noise_px, rng, step=s.step or step,
                                reach=REACH, grid=s.grid, distance_radii=s.distance_radii)


def coverage(sim_run, cals=()) -> dict:
    """Shares of the device's image area: observed by some image, seen >= 3 times, calibrated.

    The area is the device's mask sampled on the session's pixel grid (``corr.metadata['step']``).

    Returns:
        dict ``observed``, ``seen3`` and, per calibration of ``cals``, ``calibrated_<model>``
        (fractions in [0, 1]), and ``pixels`` (the mask pixels on the grid).
    """
    step = int(sim_run.corr.metadata.get("step", 1))
    area = int(sim_run.dev.mask()[::step, ::step].sum())
    seen = sim_run.corr.dense()[1].sum(axis=0)
    out = dict(pixels=area, observed=float(np.count_nonzero(seen >= 1) / area),
               seen3=float(np.count_nonzero(seen >= 3) / area))
    for cal in cals:
        out[f"calibrated_{cal.model}"] = float(cal.valid.sum() / area) if cal.success else 0.0
    return out


def calibrate_pair(corr, options=None):
    """The central calibration and the non-central one started from it (same images, same start).

    Returns:
        (central, noncentral) :class:`raycam.calib.Calibration`; the non-central one is
        the calibration engine run from the central one (``raycam.calib.starts.from_central``:
        central rays and poses, then the non-central adjustment; pixels whose free line is not
        determined keep the central ray).
    """
    from ..calib import engine, starts
    from ..calib.pipeline import CalibrationOptions, calibrate

    opts = CalibrationOptions() if options is None else options
    central = calibrate(corr, model="central", options=opts)
    if not central.success:
        return central, central
    P, V = corr.dense()
    nc = engine.run(starts.from_central(central, "REQUESTED"), P, V, opts)
    if nc.success:  # the pipeline's wording assumes a degenerate linear method; say what happened
        rest = nc.diagnosis.split("; initialised with the central model", 1)[-1]
        nc = replace(nc, diagnosis="non-central refinement of the central calibration "
                                   "(raycam.experiments.seed_regime.calibrate_pair)" + rest)
    return central, nc


def _distances(cal, P, V, images, pixels) -> np.ndarray:
    """Ray-point distances of the observations (images x pixels) under ``cal``."""
    o, d = cal.rays.origins[pixels], cal.rays.directions[pixels]
    out = []
    for j in images:
        sel = V[j, pixels]
        X = cal.ref_from_object[int(j)].apply(P[j, pixels[sel]])
        out.append(np.linalg.norm(np.cross(X - o[sel], d[sel]), axis=1))
    return np.concatenate(out) if out else np.zeros(0)


def common_residual(central, noncentral, corr) -> dict:
    """Both models' RMS ray-point distance on the SAME observations (the seed's Table 3 columns).

    The observations are those of the images posed by both, at the pixels with a ray in both
    that are seen in >= 3 of these images (a free line needs 3 points to have a residual): the
    non-central bundle adjustment's own data. Both calibrations share the reference image (the
    non-central one starts from the central one), so their poses are in one frame.

    Returns:
        dict ``images``, ``rays``, ``points`` (counts of the common set), ``scene_size`` (the
        central calibration's), ``rms_percent_central``, ``rms_percent_noncentral``, ``ratio``
        (C / NC); NaN entries when either calibration failed.
    """
    nan = dict(images=0, rays=0, points=0, scene_size=np.nan, rms_percent_central=np.nan,
               rms_percent_noncentral=np.nan, ratio=np.nan)
    if not (central.success and noncentral.success):
        return nan
    P, V = corr.dense()
    images = np.flatnonzero(central.posed & noncentral.posed)
    pixels = np.flatnonzero(central.valid & noncentral.valid & (V[images].sum(axis=0) >= 3))
    if images.size == 0 or pixels.size == 0:
        return nan
    size = central.statistics.scene_size
    rc = float(np.sqrt(np.mean(_distances(central, P, V, images, pixels) ** 2)))
    rn = float(np.sqrt(np.mean(_distances(noncentral, P, V, images, pixels) ** 2)))
    return dict(images=int(images.size), rays=int(pixels.size), points=int(V[np.ix_(images, pixels)].sum()),
                scene_size=size, rms_percent_central=100 * rc / size, rms_percent_noncentral=100 * rn / size,
                ratio=rc / max(rn, 1e-300))
