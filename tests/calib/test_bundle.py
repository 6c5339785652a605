"""Ray-point bundle adjustment: exactness, NumPy reference of the Jacobians and of one Schur
step, gauge, robust loss, sparse-ray re-fit, statistics and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from raycam import _core
from raycam.calib.bundle import RayPointOptions, ray_point_distances, pose_uncertainty, refine_ray_point
from raycam.sim.ray_point import planar_target_problem
from raycam.calib.report import bundle_statistics, format_table3, scene_size
from raycam.geometry import Pose, Rays, hat, so3_exp, so3_log

# ---------------------------------------------------------------------------------------------
# NumPy reference of the cost, the local parametrisation and the Jacobians (math note 6.2-6.3)


def tangent_basis(D):
    """The same basis of D^perp as the C++ kernel (Duff et al. 2017), (K,3) -> (K,3,2)."""
    x, y, z = D[:, 0], D[:, 1], D[:, 2]
    sign = np.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    b1 = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], 1)
    b2 = np.stack([b, sign + y * y * a, -y], 1)
    return np.stack([b1, b2], 2)


class Ref:
    """Parameters (D, C, O, R, t) and observations sorted by ray, as the core sees them."""

    def __init__(self, central, D, C, O, R, t, ri, pj, P):
        self.central, self.D, self.C, self.O, self.R, self.t = central, D, C, O, R, t
        self.ri, self.pj, self.P = ri, pj, P
        self.dof = 2 if central else 4
        self.nr, self.n = D.shape[0], R.shape[0]
        self.G = 6 * (self.n - 1) + (3 if central else 0)

    def retract(self, delta):
        """Parameters after a local update delta = [rays (nr*dof) | poses 6(n-1) | O]."""
        dr = delta[: self.nr * self.dof].reshape(self.nr, self.dof)
        dg = delta[self.nr * self.dof:]
        B = tangent_basis(self.D)
        D = self.D + np.einsum("kij,kj->ki", B, dr[:, :2])
        D /= np.linalg.norm(D, axis=1, keepdims=True)
        C = self.C
        if not self.central:
            C = self.C + np.einsum("kij,kj->ki", B, dr[:, 2:])
            C = C - np.einsum("ij,ij->i", C, D)[:, None] * D
        R, t = self.R.copy(), self.t.copy()
        for j in range(1, self.n):
            w = dg[6 * (j - 1): 6 * (j - 1) + 3]
            R[j] = so3_exp(w) @ self.R[j]
            t[j] = self.t[j] + dg[6 * (j - 1) + 3: 6 * j]
        O = self.O + dg[6 * (self.n - 1):] if self.central else self.O
        return D, C, O, R, t

    def e(self, D, C, O, R, t):
        """(M,3) projected residuals (I - D D^T) v."""
        c = np.broadcast_to(O, (self.ri.size, 3)) if self.central else C[self.ri]
        v = np.einsum("mij,mj->mi", R[self.pj], self.P) + t[self.pj] - c
        d = D[self.ri]
        return v - np.einsum("mi,mi->m", d, v)[:, None] * d

    def jacobian(self):
        """The kernel's 2-vector residual r = B^T v and its Jacobian (2M, nr*dof + G)."""
        m = self.ri.size
        B = tangent_basis(self.D)[self.ri]
        Bt = np.swapaxes(B, 1, 2)
        c = np.broadcast_to(self.O, (m, 3)) if self.central else self.C[self.ri]
        RP = np.einsum("mij,mj->mi", self.R[self.pj], self.P)
        v = RP + self.t[self.pj] - c
        s = np.einsum("mi,mi->m", self.D[self.ri], v)
        r = np.einsum("mji,mj->mi", B, v)
        J = np.zeros((2 * m, self.nr * self.dof + self.G))
        for a in range(m):
            rows = slice(2 * a, 2 * a + 2)
            i, j = self.ri[a], self.pj[a]
            c0 = self.dof * i
            J[rows, c0:c0 + 2] = -s[a] * np.eye(2)
            if not self.central:
                J[rows, c0 + 2:c0 + 4] = -np.eye(2)
            g0 = self.nr * self.dof
            if j > 0:
                p = g0 + 6 * (j - 1)
                J[rows, p:p + 3] = -Bt[a] @ hat(RP[a])
                J[rows, p + 3:p + 6] = Bt[a]
            if self.central:
                J[rows, g0 + 6 * (self.n - 1):] = -Bt[a]
        return r.ravel(), J

    def core_step(self, mu, loss=0, scale=1.0):
        ray_start = np.concatenate([[0], np.cumsum(np.bincount(self.ri, minlength=self.nr))]).astype(np.int64)
        d_rays = np.zeros((self.nr, self.dof))
        d_glob = np.zeros(self.G)
        C = self.C if not self.central else np.zeros((0, 3))
        F, ok = _core.ray_point_ba_step(self.central, ray_start, self.pj, self.P, self.D.copy(), C.copy(),
                                        self.R.copy(), self.t.copy(), self.O.copy(), loss, scale, mu, d_rays, d_glob)
        assert ok
        return F, np.concatenate([d_rays.ravel(), d_glob])


