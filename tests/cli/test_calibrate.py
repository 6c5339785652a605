import importlib.util
import json

import numpy as np
import pytest

import raycam
from raycam.cli import main
from raycam.models import GenericCamera


def test_calibrate_default_device_writes_everything(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["calibrate", "--images", "8", "--step", "8", "--model", "central", "--out", str(out), "--quiet"]) == 0
    cap = capsys.readouterr()
    text = cap.out
    assert "fisheye (C)" in text and "RMS (%)" in text and "ground truth" in text
    report = json.loads((out / "report.json").read_text())
    entry = report["models"]["central"]
    assert entry["success"] and entry["rms_percent"] < 1.0
    assert entry["errors_vs_truth"]["ray_angle_deg"]["median"] < 2.0
    assert report["generated_by"].startswith("raycam ")
    if importlib.util.find_spec("matplotlib") is not None:
        assert (out / "coverage.png").stat().st_size > 1000
    else:  # the plot extra is not installed: the figure is skipped with a note, the rest written
        assert not (out / "coverage.png").exists() and "coverage.png skipped" in cap.err
    cam = GenericCamera.load(str(out / "camera_central.json"))
    assert cam.kind == "central"
    assert not list(out.glob("*.tmp*"))
    # the calibration block: the gauge frame and every image's pose, the reference image's the identity
    cal = raycam.load_calibration(out / "camera_central.json")
    ref = entry["reference_image"]
    assert f"object frame of calibration image {ref}" in cal.frame and cal.image_names == tuple(f"image{j}" for j in range(8))
    assert cal.posed.sum() == entry["images"]
    np.testing.assert_allclose(cal.cam_from_target.R[ref], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(cal.cam_from_target.t[ref], 0.0, atol=1e-12)


def test_calibrate_bad_arguments(tmp_path, capsys):
    assert main(["calibrate", "--images", "2", "--out", str(tmp_path)]) == 2
    assert "--images must be from 4 to 1000" in capsys.readouterr().err
    assert main(["calibrate", "--device", "nope", "--out", str(tmp_path)]) == 2
    assert "pinhole" in capsys.readouterr().err  # the error lists the device names


def test_calibrate_default_auto_prints_the_model_selection_and_the_choice(tmp_path, capsys):
    out = tmp_path / "both"
    assert main(["calibrate", "--images", "8", "--step", "8", "--out", str(out), "--quiet", "--no-figure"]) == 0
    text = capsys.readouterr().out
    assert "fisheye (C)" in text and "fisheye (NC)" in text
    # the selection follows the two Table 3 rows
    assert text.index("fisheye (NC)") < text.index("Model selection") < text.index("ground truth")
    assert "RMS held-out" in text and "BIC" in text and "selected: by prediction" in text
    sel = json.loads((out / "report.json").read_text())["model_selection"]
    assert sel["success"] and sel["by_prediction"] in ("central", "noncentral")
    for model in ("central", "noncentral"):
        assert sel[model]["holdout_rms"] > 0 and sel[model]["n_params"] > 0
    # the simulated fisheye is central: held-out prediction and BIC say so
    assert sel["by_prediction"] == "central" and sel["by_bic"] == "central"
    assert sel["holdout_observations"] > 0
    # model auto (the default) chose central, said why, and both cameras are written
    report = json.loads((out / "report.json").read_text())
    assert report["chosen_model"] == sel["chosen"] == "central" and report["camera"] == "camera_central.json"
    assert sel["reason"].startswith("central: it predicts better") and "rule" in sel
    assert f"chosen: {sel['reason']}" in text
    assert (out / "camera_central.json").exists() and (out / "camera_noncentral.json").exists()


def test_calibrate_single_model_has_no_selection(tmp_path, capsys):
    out = tmp_path / "one"
    assert main(["calibrate", "--images", "6", "--step", "10", "--model", "central", "--out", str(out), "--quiet",
                 "--no-figure"]) == 0
    assert "Model selection" not in capsys.readouterr().out
    assert "model_selection" not in json.loads((out / "report.json").read_text())


def test_calibrate_simulated_rig_uses_the_per_camera_start(tmp_path):
    out = tmp_path / "rig"
    assert main(["calibrate", "--device", "stereo-rig", "--images", "6", "--step", "8", "--model", "noncentral",
                 "--noise-px", "0.2", "--out", str(out), "--quiet", "--no-figure"]) == 0
    rep = json.loads((out / "report.json").read_text())
    nc = rep["models"]["noncentral"]
    assert nc["success"] and "rig of 2 cameras" in nc["diagnosis"]
    assert len(nc["pose_sigma_deg"]) == 6 and max(nc["pose_sigma_deg"]) < 1.0
    cal = raycam.load_calibration(out / "camera_noncentral.json")
    assert cal.rig_cameras == (0, 1) and "rig frame" in cal.frame
    np.testing.assert_allclose(cal.cam_from_rig.R[0], np.eye(3), atol=1e-12)  # camera 0 defines the rig frame
    np.testing.assert_allclose(cal.cam_from_rig.t[0], 0.0, atol=1e-12)
    assert np.isfinite(cal.cam_from_rig.t[1]).all() and np.linalg.norm(cal.cam_from_rig.t[1]) > 1e-3


def test_calibrate_unsavable_session_fails_cleanly_and_atomically(tmp_path, capsys):
    # issue 12: this session used to exit 2 writing NaN, after half the folder was written; then
    # it wrote a folder holding only report.json (a folder that looks like a result, replacing an
    # earlier one): a failed run now writes nothing and leaves an existing --out as it was
    out = tmp_path / "res"
    argv = ["calibrate", "--device", "hyperbolic-mirror-misaligned", "--images", "6", "--step", "16", "--seed",
            "1", "--out", str(out), "--quiet", "--no-figure"]
    assert main(argv) == 1
    text = capsys.readouterr().out
    assert "failed: TOO_FEW_POINTS" in text and "calibration failed: nothing written" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no folder, no temporary left
    out.mkdir()
    (out / "report.json").write_text('{"earlier": true}')
    assert main(argv) == 1
    assert "left as it was" in capsys.readouterr().out
    assert json.loads((out / "report.json").read_text()) == {"earlier": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_calibrate_refuses_an_out_folder_it_does_not_own(tmp_path, capsys):
    mine = tmp_path / "data"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    assert main(["calibrate", "--images", "4", "--step", "16", "--out", str(mine), "--quiet", "--no-figure"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds files this command does not write (notes.txt)" in err[0]
    assert (mine / "notes.txt").read_text() == "keep me"
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["calibrate", "--out", str(f / "sub"), "--quiet"]) == 2
    assert "which is not a folder" in capsys.readouterr().err
    assert main(["calibrate", "--out", str(f), "--quiet"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_calibrate_replaces_its_own_previous_folder(tmp_path):
    out = tmp_path / "res"
    args = ["calibrate", "--images", "6", "--step", "10", "--model", "central", "--out", str(out), "--quiet",
            "--no-figure"]
    assert main(args) == 0
    assert main(args + ["--seed", "3"]) == 0
    assert json.loads((out / "report.json").read_text())["input"]["seed"] == 3
    assert len(list(out.glob("camera_central*.npz"))) == 1  # the previous run's sidecar went with its folder


def test_without_matplotlib_the_figure_is_skipped_not_failed(tmp_path, capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("No module named 'matplotlib'")
        return real_import(name, *args, **kwargs)

    import sys
    for mod in [m for m in sys.modules if m.startswith("raycam.viz")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    out = tmp_path / "nofig"
    assert main(["calibrate", "--images", "6", "--step", "10", "--model", "central", "--out", str(out), "--quiet"]) == 0
    assert "coverage.png skipped" in capsys.readouterr().err
    assert (out / "report.json").exists() and (out / "camera_central.json").exists()
    assert not (out / "coverage.png").exists()


def test_pushbroom_writes_valid_json_and_every_file(tmp_path, capsys):
    # the pushbroom used to die writing NaN after the first camera file
    out = tmp_path / "pb"
    rc = main(["calibrate", "--device", "pushbroom", "--images", "10", "--step", "8", "--out", str(out), "--quiet",
               "--no-figure"])
    assert rc in (0, 1)
    if rc == 1:  # a failed run writes nothing
        assert not out.exists() and not list(tmp_path.iterdir())
        return

    def strict(text):
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))

    report = strict((out / "report.json").read_text())
    for model, entry in report["models"].items():
        if entry["success"]:  # usable: a finite RMS
            assert entry["rms"] is not None and entry["rms"] >= 0, model
        cam_file = out / f"camera_{model}.json"
        assert entry["success"] == cam_file.exists(), model  # success means saved and usable
        if cam_file.exists():
            strict(cam_file.read_text())
    assert not [p for p in out.iterdir() if ".tmp" in p.name]
