"""Calibration figures from an output folder: each is written and non-empty; the reader is tolerant."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from raycam.calib.ray_uncertainty import intrinsics_covariance, ray_uncertainty_grid  # noqa: E402
from raycam.capture.boards import parse_board  # noqa: E402
from raycam.cli import main  # noqa: E402
from raycam.geometry.poses import so3_exp  # noqa: E402
from raycam.models import PinholeBrown  # noqa: E402
from raycam.viz.calib_data import CalibrationData, ViewData, load_calibration_dir, pose_from_json  # noqa: E402
from raycam.viz.calib_figures import FIGURES, draw  # noqa: E402

CAM = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(-0.2, 0.05, 0.0, 0.0, 0.0))


def _calibration_dir(tmp_path, rng, *, with_residuals: bool):
    """camera.json + report.json as a calibration might write them (poses in three layouts)."""
    P = parse_board("chessboard:9x6:25mm").points() - np.array([100.0, 62.5, 0.0])
    views, seen = [], []
    for i in range(6):
        rv = rng.normal(0, 0.3, 3)
        t = np.array([rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(400, 700)])
        q, ok = CAM.project(P @ so3_exp(rv).T + t)
        obs = q + rng.normal(0, 0.2, q.shape)
        pose = [{"R": so3_exp(rv).tolist(), "t": t.tolist()}, {"rvec": rv.tolist(), "tvec": t.tolist()},
                np.r_[rv, t].tolist()][i % 3]
        v = {"name": f"img{i}.png", "pixels": obs.tolist(), "points": P.tolist(), "cam_from_target": pose,
             "held_out": i == 5}
        if with_residuals:
            v["residuals"] = (q - obs).tolist()
        views.append(v)
        seen.append((obs, P, so3_exp(rv), t))
    CAM.save(str(tmp_path / "camera.json"))
    cov = intrinsics_covariance(CAM, *[[s[k] for s in seen] for k in range(4)])
    ru = {"available": True, "sigma_px": cov.sigma_px,
          **ray_uncertainty_grid(CAM, cov.covariance, observed=np.concatenate([s[0] for s in seen]))}
    (tmp_path / "report.json").write_text(json.dumps({"image_size": [640, 480], "views": views, "extra": 1,
                                                      "ray_uncertainty": ru}))
    return tmp_path


@pytest.mark.parametrize("with_residuals", [True, False])
def test_every_figure_is_written(tmp_path, rng, with_residuals):
    d = _calibration_dir(tmp_path, rng, with_residuals=with_residuals)
    data = load_calibration_dir(d)
    assert len(data.views) == 6 and data.views[5].held_out
    # residuals read, or computed from the camera and the poses: about the 0.2 px noise
    r = np.concatenate([v.residuals for v in data.views])
    assert 0.2 < np.sqrt(np.mean(np.sum(r**2, axis=1))) < 0.35
    for name in FIGURES:
        out = draw(name, data, tmp_path / f"{name}.png")
        assert out.stat().st_size > 10_000
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_show_cli(tmp_path, rng, capsys):
    d = _calibration_dir(tmp_path, rng, with_residuals=True)
    assert main(["show", "all", str(d), "--out-dir", str(tmp_path / "figs")]) == 0
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(f"{n}.png" for n in FIGURES)
    assert main(["show", "residuals", str(d), "--out", str(tmp_path / "r.svg")]) == 0
    assert (tmp_path / "r.svg").read_text().lstrip().startswith("<?xml")
    assert main(["show", "residuals", str(d), "--view", "img2.png", "--out", str(tmp_path / "one.png")]) == 0
    assert (tmp_path / "one.png").stat().st_size > 10_000
    assert main(["show", "residuals", str(d), "--view", "img9.png"]) == 2
    assert "view must be one of 'img0.png'" in capsys.readouterr().err
    assert main(["show", "coverage", str(tmp_path / "nothing")]) == 2
    assert "neither report.json nor corners.json" in capsys.readouterr().err


def test_python_data_and_missing_parts(tmp_path):
    data = CalibrationData(100, 80, [ViewData("a", np.array([[10.0, 10.0], [50.0, 20.0], [30.0, 60.0]]))])
    assert draw("coverage", data, tmp_path / "c.png").stat().st_size > 5000
    with pytest.raises(ValueError, match="no residuals"):
        draw("residuals", data, tmp_path / "r.png")
    with pytest.raises(ValueError, match="no poses"):
        draw("poses", data, tmp_path / "p.png")
    with pytest.raises(ValueError, match="what must be one of"):
        draw("histogram", data, tmp_path / "h.png")
    with pytest.raises(ValueError, match="the ray uncertainty is not available: the report has no ray_uncertainty"):
        draw("uncertainty", data, tmp_path / "u.png")
    data.ray_uncertainty = {"available": False, "reason": "too few corners"}
    with pytest.raises(ValueError, match="the ray uncertainty is not available: too few corners"):
        draw("uncertainty", data, tmp_path / "u.png")
    data.ray_uncertainty = {"u": [0, 1], "v": [0, 1], "sigma_deg": [[1.0, 2.0]]}
    with pytest.raises(ValueError, match=r"ray_uncertainty is malformed: sigma_deg \(1, 2\) on a 2 x 2 grid"):
        draw("uncertainty", data, tmp_path / "u.png")
    assert not list(tmp_path.glob("u.png*"))


def test_uncertainty_figure_without_report_entry_is_one_line(tmp_path, rng, capsys):
    d = _calibration_dir(tmp_path, rng, with_residuals=True)
    report = json.loads((d / "report.json").read_text())
    sig = np.array(report["ray_uncertainty"]["sigma_deg"], float)
    # smallest where the boards were seen (the middle), largest in an image corner
    assert sig[len(sig) // 2, sig.shape[1] // 2] < np.median(sig) < max(sig[0, 0], sig[-1, -1], sig[0, -1], sig[-1, 0])
    del report["ray_uncertainty"]
    (d / "report.json").write_text(json.dumps(report))
    assert main(["show", "uncertainty", str(d)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the ray uncertainty is not available" in err[0]
    assert main(["show", "all", str(d), "--out-dir", str(tmp_path / "f")]) == 0  # the others are drawn
    assert "uncertainty: skipped (show: the ray uncertainty is not available" in capsys.readouterr().out
    assert not (tmp_path / "f" / "uncertainty.png").exists() and (tmp_path / "f" / "poses.png").exists()


def test_pose_layouts():
    rv, t = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, 3.0])
    R = so3_exp(rv)
    for p in ({"R": R.tolist(), "t": t.tolist()}, {"rvec": rv, "tvec": t}, np.r_[rv, t], np.c_[R, t]):
        R2, t2 = pose_from_json(p)
        assert np.allclose(R2, R) and np.allclose(t2, t)
    assert pose_from_json("nonsense") is None and pose_from_json(None) is None


def test_display_in_a_headless_session_is_one_line(tmp_path, rng, capsys, monkeypatch):
    d = _calibration_dir(tmp_path, rng, with_residuals=True)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["show", "residuals", str(d), "--display"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--display needs a screen, and this is a headless session" in err[0]
    assert "Traceback" not in err[0] and not (d / "residuals.png").exists()
    # a display variable that points nowhere: no backend starts, one line again, back on Agg
    monkeypatch.setenv("DISPLAY", ":987")
    assert main(["show", "residuals", str(d), "--display"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--display found no interactive matplotlib backend that starts" in err[0]
    import matplotlib

    assert matplotlib.get_backend().lower() == "agg"


def test_display_draws_shows_and_writes_only_when_asked(tmp_path, rng, monkeypatch):
    """The display path with a stand-in backend (Agg, whose show is counted)."""
    import matplotlib.pyplot as plt

    d = _calibration_dir(tmp_path, rng, with_residuals=True)
    monkeypatch.setenv("DISPLAY", ":0")
    from raycam.viz import display

    monkeypatch.setattr(display, "BACKENDS", ("Agg",))
    shown = []
    monkeypatch.setattr(plt, "show", lambda: shown.append(len(plt.get_fignums())))
    plt.close("all")
    assert main(["show", "uncertainty", str(d), "--display"]) == 0
    assert shown == [1] and not (d / "uncertainty.png").exists()  # on screen only
    plt.close("all")
    assert main(["show", "all", str(d), "--display", "--out-dir", str(tmp_path / "both")]) == 0
    assert shown[-1] == len(FIGURES)
    assert all((tmp_path / "both" / f"{n}.png").stat().st_size > 10_000 for n in FIGURES)
    plt.close("all")


def test_show_refuses_a_per_pixel_output_folder_by_name(tmp_path, capsys):
    # `raycam calibrate` (the README's main job) writes report.json with "models" and
    # camera_<model>.json; `raycam show all` on it said "no image size in ..." (exit 2)
    (tmp_path / "report.json").write_text(json.dumps({"models": {"central": {"success": True}},
                                                      "chosen_model": "central"}))
    # calibrate-dataset writes no coverage.png: the message points to one only where it exists
    with pytest.raises(ValueError, match=r"is a per-pixel calibration \(raycam calibrate-dataset, or .*\); raycam") as e:
        load_calibration_dir(tmp_path)
    assert "coverage.png" not in str(e.value)
    assert main(["show", "all", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "raycam show draws corner calibrations" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]
    (tmp_path / "coverage.png").write_bytes(b"")
    with pytest.raises(ValueError, match=r"is a per-pixel calibration .*whose figure is its coverage.png"):
        load_calibration_dir(tmp_path)


@pytest.mark.parametrize("units, label", [("mm", "z (forward, mm)"), (None, "z (forward)")])
def test_poses_figure_axes_carry_the_units(tmp_path, rng, units, label):
    # the 3D axes were "x", "z (forward)", "-y (up)" with no unit
    d = _calibration_dir(tmp_path, rng, with_residuals=True)
    if units:
        report = json.loads((d / "report.json").read_text())
        (d / "report.json").write_text(json.dumps({**report, "units": units}))
    data = load_calibration_dir(d)
    assert data.units == (units or "")
    fig = draw("poses", data, None)
    ax = fig.axes[0]
    assert ax.get_ylabel() == label and ax.get_xlabel().startswith("x (right")
    assert ax.get_zlabel() == ("-y (up, mm)" if units else "-y (up)")


@pytest.mark.parametrize("held_out", [True, False])
def test_titles_name_held_out_views_only_when_there_are_some(tmp_path, rng, held_out):
    # the real corner route marks no view held out, yet both titles said "(dashed: held out)"
    d = _calibration_dir(tmp_path, rng, with_residuals=True)
    data = load_calibration_dir(d)
    if not held_out:
        for v in data.views:
            v.held_out = False
    titles = [draw(name, data, None).axes[0].get_title(loc) for name, loc in (("coverage", "center"),
                                                                              ("residuals-per-image", "left"))]
    if held_out:
        assert titles[0].endswith("(dashed: 1 held out)") and titles[1].endswith("(grey hatched: 1 held out)")
    else:
        assert not any("held out" in t for t in titles), titles
