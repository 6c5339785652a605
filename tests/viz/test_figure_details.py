"""What a reader of each figure sees: labels apart, keys off the data, integer counts, round
levels in decimals, failed rows named in their own slot, files written whole or not at all."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from raycam.geometry.poses import so3_exp  # noqa: E402
from raycam.models import PinholeBrown  # noqa: E402
from raycam.viz.calib_data import CalibrationData, ViewData  # noqa: E402
from raycam.viz.calib_figures import draw, nice_levels, poses_figure, residuals_per_image_figure  # noqa: E402

CAM = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(-0.2, 0.05, 0.0, 0.0, 0.0))
BOARD = np.c_[np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 25.0 - [100, 62.5], np.zeros(54)]


def _stacked(rng, n):
    """n boards close together (the Bouguet set's 25: their names were printed on top of each other)."""
    views = []
    for i in range(n):
        R = so3_exp(rng.normal(0, 0.15, 3))
        t = np.array([rng.uniform(-20, 20), rng.uniform(-15, 15), rng.uniform(550, 650)])
        q, _ = CAM.project(BOARD @ R.T + t)
        views.append(ViewData(f"Image{i + 1}.tif", q, BOARD, rng.normal(0, 0.2, q.shape), (R, t)))
    return CalibrationData(640, 480, views, CAM, title="t", units="mm")


def _label_boxes(fig):
    """The board labels and their boxes on screen (a 3D text's own extent is of its unprojected
    position: placed at its projection here)."""
    from matplotlib.transforms import Bbox
    from mpl_toolkits.mplot3d import proj3d

    fig.canvas.draw()
    ax = fig.axes[0]
    texts = [t for t in ax.texts if t.get_text() and t.get_text() not in ("x", "y", "z")]
    boxes = []
    for t in texts:
        x, y, _ = proj3d.proj_transform(*t.get_position_3d(), ax.get_proj())
        cx, cy = ax.transData.transform((x, y))
        e = t.get_window_extent()
        boxes.append(Bbox.from_bounds(cx - e.width / 2, cy - e.height / 2, e.width, e.height))
    return texts, boxes


def test_pose_labels_do_not_overlap_and_are_keyed(rng):
    data = _stacked(rng, 14)
    fig = poses_figure(data, None)
    texts, boxes = _label_boxes(fig)
    assert sorted(int(t.get_text()) for t in texts) == list(range(1, 15))  # numbered from 1
    overlaps = sum(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    assert overlaps <= 1, overlaps  # at their centres: 16-20 of the 91 pairs (seeds 0-2; 0 spread)
    key = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert key == [f"{i + 1}: Image{i + 1}.tif" for i in range(14)]
    fig.clf()


def test_few_short_names_are_written_on_the_boards_without_a_key(rng):
    data = _stacked(rng, 4)
    fig = poses_figure(data, None)
    texts, _ = _label_boxes(fig)
    assert sorted(t.get_text() for t in texts) == [f"Image{i}.tif" for i in (1, 2, 3, 4)]
    assert fig.axes[0].get_legend() is None
    fig.clf()


def test_per_image_key_is_above_the_bars(rng):
    data = _stacked(rng, 6)
    fig = residuals_per_image_figure(data, None)
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_legend().get_window_extent().y0 >= ax.get_window_extent().y1 - 1
    assert ax.get_ylabel() == "residual (px)"
    fig.clf()


def test_residual_colour_bar_says_it_is_clipped(rng):
    data = _stacked(rng, 3)
    data.views[0].residuals[0] = [30.0, 0.0]  # one far outlier: the colours stop at the 99th percentile
    fig = draw("residuals", data, None)
    bar = fig.axes[1]
    assert "residual length (px)" in bar.get_ylabel()
    assert fig.axes[0].collections[0].colorbar.extend == "max"
    fig.clf()


@pytest.mark.parametrize("lo, hi, want", [(0.035, 0.196, [0.05, 0.07, 0.1, 0.15]), (0.00079, 0.0076, [0.001, 0.002,
                                                                                                       0.005]),
                                          (2e-4, 0.9, [0.001, 0.01, 0.1]), (0.9, 1.9, [1, 1.2, 1.5])])
def test_nice_levels(lo, hi, want):
    np.testing.assert_allclose(nice_levels(lo, hi), want, rtol=1e-12)


def test_uncertainty_colour_bar_in_decimals_at_round_values(rng):
    data = _stacked(rng, 6)
    u, v = np.linspace(0, 639, 40), np.linspace(0, 479, 30)
    sig = 0.002 * (1 + np.hypot(*np.meshgrid(u - 320, v - 240)) ** 2 / 60**2)
    data.ray_uncertainty = {"available": True, "u": u.tolist(), "v": v.tolist(), "sigma_deg": sig.tolist()}
    fig = draw("uncertainty", data, None)
    fig.canvas.draw()
    bar = fig.axes[1]
    labels = [t.get_text() for t in bar.get_yticklabels() if t.get_text()]
    assert labels and all(float(s) > 0 and "10^" not in s and "times" not in s for s in labels), labels
    mantissas = [float(s) / 10 ** math.floor(math.log10(float(s))) for s in labels]
    assert len(labels) >= 3 and all(min(abs(m - r) for r in (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 7, 8)) < 1e-9
                                    for m in mantissas), labels
    fig.clf()


def test_fleet_histogram_counts_whole_cameras_and_keeps_its_key_off_the_bars(tmp_path, monkeypatch):
    import raycam.viz.fleet as F

    drawn = []
    real = F.save_figure_atomic

    def keep(fig, path, **kw):
        fig.canvas.draw()
        drawn.append([(ax.get_yticks(), ax.get_legend().get_window_extent().y0, ax.get_window_extent().y1)
                      for ax in fig.axes])
        return real(fig, path, **kw)

    monkeypatch.setattr(F, "save_figure_atomic", keep)
    recs = [{"status": "ok", "model": m, "heldout_error": e, "heldout_unit": "px"}
            for m, e in (("spline", 0.16), ("kannala-brandt", 0.40), ("opencv8", 0.2))]
    F.heldout_histogram(recs, tmp_path / "h.png")
    (ticks, key_y0, ax_y1), = drawn[0]
    assert len(ticks) >= 2 and np.allclose(ticks, np.round(ticks))  # 0, 1: no 0.25 camera
    assert key_y0 >= ax_y1 - 1


def test_a_figure_that_cannot_be_drawn_writes_nothing(tmp_path):
    data = CalibrationData(640, 480, [ViewData("a", np.zeros((4, 2)))], CAM, title="t")
    for what, match in (("poses", "no poses"), ("uncertainty", "not available"), ("residuals", "no residuals")):
        with pytest.raises(ValueError, match=match):
            draw(what, data, tmp_path / f"{what}.png")
    assert list(tmp_path.iterdir()) == []  # no figure, no temporary left


def _overlap_rows():
    rows = []
    for d in ("fisheye", "spherical-mirror"):
        for reach in (0.8, 0.3):
            for model in ("central", "noncentral"):
                failed = d == "fisheye" and reach == 0.8 and model == "noncentral"
                rows.append(dict(device=d, reach=reach, model=model, success=not failed,
                                 status="REFINEMENT_DRIFTED" if failed else "OK",
                                 rotation_deg=math.nan if failed else 0.1 + len(rows)))
    return rows


def _captured(monkeypatch, module):
    figs = []
    monkeypatch.setattr(module, "save_figure", lambda fig, path, **kw: figs.append(fig))
    return figs


def test_overlap_bars_stay_in_their_slots_when_a_calibration_fails(monkeypatch, tmp_path):
    from raycam.experiments import overlap

    figs = _captured(monkeypatch, overlap)
    rows = _overlap_rows()
    overlap.plot(rows, tmp_path / "o.png")
    ax = figs[0].axes[0]
    bars = {round(p.get_x() + p.get_width() / 2, 6): p.get_height() for p in ax.patches}
    # slot 0 (fisheye, 0.8): its non-central bar is missing and named; slot 1's is its own value
    assert 0.2 not in bars and bars[0.2 + 1] == pytest.approx(rows[3]["rotation_deg"])
    assert bars[-0.2] == pytest.approx(rows[0]["rotation_deg"]) and bars[3.2] == pytest.approx(rows[7]["rotation_deg"])
    assert any(t.get_text() == "failed: REFINEMENT_DRIFTED" and abs(t.get_position()[0] - 0.2) < 1e-9
               for t in ax.texts)


def test_accuracy_draws_exact_zeros_on_a_line_and_names_failures(monkeypatch, tmp_path):
    from raycam.experiments import accuracy

    figs = _captured(monkeypatch, accuracy)
    rows = [dict(device="pinhole", model="central", noise_px=0.0, success=True, status="OK", ray_angle_deg=0.0),
            dict(device="pinhole", model="noncentral", noise_px=0.0, success=True, status="OK", ray_angle_deg=0.03),
            dict(device="rig", model="central", noise_px=0.0, success=False, status="RANK_DEFICIENT",
                 ray_angle_deg=None),
            dict(device="rig", model="noncentral", noise_px=0.0, success=True, status="OK", ray_angle_deg=0.0)]
    accuracy.plot(rows, tmp_path / "a.png")
    ax = figs[0].axes[0]
    ys = sorted(float(line.get_ydata()[0]) for line in ax.get_lines() if line.get_marker() not in ("None", None, ""))
    assert ys == [accuracy.EXACT_DEG, accuracy.EXACT_DEG, 0.03]  # not bars down to 1e-12
    assert any(t.get_text() == "failed: RANK_DEFICIENT" for t in ax.texts)
    assert ax.get_yscale() == "log" and "deg" in ax.get_ylabel()


def test_experiment_figures_are_written_atomically(monkeypatch, tmp_path):
    import raycam._atomic as A
    from raycam.experiments import overlap

    calls = []
    real = A.write_atomic
    monkeypatch.setattr(A, "write_atomic", lambda path, data: calls.append(path) or real(path, data))
    overlap.plot(_overlap_rows(), tmp_path / "o.png")
    assert calls == [tmp_path / "o.png"]
    assert (tmp_path / "o.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.png"]


def test_figures_are_deterministic(tmp_path, rng):
    data = _stacked(rng, 5)
    u, v = np.linspace(0, 639, 40), np.linspace(0, 479, 30)
    data.ray_uncertainty = {"available": True, "u": u.tolist(), "v": v.tolist(),
                            "sigma_deg": (0.002 + 1e-5 * np.hypot(*np.meshgrid(u - 320, v - 240))).tolist()}
    for what in ("coverage", "residuals", "residuals-per-image", "poses", "uncertainty"):
        a, b = draw(what, data, tmp_path / f"a_{what}.png"), draw(what, data, tmp_path / f"b_{what}.png")
        assert a.read_bytes() == b.read_bytes(), what


def test_coverage_key_is_beside_the_image(tmp_path, monkeypatch):
    import raycam.viz.coverage as C

    drawn = []
    monkeypatch.setattr("raycam._atomic.save_figure_atomic", lambda fig, path, **kw: drawn.append(fig) or path)
    U, V = np.meshgrid(np.arange(0, 736, 16.0), np.arange(0, 240, 16.0))
    px = np.c_[U.ravel(), V.ravel()]
    valid = np.array([px[:, 0] < 300, px[:, 0] > 200])
    C.coverage_figure(px, valid, 736, 240, tmp_path / "c.png", calibrated=valid.any(axis=0))
    fig = drawn[0]
    fig.canvas.draw()
    ax = fig.axes[0]
    key = ax.get_legend().get_window_extent()
    assert key.x0 >= ax.get_window_extent().x1 - 1  # not over the image, nor over the u axis label
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["one image's region (a colour each)",
                                                                   "calibrated pixels"]


def test_per_image_names_lose_a_long_common_prefix(rng):
    data = _stacked(rng, 3)
    for v, stamp in zip(data.views, ("13-01-07", "14-05-28", "14-11-48")):
        v.name = f"br0_cam01-2020-05-07-{stamp}.png"
    fig = residuals_per_image_figure(data, None)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["13-01-07.png", "14-05-28.png", "14-11-48.png"]
    assert ax.get_xlabel() == "image (after the common prefix 'br0_cam01-2020-05-07-')"  # not "...-1"
    fig.clf()
    for v, name in zip(data.views, ("KaidanOmni1.jpg", "KaidanOmni2.jpg", "KaidanOmni13.jpg")):
        v.name = name  # their common "KaidanOmni" ends at no separator: the names as they are
    fig = residuals_per_image_figure(data, None)
    assert fig.axes[0].get_xticklabels()[2].get_text() == "KaidanOmni13.jpg" and fig.axes[0].get_xlabel() == ""
    fig.clf()

