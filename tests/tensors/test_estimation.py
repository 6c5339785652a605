"""Linear estimation of matching tensors, pose read-off, residuals."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose
from raycam.tensors import generalized_essential_matrix, matching_tensor, matching_tensors, useful_row_selections
from raycam.tensors.estimation import (
    design_matrix,
    estimate_generalized_essential,
    estimate_tensor,
    matching_residual,
    relative_pose_from_generalized_essential,
    tensor_residual,
    tensor_subspace,
)
from raycam.tensors.synthetic import perturb_lines, random_views

FULL = (0, 1, 2, 3)
W = 3  # the homogeneous row


def _same_up_to_sign(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


def _cam2_from_cam1(poses, k=1):
    return poses[k] @ poses[0].inverse()


def test_two_view_subspace_is_E_and_R():
    """dim V = 18: E and R free in [[E, R], [R, 0]] (9 + 9), the 17-point count."""
    V = tensor_subspace((FULL, FULL))
    assert V.shape == (36, 18)
    np.testing.assert_allclose(V.T @ V, np.eye(18), atol=1e-12)
    # every [[E, R], [R, 0]]^T lies in V
    rng = np.random.default_rng(0)
    E, R = rng.normal(size=(2, 3, 3))
    X = np.block([[E, R], [R, np.zeros((3, 3))]]).T.ravel()
    np.testing.assert_allclose(V @ (V.T @ X), X, atol=1e-12)


def test_central_subspaces_give_classical_counts():
    assert tensor_subspace(((0, 1, 2), (0, 1, 2)), central=True).shape[1] == 9  # 8-point
    for sel in useful_row_selections(3, central=True)[::7] + useful_row_selections(4, central=True)[::20]:
        # 3-2-2: 3*2*2 = 12 entries, 2-2-2-2: 16, all independent
        assert tensor_subspace(sel, central=True).shape[1] == np.prod([len(v) for v in sel])


@pytest.mark.parametrize("n", [3, 4])
def test_multiview_subspace_is_the_support(rng, n):
    """For 3 and 4 views, dim V is the number of generically non-zero entries: a view with all 4
    rows has 6 coordinates, a 3-row view only the 3 pairs of its rows; no further linear
    relation. Dropping W leaves 3 coordinates that all couple; dropping X, Y or Z loses more."""
    sels = useful_row_selections(n)
    for sel in sels[:: len(sels) // 10]:
        T = matching_tensor(Pose.random(rng, n), sel)
        support = np.count_nonzero(np.abs(T) > 1e-12)
        assert tensor_subspace(sel).shape[1] == support
        assert support <= np.prod([6 if len(v) == 4 else 3 for v in sel])
    assert tensor_subspace(((0, 1, 2),) * 4).shape[1] == 81 if n == 4 else tensor_subspace((FULL, (0, 1, 2), (0, 1, 2))).shape[1] == 54


@pytest.mark.parametrize("sel", [(FULL, (0, 1, 2), (0, 1, 2)), (FULL, (1, 2, 3), (0, 2, 3)), ((0, 1, 2),) * 4, ((1, 2, 3), (0, 1, 2), (0, 1, 3), (0, 2, 3))])
def test_design_rank_vs_number_of_correspondences(rng, sel):
    """Matching generic non-central tuples: null space max(1, dim V - N); random: 0 for N >= dim V."""
    n = len(sel)
    r = tensor_subspace(sel).shape[1]
    for N in (r - 3, r - 1, r, r + 4):
        poses, L, _ = random_views(rng, n, N)
        est = estimate_tensor(L, sel)
        assert est.null_dim == max(1, r - N)
        assert est.valid == (N >= r - 1)
        if est.valid:
            assert _same_up_to_sign(est.tensor, matching_tensor(poses, sel)) < 1e-9
        else:
            assert np.isnan(est.tensor).all()
        assert estimate_tensor(rng.normal(size=L.shape), sel).null_dim == max(0, r - N)


def test_unstructured_estimate_needs_more(rng):
    poses, L, _ = random_views(rng, 2, 40)
    est = estimate_tensor(L, (FULL, FULL), structured=False)
    assert est.n_unknowns == 36 and est.valid
    assert _same_up_to_sign(est.tensor.T, generalized_essential_matrix(_cam2_from_cam1(poses))) < 1e-9
    assert estimate_tensor(L[:, :34], (FULL, FULL), structured=False).null_dim == 2


def test_design_matrix_rows_are_kronecker_products(rng):
    L = rng.normal(size=(3, 4, 6))
    D = design_matrix(L)
    T = rng.normal(size=(6, 6, 6))
    np.testing.assert_allclose(D @ T.ravel(), np.einsum("abc,na,nb,nc->n", T, L[0], L[1], L[2]))


def test_17_point_exact(rng):
    poses, L, _ = random_views(rng, 2, 17)
    est = estimate_generalized_essential(L[0], L[1])
    gt = _cam2_from_cam1(poses)
    assert est.valid and est.null_dim == 1
    ang, dt = gt.distance_to(est.cam2_from_cam1)
    assert ang < 1e-9 and dt < 1e-9
    np.testing.assert_allclose(est.E, generalized_essential_matrix(gt), atol=1e-9)
    assert _same_up_to_sign(est.E_linear, est.E) < 1e-9
    short = estimate_generalized_essential(L[0, :16], L[1, :16])
    assert not short.valid and short.null_dim == 2 and short.cam2_from_cam1 is None and np.isnan(short.E).all()


def test_17_point_noisy_statistics(rng):
    errs = []
    for _ in range(20):
        poses, L, _ = random_views(rng, 2, 100)
        Ln = perturb_lines(L, rng, angle_sigma_rad=1e-4, offset_sigma=1e-4)
        est = estimate_generalized_essential(Ln[0], Ln[1], relative_tol=1e-12)
        assert est.valid
        errs.append(_cam2_from_cam1(poses).distance_to(est.cam2_from_cam1))
    errs = np.array(errs)
    assert np.median(errs[:, 0]) < 5e-3 and np.median(errs[:, 1]) < 5e-2
    assert np.median(errs[:, 0]) > 1e-7  # the noise is really there


def test_pose_read_off_is_scale_and_sign_free(rng):
    gt = Pose.random(rng)
    E = generalized_essential_matrix(gt)
    for s in (3.0, -0.2):
        p = relative_pose_from_generalized_essential(s * E)
        ang, dt = gt.distance_to(p)
        assert ang < 1e-12 and dt < 1e-12
    with pytest.raises(ValueError, match="relative_pose_from_generalized_essential: the R blocks of E are singular"):
        relative_pose_from_generalized_essential(np.zeros((6, 6)))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_residual_separates_true_from_false_matches(rng, n):
    """At 1e-3 rad / 1e-3 unit ray noise, all true tuples lie below a threshold that rejects
    > 95% of tuples with one wrong ray (max over all useful tensors of the n views)."""
    sigma = 1e-3
    poses, L, _ = random_views(rng, n, 200)
    Ln = perturb_lines(L, rng, angle_sigma_rad=sigma, offset_sigma=sigma)
    Lf = Ln.copy()
    Lf[n - 1] = Ln[n - 1][rng.permutation(Ln.shape[1])]
    Ts = matching_tensors(poses).tensors
    r_true = matching_residual(Ts, Ln)
    r_false = matching_residual(Ts, Lf)
    assert 0.2 * sigma < np.median(r_true) < 5 * sigma  # a distance in the units of the noise
    assert np.mean(r_false > r_true.max()) > 0.95
    np.testing.assert_allclose(matching_residual(Ts, L), 0, atol=1e-12)


def test_residual_is_first_order_distance(rng):
    """Scale-free in T and the lines; the step of length r along the projected gradient
    (tangent to unit-direction lines on the Klein quadric) cancels the form to first order."""
    poses, L, _ = random_views(rng, 2, 50)
    T = matching_tensor(poses, (FULL, FULL))
    L = perturb_lines(L, rng, angle_sigma_rad=1e-4, offset_sigma=1e-4)
    r = tensor_residual(T, L)
    np.testing.assert_allclose(tensor_residual(-7 * T, L * np.array([2.0, -3.0])[:, None, None]), r, rtol=1e-9)
    assert r.shape == (50,) and np.all(r > 0)
    f = np.einsum("ab,na,nb->n", T, L[0], L[1])
    grads = [L[1] @ T.T, L[0] @ T]  # d f / d L1, d f / d L2
    steps = []
    for Li, g in zip(L, grads):
        d, m = Li[:, :3], Li[:, 3:]
        n1 = np.hstack([d, 0 * d])
        n2 = np.hstack([m, d]) / np.linalg.norm(np.hstack([m, d]), axis=1, keepdims=True)
        steps.append(g - np.sum(g * n1, 1)[:, None] * n1 - np.sum(g * n2, 1)[:, None] * n2)
    g2 = sum(np.sum(g * g, 1) for g in steps)
    np.testing.assert_allclose(np.abs(f) / np.sqrt(g2), r, rtol=1e-9)
    moved = [Li - (f / g2)[:, None] * g for Li, g in zip(L, steps)]
    np.testing.assert_allclose(np.sqrt(sum(np.sum((a - b) ** 2, 1) for a, b in zip(moved, L))), r, rtol=1e-9)
    f_moved = np.einsum("ab,na,nb->n", T, moved[0], moved[1])
    assert np.all(np.abs(f_moved) < 1e-3 * np.abs(f))
    assert np.isnan(tensor_residual(np.zeros((6, 6)), L[:, :1])).all()
    assert tensor_residual(T, np.stack([L[0, 0], L[1, 0]])).shape == (1,)


def test_estimation_errors(rng):
    with pytest.raises(ValueError, match=r"estimate_tensor: lines must have shape \(n,N,6\)"):
        estimate_tensor(np.zeros((2, 5, 5)), (FULL, FULL))
    with pytest.raises(ValueError, match="estimate_generalized_essential: L1 and L2 must have the same length"):
        estimate_generalized_essential(np.zeros((17, 6)), np.zeros((18, 6)))
    with pytest.raises(ValueError, match="estimate_tensor: relative_tol must be finite and positive"):
        estimate_tensor(np.zeros((2, 20, 6)), (FULL, FULL), relative_tol=0)
    with pytest.raises(ValueError, match="tensor_subspace: convention must be one of 'dm', 'seed'"):
        tensor_subspace((FULL, FULL), convention="DM")
    with pytest.raises(ValueError, match="matching_residual: tensors must have shape"):
        matching_residual(np.zeros((6, 6)), np.zeros((2, 3, 6)))


def test_central_estimation_and_residual(rng):
    """Central tensors: the 8-point count for 3-3, 11 triplets for one 3-2-2 tensor; the angular
    Sampson residual is in radians."""
    poses = Pose.random(rng, 3, max_angle=0.5)
    Q = rng.uniform(-1, 1, size=(200, 3)) + np.array([0.0, 0.0, 5.0])
    poses = Pose(poses.R, poses.t * 0.5, check=False)
    q = np.stack([poses[i].apply(Q) for i in range(3)])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    sel2 = ((0, 1, 2), (0, 1, 2))
    est = estimate_tensor(q[:2, :8], sel2, central=True)
    assert est.valid and _same_up_to_sign(est.tensor, matching_tensor(poses[[0, 1]], sel2, central=True)) < 1e-9
    sel3 = useful_row_selections(3, central=True)[4]
    assert not estimate_tensor(q[:, :10], sel3, central=True).valid
    est3 = estimate_tensor(q[:, :11], sel3, central=True)
    assert est3.valid and _same_up_to_sign(est3.tensor, matching_tensor(poses, sel3, central=True)) < 1e-9
    sigma = 1e-3
    qn = q + rng.normal(scale=sigma, size=q.shape)
    r = tensor_residual(matching_tensor(poses[[0, 1]], sel2, central=True), qn[:2])
    assert 0.2 * sigma < np.median(r) < 5 * sigma


@pytest.mark.parametrize("which, dim, eqs", [("view1", 72, 4), ("all", 135, 12)])
def test_joint_family_estimation_needs_fewer_tuples(rng, which, dim, eqs):
    """The 16 tensors with view 1 as the 4-row view (or all 48) of 3 views, jointly: family
    dimension 72 (135) and 4 (12) independent equations per triplet, so ceil((dim-1)/eqs)
    triplets: 18 (12) instead of 53."""
    from raycam.tensors.estimation import estimate_tensor_family

    sels = useful_row_selections(3)
    if which == "view1":
        sels = [s for s in sels if len(s[0]) == 4]
    n_min = -(-(dim - 1) // eqs)
    poses, L, _ = random_views(rng, 3, n_min)
    est = estimate_tensor_family(L, sels)
    assert est.n_unknowns == dim and est.valid and est.null_dim == 1
    truth = np.stack([matching_tensor(poses, s) for s in sels])
    c = (truth.ravel() @ est.tensors.ravel()) / (truth.ravel() @ truth.ravel())
    assert np.abs(est.tensors - c * truth).max() < 1e-9 * np.abs(est.tensors).max()
    short = estimate_tensor_family(L[:, : n_min - 1], sels)
    assert not short.valid and short.null_dim == dim - eqs * (n_min - 1) and np.isnan(short.tensors).all()
    with pytest.raises(ValueError, match="estimate_tensor_family: rows must hold at least one row selection"):
        estimate_tensor_family(L, [])


def test_generalized_essential_rejects_six_vectors_that_are_not_lines():
    from raycam.tensors import estimate_generalized_essential

    rng = np.random.default_rng(12)
    L = rng.normal(size=(40, 6))  # random 6-vectors: d . m != 0
    o = rng.normal(size=(40, 3))
    d = rng.normal(size=(40, 3))
    good = np.c_[d, np.cross(o, d)]
    with pytest.raises(ValueError, match=r"estimate_generalized_essential: L1 must be Plücker lines .* at row 0"):
        estimate_generalized_essential(L, good)
    bad = good.copy()
    bad[7, 3:] += 1e-3 * np.linalg.norm(bad[7, :3]) * bad[7, :3] / np.linalg.norm(bad[7, :3])
    with pytest.raises(ValueError, match=r"L2 must be Plücker lines .* at row 7"):
        estimate_generalized_essential(good, bad)
    zero = good.copy()
    zero[3, :3] = 0
    with pytest.raises(ValueError, match=r"L1 must be rays with a non-zero direction d, got d = 0 at row 3"):
        estimate_generalized_essential(zero, good)



def test_generalized_essential_line_scale_does_not_matter(rng):
    poses, L, _ = random_views(rng, 2, 30)
    scale = 10.0 ** rng.uniform(-200, 200, size=(2, 30, 1))
    est = estimate_generalized_essential(L[0] * scale[0], L[1] * scale[1])
    ang, dt = _cam2_from_cam1(poses).distance_to(est.cam2_from_cam1)
    assert est.valid and ang < 1e-9 and dt < 1e-9


def test_invalid_results_keep_their_shapes(rng):
    poses, L, _ = random_views(rng, 2, 16)
    short = estimate_generalized_essential(L[0], L[1])
    assert not short.valid and short.E.shape == (6, 6) and short.E_linear.shape == (6, 6)
    r = tensor_residual(np.zeros((6, 6)), L[:, :5])
    assert r.shape == (5,) and np.isnan(r).all()


def test_estimate_tensor_rows_out_of_range(rng):
    poses, L, _ = random_views(rng, 2, 20)
    with pytest.raises(ValueError, match=r"estimate_tensor: rows of a view must be distinct integers in 0..3, got \(0, 1, 4\)"):
        estimate_tensor(L, ((0, 1, 2, 3), (0, 1, 4)))
