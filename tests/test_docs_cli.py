"""What a new user met doing what README.md and docs/ say, with the obvious mistakes: each is
one line naming the problem (exit status 2), or the output the docs promise."""

from __future__ import annotations

import json

import numpy as np
import pytest

from raycam.cli import main


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_convert_corners_missing_file_is_named_before_the_image_size(tmp_path, capsys):
    # it said "nope.mat (matlab format) does not record the image size: give --image-size WxH"
    err = _error(capsys, ["convert-corners", str(tmp_path / "nope.mat"), "--out", str(tmp_path / "c.json")])
    assert err.startswith("raycam convert-corners: error: FILE: No such file") and "nope.mat" in err
    assert "image-size" not in err and not (tmp_path / "c.json").exists()


def test_convert_corners_help_describes_every_option(capsys):
    with pytest.raises(SystemExit):
        main(["convert-corners", "--help"])
    out = capsys.readouterr().out
    for text in ("the raycam corners file to write", "image size in pixels", "default: from the file name"):
        assert text in out


@pytest.fixture
def per_pixel_folder(tmp_path):
    """A folder as `raycam calibrate` (per-pixel route) writes: camera_<model>.json, no camera.json."""
    from raycam.models import PinholeBrown

    folder = tmp_path / "raycam-calibration"
    folder.mkdir()
    cam = PinholeBrown(64, 48, 50, 50, 31.5, 23.5).to_generic(step=8)
    cam.save(str(folder / "camera_central.json"))
    (folder / "report.json").write_text(json.dumps({"models": {"central": {}}}))
    return folder


@pytest.mark.parametrize("argv", [["export", "{d}", "--format", "opencv", "--out", "{d}/../x.yaml"],
                                  ["undistort", "{d}", "{d}/report.json", "--out", "{d}/../u"],
                                  ["classify", "--camera", "{d}", "--noise", "0.1"]])
def test_a_per_pixel_folder_names_its_camera_files(per_pixel_folder, capsys, argv):
    # it said "no camera file raycam-calibration/camera.json"
    err = _error(capsys, [a.format(d=per_pixel_folder) for a in argv])
    assert "holds no camera.json but camera_central.json: name one of them" in err


@pytest.mark.parametrize("name", ["report.json", "corners.json"])
def test_a_json_that_is_not_a_camera_says_so(tmp_path, capsys, name):
    # it said "format_version must be a positive integer, got None"
    path = tmp_path / name
    path.write_text(json.dumps({"format": "raycam-corners"} if name == "corners.json" else {"models": {}}))
    err = _error(capsys, ["export", str(path), "--format", "opencv", "--out", str(tmp_path / "x.yaml")])
    assert f"{path} is not a raycam camera file (it has no format_version" in err


def test_show_view_goes_with_residuals_only(tmp_path, capsys):
    # it was ignored: --view with residuals-per-image drew every image
    err = _error(capsys, ["show", "residuals-per-image", str(tmp_path), "--view", "Image1.tif"])
    assert "--view draws one image's residuals: use it with 'residuals', not 'residuals-per-image'" in err


def test_real_data_not_found_names_root(tmp_path, capsys):
    err = _error(capsys, ["calibrate-dataset", "mei", "--root", str(tmp_path / "absent"), "--out", str(tmp_path / "o")])
    assert "real data not found" in err and "--root DIR" in err and "RAYCAM_REAL_DATA" in err


def test_undistort_one_image_says_image(tmp_path, capsys):
    import cv2

    from raycam.models import PinholeBrown

    PinholeBrown(64, 48, 50, 50, 31.5, 23.5, dist=(-0.1, 0, 0, 0, 0)).to_generic(step=4).save(str(tmp_path / "cam.json"))
    cv2.imwrite(str(tmp_path / "a.png"), (np.arange(48 * 64) % 256).astype(np.uint8).reshape(48, 64))
    assert main(["undistort", str(tmp_path / "cam.json"), str(tmp_path / "a.png"), "--out", str(tmp_path / "u")]) == 0
    assert f"1 image -> {tmp_path / 'u'}/ (pinhole, 64x48)" in capsys.readouterr().out
    assert (tmp_path / "u" / "a.png").is_file()


