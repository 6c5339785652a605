"""The poses figure spans the boards and the camera (not the ray fan); the uncertainty map
shows only the region the corners support."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from raycam.geometry.poses import so3_exp  # noqa: E402
from raycam.models import KannalaBrandt, PinholeBrown  # noqa: E402
from raycam.viz.calib_data import CalibrationData, ViewData  # noqa: E402
from raycam.viz.calib_figures import calibrated_cells, poses_figure, ray_uncertainty_figure, scene_box  # noqa: E402

BOARD = np.c_[np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 25.0 - [100, 62.5], np.zeros(54)]


def _data(camera, rng, n=6, depth=(400.0, 700.0)):
    views = []
    for i in range(n):
        R = so3_exp(rng.normal(0, 0.3, 3))
        t = np.array([rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(*depth)])
        q, _ = camera.project(BOARD @ R.T + t)
        views.append(ViewData(f"img{i}", q, BOARD, None, (R, t)))
    return CalibrationData(camera.width, camera.height, views, camera, title="t", units="mm")


def _limits(ax):
    """(lo, hi) of the plot box in camera coordinates (plot axes are x, z, -y)."""
    (x0, x1), (z0, z1), (my0, my1) = ax.get_xlim(), ax.get_ylim(), ax.get_zlim()
    return np.array([x0, -my1, z0]), np.array([x1, -my0, z1])


@pytest.mark.parametrize("camera", [
    PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(-0.2, 0.05, 0.0, 0.0, 0.0)),
    KannalaBrandt(640, 480, 150.0, 150.0, 319.5, 239.5),  # a fisheye: its ray fan spreads beyond 90 deg
])
def test_poses_axes_enclose_boards_and_camera_with_a_margin(camera, rng):
    data = _data(camera, rng)
    fig = poses_figure(data, None)
    ax = fig.axes[0]
    lo, hi = _limits(ax)
    P = np.concatenate([v.points @ v.pose[0].T + v.pose[1] for v in data.views] + [np.zeros((1, 3))])
    extent = P.max(0) - P.min(0)
    # everything inside, with a margin of 2-20 % of the scene's largest side on every side
    assert np.all(P.min(0) - lo >= 0.02 * extent.max()) and np.all(hi - P.max(0) >= 0.02 * extent.max())
    assert np.all(P.min(0) - lo <= 0.2 * extent.max()) and np.all(hi - P.max(0) <= 0.2 * extent.max())
    # (before: limits from the ray fan, +-3 depths for the fisheye: the boards a few % of the box)
    assert np.all((hi - lo) <= extent + 0.4 * extent.max())
    # true proportions: the box aspect is the extent of each axis
    box = np.asarray(ax.get_box_aspect(), float)
    want = (hi - lo)[[0, 2, 1]]
    assert np.allclose(box / box.max(), want / want.max(), rtol=1e-6)
    fig.clf()


def test_scene_box_contains_the_origin_and_pads_evenly():
    lo, hi = scene_box(np.array([[10.0, 20.0, 500.0], [110.0, 70.0, 700.0]]), margin=0.1)
    assert np.allclose(lo, [-70.0, -70.0, -70.0]) and np.allclose(hi, [180.0, 140.0, 770.0])


def test_uncertainty_map_is_masked_beyond_the_corners(rng):
    cam = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(-0.2, 0.05, 0.0, 0.0, 0.0))
    # corners only in the middle of the image (u 200-440, v 150-330)
    views = [ViewData("a", np.c_[rng.uniform(200, 440, 300), rng.uniform(150, 330, 300)])]
    u, v = np.linspace(0, 639, 40), np.linspace(0, 479, 30)
    sig = 0.01 * (1 + np.hypot(*np.meshgrid(u - 320, v - 240)) ** 2 / 300**2)  # finite everywhere, like a model's
    data = CalibrationData(640, 480, views, cam, title="t",
                           ray_uncertainty={"available": True, "u": u.tolist(), "v": v.tolist(),
                                            "sigma_deg": sig.tolist()})
    keep = calibrated_cells(data, u, v)
    U, V = np.meshgrid(u, v)
    cell = max(u[1] - u[0], v[1] - v[0])
    assert keep[(U > 220) & (U < 420) & (V > 170) & (V < 310)].all()  # inside the corners
    far = (U < 200 - 1.5 * cell) | (U > 440 + 1.5 * cell) | (V < 150 - 1.5 * cell) | (V > 330 + 1.5 * cell)
    assert not keep[far].any()
    fig = ray_uncertainty_figure(data, None)
    image = fig.axes[0].images[0]  # drawn on a finer grid than the report's (smooth, not blocky)
    shown = ~np.ma.getmaskarray(image.get_array())
    x0, x1, y1, y0 = image.get_extent()
    fu = np.linspace(x0, x1, shown.shape[1] + 1)[:-1] + (x1 - x0) / shown.shape[1] / 2
    fv = np.linspace(y0, y1, shown.shape[0] + 1)[:-1] + (y1 - y0) / shown.shape[0] / 2
    assert shown.shape[1] >= 4 * len(u) and abs(fu[0] - u[0]) < 1e-9 and abs(fv[-1] - v[-1]) < 1e-9
    assert np.array_equal(shown, calibrated_cells(data, fu, fv))
    FU, FV = np.meshgrid(fu, fv)
    assert shown[(FU > 215) & (FU < 425) & (FV > 165) & (FV < 315)].all()
    assert not shown[(FU < 195) | (FU > 445) | (FV < 145) | (FV > 335)].any()  # the fine edge is tight
    # the colours: the report's grid interpolated, within 1 % of this smooth sigma between its nodes
    vals = np.ma.getdata(image.get_array())[shown]
    truth = (0.01 * (1 + np.hypot(FU - 320, FV - 240) ** 2 / 300**2))[shown]
    assert np.max(np.abs(vals / truth - 1)) < 0.01
    assert "beyond it" in fig.axes[0].get_title()
    fig.clf()


def test_uncertainty_map_leaves_out_a_hole_no_board_covers(rng):
    """A ring of boards around the blind centre of a catadioptric image: the centre is not
    'calibrated', although the convex hull of all the corners covers it."""
    cam = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5)
    views = []
    for k in range(8):  # eight small boards on a ring of radius 150 px around the centre
        a = 2 * np.pi * k / 8
        c = np.array([320 + 150 * np.cos(a), 240 + 150 * np.sin(a)])
        views.append(ViewData(f"b{k}", c + rng.uniform(-40, 40, (60, 2))))
    data = CalibrationData(640, 480, views, cam, title="t")
    u, v = np.linspace(0, 639, 40), np.linspace(0, 479, 30)
    keep = calibrated_cells(data, u, v)
    U, V = np.meshgrid(u, v)
    r = np.hypot(U - 320, V - 240)
    assert not keep[r < 60].any()
    assert keep[(abs(r - 150) < 15) & (np.abs(np.arctan2(V - 240, U - 320)) < 0.1)].all()


def test_uncertainty_map_with_no_value_near_the_corners_is_one_error(rng):
    cam = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5)
    views = [ViewData("a", np.c_[rng.uniform(200, 440, 50), rng.uniform(150, 330, 50)])]
    u, v = np.linspace(0, 639, 40), np.linspace(0, 479, 30)
    sig = np.full((30, 40), np.nan)
    sig[0, 0] = 0.1  # a lone value in the corner of the image, far from every corner
    data = CalibrationData(640, 480, views, cam, ray_uncertainty={"u": u.tolist(), "v": v.tolist(),
                                                                   "sigma_deg": sig.tolist()})
    with pytest.raises(ValueError, match="show: the report's ray_uncertainty has no value inside the region"):
        ray_uncertainty_figure(data, None)


def test_per_image_names_end_at_their_bars(rng):
    from raycam.viz.calib_figures import residuals_per_image_figure

    cam = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5)
    data = _data(cam, rng, n=4)
    data.fill_residuals()
    fig = residuals_per_image_figure(data, None)
    labels = fig.axes[0].get_xticklabels()
    assert [t.get_text() for t in labels] == ["img0", "img1", "img2", "img3"]
    # slanted names anchored at their right end (centred, each read as the next bar's)
    assert all(t.get_ha() == "right" and t.get_rotation_mode() == "anchor" for t in labels)
    fig.clf()
