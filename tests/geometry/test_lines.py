import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raycam.geometry import (
    Pose,
    Rays,
    closest_points,
    hat,
    is_on_klein_quadric,
    klein_residual,
    line_distance,
    line_motion_matrix,
    lines_intersect,
    normalize_lines,
    plucker_from_homogeneous_seed,
    plucker_from_points,
    plucker_from_rays,
    plucker_from_seed,
    plucker_matrix,
    plucker_to_seed,
    point_line_distance,
    point_on_line,
    reciprocal_product,
    transform_lines,
)

coord = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord).map(np.array)


def random_lines(rng, n):
    return plucker_from_points(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))


class TestConstruction:
    def test_point_on_line_identity(self, rng):
        p, q = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
        L = plucker_from_points(p, q)
        d, m = L[:, :3], L[:, 3:]
        # X on the line iff X x d = m
        for X in (p, q, p + 3.7 * (q - p)):
            assert np.allclose(np.cross(X, d), m, atol=1e-12)
        assert np.allclose(np.linalg.norm(d, axis=1), 1)
        assert np.all(is_on_klein_quadric(L))

    def test_from_rays_direction_and_moment(self, rng):
        o, d = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
        L = plucker_from_rays(o, d)
        assert np.allclose(L[:, :3], d / np.linalg.norm(d, axis=1, keepdims=True))
        assert np.allclose(L[:, 3:], np.cross(o, L[:, :3]))
        assert np.allclose(Rays(o, d).plucker(), L)

    def test_seed_convention(self, rng):
        a, b = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
        A, B = np.c_[a, np.ones(10)], np.c_[b, np.ones(10)]
        seed = plucker_from_homogeneous_seed(A, B)
        # the seed's eq. (2) written out literally, component by component
        lit = np.stack([
            A[:, 3] * B[:, 0] - A[:, 0] * B[:, 3], A[:, 3] * B[:, 1] - A[:, 1] * B[:, 3],
            A[:, 3] * B[:, 2] - A[:, 2] * B[:, 3], A[:, 2] * B[:, 1] - A[:, 1] * B[:, 2],
            A[:, 0] * B[:, 2] - A[:, 2] * B[:, 0], A[:, 1] * B[:, 0] - A[:, 0] * B[:, 1]], 1)
        assert np.allclose(seed, lit)
        L = plucker_from_seed(seed)  # raycam [d, m], unnormalised
        assert np.allclose(L[:, :3], b - a)
        assert np.allclose(L[:, 3:], np.cross(a, b - a))
        assert np.array_equal(plucker_to_seed(plucker_from_seed(seed)), seed)

    def test_seed_homogeneous_scale_invariance(self, rng):
        A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 4))
        L1 = plucker_from_homogeneous_seed(A, B)
        L2 = plucker_from_homogeneous_seed(2 * A + B, -A + 0.5 * B)  # other points on the line
        ratio = L2 / L1
        assert np.allclose(ratio, ratio[:, :1])

    def test_plucker_matrix(self, rng):
        a, b = rng.normal(size=3), rng.normal(size=3)
        A, B = np.r_[a, 1], np.r_[b, 1]
        M = plucker_matrix(plucker_from_seed(plucker_from_homogeneous_seed(A, B)))
        assert np.allclose(M, np.outer(A, B) - np.outer(B, A))
        assert np.allclose(M, -M.T)

    def test_klein(self, rng):
        L = random_lines(rng, 10)
        assert np.all(np.abs(klein_residual(L)) < 1e-14)
        bad = L.copy()
        bad[:, 3:] += bad[:, :3]  # d . m != 0
        assert not np.any(is_on_klein_quadric(bad))

    def test_errors(self):
        with pytest.raises(ValueError, match="plucker_from_points: p and q coincide"):
            plucker_from_points([1, 2, 3], [1, 2, 3])
        with pytest.raises(ValueError, match=r"shape \(...,6\)"):
            plucker_matrix(np.zeros(5))
        with pytest.raises(ValueError, match="directions must be non-zero"):
            plucker_from_rays([0, 0, 0], [0, 0, 0])
        with pytest.raises(ValueError, match="line at infinity"):
            normalize_lines([0, 0, 0, 1, 0, 0])


class TestMotion:
    def test_transform_matches_points(self, rng):
        b_from_a = Pose.random(rng)
        p, q = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
        L_a = plucker_from_points(p, q)
        L_b = transform_lines(b_from_a, L_a)
        assert np.allclose(L_b, plucker_from_points(b_from_a.apply(p), b_from_a.apply(q)), atol=1e-12)
        T = line_motion_matrix(b_from_a)
        assert np.allclose(L_a @ T.T, L_b)
        R, t = b_from_a.R, b_from_a.t
        assert np.allclose(T, np.block([[R, np.zeros((3, 3))], [hat(t) @ R, R]]))

    def test_batched_transform(self, rng):
        P = Pose.random(rng, 4)
        L = random_lines(rng, 4)
        out = transform_lines(P, L)
        for i in range(4):
            assert np.allclose(out[i], transform_lines(P[i], L[i]))

    @given(point, point, point, point, st.floats(-3, 3), st.tuples(coord, coord, coord))
    @settings(max_examples=150, deadline=None)
    def test_property_invariants(self, p1, q1, p2, q2, angle, t):
        if min(np.linalg.norm(q1 - p1), np.linalg.norm(q2 - p2)) < 1e-3:
            return
        L1, L2 = plucker_from_points(p1, q1), plucker_from_points(p2, q2)
        pose = Pose.from_rotvec(np.array([0.3, -0.2, 0.9]) * angle, np.array(t))
        M1, M2 = transform_lines(pose, L1), transform_lines(pose, L2)
        assert np.isclose(reciprocal_product(M1, M2), reciprocal_product(L1, L2), atol=1e-9)
        # pairs closer to parallel than closest_points' parallel_tol (1e-12 on 1 - cos^2, an angle
        # of 1e-6) are measured as parallel lines, a distance that depends on the frame by up to
        # angle x distance from the origin (found by this test: 1e-6 vs 0 for lines meeting at 1e-6)
        if np.linalg.norm(np.cross(L1[:3], L2[:3])) > 1e-5:
            assert np.isclose(line_distance(M1, M2), line_distance(L1, L2), atol=1e-7)


