"""Simulated devices: ray-trace consistency, round trips, rims, physics and true classes."""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from raycam.geometry import Rays, point_line_distance, reciprocal_product

NAMES = [
    "pinhole", "fisheye", "fisheye-noncentral", "spherical-mirror", "hyperbolic-mirror",
    "hyperbolic-mirror-misaligned", "parabolic-mirror", "stereo-rig", "three-camera-rig",
    "x-slit", "pushbroom", "central-1d", "noncentral-1d", "omnivergent",
    "seed-spherical-mirror", "seed-fisheye", "seed-hyperbolic-mirror", "seed-eye-pinhole",
]
CLASSES = {"noncentral", "central", "single-ray", "axial", "central-1d", "x-slit",
           "two-coplanar-lines", "noncentral-1d"}
RADIAL = ["fisheye", "fisheye-noncentral", "spherical-mirror", "hyperbolic-mirror", "parabolic-mirror"]

_CACHE: dict[str, sim.Device] = {}


def dev(name: str) -> sim.Device:
    if name not in _CACHE:
        _CACHE[name] = sim.device(name)
    return _CACHE[name]


def sample_pixels(d: sim.Device, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Random sub-pixel positions inside the mask (integer mask pixel + jitter, kept if valid)."""
    base = d.pixels(1)
    uv = base[rng.integers(len(base), size=n)] + rng.uniform(-0.5, 0.5, size=(n, 2))
    if d.is_1d:
        uv[:, 1] = 0.0
    _, ok = d.rays(uv)
    return uv[ok]


# registry -------------------------------------------------------------------------------
def test_registry_names_match_contract():
    assert list(sim.DEVICES) == NAMES


def test_unknown_device_lists_choices():
    with pytest.raises(ValueError, match="device: name must be one of 'pinhole', 'fisheye'.*got 'kinect'"):
        sim.device("kinect")


def test_unknown_parameter_lists_accepted():
    with pytest.raises(ValueError, match="unknown parameter 'focal'.*accepted: width, height, f"):
        sim.device("pinhole", focal=3)


@pytest.mark.parametrize("name,params,arg", [
    ("pinhole", {"f": -1.0}, "f"),
    ("pinhole", {"width": 0}, "width"),
    ("spherical-mirror", {"radius": 0.2, "distance": 0.1}, "distance"),
    ("hyperbolic-mirror", {"a": 0.06, "c": 0.05}, "a"),
    ("x-slit", {"z1": 0.05, "z2": 0.05}, "z1"),
    ("pushbroom", {"speed": 0.0}, "speed"),
    ("fisheye", {"fov_deg": float("nan")}, "fov_deg"),
    ("hyperbolic-mirror-misaligned", {"offset": (1.0, 2.0)}, "offset"),
])
def test_bad_parameters_name_the_argument(name, params, arg):
    with pytest.raises(ValueError, match=arg):
        sim.device(name, **params)


@pytest.mark.parametrize("name", NAMES)
def test_repr_is_informative(name):
    text = repr(dev(name))
    d = dev(name)
    assert name in text and d.true_class in text and f"{d.width}x{d.height}" in text
    assert d.true_class in CLASSES


def test_spherical_mirror_repr_mentions_the_mirror():
    text = repr(sim.device("spherical-mirror"))
    assert "sphere" in text and "axial" in text


# interface and input checks ------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_bad_inputs_raise(name):
    d = dev(name)
    with pytest.raises(ValueError, match=f"{name}.rays: pixels must have shape"):
        d.rays(np.zeros((4, 3)))
    with pytest.raises(ValueError, match=f"{name}.project: points must have shape"):
        d.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="pixels must be finite.*row 1"):
        d.rays([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(TypeError, match="points must be a numeric array"):
        d.project("abc")
    with pytest.raises(ValueError, match="step must be a positive integer"):
        d.pixels(0)


@pytest.mark.parametrize("name", NAMES)
def test_outside_image_is_invalid_and_nan(name):
    d = dev(name)
    rays, ok = d.rays([[-0.6, 0.0], [0.0, d.height - 0.4], [d.width + 3.0, 0.0]])
    assert not ok.any() and np.isnan(rays.origins).all() and np.isnan(rays.directions).all()


@pytest.mark.parametrize("name", NAMES)
def test_mask_agrees_with_rays(name):
    d = dev(name)
    m = d.mask()
    assert m.shape == (d.height, d.width) and m.dtype == bool and m.any()
    px = d.pixels(5)
    assert np.all(m[px[:, 1].astype(int), px[:, 0].astype(int)])
    assert np.all(px[:, 0] % 5 == 0) and np.all(px[:, 1] % 5 == 0)
    vv, uu = np.mgrid[0 : d.height : 3, 0 : d.width : 3]
    _, ok = d.rays(np.c_[uu.ravel(), vv.ravel()])
    assert np.array_equal(ok, m[::3, ::3].ravel())


# ray-trace consistency and round trips -------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_roundtrip_pixel_ray_point_pixel(name, rng):
    d = dev(name)
    uv = sample_pixels(d, rng)
    rays, ok = d.rays(uv)
    assert ok.all() and len(uv) > 100
    assert np.allclose(np.linalg.norm(rays.directions, axis=1), 1.0, atol=1e-15)
    X = rays.points_at(rng.uniform(0.3, 4.0, len(uv)))
    err = np.full(len(uv), np.inf)
    for pix, valid in d.project_all(X):
        e = np.linalg.norm(pix - uv, axis=1)
        err = np.where(valid, np.minimum(err, e), err)
    assert np.max(err) < 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_projected_pixels_see_the_points(name, rng):
    """Scene points all around the device: every valid projection's ray passes through the point."""
    d = dev(name)
    n = 3000
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    X = dirs * rng.uniform(0.3, 3.0, (n, 1))
    if d.is_1d:
        X[:, 1] = 0.0
    if name == "x-slit":
        X[:, 2] = np.abs(X[:, 2]) + 0.1
    seen = 0
    for uv, ok in d.project_all(X):
        assert np.isnan(uv[~ok]).all()
        if ok.any():
            rays, rok = d.rays(uv[ok])
            assert rok.all()
            w = X[ok] - rays.origins
            assert np.all(np.einsum("ij,ij->i", w, rays.directions) > 0)
            dist = rays.distance_to_points(X[ok]) / np.linalg.norm(w, axis=1)
            assert dist.max() < 1e-9
        seen += ok.sum()
    assert seen > 50


@pytest.mark.parametrize("name", ["pinhole", "fisheye", "stereo-rig", "x-slit", "pushbroom"])
def test_points_behind_are_not_seen(name):
    d = dev(name)
    uv, ok = d.project([[0.0, 0.0, -1.0], [0.01, 0.02, -0.5]]) if name != "fisheye" else d.project([[0.0, 0.0, -1.0], [0.0, 0.0, -2.0]])
    assert not ok.any() and np.isnan(uv).all()


def test_central_1d_does_not_see_off_plane_points():
    d = dev("central-1d")
    uv, ok = d.project([[0.1, 0.0, 1.0], [0.1, 1e-3, 1.0]])
    assert ok.tolist() == [True, False] and uv[0, 1] == 0.0


# masks at the rim ---------------------------------------------------------------------
@pytest.mark.parametrize("name", RADIAL)
def test_image_circle_rim(name):
    """The mirror / image circle is fitted 2 px inside the image: radius min(W,H)/2 - 2."""
    d = dev(name)
    r = min(d.width, d.height) / 2.0 - 2.0
    c = np.array([(d.width - 1) / 2.0, (d.height - 1) / 2.0])
    phi = np.linspace(0, 2 * np.pi, 13)[:-1]
    e = np.c_[np.cos(phi), np.sin(phi)]
    _, inside = d.rays(c + (r - 1e-6) * e)
    _, outside = d.rays(c + (r + 1e-6) * e)
    assert inside.all() and not outside.any()


def test_misaligned_mirror_rim_moves_with_the_pinhole():
    al, mis = dev("hyperbolic-mirror"), dev("hyperbolic-mirror-misaligned")
    ma, mm = al.mask(), mis.mask()
    differ = (ma != mm).sum()
    assert 0 < differ < 0.05 * ma.sum()  # the rim shifts by a few pixels
    # boundary of the misaligned mask: a valid pixel and its invalid neighbour, with the
    # transition between them (bisected) having valid just inside and invalid just outside
    v, u = np.nonzero(mm[:, :-1] & ~mm[:, 1:])
    lo, hi = np.c_[u, v].astype(float), np.c_[u + 1, v].astype(float)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        _, ok = mis.rays(mid)
        lo, hi = np.where(ok[:, None], mid, lo), np.where(ok[:, None], hi, mid)
    assert mis.rays(lo)[1].all() and not mis.rays(hi)[1].any()
    assert np.max(hi[:, 0] - lo[:, 0]) < 1e-9


@pytest.mark.parametrize("name", ["stereo-rig", "three-camera-rig"])
def test_rig_sub_image_edges(name):
    d = dev(name)
    bounds = d.sub_image_bounds()
    v = d.height / 2.0
    for a, b in bounds:
        _, ok = d.rays([[a + 1e-9, v], [b - 1e-9, v], [a - 1e-9, v], [b + 1e-9, v]])
        assert ok[0] and ok[1]
        assert not ok[2] and not ok[3]  # the gap between sub-images, or outside the image
    assert d.mask()[:, : d.cams[0].width].all() and not d.mask()[:, d.cams[0].width].any()


@pytest.mark.parametrize("name", ["pinhole", "x-slit", "pushbroom"])
def test_image_border(name):
    d = dev(name)
    _, ok = d.rays([[-0.5, 0.0], [-0.5 - 1e-9, 0.0], [d.width - 0.5, d.height - 0.5], [0.0, d.height - 0.5 + 1e-9]])
    assert ok.tolist() == [True, False, True, False]


# physics ------------------------------------------------------------------------------
def _reflection_law(incoming: np.ndarray, outgoing: np.ndarray, normal: np.ndarray) -> None:
    """Equal angles to the normal, on opposite sides of the tangent plane, and coplanar."""
    ci = np.einsum("ij,ij->i", incoming, normal)
    co = np.einsum("ij,ij->i", outgoing, normal)
    assert np.allclose(co, -ci, atol=1e-12)
    assert np.allclose(np.einsum("ij,ij->i", np.cross(incoming, outgoing), normal), 0, atol=1e-12)


def test_spherical_mirror_physics(rng):
    d = sim.device("spherical-mirror", radius=0.05, distance=0.15)
    uv = sample_pixels(d, rng)
    rays, _ = d.rays(uv)
    P = rays.origins
    C = np.array([0.0, 0.0, 0.15])
    assert np.allclose(np.linalg.norm(P - C, axis=1), 0.05, atol=1e-14)
    inc = P / np.linalg.norm(P, axis=1, keepdims=True)  # from the pinhole at the origin
    n = (P - C) / 0.05
    assert np.all(np.einsum("ij,ij->i", inc, n) < 0)  # hits the front of the sphere
    _reflection_law(inc, rays.directions, n)
    # the incoming ray is the pinhole ray of the pixel
    Kinv = np.linalg.inv(d.K)
    q = np.c_[uv, np.ones(len(uv))] @ Kinv.T
    assert np.allclose(np.cross(q, inc), 0, atol=1e-12)


def test_hyperbolic_mirror_physics(rng):
    a, c = 0.03, 0.05
    d = sim.device("hyperbolic-mirror", a=a, c=c)
    rays, _ = d.rays(sample_pixels(d, rng))
    P = rays.origins
    F1, F2 = np.zeros(3), np.array([0.0, 0.0, 2 * c])
    # the sheet around the near focus: |P - F1| - |P - F2| = 2a
    assert np.allclose(np.linalg.norm(P - F1, axis=1) - np.linalg.norm(P - F2, axis=1), 2 * a, atol=1e-14)
    # reflected rays leave the mirror away from the near focus, on the line through it
    w = (P - F2) / np.linalg.norm(P - F2, axis=1, keepdims=True)
    assert np.allclose(rays.directions, w, atol=1e-12)
    # the normal of a hyperboloid bisects the focal radii
    inc = P / np.linalg.norm(P, axis=1, keepdims=True)
    n = inc - w
    _reflection_law(inc, rays.directions, n / np.linalg.norm(n, axis=1, keepdims=True))


def test_parabolic_mirror_physics(rng):
    d = sim.device("parabolic-mirror", h=0.02, focus_distance=0.1)
    rays, _ = d.rays(sample_pixels(d, rng))
    P, F = rays.origins, np.array([0.0, 0.0, 0.1])
    rho2 = P[:, 0] ** 2 + P[:, 1] ** 2
    assert np.allclose(rho2, 2 * 0.02 * (P[:, 2] - 0.1) + 0.02**2, atol=1e-15)
    w = (P - F) / np.linalg.norm(P - F, axis=1, keepdims=True)
    assert np.allclose(rays.directions, w, atol=1e-12)


def test_noncentral_fisheye_pupil(rng):
    d = sim.device("fisheye-noncentral", pupil_shift=0.004, fov_deg=180.0)
    uv = sample_pixels(d, rng)
    rays, _ = d.rays(uv)
    theta = np.arccos(np.clip(rays.directions[:, 2], -1, 1))
    r = np.hypot(*(uv - [(d.width - 1) / 2, (d.height - 1) / 2]).T)
    assert np.allclose(theta, r / d.f, atol=1e-12)  # equidistant
    assert np.allclose(rays.origins[:, :2], 0.0, atol=0)
    assert np.allclose(rays.origins[:, 2], 0.004 * (theta / (np.pi / 2)) ** 2, atol=1e-15)


def test_xslit_rays_meet_both_slits(rng):
    d = sim.device("x-slit", z1=0.03, z2=0.09)
    uv = sample_pixels(d, rng)
    rays, _ = d.rays(uv)
    o, dz = rays.origins, rays.directions[:, 2]
    assert np.allclose(o[:, 2], 0.09)  # the ray leaves the camera at the farther slit
    assert np.allclose(rays.points_at((0.03 - o[:, 2]) / dz)[:, 1], 0.0, atol=1e-15)  # slit 1: y = 0 at z1
    assert np.allclose(o[:, 0], 0.0, atol=1e-15)  # slit 2: x = 0 at z2
    # and back on the sensor z = 0 at the pixel's position
    sensor = rays.points_at(-o[:, 2] / dz)
    assert np.allclose(sensor[:, :2] / d.pitch + [d.cx, d.cy], uv, atol=1e-9) and np.allclose(sensor[:, 2], 0, atol=1e-15)


# true classes, geometrically ----------------------------------------------------------
def _rays(name: str, rng: np.random.Generator) -> Rays:
    d = dev(name)
    return d.rays(sample_pixels(d, rng, 600))[0]


def _point_fit_rms(rays: Rays) -> tuple[np.ndarray, float]:
    """Least-squares point closest to all lines, and the RMS distance to it."""
    d = rays.directions
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    A = P.sum(0)
    b = np.einsum("nij,nj->i", P, rays.origins)
    X = np.linalg.solve(A, b)
    return X, float(np.sqrt(np.mean(rays.distance_to_points(np.tile(X, (len(rays), 1))) ** 2)))


def _line_system_singular_values(rays: Rays) -> np.ndarray:
    """Singular values of the reciprocal-product system [m_i, d_i] . [a; b] = 0 (rows unit)."""
    L = rays.plucker()
    A = np.c_[L[:, 3:], L[:, :3]]
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    return np.linalg.svd(A, compute_uv=False) / np.sqrt(len(A))


@pytest.mark.parametrize("name", NAMES)
def test_true_entities_meet_all_rays(name, rng):
    d = dev(name)
    rays = _rays(name, rng)
    ent = d.entities
    L = rays.plucker()
    for X in ent["points"]:
        assert point_line_distance(X, L).max() < 1e-12
    for line in ent["lines"]:
        assert np.abs(reciprocal_product(L, line)).max() < 1e-12
    n_entities = len(ent["points"]) + len(ent["lines"])
    expected = {"central": 1, "axial": 1, "x-slit": 2, "central-1d": 2, "noncentral-1d": 3,
                "noncentral": 0}[d.true_class]
    assert n_entities == expected


@pytest.mark.parametrize("name", [n for n in NAMES if dev(n).true_class != "central"])
def test_non_central_devices_have_no_centre(name, rng):
    """The best point misses the rays by far more than rounding: the class is not central."""
    _, rms = _point_fit_rms(_rays(name, rng))
    if name == "central-1d":
        assert rms < 1e-12
    else:
        assert rms > 1e-5


@pytest.mark.parametrize("name", ["pinhole", "fisheye", "hyperbolic-mirror", "parabolic-mirror"])
def test_central_devices_fit_their_centre(name, rng):
    X, rms = _point_fit_rms(_rays(name, rng))
    assert rms < 1e-12
    assert np.allclose(X, dev(name).entities["points"][0], atol=1e-12)


@pytest.mark.parametrize("name", ["three-camera-rig", "hyperbolic-mirror-misaligned"])
def test_noncentral_devices_have_no_line(name, rng):
    """The reciprocal-product system has full rank: no line (finite or not) meets all rays."""
    sv = _line_system_singular_values(_rays(name, rng))
    assert sv[-1] > 1e-7 * sv[0]


@pytest.mark.parametrize("name", ["spherical-mirror", "fisheye-noncentral", "stereo-rig"])
def test_axial_devices_have_exactly_one_line(name, rng):
    sv = _line_system_singular_values(_rays(name, rng))
    assert sv[-1] < 1e-12 and sv[-2] > 1e-6 * sv[0]


@pytest.mark.parametrize("name", ["x-slit", "pushbroom"])
def test_xslit_devices_have_two_lines(name, rng):
    sv = _line_system_singular_values(_rays(name, rng))
    assert sv[-1] < 1e-12 and sv[-2] < 1e-12 and sv[-3] > 1e-6 * sv[0]


@pytest.mark.parametrize("name", ["central-1d", "noncentral-1d"])
def test_1d_rays_are_coplanar(name, rng):
    rays = _rays(name, rng)
    assert np.abs(rays.directions[:, 1]).max() < 1e-15 and np.abs(rays.origins[:, 1]).max() < 1e-15
    # v is not a coordinate of a line sensor: any |v| <= 0.5 gives the row's ray
    r0, _ = dev(name).rays([[100.0, 0.0]])
    r1, ok = dev(name).rays([[100.0, 0.49]])
    assert ok.all() and np.array_equal(r0.directions, r1.directions)


def test_noncentral_1d_witnesses_have_no_common_point():
    L = dev("noncentral-1d").entities["lines"]
    d, m = L[:, :3], L[:, 3:]
    assert np.allclose(d[:, 1], 0) and np.allclose(m[:, [0, 2]], 0)  # all in the plane y = 0
    # a common point X would satisfy X x d_i = m_i for all three lines: least squares misses
    A = np.concatenate([-np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) for v in d])
    X = np.linalg.lstsq(A, m.ravel(), rcond=None)[0]
    assert np.linalg.norm(A @ X - m.ravel()) > 1e-3  # metres; rounding would be ~1e-17


