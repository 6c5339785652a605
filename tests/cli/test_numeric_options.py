"""Numeric options of every command: negative, zero, NaN, huge and '-'-leading values are one
line naming the option and the accepted form, exit status 2, never a traceback."""

import numpy as np
import pytest

from raycam.cli import build_parser, main
from raycam.models import PinholeBrown


@pytest.fixture()
def inputs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may land in the checkout
    PinholeBrown(64, 48, 50.0, 50.0, 31.5, 23.5).save(tmp_path / "cam.json")
    cv2 = pytest.importorskip("cv2")
    cv2.imwrite(str(tmp_path / "img.png"), np.zeros((48, 64, 3), np.uint8))
    (tmp_path / "a.mat").write_bytes(b"")  # the size is checked before the file is read
    return tmp_path


UNDISTORT = ["undistort", "cam.json", "img.png", "--out", "ud"]


@pytest.mark.parametrize("argv, expected", [
    # the previous session's report: argparse's bare "expected one argument"
    (UNDISTORT + ["--size", "-5x10"], "--size must be (width, height), two positive integers up to 16384, "
                                      "written WxH (e.g. 1280x720; cubemap: the face size S or SxS), got '-5x10'"),
    (UNDISTORT + ["--size", "0x10"], "--size must be (width, height)"),
    (UNDISTORT + ["--size", "10x-5"], "got '10x-5'"),
    (UNDISTORT + ["--size", "nanxnan"], "got 'nanxnan'"),
    (UNDISTORT + ["--size", "99999x100"], "up to 16384"),
    (UNDISTORT + ["--size", "1e3x5"], "got '1e3x5'"),
    (UNDISTORT + ["--size", "10x10x10"], "--size must be (width, height)"),
    (UNDISTORT + ["--size", "\u00b2x4"], "--size must be (width, height)"),
    (UNDISTORT + ["--fov", "-inf"], "--fov must be one or two angles in degrees in (0, 360]"),
    (UNDISTORT + ["--fov", "-10", "20"], "got -10 20"),
    (UNDISTORT + ["--fov", "nan"], "got nan"),
    (UNDISTORT + ["--fov", "0"], "--fov must be"),
    (UNDISTORT + ["--fov", "400"], "--fov must be"),
    (UNDISTORT + ["--fov", "10", "20", "30"], "--fov must be"),
    (["calibrate", "--step", "99999999999999999999", "--out", "o"], "--step must be >= 1 and at most 1024"),
    (["calibrate", "--step", "-1e3", "--out", "o"], "argument --step: invalid int value: '-1e3'"),
    (["calibrate", "--threads", "99999999999999999999", "--out", "o"], "--threads must be a positive integer up to"),
    (["calibrate", "--noise-px", "-inf", "--out", "o"], "--noise-px must be non-negative"),
    (["calibrate", "--noise-px", "1e400", "--out", "o"], "pixel_noise_px must be finite and non-negative"),
    (["classify", "--device", "pinhole", "--step", "99999999999999999999"], "--step must be a positive integer up to 1024"),
    (["classify", "--device", "pinhole", "--noise", "-inf"], "--noise must be a positive number"),
    (["classify", "--device", "pinhole", "--distance", "-inf"], "distance must be finite and positive"),
    (["demo", "--noise-px", "-inf"], "--noise-px must be non-negative and finite"),
    (["demo", "--points", "99999999999999999999"], "--points must be positive and at most"),
    (["export", "cam.json", "--format", "opencv", "--out", "e.yaml", "--warn-rms-px", "-inf"], "warn_rms_px must be finite"),
    (["convert-corners", "a.mat", "--out", "c.json", "--image-size", "-5x10"],
     "--image-size must be WxH (two positive integers up to 2^20, e.g. 1280x1024), got '-5x10'"),
    (["convert-corners", "a.mat", "--out", "c.json", "--image-size", "99999999x10"], "got '99999999x10'"),
    (["calibrate-dataset", "bouguet-mono", "--step", "99999999999999999999"], "--step must be >= 1 and at most 1024"),
])
def test_bad_numbers_are_one_line_naming_the_option(inputs, capsys, argv, expected):
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err and "expected one argument" not in err
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"raycam {argv[0]}: error: ")
    assert not (inputs / "ud").exists() and not (inputs / "o").exists()


def test_dash_values_are_values_but_options_stay_options(capsys):
    """``--opt -x`` is the option's value unless ``-x`` is an option (or its abbreviation);
    a negative number argparse reads itself is untouched."""
    p = build_parser()
    a = p.parse_args(["undistort", "c.json", "i.png", "--out", "d", "--size", "-5x10", "--fov", "-10", "20"])
    assert a.size == "-5x10" and a.fov == [-10.0, 20.0]
    a = p.parse_args(["calibrate", "--out", "-odd-name", "--noise-px", "-1e-3"])
    assert a.out == "-odd-name" and a.noise_px == -1e-3
    with pytest.raises(SystemExit):
        p.parse_args(["undistort", "c.json", "i.png", "--out", "d", "--size", "--fov", "3"])
    assert "argument --size: expected one argument" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        p.parse_args(["calibrate", "--corners", "--mod", "auto"])  # an abbreviation is an option
    assert "--corners: expected one argument" in capsys.readouterr().err


def test_a_glob_skips_what_is_not_a_regular_file(tmp_path):
    """A named pipe matched by a glob would block the image reader: globs list regular files only."""
    import os

    from raycam.cli.cmd_detect import _expand

    (tmp_path / "a.png").write_bytes(b"x")
    os.mkfifo(tmp_path / "b.png")
    (tmp_path / "c.png").mkdir()
    assert [p.name for p in _expand([str(tmp_path / "*.png")])] == ["a.png"]
    with pytest.raises(ValueError, match="no image matches"):
        _expand([str(tmp_path / "[bc].png")])
