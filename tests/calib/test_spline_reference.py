"""The corner route's spline start: its parametric base reduced to the coefficients the corners
determine (calib.corners._spline_reference), measured on the simulated devices of
benchmarks/bench_spline_sim.py (same boards, distance and noise).

Cause measured there: on the 190 deg equidistant fisheye, Kannala-Brandt's k1..k4 fitted to
0.2 px corners fit the corners as well as the true equidistant class but bend the rays by
2.7 mrad (seed 2), and a spline started from that fit keeps the bend (its prior's reference).
"""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.corner_bundle import CornerTable, adjust
from raycam.calib.corners import _spline_reference, _spline_start, _Truncated
from raycam.models import KannalaBrandt, PinholeBrown, UnifiedOmni
from raycam.sim.corner_views import board_points, simulate_corner_views

BOARD = board_points(10, 8, 0.03)


def _corners(dev, seed, max_angle, noise_px=0.2, views=20):
    cs, poses = simulate_corner_views(dev, views, np.random.default_rng(seed), board=BOARD, distance=0.5,
                                      max_angle_rad=max_angle, noise_px=noise_px)
    return CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views]), poses


def _ray_error(cam, dev, step=8.0):
    """RMS angle (rad) between the camera's and the device's rays after the best rotation, over
    the pixels both cover (``in_domain`` for a spline)."""
    px = np.stack(np.meshgrid(np.arange(0.0, dev.width, step), np.arange(0.0, dev.height, step)), -1).reshape(-1, 2)
    r, okt = dev.rays(px)
    de, oke = cam.unproject(px)
    ok = okt & oke & (cam.in_domain(px) if hasattr(cam, "in_domain") else True)
    dt, de = r.directions[ok], de[ok]
    U, _, Vt = np.linalg.svd(dt.T @ de)
    de = de @ (U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt).T
    return float(np.sqrt(np.mean(np.arctan2(np.linalg.norm(np.cross(de, dt), axis=1), np.sum(de * dt, axis=1)) ** 2)))


def _fit(model, table, poses):
    return adjust(model, table, poses.R, poses.t, loss="squared", max_iterations=200, tolerance=1e-12)


@pytest.fixture(scope="module")
def fisheye_seed2():
    dev = sim.device("fisheye")
    table, poses = _corners(dev, 2, 1.5)
    f = dev.f
    kb = _fit(KannalaBrandt(dev.width, dev.height, f, f, dev.cx, dev.cy), table, poses)
    return dev, table, kb


def test_fisheye_reference_drops_the_undetermined_terms(fisheye_seed2):
    dev, table, kb = fisheye_seed2
    ref, kept = _spline_reference(kb, table)
    assert kept == 4 and isinstance(ref.model, KannalaBrandt)
    np.testing.assert_array_equal(ref.model.params[4:], 0.0)
    # the corners cannot tell the two apart, the rays can: the cause of the spline's error
    rss = [float(np.sum(r.errors_px ** 2)) for r in (kb, ref)]
    assert rss[0] <= rss[1] < 1.005 * rss[0]
    e_kb, e_ref = _ray_error(kb.model, dev), _ray_error(ref.model, dev)
    print(f"Kannala-Brandt {e_kb:.3e} rad, reduced {e_ref:.3e} rad, residual sums {rss}")
    assert e_kb > 2.0 * e_ref, (e_kb, e_ref)


def test_fisheye_spline_from_the_reduced_reference_is_near_the_floor(fisheye_seed2):
    """The spline (10 knots, smoothness 5) adjusted from the reduced start is within 1.5x of the
    reduced model's ray error (the true class fitted to the same corners: the floor); started
    from the full Kannala-Brandt fit it is not."""
    dev, table, kb = fisheye_seed2
    ref, _ = _spline_reference(kb, table)
    floor = _ray_error(ref.model, dev)
    out = {}
    for name, start in (("reduced", ref), ("full", kb)):
        spline = _spline_start(start.model, table.pixels, 10, 5.0)
        fit = adjust(spline, table, start.R, start.t, loss="squared", max_iterations=100, tolerance=1e-7)
        assert 0.2 < np.sqrt(np.mean(fit.errors_px ** 2)) < 0.35  # the noise's (0.2 px per coordinate)
        out[name] = _ray_error(fit.model, dev)
    print(f"spline from the reduced start {out['reduced']:.3e} rad, from the full fit {out['full']:.3e}, floor {floor:.3e}")
    assert out["reduced"] < 1.5 * floor < out["full"], (out, floor)


