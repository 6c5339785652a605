import json

from raycam.cli import main
from raycam.models import GenericCamera


def test_calibrate_default_device_writes_everything(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["calibrate", "--images", "8", "--step", "8", "--model", "central", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "fisheye (C)" in text and "RMS (%)" in text and "ground truth" in text
    report = json.loads((out / "report.json").read_text())
    entry = report["models"]["central"]
    assert entry["success"] and entry["rms_percent"] < 1.0
    assert entry["errors_vs_truth"]["ray_angle_deg"]["median"] < 2.0
    assert report["generated_by"].startswith("raycam ")
    assert (out / "coverage.png").stat().st_size > 1000
    cam = GenericCamera.load(str(out / "camera_central.json"))
    assert cam.kind == "central"
    assert not list(out.glob("*.tmp*"))


def test_calibrate_bad_arguments(tmp_path, capsys):
    assert main(["calibrate", "--images", "2", "--out", str(tmp_path)]) == 2
    assert "--images must be >= 3" in capsys.readouterr().err
    assert main(["calibrate", "--device", "nope", "--out", str(tmp_path)]) == 2
    assert "pinhole" in capsys.readouterr().err  # the error lists the device names
