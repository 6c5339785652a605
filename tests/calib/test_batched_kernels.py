"""The batched kernels of the dense calibration's hot paths (issue 14 section 3) against their
NumPy references: the 3x3 top eigenpairs of the ray fits (``_common.top_eigen``), the scene
size without the per-image masks and duplicate removal (``report.scene_size``), and the
collapse check on the observed pixels only (``checks.collapse_share``)."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from raycam.calib._common import top_eigen
from raycam.calib.checks import IN_PLANE_SINE, collapse_share
from raycam.calib.report import scene_size
from raycam.geometry import Pose, Rays, so3_exp


def _sym(rng, n):
    A = rng.normal(size=(n, 3, 3))
    return A + A.transpose(0, 2, 1)


def test_top_eigen_matches_eigh(rng):
    S = _sym(rng, 5000)
    w, v = top_eigen(S)
    wr, vr = np.linalg.eigh(S)
    np.testing.assert_allclose(w, wr[:, -1], rtol=0, atol=1e-12 * np.abs(wr).max())
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-14)
    # the eigenvector up to its sign, where the top eigenvalue is separated from the next
    gap = (wr[:, -1] - wr[:, -2]) / np.abs(wr).max(axis=1)
    sep = gap > 1e-3
    assert sep.mean() > 0.95
    # the sine of the angle to eigh's (the closed form where the gap exceeds 1e-2, else iterative)
    assert np.max(np.linalg.norm(np.cross(v[sep], vr[sep, :, -1]), axis=1)) < 1e-12
    # the residual of the eigen equation
    r = np.einsum("nab,nb->na", S, v) - w[:, None] * v
    assert np.max(np.linalg.norm(r, axis=1)) < 1e-12 * np.abs(wr).max()


def test_top_eigen_scatter_matrices_of_rays(rng):
    # what the ray fits decompose: near rank-1 scatter of points along a line, at scene scales
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    lam = rng.uniform(1, 5, size=(2000, 6))
    Y = lam[..., None] * d[:, None] + 1e-6 * rng.normal(size=(2000, 6, 3))
    S = np.einsum("nka,nkb->nab", Y, Y)
    w, v = top_eigen(S)
    assert np.max(np.linalg.norm(np.cross(v, d), axis=1)) < 1e-5  # the line, to the 1e-6 noise
    wr, vr = np.linalg.eigh(S)
    np.testing.assert_allclose(w, wr[:, -1], rtol=1e-13)
    assert np.max(np.linalg.norm(np.cross(v, vr[:, :, -1]), axis=1)) < 1e-13  # eigh's, to rounding


def test_top_eigen_reads_the_lower_triangle_and_threads_do_not_change_it(rng):
    S = _sym(rng, 40000)
    upper = np.triu_indices(3, 1)
    T = S.copy()
    T[:, upper[0], upper[1]] = 99.0  # garbage above the diagonal, as eigh(UPLO="L") ignores
    np.testing.assert_array_equal(top_eigen(T)[0], top_eigen(S)[0])
    a, b = top_eigen(S, threads=1), top_eigen(S, threads=3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_top_eigen_degenerate_inputs():
    S = np.zeros((4, 3, 3))
    S[1] = np.diag([1.0, 2.0, 3.0])
    S[2, 0, 0] = np.nan
    S[3] = np.eye(3)
    w, v = top_eigen(S)
    assert w[0] == 0.0 and np.isclose(np.linalg.norm(v[0]), 1.0)
    assert w[1] == 3.0 and np.allclose(np.abs(v[1]), [0, 0, 1])
    assert np.isnan(w[2]) and np.isnan(v[2]).all()
    assert w[3] == pytest.approx(1.0) and np.isclose(np.linalg.norm(v[3]), 1.0)
    w, v = top_eigen(np.zeros((0, 3, 3)))
    assert w.shape == (0,) and v.shape == (0, 3)
    with pytest.raises(ValueError, match="sym3_top_eigen: threads must be >= 1"):
        top_eigen(S, threads=0)


def _reference_scene_size(P, j, poses):
    """The diameter of every posed observed point, by the hull of all of them at once."""
    X = np.concatenate([poses[int(k)].apply(P[j == k]) for k in np.unique(j)])
    H = X[ConvexHull(X).vertices]
    return float(np.sqrt(np.max(np.sum((H[:, None] - H[None]) ** 2, axis=-1))))


@pytest.mark.parametrize("shuffle", [False, True])
def test_scene_size_of_dense_repeated_points_is_the_diameter(rng, shuffle):
    # dense planar grids with repeated points (as decoded screens give), a disc and a square
    P, J = [], []
    for k in range(4):
        Q = np.c_[np.round(rng.uniform(0, 0.5, size=(20000, 2)), 3), np.zeros(20000)]
        if k % 2:
            Q = Q[np.hypot(Q[:, 0] - 0.25, Q[:, 1] - 0.25) < 0.25]
        P.append(Q)
        J.append(np.full(len(Q), k))
    P, J = np.concatenate(P), np.concatenate(J)
    poses = Pose(so3_exp(rng.normal(size=(4, 3))), rng.normal(size=(4, 3)))
    if shuffle:
        perm = rng.permutation(len(J))
        P, J = P[perm], J[perm]
    assert scene_size(P, J, poses) == pytest.approx(_reference_scene_size(P, J, poses), rel=1e-14)


def test_scene_size_degenerate_sets(rng):
    poses = Pose(np.stack([np.eye(3)] * 3), np.array([[0.0, 0, 0], [10, 0, 0], [0, 0, 0]]))
    line = np.c_[np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)]  # collinear, image 1
    P = np.concatenate([line, [[0.0, 0, 0]] * 20, [[0.0, 0.5, 0]]])  # image 0: one point 20 times
    J = np.r_[np.ones(50, int), np.zeros(20, int), [2]]
    assert scene_size(P, J, poses) == pytest.approx(np.hypot(11.0, 0.5), rel=1e-15)  # (11,0,0) to (0,0.5,0)
    assert scene_size(np.zeros((0, 3)), np.zeros(0, int), poses) == 0.0


def _reference_collapse_share(cal, P, V):
    """The dense (images x pixels) form of the check (the code before the per-image loop)."""
    idx = np.flatnonzero(cal.posed)
    Vp = V[idx] & cal.valid[None]
    n = cal.ref_from_object.R[idx][:, :, 2]
    t = cal.ref_from_object.t[idx]
    d = cal.rays.directions / np.linalg.norm(cal.rays.directions, axis=1, keepdims=True)
    o = cal.rays.origins
    X = np.einsum("jab,jnb->jna", cal.ref_from_object.R[idx], P[idx]) + t[:, None]
    size = float(np.linalg.norm(np.ptp(X[Vp], axis=0))) or 1.0
    sine = np.abs(np.einsum("ja,na->jn", n, np.nan_to_num(d)))
    height = np.abs(np.einsum("ja,jna->jn", n, np.nan_to_num(o)[None] - t[:, None]))
    return float(((sine < IN_PLANE_SINE) & (height < IN_PLANE_SINE * size))[Vp].mean())


@pytest.mark.parametrize("tilt", [0.0, 0.004, 0.5])
def test_collapse_share_equals_the_dense_form(rng, tilt):
    # planes through (near) the centre with rays tilted out of them by random angles around
    # the threshold: shares strictly between 0 and 1; unposed images and invalid rays
    n_img, n_pix = 6, 3000
    R = so3_exp(rng.normal(size=(n_img, 3)))
    t = 0.005 * rng.normal(size=(n_img, 3))
    P = np.c_[rng.uniform(-1, 1, size=(n_img * n_pix, 2)), np.zeros(n_img * n_pix)].reshape(n_img, n_pix, 3)
    V = rng.random((n_img, n_pix)) < 0.5
    X = np.einsum("jab,jnb->jna", R, P) + t[:, None]
    owner = np.argmax(V, axis=0)  # each ray points at its point in one image, tilted
    d = X[owner, np.arange(n_pix)] + tilt * rng.normal(size=(n_pix, 3)) * rng.random((n_pix, 1))
    o = 0.01 * rng.normal(size=(n_pix, 3))
    valid = rng.random(n_pix) < 0.9
    d[~valid] = np.nan
    rays = Rays.__new__(Rays)
    rays.origins, rays.directions = o, d
    posed = np.ones(n_img, bool)
    posed[2] = False
    cal = SimpleNamespace(posed=posed, valid=valid, rays=rays, ref_from_object=Pose(R, t, check=False))
    share = collapse_share(cal, P, V)
    assert share == _reference_collapse_share(cal, P, V)
    if tilt == 0.004:
        assert 0.05 < share < 0.95
    cal.posed = np.zeros(n_img, bool)
    assert np.isnan(collapse_share(cal, P, V))


@pytest.mark.parametrize("central", [False, True])
def test_ray_sums_identical_for_1_and_2_threads(rng, central):
    from raycam.calib.ray_sums import RaySums

    n_img, n_pix = 4, 40000  # more than one block of the kernel (16384 matrices)
    R = so3_exp(0.2 * rng.normal(size=(n_img, 3)))
    t = rng.normal(size=(n_img, 3))
    P = np.c_[rng.normal(size=(n_img * n_pix, 2)), np.zeros(n_img * n_pix)].reshape(n_img, n_pix, 3)
    V = rng.random((n_img, n_pix)) < 0.7
    fits = []
    for threads in (1, 2):
        s = RaySums("central" if central else "noncentral", P, V, np.zeros(3) if central else None,
                    min_extent=0.01, threads=threads)
        for j in range(n_img):
            s.add(j, R[j], t[j])
        fits.append(s.fit())
    for a, b in zip(*fits):
        np.testing.assert_array_equal(a, b)
    assert fits[0][2].sum() > 0.5 * n_pix


def test_duplicate_check_of_sorted_observations():
    # observations sorted by image, then ray (a dense session's order) skip the pair count; a
    # repeated pair in that order is still named (the sorted test fails, the count runs)
    from raycam.calib.bundle import _check_observations

    pi = np.array([0, 0, 0, 1, 1, 2])
    ri = np.array([1, 4, 7, 0, 4, 4])
    P = np.zeros((6, 3))
    obs = _check_observations("f", 8, 3, ri, pi, P)
    assert np.array_equal(obs.ray_index, ri) and np.array_equal(obs.pose_index, pi)
    with pytest.raises(ValueError, match=r"^f: duplicate observation of ray 4 in image 1$"):
        _check_observations("f", 8, 3, np.r_[ri[:5], 4, 4], np.r_[pi[:5], 1, 2], np.zeros((7, 3)))


@pytest.mark.parametrize("central", [False, True])
def test_ray_sums_add_moments_match_numpy(rng, central):
    # the C++ pass (ray_sums.h) against the NumPy form it replaced: count, shift, moments
    from raycam.calib.ray_sums import RaySums

    n_img, n_pix = 3, 500
    R = so3_exp(rng.normal(size=(n_img, 3)))
    t = rng.normal(size=(n_img, 3))
    P = rng.normal(size=(n_img, n_pix, 3))
    V = rng.random((n_img, n_pix)) < 0.6
    centre = np.array([0.1, 0.2, -0.3])
    s = RaySums("central" if central else "noncentral", P, V, centre if central else None)
    n, c = np.zeros(n_pix, int), (np.tile(centre, (n_pix, 1)) if central else np.full((n_pix, 3), np.nan))
    s1, s2 = np.zeros((n_pix, 3)), np.zeros((n_pix, 3, 3))
    for j in range(n_img):
        s.add(j, R[j], t[j])
        idx = np.flatnonzero(V[j])
        X = P[j, idx] @ R[j].T + t[j]
        if not central:
            first = n[idx] == 0
            c[idx[first]] = X[first]
        Y = X - c[idx]
        n[idx] += 1
        s1[idx] += Y
        s2[idx] += Y[:, :, None] * Y[:, None, :]
    assert np.array_equal(s.n, n) and np.array_equal(s.dirty, n > 0)
    np.testing.assert_allclose(s.c, c, rtol=0, atol=1e-14)
    np.testing.assert_allclose(s.s1, s1, rtol=0, atol=1e-13)
    np.testing.assert_allclose(s.s2, s2, rtol=0, atol=1e-13)
    assert np.array_equal(s.s2, s.s2.transpose(0, 2, 1))  # exactly symmetric, as eigh's input was


@pytest.mark.parametrize("index", [[2, 0, 2, 1, 0, 2], [0, 0, 1, 2, 2, 2], [5], []])
def test_index_groups(index):
    from raycam.calib._common import index_groups

    index = np.array(index, dtype=np.int64)
    got = [(k, np.arange(index.size)[rows].tolist()) for k, rows in index_groups(index)]
    want = [(int(k), np.flatnonzero(index == k).tolist()) for k in np.unique(index)]
    assert got == want


def test_point_ray_residuals_equal_the_dense_form(rng):
    # only the observed points are measured; the numbers are those of the (n,N) form
    from raycam.calib._common import point_ray_residuals

    n, N = 4, 3000
    X = rng.normal(size=(n, N, 3))
    V = rng.random((n, N)) < 0.5
    X[~V] = np.nan
    o = rng.normal(size=(N, 3))
    d = rng.normal(size=(N, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ok = rng.random(N) < 0.9
    o[~ok] = d[~ok] = np.nan
    r, rms = point_ray_residuals(X, V, o, d, ok)
    dense = np.where(V & ok[None], np.linalg.norm(np.cross(X - o[None], d[None]), axis=2), np.nan)
    assert np.array_equal(r, dense, equal_nan=True)
    assert rms == float(np.sqrt(np.mean(dense[np.isfinite(dense)] ** 2)))
    assert np.isnan(point_ray_residuals(X, np.zeros_like(V), o, d, ok)[1])
