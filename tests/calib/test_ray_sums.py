"""The running moment sums of the incremental calibration (raycam.calib.ray_sums) against the
batch ray fits (_fit_rays below, over every posed image)."""

import numpy as np
import pytest

from raycam.calib._common import fit_central, fit_lines
from raycam.calib.calibration import CalibrationOptions
from raycam.calib.engine import MIN_RAY_OBSERVATIONS, _anchor_lines, _State
from raycam.calib.ray_sums import RaySums
from raycam.geometry import so3_exp


def _fit_rays(model, Xref, V, centre, min_extent=0.0):
    """The batch reference: rays for every pixel from its points in the reference frame (n, N, 3).

    Non-central rays whose points span less than ``min_extent`` along the line are left
    uncalibrated: two nearly coincident points do not determine a direction. Non-central rays
    are half-rays like central ones (the generalized pose counts points behind a ray as
    outliers): each direction points from the camera (the point closest to all lines) to the
    pixel's points, and each origin is the foot of the perpendicular from that point.
    """
    if model == "central":
        return fit_central(Xref, V, centre)
    o, d, ok = fit_lines(Xref, V, min_points=MIN_RAY_OBSERVATIONS[model])
    if min_extent > 0:
        lam = np.einsum("jna,na->jn", np.where(V[..., None], Xref, 0.0), np.nan_to_num(d))
        span = np.where(V, lam, -np.inf).max(axis=0) - np.where(V, lam, np.inf).min(axis=0)
        weak = ok & ~(span >= min_extent)
        ok &= ~weak
        o[weak] = np.nan
        d[weak] = np.nan
    o, d = _anchor_lines(o, d, ok, np.where(V[..., None], Xref, 0.0).sum(axis=0), V.sum(axis=0))
    return o, d, ok


def _problem(rng, n_img=6, n_pix=4000, central=False):
    """Random poses and, per pixel, points on a line (non-central) or on a ray through the
    centre, each seen by a random subset of the images; a few pixels with coincident points."""
    centre = np.array([0.1, -0.2, 0.05])
    d = rng.normal(size=(n_pix, 3)) + [0, 0, 4]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(centre, d.shape) if central else centre + 0.3 * rng.normal(size=(n_pix, 3))
    R = so3_exp(0.3 * rng.normal(size=(n_img, 3)))
    t = rng.normal(size=(n_img, 3))
    lam = rng.uniform(2.0, 6.0, size=(n_img, n_pix))
    lam[:, :50] = lam[:1, :50] + rng.uniform(0, 0.035, size=(n_img, 50))  # spans near min_extent
    X = o[None] + lam[..., None] * d[None]
    P = np.einsum("jba,jnb->jna", R, X - t[:, None])  # object points: X = R P + t
    V = rng.random((n_img, n_pix)) < 0.6
    P[~V] = np.nan
    return centre, R, t, P, V


@pytest.mark.parametrize("central", [False, True])
def test_incremental_sums_match_the_batch_fit(rng, central):
    centre, R, t, P, V = _problem(rng, central=central)
    model = "central" if central else "noncentral"
    sums = RaySums(model, P, V, centre if central else None, min_extent=0.02)
    for k in range(2, len(R) + 1):  # images added one at a time, refitting after each
        for j in range(len(sums.images), k):
            sums.add(j, R[j], t[j])
        o, d, ok = sums.fit()
        X = np.einsum("jab,jnb->jna", R[:k], P[:k]) + t[:k, :, None].transpose(0, 2, 1)
        ob, db, okb = _fit_rays(model, X, V[:k], centre, 0.02)
        if not central and k == len(R):  # some short spans pass the extent test, some fail
            assert ok.sum() > 0.5 * V.shape[1] and 0 < okb[:50].sum() < (V[:, :50].sum(axis=0) >= 2).sum()
        np.testing.assert_array_equal(ok, okb)
        np.testing.assert_array_equal(np.isnan(d), np.isnan(db))
        # same lines (the batch fit anchors them; the sums leave that to the session)
        cos = np.abs(np.einsum("na,na->n", d[ok], db[ok]))
        assert np.max(1 - cos) < 1e-12
        perp = np.cross(o[ok] - ob[ok], db[ok])
        assert np.max(np.linalg.norm(perp, axis=1)) < 1e-9


def test_session_rays_match_the_batch_fit_and_follow_pose_changes(rng):
    centre, R, t, P, V = _problem(rng)
    opts = CalibrationOptions(min_ray_extent=0.001)
    sess = _State("noncentral", P, V, opts)
    sess.R[:], sess.t[:] = R, t
    for step, order in enumerate(([0, 1, 2], [0, 1, 2, 3], [0, 1, 2, 3, 4, 5])):
        sess.order = list(order)
        if step == 2:  # a changed pose (as after a bundle adjustment) rebuilds the sums
            sess.t[1] = sess.t[1] + 0.01
        o, d, ok = sess.rays()
        X = np.einsum("jab,jnb->jna", sess.R[order], P[order]) + sess.t[order][:, None, :]
        ob, db, okb = _fit_rays("noncentral", X, V[order], None, sess.min_extent)
        np.testing.assert_array_equal(ok, okb)
        np.testing.assert_allclose(d[ok], db[ok], atol=1e-12)  # anchored alike: same sign
        np.testing.assert_allclose(o[ok], ob[ok], atol=1e-9)
    assert sess._sums.images == [0, 1, 2, 3, 4, 5]
    # a removed image rebuilds them too
    sess.order = [0, 2, 3]
    o, d, ok = sess.rays()
    ob, db, okb = _fit_rays("noncentral", np.einsum("jab,jnb->jna", sess.R[[0, 2, 3]], P[[0, 2, 3]])
                            + sess.t[[0, 2, 3]][:, None, :], V[[0, 2, 3]], None, sess.min_extent)
    np.testing.assert_array_equal(ok, okb)
    assert sess._sums.images == [0, 2, 3]


def test_central_sums_follow_the_centre(rng):
    centre, R, t, P, V = _problem(rng, central=True)
    sums = RaySums("central", P, V, centre)
    for j in range(3):
        sums.add(j, R[j], t[j])
    assert sums.holds([0, 1, 2, 4], R, t, centre)
    assert not sums.holds([0, 1, 2], R, t, centre + 1e-12)
    assert not sums.holds([0, 2], R, t, centre)
    o, d, ok = sums.fit()
    np.testing.assert_array_equal(ok, V[:3].any(axis=0))
    assert np.all(np.isnan(d[~ok])) and np.all(o[ok] == centre)