class TestDistances:
    def test_intersecting_lines(self, rng):
        X = rng.normal(size=(10, 3))
        L1 = plucker_from_points(X, rng.normal(size=(10, 3)))
        L2 = plucker_from_points(X, rng.normal(size=(10, 3)))
        assert np.allclose(reciprocal_product(L1, L2), 0, atol=1e-12)
        assert np.all(lines_intersect(L1, L2))
        p1, p2, par = closest_points(L1, L2)
        assert not par.any()
        assert np.allclose(p1, X) and np.allclose(p2, X)

    def test_skew_lines_known_distance(self):
        L1 = plucker_from_points([0, 0, 0], [1, 0, 0])  # x-axis
        L2 = plucker_from_points([0, 0, 2], [0, 1, 2])  # parallel to y at z = 2
        assert np.isclose(line_distance(L1, L2), 2.0)
        assert np.isclose(abs(reciprocal_product(L1, L2)), 2.0)  # dist * sin(90 deg)
        assert not lines_intersect(L1, L2)
        p1, p2, _ = closest_points(L1, L2)
        assert np.allclose(p1, [0, 0, 0]) and np.allclose(p2, [0, 0, 2])

    def test_parallel_lines(self):
        L1 = plucker_from_points([0, 0, 0], [0, 0, 1])
        L2 = plucker_from_points([3, 4, 0], [3, 4, -1])  # antiparallel
        assert np.isclose(line_distance(L1, L2), 5.0)
        _, _, par = closest_points(L1, L2)
        assert par
        assert lines_intersect(L1, L2)  # coplanar

    def test_point_line_distance(self, rng):
        L = random_lines(rng, 6)
        foot = point_on_line(L)
        n = np.cross(L[:, :3], rng.normal(size=(6, 3)))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        X = foot + 1.5 * n
        assert np.allclose(point_line_distance(X, L), 1.5)
        assert np.allclose(point_line_distance(X, 7 * L), 1.5)  # homogeneous
        assert np.allclose(point_line_distance(foot, L), 0, atol=1e-14)


def test_klein_residual_values_and_point_on_line_scale():
    # exact values (mutation survivors: the normalisation of the residual, the point's scale)
    from raycam.geometry.lines import klein_residual, point_on_line

    assert klein_residual(np.array([1.0, 0, 0, 1.0, 0, 0])) == pytest.approx(0.5)  # d.m / (|d||m| + |d|^2)
    assert klein_residual(np.array([2.0, 0, 0, 0, 3.0, 0])) == 0.0
    assert klein_residual(np.array([0.0, 0, 0, 1.0, 0, 0])) == 0.0  # a line at infinity
    L = np.array([0.0, 0, 1, 0, -2.0, 0])  # the line x = 2, y = 0 along z
    np.testing.assert_allclose(point_on_line(L), [2.0, 0, 0])
    np.testing.assert_allclose(point_on_line(3.0 * L), [2.0, 0, 0])  # homogeneous: any scale


def test_distances_on_batches_of_every_rank():
    # exact distances on (6,), (N,6) and (A,B,6) inputs (survivors used the wrong axis)
    from raycam.geometry.lines import line_distance, lines_intersect, point_line_distance

    z_axis = np.array([0.0, 0, 1, 0, 0, 0])
    shifted = np.concatenate([[0.0, 1, 0], np.cross([2.0, 0, 0], [0.0, 1, 0])])  # y-direction line through x = 2
    assert line_distance(z_axis, shifted) == pytest.approx(2.0)
    L1 = np.broadcast_to(z_axis, (2, 3, 6))
    L2 = np.broadcast_to(shifted, (2, 3, 6))
    np.testing.assert_allclose(line_distance(L1, L2), np.full((2, 3), 2.0))
    X = np.array([[3.0, 4.0, 7.0], [0.0, 1.0, -2.0]])
    np.testing.assert_allclose(point_line_distance(X, np.broadcast_to(z_axis, (2, 6))), [5.0, 1.0])
    np.testing.assert_allclose(point_line_distance(X[0], 2.0 * z_axis), 5.0)  # (3,) and (6,), any scale
    np.testing.assert_allclose(point_line_distance(np.broadcast_to(X, (4, 2, 3)), np.broadcast_to(z_axis, (4, 2, 6))),
                               np.tile([5.0, 1.0], (4, 1)))
    # coplanarity is scale-free: a skew pair stays skew at any scale of either line, up to 1e-6 apart
    skew = np.concatenate([[0.0, 1, 0], np.cross([1e-6, 0, 0], [0.0, 1, 0])])
    for s1, s2 in ((1.0, 1.0), (1e-8, 1e8), (1e8, 1e-8)):
        assert not lines_intersect(s1 * z_axis, s2 * skew, tol=1e-9)
        assert lines_intersect(s1 * z_axis, s2 * np.concatenate([[0.0, 1, 0], [0, 0, 0]]))
