"""Classifying the simulated devices of :mod:`raycam.sim` (the CLI and the confusion table).

The noise model is the one :func:`raycam.classify.classify` assumes, produced the way a
calibration produces rays: each ray is re-drawn through two of its points, its origin and the
point ``distance`` further along it (where a calibration target would be), each displaced by
isotropic N(0, sigma^2 I3).
"""

from __future__ import annotations

import numpy as np

from .._validate import check_positive
from ..geometry import Rays
from . import classify
from .hierarchy import Classification

__all__ = ["perturb_rays", "device_rays", "classify_device"]


def perturb_rays(rays: Rays, sigma: float, rng: np.random.Generator, *, distance: float = 1.0) -> Rays:
    """Rays through ``o + e1`` and ``o + distance d + e2`` with e1, e2 ~ N(0, sigma^2 I3).

    Args:
        rays: (N,) exact rays.
        sigma: displacement standard deviation per axis (scene units), >= 0.
        rng: the random generator.
        distance: separation of the two displaced points along each ray (scene units).
    """
    sigma = check_positive("perturb_rays", "sigma", sigma, allow_zero=True)
    distance = check_positive("perturb_rays", "distance", distance)
    a = rays.origins + sigma * rng.standard_normal(rays.origins.shape)
    b = rays.origins + distance * rays.directions + sigma * rng.standard_normal(rays.origins.shape)
    return Rays(a, b - a)


def device_rays(device, step: int = 8) -> Rays:
    """The exact rays of a :mod:`raycam.sim` device at its valid pixels on a grid of ``step``."""
    rays, valid = device.rays(device.pixels(step))
    return rays[valid]


def classify_device(device, noise_level: float, rng: np.random.Generator, *, step: int = 8,
                    distance: float = 1.0) -> Classification:
    """Classify a simulated device from its rays at every ``step``-th pixel with noise.

    Args:
        device: a :mod:`raycam.sim` device (``rays(pixels)``, ``pixels(step)``).
        noise_level: sigma (scene units, metres for raycam.sim), see :func:`perturb_rays`.
        rng: the random generator of the noise.
        step: pixel grid step.
        distance: where the second point of each ray is measured; also the scene scale.
    """
    noise_level = check_positive("classify_device", "noise_level", noise_level)
    rays = perturb_rays(device_rays(device, step), noise_level, rng, distance=distance)
    return classify(rays, noise_level, scene_scale=distance)
