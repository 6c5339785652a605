"""The C++ pass of the parametric models (cpp/include/raycam/parametric.h) against their NumPy
route: the projection with its Jacobians, and the corner bundle adjustment's cost, errors and
normal-equation blocks (raycam.calib.corner_bundle._evaluate, native=False the oracle), with
points near and beyond every validity limit; and a whole calibration with and without it."""

from __future__ import annotations

import numpy as np
import pytest

from raycam import _core
from raycam.calib.corner_bundle import LOSSES, CornerTable, _evaluate
from raycam.calib.corners import calibrate_corners
from raycam.geometry import so3_exp
from raycam.models import KannalaBrandt, KannalaBrandtAxial, PinholeBrown, UnifiedOmni
from raycam.sim.corner_views import simulate_corner_views

W, H = 640, 480
#: every model "auto" fits, with distortion strong enough that its fold lies among the points
MODELS = {
    "opencv5": PinholeBrown(W, H, 400.0, 410.0, 322.0, 238.0, dist=(-0.3, 0.08, 0.002, -0.001, -0.02)),
    "opencv8": PinholeBrown(W, H, 400.0, 410.0, 322.0, 238.0,
                            dist=(0.1, -0.1, 0.001, 0.002, -0.05, 0.3, 0.05, 0.01)),
    "kannala-brandt": KannalaBrandt(W, H, 250.0, 255.0, 321.0, 239.0, k=(0.05, -0.2, 0.05, -0.004)),
    "kannala-brandt-axial": KannalaBrandtAxial(W, H, 250.0, 255.0, 321.0, 239.0, k=(0.05, -0.2, 0.05, -0.004),
                                               e=(0.03, -0.01)),
    "unified": UnifiedOmni(W, H, 0.9, 500.0, 505.0, 320.0, 240.0, dist=(-0.3, 0.01, 0.001, -0.002)),
    "unified-nodist": UnifiedOmni(W, H, 1.4, 500.0, 505.0, 320.0, 240.0),
}


def _points_around(rng, n: int, special: bool = True) -> np.ndarray:
    """(n,3) camera-frame points in every direction (ahead, sideways, behind) at distances 0.5-3,
    and with ``special`` the points on the axis ahead and behind, the origin and two near the
    plane z = 0 (exactly: through a pose, rounding would move the origin in any direction)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[: n // 2, 2] = np.abs(d[: n // 2, 2]) + 0.5  # half of them ahead: most project
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    X = d * rng.uniform(0.5, 3.0, size=(n, 1))
    if not special:
        return X
    special = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [1.0, 0.5, 1e-9], [0.3, -0.2, -1e-9]])
    return np.concatenate([X, special])


def _table(model, rng):
    """Corners of 4 views (one of them empty, one with identity pose holding the special points
    exactly), observed at the model's pixels plus noise (outliers in one view), random pixels
    where the model does not project."""
    pts_cam = [_points_around(rng, 150, False), _points_around(rng, 120), np.zeros((0, 3)),
               _points_around(rng, 150, False)]
    R = np.stack([so3_exp(rng.normal(scale=0.5, size=3)) for _ in range(4)])
    t = rng.normal(scale=0.3, size=(4, 3))
    R[1], t[1] = np.eye(3), 0.0
    pix, pts = [], []
    for j, Xc in enumerate(pts_cam):
        q, ok = model.project(Xc)
        q = np.where(ok[:, None], q, rng.uniform(0, 640, size=q.shape)) + rng.normal(scale=0.5, size=q.shape)
        if j == 3:
            q += rng.normal(scale=6.0, size=q.shape)  # large errors: the robust losses' other branch
        pix.append(q)
        pts.append((Xc - t[j]) @ R[j])  # target points: R^T (Xc - t)
    return CornerTable.from_views(pix, pts), R, t, np.concatenate(pts_cam)


def _check_limits(name: str, model, Xc: np.ndarray) -> None:
    """The points reach beyond the model's own limit (not only behind the camera)."""
    _, ok = model.project(Xc)
    if name.startswith("opencv"):
        x = Xc[:, :2] / np.where(Xc[:, 2:] > 0, Xc[:, 2:], 1.0)
        folded = (Xc[:, 2] > 0) & (np.sum(x * x, axis=1) >= model._max_r2)
        assert model._max_r2 < 400 and folded.sum() > 5
    elif name.startswith("kannala"):
        theta = np.arctan2(np.hypot(Xc[:, 0], Xc[:, 1]), Xc[:, 2])
        folded = theta > model._fold_limit + 0.05
        assert model._fold_limit < np.pi and folded.sum() > 5
    else:
        s = Xc / np.maximum(np.linalg.norm(Xc, axis=1, keepdims=True), 1e-300)
        folded = s[:, 2] < -model._w
        assert folded.sum() > 5
    assert not ok[folded].any() and ok.sum() > 100


