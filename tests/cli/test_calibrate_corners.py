"""``raycam calibrate --corners FILE``: camera.json + report.json, atomically."""

import json
import re

import numpy as np
import pytest

import raycam
from raycam.cli import main
from raycam.io.camera_file import read_camera_file
from raycam.io.corners import save_corners
from raycam.models import PinholeBrown
from raycam.sim.corner_views import simulate_corner_views


def test_calibrate_corners_file(tmp_path, rng, capsys):
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, poses = simulate_corner_views(truth, 5, rng)
    path = tmp_path / "corners.json"
    save_corners(path, cs)
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(path), "--model", "opencv8", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "opencv8" in text and "(chosen)" in text
    cam = raycam.load_camera(out / "camera.json")
    assert isinstance(cam, PinholeBrown) and (cam.width, cam.height) == (640, 480)
    assert abs(cam.fx - 500.0) < 1e-2
    meta = read_camera_file(out / "camera.json")[0]["metadata"]
    assert meta["image_size"] == [640, 480] and meta["chosen_model"] == "opencv8"
    cal = raycam.load_calibration(out / "camera.json")
    assert cal.units == "mm" and "opencv8" in cal.frame and len(cal.image_names) == 5 and cal.posed.all()
    assert np.allclose(cal.cam_from_target.t[2], poses.t[2], atol=1e-2)
    assert np.allclose(cal.pose(cal.image_names[2]).R, poses.R[2], atol=1e-4)
    report = json.loads((out / "report.json").read_text())
    assert report["success"] and report["model"] == "opencv8" and report["status"] == "OK"
    assert len(report["views"]) == 5 and report["views"][0]["camera_side"] == "-z"
    assert report["candidates"][0]["chosen"] and report["generated_by"].startswith("raycam ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corners.json", "res"]  # no temp folder left


def test_calibrate_corners_bad_arguments(tmp_path, capsys):
    assert main(["calibrate", "--model", "opencv8", "--out", str(tmp_path / "x")]) == 2
    assert "--model opencv8 needs --corners" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["calibrate", "--corners", str(bad), "--out", str(tmp_path / "y")]) == 2
    assert "raycam calibrate: error:" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def test_the_output_folder_is_self_contained_for_show(tmp_path, rng):
    """corners.json is written beside the camera and the report, so `raycam show` draws every
    figure from the folder alone, with residuals equal to the report's."""
    pytest.importorskip("matplotlib")
    from raycam.io.corners import load_corners
    from raycam.viz.calib_data import load_calibration_dir

    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 5, rng, noise_px=0.3)
    save_corners(tmp_path / "in.json", cs)
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "in.json"), "--model", "opencv8", "--out", str(out)]) == 0
    back = load_corners(out / "corners.json")
    assert [len(v) for v in back.views] == [len(v) for v in cs.views]
    data = load_calibration_dir(out)
    report = json.loads((out / "report.json").read_text())
    for v, rv in zip(data.views, report["views"]):
        assert v.pose is not None
        np.testing.assert_allclose(np.linalg.norm(v.residuals, axis=1), rv["errors_px"], rtol=1e-6, atol=1e-9)
    assert main(["show", "all", str(out)]) == 0
    assert report["ray_uncertainty"]["available"] and report["ray_uncertainty"]["sigma_px"] > 0.1
    for name in ("coverage", "residuals", "residuals-per-image", "poses", "uncertainty"):
        assert (out / f"{name}.png").stat().st_size > 10_000


@pytest.mark.parametrize("option", ["--corners", "--input"])
def test_calibrate_cli_missing_input_names_the_option(tmp_path, capsys, option):
    # was: "raycam calibrate: error: [Errno 2] No such file or directory: 'missing.json'"
    out = tmp_path / "out"
    assert main(["calibrate", option, str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"raycam calibrate: error: {option}: No such file or directory: {tmp_path / 'missing.json'}\n"
    assert not out.exists()


def test_calibrate_corners_says_what_it_starts(tmp_path, rng, capsys):
    # the corner route printed nothing until the end (minutes with model auto); one line on
    # stderr now says what it calibrates, and --quiet drops it
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 4, rng)
    save_corners(tmp_path / "c.json", cs)
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert re.fullmatch(rf"\[raycam calibrate\] +\d+\.\d s  4 views, {cs.n_corners} corners, 640x480: calibrating "
                        r"\(model opencv5\)", lines[0]), lines[0]
    # then a line per stage, each after the seconds elapsed (a fit of 1e6 corners was silent for 600 s)
    stages = [re.sub(r"^\[raycam calibrate\] +\d+\.\d s  ", "", ln) for ln in lines if ln.startswith("[raycam calibrate]")]
    for want in ("start: equidistant focal-length sweep", "start: Kannala-Brandt fit on 4 posed views",
                 "opencv5: fitting 9 parameters and 4 poses", "opencv5: training RMS", "ray uncertainty", "writing"):
        assert any(st.startswith(want) for st in stages), (want, stages)
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--quiet",
                 "--out", str(tmp_path / "b")]) == 0
    assert "[raycam calibrate]" not in capsys.readouterr().err


