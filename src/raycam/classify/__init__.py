"""Camera hierarchy (seed section 2, Table 1): which points and lines meet all rays of a camera.

:func:`classify` fits the entities of every class of the hierarchy to a ray set and selects
the class that explains the rays within the noise (a chi-square test per class, then the
simplest accepted class). See docs/classify.md.
"""

from __future__ import annotations

import numpy as np

from .._validate import check_finite, check_options_type, check_positive
from ..geometry import Rays
from .fits import Frame
from .hierarchy import CLASS_NAMES, CLASSES, CandidateFit, Classification, ClassifyOptions, ClassSpec, select

__all__ = ["classify", "Classification", "ClassifyOptions", "CandidateFit", "ClassSpec", "CLASSES", "CLASS_NAMES", "MIN_RAYS"]

MIN_RAYS = 8
"""Fewest rays accepted: the x-slit (8 parameters, 2 residuals per ray) needs 5, and a
decision needs residual degrees of freedom in every fit."""


def classify(rays: Rays, noise_level: float, *, scene_scale: float | None = None,
             options: ClassifyOptions | None = None) -> Classification:
    """The class of seed Table 1 that explains the rays within the noise.

    Every class is fitted by least squares (linear initialisation from the mid-point system or
    the null space of the reciprocal-product system on the Klein quadric, then nonlinear
    refinement of the summed squared ray-entity distances); each class is tested (chi-square
    of its residuals against sigma) and the simplest accepted class is selected
    (docs/classify.md).

    Args:
        rays: (N,) rays in one frame, N >= ``MIN_RAYS``; all finite (drop invalid pixels first).
        noise_level: sigma > 0, scene units: the standard deviation, per axis perpendicular to
            the ray, of the displacement of a measured ray from the true ray, at the places
            where the ray meets the entities of its class. Under this noise a ray's distance
            from the true centre is sigma * sqrt(chi2_2), from the true axis sigma * |N(0,1)|.
            Must be positive: the criterion weighs squared residuals by 1 / sigma^2, and exact
            rays still carry rounding (pass e.g. 1e-9 * scene_scale for synthetic exact rays).
        scene_scale: the length (scene units) that turns angular deviations into distances
            (planar classes, lines and points at infinity, the two points of a single ray): the
            typical distance from the entities at which the rays were measured. Default: the
            RMS distance of the ray origins from their centroid; required when all origins
            coincide (e.g. a pinhole's rays all start at its centre).
        options: :class:`ClassifyOptions` (test significance, sigma tolerance).

    Returns:
        :class:`Classification` (frozen): the class, its entities in the frame of the rays,
        every candidate's fit and statistics, and ``str(result)`` a one-line summary that
        names the nearest simpler class and the measured deviation from it.

    Raises:
        TypeError: ``rays`` is not a :class:`raycam.geometry.Rays`, or a number is not a number.
        ValueError: fewer than ``MIN_RAYS`` rays, NaN/inf in the rays (first bad row named),
            sigma <= 0, scene_scale <= 0 or missing when all origins coincide.
    """
    fn = "classify"
    if not isinstance(rays, Rays):
        raise TypeError(f"{fn}: rays must be a raycam.geometry.Rays, got {type(rays).__name__}")
    sigma = check_positive(fn, "noise_level", noise_level)
    o = np.ascontiguousarray(rays.origins, dtype=np.float64)
    d = np.ascontiguousarray(rays.directions, dtype=np.float64)
    n = o.shape[0]
    if n < MIN_RAYS:
        raise ValueError(f"{fn}: rays needs at least {MIN_RAYS} rays, got {n}")
    check_finite(fn, "rays.origins", o)
    check_finite(fn, "rays.directions", d)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    centre = o.mean(axis=0)
    if scene_scale is None:
        s = float(np.sqrt(np.mean(np.sum((o - centre) ** 2, axis=1))))
        if not s > 1e-12 * max(1.0, float(np.abs(o).max())):
            raise ValueError(f"{fn}: scene_scale is required when all ray origins coincide (got origins with spread {s:.3g})")
    else:
        s = check_positive(fn, "scene_scale", scene_scale)
    options = check_options_type(fn, options, ClassifyOptions)
    return select(Frame(centre=centre, scale=s, o=(o - centre) / s, d=d), sigma, options)
