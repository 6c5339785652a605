"""Construction of the seed's matching matrices and tensors (section 6, Table 2)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose, plucker_from_homogeneous_seed, plucker_from_seed
from raycam.geometry.poses import hat
from raycam.tensors import (
    central_matching_matrix,
    generalized_essential_matrix,
    matching_tensor,
    matching_tensors,
    multilinear_form,
    noncentral_matching_matrix,
    row_count_patterns,
    useful_row_selections,
)
from raycam.tensors.synthetic import random_views

FULL = (0, 1, 2, 3)


def _sub_rows(sel, per_view):
    return [per_view * i + r for i, view in enumerate(sel) for r in view]


def _ratio(A, B):
    """A = s B (least squares s) and the relative misfit."""
    s = (A.ravel() @ B.ravel()) / (B.ravel() @ B.ravel())
    return s, np.abs(A - s * B).max() / np.abs(A).max()


@pytest.mark.parametrize("n", [2, 3, 4])
def test_tensor_is_determinant_expansion(rng, n):
    """det(submatrix of M) == the multilinear form of the tensor, identically, both conventions."""
    P = Pose.random(rng, n)
    A, B = rng.normal(size=(n, 4)), rng.normal(size=(n, 4))
    M = noncentral_matching_matrix(P, A, B)
    L_seed = plucker_from_homogeneous_seed(A, B)
    L_dm = plucker_from_seed(L_seed)
    sels = useful_row_selections(n)
    for sel in sels[:: max(1, len(sels) // 12)]:
        det = np.linalg.det(M[_sub_rows(sel, 4)])
        f_seed = multilinear_form(matching_tensor(P, sel, convention="seed"), L_seed)[0]
        f_dm = multilinear_form(matching_tensor(P, sel), L_dm)[0]
        assert abs(det) > 1e-6
        assert f_seed == pytest.approx(det, rel=1e-10)
        assert f_dm == pytest.approx(det, rel=1e-10)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_central_tensor_is_determinant_expansion(rng, n):
    P = rng.normal(size=(n, 3, 4))
    q = rng.normal(size=(n, 3))
    M = central_matching_matrix(P, q)
    for sel in useful_row_selections(n, central=True)[::5]:
        T = matching_tensor(P, sel, central=True)
        assert T.shape == (3,) * n
        assert multilinear_form(T, q)[0] == pytest.approx(np.linalg.det(M[_sub_rows(sel, 3)]), rel=1e-10)


def test_two_view_tensor_is_generalized_essential_matrix(rng):
    """4-4 tensor of (cam1 = world, cam2_from_cam1) is E^T with L2^T E L1 = 0, both conventions."""
    cam2_from_cam1 = Pose.random(rng)
    poses = [Pose.identity(), cam2_from_cam1]
    R, t = cam2_from_cam1.R, cam2_from_cam1.t
    E_dm = generalized_essential_matrix(cam2_from_cam1)
    E_seed = generalized_essential_matrix(cam2_from_cam1, convention="seed")
    np.testing.assert_allclose(E_dm[:3, :3], hat(t) @ R)
    np.testing.assert_allclose(E_seed[:3, :3], -hat(t) @ R)
    np.testing.assert_array_equal(E_dm[3:, 3:], 0)
    for conv, E in (("dm", E_dm), ("seed", E_seed)):
        T = matching_tensor(poses, (FULL, FULL), convention=conv)
        s, misfit = _ratio(T.T, E)
        assert abs(s) > 1e-3 and misfit < 1e-12
    # a world frame other than camera 1: the tensor depends on cam2_from_cam1 only
    world_from_x = Pose.random(rng)
    T = matching_tensor([Pose.identity() @ world_from_x, cam2_from_cam1 @ world_from_x], (FULL, FULL))
    assert _ratio(T.T, E_dm)[1] < 1e-12


def test_central_two_view_tensor_is_essential_matrix(rng):
    cam2_from_cam1 = Pose.random(rng)
    T = matching_tensor([Pose.identity(), cam2_from_cam1], ((0, 1, 2), (0, 1, 2)), central=True)
    assert _ratio(T.T, hat(cam2_from_cam1.t) @ cam2_from_cam1.R)[1] < 1e-12


def test_table2_patterns():
    def pats(n, central):
        return sorted("-".join(map(str, c)) for c in row_count_patterns(n, central=central, min_rows=2 if central else 3))

    assert pats(2, False) == ["4-4"]
    assert pats(3, False) == ["3-3-4", "3-4-3", "4-3-3"]
    assert pats(4, False) == ["3-3-3-3"]
    assert pats(2, True) == ["3-3"]
    assert pats(3, True) == ["2-2-3", "2-3-2", "3-2-2"]
    assert pats(4, True) == ["2-2-2-2"]
    assert [len(useful_row_selections(n)) for n in (2, 3, 4)] == [1, 3 * 16, 4**4]
    assert [len(useful_row_selections(n, central=True)) for n in (2, 3, 4)] == [1, 3 * 9, 3**4]
    assert all(min(c) >= 2 for c in row_count_patterns(3, central=False))  # 4+2n-4(n-1) = 10-8
    for n in range(5, 9):
        assert useful_row_selections(n) == [] and useful_row_selections(n, central=True) == []
        # every square submatrix of M leaves some view with at most 2 rows (central: 1)
        assert all(min(c) <= 2 for c in row_count_patterns(n, central=False))
        assert all(min(c) <= 1 for c in row_count_patterns(n, central=True))
        assert len(row_count_patterns(n, central=False)) > 0


@pytest.mark.parametrize("n", [4, 5])
def test_submatrix_with_a_one_row_view_vanishes(rng, n):
    """A view with one row (or none) makes the determinant vanish for any rays and poses.

    (For n <= 3 every square submatrix has >= 2 rows per view: 4 + 2n - 4(n-1) >= 2.)
    """
    P = Pose.random(rng, n)
    A, B = rng.normal(size=(n, 4)), rng.normal(size=(n, 4))
    M = noncentral_matching_matrix(P, A, B)
    pats = [c for c in row_count_patterns(n, central=False) if min(c) <= 1]
    assert pats
    for c in pats[:20]:
        sel = tuple(tuple(rng.choice(4, size=k, replace=False)) for k in c)
        N = M[_sub_rows([sorted(v) for v in sel], 4)]
        hadamard = np.prod(np.linalg.norm(N, axis=1))  # |det N| <= this bound
        assert np.abs(matching_tensor(P, sel)).max() == 0.0
        assert abs(np.linalg.det(N)) < 1e-13 * hadamard


@pytest.mark.parametrize("pattern", [(4, 4, 2), (2, 4, 4), (4, 3, 3, 2), (4, 4, 2, 2), (3, 2, 3, 4)])
def test_two_row_view_gives_tensor_independent_of_its_pose(rng, pattern):
    n = len(pattern)
    sel = tuple(tuple(sorted(rng.choice(4, size=k, replace=False))) for k in pattern)
    P = Pose.random(rng, n)
    T = matching_tensor(P, sel)
    assert np.abs(T).max() > 1e-6
    for i in [i for i, k in enumerate(pattern) if k == 2]:
        R, t = P.R.copy(), P.t.copy()
        other = Pose.random(rng)
        R[i], t[i] = other.R, other.t
        np.testing.assert_allclose(matching_tensor(Pose(R, t), sel), T, atol=1e-12)
        # and it involves a single coordinate of that view's ray
        assert np.count_nonzero(np.abs(np.moveaxis(T, i, 0)).reshape(6, -1).max(1) > 0) == 1
    # a 3-row view's pose does change it
    j = pattern.index(3) if 3 in pattern else pattern.index(4)
    R, t = P.R.copy(), P.t.copy()
    R[j] = Pose.random(rng).R
    assert np.abs(matching_tensor(Pose(R, t), sel) - T).max() > 1e-3


@pytest.mark.parametrize("n", [2, 3, 4])
def test_matching_rays_satisfy_every_constraint(rng, n):
    poses, L, _ = random_views(rng, n, 30)
    mt = matching_tensors(poses)
    assert mt.tensors.shape == (len(mt.rows),) + (6,) * n and mt.convention == "dm"
    L_rand = rng.normal(size=L.shape)
    for T in mt.tensors:
        T = T / np.abs(T).max()
        assert np.abs(multilinear_form(T, L)).max() < 1e-12
        assert np.abs(multilinear_form(T, L_rand)).min() > 1e-9


def test_matching_points_satisfy_central_constraints(rng):
    poses = Pose.random(rng, 4)
    Q = rng.normal(size=(25, 3))
    q = np.stack([poses[i].apply(Q) for i in range(4)])
    for n in (2, 3, 4):
        P = poses[list(range(n))]
        mt = matching_tensors(P, central=True)
        for T in mt.tensors:
            T = T / np.abs(T).max()
            assert np.abs(multilinear_form(T, q[:n])).max() < 1e-12
            assert np.abs(multilinear_form(T, rng.normal(size=q[:n].shape))).min() > 1e-9


def test_patterns_recorded(rng):
    mt = matching_tensors(Pose.random(rng, 3))
    assert sorted(set(mt.patterns)) == ["3-3-4", "3-4-3", "4-3-3"]
    assert all(p == "-".join(str(len(v)) for v in r) for p, r in zip(mt.patterns, mt.rows))


def test_errors(rng):
    P = Pose.random(rng, 2)
    with pytest.raises(ValueError, match="matching_tensor: a square submatrix needs 8 rows"):
        matching_tensor(P, (FULL, (0, 1, 2)))
    with pytest.raises(ValueError, match="matching_tensor: rows must give one row tuple per view"):
        matching_tensor(P, (FULL,))
    with pytest.raises(ValueError, match=r"rows of a view must be distinct integers in 0..3"):
        matching_tensor(P, ((0, 1, 2, 4), FULL))
    with pytest.raises(ValueError, match="matching_tensor: convention must be one of"):
        matching_tensor(P, (FULL, FULL), convention="xyz")
    with pytest.raises(ValueError, match=r"noncentral_matching_matrix: A must have shape \(2,4\)"):
        noncentral_matching_matrix(P, np.zeros((3, 4)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="need at least 2 views"):
        matching_tensors(Pose.random(rng, 1))
    with pytest.raises(ValueError, match="no submatrix links all of 5 views"):
        matching_tensors(Pose.random(rng, 5))
    with pytest.raises(ValueError, match=r"multilinear_form: lines must have shape \(2,N,6\)"):
        multilinear_form(np.zeros((6, 6)), np.zeros((3, 4, 6)))
    with pytest.raises(TypeError, match="generalized_essential_matrix: cam2_from_cam1 must be a single Pose"):
        generalized_essential_matrix(P)


@pytest.mark.parametrize("pattern", [(3, 3, 1), (3, 2, 2, 1), (1, 3, 3, 1)])
def test_central_one_row_view_gives_tensor_independent_of_its_pose(rng, pattern):
    """Central Table 2: a view with a single row contributes one image coordinate and nothing of
    its projection matrix, so central constraints linking all views need >= 2 rows per view."""
    n = len(pattern)
    sel = tuple(tuple(sorted(rng.choice(3, size=k, replace=False))) for k in pattern)
    P = rng.normal(size=(n, 3, 4))
    T = matching_tensor(P, sel, central=True)
    assert np.abs(T).max() > 1e-6
    for i in [i for i, k in enumerate(pattern) if k == 1]:
        P2 = P.copy()
        P2[i] = rng.normal(size=(3, 4))
        np.testing.assert_allclose(matching_tensor(P2, sel, central=True), T, atol=1e-12)
        assert np.count_nonzero(np.abs(np.moveaxis(T, i, 0)).reshape(3, -1).max(1) > 0) == 1