def test_calibrate_corners_replaces_its_own_spline_output(tmp_path, rng, capsys):
    # a spline camera.json keeps its table in camera.<hash>.npz; re-running the same command on
    # the same --out refused it ("holds files this command does not write (camera.<hash>.npz)")
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 4, rng)
    save_corners(tmp_path / "c.json", cs)
    out = tmp_path / "cal"
    out.mkdir()
    for name in ("camera.json", "camera.34f5f8c2310e.npz", "report.json", "corners.json", "poses.png"):
        (out / name).write_text("old")
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--quiet",
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["camera.json", "corners.json", "report.json"]
    (out / "notes.txt").write_text("mine")  # someone else's file is still refused
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--out", str(out)]) == 2
    assert "holds files this command does not write (notes.txt)" in capsys.readouterr().err


def test_calibrate_corners_announces_reading_a_large_file(tmp_path, rng, capsys, monkeypatch):
    # 1e6 corners are a 61 MB file read for 15 s before the first line; a large file is announced
    from raycam.cli import cmd_calibrate

    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 4, rng)
    save_corners(tmp_path / "c.json", cs)
    monkeypatch.setattr(cmd_calibrate, "READ_NOTE_BYTES", 1000)
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--out", str(tmp_path / "a")]) == 0
    first = capsys.readouterr().err.splitlines()[0]
    assert re.fullmatch(r"\[raycam calibrate\] +\d+\.\d s  reading .*c\.json \(\d+ MB\)", first), first



def test_a_noncentral_choice_reports_its_lines_uncertainty(rng):
    """A non-central camera (auto's choice on BabelCalib plane) has a line per pixel: report.json's
    ray_uncertainty holds the direction's and the position's sigma at the corners' depth, the
    frame's rigid motion removed (this was an AttributeError traceback of raycam calibrate
    --corners, then 'not available')."""
    from raycam.cli.cmd_calibrate import _ray_uncertainty

    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 24, rng, noise_px=0.2)  # more coordinates than its 1008 intrinsics
    cal = raycam.calibrate_corners(cs, model="spline-noncentral")
    entry = _ray_uncertainty(cal, cs)
    assert entry["available"] is True, entry.get("reason")
    assert entry["model"] == "spline-noncentral" and 0.15 < entry["sigma_px"] < 0.25
    sig = np.array(entry["sigma_deg"], float)
    pos = np.array(entry["position_sigma"], float)
    frame = np.array(entry["position_sigma_camera_frame"], float)
    assert sig.shape == pos.shape == frame.shape and np.isfinite(pos).any()
    assert np.nanmedian(pos) < np.nanmedian(frame)  # the frame's rigid motion removed
    assert entry["reference_depth"] > 0 and "position_sigma" in entry["method"]
    json.dumps(entry)


def test_the_ray_uncertainty_leaves_out_the_rejected_corners(tmp_path):
    """report.json's ray uncertainty estimates the noise from the corners the fit kept: with 3 %
    of the corners shifted 15 px (CORNERS_REJECTED) its sigma_px is the clean noise (it was
    2.18 px for 0.2 px, every ray's sigma ~11x too large)."""
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    rng = np.random.default_rng(4)
    cs, _ = simulate_corner_views(truth, 12, rng, noise_px=0.2)
    pixels = []
    for v in cs.views:
        q = v.pixels.copy()
        bad = rng.choice(len(q), max(1, round(0.03 * len(q))), replace=False)
        q[bad] += 15.0 * np.array([0.6, 0.8])
        pixels.append(np.clip(q, 0.0, [639.0, 479.0]))
    path = tmp_path / "corners.json"
    save_corners(path, type(cs).from_arrays(pixels, [v.points for v in cs.views], cs.image_size))
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(path), "--model", "opencv5", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert "CORNERS_REJECTED" in report["warnings"]
    assert report["ray_uncertainty"]["available"]
    assert 0.15 < report["ray_uncertainty"]["sigma_px"] < 0.3
