"""The device registry: ``device(name, **params)`` builds a ray-traced device with defaults.

Scene units are metres: mirrors are a few centimetres, rigs have a 12 cm baseline, so a
calibration target of ~0.3 m at 0.5-1.5 m is a plausible scene for every device.
"""

from __future__ import annotations

import inspect
from typing import Callable

import numpy as np

from .._validate import check_choice, check_positive
from ..geometry import Pose, so3_exp
from .cameras import (
    Catadioptric,
    Device,
    Fisheye,
    NoncentralFisheye,
    Omnivergent,
    Pinhole,
    Pushbroom,
    Rig,
    Row,
    XSlit,
    quadric_first_hit,
)

__all__ = ["DEVICES", "SEED_DEVICES", "device"]

_Z_AXIS = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])


def _everywhere(P: np.ndarray) -> np.ndarray:
    return np.ones(len(P), dtype=bool)


def _K(f: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def _fit_radius(width: int, height: int) -> float:
    """Radius (px) of the largest centred circle, 2 px inside the image."""
    return min(width, height) / 2.0 - 2.0


def pinhole(width: int = 640, height: int = 480, f: float = 500.0,
            cx: float | None = None, cy: float | None = None) -> Pinhole:
    """A perspective camera, principal point at the image centre by default."""
    f = check_positive("device('pinhole')", "f", f)
    cx = (width - 1) / 2.0 if cx is None else float(cx)
    cy = (height - 1) / 2.0 if cy is None else float(cy)
    return Pinhole(_K(f, cx, cy), width, height)


def fisheye(width: int = 640, height: int = 480, fov_deg: float = 190.0) -> Fisheye:
    """A circular equidistant fisheye whose image circle fits the image."""
    th = np.radians(check_positive("device('fisheye')", "fov_deg", fov_deg)) / 2
    return Fisheye(_fit_radius(width, height) / th, (width - 1) / 2.0, (height - 1) / 2.0, width, height, th)


def fisheye_noncentral(width: int = 640, height: int = 480, fov_deg: float = 190.0,
                       pupil_shift: float = 0.005) -> NoncentralFisheye:
    """An equidistant fisheye whose entrance pupil moves ``pupil_shift`` (m) forward at the rim."""
    th = np.radians(check_positive("device('fisheye-noncentral')", "fov_deg", fov_deg)) / 2
    return NoncentralFisheye(_fit_radius(width, height) / th, (width - 1) / 2.0, (height - 1) / 2.0,
                             width, height, th, pupil_shift)


def spherical_mirror(width: int = 480, height: int = 480, radius: float = 0.05,
                     distance: float = 0.15) -> Catadioptric:
    """A pinhole on the axis of a mirror sphere (centre ``distance`` ahead), seeing the whole sphere."""
    R = check_positive("device('spherical-mirror')", "radius", radius)
    D = check_positive("device('spherical-mirror')", "distance", distance)
    if D <= R:
        raise ValueError(f"device('spherical-mirror'): distance must exceed radius, got {D!r} <= {R!r}")
    Q = np.diag([1.0, 1.0, 1.0, D * D - R * R])
    Q[2, 3] = Q[3, 2] = -D
    r_img = _fit_radius(width, height)
    f = r_img / np.tan(np.arcsin(R / D))
    return Catadioptric(
        "spherical-mirror", f"pinhole f={f:.1f} px on the axis of a mirror sphere r={R:g} at distance {D:g}; "
        f"axis = optical axis (z); rim = the sphere's silhouette, {r_img:.1f} px",
        width, height, Q, _everywhere, _everywhere, "axial",
        {"points": np.zeros((0, 3)), "lines": _Z_AXIS.copy()},
        K=_K(f, (width - 1) / 2.0, (height - 1) / 2.0), radial=True, image_radius=r_img)


def _hyperbolic(width: int, height: int, a: float, c: float, max_elevation_deg: float,
                offset: tuple[float, float, float] | None):
    func = "device('hyperbolic-mirror')" if offset is None else "device('hyperbolic-mirror-misaligned')"
    a = check_positive(func, "a", a)
    c = check_positive(func, "c", c)
    if a >= c:
        raise ValueError(f"{func}: a must be smaller than c (a hyperbola has c > a), got a={a!r}, c={c!r}")
    b2 = c * c - a * a
    # (z - c)^2 / a^2 - (x^2 + y^2) / b^2 = 1, times a^2 b^2; foci (0,0,0) and (0,0,2c)
    Q = np.diag([-a * a, -a * a, b2, b2 * c * c - a * a * b2])
    Q[2, 3] = Q[3, 2] = -b2 * c
    F2 = np.array([0.0, 0.0, 2 * c])
    el = np.radians(max_elevation_deg)
    rim_pt = F2 + quadric_first_hit(F2[None], np.array([[np.cos(el), 0.0, np.sin(el)]]), Q,
                                 lambda P: P[:, 2] > c)[0] * np.array([np.cos(el), 0.0, np.sin(el)])
    z_rim = rim_pt[2]

    def sheet(P: np.ndarray) -> np.ndarray:
        return P[:, 2] > c

    def rim(P: np.ndarray) -> np.ndarray:
        return P[:, 2] <= z_rim

    r_img = _fit_radius(width, height)
    f = r_img / (rim_pt[0] / rim_pt[2])
    K = _K(f, (width - 1) / 2.0, (height - 1) / 2.0)
    desc = (f"pinhole f={f:.1f} px at the far focus (0,0,0) of a hyperboloid a={a:g}, c={c:g}; "
            f"effective viewpoint = near focus (0,0,{2 * c:g}); rim {max_elevation_deg:g} deg above the "
            f"focal plane, {r_img:.1f} px")
    aligned = Catadioptric("hyperbolic-mirror", desc, width, height, Q, sheet, rim, "central",
                           {"points": F2[None].copy(), "lines": np.zeros((0, 6))}, K=K, focus=F2,
                           image_radius=r_img)
    if offset is None:
        return aligned
    off = np.asarray(offset, dtype=np.float64)
    if off.shape != (3,) or not np.isfinite(off).all():
        raise ValueError(f"{func}: offset must be 3 finite numbers (m), got {offset!r}")
    desc = (f"as hyperbolic-mirror but the pinhole is displaced by {np.array2string(off, precision=4)} "
            f"from the far focus: rays miss the near focus (slightly non-central)")
    return Catadioptric("hyperbolic-mirror-misaligned", desc, width, height, Q, sheet, rim, "noncentral",
                        {"points": np.zeros((0, 3)), "lines": np.zeros((0, 6))}, K=K,
                        camera_center=off, guide=aligned)


def hyperbolic_mirror(width: int = 480, height: int = 480, a: float = 0.03, c: float = 0.05,
                      max_elevation_deg: float = 20.0) -> Catadioptric:
    """A pinhole at the far focus of a hyperboloidal mirror (foci 2c apart): central."""
    return _hyperbolic(width, height, a, c, max_elevation_deg, None)


def hyperbolic_mirror_misaligned(width: int = 480, height: int = 480, a: float = 0.03, c: float = 0.05,
                                 max_elevation_deg: float = 20.0,
                                 offset: tuple[float, float, float] = (0.002, 0.0, 0.0)) -> Catadioptric:
    """The hyperbolic mirror with the pinhole ``offset`` (m) off the far focus: slightly non-central."""
    return _hyperbolic(width, height, a, c, max_elevation_deg, tuple(offset))


def parabolic_mirror(width: int = 480, height: int = 480, h: float = 0.02, focus_distance: float = 0.1,
                     max_elevation_deg: float = 20.0) -> Catadioptric:
    """An orthographic camera (rays along +z from z = 0) looking at a paraboloid: central at its focus."""
    h = check_positive("device('parabolic-mirror')", "h", h)
    zF = check_positive("device('parabolic-mirror')", "focus_distance", focus_distance)
    if zF <= h / 2:
        raise ValueError("device('parabolic-mirror'): focus_distance must exceed h/2 (the vertex lies at zF - h/2)")
    # rho^2 = 2 h (z - zF) + h^2: focus (0,0,zF), vertex zF - h/2, opening away from the camera
    Q = np.zeros((4, 4))
    Q[0, 0] = Q[1, 1] = 1.0
    Q[2, 3] = Q[3, 2] = -h
    Q[3, 3] = 2 * h * zF - h * h
    F = np.array([0.0, 0.0, zF])
    el = np.radians(max_elevation_deg)
    w = np.array([[np.cos(el), 0.0, np.sin(el)]])
    rim = F + quadric_first_hit(F[None], w, Q, _everywhere)[0] * w[0]
    z_rim = rim[2]
    r_img = _fit_radius(width, height)
    scale = rim[0] / r_img
    desc = (f"orthographic camera ({scale * 1e3:.4g} mm/px) looking along the axis of a paraboloid "
            f"(focal parameter h={h:g}); effective viewpoint = focus (0,0,{zF:g}); rim {max_elevation_deg:g} deg "
            f"above the focal plane, {r_img:.1f} px")
    return Catadioptric("parabolic-mirror", desc, width, height, Q, _everywhere, lambda P: P[:, 2] <= z_rim, "central",
                        {"points": F[None].copy(), "lines": np.zeros((0, 6))},
                        ortho_scale=scale, ortho_center=((width - 1) / 2.0, (height - 1) / 2.0), focus=F,
                        image_radius=r_img)


def _ry(deg: float) -> np.ndarray:
    return so3_exp([0.0, np.radians(deg), 0.0])


def _rx(deg: float) -> np.ndarray:
    return so3_exp([np.radians(deg), 0.0, 0.0])


def stereo_rig(width: int = 320, height: int = 240, f: float = 300.0, baseline: float = 0.12,
               gap: int = 8) -> Rig:
    """Two parallel pinholes ``baseline`` apart on the x axis, images side by side: axial (the baseline)."""
    b = check_positive("device('stereo-rig')", "baseline", baseline)
    cam = pinhole(width, height, f)
    poses = [Pose(np.eye(3), [-b / 2, 0.0, 0.0]), Pose(np.eye(3), [b / 2, 0.0, 0.0])]
    return Rig("stereo-rig", [cam, cam], poses, gap, "axial",
               {"points": np.zeros((0, 3)), "lines": np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])})