@pytest.mark.parametrize("command", ["calibrate", "classify"])
def test_help_lists_every_device_unbroken(capsys, command):
    # README: "`raycam calibrate --help` lists the devices"; it said only "see raycam.sim.DEVICES"
    from raycam.sim import DEVICES

    with pytest.raises(SystemExit):
        main([command, "--help"])
    words = capsys.readouterr().out.replace(",", " ").split()
    assert all(name in words for name in DEVICES), [n for n in DEVICES if n not in words]


def test_show_out_with_an_unknown_suffix_fails_before_the_work(tmp_path, capsys):
    # it was matplotlib's "Format 'bmpx' is not supported", after the figure was drawn
    err = _error(capsys, ["show", "coverage", str(tmp_path / "absent"), "--out", str(tmp_path / "x.bmpx")])
    assert "--out" in err and "the suffix names no figure format; one of" in err and "png" in err


@pytest.mark.parametrize("extra, named", [(["--images", "5"], "--images"), (["--step", "8", "--seed", "1"], "--step, --seed")])
def test_corners_with_simulation_options_is_an_error(tmp_path, capsys, extra, named):
    # `raycam calibrate --corners c.json --images 5` calibrated the corners and ignored --images
    corners = tmp_path / "c.json"
    corners.write_text("{}")
    err = _error(capsys, ["calibrate", "--corners", str(corners), *extra, "--out", str(tmp_path / "o")])
    assert f"--corners conflicts with {named}: those describe a simulation" in err


def test_board_with_simulation_options_is_an_error(tmp_path, capsys):
    err = _error(capsys, ["calibrate", "--images", str(tmp_path / "a.png"), "--board", "chessboard:9x6:25mm",
                          "--noise-px", "0.3", "--out", str(tmp_path / "o")])
    assert "--board conflicts with --noise-px: those describe a simulation" in err


def test_reproduce_tables_print_whole_headers_and_cells():
    # `raycam reproduce overlap` printed "pixels seen" for "pixels seen >= 3 times" and
    # "ray angle median / p9": headers were cut to the column width
    from raycam.experiments.common import text_table

    text = text_table(["device", "pixels seen >= 3 times", "x"], [["seed-hyperbolic-mirror", "8 %", None]], [4, 12, 3])
    head, row = text.splitlines()
    assert "pixels seen >= 3 times  x" in head and row.startswith("seed-hyperbolic-mirror  8 %")
    assert head.index("pixels") == row.index("8 %")        # the columns still line up


def test_corners_with_per_pixel_options_is_an_error(tmp_path, capsys):
    corners = tmp_path / "c.json"
    corners.write_text("{}")
    err = _error(capsys, ["calibrate", "--corners", str(corners), "--side", "+z", "--threads", "2", "--out", str(tmp_path / "o")])
    assert "--corners conflicts with --side, --threads: options of the per-pixel route" in err


def test_a_bad_manifest_value_names_the_manifest_and_the_job(tmp_path, capsys):
    # it said only "FleetJob: device must be one of ..."
    manifest = tmp_path / "cameras.csv"
    manifest.write_text("camera_id,device\ncam1,pinhole\ncam2,nosuch\n")
    err = _error(capsys, ["calibrate-fleet", str(manifest), "--out", str(tmp_path / "r")])
    assert f"load_manifest: {manifest}: job 1: FleetJob: device must be one of" in err and "'nosuch'" in err


def test_python_m_raycam_records_the_command_as_raycam(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    import raycam
    from raycam.models import PinholeBrown

    PinholeBrown(64, 48, 50, 50, 31.5, 23.5).save(str(tmp_path / "cam.json"))
    # the raycam under test: the checkout's src, or the installed package in CI
    env = {**os.environ, "PYTHONPATH": str(Path(raycam.__file__).resolve().parents[1])}
    subprocess.run([sys.executable, "-m", "raycam", "export", "cam.json", "--format", "opencv", "--out", "cam.yaml"],
                   cwd=tmp_path, env=env, check=True, capture_output=True)
    header = next(ln for ln in (tmp_path / "cam.yaml").read_text().splitlines() if "generated by raycam" in ln)
    assert ": raycam export cam.json --format opencv --out cam.yaml" in header and "__main__" not in header
