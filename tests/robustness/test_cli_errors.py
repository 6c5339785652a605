"""Every ordinary mistake on the command line: one line naming the problem, exit status 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from raycam.capture import Correspondences, ImageCorrespondences, save_correspondences
from raycam.cli import main


def run(argv) -> int:
    """The exit status of ``raycam argv`` (argparse's usage errors raise SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _corr_file(path, pixel_positions=None, **meta):
    ims = tuple(ImageCorrespondences(np.arange(5), np.c_[np.arange(5.0), np.ones(5), np.zeros(5)]) for _ in range(3))
    if pixel_positions is None and meta:
        pixel_positions = np.c_[np.arange(5.0), np.zeros(5)]
    if meta.pop("no_pixels", False):
        pixel_positions = None
    return save_correspondences(path, Correspondences(ims, 5, planar=True, pixel_positions=pixel_positions,
                                                      metadata=meta))


def _setup(tmp_path, name):
    """Files a scenario needs; returns the substitutions for its argv."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "withsub" / "sub").mkdir(parents=True)
    good = _corr_file(tmp_path / "good.npz", width=5, height=1)
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "cam.json").write_text(json.dumps({"format_version": 1, "model": "generic-central"}))
    _corr_file(tmp_path / "nosize.npz")
    _corr_file(tmp_path / "offgrid.npz", pixel_positions=np.array([[0, 0], [1, 0], [2, 0], [3.3, 0], [4, 0.0]]),
               width=5, height=1)
    _corr_file(tmp_path / "outside.npz", pixel_positions=np.array([[0, 0], [1, 0], [2, 0], [3, 0], [9, 0.0]]),
               width=5, height=1)
    _corr_file(tmp_path / "nopixels.npz", width=5, height=1, no_pixels=True)
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    from raycam.models import PinholeBrown

    PinholeBrown(64, 48, 50.0, 50.0, 31.5, 23.5).save(tmp_path / "goodcam.json")
    PinholeBrown(64, 48, 50.0, 50.0, 31.5, 23.5).save(tmp_path / "badcal.json")  # a corrupt calibration block
    h = json.loads((tmp_path / "badcal.json").read_text())
    h["calibration"] = {"frame": "f", "cam_from_target": [{"image": "a", "rotvec": [0, 0, "x"], "t": [0, 0, 1]}]}
    (tmp_path / "badcal.json").write_text(json.dumps(h))
    return {"@": str(tmp_path)}


CASES = [
    # (id, argv, words the one-line message must contain)
    ("out-is-file", ["calibrate", "--out", "@/afile"], ["--out", "exists and is not a folder"]),
    ("out-under-file", ["calibrate", "--out", "@/afile/res"], ["--out", "which is not a folder"]),
    ("out-has-folders", ["calibrate", "--out", "@/withsub"], ["--out", "holds files this command does not write"]),
    ("input-missing", ["calibrate", "--input", "@/absent.npz", "--out", "@/o"], ["No such file", "absent.npz"]),
    ("input-truncated", ["calibrate", "--input", "@/trunc.npz", "--out", "@/o"], ["not a readable NPZ archive"]),
    ("input-camera-json", ["calibrate", "--input", "@/cam.json", "--out", "@/o"], ["is a JSON file", "camera file"]),
    ("input-folder", ["calibrate", "--input", "@", "--out", "@/o"], ["Is a directory"]),
    ("input-foreign-npz", ["calibrate", "--input", "@/foreign.npz", "--out", "@/o"], ["has no header"]),
    ("input-no-size", ["calibrate", "--input", "@/nosize.npz", "--out", "@/o"], ["image size is unknown"]),
    ("input-off-grid", ["calibrate", "--input", "@/offgrid.npz", "--out", "@/o"], ["row 1", "not on a regular grid"]),
    ("input-outside-image", ["calibrate", "--input", "@/outside.npz", "--out", "@/o"], ["row 4", "outside the 5x1 image"]),
    ("input-no-pixels", ["calibrate", "--input", "@/nopixels.npz", "--out", "@/o"], ["no pixel_positions"]),
    ("input-with-device", ["calibrate", "--input", "@/good.npz", "--device", "fisheye"], ["--input conflicts with --device"]),
    ("input-with-images", ["calibrate", "--input", "@/good.npz", "--images", "5"], ["--input conflicts with --images"]),
    ("input-with-seed", ["calibrate", "--input", "@/good.npz", "--seed", "1", "--noise-px", "0.1"],
     ["--noise-px", "--seed"]),
    ("images-2", ["calibrate", "--images", "2", "--out", "@/o"], ["--images must be from 4 to 1000"]),
    # a hostile user's pass (w-robust): each of these was a traceback, a hang, an internal
    # message or an error after the work
    ("images-3", ["calibrate", "--images", "3", "--out", "@/o"], ["--images must be from 4 to 1000, got 3"]),
    ("images-million", ["calibrate", "--images", "1000000", "--out", "@/o"], ["--images must be from 4 to 1000"]),
    ("threads-0-before-work", ["calibrate", "--threads", "0", "--out", "@/o"], ["--threads must be a positive integer"]),
    ("calibrate-seed-negative", ["calibrate", "--seed", "-1", "--out", "@/o"], ["argument --seed", "from 0 to 2^63 - 1"]),
    ("demo-seed-negative", ["demo", "--seed", "-1"], ["argument --seed", "got '-1'"]),
    ("classify-seed-negative", ["classify", "--device", "pinhole", "--seed", "-1"], ["argument --seed"]),
    ("reproduce-seed-negative", ["reproduce", "table3", "--quick", "--seed", "-1", "--out", "@/r"], ["argument --seed"]),
    ("demo-points-huge", ["demo", "--points", "100000000"], ["--points must be positive and at most 1000000"]),
    ("demo-noise-inf", ["demo", "--noise-px", "inf"], ["--noise-px must be non-negative and finite"]),
    ("export-splined-nx-huge", ["export", "@/goodcam.json", "--format", "mrcal-splined", "--splined-nx", "100000",
                                "--out", "@/x.cameramodel"], ["splined_nx must be an integer from 4 to 64"]),
    ("export-warn-nan", ["export", "@/goodcam.json", "--format", "opencv", "--warn-rms-px", "nan", "--out", "@/x.yaml"],
     ["warn_rms_px must be finite and non-negative"]),
    ("undistort-size-huge", ["undistort", "@/goodcam.json", "@/afile", "--size", "100000x100000", "--out", "@/u"],
     ["size must be (width, height), two positive integers up to 16384"]),
    ("step-0", ["calibrate", "--step", "0", "--out", "@/o"], ["--step must be >= 1"]),
    ("noise-negative", ["calibrate", "--noise-px", "-1", "--out", "@/o"], ["--noise-px must be non-negative"]),
    ("noise-nan", ["calibrate", "--noise-px", "nan", "--out", "@/o"], ["--noise-px must be non-negative"]),
    ("device-unknown", ["calibrate", "--device", "nope", "--out", "@/o"], ["nope", "pinhole"]),
    ("model-unknown", ["calibrate", "--model", "bogus"], ["invalid choice", "bogus"]),
    ("side-unknown", ["calibrate", "--side", "left"], ["invalid choice", "left"]),
    ("images-text", ["calibrate", "--images", "abc"], ["--images must be one number"]),
    ("board-without-images", ["calibrate", "--board", "chessboard:9x6:25mm"], ["--board needs --images"]),
    ("unknown-option", ["calibrate", "--colour", "red"], ["unrecognized arguments"]),
    ("unknown-command", ["calibrat"], ["invalid choice"]),
    ("dataset-step-0", ["calibrate-dataset", "bouguet-mono", "--step", "0"], ["--step must be >= 1"]),
    ("dataset-root-missing", ["calibrate-dataset", "bouguet-mono", "--root", "@/absent", "--out", "@/o"], ["absent"]),
    ("dataset-out-file", ["calibrate-dataset", "bouguet-mono", "--root", "@/absent", "--out", "@/afile"],
     ["exists and is not a folder"]),
    ("dataset-unknown", ["calibrate-dataset", "kitti"], ["invalid choice"]),
    ("classify-no-device", ["classify"], ["required", "--device"]),
    ("classify-unknown-device", ["classify", "--device", "nope"], ["nope"]),
    ("classify-step-0", ["classify", "--device", "pinhole", "--step", "0"], ["--step must be a positive integer"]),
    ("classify-noise-negative", ["classify", "--device", "pinhole", "--noise", "-1"], ["noise"]),
    ("classify-distance-0", ["classify", "--device", "pinhole", "--distance", "0"], ["distance"]),
    ("demo-points-0", ["demo", "--points", "0"], ["--points must be positive"]),
    ("demo-noise-negative", ["demo", "--noise-px", "-0.5"], ["--noise-px must be non-negative"]),
    ("reproduce-out-file", ["reproduce", "table4", "--quick", "--out", "@/afile"], ["exists and is not a folder"]),
    ("reproduce-out-under-file", ["reproduce", "table4", "--quick", "--out", "@/afile/x"], ["which is not a folder"]),
    ("reproduce-unknown", ["reproduce", "table9"], ["invalid choice"]),
    ("export-corrupt-calibration-block", ["export", "@/badcal.json", "--format", "opencv", "--out", "@/x.yaml"],
     ["calibration.cam_from_target[0].rotvec must be a list of 3 finite numbers"]),
    # a new user's pass (w-user): a missing input names its option, an --out file is checked first
    ("corners-missing", ["calibrate", "--corners", "@/absent.json", "--out", "@/o"],
     ["--corners: No such file or directory", "absent.json"]),
    ("export-out-folder-missing", ["export", "@/badcal.json", "--format", "opencv", "--out", "@/absent/x.yaml"],
     ["--out", "the folder", "does not exist"]),
    ("export-out-is-folder", ["export", "@/badcal.json", "--format", "opencv", "--out", "@/withsub"],
     ["--out", "is a folder: give a file name"]),
    ("convert-out-folder-missing", ["convert-corners", "@/afile", "--out", "@/absent/c.json"],
     ["--out", "does not exist"]),
    ("convert-not-opencv", ["convert-corners", "@/afile", "--out", "@/c.json"], ["is not an OpenCV XML/YAML/JSON file"]),
    ("convert-matlab-no-size", ["convert-corners", "@/afile", "--format", "matlab", "--out", "@/c.json"],
     ["does not record the image size", "--image-size WxH"]),
    ("convert-bad-size", ["convert-corners", "@/afile", "--image-size", "640", "--out", "@/c.json"],
     ["--image-size must be WxH"]),
    ("detect-out-folder-missing", ["detect", "--board", "chessboard:9x6:25mm", "@/afile", "--out", "@/absent/c.json"],
     ["--out", "does not exist"]),
    ("detect-image-missing", ["detect", "--board", "chessboard:9x6:25mm", "@/absent.png", "--out", "@/c.json"],
     ["IMAGE: No such file", "absent.png"]),
]


@pytest.mark.parametrize("argv, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_user_error_is_one_line_and_status_2(tmp_path, capsys, monkeypatch, argv, words):
    # run inside tmp_path, so a default --out (./raycam-calibration) would be seen below
    monkeypatch.chdir(tmp_path)
    subs = _setup(tmp_path, argv[0])
    argv = [a.replace("@", subs["@"]) if a.startswith("@") else a for a in argv]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert run(argv) == 2
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("raycam") and ": error: " in lines[0]
    assert "Traceback" not in cap.err and "allow_pickle" not in cap.err
    for w in words:
        assert w in lines[0], (w, lines[0])
    # nothing was written: no output folder, no temporary
    assert sorted(p.name for p in tmp_path.iterdir()) == before