def three_camera_rig(width: int = 240, height: int = 240, f: float = 240.0, baseline: float = 0.12,
                     gap: int = 8) -> Rig:
    """Three pinholes on a triangle (two on the x axis, one above), slightly divergent: non-central."""
    b = check_positive("device('three-camera-rig')", "baseline", baseline)
    cam = pinhole(width, height, f)
    poses = [Pose(_ry(-15.0), [-b / 2, 0.0, 0.0]), Pose(_ry(15.0), [b / 2, 0.0, 0.0]),
             Pose(_rx(10.0), [0.0, -0.8 * b, 0.0])]
    return Rig("three-camera-rig", [cam, cam, cam], poses, gap, "noncentral",
               {"points": np.zeros((0, 3)), "lines": np.zeros((0, 6))})


def x_slit(width: int = 400, height: int = 300, z1: float = 0.04, z2: float = 0.08,
           pitch: float = 2e-4) -> XSlit:
    """Crossed slits along x (at z1) and along y (at z2) in front of a sensor at z = 0."""
    return XSlit(z1, z2, pitch, width, height)


def pushbroom(width: int = 400, height: int = 300, f: float = 350.0, speed: float = 0.002) -> Pushbroom:
    """A line sensor (f px) moving ``speed`` m per row along y."""
    return Pushbroom(f, speed, width, height)


