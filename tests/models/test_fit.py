"""fit_parametric: exact recovery noise-free, frame alignment, cross-model errors, bad input."""

import numpy as np
import pytest

from raycam.geometry.poses import rotation_angle, so3_exp
from raycam.models import KannalaBrandt, PinholeBrown, UnifiedOmni
from raycam.models.fit import fit_parametric

W, H = 1280, 800
TRUE = {
    "kannala-brandt": KannalaBrandt(W, H, 350, 352, 640.3, 400.2, k=(0.02, -0.01, 0.003, -0.0005)),
    "opencv5": PinholeBrown(W, H, 800, 805, 630, 410, dist=(-0.2, 0.05, 0.001, -0.0005, 0.01)),
    "opencv8": PinholeBrown(W, H, 800, 805, 630, 410, dist=(-0.2, 0.05, 0.001, -0.0005, 0.0, 0.01, 0.0, 0.0)),
    "unified": UnifiedOmni(W, H, 0.9, 400, 400, 640, 400, dist=(-0.05, 0.01, 0.0002, 0.0001)),
}


def _rays(cam, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    q = np.stack([rng.uniform(0, W, n), rng.uniform(0, H, n)], axis=1)
    d, v = cam.unproject(q)
    return q[v], d[v]


@pytest.mark.parametrize("model", sorted(TRUE))
@pytest.mark.parametrize("rotated", [False, True])
def test_noise_free_fit_is_exact(model, rotated):
    q, d = _rays(TRUE[model])
    R = so3_exp([0.1, -0.2, 0.3]) if rotated else np.eye(3)
    fit = fit_parametric(q, d @ R, model, W, H, fit_rotation=rotated)  # input frame: R^T d
    assert fit.success and fit.n == len(q)
    assert fit.rms_px < 1e-9 and fit.max_px < 1e-8
    assert rotation_angle(fit.rotation @ R.T) < 1e-9
    if model != "opencv8":  # the rational model's coefficients are not unique
        np.testing.assert_allclose(fit.camera.params, TRUE[model].params, atol=1e-7)


def test_wrong_model_reports_its_error():
    q, d = _rays(TRUE["kannala-brandt"])
    pin = fit_parametric(q, d, "opencv5", W, H)
    assert not pin.success and pin.n < len(q)  # rays beyond 90 degrees are outside a pinhole
    uni = fit_parametric(q, d, "unified", W, H)
    assert 1e-3 < uni.rms_px < 5.0  # close, not exact: a different model


def test_noisy_fit_error_matches_noise():
    rng = np.random.default_rng(3)
    q, d = _rays(TRUE["unified"], 4000)
    qn = q + rng.normal(scale=0.3, size=q.shape)
    fit = fit_parametric(qn, d, "unified", W, H)
    assert abs(fit.rms_px / (0.3 * np.sqrt(2)) - 1) < 0.05


def test_bad_input():
    q, d = _rays(TRUE["opencv5"], 20)
    with pytest.raises(ValueError, match="model must be one of"):
        fit_parametric(q, d, "pinhole", W, H)
    with pytest.raises(ValueError, match="at least 8 rays"):
        fit_parametric(q[:5], d[:5], "opencv5", W, H)
    d0 = d.copy()
    d0[3] = 0
    with pytest.raises(ValueError, match="directions row 3 is zero"):
        fit_parametric(q, d0, "opencv5", W, H)
    with pytest.raises(ValueError, match="same length"):
        fit_parametric(q, d[:-1], "opencv5", W, H)
    back = -np.abs(d)
    back[:, 2] = -1
    with pytest.raises(ValueError, match="in front of the camera"):
        fit_parametric(q, back, "opencv5", W, H)


def test_with_params_keeps_kind_and_size():
    cam = TRUE["unified"]
    other = cam.with_params(cam.params * 1.01)
    assert type(other) is UnifiedOmni and (other.width, other.height) == (W, H)
    np.testing.assert_allclose(other.params, cam.params * 1.01)
