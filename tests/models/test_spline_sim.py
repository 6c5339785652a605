"""Simulated devices through their own models and through splines (issue 10, simulated devices).

The full measurement (every device, the corner route, the per-pixel model, several seeds) is
benchmarks/bench_spline_sim.py; these are its fast, seeded checks:

- noise-free: the device's own parametric model, bundle-adjusted on sparse board corners from
  a perturbed start, reproduces the device's rays to 1e-9 rad;
- 0.2 px noise: a central spline started from the true-class fit stays within 1.5x of that
  fit's ray error (the Monte-Carlo floor of these corners);
- non-central: a line-field spline represents each camera of a rig and the spherical mirror
  away from its silhouette.
"""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.corner_bundle import CornerTable, adjust
from raycam.models import KannalaBrandt, SplineAxial, SplineCentral, SplineNoncentral, UnifiedOmni
from raycam.models.fit import fit_parametric
from raycam.sim.corner_views import board_points, simulate_corner_views

BOARD = board_points(10, 8, 0.03)


def _grid(width, height, step=16.0):
    return np.stack(np.meshgrid(np.arange(0.0, width, step), np.arange(0.0, height, step)), -1).reshape(-1, 2)


#: z -> -z: a mirror reflects the image once, so the camera models fit the mirrors' rays in a
#: mirrored frame (and a calibration from planar boards returns that mirror image)
FLIP = np.diag([1.0, 1.0, -1.0])
MIRRORS = ("hyperbolic-mirror", "parabolic-mirror")


def _device_directions(dev, pixels):
    """The device's ray directions, mirrored for the catadioptric devices."""
    r, ok = dev.rays(pixels)
    return (r.directions @ FLIP if dev.name in MIRRORS else r.directions), ok


def _views(dev, n, seed, max_angle, noise_px=0.0):
    cs, poses = simulate_corner_views(dev, n, np.random.default_rng(seed), board=BOARD, distance=0.5,
                                      max_angle_rad=max_angle, noise_px=noise_px)
    if dev.name not in MIRRORS:
        return CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views]), poses
    # the mirrored frame: the board's y and the poses conjugated, x_cam' = F R F (F X) + F t
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points @ FLIP for v in cs.views])
    return table, type(poses)(FLIP @ poses.R @ FLIP, poses.t @ FLIP, check=False)


def _angles(cam, dev, pixels, align: bool):
    """Angles between the camera's and the device's rays (after the best rotation if ``align``)."""
    dt, okt = _device_directions(dev, pixels)
    de, oke = cam.unproject(pixels)
    ok = okt & oke
    de, dt = de[ok], dt[ok]
    if align:
        U, _, Vt = np.linalg.svd(dt.T @ de)
        de = de @ (U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt).T
    return np.arctan2(np.linalg.norm(np.cross(de, dt), axis=1), np.sum(de * dt, axis=1)), ok