def central_1d(width: int = 640, f: float = 500.0) -> Row:
    """One row of pixels of a pinhole: rays through one point, in one plane (y = 0)."""
    f = check_positive("device('central-1d')", "f", f)
    base = Pinhole(_K(f, (width - 1) / 2.0, 0.0), width, 1)
    # witnesses: the centre, and a line of the ray plane y = 0 not through the centre
    ent = {"points": np.zeros((1, 3)), "lines": np.array([[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]])}
    return Row("central-1d", base, 0.0, "central-1d", ent,
               f"one pinhole row, f={f:g} px, cx={(width - 1) / 2.0:g}: rays through (0,0,0) in the plane y=0")


def noncentral_1d(width: int = 480, radius: float = 0.05, distance: float = 0.15) -> Row:
    """The row through the image centre of the spherical mirror: rays in the meridian plane
    y = 0, not concurrent (spherical aberration)."""
    base = spherical_mirror(width, width, radius, distance)
    X, Z = np.eye(3)[0], np.eye(3)[2]
    # witnesses: three lines of the ray plane y = 0 without a common point
    lines = np.array([np.r_[Z, 0.0, 0.0, 0.0], np.r_[X, 0.0, 0.0, 0.0],
                      np.r_[(X + Z) / np.sqrt(2), np.cross(distance * Z, (X + Z) / np.sqrt(2))]])
    return Row("noncentral-1d", base, (width - 1) / 2.0, "noncentral-1d", {"points": np.zeros((0, 3)), "lines": lines},
               f"the central row of spherical-mirror({width}x{width}, radius={radius:g}, distance={distance:g}): "
               "rays in the meridian plane y=0, not through one point")


def omnivergent(width: int = 720, height: int = 240, radius: float = 0.1, f: float = 200.0) -> Omnivergent:
    """A concentric-mosaic panorama: rays tangent to a circle of ``radius`` (m) (seed Fig. 1d)."""
    return Omnivergent(radius, f, width, height)


def _renamed(dev: Device, name: str, why: str) -> Device:
    dev.name = name
    dev.seed_regime = why
    return dev


