"""The corner bundle adjustment's NumPy normal equations: passes of whole views and one
product per view give the blocks of the plain formula (every corner's Jacobian at once)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib import corner_bundle as cb
from raycam.geometry import so3_exp
from raycam.models import KannalaBrandt, PinholeBrown


def _problem(rng, sizes):
    """A table of views with ``sizes`` corners (0 allowed) and random poses; a few corners
    behind the camera (not projectable)."""
    R = np.array([so3_exp(rng.normal(size=3) * 0.3) for _ in sizes])
    t = np.c_[rng.normal(size=(len(sizes), 2)) * 50, rng.uniform(400, 700, len(sizes))]
    pts = [np.c_[rng.uniform(-100, 100, (n, 2)), np.zeros(n)] for n in sizes]
    px = [rng.uniform(0, 640, (n, 2)) for n in sizes]
    table = cb.CornerTable.from_views(px, pts)
    if sizes[0]:
        t[0, 2] = 20.0  # part of view 0 behind a pinhole: not valid
    return table, R, t


def _reference_blocks(model, table, R, t, loss, c):
    """U, gk, W, Vb, gp by the textbook sums over all corners at once."""
    X = table.points
    RX = np.einsum("mab,mb->ma", R[table.view], X)
    pix, valid, dX, dk = model.project(RX + t[table.view], return_jacobian=True)
    r = pix - table.pixels
    valid &= np.all(np.isfinite(r), axis=1)
    r[~valid] = 0.0
    _, w = cb._rho(np.sum(r * r, axis=1), loss, c)
    w = np.where(valid, w, 0.0)
    dX, dk = (np.where(valid[:, None, None], a, 0.0) for a in (dX, dk))
    Jp = np.concatenate([np.cross(RX[:, None, :], dX), dX], axis=2)
    U = np.einsum("m,mai,maj->ij", w, dk, dk)
    gk = np.einsum("m,mai,ma->i", w, dk, r)
    V = table.n_views
    W, Vb, gp = np.zeros((V, dk.shape[2], 6)), np.zeros((V, 6, 6)), np.zeros((V, 6))
    np.add.at(W, table.view, np.einsum("m,mai,maj->mij", w, dk, Jp))
    np.add.at(Vb, table.view, np.einsum("m,mai,maj->mij", w, Jp, Jp))
    np.add.at(gp, table.view, np.einsum("m,mai,ma->mi", w, Jp, r))
    return U, gk, W, Vb, gp


@pytest.mark.parametrize("model", [
    PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0)),
    KannalaBrandt(640, 480, 300.0, 301.0, 320.0, 240.0, k=(0.01, -0.02, 0.003, -0.001)),
])
@pytest.mark.parametrize("loss", ["squared", "huber"])
@pytest.mark.parametrize("chunk", [1, 50, 10**9])
def test_blocks_equal_the_plain_sums(model, loss, chunk, monkeypatch):
    table, R, t = _problem(np.random.default_rng(3), [40, 0, 25, 60, 1, 33])
    monkeypatch.setattr(cb, "CHUNK_CORNERS", chunk)
    cost, errors, (U, gk, W, Vb, gp) = cb._evaluate(model, table, R, t, loss, 2.0, True)
    ref = _reference_blocks(model, table, R, t, loss, 2.0)
    for got, want in zip((U, gk, W, Vb, gp), ref):
        assert np.allclose(got, want, rtol=1e-11, atol=1e-9 * np.abs(want).max())
    assert np.any(~np.isfinite(errors))  # the corners behind the camera are there, and not counted
    cost1, errors1 = cb._evaluate(model, table, R, t, loss, 2.0, False)
    monkeypatch.setattr(cb, "CHUNK_CORNERS", 10**9)
    cost2, errors2 = cb._evaluate(model, table, R, t, loss, 2.0, False)
    assert cost1 == pytest.approx(cost2, rel=1e-13) and cost == pytest.approx(cost2, rel=1e-13)
    assert np.array_equal(errors1, errors2) and np.array_equal(errors, errors2)


def test_view_groups_cover_the_views_in_order():
    b = np.array([0, 10, 10, 30, 31, 80, 80])
    groups = cb._view_groups(b, 20)
    assert groups == [(0, 3), (3, 5), (5, 6)]
    assert cb._view_groups(np.array([0]), 20) == [(0, 0)]


def test_a_model_bound_to_the_table_rows_sees_every_row_at_once(monkeypatch):
    """A rig model (camera per row) or a prior (observed pixel per row) projects the whole table:
    only parametric models (and wrappers of one) are projected in passes."""
    table, R, t = _problem(np.random.default_rng(5), [30, 30, 30])
    inner = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))

    class Bound:
        params = inner.params

        def project(self, points, *, return_jacobian=False):
            assert len(points) == len(table.pixels)  # e.g. rows indexed by a per-row camera array
            return inner.project(points, return_jacobian=return_jacobian)

    monkeypatch.setattr(cb, "CHUNK_CORNERS", 10)
    bound = cb._evaluate(Bound(), table, R, t, "squared", 2.0, True)
    ref = cb._evaluate(inner, table, R, t, "squared", 2.0, True)  # in passes of one view
    assert bound[0] == pytest.approx(ref[0], rel=1e-13)
    for got, want in zip(bound[2], ref[2]):
        assert np.allclose(got, want, rtol=1e-11, atol=1e-9 * np.abs(want).max())


def test_rotated_points_are_the_batched_einsum_bit_for_bit():
    table, R, t = _problem(np.random.default_rng(9), [40, 0, 25, 60, 1, 33])
    assert np.array_equal(cb._rotate_views(R, table), np.einsum("mab,mb->ma", R[table.view], table.points))
