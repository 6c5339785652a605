import numpy as np
import pytest

from raycam import refine_points_angular, triangulate_midpoint
from raycam.triangulate import triangulate_midpoint_reference


def rays_through(rng, X, k, spread=1.0):
    """k rays per point from random origins (non-central), through X exactly."""
    o = X[:, None, :] + spread * rng.normal(size=(X.shape[0], k, 3)) + np.array([0, 0, -5.0])
    d = X[:, None, :] - o
    return o, d * rng.uniform(0.5, 2.0, size=(X.shape[0], k, 1))  # non-unit on purpose


class TestTriangulateMidpoint:
    def test_smoke(self, rng):
        X = rng.normal(size=(3, 3))
        P, valid = triangulate_midpoint(*rays_through(rng, X, 2))
        assert P.shape == (3, 3) and valid.shape == (3,) and valid.dtype == bool

    @pytest.mark.parametrize("k", [2, 3, 5, 7])
    def test_noise_free_exact(self, rng, k):
        X = rng.normal(size=(500, 3))
        P, valid, rms = triangulate_midpoint(*rays_through(rng, X, k), return_rms=True)
        assert valid.all()
        assert np.abs(P - X).max() < 1e-11
        assert rms.max() < 1e-12

    @pytest.mark.parametrize("k", [2, 5, 6])
    def test_matches_numpy_reference(self, rng, k):
        X = rng.normal(size=(300, 3))
        o, d = rays_through(rng, X, k, spread=3.0)
        d = d + 0.05 * rng.normal(size=d.shape)  # rays no longer meet
        P, valid = triangulate_midpoint(o, d)
        Pr, vr = triangulate_midpoint_reference(o, d)
        assert np.array_equal(valid, vr)
        # both are accurate to ~ cond(A) * eps; on well-spread rays they agree to 1e-12
        u = d / np.linalg.norm(d, axis=-1, keepdims=True)
        cond = np.linalg.cond(k * np.eye(3) - np.einsum("nki,nkj->nij", u, u))
        well = cond < 100
        assert well.mean() > 0.8
        assert np.abs(P - Pr)[well].max() < 1e-12
        assert np.all(np.abs(P - Pr).max(axis=1) < 1e-14 * cond * (1 + np.abs(X).max()) * 10)

    def test_minimises_summed_squared_distance(self, rng):
        X = rng.normal(size=(20, 3))
        o, d = rays_through(rng, X, 4)
        d = d + 0.1 * rng.normal(size=d.shape)
        P, _ = triangulate_midpoint(o, d)
        u = d / np.linalg.norm(d, axis=-1, keepdims=True)

        def cost(Y):
            v = Y[:, None, :] - o
            return np.sum(np.linalg.norm(np.cross(v, u), axis=-1) ** 2, axis=1)

        c0 = cost(P)
        for _ in range(10):
            assert np.all(cost(P + 1e-4 * rng.normal(size=P.shape)) >= c0)

    def test_seed_explicit_formula(self, rng):
        # the seed's (3+n)x(3+n) linear system, solved densely, gives the same point
        X = rng.normal(size=(1, 3))
        o, d = rays_through(rng, X, 3)
        d = d + 0.05 * rng.normal(size=d.shape)
        A, B = o[0], d[0] / np.linalg.norm(d[0], axis=1, keepdims=True)
        n = 3
        M = np.zeros((3 + n, 3 + n))
        M[:3, :3] = n * np.eye(3)
        rhs = np.zeros(3 + n)
        for i in range(n):
            M[:3, 3 + i] = -B[i]
            M[3 + i, :3] = -B[i]
            M[3 + i, 3 + i] = 1
            rhs[:3] += A[i]
            rhs[3 + i] = -B[i] @ A[i]
        sol = np.linalg.solve(M, rhs)
        P, _ = triangulate_midpoint(o, d)
        assert np.allclose(P[0], sol[:3], atol=1e-12)

    def test_ragged_tracks_equal_dense(self, rng):
        X = rng.normal(size=(50, 3))
        o, d = rays_through(rng, X, 3)
        d = d + 0.02 * rng.normal(size=d.shape)
        P, v = triangulate_midpoint(o, d)
        perm = rng.permutation(150)
        track = np.repeat(np.arange(50), 3)[perm]
        Pt, vt, rms = triangulate_midpoint(o.reshape(-1, 3)[perm], d.reshape(-1, 3)[perm], track=track, return_rms=True)
        assert np.array_equal(v, vt)
        assert np.abs(P - Pt).max() < 1e-12
        assert np.all(rms > 0)

    def test_ragged_varying_lengths_and_missing(self, rng):
        X = rng.normal(size=(4, 3))
        counts = [2, 5, 1, 0]
        o_list, d_list, tr = [], [], []
        for i, c in enumerate(counts):
            if c:
                o, d = rays_through(rng, X[i:i + 1], c)
                o_list.append(o[0]); d_list.append(d[0]); tr += [i] * c
        P, valid = triangulate_midpoint(np.concatenate(o_list), np.concatenate(d_list), track=tr, n_points=4)
        assert valid.tolist() == [True, True, False, False]
        assert np.allclose(P[:2], X[:2], atol=1e-11)
        assert np.isnan(P[2:]).all()

    def test_parallel_rays_invalid_nan(self, rng):
        o = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 1, 0]]], dtype=float)
        d = np.array([[[0, 0, 1], [0, 0, 1]], [[0, 0, 1], [0, 1e-9, 1]]], dtype=float)
        P, valid, rms = triangulate_midpoint(o, d, return_rms=True)
        assert not valid.any()
        assert np.isnan(P).all() and np.isnan(rms).all()

    def test_min_angle_threshold(self):
        o = np.array([[[0.0, 0, 0], [1, 0, 0]]])
        for ang, expect in [(1e-3, True), (1e-7, False)]:
            d = np.array([[[0, 0, 1.0], [np.sin(ang), 0, np.cos(ang)]]])
            _, valid = triangulate_midpoint(o, d, min_angle_rad=1e-5)
            assert valid[0] == expect

    def test_noisy_statistics(self, rng):
        X = rng.normal(size=(4000, 3))
        o, d = rays_through(rng, X, 2, spread=3.0)
        P0, _ = triangulate_midpoint(o, d)
        d_noisy = d / np.linalg.norm(d, axis=-1, keepdims=True) + 1e-3 * rng.normal(size=d.shape)
        P, valid = triangulate_midpoint(o, d_noisy)
        err = np.linalg.norm(P - X, axis=1)
        # error grows linearly with the noise: 1e-3 rad at ~6 units range -> mm-level errors
        assert valid.all() and 1e-4 < np.median(err) < 3e-2
        P2, _ = triangulate_midpoint(o, d / np.linalg.norm(d, axis=-1, keepdims=True) + 2e-3 * rng.normal(size=d.shape))
        ratio = np.median(np.linalg.norm(P2 - X, axis=1)) / np.median(err)
        assert 1.6 < ratio < 2.4

    def test_errors(self, rng):
        o = rng.normal(size=(3, 2, 3))
        with pytest.raises(ValueError, match=r"needs K >= 2.*K = 1"):
            triangulate_midpoint(o[:, :1], o[:, :1])
        with pytest.raises(ValueError, match="same shape"):
            triangulate_midpoint(o, o[:2])
        with pytest.raises(ValueError, match=r"origins must have shape \(N,K,3\)"):
            triangulate_midpoint(o[..., :2], o[..., :2])
        bad = o.copy()
        bad[1, 1, 2] = np.nan
        with pytest.raises(ValueError, match=r"must be finite.*point 1, ray 1"):
            triangulate_midpoint(o, bad)
        zero = o.copy()
        zero[2, 0] = 0
        with pytest.raises(ValueError, match=r"directions must be non-zero at point 2, ray 0"):
            triangulate_midpoint(o, zero)
        flat = rng.normal(size=(6, 3))
        with pytest.raises(ValueError, match="track must have shape"):
            triangulate_midpoint(flat, flat, track=[0, 1])
        with pytest.raises(ValueError, match="track is out of range at ray 5"):
            triangulate_midpoint(flat, flat, track=[0, 0, 1, 1, 2, 7], n_points=3)
        with pytest.raises(ValueError, match="track must be non-negative"):
            triangulate_midpoint(flat, flat, track=[0, 0, 1, 1, 2, -1])
        with pytest.raises(TypeError, match="track must hold integers"):
            triangulate_midpoint(flat, flat, track=np.full(6, 0.5))
        with pytest.raises(ValueError, match="n_points is only used with track"):
            triangulate_midpoint(o, o, n_points=3)
        with pytest.raises(ValueError, match="min_angle_rad"):
            triangulate_midpoint(o, o, min_angle_rad=-1.0)

    def test_non_contiguous_and_int_inputs(self, rng):
        X = rng.normal(size=(10, 3))
        o, d = rays_through(rng, X, 2)
        P, _ = triangulate_midpoint(np.asfortranarray(o), d[:, ::-1][:, ::-1])
        assert np.allclose(P, X)
        P1, v1 = triangulate_midpoint(np.zeros((1, 2, 3), dtype=int), np.array([[[1, 0, 0], [0, 1, 0]]]))
        assert v1[0] and np.allclose(P1, 0)