def test_misaligned_mirror_is_only_slightly_noncentral(rng):
    _, rms = _point_fit_rms(_rays("hyperbolic-mirror-misaligned", rng))
    assert 1e-5 < rms < 2e-3  # 2 mm pinhole offset: sub-millimetre miss of the best centre


@pytest.mark.parametrize("name", NAMES)
def test_empty_inputs(name):
    d = dev(name)
    rays, ok = d.rays(np.zeros((0, 2)))
    assert len(rays) == 0 and ok.shape == (0,)
    uv, ok = d.project(np.zeros((0, 3)))
    assert uv.shape == (0, 2) and ok.shape == (0,)


# peers as oracles ---------------------------------------------------------------------
def test_pinhole_matches_opencv(rng):
    cv2 = pytest.importorskip("cv2")
    d = sim.device("pinhole", f=612.0, cx=300.2, cy=251.7)
    X = rng.uniform([-1, -1, 1], [1, 1, 4], (500, 3))
    ours, ok = d.project(X)
    theirs = cv2.projectPoints(X, np.zeros(3), np.zeros(3), d.K, None)[0].reshape(-1, 2)
    assert np.abs(ours[ok] - theirs[ok]).max() < 1e-9 and ok.mean() > 0.5


def test_fisheye_matches_opencv_equidistant(rng):
    """OpenCV's fisheye model with zero distortion is r = f theta (theta < pi/2 there)."""
    cv2 = pytest.importorskip("cv2")
    d = sim.device("fisheye", fov_deg=170.0)
    dirs = rng.normal(size=(500, 3))
    dirs[:, 2] = np.abs(dirs[:, 2]) + 0.2
    ours, ok = d.project(dirs)
    K = np.array([[d.f, 0, d.cx], [0, d.f, d.cy], [0, 0, 1.0]])
    theirs = cv2.fisheye.projectPoints(dirs[None], np.zeros(3), np.zeros(3), K, np.zeros(4))[0].reshape(-1, 2)
    assert ok.all() and np.abs(ours - theirs).max() < 1e-9