def test_supported_distortion_is_kept():
    """Brown's k1 = -0.25, k2 = 0.08 at 0.2 px: the rational base keeps them (and fits them)."""
    dev = PinholeBrown(640, 480, 500.0, 505.0, 320.5, 240.2, dist=(-0.25, 0.08, 0.001, -0.002, -0.01))
    table, poses = _corners(dev, 0, 0.45)
    base = _fit(PinholeBrown(640, 480, *dev.params[:4], dist=(*dev.params[4:], 0.0, 0.0, 0.0)), table, poses)
    ref, kept = _spline_reference(base, table)
    assert 6 <= kept <= 9
    np.testing.assert_allclose(ref.model.params[4:6], [-0.25, 0.08], atol=0.02)
    assert np.all(ref.model.params[kept:] == 0.0)


def test_noise_free_reduction_is_exact():
    """Noise-free equidistant corners: the reduced start is the device to 1e-9 rad."""
    dev = sim.device("fisheye")
    table, poses = _corners(dev, 1, 1.5, noise_px=0.0, views=8)
    kb = _fit(KannalaBrandt(dev.width, dev.height, 1.01 * dev.f, dev.f, dev.cx + 1, dev.cy, k=(0.01, 0, 0, 0)),
              table, poses)
    ref, kept = _spline_reference(kb, table)
    assert kept == 4
    assert _ray_error(ref.model, dev) < 1e-9


def test_nothing_to_drop():
    """The unified model without distortion (all core parameters) and an undistorted fit are
    returned unchanged."""
    dev = sim.device("fisheye")
    table, poses = _corners(dev, 0, 1.5, views=6)
    uni = _fit(UnifiedOmni(dev.width, dev.height, 1.0, 2 * dev.f, 2 * dev.f, dev.cx, dev.cy), table, poses)
    assert _spline_reference(uni, table) == (uni, 5)
    kb0 = adjust(_Truncated(KannalaBrandt(dev.width, dev.height, dev.f, dev.f, dev.cx, dev.cy), 4), table,
                 poses.R, poses.t, loss="squared", max_iterations=50)
    base = type(kb0)(kb0.model.model, kb0.R, kb0.t, kb0.errors_px, kb0.cost, kb0.iterations, kb0.converged)
    ref, kept = _spline_reference(base, table)
    assert kept == 4 and ref is base  # every coefficient after the core is 0 already


def test_truncated_model():
    kb = KannalaBrandt(640, 480, 150.0, 151.0, 320.0, 240.0, k=(0.01, -0.002, 0.003, 0.001))
    t = _Truncated(kb, 5)
    np.testing.assert_array_equal(t.params, [150.0, 151.0, 320.0, 240.0, 0.01])
    np.testing.assert_array_equal(t.model.params[5:], 0.0)
    t2 = t.with_params([152.0, 151.0, 320.0, 240.0, 0.02])
    np.testing.assert_array_equal(t2.model.params, [152.0, 151.0, 320.0, 240.0, 0.02, 0, 0, 0])
    P = np.array([[0.1, -0.2, 1.0], [1.0, 0.5, -0.1]])
    pix, ok, dp, dk = t2.project(P, return_jacobian=True)
    full = t2.model.project(P, return_jacobian=True)
    np.testing.assert_array_equal(pix, full[0])
    assert dk.shape == (2, 2, 5)
    np.testing.assert_array_equal(dk, full[3][:, :, :5])