class TestRefineAngular:
    def test_noise_free_fixed_point(self, rng):
        X = rng.normal(size=(30, 3))
        o, d = rays_through(rng, X, 3)
        P, rms = refine_points_angular(X, o, d)
        assert np.allclose(P, X, atol=1e-12) and rms.max() < 1e-12

    def test_improves_angular_error(self, rng):
        X = rng.normal(size=(200, 3))
        o = np.concatenate([X[:, None] + np.array([0, 0, -1.0]) + 0.1 * rng.normal(size=(200, 1, 3)),
                            X[:, None] + np.array([0, 0, -20.0]) + rng.normal(size=(200, 1, 3))], axis=1)
        d = X[:, None] - o
        d = d / np.linalg.norm(d, axis=-1, keepdims=True) + 1e-3 * rng.normal(size=d.shape)
        P0, _ = triangulate_midpoint(o, d)

        def ang_rms(P):
            v = P[:, None] - o
            u = d / np.linalg.norm(d, axis=-1, keepdims=True)
            s = np.linalg.norm(np.cross(v / np.linalg.norm(v, axis=-1, keepdims=True), u), axis=-1)
            return np.sqrt(np.mean(np.arcsin(s) ** 2, axis=1))

        P1, rms1 = refine_points_angular(P0, o, d)
        assert np.allclose(rms1, ang_rms(P1))
        assert np.all(ang_rms(P1) <= ang_rms(P0) + 1e-15)
        assert np.mean(ang_rms(P1)) < 0.9 * np.mean(ang_rms(P0))

    def test_tracks_and_nan_passthrough(self, rng):
        X = rng.normal(size=(3, 3))
        o, d = rays_through(rng, X, 2)
        init = X.copy()
        init[1] = np.nan
        P, rms = refine_points_angular(init, o.reshape(-1, 3), d.reshape(-1, 3), track=np.repeat(np.arange(3), 2))
        assert np.isnan(P[1]).all() and np.isnan(rms[1])
        assert np.allclose(P[[0, 2]], X[[0, 2]])


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_c = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
_v = st.tuples(_c, _c, _c).map(np.array)


