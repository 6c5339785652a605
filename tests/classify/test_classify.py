"""raycam.classify: every class of seed Table 1 from synthetic ray sets built from their entities."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from raycam.classify import CLASS_NAMES, MIN_RAYS, classify
from raycam.classify.fits import _pencil_on_quadric, klein_project, skewness
from raycam.geometry import Pose, Rays, klein_residual, plucker_from_points, point_line_distance, so3_exp, transform_lines

from . import synth

SIGMAS = (1e-4, 1e-3, 1e-2)  # scene scale 1: from excellent calibration to 1 % of the scene


def _same_line(A, B, tol):
    """Lines [d, m] equal up to sign/scale (finite: unit d; at infinity: unit m)."""
    a = A / (np.linalg.norm(A[:3]) or np.linalg.norm(A[3:]))
    b = B / (np.linalg.norm(B[:3]) or np.linalg.norm(B[3:]))
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def _on_plane(L, n, c, tol):
    """Line [d, m] (unit d) lies in the plane n.x = c."""
    p = np.cross(L[:3], L[3:])
    return abs(L[:3] @ n) < tol and abs(p @ n - c) < tol


# ------------------------------------------------------------------ classification

@pytest.mark.parametrize("sigma", SIGMAS)
@pytest.mark.parametrize("kind", sorted(synth.GENERATORS))
def test_every_class_at_three_noise_levels(kind, sigma, rng):
    rs = synth.GENERATORS[kind](rng, n=120)
    res = classify(rs.rays(sigma, rng), sigma, scene_scale=synth.SCALE)
    assert res.name == rs.name, str(res)
    own = res.candidate(res.name)
    if res.name != "noncentral":
        # the selected fit explains the rays at the noise level (RMS / noise-only RMS near 1)
        assert 0.8 < own.rms_sigma / own.expected_rms_sigma < 1.2


@pytest.mark.parametrize("kind", sorted(synth.GENERATORS))
def test_noise_free_classes_and_residuals(kind, rng):
    rs = synth.GENERATORS[kind](rng, n=100)
    res = classify(rs.rays(), 1e-9, scene_scale=synth.SCALE)
    assert res.name == rs.name
    if res.name != "noncentral":
        assert res.candidate(res.name).rms < 1e-12


# ------------------------------------------------------------------ entity recovery (exact)

def test_central_point_exact(rng):
    rs = synth.central(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    np.testing.assert_allclose(res.points, rs.points, atol=1e-9)
    assert res.points_at_infinity.shape == (0, 3) and res.lines.shape == (0, 6)


def test_orthographic_centre_at_infinity(rng):
    rs = synth.orthographic(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    assert res.name == "central" and res.points.shape == (0, 3)
    e = rs.b[0] - rs.a[0]
    assert np.linalg.norm(np.cross(res.points_at_infinity[0], e)) < 1e-9
    assert "point at infinity" in str(res)


def test_axial_line_exact(rng):
    rs = synth.axial(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    assert res.lines.shape == (1, 6)
    assert _same_line(res.lines[0], rs.lines[0], 1e-9)


@pytest.mark.parametrize("kind", ["x_slit", "pushbroom"])
def test_x_slit_lines_exact(kind, rng):
    rs = getattr(synth, kind)(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    assert res.name == "x-slit" and res.lines.shape == (2, 6)
    for true in rs.lines:
        assert any(_same_line(true, got, 1e-9) for got in res.lines), (true, res.lines)
    assert np.all(np.abs(klein_residual(res.lines)) < 1e-12)
    if kind == "pushbroom":
        assert "line at infinity" in str(res)


def test_central_1d_exact(rng):
    rs = synth.central_1d(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    n, c = rs.plane
    np.testing.assert_allclose(res.points[0], rs.points[0], atol=1e-9)
    L = res.lines[0]
    assert _on_plane(L, n, c, 1e-9)
    assert point_line_distance(res.points[0], L) > 0.5  # the line misses the centre


def test_single_ray_exact(rng):
    rs = synth.single_ray(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    assert res.points.shape == (2, 3)
    assert np.all(point_line_distance(res.points, rs.lines[0]) < 1e-9)
    assert np.linalg.norm(res.points[0] - res.points[1]) > 1.0


def test_noncentral_1d_exact(rng):
    rs = synth.noncentral_1d(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    n, c = rs.plane
    assert res.lines.shape == (3, 6)
    assert all(_on_plane(L, n, c, 1e-9) for L in res.lines)
    # no common point: the three pairwise intersections differ
    from raycam.geometry import closest_points

    P = [closest_points(res.lines[i], res.lines[(i + 1) % 3])[0] for i in range(3)]
    assert min(np.linalg.norm(P[i] - P[(i + 1) % 3]) for i in range(3)) > 0.5


def test_two_coplanar_lines_exact(rng):
    rs = synth.two_coplanar_lines(rng)
    res = classify(rs.rays(), 1e-9, scene_scale=1.0)
    n, c = rs.plane
    np.testing.assert_allclose(res.points[0], rs.points[0], atol=1e-9)
    assert res.lines.shape == (2, 6)
    assert all(_on_plane(L, n, c, 1e-9) for L in res.lines)
    assert np.all(point_line_distance(rs.points[0], res.lines) < 1e-9)


def test_entities_follow_a_change_of_frame(rng):
    """Classifying rays expressed in another frame (rotated, translated) moves the entities
    with the frame; the residuals (scene units) are unchanged."""
    rs = synth.x_slit(rng)
    rays = rs.rays(1e-3, rng)
    b_from_a = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3) * 5)
    r_a = classify(rays, 1e-3, scene_scale=1.0)
    r_b = classify(rays.transform(b_from_a), 1e-3, scene_scale=1.0)
    assert r_a.name == r_b.name == "x-slit"
    moved = transform_lines(b_from_a, r_a.lines)
    for L in moved:
        assert any(_same_line(L, M, 1e-6) for M in r_b.lines)
    assert r_a.candidate("x-slit").rms == pytest.approx(r_b.candidate("x-slit").rms, rel=1e-6)


# ------------------------------------------------------------------ statistics and summary

def test_residual_is_in_scene_units(rng):
    """Under the documented noise the RMS ray-centre distance is sqrt(2) sigma; scaling the
    scene by 1000 scales the residual, not the decision."""
    rs = synth.central(rng, n=800)
    rays = rs.rays(2e-3, rng)
    res = classify(rays, 2e-3, scene_scale=1.0)
    assert res.candidate("central").rms == pytest.approx(np.sqrt(2) * 2e-3, rel=0.06)  # 3 sd
    big = classify(Rays(1000 * rays.origins, rays.directions), 2.0, scene_scale=1000.0)
    assert big.name == "central"
    assert big.candidate("central").rms == pytest.approx(1000 * res.candidate("central").rms, rel=1e-9)
    np.testing.assert_allclose(big.points, 1000 * res.points, rtol=1e-9)


def _tangent_rays(rng, n, centre, rho):
    """Rays tangent to a sphere of radius rho about centre: all at distance rho from it (a
    caustic like that of a slightly misaligned central catadioptric camera)."""
    d = synth._forward_cone(rng, n, [0, 0, 1.0])
    t = synth._unit(np.cross(d, rng.normal(size=(n, 3))))
    o = centre + rho * t
    return o, d


def test_slightly_noncentral_reports_deviation(rng):
    sigma, rho = 1e-4, 1.6e-3  # the rays miss the best centre by 16 sigma
    o, d = _tangent_rays(rng, 400, np.array([0.1, -0.2, 0.3]), rho)
    rays = Rays(o + sigma * rng.normal(size=o.shape), d + sigma * rng.normal(size=o.shape))
    res = classify(rays, sigma, scene_scale=1.0)
    assert res.name in ("noncentral", "axial")
    c = res.candidate("central")
    assert c.rms == pytest.approx(rho, rel=0.05)
    assert not c.accepted
    text = str(res)
    assert "central" in text and f"{c.rms:.3g}" in text and f"{c.rms_sigma:.1f} sigma" in text


def test_within_noise_deviation_is_central(rng):
    """A deviation well below the noise is not detectable: the rays are called central."""
    sigma = 1e-3
    o, d = _tangent_rays(rng, 400, np.zeros(3), 0.1 * sigma)
    rays = Rays(o + sigma * rng.normal(size=o.shape), d + sigma * rng.normal(size=o.shape))
    assert classify(rays, sigma, scene_scale=1.0).name == "central"


def test_x_slit_on_axial_rays_is_not_the_axis_twice(rng):
    """Two copies of the axis meet all rays of an axial camera, but that is no x-slit: the
    x-slit candidate keeps skew slits, which do not explain the rays."""
    rs = synth.axial(rng)
    res = classify(rs.rays(1e-3, rng), 1e-3, scene_scale=1.0)
    assert res.name == "axial"
    xs = res.candidate("x-slit")
    assert xs.valid and skewness(xs.lines[0], xs.lines[1]) > 10 * 1e-3  # clearly skew (scene scale 1)
    assert not xs.accepted and xs.rms_sigma > 10


def test_result_is_frozen_and_complete(rng):
    res = classify(synth.central(rng).rays(1e-3, rng), 1e-3, scene_scale=1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.name = "axial"
    assert [c.name for c in res.candidates] == list(CLASS_NAMES)
    assert res.summary == str(res)
    with pytest.raises(ValueError, match="candidate: name must be one of"):
        res.candidate("pinhole")


# ------------------------------------------------------------------ degenerate and bad input

def test_identical_rays_are_a_single_ray(rng):
    o = np.tile([0.0, 0.0, 1.0], (20, 1)) + np.linspace(0, 1, 20)[:, None] * [0, 1.0, 0]
    res = classify(Rays(o, np.tile([0.0, 1.0, 0.0], (20, 1))), 1e-6)
    assert res.name == "single-ray"


def test_few_rays_never_a_confident_wrong_constraint(rng):
    """With MIN_RAYS rays of a central camera the answer is central or a class containing it."""
    rs = synth.central(rng, n=MIN_RAYS)
    res = classify(rs.rays(1e-3, rng), 1e-3, scene_scale=1.0)
    assert res.name in ("central", "two-coplanar-lines", "axial", "noncentral")


def test_bad_inputs(rng):
    rays = synth.central(rng).rays(1e-3, rng)
    with pytest.raises(TypeError, match="classify: rays must be a raycam.geometry.Rays"):
        classify(np.zeros((10, 6)), 1e-3)
    with pytest.raises(ValueError, match=f"classify: rays needs at least {MIN_RAYS} rays, got 5"):
        classify(rays[:5], 1e-3, scene_scale=1.0)
    for bad in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="classify: noise_level must be finite and positive"):
            classify(rays, bad, scene_scale=1.0)
    with pytest.raises(TypeError, match="classify: noise_level must be a number"):
        classify(rays, "0.1")
    with pytest.raises(ValueError, match="classify: scene_scale must be finite and positive"):
        classify(rays, 1e-3, scene_scale=0.0)
    pinhole = Rays(np.zeros((20, 3)), rng.normal(size=(20, 3)))
    with pytest.raises(ValueError, match="classify: scene_scale is required when all ray origins coincide"):
        classify(pinhole, 1e-3)
    nan = rays[:20]
    nan.origins = nan.origins.copy()
    nan.origins[3, 1] = np.nan
    with pytest.raises(ValueError, match="classify: rays.origins must be finite, got NaN or inf at row 3"):
        classify(nan, 1e-3, scene_scale=1.0)


# ------------------------------------------------------------------ line algebra

def test_klein_projection(rng):
    W = rng.normal(size=6)
    P = klein_project(W)
    assert abs(P[:3] @ P[3:]) < 1e-15
    np.testing.assert_allclose(klein_project(P), P, atol=1e-15)
    L = plucker_from_points(rng.normal(size=3), rng.normal(size=3))
    np.testing.assert_allclose(klein_project(L), L / np.linalg.norm(L), atol=1e-15)


def test_pencil_meets_quadric_in_the_two_lines(rng):
    L1 = plucker_from_points(rng.normal(size=3), rng.normal(size=3))
    L2 = plucker_from_points(rng.normal(size=3), rng.normal(size=3))
    W1, W2 = 0.3 * L1 + 1.2 * L2, -0.7 * L1 + 0.4 * L2  # another basis of their pencil
    roots = _pencil_on_quadric(W1, W2)
    assert len(roots) == 2
    for L in (L1, L2):
        assert any(_same_line(L, R, 1e-12) for R in roots)
    # two coplanar lines: the whole pencil is on the quadric (a double root, q == 0)
    X = rng.normal(size=3)
    C1, C2 = plucker_from_points(X, X + rng.normal(size=3)), plucker_from_points(X, X + rng.normal(size=3))
    assert len(_pencil_on_quadric(C1, C2)) == 2


@pytest.mark.parametrize("kind, dim", [("noncentral", 0), ("axial", 1), ("x_slit", 2), ("pushbroom", 2),
                                       ("two_coplanar_lines", 2), ("central", 3), ("orthographic", 3),
                                       ("noncentral_1d", 3), ("central_1d", 4), ("single_ray", 5)])
def test_null_space_dimension_of_the_reciprocal_product_system(kind, dim, rng):
    """docs/classify.md: the lines meeting all rays form a linear space of this dimension."""
    from raycam.classify.fits import Frame, line_set_null_space

    r = getattr(synth, kind)(rng).rays()
    c = r.origins.mean(axis=0)
    s, _ = line_set_null_space(Frame(centre=c, scale=1.0, o=r.origins - c, d=r.directions))
    assert int(np.sum(s < 1e-9 * s[-1])) == dim, s


def test_line_distance_jacobian_matches_finite_differences(rng):
    from raycam.classify.fits import Frame, _forward_jacobian, line_distances, line_distances_jacobian

    r = synth.noncentral(rng, n=30).rays()
    fr = Frame(centre=np.zeros(3), scale=1.0, o=r.origins, d=r.directions)
    W = rng.normal(size=6)
    J = line_distances_jacobian(W, fr)
    Jn = _forward_jacobian(lambda w: line_distances(w, fr), W)
    np.testing.assert_allclose(J, Jn, atol=1e-5 * np.abs(J).max())


def test_options(rng):
    from raycam.classify import ClassifyOptions

    with pytest.raises(ValueError, match=r"ClassifyOptions: alpha must be in \(0, 0.5\)"):
        ClassifyOptions(alpha=0.0)
    with pytest.raises(ValueError, match="ClassifyOptions: sigma_tolerance must be >= 0"):
        ClassifyOptions(sigma_tolerance=-0.1)
    with pytest.raises(ValueError, match="ClassifyOptions: alpha must be finite"):
        ClassifyOptions(alpha=float("nan"))
    rays = synth.central(rng).rays(1e-3, rng)
    with pytest.raises(TypeError, match="classify: options must be a ClassifyOptions"):
        classify(rays, 1e-3, scene_scale=1.0, options={"alpha": 0.1})
    # the plain test (no sigma tolerance) still accepts the true class at the right sigma ...
    assert classify(rays, 1e-3, scene_scale=1.0, options=ClassifyOptions(sigma_tolerance=0.0)).name == "central"
    # ... a sigma 40 % too small rejects it; a sigma 10 % too small is within the default tolerance
    assert classify(rays, 0.6e-3, scene_scale=1.0, options=ClassifyOptions(sigma_tolerance=0.0)).name != "central"
    assert classify(rays, 0.9e-3, scene_scale=1.0).name == "central"


# ------------------------------------------------------------------ tests that can fail (issue 12)

@pytest.mark.parametrize("kind", sorted(synth.GENERATORS))
def test_chi_square_degrees_of_freedom_count_the_fitted_parameters(kind, rng):
    from raycam.classify.hierarchy import CLASSES

    rs = synth.GENERATORS[kind](rng, n=40)
    res = classify(rs.rays(1e-3, rng), 1e-3, scene_scale=1.0)
    for spec in CLASSES:
        c = res.candidate(spec.name)
        assert c.dof == spec.codim * 40 - spec.n_params, spec.name


@pytest.mark.parametrize("kind", ["central", "axial"])
def test_chi_square_mean_is_the_dof_on_few_rays(kind):
    # seeded Monte Carlo on 10 rays: E[chi2] of the class's own fit is codim N - n_params
    # (central 17, axial 6), which is what the table's n_params must say, not codim N (20, 10)
    from raycam.classify import fits
    from raycam.classify.hierarchy import CLASSES

    spec = next(c for c in CLASSES if c.name == kind)
    rng = np.random.default_rng(5)
    n, sigma, vals = 10, 1e-4, []
    for _ in range(300):
        r = synth.GENERATORS[kind](rng, n=n).rays(sigma, rng)
        fr = fits.Frame(centre=np.zeros(3), scale=1.0, o=r.origins, d=r.directions)
        vals.append(spec.fit(fr, sigma).sq_residuals.sum() / sigma**2)
    dof = spec.codim * n - spec.n_params
    assert abs(np.mean(vals) - dof) < 4 * np.sqrt(2 * dof / len(vals)), (np.mean(vals), dof)


@pytest.mark.parametrize("sigma", [1e-3, 1e-2, 3e-2])
def test_axial_axis_stays_on_the_klein_quadric_under_noise(sigma, rng):
    rs = synth.axial(rng, n=150)
    res = classify(rs.rays(sigma, rng), sigma, scene_scale=1.0)
    L = res.candidate("axial").lines[0]
    assert abs(float(klein_residual(L))) < 1e-12
    assert np.linalg.norm(L[:3]) > 0  # a finite axis, not the degenerate zero line


def test_noncentral_candidate_has_no_entities(rng):
    res = classify(synth.noncentral(rng).rays(1e-3, rng), 1e-3, scene_scale=1.0)
    c = res.candidate("noncentral")
    assert c.points.shape == (0, 3) and c.points_at_infinity.shape == (0, 3) and c.lines.shape == (0, 6)
    assert c.accepted and c.rms == 0.0


@pytest.mark.parametrize("kind", ["x-slit", "pushbroom", "axial", "two-coplanar-lines", "noncentral-1d"])
def test_classification_is_invariant_to_the_scene_unit(kind):
    # the same rays in millimetres (x 1000, sigma and scene scale too): same class, same flags
    rng = np.random.default_rng(11)
    rs = synth.GENERATORS[kind](rng, n=120)
    rays = rs.rays(1e-3, rng)
    a = classify(rays, 1e-3, scene_scale=1.0)
    b = classify(Rays(rays.origins * 1000.0, rays.directions), 1.0, scene_scale=1000.0)
    assert a.name == b.name == rs.name
    assert [c.valid for c in a.candidates] == [c.valid for c in b.candidates]
    assert [c.accepted for c in a.candidates] == [c.accepted for c in b.candidates]
    np.testing.assert_allclose([c.rms_sigma for c in b.candidates], [c.rms_sigma for c in a.candidates], rtol=1e-2)