def small_ref(rng, central, *, n_rays=12, n_poses=4, perturb=True):
    pb = planar_target_problem(rng, n_rays, n_poses=n_poses, central=central, noise=1e-3 if perturb else 0.0,
                               ray_start=(0.01, 0.01) if perturb else (0.0, 0.0),
                               pose_start=(0.02, 0.02) if perturb else (0.0, 0.0))
    order = np.argsort(pb.ray_index, kind="stable")
    ri, pj, P = pb.ray_index[order], pb.pose_index[order], pb.object_points[order]
    D = pb.rays_start.directions.copy()
    C = pb.rays_start.origins - np.einsum("ij,ij->i", pb.rays_start.origins, D)[:, None] * D
    O = pb.rays_start.origins[0].copy() if central else np.zeros(3)
    return Ref(central, D, C, O, pb.poses_start.R.copy(), pb.poses_start.t.copy(), ri, pj, P)


@pytest.mark.parametrize("central", [False, True])
def test_jacobian_matches_finite_differences(rng, central):
    ref = small_ref(rng, central)
    r, J = ref.jacobian()
    B0 = tangent_basis(ref.D)[ref.ri]
    # the kernel's residual is r = B0^T e with the basis frozen at the linearisation point
    def r_of(delta):
        return np.einsum("mji,mj->mi", B0, ref.e(*ref.retract(delta))).ravel()
    np.testing.assert_allclose(r_of(np.zeros(J.shape[1])), r, atol=1e-15)
    h = 1e-7
    J_fd = np.stack([(r_of(h * u) - r_of(-h * u)) / (2 * h) for u in np.eye(J.shape[1])], 1)
    np.testing.assert_allclose(J, J_fd, atol=1e-7 * np.abs(J).max())


@pytest.mark.parametrize("central", [False, True])
def test_gradient_is_exact(rng, central):
    """J^T r is the exact gradient of 1/2 sum |e|^2 (variable projection, dropped term ~ residual)."""
    ref = small_ref(rng, central)
    r, J = ref.jacobian()
    def cost(delta):
        return 0.5 * np.sum(ref.e(*ref.retract(delta)) ** 2)
    h = 1e-6
    g_fd = np.array([(cost(h * u) - cost(-h * u)) / (2 * h) for u in np.eye(J.shape[1])])
    np.testing.assert_allclose(J.T @ r, g_fd, atol=1e-7 * np.abs(g_fd).max())


@pytest.mark.parametrize("central,loss", [(False, 0), (True, 0), (False, 1), (True, 2)])
def test_schur_step_equals_dense_solve(rng, central, loss):
    ref = small_ref(rng, central)
    r, J = ref.jacobian()
    scale = 2e-3
    s = np.sum(r.reshape(-1, 2) ** 2, axis=1)
    if loss == 1:
        w = np.where(s <= scale**2, 1.0, scale / np.sqrt(s))
    elif loss == 2:
        w = 1.0 / (1.0 + s / scale**2)
    else:
        w = np.ones_like(s)
    W = np.repeat(w, 2)
    H = J.T @ (W[:, None] * J)
    g = J.T @ (W * r)
    mu = 1e-3
    Hd = H + mu * np.diag(np.clip(np.diag(H), 1e-6, 1e32))
    delta_dense = np.linalg.solve(Hd, -g)
    F, delta = ref.core_step(mu, loss, scale)
    np.testing.assert_allclose(delta, delta_dense, rtol=1e-9, atol=1e-12 * np.abs(delta_dense).max())
    rho = s if loss == 0 else (np.where(s <= scale**2, s, 2 * scale * np.sqrt(s) - scale**2) if loss == 1
                               else scale**2 * np.log1p(s / scale**2))
    assert F == pytest.approx(0.5 * rho.sum(), rel=1e-12)


@pytest.mark.parametrize("central", [False, True])
def test_gauge_six_dimensional_when_pose0_free(rng, central):
    """At the (zero-residual) truth; elsewhere the frozen-basis residual keeps only the three
    translations exactly in its null space (the cost itself stays SE(3)-invariant)."""
    ref = small_ref(rng, central, n_rays=15, perturb=False)
    _, J = ref.jacobian()
    # add pose 0's columns (as for the other poses) to expose the SE(3) gauge
    m = ref.ri.size
    B = tangent_basis(ref.D)[ref.ri]
    RP = np.einsum("mij,mj->mi", ref.R[ref.pj], ref.P)
    J0 = np.zeros((2 * m, 6))
    for a in np.flatnonzero(ref.pj == 0):
        J0[2 * a:2 * a + 2, :3] = -B[a].T @ hat(RP[a])
        J0[2 * a:2 * a + 2, 3:] = B[a].T
    sv_fixed = np.linalg.svd(J, compute_uv=False)
    sv_free = np.linalg.svd(np.hstack([J, J0]), compute_uv=False)
    assert sv_fixed[-1] > 1e-8 * sv_fixed[0]  # full column rank with pose 0 fixed
    assert np.all(sv_free[-6:] < 1e-10 * sv_free[0]) and sv_free[-7] > 1e-8 * sv_free[0]


def solve(pb, central, **opts):
    return refine_ray_point(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                            centre=pb.rays_start.origins[0] if central else None,
                            options=RayPointOptions(model="central" if central else "noncentral", **opts))


def ray_errors(rays, truth):
    ang = np.arctan2(np.linalg.norm(np.cross(rays.directions, truth.directions), axis=1),
                     np.einsum("ij,ij->i", rays.directions, truth.directions))
    pos = np.linalg.norm(np.cross(rays.origins - truth.origins, truth.directions), axis=1)
    return ang, pos