@given(_v, _v, _v, st.integers(2, 6))
@settings(max_examples=200, deadline=None)
def test_property_point_on_all_rays_is_recovered(X, o1, o2, k):
    """Any point lying on every ray is the mid-point, whatever the ray geometry."""
    origins = np.stack([o1 + j * (o2 - o1) / k + np.array([0.0, j, -j]) for j in range(k)])
    d = X - origins
    if np.min(np.linalg.norm(d, axis=1)) < 1e-2:
        return
    # rays meeting at >= 0.05 rad: the 3x3 system has condition number < ~1e3
    P, valid = triangulate_midpoint(origins[None], d[None], min_angle_rad=0.05)
    if valid[0]:
        assert np.allclose(P[0], X, atol=1e-11 * (1 + np.abs(X).max() + np.abs(origins).max()) * 1e3)


@pytest.mark.parametrize("threshold", [1e-4, 0.01, 0.3])
def test_min_angle_rad_is_the_angle_between_two_rays(threshold):
    # absolute semantics, not shared with the reference: 2 % either side of the threshold
    def pair(angle):
        o = np.array([[0.0, 0, 0], [1.0, 0, 0]])
        d = np.array([[0.0, 0, 1], [np.sin(angle), 0, np.cos(angle)]])
        return o, d

    for angle, want in ((threshold * 1.02, True), (threshold * 0.98, False)):
        o, d = pair(angle)
        _, valid = triangulate_midpoint(o[None], d[None], min_angle_rad=threshold)
        assert bool(valid[0]) is want, (angle, threshold)
        _, valid = triangulate_midpoint(o, d, track=[0, 0], min_angle_rad=threshold)
        assert bool(valid[0]) is want