@pytest.mark.parametrize("name", list(MODELS))
def test_projection_equals_numpy(name, rng):
    """pixels, valid, d pixel / d point and d pixel / d params of the C++ projection equal the
    NumPy route's on every valid point, and the same points are valid."""
    model = MODELS[name]
    X = _points_around(rng, 400)
    _check_limits(name, model, X)
    pix, valid, dp, dk = model._project(X, True)
    n, P = len(X), len(model.params)
    cpix, cvalid, cdp, cdk = np.empty((n, 2)), np.empty(n, bool), np.empty((n, 2, 3)), np.empty((n, 2, P))
    _core.parametric_project(*model._native(), X, cpix, cvalid, cdp.reshape(-1), cdk.reshape(-1))
    np.testing.assert_array_equal(cvalid, valid)
    for a, b in ((cpix, pix), (cdp, dp), (cdk, dk)):
        np.testing.assert_allclose(a[valid], b[valid], rtol=1e-10, atol=1e-10 * np.abs(b[valid]).max())
    _core.parametric_project(*model._native(), X, cpix, cvalid, np.zeros(0), np.zeros(0))  # no Jacobian
    np.testing.assert_array_equal(cvalid, valid)
    np.testing.assert_allclose(cpix[valid], pix[valid], rtol=1e-12)


@pytest.mark.parametrize("loss", LOSSES)
@pytest.mark.parametrize("name", list(MODELS))
def test_corner_blocks_equal_numpy(name, loss, rng):
    """cost, errors, U, gk, W, Vb, gp of the C++ pass equal the NumPy route's to ~1e-10 of each
    block's scale, with intrinsics free or fixed and poses free or fixed."""
    model = MODELS[name]
    table, R, t, Xc = _table(model, rng)
    _check_limits(name, model, Xc)
    for fi, fp in ((True, True), (True, False), (False, True)):
        a = _evaluate(model, table, R, t, loss, 2.0, True, free_intrinsics=fi, free_poses=fp)
        d = _evaluate(model, table, R, t, loss, 2.0, True, free_intrinsics=fi, free_poses=fp, native=False)
        assert np.isinf(d[1]).sum() > 20 and np.isfinite(d[1]).sum() > 100
        np.testing.assert_array_equal(np.isinf(a[1]), np.isinf(d[1]))
        ok = np.isfinite(d[1])
        np.testing.assert_allclose(a[1][ok], d[1][ok], rtol=1e-10, atol=1e-10)
        assert abs(a[0] - d[0]) <= 1e-10 * abs(d[0])
        for i, (x, y) in enumerate(zip(a[2], d[2])):  # U, gk, W, Vb, gp
            if y is None:
                assert x is None
                continue
            if i == 2 and not (fi and fp):
                continue  # W: not used unless both blocks are free
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * np.abs(y).max())
        assert not fi or np.abs(d[2][0]).max() > 0
    cost, errors = _evaluate(model, table, R, t, loss, 2.0, False)
    assert cost == a[0] and np.array_equal(errors, a[1])