@pytest.mark.parametrize("central", [False, True])
def test_noise_free_truth_stays_put(rng, central):
    pb = planar_target_problem(rng, 200, n_poses=6, central=central, noise=0.0,
                               pose_start=(0.0, 0.0), ray_start=(0.0, 0.0))
    res = solve(pb, central)
    assert res.success and res.initial_cost < 1e-26 and res.final_cost <= res.initial_cost
    ang, dt = pb.poses_true.distance_to(res.poses)
    assert np.max(ang) < 1e-12 and np.max(dt) < 1e-12
    a, p = ray_errors(res.rays, pb.rays_true)
    assert np.max(a) < 1e-11 and np.max(p) < 1e-12


@pytest.mark.parametrize("central", [False, True])
def test_noise_free_perturbed_start_converges_to_truth(rng, central):
    pb = planar_target_problem(rng, 300, n_poses=6, central=central, noise=0.0)
    res = solve(pb, central)
    assert res.success, res.status
    assert res.final_cost < 1e-22 < res.initial_cost
    ang, dt = pb.poses_true.distance_to(res.poses)
    assert np.max(ang) < 1e-9 and np.max(dt) < 1e-9
    a, p = ray_errors(res.rays, pb.rays_true)
    assert np.max(a) < 1e-9 and np.max(p) < 1e-9
    if central:
        assert np.linalg.norm(res.centre - pb.centre_true) < 1e-9
    # pose 0 is the gauge: returned unchanged
    np.testing.assert_array_equal(res.poses.R[0], pb.poses_start.R[0])
    np.testing.assert_array_equal(res.poses.t[0], pb.poses_start.t[0])


def test_noisy_rms_matches_noise_level(rng):
    sigma = 1e-4
    pb = planar_target_problem(rng, 2000, n_poses=8, noise=sigma)
    res = solve(pb, False)
    assert res.success
    # 2-D in-plane noise projected across the ray, minus the fitted degrees of freedom
    assert 0.6 * sigma < res.rms < 1.4 * sigma
    ang, dt = pb.poses_true.distance_to(res.poses)
    assert np.max(np.rad2deg(ang)) < 0.1 and np.max(dt) < 1e-3
    np.testing.assert_allclose(res.final_cost, 0.5 * np.sum(res.distances[res.in_bundle_observation] ** 2), rtol=1e-9)


