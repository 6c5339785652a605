"""A hostile new user's pass (w-robust, issues 10 and 14): each case failed before its fix.

Corner input that no camera produced (pixels off the image, a corner or a view given twice, a
``true`` version), a failed calibration that wrote a folder looking like a result, ``--out``
folders whose parents were created silently, a board spec too large for memory, an image size
of NaN, and the options check (one helper, :func:`raycam._validate.check_options_type`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import raycam
from raycam._validate import check_options_type
from raycam.capture.boards import BoardSpec, parse_board
from raycam.capture.observations import CornerSet
from raycam.cli import main
from raycam.io.corners import corners_to_dict, load_corners

GRID = np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 25.0
POINTS = np.c_[GRID, np.zeros(len(GRID))]


def _pixels(rot: float, shift: float) -> np.ndarray:
    """The board seen by a 500 px pinhole, turned by ``rot`` about y, 600 mm away."""
    c, s = np.cos(rot), np.sin(rot)
    X = POINTS @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]).T + [-100 + shift, -60, 600 + 2 * shift]
    return 500 * X[:, :2] / X[:, 2:] + [320, 240]


VIEWS = [(_pixels(r, 10 * i), POINTS) for i, r in enumerate(np.linspace(-0.4, 0.4, 8))]


def _set(views=VIEWS, names=None) -> CornerSet:
    return CornerSet.from_arrays([p for p, _ in views], [X for _, X in views], (640, 480),
                                 names=names or [f"v{i}" for i in range(len(views))])


def _file(tmp_path, doc, name="c.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def run(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code or 0)


# ------------------------------------------------------------------ corners no camera produced

def test_pixel_outside_the_image_is_refused_naming_view_and_row(tmp_path):
    px = VIEWS[2][0].copy()
    px[7] = [2000.0, 100.0]
    views = VIEWS[:2] + [(px, POINTS)] + VIEWS[3:]
    with pytest.raises(ValueError, match=r"CornerSet: view 'v2' pixel row 7 \(2000, 100\) lies outside the 640x480"):
        _set(views)
    # the Python API with plain lists (before: calibrated with status OK on the shifted corners)
    lists = [(p.tolist(), X.tolist()) for p, X in views]
    with pytest.raises(ValueError, match=r"calibrate_corners: view 'view2' pixel row 7 .* lies outside"):
        raycam.calibrate_corners(lists, (640, 480), model="opencv5")
    # the file and the CLI: one line, exit 2, nothing written
    doc = corners_to_dict(_set())
    doc["views"][2]["pixels"][7] = [2000.0, 100.0]
    path = _file(tmp_path, doc)
    with pytest.raises(ValueError, match=r"load_corners: .*c.json: view 'v2' pixel row 7"):
        load_corners(path)
    assert run(["calibrate", "--corners", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert not (tmp_path / "o").exists()


def test_pixel_on_the_image_border_is_accepted():
    # (0, 0) is the centre of the top-left pixel: the image spans [-0.5, w - 0.5] x [-0.5, h - 0.5]
    px = VIEWS[0][0].copy()
    px[:4] = [[-0.5, -0.5], [639.5, 479.5], [-0.5, 479.5], [639.5, -0.5]]
    _set([(px, POINTS)] + VIEWS[1:])
    px[0] = [-0.51, 0.0]
    with pytest.raises(ValueError, match="pixel row 0 .* outside"):
        _set([(px, POINTS)] + VIEWS[1:])


def test_the_callers_arrays_stay_writable():
    # before: CornerView froze the caller's own float64 arrays (setflags(write=False) on them)
    px, X = VIEWS[0][0].copy(), POINTS.copy()
    view = CornerSet.from_arrays([px], [X], (640, 480)).views[0]
    assert px.flags.writeable and X.flags.writeable
    assert not view.pixels.flags.writeable and not view.points.flags.writeable
    px[0] = 0.0
    assert view.pixels[0, 0] != 0.0


def test_a_corner_twice_in_one_view_is_refused():
    px = np.r_[VIEWS[1][0], VIEWS[1][0][5:6]]
    X = np.r_[POINTS, POINTS[5:6]]
    with pytest.raises(ValueError, match=r"view 'v1' holds the corner of row 5 \(the same pixel and target point\) "
                                         r"again at row 54"):
        _set(VIEWS[:1] + [(px, X)] + VIEWS[2:])
    # one point at two pixels is a rig's two sub-images (or a mirror's two images): accepted
    px[54] = [10.0, 10.0]
    assert len(_set(VIEWS[:1] + [(px, X)] + VIEWS[2:]).views[1]) == 55


def test_one_image_given_twice_is_refused():
    # before: 8 copies of one view calibrated with status OK, training and held-out RMS 1e-12 px
    with pytest.raises(ValueError, match=r"calibrate_corners: views 0 and 1 \('v0', 'v1'\) hold the same corners"):
        raycam.calibrate_corners(_set([VIEWS[0]] * 8), model="opencv5")
    assert len(_set([VIEWS[0]] * 2)) == 2  # a corner set may hold them (raycam detect of a copied image)
    with pytest.raises(ValueError, match="calibrate_corners: views 0 and 3 .* hold the same corners"):
        raycam.calibrate_corners(VIEWS[:3] + [VIEWS[0]], (640, 480), model="opencv5")


def test_two_views_of_one_name_are_refused_before_any_work(tmp_path):
    # before: refused by save_calibration after the whole calibration (minutes with model auto)
    doc = corners_to_dict(_set())
    for v in doc["views"]:
        v["name"] = "same.png"
    path = _file(tmp_path, doc)
    with pytest.raises(ValueError, match="views 0 and 1 are both named 'same.png'"):
        load_corners(path)


@pytest.mark.parametrize("version", [True, 1.5, "1", None])
def test_a_version_that_is_not_the_integer_1_is_refused(tmp_path, version):
    doc = corners_to_dict(_set())
    doc["version"] = version  # True == 1 in Python: it was read as version 1
    with pytest.raises(ValueError, match=f"has version {version!r}; this raycam reads version 1"):
        load_corners(_file(tmp_path, doc))


@pytest.mark.parametrize("size", [(float("nan"), 480), (640, float("inf")), (10**12, 480), (0, 480), (640.5, 480),
                                  (True, 480), "640x480", (640,)])
def test_image_size_is_checked_naming_the_argument(size):
    # before: (nan, 480) raised "cannot convert float NaN to integer"; (1e12, 480) ran
    with pytest.raises(ValueError, match=r"calibrate_corners: image_size must be \(width, height\), two positive"):
        raycam.calibrate_corners(VIEWS, size, model="opencv5")


def test_integral_float_image_size_is_accepted():
    assert CornerSet.from_arrays([VIEWS[0][0]], [POINTS], (640.0, 480.0)).image_size == (640, 480)


# ------------------------------------------------------------------ a failed run writes nothing

def test_one_view_writes_nothing_and_keeps_an_earlier_result(tmp_path, capsys):
    one = _file(tmp_path, corners_to_dict(_set(VIEWS[:1])), "one.json")
    out = tmp_path / "cal"
    assert run(["calibrate", "--corners", str(one), "--out", str(out), "--quiet"]) == 1
    text = capsys.readouterr().out
    assert "TOO_SPARSE" in text and "calibration failed: nothing written (" in text and "not created" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.json"]  # no folder, no temporary
    # an earlier good result in --out survives a failed re-run
    good = _file(tmp_path, corners_to_dict(_set()), "good.json")
    assert run(["calibrate", "--corners", str(good), "--model", "opencv5", "--out", str(out), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "camera.json" in before
    capsys.readouterr()
    assert run(["calibrate", "--corners", str(one), "--out", str(out), "--quiet"]) == 1
    assert "left as it was" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# ------------------------------------------------------------------ report.json is strict JSON

def test_report_json_has_no_infinity_strings(tmp_path):
    # a camera that cannot project one held-out view's corners scores an infinite RMS: it was
    # written as the string "inf" (a string where a number is expected); now null, explained by
    # heldout_unscored beside it
    from raycam.calib.corners import _num

    assert _num(float("inf")) is None and _num(float("-inf")) is None and _num(float("nan")) is None
    assert _num(np.float64(0.25)) == 0.25
    path = _file(tmp_path, corners_to_dict(_set()))
    out = tmp_path / "cal"
    assert run(["calibrate", "--corners", str(path), "--model", "opencv5", "--out", str(out), "--quiet"]) == 0
    text = (out / "report.json").read_text()
    rep = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert '"inf"' not in text and '"-inf"' not in text
    assert rep["success"] and rep["candidates"][0]["heldout_unscored"] == 0


# ------------------------------------------------------------------ --out: the folder, never its parents

@pytest.mark.parametrize("argv", [
    ["calibrate", "--out", "@/absent/deeper/cal"],
    ["calibrate", "--corners", "@/c.json", "--out", "@/absent/cal"],
    ["reproduce", "table3", "--out", "@/absent/rep"],
    ["calibrate-fleet", "@/c.json", "--out", "@/absent/fleet"],
    ["undistort", "@/cam.json", "@/c.json", "--to", "pinhole", "--out", "@/absent/rect"],
    ["show", "coverage", "@", "--out-dir", "@/absent/figs"],
    ["show", "coverage", "@", "--out", "@/absent/f.png"],
], ids=["calibrate", "calibrate-corners", "reproduce", "calibrate-fleet", "undistort", "show-out-dir", "show-out"])
def test_out_in_a_missing_folder_is_refused_and_nothing_is_made(tmp_path, capsys, monkeypatch, argv):
    # before: every folder-writing command made the missing parents silently (a typo in a path
    # made a tree); files (export, detect, convert-corners) were already refused
    from raycam.models import PinholeBrown

    monkeypatch.chdir(tmp_path)
    _file(tmp_path, corners_to_dict(_set()))
    PinholeBrown(64, 48, 50.0, 50.0, 31.5, 23.5).save(tmp_path / "cam.json")
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [a.replace("@", str(tmp_path)) for a in argv]
    assert run(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "does not exist" in err[0] and "absent" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_out_folder_itself_is_still_made(tmp_path):
    from raycam._atomic import check_output_folder

    assert check_output_folder(tmp_path / "new") == tmp_path / "new"
    with pytest.raises(ValueError, match=r"--out '.*/a/b': the folder '.*/a' does not exist; create it first"):
        check_output_folder(str(tmp_path / "a" / "b"))


# ------------------------------------------------------------------ detect: a board too large for memory

@pytest.mark.parametrize("spec", ["chessboard:99999x99999:1mm", "chessboard:9x1001:1mm"])
def test_huge_board_is_refused_not_a_memory_error(tmp_path, capsys, spec):
    # before: numpy._core._exceptions._ArrayMemoryError traceback (149 GiB), exit status 1
    with pytest.raises(ValueError, match="must be an integer > 1 and <= 1000"):
        parse_board(spec)
    img = tmp_path / "a.png"
    img.write_bytes(b"not an image")
    assert run(["detect", "--board", spec, str(img), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "<= 1000" in err


def test_largest_board_is_accepted():
    assert BoardSpec("chessboard", 1000, 1000, 1.0).cols == 1000


# ------------------------------------------------------------------ options: one check

class _Opts:
    pass


class AOpts:
    pass


def test_check_options_type():
    assert isinstance(check_options_type("f", None, _Opts), _Opts)
    o = _Opts()
    assert check_options_type("f", o, _Opts) is o
    with pytest.raises(TypeError, match=r"^f: options must be a _Opts, got dict$"):
        check_options_type("f", {}, _Opts)
    with pytest.raises(TypeError, match=r"^g: opts must be an AOpts, got int$"):
        check_options_type("g", 3, AOpts, "opts")


@pytest.mark.parametrize("call, message", [
    (lambda: raycam.calibrate_corners(VIEWS, (640, 480), options={}), "calibrate_corners: options must be a CornerOptions"),
    (lambda: raycam.estimate_absolute_pose(np.zeros((5, 3)), np.ones((5, 3)), np.ones((5, 3)), options={}),
     "estimate_absolute_pose: options must be an AbsolutePoseOptions"),
], ids=["calibrate_corners", "estimate_absolute_pose"])
def test_options_of_the_wrong_type_name_function_and_class(call, message):
    with pytest.raises(TypeError, match=message + ", got dict"):
        call()


# ------------------------------------------------------------------ convert-corners: malformed files

ORPC_HEADER = "filename: a.png\nwidth: 640\nheight: 480\nnum_corners: {n}\nencoding: ascii\n"
DSC = "0,3,2,1.0\n" + "".join(f"-1,{k},1,{x:.1f},{y:.1f},0\n" for k, (x, y) in enumerate([(0, 0), (1, 0), (2, 0),
                                                                                           (0, 1), (1, 1), (2, 1)]))


@pytest.mark.parametrize("body, words", [
    (ORPC_HEADER.format(n=2) + "0,0,1,10.5,20.5\n0,1,1,30.1", "line 7 must be 5 comma-separated numbers"),  # truncated
    (ORPC_HEADER.format(n=1) + "0,0,1,abc,20.5\n", "line 6 must be 5 comma-separated numbers"),
    ("filename: a.png\nwidth: 640\n", "the header lacks 'height'"),
    ("filename a.png\n", "line 1 must be a 'key: value' header line"),
    (ORPC_HEADER.format(n=1).replace("640", "64O") + "0,0,1,1,1\n", "the header's width must be a whole number of pixels"),
], ids=["truncated", "text", "short-header", "no-colon", "bad-width"])
def test_malformed_orpc_names_file_and_line(tmp_path, capsys, body, words):
    # before: NumPy's "setting an array element with a sequence ...", Python's "could not
    # convert string to float" or "dictionary update sequence element #1 has length 1"
    (tmp_path / "t.dsc").write_text(DSC)
    (tmp_path / "a.orpc").write_text(body)
    assert run(["convert-corners", str(tmp_path / "a.orpc"), "--dsc", str(tmp_path / "t.dsc"),
                "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a.orpc" in err[0] and words in err[0], err
    assert not (tmp_path / "c.json").exists()


def test_mrcal_vnl_without_board_or_with_text(tmp_path, capsys):
    vnl = tmp_path / "c.vnl"
    vnl.write_text("# filename x y level\na.png abc 2 0\na.png 3 4 0\na.png 5 6 0\na.png 7 8 0\n")
    # before: "load_mrcal_vnl() missing 1 required positional argument: 'board'"
    assert run(["convert-corners", str(vnl), "--image-size", "640x480", "--out", str(tmp_path / "c.json")]) == 2
    assert "does not record the board: give --board" in capsys.readouterr().err
    # before: "could not convert string to float: 'abc'"
    assert run(["convert-corners", str(vnl), "--board", "chessboard:2x2:10mm", "--image-size", "640x480",
                "--out", str(tmp_path / "c.json")]) == 2
    assert "load_mrcal_vnl: " in (err := capsys.readouterr().err) and "c.vnl: a.png: x, y and level ('-' where missing) must be a number, got 'abc'" in err


def test_truncated_mat_file_is_named(tmp_path):
    scipy_io = pytest.importorskip("scipy.io")
    path = tmp_path / "full.mat"
    scipy_io.savemat(path, {"x_1": np.zeros((2, 200)), "X_1": np.zeros((3, 200))})
    (tmp_path / "cut.mat").write_bytes(path.read_bytes()[:300])
    from raycam.io.corner_formats import load_matlab_corners

    # before: "could not read bytes", naming no file
    with pytest.raises(ValueError, match=r"load_matlab_corners: .*cut.mat is not a readable MATLAB .mat file"):
        load_matlab_corners(tmp_path / "cut.mat", (640, 480))


def test_a_view_without_corners_is_a_named_warning_not_python_noise(tmp_path, capsys):
    # before: stderr held "contextlib.py:81: UserWarning: ..." and "return func(*args, **kwds)"
    doc = corners_to_dict(_set())
    doc["views"][0]["pixels"], doc["views"][0]["points"] = [], []
    path = _file(tmp_path, doc)
    assert run(["calibrate", "--corners", str(path), "--model", "opencv5", "--quiet", "--out", str(tmp_path / "o")]) == 0
    cap = capsys.readouterr()
    assert "UserWarning" not in cap.err and "return func" not in cap.err
    assert "VIEWS_NOT_POSED" in cap.out


# ------------------------------------------------------------------ detect: 16-bit and float images

@pytest.mark.parametrize("kind", ["uint8", "uint16-10bit", "float32-tiff"])
def test_detect_reads_deep_images_at_their_depth(tmp_path, capsys, kind):
    # before: imread(IMREAD_GRAYSCALE) shifted 16-bit data right by 8 bits (a 10-bit camera's
    # image became values 0-3: "no 9x6 chessboard found") and could not decode a float TIFF
    cv2 = pytest.importorskip("cv2")
    from raycam.sim.board_images import board_homography, render_board

    b = parse_board("chessboard:9x6:25mm")
    img, _ = render_board(b, board_homography(b, 320, 240, tilt_deg=10.0), 320, 240, supersample=2)
    name, data = {"uint8": ("a.png", img), "uint16-10bit": ("a.png", img.astype(np.uint16) * 4),
                  "float32-tiff": ("a.tiff", img.astype(np.float32) / 255)}[kind]
    assert cv2.imwrite(str(tmp_path / name), data)
    assert run(["detect", "--board", b.spec, str(tmp_path / name), "--out", str(tmp_path / "c.json")]) == 0
    assert len(load_corners(tmp_path / "c.json").views[0]) == 54


def test_detect_an_all_nan_float_image_is_skipped_quietly(tmp_path, capsys):
    cv2 = pytest.importorskip("cv2")
    cv2.imwrite(str(tmp_path / "n.tiff"), np.full((48, 64), np.nan, np.float32))
    with np.errstate(all="raise"):  # before: "RuntimeWarning: invalid value encountered in cast"
        assert run(["detect", "--board", "chessboard:9x6:25mm", str(tmp_path / "n.tiff"), "--out",
                    str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert "RuntimeWarning" not in err and "n.tiff: skipped: no 9x6 chessboard found" in err


# ------------------------------------------------------------------ degenerate views: parallel boards

def _view(t, rotvec=(0.0, 0.0, 0.0)):
    from raycam.geometry import so3_exp

    X = POINTS @ so3_exp(np.asarray(rotvec, float)).T + t
    return 500 * X[:, :2] / X[:, 2:] + [320, 240]


@pytest.mark.parametrize("model", ["opencv5", "kannala-brandt", "auto"])
def test_one_pose_many_times_fails_instead_of_a_wrong_focal_length(model):
    # before: status OK with f = 1197 px (opencv5) for a true f of 500. (A board shifted without a
    # tilt, fitted at a far degenerate minimum whose noise-fitted planes look tilted, fails as
    # FOCAL_UNDETERMINED: tests/calib/test_focal_profile.py.)
    rng = np.random.default_rng(0)
    views = [(_view([-100, -60, 600], (0.0, -0.4, 0.0)) + rng.normal(0, 0.1, (54, 2)), POINTS) for _ in range(8)]
    cal = raycam.calibrate_corners(views, (640, 480), model=model)
    assert not cal.success and cal.status == "BOARD_PLANES_PARALLEL", (cal.status, cal.diagnosis)
    assert "do not determine the focal length" in cal.diagnosis


def test_modestly_tilted_boards_still_calibrate():
    rng = np.random.default_rng(0)
    views = [(_view([-100, -60, 600], (0.05 * np.sin(k), r, 0.0)) + rng.normal(0, 0.1, (54, 2)), POINTS)
             for k, r in enumerate(np.linspace(-0.1, 0.1, 8))]  # 11 deg apart at most
    cal = raycam.calibrate_corners(views, (640, 480), model="opencv5")
    assert cal.success, cal.diagnosis
    assert abs(cal.camera.fx / 500 - 1) < 0.1  # relative standard deviation 0.03 at 0.1 px noise
