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
    (["export", "{p}", "--format", "opencv", "--out", "{o}.yaml"], "CAMERA: read_camera_file: not a regular file"),  # was "no camera file"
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
    assert "--dsc: load_orpc: not a regular file" in err and not (tmp_path / "c.json").exists()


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


@pytest.mark.parametrize("what, value", [("points", 1e300), ("points", -2e12), ("pixels", 1e13)])
def test_coordinates_beyond_any_unit_are_refused_before_any_work(tmp_path, corners, capsys, what, value):
    """1e300 mm overflowed in the linear start and came back as TOO_SPARSE, the wrong cause."""
    doc = corners_to_dict(corners)
    doc["views"][2][what][0][0] = value
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=rf"{what} of view .* must be at most 1e\+12 in magnitude, got"):
        load_corners(path)
    assert run(["calibrate", "--corners", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "at most 1e+12 in magnitude" in capsys.readouterr().err and not (tmp_path / "o").exists()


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


# ------------------------------------------------------------------ image files

def _board_images(folder, names, size=(320, 240)):
    cv2 = pytest.importorskip("cv2")
    from raycam.capture.boards import parse_board
    from raycam.sim.board_images import board_homography, render_board

    b = parse_board("chessboard:9x6:25mm")
    folder.mkdir(exist_ok=True)
    paths = []
    for name, tilt in zip(names, (0.0, 20.0, 30.0, -30.0, -20.0, 40.0)):
        img, _ = render_board(b, board_homography(b, size[0], size[1], tilt_deg=tilt), size[0], size[1], supersample=2)
        ok, buf = cv2.imencode(".png", img)
        path = os.path.join(os.fsencode(folder), os.fsencode(name))  # bytes: a name that is not UTF-8 too
        with open(path, "wb") as fh:
            fh.write(buf.tobytes())
        paths.append(os.fsdecode(path))
    return b.spec, paths


def test_two_images_of_one_name_are_refused_before_any_work(tmp_path, capsys):
    spec, a = _board_images(tmp_path / "a", ["x.png"])
    _, b = _board_images(tmp_path / "b", ["x.png"])
    assert run(["detect", "--board", spec, a[0], b[0], "--out", str(tmp_path / "c.json"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"IMAGE: {a[0]} and {b[0]} have the same file name 'x.png'" in err and not (tmp_path / "c.json").exists()


def test_undistort_no_longer_writes_one_image_over_another(tmp_path, corners, capsys):
    """Two images of one name from two folders: one output file was written over the other
    and "2 images" reported."""
    cam = PinholeBrown(320, 240, 250.0, 250.0, 160.0, 120.0)
    cam.save(str(tmp_path / "cam.json"))
    _, a = _board_images(tmp_path / "a", ["x.png"])
    _, b = _board_images(tmp_path / "b", ["x.png"])
    assert run(["undistort", str(tmp_path / "cam.json"), a[0], b[0], "--out", str(tmp_path / "u")]) == 2
    assert "have the same file name 'x.png'" in capsys.readouterr().err and not (tmp_path / "u").exists()


def test_the_same_image_named_twice_is_used_once(tmp_path, capsys):
    spec, paths = _board_images(tmp_path / "a", ["s0.png", "s1.png"])
    out = tmp_path / "c.json"
    assert run(["detect", "--board", spec, paths[0], str(tmp_path / "a" / "*.png"), "--out", str(out), "--quiet"]) == 0
    assert [v.name for v in load_corners(out).views] == ["s0.png", "s1.png"]


def test_image_names_that_are_not_utf8_do_not_crash_detect_or_undistort(tmp_path):
    """A Latin-1 file name (b'caf\\xe9.png') made OpenCV's imread and haveImageReader crash
    the process with a segmentation fault; run in a child process so a crash fails this test,
    with a strict output encoding (printing the name was an error too)."""
    import subprocess

    pytest.importorskip("cv2")
    spec, paths = _board_images(tmp_path / "im", [b"caf\xe9.png".decode("utf-8", "surrogateescape"),
                                                  "b.png", "c.png", "d.png"])
    cam = PinholeBrown(320, 240, 250.0, 250.0, 160.0, 120.0)
    cam.save(str(tmp_path / "cam.json"))
    src = os.path.dirname(os.path.dirname(raycam.__file__))
    env = dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONIOENCODING="utf-8")
    glob = str(tmp_path / "im" / "*.png")
    stdout = []
    for argv in (["detect", "--board", spec, glob, "--out", "c.json"],
                 ["undistort", str(tmp_path / "cam.json"), glob, "--out", "u"]):
        p = subprocess.run([sys.executable, "-m", "raycam", *argv], cwd=tmp_path, env=env, capture_output=True,
                           timeout=300)
        assert p.returncode == 0, p.stderr.decode(errors="replace")[-500:]
        stdout.append(p.stdout)
    assert b"caf\\udce9.png: 54 corners" in stdout[0]  # printed as an escape
    names = [v.name for v in load_corners(tmp_path / "c.json").views]
    assert b"caf\xe9.png".decode("utf-8", "surrogateescape") in names and len(names) == 4
    assert b"caf\xe9.png" in os.listdir(os.fsencode(tmp_path / "u"))


def test_opencv_files_of_names_that_are_not_utf8_do_not_crash(tmp_path):
    """``export --out`` a name that is not UTF-8 crashed in cv2's writeComment (the header line
    quotes the command line); reading such a YAML (undistort's CAMERA, import_camera) or an
    OpenCV corners XML (convert-corners) crashed in cv2.FileStorage. In a child process."""
    import subprocess

    pytest.importorskip("cv2")
    cam = PinholeBrown(320, 240, 250.0, 250.0, 160.0, 120.0, dist=(-0.1, 0.01, 0.0, 0.0, 0.0))
    cam.save(str(tmp_path / "cam.json"))
    name = b"cam\xe9.yaml".decode("utf-8", "surrogateescape")
    src = os.path.dirname(os.path.dirname(raycam.__file__))
    env = dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = f"""
import sys
from raycam.cli import main
from raycam.io.export import import_camera
assert main(["export", "cam.json", "--format", "opencv", "--out", {name!r}]) == 0
back = import_camera({name!r})
print(back.fx, back.dist[0])
from raycam.io.corner_formats import load_opencv_corners
try:
    load_opencv_corners({name!r})
except ValueError as exc:
    print(exc)
"""
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, timeout=300)
    assert p.returncode == 0, p.stderr.decode(errors="replace")[-800:]
    lines = p.stdout.decode(errors="replace").splitlines()
    fx, k1 = map(float, lines[-2].split())  # after export's own line
    assert abs(fx - 250.0) < 1e-6 and abs(k1 + 0.1) < 1e-6
    assert "load_opencv_corners: cam\\udce9.yaml has no sequence 'objectPoints'" in lines[-1]


# ------------------------------------------------------------------ fleet

@posix_only
def test_a_fleet_job_whose_corners_file_is_a_pipe_is_a_failed_row_not_a_hang(tmp_path, fifo, corners):
    raycam.save_corners(tmp_path / "good.json", corners)
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"camera_id,corners,model\npiped,{fifo},opencv5\ngood,good.json,opencv5\n")
    assert run(["calibrate-fleet", str(manifest), "--out", str(tmp_path / "o"), "--workers", "0", "--quiet",
                "--no-figure"]) == 0
    from raycam.fleet.store import read_fleet_csv

    rows = {r["camera_id"]: r for r in read_fleet_csv(tmp_path / "o" / "fleet.csv")}
    assert rows["good"]["status"] == "ok" and rows["piped"]["status"] == "failed"
    assert "not a regular file" in rows["piped"]["reason"]


@pytest.mark.parametrize("row, words", [
    ("c1,,good.json,bogus,", r"camera 'c1': model must be one of 'auto', 'opencv8'"),  # was: a failed row after the run
    ("c1,pinhole,,,99999999", "images must be from 4 to 1000, got 99999999"),       # was: a failed row
])
def test_fleet_jobs_the_worker_would_refuse_are_refused_with_the_manifest(tmp_path, capsys, row, words):
    manifest = tmp_path / "m.csv"
    manifest.write_text("camera_id,device,corners,model,images\n" + row + "\n")
    assert run(["calibrate-fleet", str(manifest), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert words in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_fleet_workers_beyond_the_machine_are_refused(tmp_path, capsys):
    """--workers 100000 started processes until it was killed (no output for minutes)."""
    manifest = tmp_path / "m.csv"
    manifest.write_text("camera_id,device\nc1,pinhole\n")
    assert run(["calibrate-fleet", str(manifest), "--out", str(tmp_path / "o"), "--workers", "100000"]) == 2
    assert "--workers must be from 0 to" in capsys.readouterr().err and not (tmp_path / "o").exists()


# ------------------------------------------------------------------ writing files from the API

def test_writing_onto_a_folder_or_into_a_missing_one_names_the_path_not_a_temporary(tmp_path):
    from raycam.io.export import export_camera

    cam = PinholeBrown(320, 240, 250.0, 250.0, 160.0, 120.0)
    with pytest.raises(IsADirectoryError) as info:
        export_camera(cam, "opencv", tmp_path)
    assert info.value.filename == str(tmp_path) and ".tmp" not in str(info.value)
    with pytest.raises(FileNotFoundError, match=r"the folder '.*nodir' does not exist") as info:
        raycam.save_corners(tmp_path / "nodir" / "c.json", raycam.CornerSet.from_arrays(
            [np.zeros((1, 2))], [np.zeros((1, 3))], (320, 240)))
    assert info.value.filename == str(tmp_path / "nodir" / "c.json")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("poses", [None, np.eye(3), (np.eye(3)[None],)])
def test_save_calibration_names_poses_of_the_wrong_kind(tmp_path, poses):
    cam = PinholeBrown(320, 240, 250.0, 250.0, 160.0, 120.0)
    with pytest.raises(TypeError, match=r"save_calibration: cam_from_target must be a Pose batch or a pair"):
        raycam.save_calibration(tmp_path / "c.json", cam, frame="f", image_names=["a"], cam_from_target=poses)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ poses that are not rotations

@pytest.mark.parametrize("bad, words", [
    (np.diag([2.0, 1.0, 1.0, 1.0]), r"\|R\^T R - I\| = 3\.00e\+00"),    # a scaled R: tensors were returned
    (np.diag([1.0, 1.0, -1.0, 1.0]), r"det -1\.000"),                   # a reflection
    (np.r_[np.eye(4)[:3], [[0.0, 0.0, 1.0, 1.0]]], r"last row \[0\.0, 0\.0, 1\.0, 1\.0\]"),
])
def test_matching_tensors_refuse_a_4x4_that_is_not_a_rigid_motion(bad, words):
    from raycam.tensors import matching_tensors

    with pytest.raises(ValueError, match=r"matching_tensors: cams_from_world\[1\] must be a rigid motion.*" + words):
        matching_tensors(np.stack([np.eye(4), bad]))


def test_matching_tensors_of_rigid_4x4_matrices_equal_those_of_the_poses():
    from raycam.geometry import Pose
    from raycam.tensors import matching_tensors

    poses = Pose.from_rotvec([[0.0, 0.0, 0.0], [0.1, -0.2, 0.3]], [[0.0, 0.0, 0.0], [1.0, 0.5, -0.2]])
    a, b = matching_tensors(poses), matching_tensors(poses.matrix4())
    assert all(np.array_equal(x, y) for x, y in zip(a.tensors, b.tensors)) and a.patterns == b.patterns


def test_demo_that_triangulates_nothing_exits_1(capsys):
    """--noise-px 1e9 moves every pixel off the image: 0 points triangulated, and exit 0."""
    assert run(["demo", "--points", "200", "--noise-px", "1e9"]) == 1
    captured = capsys.readouterr()
    assert "triangulated        0" in captured.out and "no point was triangulated" in captured.err
    assert run(["demo", "--points", "200"]) == 0


@pytest.mark.parametrize("rotvec", [[1e300, 0.0, 0.0], [2e154, 2e154, 0.0]])
def test_a_rotation_vector_too_large_is_refused_not_a_nan_rotation(rotvec):
    from raycam.geometry import Pose, so3_exp

    with pytest.raises(ValueError, match=r"so3_exp: rotvec must have components of at most 1e\+150 rad"):
        so3_exp(rotvec)
    with pytest.raises(ValueError, match=r"so3_exp: rotvec .* at index \(1,\)"):
        Pose.from_rotvec([[0.0, 0.0, 0.0], rotvec], np.zeros((2, 3)))
    R = so3_exp([1e150, 0.0, 0.0])  # the largest taken: a rotation
    assert np.allclose(R.T @ R, np.eye(3)) and np.isfinite(R).all()


def test_a_calibration_file_with_a_huge_rotation_vector_is_refused_naming_the_entry(tmp_path, corners):
    """It loaded, with every entry of that view's R NaN."""
    raycam.save_corners(tmp_path / "c.json", corners)
    assert run(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--out",
                str(tmp_path / "o"), "--quiet"]) == 0
    path = tmp_path / "o" / "camera.json"
    doc = json.loads(path.read_text())
    doc["calibration"]["cam_from_target"][2]["rotvec"] = [1e308, 0.0, 0.0]
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"cam_from_target\[2\]\.rotvec must have components of at most 1e\+150"):
        raycam.load_calibration(path)


def test_the_image_size_is_that_of_most_boards_not_of_the_first_image(tmp_path):
    """A first image of another size (a thumbnail) made every other image 'differ' and left one view."""
    from raycam.capture.boards import detect_corners

    _, small = _board_images(tmp_path / "a", ["a0_thumb.png"], size=(160, 120))
    spec, full = _board_images(tmp_path / "b", ["b1.png", "b2.png", "b3.png"])
    corners, report = detect_corners(small + full, spec, progress=False)
    assert corners.image_size == (320, 240) and [v.name for v in corners.views] == ["b1.png", "b2.png", "b3.png"]
    assert not report[0].found and "size 160x120 differs from 320x240, the size of 3 image(s)" in report[0].reason
    assert [r.found for r in report[1:]] == [True, True, True]


def test_calibrate_refuses_an_image_size_its_pixels_do_not_fit():
    """calibrate(corr, image_size=(10, 10)) with pixels up to 640 succeeded, keeping 10x10."""
    import raycam.sim as sim
    from raycam.capture.simulated import correspondences_from_observations
    from raycam.experiments.sessions import calibration_session

    rng = np.random.default_rng(0)
    dev, grid = sim.device("pinhole"), sim.PlanarGrid(8, 6, 0.03)
    obs = sim.observe(dev, grid, calibration_session(dev, grid, 6, rng), rng, dense=True, step=16, pixel_noise_px=0.2)
    corr = correspondences_from_observations(obs, dev.width, height=dev.height, planar=True)
    with pytest.raises(ValueError, match=r"calibrate: image_size 10x10 does not hold the correspondences' pixels: "
                                         r"pixel 0 is at \(48, 0\)"):
        raycam.calibrate(corr, image_size=(10, 10))
    assert raycam.calibrate(corr, image_size=(dev.width, dev.height), model="central").image_size == (640, 480)
