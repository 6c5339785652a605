"""``raycam calibrate --corners FILE``: camera.json + report.json, atomically."""

import json

import numpy as np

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
    assert meta["image_size"] == [640, 480] and len(meta["cam_from_target"]) == 5
    assert np.allclose(meta["cam_from_target"][2]["t"], poses.t[2], atol=1e-2)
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
