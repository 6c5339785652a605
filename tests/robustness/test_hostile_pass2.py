"""A hostile user's second pass (w-hostile, session 9): each case failed before its fix.

Inputs that are not regular files (a named pipe, ``/dev/zero``) hung every reader; an empty
view name was refused only by ``save_calibration`` after the whole calibration; Ctrl-C printed
a traceback from wherever the work was.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

import raycam
from raycam._validate import read_input_file
from raycam.cli import main
from raycam.io.corners import corners_to_dict, load_corners
from raycam.models import PinholeBrown
from raycam.sim.corner_views import simulate_corner_views

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="named pipes and /dev/zero")


def run(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def corners():
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 6, np.random.default_rng(3), noise_px=0.2)
    return cs


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "pipe.json"
    os.mkfifo(path)  # opening it for reading blocks until a writer comes: the hang
    return path


# ------------------------------------------------------------------ pipes and devices

@posix_only
@pytest.mark.parametrize("reader", [
    raycam.load_corners, raycam.load_camera, raycam.load_correspondences, raycam.load_calibration,
])
def test_readers_refuse_a_pipe_instead_of_hanging(fifo, reader):
    with pytest.raises(OSError, match=r"not a regular file \(a pipe, a socket or a device\)") as info:
        reader(fifo)
    assert info.value.filename == str(fifo)


@posix_only
def test_a_device_is_refused_before_reading_it_forever():
    with pytest.raises(OSError, match=r"load_corners: not a regular file"):
        load_corners("/dev/zero")


def test_read_input_file(tmp_path):
    (tmp_path / "f").write_bytes(b"abc")
    assert read_input_file("f", tmp_path / "f") == b"abc"
    with pytest.raises(ValueError, match=r"f: .* is 3 bytes, more than the 2"):
        read_input_file("f", tmp_path / "f", max_bytes=2)
    with pytest.raises(IsADirectoryError):
        read_input_file("f", tmp_path)
    with pytest.raises(FileNotFoundError):
        read_input_file("f", tmp_path / "none")


@posix_only
@pytest.mark.parametrize("argv, option", [
    (["calibrate", "--corners", "{p}", "--out", "{o}"], "--corners: load_corners"),
    (["calibrate", "--input", "{p}", "--out", "{o}"], "--input: load_correspondences"),
    (["calibrate-fleet", "{p}", "--out", "{o}"], "MANIFEST: load_manifest"),
    (["export", "{p}", "--format", "opencv", "--out", "{o}.yaml"], "no camera file"),  # was already so
])
def test_cli_names_the_pipe_and_exits_2(tmp_path, fifo, capsys, argv, option):
    pytest.importorskip("dask") if argv[0] == "calibrate-fleet" else None
    out = tmp_path / "out"
    argv = [a.format(p=fifo, o=out) for a in argv]
    assert run(argv) == 2
    err = capsys.readouterr().err
    assert option in err and str(fifo) in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.json"]


@posix_only
def test_convert_corners_refuses_a_pipe_as_the_target_description(tmp_path, fifo, capsys):
    orpc = tmp_path / "a.orpc"
    orpc.write_text("x\n")
    assert run(["convert-corners", str(orpc), "--dsc", str(fifo), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert "--dsc: import_corners: not a regular file" in err and not (tmp_path / "c.json").exists()


# ------------------------------------------------------------------ view names

@pytest.mark.parametrize("name, words", [("", "got 0 characters"), ("x" * 4097, "got 4097 characters"),
                                         (7, "got int")])
def test_a_view_name_no_calibration_file_can_record_is_refused_on_loading(tmp_path, corners, name, words):
    doc = corners_to_dict(corners)
    doc["views"][1]["name"] = name
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=rf"load_corners: views\[1\]\.name must be a non-empty string of at most "
                                         rf"4096 characters, {words}"):
        load_corners(path)


def test_an_empty_view_name_is_refused_by_the_api_before_any_work(corners):
    px = [v.pixels for v in corners.views]
    pts = [v.points for v in corners.views]
    with pytest.raises(ValueError, match="CornerView: name must be a non-empty string"):
        raycam.CornerSet.from_arrays(px, pts, corners.image_size, names=["a", "", "c", "d", "e", "f"])


def test_the_longest_view_name_still_calibrates_and_saves(tmp_path, corners):
    doc = corners_to_dict(corners)
    doc["views"][0]["name"] = "v" * 4096
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    assert run(["calibrate", "--corners", str(path), "--model", "opencv5", "--out", str(tmp_path / "o"),
                "--quiet"]) == 0
    assert raycam.load_calibration(tmp_path / "o" / "camera.json").image_names[0] == "v" * 4096


# ------------------------------------------------------------------ Ctrl-C

def test_ctrl_c_is_one_line_exit_130_and_leaves_no_folder(tmp_path, corners, capsys, monkeypatch):
    """Interrupted inside the work (here: while saving the camera, the folder half made):
    one line on stderr, status 130, no --out and no temporary beside it."""
    from raycam.io import calibration_file

    def interrupt(*a, **k):
        raise KeyboardInterrupt

    path = tmp_path / "c.json"
    raycam.save_corners(path, corners)
    monkeypatch.setattr(calibration_file, "save_calibration", interrupt)
    assert run(["calibrate", "--corners", str(path), "--model", "opencv5", "--out", str(tmp_path / "o")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("raycam calibrate: interrupted;") and "Traceback" not in "".join(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json"]
