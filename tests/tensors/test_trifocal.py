"""Closed-form 4-3-3 tensor and the read-off of both poses with metric scale."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose
from raycam.tensors import matching_tensor
from raycam.tensors.estimation import tensor_subspace
from raycam.tensors.synthetic import perturb_lines, random_views
from raycam.tensors.trifocal import TRIFOCAL_ROWS, estimate_three_view_poses, poses_from_trifocal_tensor


def _closed_form(R2, t2, R3, t3):
    eps = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[i, j, k], eps[i, k, j] = 1.0, -1.0
    F = np.zeros((6, 6, 6))
    for i in range(3):
        F[i, 3:, 3:] = np.outer(t2, R3[:, i]) - np.outer(R2[:, i], t3)
    F[3:, 3:, 3:] = np.einsum("ijk,aj,bk->iab", eps, R2, R3)
    return F


def test_closed_form_equals_determinant_expansion(rng):
    """The tensor of (identity, cam2_from_cam1, cam3_from_cam1) is exactly the closed form."""
    P = Pose.random(rng, 2)
    T = matching_tensor([Pose.identity(), P[0], P[1]], TRIFOCAL_ROWS)
    np.testing.assert_allclose(T, _closed_form(P.R[0], P.t[0], P.R[1], P.t[1]), atol=1e-14)
    assert tensor_subspace(TRIFOCAL_ROWS).shape[1] == 54


def test_read_off_exact(rng):
    P = Pose.random(rng, 3)
    T = matching_tensor(P, TRIFOCAL_ROWS)  # world is not camera 1
    for scale in (1.0, -0.01):
        p2, p3 = poses_from_trifocal_tensor(scale * T)
        for k, p in ((1, p2), (2, p3)):
            ang, dt = (P[k] @ P[0].inverse()).distance_to(p)
            assert ang < 1e-10 and dt < 1e-10


def test_estimate_three_view_poses_exact_and_minimal(rng):
    poses, L, _ = random_views(rng, 3, 53)
    est = estimate_three_view_poses(L)
    assert est.valid and est.null_dim == 1
    np.testing.assert_allclose(est.tensor_from_poses, est.tensor, atol=1e-8)
    for k, p in ((1, est.cam2_from_cam1), (2, est.cam3_from_cam1)):
        ang, dt = (poses[k] @ poses[0].inverse()).distance_to(p)
        assert ang < 1e-8 and dt < 1e-8
    short = estimate_three_view_poses(L[:, :52])
    assert not short.valid and short.null_dim == 2 and short.cam2_from_cam1 is None
    assert np.isnan(short.tensor_from_poses).all()


def test_estimate_three_view_poses_noisy(rng):
    errs = []
    for _ in range(10):
        poses, L, _ = random_views(rng, 3, 200)
        est = estimate_three_view_poses(perturb_lines(L, rng, angle_sigma_rad=1e-4, offset_sigma=1e-4))
        assert est.valid
        errs.append([(poses[k] @ poses[0].inverse()).distance_to(p) for k, p in ((1, est.cam2_from_cam1), (2, est.cam3_from_cam1))])
    errs = np.array(errs)  # (trials, 2 poses, (angle, translation))
    assert np.median(errs[..., 0]) < 5e-3 and np.median(errs[..., 1]) < 5e-2
    assert np.median(errs[..., 0]) > 1e-7


def test_read_off_errors():
    with pytest.raises(ValueError, match="poses_from_trifocal_tensor: T does not determine the rotations"):
        poses_from_trifocal_tensor(np.zeros((6, 6, 6)))
    with pytest.raises(ValueError, match=r"estimate_three_view_poses: lines must have shape \(3,N,6\)"):
        estimate_three_view_poses(np.zeros((2, 60, 6)))


def test_joint_three_view_poses_from_12_triplets(rng):
    poses, L, _ = random_views(rng, 3, 12)
    est = estimate_three_view_poses(L, joint=True)
    assert est.valid
    for k, p in ((1, est.cam2_from_cam1), (2, est.cam3_from_cam1)):
        ang, dt = (poses[k] @ poses[0].inverse()).distance_to(p)
        assert ang < 1e-8 and dt < 1e-8
    assert not estimate_three_view_poses(L[:, :11], joint=True).valid
