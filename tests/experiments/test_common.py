import numpy as np
import pytest

from raycam.experiments.common import fit_circle_3d, markdown_table, percent
from raycam.geometry import so3_exp


def _circle(rng, n, radius=0.2, arc=np.pi / 2):
    R = so3_exp(rng.normal(size=3))
    c = rng.normal(size=3)
    t = rng.uniform(-arc / 2, arc / 2, n)
    P = c + radius * (np.cos(t)[:, None] * R[:, 0] + np.sin(t)[:, None] * R[:, 1])
    return P, c, R[:, 2], radius


def test_circle_fit_exact_on_noise_free_arc(rng):
    P, c, n, r = _circle(rng, 12)
    f = fit_circle_3d(P)
    assert np.linalg.norm(f.centre - c) < 1e-9
    assert abs(abs(f.normal @ n) - 1) < 1e-12
    assert abs(f.radius - r) < 1e-9
    assert f.rms < 1e-10


def test_circle_fit_noise_statistics(rng):
    P, c, n, r = _circle(rng, 2000, arc=2 * np.pi)
    sigma = 1e-3
    f = fit_circle_3d(P + rng.normal(scale=sigma, size=P.shape))
    # 2 of the 3 noise axes are residual (out of plane + radial); the fit absorbs few DOF
    assert 0.9 * np.sqrt(2) * sigma < f.rms < 1.1 * np.sqrt(2) * sigma
    assert abs(f.radius - r) < 5 * sigma / np.sqrt(2000) * 3


def test_circle_fit_bad_input():
    with pytest.raises(ValueError, match="fit_circle_3d: points"):
        fit_circle_3d(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="at least 3"):
        fit_circle_3d(np.ones((2, 3)))
    with pytest.raises(ValueError, match="collinear"):
        fit_circle_3d(np.outer(np.arange(5.0), [1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="fit_circle_3d: points"):
        fit_circle_3d(np.array([[0.0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]))


def test_markdown_table_and_percent():
    t = markdown_table(["a", "b"], [[1, 0.123456], [None, float("nan")]])
    assert t.splitlines()[0] == "| a | b |" and "0.1235" in t and "nan" in t
    assert percent(0.5, 2.0) == 25.0


def test_failed_label_writes_the_status_upright_in_the_slot():
    pytest.importorskip("matplotlib")
    from raycam.experiments.common import failed_label, pyplot

    plt = pyplot()
    fig, ax = plt.subplots()
    ax.set_yscale("log")
    failed_label(ax, 2.0, "NOT_CONVERGED", color="r")
    (t,) = ax.texts
    assert t.get_text() == "failed: NOT_CONVERGED" and t.get_position() == (2.0, 0.03)
    assert t.get_rotation() == 90 and t.get_transform() == ax.get_xaxis_transform()
    plt.close(fig)