@pytest.mark.parametrize("name,params", [
    ("fisheye", {"fov_deg": 120.0, "width": 300, "height": 200}),
    ("fisheye-noncentral", {"fov_deg": 220.0, "pupil_shift": -0.01, "width": 200, "height": 200}),
    ("spherical-mirror", {"radius": 0.02, "distance": 0.5, "width": 201, "height": 151}),
    ("spherical-mirror", {"radius": 0.1, "distance": 0.11, "width": 200, "height": 200}),
    ("hyperbolic-mirror", {"a": 0.01, "c": 0.05, "max_elevation_deg": -10.0, "width": 200, "height": 200}),
    ("hyperbolic-mirror-misaligned", {"offset": (0.0, -0.003, 0.004), "width": 200, "height": 200}),
    ("parabolic-mirror", {"h": 0.05, "focus_distance": 0.2, "max_elevation_deg": 40.0, "width": 200, "height": 200}),
    ("x-slit", {"z1": 0.1, "z2": 0.02}),
])
def test_roundtrip_other_parameters(name, params, rng):
    d = sim.device(name, **params)
    uv = sample_pixels(d, rng, 200)
    rays, _ = d.rays(uv)
    X = rays.points_at(rng.uniform(0.2, 5.0, len(uv)))
    pix, ok = d.project(X)
    assert ok.all() and np.abs(pix - uv).max() < 1e-9


