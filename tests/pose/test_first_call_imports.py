"""The first robust pose of a process imports nothing slow (scipy.stats cost 1 s warm, 9 s cold)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import raycam
from raycam._stats import binomial_isf
from raycam.pose.absolute import min_significant_inliers

# the raycam under test (the checkout with PYTHONPATH=src, or the installed one in CI, whose
# source folder has no compiled core)
SRC = str(Path(raycam.__file__).resolve().parents[1])


def _modules_after(code: str) -> set[str]:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint(' '.join(sys.modules))"],
                         capture_output=True, text=True, env=env, check=True).stdout
    return set(out.split())


def test_first_relative_and_absolute_pose_do_not_import_scipy_stats():
    mods = _modules_after(
        "import numpy as np, raycam\n"
        "from raycam.sim.two_view import relpose_problem\n"
        "o1, d1, o2, d2, pose, X1, inl = relpose_problem(np.random.default_rng(0), 200, 'rig', noise_rad=1e-3, outlier_ratio=0.3)\n"
        "r = raycam.estimate_relative_pose(o1, d1, o2, d2, raycam.RelativePoseOptions(max_error_rad=3e-3))\n"
        "assert r.success, r\n"
        "X = X1[:50]\n"
        "a = raycam.estimate_absolute_pose(np.zeros_like(X), X / np.linalg.norm(X, axis=1)[:, None], X)\n"
        "assert a.success, a\n")
    assert "scipy.stats" not in mods


def test_classify_import_does_not_import_scipy_stats():
    assert "scipy.stats" not in _modules_after("import raycam.classify")


def test_classify_raycam_and_help_import_neither_scipy_optimize_nor_matplotlib():
    # scipy.optimize was 0.35 s of the 0.43 s of "import raycam.classify" quiet (2.5-3.2 s loaded);
    # only raycam.classify.fits._refine needs it, and imports it there
    for code in ("import raycam.classify", "import raycam",
                 "from raycam.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"):
        assert not {"scipy.optimize", "matplotlib"} & _modules_after(code), code
    from raycam.classify.fits import _refine

    x = _refine(lambda p: np.array([p[0] - 2.0, p[1] + 1.0, p[0] + p[1] - 1.0]), np.zeros(2))
    np.testing.assert_allclose(x, [2.0, -1.0], atol=1e-8)


def test_binomial_isf_equals_scipy_off_exact_ties():
    binom = pytest.importorskip("scipy.stats").binom
    rng = np.random.default_rng(7)
    for _ in range(3000):
        m = int(rng.choice([0, 1, 2, 3, 5, 8, 20, 57, 300, 1000, 20000]))
        p = float(10 ** rng.uniform(-8, 0))
        alpha = float(10 ** rng.uniform(-14, -0.2))
        ref = binom.isf(alpha, m, p)
        assert binomial_isf(alpha, m, p) == (m if not np.isfinite(ref) else int(ref)), (alpha, m, p)


def test_binomial_isf_edges_and_definition():
    assert binomial_isf(0.01, 0, 0.3) == 0
    assert binomial_isf(0.01, 10, 0.0) == 0
    assert binomial_isf(0.01, 10, 1.0) == 10
    # Binomial(2, 1/2): P(X > 0) = 3/4, P(X > 1) = 1/4, P(X > 2) = 0
    assert [binomial_isf(a, 2, 0.5) for a in (0.8, 0.5, 0.2)] == [0, 1, 2]
    # unchanged thresholds of the robust estimators (values before the closed form)
    assert min_significant_inliers(3, 1e-5, 100) == 4
    assert min_significant_inliers(50, 1.0, 100) == 51
    got = [min_significant_inliers(n, p, it) for n in (20, 200, 1000, 5000) for p in (1e-5, 1e-3, 0.05) for it in (100, 10**4)]
    assert got == [5, 5, 6, 6, 10, 11, 5, 6, 8, 9, 29, 33, 6, 7, 11, 13, 85, 93, 7, 8, 21, 24, 321, 337]


def test_chi2_helpers_are_scipy_stats_bit_for_bit():
    chi2 = pytest.importorskip("scipy.stats").chi2
    from raycam._stats import chi2_ppf, chi2_sf

    for dof in (1, 2, 3, 7, 40, 333):
        for q in (0.0, 1e-9, 0.05, 0.5, 0.95, 0.99, 1 - 1e-9, 1.0):
            assert chi2_ppf(q, dof) == float(chi2.ppf(q, dof))
        for x in (0.0, 1e-3, 1.0, 10.0, 400.0, np.inf):
            assert chi2_sf(x, dof) == float(chi2.sf(x, dof))
