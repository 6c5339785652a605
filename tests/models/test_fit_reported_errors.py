"""``fit_parametric`` reports the errors of its fit (issue 12, mutation survivors of models/fit.py)."""

from __future__ import annotations

import numpy as np

from raycam.models import KannalaBrandt
from raycam.models.fit import fit_parametric


def test_fit_reports_the_rms_and_the_largest_pixel_error():
    """Rays of a Kannala-Brandt camera with pixel noise on a few of them: ``max_px`` is the
    largest error of the fit, ``rms_px`` their RMS (recomputed here from the fitted model)."""
    truth = KannalaBrandt(640, 480, 280.0, 282.0, 321.0, 238.0, k=(0.01, -0.002, 0.0, 0.0))
    rng = np.random.default_rng(0)
    q = np.c_[rng.uniform(20, 620, 300), rng.uniform(20, 460, 300)]
    d, ok = truth.unproject(q)
    assert ok.all()
    q_noisy = q.copy()
    q_noisy[:10] += rng.normal(scale=2.0, size=(10, 2))
    fit = fit_parametric(q_noisy, d, "kannala-brandt", 640, 480)
    uv, valid = fit.camera.project(d)
    err = np.linalg.norm(uv - q_noisy, axis=1)
    assert valid.all() and fit.n == 300
    assert abs(fit.max_px - np.max(err)) < 1e-9
    assert abs(fit.rms_px - np.sqrt(np.mean(err**2))) < 1e-9
    assert fit.max_px > 2 * fit.rms_px  # the noisy rays stand out