def test_exact_threshold_path_matches_the_kernel(rng):
    # the re-decision of borderline points (numpy) gives what the kernel gives for valid points
    from raycam.triangulate import _exact_threshold, _min_eigenvalue

    o, d = rng.normal(size=(8, 3, 3)), rng.normal(size=(8, 3, 3))
    X, v, r = triangulate_midpoint(o, d, return_rms=True)
    X2, v2, r2 = np.full((8, 3), np.nan), np.zeros(8, bool), np.full(8, np.nan)
    _exact_threshold(o.reshape(-1, 3), d.reshape(-1, 3), np.repeat(np.arange(8), 3), np.arange(8),
                     _min_eigenvalue(1e-6), X2, v2, r2)
    assert v.all() and v2.all()
    np.testing.assert_allclose(X2, X, atol=1e-12)
    np.testing.assert_allclose(r2, r, atol=1e-12)
    # a large threshold just below the angle: valid, with the right point and RMS
    a = 0.5
    o1 = np.array([[[0.0, 0, 0], [1.0, 0, 0]]])
    d1 = np.array([[[0.0, 0, 1], [-np.sin(a), 0, np.cos(a)]]])
    P, ok, rms = triangulate_midpoint(o1, d1, min_angle_rad=0.49, return_rms=True)
    assert ok[0] and rms[0] < 1e-12
    np.testing.assert_allclose(P[0], [0, 0, 1 / np.tan(a)], atol=1e-12)


# --- mutation survivors (docs/testing.md): each test kills one ---------------------------------

def test_track_form_shape_errors_and_empty():
    o = np.zeros((4, 2))
    with pytest.raises(ValueError, match=r"triangulate_midpoint: with track, origins must have shape \(M,3\)"):
        triangulate_midpoint(o, o, track=[0, 0, 1, 1])
    X, valid = triangulate_midpoint(np.zeros((0, 3)), np.zeros((0, 3)), track=np.zeros(0, np.int64), n_points=0)
    assert X.shape == (0, 3) and valid.shape == (0,)
    with pytest.raises(ValueError, match="n_points must be a non-negative integer"):
        triangulate_midpoint(np.zeros((0, 3)), np.zeros((0, 3)), track=np.zeros(0, np.int64), n_points=-1)


def test_refine_points_angular_input_errors():
    from raycam.triangulate import refine_points_angular

    X = np.zeros((2, 3))
    o = np.zeros((2, 2, 3))
    d = np.ones((2, 2, 3))
    with pytest.raises(ValueError, match=r"refine_points_angular: origins and directions must have shape \(2,K,3\)"):
        refine_points_angular(X, o, d[:, :, :2])
    with pytest.raises(ValueError, match=r"must have shape \(2,K,3\)"):
        refine_points_angular(X, o[:1], d[:1])
    with pytest.raises(ValueError, match="refine_points_angular: track must be < 2"):
        refine_points_angular(X, o.reshape(-1, 3), d.reshape(-1, 3), track=[0, 1, 2, 1])
    dz = d.reshape(-1, 3).copy()
    dz[2] = 0
    with pytest.raises(ValueError, match="refine_points_angular: directions must be non-zero, got a zero vector at row 2"):
        refine_points_angular(X, o.reshape(-1, 3), dz, track=[0, 0, 1, 1])