def test_robust_loss_downweights_outliers(rng):
    sigma = 1e-4
    pb = planar_target_problem(rng, 1500, n_poses=8, noise=sigma)
    clean = solve(pb, False)
    ang, dt = pb.poses_true.distance_to(clean.poses)
    err_clean = max(np.max(dt), np.max(ang))
    P = pb.object_points.copy()
    bad = rng.choice(P.shape[0], size=P.shape[0] // 20, replace=False)  # 5 % gross outliers
    P[bad, :2] += rng.normal(size=(bad.size, 2)) * 0.02
    from dataclasses import replace
    pb = replace(pb, object_points=P)
    errs = {}
    for loss in ("squared", "huber", "cauchy"):
        # IRLS converges linearly, and rays whose 3 observations lie at similar depths crawl
        # under Huber's constant pull of an outlier: Huber gets a budget, not a convergence test
        res = solve(pb, False, loss=loss, loss_scale=3 * sigma, function_tolerance=1e-9, max_iterations=100)
        assert res.final_cost < res.initial_cost
        assert res.success or loss == "huber", (loss, res.status)
        ang, dt = pb.poses_true.distance_to(res.poses)
        errs[loss] = max(np.max(dt), np.max(ang))
        if loss != "squared":  # the outliers stand out in the residuals
            good = np.setdiff1d(np.arange(P.shape[0]), bad)
            assert np.median(res.distances[bad]) > 20 * np.median(res.distances[good])
    assert errs["huber"] < errs["squared"] / 3 and errs["cauchy"] < errs["squared"] / 3
    assert errs["cauchy"] < 3 * err_clean


def test_sparse_rays_are_refitted(rng):
    pb = planar_target_problem(rng, 200, n_poses=5, noise=0.0)
    ri, pj, P = pb.ray_index, pb.pose_index, pb.object_points
    # ray 0 keeps 2 observations, ray 1 keeps 1: drop the others
    keep = np.ones(ri.size, bool)
    keep[np.flatnonzero(ri == 0)[2:]] = False
    keep[np.flatnonzero(ri == 1)[1:]] = False
    res = refine_ray_point(pb.rays_start, pb.poses_start, ri[keep], pj[keep], P[keep])
    assert res.success
    assert not res.in_bundle[0] and res.valid[0] and not res.valid[1] and res.valid[2:].all()
    assert np.isnan(res.rays.directions[1]).all() and np.isnan(res.rms_per_ray[1])
    a, p = ray_errors(res.rays[[0]], pb.rays_true[[0]])
    assert a[0] < 1e-9 and p[0] < 1e-9
    # central: one observation is enough for a ray through the centre
    pbc = planar_target_problem(rng, 200, n_poses=5, central=True, noise=0.0)
    keep = np.ones(pbc.ray_index.size, bool)
    keep[np.flatnonzero(pbc.ray_index == 0)[1:]] = False
    res = solve(type(pbc)(**{**pbc.__dict__, "ray_index": pbc.ray_index[keep], "pose_index": pbc.pose_index[keep],
                             "object_points": pbc.object_points[keep]}), True)
    assert res.valid.all() and not res.in_bundle[0]
    a, _ = ray_errors(res.rays[[0]], pbc.rays_true[[0]])
    assert a[0] < 1e-9


def test_status_and_no_rays(rng):
    pb = planar_target_problem(rng, 100, n_poses=4, noise=1e-4)
    res = solve(pb, False, max_iterations=1)
    assert res.status == "max_iterations" and not res.success and res.iterations == 1
    # a ray seen twice: nothing for the non-central adjustment, a result not an error
    P = np.array([[0.0, 0, 0], [0.0, 0, 1.0]])
    res = refine_ray_point(Rays([0, 0, 0], [0, 0, 1]), Pose.identity(2), [0, 0], [0, 1], P)
    assert res.status == "no_rays" and not res.success and res.valid[0]


def test_scene_size_and_table3(rng):
    pb = planar_target_problem(rng, 300, n_poses=5, noise=0.0)
    Xall = np.einsum("mij,mj->mi", pb.poses_true.R[pb.pose_index], pb.object_points) + pb.poses_true.t[pb.pose_index]
    d = np.sqrt(np.max(np.sum((Xall[:, None] - Xall[None]) ** 2, -1)))
    assert scene_size(pb.object_points, pb.pose_index, pb.poses_true) == pytest.approx(d, rel=1e-12)
    res = solve(pb, False)
    st = bundle_statistics(res, pb.object_points, pb.pose_index)
    assert (st.images, st.rays, st.points) == (5, 300, pb.ray_index.size)
    assert st.rms_percent == pytest.approx(100 * res.rms / d)
    assert "(NC)" in format_table3({"sim": st})


def test_ray_point_distances_reference(rng):
    pb = planar_target_problem(rng, 50, n_poses=4, noise=0.0)
    d = ray_point_distances(pb.rays_true.origins, pb.rays_true.directions, pb.poses_true,
                            pb.ray_index, pb.pose_index, pb.object_points)
    assert np.max(d) < 1e-13
    d = ray_point_distances(pb.rays_true.origins + [0, 0, 0], pb.rays_true.directions * 3, pb.poses_start,
                            pb.ray_index, pb.pose_index, pb.object_points)
    assert np.max(d) > 1e-4


def test_bad_input(rng):
    pb = planar_target_problem(rng, 40, n_poses=4, noise=0.0)
    args = (pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points)
    with pytest.raises(TypeError, match="refine_ray_point: rays must be"):
        refine_ray_point(pb.rays_start.origins, *args[1:])
    with pytest.raises(TypeError, match="refine_ray_point: poses must be a batch"):
        refine_ray_point(args[0], pb.poses_start[0], *args[2:])
    with pytest.raises(ValueError, match="refine_ray_point: pose_index must be < 4"):
        refine_ray_point(*args[:3], pb.pose_index + 1, args[4])
    with pytest.raises(ValueError, match="refine_ray_point: ray_index must be non-negative"):
        refine_ray_point(*args[:2], pb.ray_index - 1, *args[3:])
    P = pb.object_points.copy()
    P[7, 1] = np.nan
    with pytest.raises(ValueError, match="refine_ray_point: object_points must be finite, got NaN or inf at row 7"):
        refine_ray_point(*args[:4], P)
    with pytest.raises(ValueError, match="object_points must have the same length"):
        refine_ray_point(*args[:4], pb.object_points[:-1])
    twice = np.r_[np.arange(P.shape[0]), 0]
    with pytest.raises(ValueError, match="duplicate observation of ray"):
        refine_ray_point(*args[:2], pb.ray_index[twice], pb.pose_index[twice], pb.object_points[twice])
    with pytest.raises(ValueError, match="the central model needs centre"):
        refine_ray_point(*args, options=RayPointOptions(model="central"))
    with pytest.raises(ValueError, match="centre is only used by the central model"):
        refine_ray_point(*args, centre=np.zeros(3))
    keep = pb.pose_index != 2
    with pytest.raises(ValueError, match="image 2 sees 0 points"):
        refine_ray_point(args[0], args[1], pb.ray_index[keep], pb.pose_index[keep], pb.object_points[keep])
    with pytest.raises(ValueError, match="RayPointOptions: model must be one of"):
        RayPointOptions(model="axial")
    with pytest.raises(ValueError, match="model must be one of"):
        RayPointOptions(model="non-central")
    with pytest.raises(ValueError, match="RayPointOptions: loss_scale must be finite and positive"):
        RayPointOptions(loss_scale=0.0)
    with pytest.raises(ValueError, match="RayPointOptions: max_iterations"):
        RayPointOptions(max_iterations=-1)
    with pytest.raises(TypeError, match="options must be a RayPointOptions"):
        refine_ray_point(*args, options={"model": "central"})


def test_depth_spread_flags_undetermined_rays(rng):
    pb = planar_target_problem(rng, 100, n_poses=4, noise=0.0)
    res = solve(pb, False)
    X = np.einsum("mij,mj->mi", pb.poses_true.R[pb.pose_index], pb.object_points) + pb.poses_true.t[pb.pose_index]
    lam = np.einsum("mi,mi->m", X - pb.rays_true.origins[pb.ray_index], pb.rays_true.directions[pb.ray_index])
    i = 7
    np.testing.assert_allclose(res.depth_spread[i], np.std(lam[pb.ray_index == i]), rtol=1e-9)
    assert np.all(res.depth_spread > 0.01)


def test_statistics_match_numpy_for_adjusted_and_refitted_rays(rng):
    """distances, depth spread and RMS per ray against NumPy from the returned rays and poses,
    for adjusted rays (the core's distances and lambdas) and re-fitted ones (posed in Python),
    in a shuffled observation order; and the stage profile's keys."""
    pb = planar_target_problem(rng, 150, n_poses=5, noise=1e-4)
    keep = np.ones(pb.ray_index.size, bool)
    keep[np.flatnonzero(pb.ray_index == 0)[2:]] = False  # re-fitted from 2 points
    keep[np.flatnonzero(pb.ray_index == 1)[1:]] = False  # one point: no ray
    order = rng.permutation(np.flatnonzero(keep))
    ri, pj, P = pb.ray_index[order], pb.pose_index[order], pb.object_points[order]
    res = refine_ray_point(pb.rays_start, pb.poses_start, ri, pj, P)
    assert res.success and not res.in_bundle[0] and res.valid[0] and not res.valid[1]
    X = np.einsum("mij,mj->mi", res.poses.R[pj], P) + res.poses.t[pj]
    o, d = res.rays.origins[ri], res.rays.directions[ri]
    ok = res.valid[ri]
    dist = np.linalg.norm(np.cross(X - o, d), axis=1)
    lam = np.einsum("mi,mi->m", X - o, d)
    np.testing.assert_allclose(res.distances[ok], dist[ok], rtol=1e-9, atol=1e-15)
    assert np.isnan(res.distances[~ok]).all()
    for i in (0, 2, 77, 149):
        sel = ri == i
        np.testing.assert_allclose(res.depth_spread[i], np.std(lam[sel]), rtol=1e-8)
        np.testing.assert_allclose(res.rms_per_ray[i], np.sqrt(np.mean(dist[sel] ** 2)), rtol=1e-9)
    assert np.isnan(res.depth_spread[1])
    assert list(res.stage_cpu_s) == ["prepare", "linearize", "schur", "solve", "back_substitute", "trial", "cost",
                                     "finish"]
    assert all(v >= 0.0 for v in res.stage_cpu_s.values())


def test_input_order_does_not_change_the_result(rng):
    """Every observation used, in a shuffled order whose last row is of the last ray (the
    core's by-ray order is then a permutation ending at the last row, not the identity): the
    same adjustment as sorted."""
    pb = planar_target_problem(rng, 120, n_poses=5, noise=1e-4)
    m = pb.ray_index.size
    perm = rng.permutation(m)
    last = int(np.flatnonzero(pb.ray_index[perm] == pb.ray_index.max())[-1])
    perm = np.concatenate([np.delete(perm, last), perm[[last]]])
    sorted_ = np.argsort(pb.ray_index, kind="stable")
    args = lambda o: (pb.rays_start, pb.poses_start, pb.ray_index[o], pb.pose_index[o], pb.object_points[o])  # noqa: E731
    a, b = refine_ray_point(*args(sorted_)), refine_ray_point(*args(perm))
    assert a.success and b.success and a.in_bundle_observation.all()
    np.testing.assert_allclose(b.poses.t, a.poses.t, atol=1e-12)
    np.testing.assert_allclose(b.rays.directions, a.rays.directions, atol=1e-12)
    inv = np.empty(m, int)
    inv[sorted_] = np.arange(m)
    np.testing.assert_allclose(b.distances, a.distances[inv[perm]], rtol=1e-9, atol=1e-15)


def test_scene_size_3d_object_and_degenerate(rng):
    P = rng.normal(size=(200, 3))
    j = rng.integers(0, 3, size=200)
    poses = Pose.random(rng, 3, translation_scale=2.0)
    X = np.einsum("mij,mj->mi", poses.R[j], P) + poses.t[j]
    d = np.sqrt(np.max(np.sum((X[:, None] - X[None]) ** 2, -1)))
    assert scene_size(P, j, poses) == pytest.approx(d, rel=1e-12)
    line = np.outer(np.linspace(0, 1, 20), [1.0, 2.0, 0.0])  # collinear points of one pose
    assert scene_size(line, np.zeros(20, int), Pose.identity(1)) == pytest.approx(np.sqrt(5.0))
    assert scene_size(np.zeros((0, 3)), np.zeros(0, int), Pose.identity(1)) == 0.0


def test_core_rejects_inconsistent_sizes(rng):
    ref = small_ref(rng, False)
    ray_start = np.concatenate([[0], np.cumsum(np.bincount(ref.ri, minlength=ref.nr))]).astype(np.int64)
    args = [ref.pj, ref.P, ref.D.copy(), ref.C.copy(), ref.R.copy(), ref.t.copy(), ref.O.copy(), np.zeros(ref.ri.size),
            np.zeros(ref.ri.size)]
    opts = (10, 0, 1.0, 1e-12, 1e-14, 1e-12, 1e-4)
    with pytest.raises(ValueError, match="ray_point_ba: ray_start must run from 0"):
        _core.ray_point_ba(False, ray_start + 1, *args, *opts)
    with pytest.raises(ValueError, match="ray_point_ba: inconsistent array sizes"):
        _core.ray_point_ba(False, ray_start[:-1], *args, *opts)
    bad_pose = ref.pj.copy()
    bad_pose[0] = ref.n
    with pytest.raises(ValueError, match="ray_point_ba: obs_pose out of range"):
        _core.ray_point_ba(False, ray_start, bad_pose, *args[1:], *opts)
    with pytest.raises(ValueError, match="ray_point_ba: dist and lam must have one entry per observation"):
        _core.ray_point_ba(False, ray_start, *args[:-1], np.zeros(ref.ri.size - 1), *opts)


def _full_jacobian_pose_covariance(res, pr, noise_sigma):
    """Pose covariance from the Gauss-Newton matrix of ALL parameters (poses, rays, centre),
    by forward differences of the 3-vector residuals (X - C) x D: the reference for
    pose_uncertainty's Schur-complement route."""
    use = res.in_bundle_observation
    ri, pi, P = pr.ray_index[use], pr.pose_index[use], pr.object_points[use]
    rays, rk = np.unique(ri, return_inverse=True)
    central = res.model == "central"
    D0 = res.rays.directions[rays]
    C0 = res.rays.origins[rays]
    R0, t0 = res.poses.R, res.poses.t
    N, K = len(R0), rays.size
    a = np.where(np.abs(D0[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    b1 = np.cross(D0, a)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    B = np.stack([b1, np.cross(D0, b1)], axis=2)
    kr = 2 if central else 4
    n_par = 6 * (N - 1) + kr * K + (3 if central else 0)

    def resid(x):
        w = np.vstack([np.zeros(3), x[: 6 * (N - 1)].reshape(-1, 6)[:, :3]])
        dt = np.vstack([np.zeros(3), x[: 6 * (N - 1)].reshape(-1, 6)[:, 3:]])
        R = so3_exp(w) @ R0
        p = x[6 * (N - 1): 6 * (N - 1) + kr * K].reshape(K, kr)
        d = D0 + np.einsum("kij,kj->ki", B, p[:, :2])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        c = np.broadcast_to(res.centre + x[-3:], d.shape) if central else C0 + np.einsum("kij,kj->ki", B, p[:, 2:])
        X = np.einsum("mij,mj->mi", R[pi], P) + (t0 + dt)[pi]
        return np.cross(X - c[rk], d[rk]).ravel()

    r0, h = resid(np.zeros(n_par)), 1e-7
    J = np.stack([(resid(h * e) - r0) / h for e in np.eye(n_par)], axis=1)
    cov = np.linalg.inv(J.T @ J)[: 6 * (N - 1), : 6 * (N - 1)] * noise_sigma**2
    return np.stack([np.zeros((6, 6))] + [cov[6 * j: 6 * j + 6, 6 * j: 6 * j + 6] for j in range(N - 1)])


@pytest.mark.parametrize("central", [False, True])
def test_pose_uncertainty_equals_the_full_gauss_newton_covariance(rng, central):
    pr = planar_target_problem(rng, 40, n_poses=5, noise=1e-4, central=central, max_views=5, mean_views=4)
    opt = RayPointOptions(model="central" if central else "noncentral", max_iterations=200)
    res = refine_ray_point(pr.rays_start, pr.poses_start, pr.ray_index, pr.pose_index, pr.object_points,
                           centre=pr.centre_true + 1e-3 if central else None, options=opt)
    assert res.success
    pu = pose_uncertainty(res, pr.ray_index, pr.pose_index, pr.object_points)
    ref = _full_jacobian_pose_covariance(res, pr, pu.noise_sigma)
    scale = np.abs(ref[1:]).max(axis=(1, 2))
    assert np.all(np.abs(pu.covariance[1:] - ref[1:]).max(axis=(1, 2)) < 2e-3 * scale)  # finite differences
    assert np.all(pu.covariance[0] == 0) and pu.rotation_sigma_rad[0] == 0
    ev = np.linalg.eigvalsh(pu.covariance[1:, :3, :3])[:, -1]
    assert np.allclose(pu.rotation_sigma_rad[1:], np.sqrt(ev))
    # the residual noise estimate recovers the simulated point noise (1e-4 per coordinate)
    assert 0.8e-4 < pu.noise_sigma < 1.2e-4


def test_pose_uncertainty_predicts_the_pose_scatter(rng):
    """Seeded Monte Carlo: the predicted rotation sigma matches the spread of the refined poses
    over noise draws (same geometry, 40 draws), within the sampling error."""
    base = planar_target_problem(np.random.default_rng(5), 300, n_poses=6, noise=0.0)
    pred, errs = [], []
    for _ in range(40):
        pts = base.object_points + rng.normal(0, 1e-4, base.object_points.shape) * [1, 1, 0]
        res = refine_ray_point(base.rays_true, base.poses_true, base.ray_index, base.pose_index, pts,
                               options=RayPointOptions(max_iterations=50))
        pu = pose_uncertainty(res, base.ray_index, base.pose_index, pts)
        pred.append(pu.covariance[1:, :3, :3])
        errs.append(np.array([so3_log(res.poses.R[j] @ base.poses_true.R[j].T) for j in range(1, 6)]))
    emp = np.einsum("kja,kjb->jab", np.array(errs), np.array(errs)) / len(errs)  # (5,3,3) about the truth
    pred = np.mean(pred, axis=0)
    ratio = np.trace(emp, axis1=1, axis2=2) / np.trace(pred, axis1=1, axis2=2)
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio  # chi-square(40 x 3) spread: about +-25 %


def test_pose_uncertainty_grows_for_a_weakly_seen_image(rng):
    pr = planar_target_problem(rng, 200, n_poses=5, noise=1e-4, max_views=5, mean_views=4.5)
    res = refine_ray_point(pr.rays_true, pr.poses_true, pr.ray_index, pr.pose_index, pr.object_points)
    pu = pose_uncertainty(res, pr.ray_index, pr.pose_index, pr.object_points)
    assert np.all(np.isfinite(pu.rotation_sigma_rad)) and np.degrees(pu.rotation_sigma_rad.max()) < 0.5
    # keep only 4 of image 4's observations: its pose rests on 4 rays, the others' do not change much
    own = np.flatnonzero(pr.pose_index == 4)
    keep = np.ones(pr.ray_index.size, bool)
    keep[own[4:]] = False
    ri, pi, P = pr.ray_index[keep], pr.pose_index[keep], pr.object_points[keep]
    res4 = refine_ray_point(pr.rays_true, pr.poses_true, ri, pi, P)
    pu4 = pose_uncertainty(res4, ri, pi, P)
    assert pu4.rotation_sigma_rad[4] > 3 * pu.rotation_sigma_rad[4]  # measured 4.6x
    assert np.all(pu4.rotation_sigma_rad[1:4] < 1.5 * pu.rotation_sigma_rad[1:4])
    with pytest.raises(TypeError, match="pose_uncertainty: result must be a RayPointResult"):
        pose_uncertainty(pr, pr.ray_index, pr.pose_index, pr.object_points)
    with pytest.raises(ValueError, match="pose_uncertainty: the observations must be those of the adjustment"):
        pose_uncertainty(res, pr.ray_index[:-1], pr.pose_index[:-1], pr.object_points[:-1])


def _numpy_pose_information(res, ray_index, pose_index, object_points):
    """The NumPy reference of the C++ information (_core.ray_point_information): the Gauss-Newton
    matrix over the free poses (and centre) with every ray eliminated by the pseudo-inverse of
    its block, S = sum_a G_a^T G_a - sum_i W_i^T (A_i^+ (x) I_2) W_i; and sum |r|^2."""
    central = res.model == "central"
    use = res.in_bundle_observation
    ri, pi, P = ray_index[use], pose_index[use], object_points[use]
    rays_used, ri = np.unique(ri, return_inverse=True)
    n_poses = len(res.poses)
    D = res.rays.directions[rays_used]
    C = np.broadcast_to(res.centre, D.shape) if central else res.rays.origins[rays_used]
    a = np.where(np.abs(D[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    b1 = np.cross(D, a)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    B = np.stack([b1, np.cross(D, b1)], axis=2)
    RP = np.einsum("mij,mj->mi", res.poses.R[pi], P)
    v = RP + res.poses.t[pi] - C[ri]
    s = np.einsum("mi,mi->m", v, D[ri])
    Bt = np.transpose(B[ri], (0, 2, 1))
    Jp = np.concatenate([-Bt @ hat(RP), Bt], axis=2)  # (m, 2, 6): d/dw, d/dt
    n_free = 6 * (n_poses - 1)
    n_glob = n_free + (3 if central else 0)
    u = s[:, None] if central else np.stack([s, np.ones_like(s)], axis=1)
    G = np.zeros((ri.size, 2, n_glob))
    for m in range(ri.size):
        if pi[m] > 0:
            G[m, :, 6 * (pi[m] - 1):6 * pi[m]] = Jp[m]
        if central:
            G[m, :, n_free:] = -Bt[m]
    S = np.einsum("mai,maj->ij", G, G)
    for i in range(rays_used.size):
        sel = ri == i
        W = np.einsum("mk,man->kan", u[sel], G[sel])  # (K, 2, n_glob)
        A = u[sel].T @ u[sel]
        lam, Q = np.linalg.eigh(A)
        keep = lam > 1e-12 * max(lam[-1], 1e-300)
        Ap = (Q[:, keep] / lam[keep]) @ Q[:, keep].T
        S -= np.einsum("kan,kl,lam->nm", W, Ap, W)
    return S, float(np.sum(np.einsum("mai,mi->ma", Bt, v) ** 2))


@pytest.mark.parametrize("central", [False, True])
def test_pose_information_matches_numpy_and_does_not_depend_on_threads(rng, central):
    pr = planar_target_problem(rng, 5000 if not central else 4500, n_poses=4, noise=1e-4, max_views=4,
                               mean_views=3.5, central=central)
    opt = RayPointOptions(model="central" if central else "noncentral")
    res = refine_ray_point(pr.rays_true, pr.poses_true, pr.ray_index, pr.pose_index, pr.object_points,
                           centre=pr.centre_true if central else None, options=opt)
    sub = np.isin(pr.ray_index, np.arange(60))  # the reference is slow: a subset of the rays
    res_sub = dataclasses.replace(res, in_bundle_observation=res.in_bundle_observation & sub)
    S_ref, sq_ref = _numpy_pose_information(res_sub, pr.ray_index, pr.pose_index, pr.object_points)
    pu = pose_uncertainty(res_sub, pr.ray_index, pr.pose_index, pr.object_points)
    ri = pr.ray_index[res_sub.in_bundle_observation]
    n_glob = S_ref.shape[0]
    dof = 2 * ri.size - (n_glob + (2 if central else 4) * np.unique(ri).size)
    assert pu.noise_sigma == pytest.approx(np.sqrt(sq_ref / dof), rel=1e-12)
    cov_ref = np.linalg.inv(S_ref)[:12, :12] * sq_ref / dof
    for j in (1, 2):
        blk = cov_ref[6 * (j - 1):6 * j, 6 * (j - 1):6 * j]
        np.testing.assert_allclose(pu.covariance[j], blk, rtol=1e-9, atol=1e-9 * np.abs(blk).max())
    # several ray blocks (>= 2048 rays each) on 1, 2 and 3 threads: the same bits
    whole = [pose_uncertainty(res, pr.ray_index, pr.pose_index, pr.object_points, threads=k) for k in (1, 2, 3)]
    for other in whole[1:]:
        assert np.array_equal(other.covariance, whole[0].covariance) and other.noise_sigma == whole[0].noise_sigma
    with pytest.raises(ValueError, match="pose_uncertainty: threads must be a positive integer"):
        pose_uncertainty(res, pr.ray_index, pr.pose_index, pr.object_points, threads=0)


def test_pose_uncertainty_singular_rays_and_no_redundancy(rng):
    pr = planar_target_problem(rng, 60, n_poses=4, noise=1e-4, max_views=4, mean_views=3.5)
    # a ray whose points all lie at one depth (an image repeated): singular A, no crash
    r0 = pr.ray_index[0]
    obs = np.flatnonzero(pr.ray_index == r0)
    P = pr.object_points.copy()
    X = np.einsum("mij,mj->mi", pr.poses_true.R[pr.pose_index[obs]], P[obs]) + pr.poses_true.t[pr.pose_index[obs]]
    d = pr.rays_true.directions[r0]
    X = X - np.outer((X - X[0]) @ d, d)  # same depth along the ray
    P[obs] = np.einsum("mji,mj->mi", pr.poses_true.R[pr.pose_index[obs]], X - pr.poses_true.t[pr.pose_index[obs]])
    res2 = refine_ray_point(pr.rays_true, pr.poses_true, pr.ray_index, pr.pose_index, P)
    pu = pose_uncertainty(res2, pr.ray_index, pr.pose_index, P)
    assert np.all(np.isfinite(pu.rotation_sigma_rad))
    # no redundancy (3 images, lines through 3 points each: 6 residuals for 4 + shared poses):
    # the noise cannot be estimated and the sigmas are NaN, not zero
    few = planar_target_problem(rng, 6, n_poses=3, noise=1e-4, max_views=4, mean_views=3.0)
    r3 = refine_ray_point(few.rays_true, few.poses_true, few.ray_index, few.pose_index, few.object_points)
    pu3 = pose_uncertainty(r3, few.ray_index, few.pose_index, few.object_points)
    assert np.isnan(pu3.noise_sigma) and np.all(np.isnan(pu3.rotation_sigma_rad[1:]))


def test_ray_point_distances_of_an_invalid_ray_are_nan(rng):
    """Rays follow the NaN + valid convention: a NaN ray gives NaN distances for its own
    observations only, not an error."""
    pb = planar_target_problem(rng, 50, n_poses=4, noise=0.0)
    o, d = pb.rays_true.origins.copy(), pb.rays_true.directions.copy()
    o[7], d[7] = np.nan, np.nan
    dist = ray_point_distances(o, d, pb.poses_true, pb.ray_index, pb.pose_index, pb.object_points)
    mine = pb.ray_index == 7
    assert mine.any() and np.isnan(dist[mine]).all()
    assert np.max(dist[~mine]) < 1e-13


def test_pose_uncertainty_of_an_undetermined_pose_is_infinite():
    """An image whose object points are collinear (all on the object's x axis) can turn about
    that line freely: its pose sigma is inf, the other images' stay finite."""
    rng = np.random.default_rng(3)
    pr = planar_target_problem(rng, 200, n_poses=5, noise=1e-4, max_views=5, mean_views=4.5)
    P = pr.object_points.copy()
    P[pr.pose_index == 4, 1] = 0.0
    res = refine_ray_point(pr.rays_true, pr.poses_true, pr.ray_index, pr.pose_index, P,
                           options=RayPointOptions(max_iterations=5))
    pu = pose_uncertainty(res, pr.ray_index, pr.pose_index, P)
    assert np.isinf(pu.rotation_sigma_rad[4]) and np.isinf(pu.translation_sigma[4])
    assert np.all(np.isfinite(pu.rotation_sigma_rad[:4])) and np.all(np.isfinite(pu.translation_sigma[:4]))


@pytest.mark.parametrize("n_rays", [50, 10**6])
def test_duplicate_observations_are_named_by_count_or_sort(n_rays):
    """The duplicate check counts (ray, image) pairs when they are few against the observations
    and sorts them otherwise; both name the first duplicate pair."""
    from raycam.calib.bundle import _check_observations

    ri = np.array([3, 9, 4, 9, 3])
    pi = np.array([1, 2, 0, 2, 0])
    P = np.zeros((5, 3))
    with pytest.raises(ValueError, match=r"^f: duplicate observation of ray 9 in image 2$"):
        _check_observations("f", n_rays, 3, ri, pi, P)
    obs = _check_observations("f", n_rays, 3, ri[:3], pi[:3], P[:3])
    assert np.array_equal(obs.ray_index, ri[:3])