def test_folds_equal_numpy(rng):
    """The C++ fold scans give the NumPy scans' float exactly (Brown's max r^2 and
    Kannala-Brandt's theta_max), for profiles that fold early, late, never, or at once."""
    from raycam.models.parametric import _brown_max_r2

    scales = np.array([0.3, 0.1, 0.003, 0.003, 0.03, 0.3, 0.1, 0.03])
    for i in range(300):
        k = rng.normal(size=8) * scales * (10.0 if i % 10 == 0 else 1.0)
        if i % 3 == 0:
            k[5:] = 0.0  # OpenCV's 5 coefficients
        assert _brown_max_r2(k) == _brown_max_r2(k, native=False)
        kb = KannalaBrandt(W, H, 300.0, 300.0, 320.0, 240.0, k=tuple(rng.normal(size=4) * [0.1, 0.05, 0.01, 0.003]))
        assert kb._theta_max == kb._fold(native=False)
    assert _brown_max_r2(np.zeros(8)) == 400.0 and _brown_max_r2(np.r_[-3.0, np.zeros(7)]) < 0.2
    assert KannalaBrandt(W, H, 300.0, 300.0, 320.0, 240.0)._theta_max == np.pi
    with pytest.raises(ValueError, match="parametric_fold: kind 0 takes"):
        _core.parametric_fold(0, np.zeros(5))


def test_native_checks_arguments():
    """A kind with the wrong number of parameters, or outputs of the wrong size, are errors
    naming the kernel, not a read out of bounds."""
    model = MODELS["opencv5"]
    kind, params, limit = model._native()
    X = np.ones((3, 3))
    with pytest.raises(ValueError, match="parametric_project: kind 1 takes no 9 params"):
        _core.parametric_project(1, params, limit, X, np.empty((3, 2)), np.empty(3, bool), np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="parametric_project: inconsistent"):
        _core.parametric_project(kind, params, limit, X, np.empty((3, 2)), np.empty(3, bool), np.empty(18),
                                 np.empty(10))
    table = CornerTable.from_views([np.zeros((3, 2))], [X])
    with pytest.raises(ValueError, match="parametric_corner_blocks: U, gk, W"):
        _core.parametric_corner_blocks(kind, params, limit, table.points, table.pixels, table.view,
                                       np.eye(3)[None], np.zeros((1, 3)), 0, 1.0, True, True, np.empty(3),
                                       np.zeros(4), np.zeros(9), np.zeros(54), np.zeros(36), np.zeros(6))


@pytest.mark.parametrize("model", ["opencv8", "kannala-brandt", "unified"])
def test_calibration_same_with_and_without_native(model, rng, monkeypatch):
    """calibrate_corners with the C++ pass gives the camera of the NumPy route (pixels within
    1e-8 px over the image's rays, the training RMS to 1e-10): the two routes differ by rounding
    only. OpenCV's rational model is nearly redundant (its scaled Jacobian's condition ~1e11,
    corner_bundle.intrinsics_information), so rounding moves where its adjustment stops along
    the flat directions: there 1e-6 px (measured 1.5e-7)."""
    truth = PinholeBrown(W, H, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 6, rng, noise_px=0.2, min_corners=40)
    native = calibrate_corners(cs, model=model)
    for cls in (PinholeBrown, KannalaBrandt, KannalaBrandtAxial, UnifiedOmni):
        monkeypatch.setattr(cls, "native_corner_blocks", None)
    numpy = calibrate_corners(cs, model=model)
    assert native.success and numpy.success
    d, ok = truth.unproject(np.stack(np.meshgrid(np.arange(0, W, 40.0), np.arange(0, H, 40.0)), -1).reshape(-1, 2))
    qa, va = native.camera.project(d[ok])
    qb, vb = numpy.camera.project(d[ok])
    np.testing.assert_array_equal(va, vb)
    assert va.all() and np.abs(qa - qb).max() <= (1e-6 if model == "opencv8" else 1e-8)
    assert abs(native.rms_px - numpy.rms_px) <= 1e-10
