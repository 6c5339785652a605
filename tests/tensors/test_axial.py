"""Intermediate camera models (seed section 6.3): axial, x-slit and central rays."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose, closest_points, plucker_from_points, plucker_from_rays, transform_lines
from raycam.tensors import matching_tensor, useful_row_selections
from raycam.tensors.axial import (
    axial_line_subspace,
    central_line_subspace,
    restrict_tensor,
    restricted_dimension,
    xslit_line_subspace,
)
from raycam.tensors.estimation import estimate_generalized_essential, estimate_tensor
from raycam.tensors.synthetic import XSLIT_OFFSET, random_views

FULL = (0, 1, 2, 3)
Z_AXIS = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
SLIT2 = np.array([1.0, 0.0, 0.0, 0.0, 0.0, -XSLIT_OFFSET])  # y = b, z = 0, along x: m = p x d


def _bases(kind):
    return {"axial": axial_line_subspace(), "xslit": xslit_line_subspace(Z_AXIS, SLIT2),
            "central": central_line_subspace()}[kind]


def _in_span(L, B):
    L = L / np.linalg.norm(L, axis=-1, keepdims=True)
    return np.abs(L - (L @ B) @ B.T).max()


@pytest.mark.parametrize("kind, k", [("axial", 5), ("xslit", 4), ("central", 3)])
def test_rays_lie_in_the_line_subspace(rng, kind, k):
    _, L, _ = random_views(rng, 2, 40, kind)
    B = _bases(kind)
    assert B.shape == (6, k)
    np.testing.assert_allclose(B.T @ B, np.eye(k), atol=1e-12)
    assert _in_span(L, B) < 1e-12
    _, L_gen, _ = random_views(rng, 2, 40)
    assert _in_span(L_gen, B) > 1e-2
    if kind == "axial":
        np.testing.assert_allclose(L[..., 5], 0, atol=1e-12)  # m_z = 0


def test_subspaces_of_general_axes(rng):
    """Any axis / slits / centre: lines meeting them lie in the subspace."""
    a, b = rng.normal(size=(2, 3))
    axis = plucker_from_points(a, b)
    pts_on_axis = a + rng.uniform(-2, 2, size=(30, 1)) * (b - a)
    L = plucker_from_points(pts_on_axis, rng.normal(size=(30, 3)))
    assert _in_span(L, axial_line_subspace(axis)) < 1e-12
    c = rng.normal(size=3)
    assert _in_span(plucker_from_points(np.tile(c, (30, 1)), rng.normal(size=(30, 3))), central_line_subspace(c)) < 1e-12
    with pytest.raises(ValueError, match="xslit_line_subspace: slit1 and slit2 must be skew"):
        xslit_line_subspace(axis, plucker_from_points(a, rng.normal(size=3)))
    with pytest.raises(ValueError, match="axial_line_subspace: axis is not a line"):
        axial_line_subspace([1, 0, 0, 1, 0, 0])


@pytest.mark.parametrize("kind, rho, null", [("axial", 17, 2), ("xslit", 14, 5), ("central", 9, 10)])
def test_two_view_counts(rng, kind, rho, null):
    """17-point system with axial / x-slit / central rays (docs/tensors.md derives the numbers):
    axial loses R_33, x-slit also R_11, R_13, R_31 (folded into E), central all of R."""
    B = _bases(kind)
    assert restricted_dimension((FULL, FULL), [B, B]) == (18, rho)
    poses, L, _ = random_views(rng, 2, 60, kind)
    est = estimate_generalized_essential(L[0], L[1])
    assert est.null_dim == null == 18 - rho + 1 and not est.valid and est.cam2_from_cam1 is None
    # the restricted estimate needs rho - 1 correspondences and recovers the observable part
    truth = restrict_tensor(matching_tensor(poses, (FULL, FULL)), [B, B])
    for N, ok in ((rho - 2, False), (rho - 1, True)):
        r = estimate_tensor(L[:, :N], (FULL, FULL), line_bases=[B, B])
        assert r.valid == ok and r.n_unknowns == rho and r.tensor.shape == (B.shape[1],) * 2
    r = estimate_tensor(L, (FULL, FULL), line_bases=[B, B])
    t = truth / np.linalg.norm(truth)
    assert min(np.abs(r.tensor - t).max(), np.abs(r.tensor + t).max()) < 1e-9


def test_two_view_counts_do_not_depend_on_the_frame(rng):
    """V is invariant under line motions, so only the axis relative to the camera matters up to a
    rigid motion: an arbitrary axis gives the same counts as the z-axis."""
    axis = transform_lines(Pose.random(rng), Z_AXIS)
    slit2 = transform_lines(Pose.random(rng), SLIT2)
    assert restricted_dimension((FULL, FULL), [axial_line_subspace(axis)] * 2)[1] == 17
    assert restricted_dimension((FULL, FULL), [axial_line_subspace(), axial_line_subspace(axis)])[1] == 17
    assert restricted_dimension((FULL, FULL), [central_line_subspace(rng.normal(size=3))] * 2)[1] == 9
    # two generic lines are skew: any x-slit
    assert restricted_dimension((FULL, FULL), [xslit_line_subspace(axis, slit2)] * 2)[1] == 14


@pytest.mark.parametrize("n", [3, 4])
def test_axial_multiview_null_space_is_the_unobservable_part(rng, n):
    """Generic estimator on axial rays: null space = dim V - dim V|_W + 1; restricted estimate exact."""
    B = _bases("axial")
    sels = useful_row_selections(n)
    for sel in sels[:: len(sels) // 4]:
        r, rho = restricted_dimension(sel, [B] * n)
        assert 0 < rho < r
        poses, L, _ = random_views(rng, n, r + 10, "axial")
        assert estimate_tensor(L, sel).null_dim == r - rho + 1
        est = estimate_tensor(L, sel, line_bases=[B] * n)
        t = restrict_tensor(matching_tensor(poses, sel), [B] * n)
        t /= np.linalg.norm(t)
        assert est.valid and min(np.abs(est.tensor - t).max(), np.abs(est.tensor + t).max()) < 1e-9


def test_central_rays_reduce_non_central_tensors_to_central_ones():
    """Central rays (centre at the camera origin): a view that drops row W sees nothing (its
    tensor coordinates are moments, which vanish); keeping W everywhere, the restriction has the
    central counts of Table 2: 4-3-3 -> 3*2*2 = 12 (3-2-2), 3-3-3-3 -> 2^4 = 16 (2-2-2-2)."""
    C = central_line_subspace()
    assert restricted_dimension((FULL, (0, 1, 2), (0, 1, 3)), [C] * 3)[1] == 0
    assert restricted_dimension((FULL, (0, 1, 3), (1, 2, 3)), [C] * 3)[1] == 12
    assert restricted_dimension(((0, 1, 3), (0, 2, 3), (1, 2, 3), (1, 2, 3)), [C] * 4)[1] == 16
    with pytest.raises(ValueError, match="estimate_tensor: rays in these line subspaces cannot observe this tensor"):
        estimate_tensor(np.ones((3, 30, 6)), (FULL, (0, 1, 2), (0, 1, 3)), line_bases=[C] * 3)


def test_restrict_tensor_matches_form(rng):
    B = [axial_line_subspace(), xslit_line_subspace(Z_AXIS, SLIT2)]
    T = rng.normal(size=(6, 6))
    y1, y2 = rng.normal(size=5), rng.normal(size=4)
    assert restrict_tensor(T, B) @ y2 @ y1 == pytest.approx((B[0] @ y1) @ T @ (B[1] @ y2))
    with pytest.raises(ValueError, match="restrict_tensor: need one line basis per view"):
        restrict_tensor(T, B[:1])


def test_axial_16_point_exact_and_noisy(rng):
    from raycam.tensors.axial import estimate_generalized_essential_axial
    poses, L, _ = random_views(rng, 2, 16, "axial")
    est = estimate_generalized_essential_axial(L[0], L[1])
    ang, dt = (poses[1] @ poses[0].inverse()).distance_to(est.cam2_from_cam1)
    assert est.valid and ang < 1e-9 and dt < 1e-9
    assert not estimate_generalized_essential_axial(L[0, :15], L[1, :15]).valid
    errs = []
    for _ in range(10):
        poses, L, _ = random_views(rng, 2, 100, "axial")
        # noise that keeps the rays on the axis: direction 1e-4 rad, position along it 1e-4
        on_axis = closest_points(L, np.broadcast_to(Z_AXIS, L.shape))[1]
        on_axis[..., 2] += rng.normal(scale=1e-4, size=on_axis.shape[:-1])
        Ln = plucker_from_rays(on_axis, L[..., :3] + rng.normal(scale=1e-4, size=on_axis.shape))
        e = estimate_generalized_essential_axial(Ln[0], Ln[1])
        errs.append((poses[1] @ poses[0].inverse()).distance_to(e.cam2_from_cam1))
    errs = np.array(errs)
    assert np.median(errs[:, 0]) < 5e-3 and np.median(errs[:, 1]) < 5e-2
    _, Lg, _ = random_views(rng, 2, 20)
    with pytest.raises(ValueError, match="estimate_generalized_essential_axial: rays of L1 must meet the z-axis"):
        estimate_generalized_essential_axial(Lg[0], Lg[1])


@pytest.mark.parametrize("kind1, kind2, null", [("noncentral", "central", 1), ("axial", "central", 4),
                                                 ("axial", "xslit", 3), ("xslit", "central", 7)])
def test_mixed_camera_pairs(rng, kind1, kind2, null):
    """17-point null space for two different camera classes: 18 - rho + 1 with rho of the pair."""
    from raycam.tensors.synthetic import rays_through_points

    poses = Pose.random(rng, 2, max_angle=0.6, translation_scale=0.5)
    poses = Pose(poses.R, poses.t + np.array([0.0, 0.0, 4.0]), check=False)
    Q = rng.uniform(-1, 1, size=(60, 3))
    L1 = rays_through_points(poses[0].apply(Q), kind1, rng)
    L2 = rays_through_points(poses[1].apply(Q), kind2, rng)
    B = {"noncentral": np.eye(6), "axial": _bases("axial"), "xslit": _bases("xslit"), "central": _bases("central")}
    assert 18 - restricted_dimension((FULL, FULL), [B[kind1], B[kind2]])[1] + 1 == null
    assert estimate_generalized_essential(L1, L2).null_dim == null