def _own_fit(dev, model):
    """The device's own parametric model fitted to its rays (the truth, to ~1e-12)."""
    q = _grid(dev.width, dev.height, 16.0)
    d, ok = _device_directions(dev, q)
    cam = fit_parametric(q[ok], d[ok], model, dev.width, dev.height).camera
    if not isinstance(cam, UnifiedOmni):
        return cam
    # the mirrors are unified models without distortion (the fit above may stop in a
    # distorted local minimum): refine the five parameters on the pixel error
    from scipy.optimize import least_squares

    def residuals(p):
        pix, valid = UnifiedOmni(dev.width, dev.height, *p).project(d[ok])
        return np.where(valid[:, None], pix - q[ok], 1e3).ravel()

    p = least_squares(residuals, cam.params[:5], xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    return UnifiedOmni(dev.width, dev.height, *p)


CASES = {  # device -> (own model, board angle from the axis)
    "fisheye": ("kannala-brandt", 1.5),
    "hyperbolic-mirror": ("unified", 1.4),
    "parabolic-mirror": ("unified", 1.4),
}


@pytest.mark.parametrize("name", list(CASES))
def test_own_model_recovers_the_device_noise_free(name):
    dev = sim.device(name)
    model, max_angle = CASES[name]
    truth = _own_fit(dev, model)
    ang, ok = _angles(truth, dev, _grid(dev.width, dev.height), align=False)
    assert ok.sum() > 300 and ang.max() < 1e-9  # the device is exactly this model
    table, poses = _views(dev, 8, 1, max_angle)
    rng = np.random.default_rng(2)
    start = truth.with_params(truth.params * (1 + 1e-3 * rng.standard_normal(len(truth.params))))
    R0 = np.array([R @ _small_rotation(rng) for R in poses.R])
    res = adjust(start, table, R0, poses.t * (1 + 1e-3), loss="squared", max_iterations=100, tolerance=1e-15)
    assert np.sqrt(np.mean(res.errors_px ** 2)) < 1e-8
    ang, ok = _angles(res.model, dev, _grid(dev.width, dev.height), align=False)
    assert ang.max() < 1e-9, f"{name}: max ray error {ang.max():.2e} rad"


def _small_rotation(rng, sigma=1e-3):
    from raycam.geometry import so3_exp

    return so3_exp(sigma * rng.standard_normal(3))


def test_wrong_model_class_is_not_exact():
    """The exactness above is a property of the model class: Kannala-Brandt without its
    distortion terms (an equidistant lens) cannot fit the hyperbolic mirror to 1e-9."""
    dev = sim.device("hyperbolic-mirror")
    q = _grid(dev.width, dev.height, 8.0)
    d, ok = _device_directions(dev, q)
    fit = fit_parametric(q[ok], d[ok], "kannala-brandt", dev.width, dev.height)
    equidistant = KannalaBrandt(dev.width, dev.height, *fit.camera.params[:4])
    ang, _ = _angles(equidistant, dev, _grid(dev.width, dev.height), align=False)
    assert ang.max() > 1e-3


def test_spline_within_1p5x_of_the_floor_at_0p2px():
    """Seeded: the hyperbolic mirror, 14 views at 0.2 px. The floor is the unified model (the
    true class) adjusted on the noisy corners; the spline starts from it (grid over the data
    region) and is adjusted on the same corners with its smoothness prior."""
    from raycam.calib.corners import _spline_start

    dev = sim.device("hyperbolic-mirror")
    truth = _own_fit(dev, "unified")
    assert isinstance(truth, UnifiedOmni) and len(truth.params) == 5
    table, poses = _views(dev, 14, 0, 1.4, noise_px=0.2)
    floor = adjust(truth, table, poses.R, poses.t, loss="squared", max_iterations=100, tolerance=1e-12)
    spline = _spline_start(floor.model, table.pixels, 6, 5.0)
    assert isinstance(spline, SplineCentral)
    fit = adjust(spline, table, floor.R, floor.t, loss="squared", max_iterations=100, tolerance=1e-9)
    px = _grid(dev.width, dev.height, 8.0)
    covered = spline.in_domain(px)
    e_spline, _ = _angles(fit.model, dev, px[covered], align=True)
    e_floor, _ = _angles(floor.model, dev, px[covered], align=True)
    rms_s, rms_f = np.sqrt(np.mean(e_spline ** 2)), np.sqrt(np.mean(e_floor ** 2))
    # the training residual is the noise's (0.2 px per coordinate: ~0.28 px Euclidean RMS)
    assert 0.2 < np.sqrt(np.mean(fit.errors_px ** 2)) < 0.35
    print(f"spline {rms_s:.3e} rad, floor {rms_f:.3e} rad, ratio {rms_s / rms_f:.3f}")
    assert 1e-5 < rms_f < rms_s < 1.5 * rms_f, (rms_s, rms_f)


class _SubImage:
    """One camera of a side-by-side rig image, as its own device."""

    def __init__(self, rig, k):
        (u0, u1), self.rig = rig.sub_image_bounds()[k], rig
        self.u0, self.width, self.height = u0 + 0.5, int(round(u1 - u0)), rig.height

    def rays(self, pixels):
        return self.rig.rays(np.asarray(pixels, float) + [self.u0, 0.0])


def _line_errors(model, dev, pixels, depth=0.5):
    r0, ok0 = dev.rays(pixels)
    r1, ok1 = model.rays(pixels)
    ok = ok0 & ok1
    d0, d1 = r0.directions[ok], r1.directions[ok]
    ang = np.arccos(np.clip(np.sum(d0 * d1, axis=1), -1.0, 1.0))
    v = r0.origins[ok] + depth * d0 - r1.origins[ok]
    return ang, np.linalg.norm(v - np.sum(v * d1, axis=1, keepdims=True) * d1, axis=1), ok


@pytest.mark.parametrize("name", ["stereo-rig", "three-camera-rig"])
def test_noncentral_spline_per_rig_camera(name):
    """One non-central spline per camera of the rig represents it to ~1e-6 rad, 1e-6 m at
    0.5 m (a spline across the gap between the images cannot: it is a jump)."""
    rig = sim.device(name)
    for k in range(len(rig.sub_image_bounds())):
        cam = _SubImage(rig, k)
        model = SplineNoncentral.from_camera(cam, grid=8)
        ang, dist, ok = _line_errors(model, cam, _grid(cam.width, cam.height, 7.0))
        assert ok.mean() > 0.95
        assert ang.max() < 1e-5 and dist.max() < 1e-5, (k, ang.max(), dist.max())
    whole = SplineNoncentral.from_camera(rig, grid=8)
    ang, _, _ = _line_errors(whole, rig, _grid(rig.width, rig.height, 7.0))
    assert ang.max() > 0.1


def test_axial_spline_represents_the_spherical_mirror_inside_its_rim():
    """The mirror ball: within 80 % of the silhouette's radius an axial spline with 8 knots
    gives the rays to ~1e-3 rad (16 knots: 3e-4); at the rim, where the reflected direction
    changes without bound, it cannot (measured max 0.18 rad beyond 95 % of the radius)."""
    dev = sim.device("spherical-mirror")
    px = _grid(dev.width, dev.height, 5.0)
    rr = np.linalg.norm(px - (dev.width - 1) / 2.0, axis=1) / dev.image_radius
    errs = {}
    for knots in (8, 16):
        model = SplineAxial.from_camera(dev, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=knots)
        ang, dist, ok = _line_errors(model, dev, px)
        inner = rr[ok] < 0.8
        errs[knots] = np.sqrt(np.mean(ang[inner] ** 2))
        assert np.sqrt(np.mean(dist[inner] ** 2)) < 2e-3  # metres at 0.5 m
        assert ang[rr[ok] > 0.95].max() > 10 * errs[knots]
    assert errs[8] < 2e-3 and errs[16] < 0.5 * errs[8]
