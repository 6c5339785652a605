"""gp3p: the generalized three-point pose (seed section 4.1)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose, absolute_orientation
from raycam.pose import gp3p, gp3p_batch


def make_problems(rng, n, spread=1.0, depth=4.0):
    """n random triples: cam_from_world, world points, origins spread `spread` (camera
    frame), directions from the origins to the points (so every depth is positive)."""
    gt = Pose.random(rng, n, translation_scale=1.0)
    X = rng.normal(size=(n, 3, 3))
    Xc = np.einsum("nij,nkj->nki", gt.R, X) + gt.t[:, None, :]
    Xc[..., 2] += depth  # keep the scene in front of the rig
    gt = Pose(gt.R, gt.t + [0, 0, depth], check=False)
    o = rng.normal(size=(n, 3, 3)) * spread
    d = Xc - o
    d *= rng.uniform(0.5, 2.0, size=(n, 3, 1))  # any length
    return o, d, X, gt


def rot_err(Ra, Rb):
    """Rotation angle (rad) between rotations, accurate for tiny angles."""
    return 2 * np.arcsin(np.minimum(np.linalg.norm(Ra - Rb, axis=(-2, -1)) / (2 * np.sqrt(2)), 1.0))


def best_errors(R, t, count, gt):
    """Per problem: rotation and translation error of the solution closest to gt."""
    er = rot_err(R, gt.R[:, None])
    et = np.linalg.norm(t - gt.t[:, None], axis=-1)
    er = np.where(np.isnan(er), np.inf, er)
    et = np.where(np.isnan(et), np.inf, et)
    k = np.argmin(er, axis=1)
    idx = np.arange(len(k))
    return er[idx, k], et[idx, k]


def residuals(R, t, o, d, X):
    """Per solution: the largest distance of R X_i + t from ray i, and the smallest depth."""
    Y = np.einsum("nsij,nkj->nski", R, X) + t[:, :, None, :]
    v = Y - o[:, None]
    du = d / np.linalg.norm(d, axis=-1, keepdims=True)
    dist = np.linalg.norm(np.cross(v, du[:, None]), axis=-1).max(-1)
    depth = np.einsum("nski,nki->nsk", v, du).min(-1)
    return dist, depth


# --- NumPy reference: the same elimination, roots by numpy's companion matrix, Newton on the
# depths, pose by Procrustes.
def gp3p_reference(o, d, X):
    P = np.polynomial.polynomial
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    D = {(i, j): np.sum((X[i] - X[j]) ** 2) for i, j in [(0, 1), (0, 2), (1, 2)]}

    def quad(i, j):  # e_ij as monic quadratic in l_j with coefficients in l_i: (p, q)
        oij = o[i] - o[j]
        p = np.array([-2 * d[j] @ oij, -2 * d[i] @ d[j]])
        q = np.array([oij @ oij - D[i, j], 2 * d[i] @ oij, 1.0])
        return p, q

    p1, q1 = quad(0, 2)
    p2, q2 = quad(1, 2)
    p, q = quad(0, 1)
    # G(l1, l2) as a 2-D coefficient array G[i, j] l1^i l2^j
    def outer(a, b):
        return np.outer(a, b)
    one = np.array([1.0])
    G = np.zeros((5, 5))
    def add(M):
        G[: M.shape[0], : M.shape[1]] += M
    Q = [(q1, one, 1), (one, q2, -1)]
    Pp = [(p1, one, 1), (one, p2, -1)]
    S = [(p1, q2, 1), (q1, p2, -1)]
    for a1, b1, s1 in Q:
        for a2, b2, s2 in Q:
            add(s1 * s2 * outer(P.polymul(a1, a2), P.polymul(b1, b2)))
    for a1, b1, s1 in Pp:
        for a2, b2, s2 in S:
            add(s1 * s2 * outer(P.polymul(a1, a2), P.polymul(b1, b2)))
    r = [G[:, k].copy() for k in range(5)]
    for k in range(4, 1, -1):
        r[k - 1] = P.polysub(r[k - 1], P.polymul(p, r[k]))
        r[k - 2] = P.polysub(r[k - 2], P.polymul(q, r[k]))
    A, B = r[1], r[0]
    F = P.polyadd(P.polysub(P.polymul(B, B), P.polymul(p, P.polymul(A, B))), P.polymul(q, P.polymul(A, A)))
    sols = []
    for l1 in P.polyroots(F):
        if abs(l1.imag) > 1e-7 * max(1.0, abs(l1)) or l1.real <= 0:
            continue
        l1 = l1.real
        l2 = -P.polyval(l1, B) / P.polyval(l1, A)
        l3 = -(P.polyval(l1, q1) - P.polyval(l2, q2)) / (P.polyval(l1, p1) - P.polyval(l2, p2))
        lam = np.array([l1, l2, l3])
        for _ in range(5):  # Newton on the three distance equations
            pairs = [(0, 1), (0, 2), (1, 2)]
            v = [o[i] - o[j] + lam[i] * d[i] - lam[j] * d[j] for i, j in pairs]
            e = np.array([v[k] @ v[k] - D[ij] for k, ij in enumerate(pairs)])
            J = np.zeros((3, 3))
            for k, (i, j) in enumerate(pairs):
                J[k, i], J[k, j] = 2 * d[i] @ v[k], -2 * d[j] @ v[k]
            lam = lam - np.linalg.solve(J, e)
        if np.any(lam <= 0):
            continue
        pose, _ = absolute_orientation(X, o + lam[:, None] * d)
        sols.append(pose)
    return sols


def test_conventions_cam_from_world():
    # World points seen by a camera 5 units behind the world origin, rotated 90 deg about z.
    X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    cam_from_world = Pose.from_rotvec([0, 0, np.pi / 2], [0.2, -0.1, 5.0])
    o = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]])
    d = cam_from_world.apply(X) - o
    poses = gp3p(o, d, X)
    assert any(np.allclose(p.R, cam_from_world.R, atol=1e-10) and np.allclose(p.t, [0.2, -0.1, 5.0], atol=1e-10)
               for p in poses)
    # every solution maps the world points onto their rays (x_cam = R x_world + t), in front
    for p in poses:
        v = p.apply(X) - o
        assert np.allclose(np.cross(v, d), 0, atol=1e-10)
        assert np.all(np.einsum("ij,ij->i", v, d) > 0)


@pytest.mark.parametrize("spread", [1.0, 1e-6, 0.0], ids=["generic", "near-central", "central"])
def test_noise_free_exact(rng, spread):
    o, d, X, gt = make_problems(rng, 2000, spread)
    R, t, count = gp3p_batch(o, d, X)
    er, et = best_errors(R, t, count, gt)
    assert np.all(count >= 1) and np.all(count <= 8)
    if spread == 0.0:
        assert np.all(count <= 4)  # central P3P: at most 4 solutions in front
    assert np.median(er) < 1e-13
    assert np.mean(er < 1e-9) >= 0.999 and np.mean(et < 1e-8) >= 0.999
    # every returned solution solves the equations with positive depths
    dist, depth = residuals(R, t, o, d, X)
    ok = np.arange(8)[None] < count[:, None]
    assert np.nanmax(np.where(ok, dist, np.nan)) < 1e-8
    assert np.all(depth[ok] > 0)
    assert np.all(np.isnan(R[~ok])) and np.all(np.isnan(t[~ok]))


def test_near_central_matches_central(rng):
    # Origins 1e-6 apart: the solutions move by O(1e-6) from those of the collapsed triple.
    o, d, X, gt = make_problems(rng, 300, spread=0.0)
    jitter = rng.normal(size=o.shape) * 1e-6
    Y = np.einsum("nij,nkj->nki", gt.R, X) + gt.t[:, None, :]
    d_near = Y - (o + jitter)
    Rc, tc, cc = gp3p_batch(o, d, X)
    Rn, tn, cn = gp3p_batch(o + jitter, d_near, X)
    same = cc == cn
    assert np.mean(same) > 0.97  # a root may cross zero depth in rare cases
    for i in np.nonzero(same)[0]:
        for k in range(cc[i]):
            e = rot_err(Rn[i, : cn[i]], Rc[i, k]).min()
            assert e < 1e-3


def test_matches_numpy_reference(rng):
    o, d, X, _ = make_problems(rng, 200, spread=1.0)
    R, t, count = gp3p_batch(o, d, X)
    n_multi = n_differ = 0
    for i in range(len(o)):
        ref = gp3p_reference(o[i], d[i], X[i])
        # the reference's plain back-substitution may lose a rare root: compare where counts agree
        if len(ref) != count[i]:
            n_differ += 1
            continue
        n_multi += count[i] > 1
        for p in ref:
            assert rot_err(R[i, : count[i]], p.R).min() < 1e-9
    assert n_multi > 50 and n_differ <= 2


def test_single_and_batch_agree(rng):
    o, d, X, _ = make_problems(rng, 50, spread=0.5)
    R, t, count = gp3p_batch(o, d, X)
    for i in range(50):
        poses = gp3p(o[i], d[i], X[i])
        assert len(poses) == count[i]
        for k, p in enumerate(poses):
            assert np.array_equal(p.R, R[i, k]) and np.array_equal(p.t, t[i, k])


def test_agrees_with_poselib(rng):
    poselib = pytest.importorskip("poselib")
    o, d, X, gt = make_problems(rng, 300, spread=1.0)
    R, t, count = gp3p_batch(o, d, X)
    matched = 0
    for i in range(len(o)):
        du = d[i] / np.linalg.norm(d[i], axis=1, keepdims=True)
        for s in poselib.gp3p(o[i], du, X[i]):
            v = X[i] @ s.R.T + s.t - o[i]
            if np.any(np.einsum("ij,ij->i", v, du) <= 0):
                continue  # raycam returns only poses with the points in front of the rays
            if np.abs(np.cross(v / np.linalg.norm(v, axis=1, keepdims=True), du)).max() > 1e-6:
                continue  # an inaccurate poselib root
            assert rot_err(R[i, : count[i]], s.R).min() < 1e-6
            matched += 1
    assert matched >= len(o)


def test_points_behind_give_no_pose():
    X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    cam_from_world = Pose(np.eye(3), [0, 0, 5])
    o = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]])
    d = -(cam_from_world.apply(X) - o)  # rays pointing away from the points
    for p in gp3p(o, d, X):
        v = p.apply(X) - o
        assert np.all(np.einsum("ij,ij->i", v, d) > 0)
        assert not np.allclose(p.t, [0, 0, 5])


@pytest.mark.parametrize("case", ["collinear", "coincident"])
def test_degenerate_points_give_no_solution(rng, case):
    o = rng.normal(size=(3, 3))
    d = rng.normal(size=(3, 3))
    if case == "collinear":
        X = np.array([[0.0, 0, 0], [1, 1, 1], [2.5, 2.5, 2.5]])
    else:
        X = np.array([[1.0, 2, 3], [1, 2, 3], [0, 0, 1]])
    assert gp3p(o, d, X) == []
    R, t, count = gp3p_batch(o[None], d[None], X[None])
    assert count[0] == 0 and np.all(np.isnan(R)) and np.all(np.isnan(t))


def test_bad_inputs():
    good = np.eye(3) + 0.1
    with pytest.raises(ValueError, match=r"gp3p: points_world must have shape \(3,3\), got \(2,3\)"):
        gp3p(good, good, good[:2])
    with pytest.raises(ValueError, match="gp3p: origins must be finite"):
        gp3p(np.where(good > 1, np.nan, good), good, good)
    with pytest.raises(ValueError, match="gp3p: directions must be non-zero"):
        gp3p(good, np.zeros((3, 3)), good)
    with pytest.raises(TypeError, match="gp3p: directions must be a numeric array"):
        gp3p(good, "abc", good)
    with pytest.raises(ValueError, match="gp3p_batch: origins, directions and points_world must have the same length"):
        gp3p_batch(np.zeros((2, 3, 3)), np.ones((3, 3, 3)), np.ones((3, 3, 3)))
    with pytest.raises(ValueError, match=r"gp3p_batch: directions must have shape \(N,3,3\)"):
        gp3p_batch(np.zeros((2, 3, 3)), np.ones((2, 3)), np.ones((2, 3, 3)))


# --- the root finder (Sturm isolation + polish), through its testing hook
P = np.polynomial.polynomial


def real_roots(coeffs, lo, hi):
    from raycam import _core

    roots, near_double = _core._real_roots(np.asarray(coeffs, dtype=float), lo, hi)
    return np.array(roots), near_double


def test_root_finder_random_octics(rng):
    # 0-8 real roots (and complex pairs for the rest), compared with the known roots in (lo, hi]
    tested = 0
    for _ in range(400):
        n_real = rng.integers(0, 9)
        n_real -= (8 - n_real) % 2
        r = np.sort(rng.uniform(-3, 3, n_real))
        if n_real > 1 and np.min(np.diff(r)) < 0.05:
            continue  # (closer roots of rounded coefficients move by more than the tolerance)
        pairs = [(a, b) for a, b in zip(rng.uniform(-3, 3, 4), rng.uniform(0.1, 2, 4))][: (8 - n_real) // 2]
        c = P.polyfromroots(r) if n_real else np.array([1.0])
        for a, b in pairs:
            c = P.polymul(c, [a * a + b * b, -2 * a, 1.0])
        c = c * rng.uniform(0.1, 10) * rng.choice([-1, 1])
        lo, hi = (0.0, np.inf) if rng.random() < 0.5 else (-np.inf, np.inf)
        found, near = real_roots(c, lo, hi)
        want = r[(r > lo) & (r <= hi)]
        assert len(found) == len(want)
        assert np.allclose(found, want, rtol=0, atol=1e-9)
        # a near-double candidate is a hint the caller validates; never on top of a found root
        assert np.isnan(near) or np.all(np.abs(found - near) > 1e-6)
        tested += 1
    assert tested > 100


@pytest.mark.parametrize(
    "coeffs, lo, hi, want",
    [
        ([-1, 0, 0, 0, 0, 0, 0, 0, 1], 0.0, np.inf, [1.0]),  # Sturm chain degrees 8, 7, 0
        ([-1, 0, 0, 0, 0, 0, 0, 0, 1], -2.0, 2.0, [-1.0, 1.0]),
        (P.polymul([-1, 0, 0, 0, 1], [-2, 0, 0, 0, 1]), -np.inf, np.inf,  # drops by 4
         [-(2 ** 0.25), -1.0, 1.0, 2 ** 0.25]),
        ([0, -1, 0, 1], -2.0, 2.0, [-1.0, 0.0, 1.0]),  # a root at an evaluation point
        (P.polyfromroots([1, 3]), 0.0, 1.0, [1.0]),  # (lo, hi]: the root at hi counts
        (P.polyfromroots([1, 3]), 1.0, 3.0, [3.0]),  # ... the one at lo does not
        ([2, -3, 1, 0, 0], -10.0, 10.0, [1.0, 2.0]),  # leading zeros: degree 2
        (P.polyfromroots(np.arange(1.0, 9.0)), 0.0, np.inf, np.arange(1.0, 9.0)),  # Wilkinson-like
    ],
)
def test_root_finder_special_cases(coeffs, lo, hi, want):
    found, _ = real_roots(coeffs, lo, hi)
    assert np.allclose(found, want, rtol=0, atol=1e-9)


def test_root_finder_double_roots():
    # a double root is one root (accurate to ~sqrt(eps)); a complex pair 1e-7 off the real axis
    # is one root or reported as a near-double root; 1e-2 off it is neither
    found, near = real_roots(P.polyfromroots([1, 1, 2, -3]), 0.0, np.inf)
    assert np.allclose(found, [1, 2], atol=1e-7) and np.isnan(near)
    for eps, expect in ((1e-7, True), (1e-2, False)):
        c = P.polymul([1 + eps**2, -2, 1], P.polyfromroots([2, -3, 4, -5, 6, 0.5]))
        found, near = real_roots(c, 0.0, np.inf)
        near_one = np.any(np.abs(found - 1) < 1e-6) or abs(near - 1) < 1e-6
        assert near_one == expect
        assert np.allclose(found[np.abs(found - 1) > 1e-6], [0.5, 2, 4, 6], atol=1e-9)


def double_root_triple(rng):
    """A triple whose true pose is a double root of the octic: the depth Jacobian of the three
    distance equations is singular at the true depths (l3 chosen so)."""
    from scipy.optimize import brentq

    def det_j(o, d, lam):
        P_ = o + lam[:, None] * d
        v12, v13, v23 = P_[0] - P_[1], P_[0] - P_[2], P_[1] - P_[2]
        a1, b1, a2 = d[0] @ v12, -d[1] @ v12, d[0] @ v13
        c2, b3, c3 = -d[2] @ v13, d[1] @ v23, -d[2] @ v23
        return -(a1 * c2 * b3 + b1 * a2 * c3)

    while True:
        o = rng.normal(size=(3, 3))
        d = rng.normal(size=(3, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        lam = rng.uniform(1, 4, 3)
        f = lambda l3: det_j(o, d, np.array([lam[0], lam[1], l3]))  # noqa: E731
        grid = np.linspace(0.05, 10, 200)
        vals = np.array([f(x) for x in grid])
        change = np.nonzero(vals[:-1] * vals[1:] < 0)[0]
        if len(change):
            lam[2] = brentq(f, grid[change[0]], grid[change[0] + 1], xtol=1e-15)
            gt = Pose.random(rng)
            X = gt.inverse().apply(o + lam[:, None] * d)
            return o, d, X, gt


def test_double_root_triple(rng):
    # The truth is a double root: found to ~sqrt(eps) (rounding may even turn it into a complex
    # pair next to the real axis); whatever is returned solves the equations.
    errs = []
    for _ in range(40):
        o, d, X, gt = double_root_triple(rng)
        R, t, count = gp3p_batch(o[None], d[None], X[None])
        errs.append(np.min(rot_err(R[0, : count[0]], gt.R), initial=np.inf))
        dist, depth = residuals(R, t, o[None], d[None], X[None])
        ok = np.arange(8) < count[0]
        assert np.all(dist[0, ok] < 1e-6) and np.all(depth[0, ok] > 0)
    errs = np.degrees(errs)
    assert np.median(errs) < 1e-5
    assert np.mean(errs < 1e-3) >= 0.9


@pytest.mark.parametrize("dir_scale", [1e-300, 1e-150, 1e200, 1e300])
def test_direction_length_does_not_matter(rng, dir_scale):
    o, d, X, gt = make_problems(rng, 20)
    R, t, count = gp3p_batch(o, d * dir_scale, X)
    er, et = best_errors(R, t, count, gt)
    assert np.all(count > 0) and np.all(er < 1e-8) and np.all(et < 1e-8)


@pytest.mark.parametrize("scene_scale", [1e-150, 1e-6, 1e6, 1e150])
def test_scene_unit_does_not_matter(rng, scene_scale):
    # scaling origins and points by s scales the translation by s and keeps the rotation
    o, d, X, gt = make_problems(rng, 20)
    R, t, count = gp3p_batch(o * scene_scale, d, X * scene_scale)
    er, et = best_errors(R, t / scene_scale, count, gt)
    assert np.all(count > 0) and np.all(er < 1e-8) and np.all(et < 1e-8)
    poses = gp3p(o[0] * scene_scale, d[0], X[0] * scene_scale)
    assert min(np.linalg.norm(p.t / scene_scale - gt.t[0]) for p in poses) < 1e-8


def test_far_translation_from_origin(rng):
    # a world frame 1e8 units away from the scene: centring keeps the solver conditioned
    o, d, X, gt = make_problems(rng, 20)
    shift = np.array([1e8, -2e8, 3e8])
    R, t, count = gp3p_batch(o, d, X + shift)
    t_gt = gt.t - np.einsum("nij,j->ni", gt.R, shift)
    er, _ = best_errors(R, t, count, Pose(gt.R, t_gt, check=False))
    assert np.all(er < 1e-6)


def test_fully_degenerate_triple_is_clean():
    # one point seen three times from one origin: no pose, no floating-point exception anywhere
    X = np.tile([1.0, 2.0, 3.0], (3, 1))
    o = np.tile([0.5, 0.0, 0.0], (3, 1))
    with np.errstate(all="raise"):
        assert gp3p(o, X - o + [0, 0, 1], X) == []
        R, t, count = gp3p_batch(o[None], (X - o + [0, 0, 1])[None], X[None])
    assert count[0] == 0 and np.isnan(R[0]).all()