# The seed-regime devices (issue 13). The seed's Table 3 measured, on real devices, how far the
# central model is from the data: the spherical mirror's central residual 8x its non-central
# one (2.94 vs 0.37 % of the scene), the fisheye and the hyperbolic mirror close to central
# (0.12 / 0.10 and 0.40 / 0.34 %). The devices above are far from that regime at the scale of
# a 0.39 m board 0.3-1 m away (the sphere's noise-free central residual is 0.005 % there).
# These keep the constructions and choose size and working distance (with the session of
# raycam.experiments.seed_regime.SESSIONS) so that the measurable properties match; the
# measurements are in docs/devices.md.
def seed_spherical_mirror(width: int = 480, height: int = 480, radius: float = 0.08,
                          distance: float = 0.2) -> Catadioptric:
    """A mirror ball 16 cm across, the pinhole 12 cm from its surface; calibrated with grids 4-8
    cm from the mirror (the scene a few ball radii): central residual >= 3x the non-central one."""
    return _renamed(spherical_mirror(width, height, radius, distance), "seed-spherical-mirror",
                    "sphere C/NC residual ratio >= 3 (seed: 2.94 / 0.37 %)")


def seed_fisheye(width: int = 640, height: int = 480, fov_deg: float = 190.0,
                 pupil_shift: float = 0.002) -> NoncentralFisheye:
    """A 190 deg fisheye whose entrance pupil moves 2 mm along the axis towards the rim (real
    fisheye lenses move it by millimetres): close to central, C and NC residuals within 10 %."""
    return _renamed(fisheye_noncentral(width, height, fov_deg, pupil_shift), "seed-fisheye",
                    "close to central (seed: 0.12 / 0.10 %)")


def seed_hyperbolic_mirror(width: int = 480, height: int = 480, a: float = 0.03, c: float = 0.05,
                           max_elevation_deg: float = 20.0,
                           offset: tuple[float, float, float] = (0.001, 0.0, 0.0)) -> Catadioptric:
    """The hyperbolic mirror with the pinhole 1 mm off the far focus (an imprecise setup, as the
    seed suspects): close enough to central that the non-central model overfits (measured: with
    2 mm the non-central model already predicts the turntable slightly better)."""
    return _renamed(hyperbolic_mirror_misaligned(width, height, a, c, max_elevation_deg, offset),
                    "seed-hyperbolic-mirror", "close to central (seed: 0.40 / 0.34 %)")


def seed_eye_pinhole(width: int = 480, height: int = 480, radius: float = 0.0078,
                     distance: float = 0.05) -> Catadioptric:
    """Stand-in for the seed's Eye+Pinhole: a pinhole 5 cm from a cornea-sized mirror sphere
    (r = 7.8 mm, the human cornea's curvature), seeing its reflection of the scene."""
    return _renamed(spherical_mirror(width, height, radius, distance), "seed-eye-pinhole",
                    "a pinhole viewing a cornea-like curved mirror (seed: 3 images, 29 rays)")


DEVICES: dict[str, Callable[..., Device]] = {
    "pinhole": pinhole,
    "fisheye": fisheye,
    "fisheye-noncentral": fisheye_noncentral,
    "spherical-mirror": spherical_mirror,
    "hyperbolic-mirror": hyperbolic_mirror,
    "hyperbolic-mirror-misaligned": hyperbolic_mirror_misaligned,
    "parabolic-mirror": parabolic_mirror,
    "stereo-rig": stereo_rig,
    "three-camera-rig": three_camera_rig,
    "x-slit": x_slit,
    "pushbroom": pushbroom,
    "central-1d": central_1d,
    "noncentral-1d": noncentral_1d,
    "omnivergent": omnivergent,
    "seed-spherical-mirror": seed_spherical_mirror,
    "seed-fisheye": seed_fisheye,
    "seed-hyperbolic-mirror": seed_hyperbolic_mirror,
    "seed-eye-pinhole": seed_eye_pinhole,
}
#: the devices in the regime of the seed's real cameras (Table 3), keyed by the seed's name
SEED_DEVICES = {"Fisheye": "seed-fisheye", "Sphere": "seed-spherical-mirror",
                "Hyperbolic": "seed-hyperbolic-mirror", "Eye+Pinhole": "seed-eye-pinhole"}


def device(name: str, **params) -> Device:
    """Build the simulated device ``name`` (one of :data:`DEVICES`) with optional parameters.

    Raises:
        ValueError: unknown name (the choices are listed) or unknown/invalid parameter
            (the accepted parameters are listed).
    """
    if not isinstance(name, str):
        raise TypeError(f"device: name must be a string, got {type(name).__name__}")
    check_choice("device", "name", name, DEVICES)
    factory = DEVICES[name]
    accepted = list(inspect.signature(factory).parameters)
    for key in params:
        if key not in accepted:
            raise ValueError(f"device: unknown parameter {key!r} for {name!r}; accepted: {', '.join(accepted)}")
    return factory(**params)