def test_line_sensor_rims():
    c1 = dev("central-1d")
    _, ok = c1.rays([[-0.5, 0.0], [-0.5 - 1e-9, 0.0], [c1.width - 0.5, 0.5], [c1.width - 0.5, 0.5 + 1e-9]])
    assert ok.tolist() == [True, False, True, False]
    n1 = dev("noncentral-1d")  # the sphere's silhouette, 238 px from the centre of the row
    c, r = (n1.width - 1) / 2.0, n1.width / 2.0 - 2.0
    _, ok = n1.rays([[c - r + 1e-6, 0.0], [c - r - 1e-6, 0.0], [c + r - 1e-6, 0.0], [c + r + 1e-6, 0.0]])
    assert ok.tolist() == [True, False, True, False]


def test_rig_camera_of_labels_sub_images_and_gaps():
    d = sim.device("three-camera-rig")
    (a0, b0), (a1, _), _ = d.sub_image_bounds()
    px = np.array([[a0 + 0.5, 10.0], [b0 - 0.5, 10.0], [a1 + 1.0, 5.0], [(b0 + a1) / 2, 5.0]])
    assert a1 - b0 == d.gap == 8  # masked columns between the sub-images
    assert d.camera_of(px).tolist() == [0, 0, 1, -1]
    assert d.camera_of([a1 + 2.0, 1.0]).tolist() == [1]
    with pytest.raises(ValueError, match="camera_of: pixels must have shape"):
        d.camera_of(np.zeros((3, 3)))
