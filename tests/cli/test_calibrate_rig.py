"""``raycam calibrate --corners FILE --rig``: a simulated stereo rig from a rig corners file."""

import json

import numpy as np
import pytest

import raycam
import raycam.sim as sim
from raycam.cli import main
from raycam.geometry import so3_log
from raycam.io.camera_file import read_camera_file
from raycam.io.corners import load_rig_corners
from raycam.sim.corner_views import board_points, simulate_rig_corner_views

NAMES = ("left", "right")


def _rig_file(path, noise_px, seed=0, *, drop=None):
    """The stereo rig's shots as a rig corners file: one view per camera and shot, pixels in the
    camera's own image, the shot's number as the frame. Returns (rig, rig_from_target truth)."""
    rig = sim.device("stereo-rig")
    cs, truth = simulate_rig_corner_views(rig, 8, np.random.default_rng(seed), board=board_points(10, 8, 0.03),
                                          distance=0.5, noise_px=noise_px)
    views = []
    for j, v in enumerate(cs.views):
        for k, name in enumerate(NAMES):
            x0, w = rig.x0[k], rig.cams[k].width
            sel = (v.pixels[:, 0] >= x0 - 0.5) & (v.pixels[:, 0] <= x0 + w - 0.5)
            if drop is not None and (name, j) == drop:
                continue
            views.append({"name": f"{name}{j:02d}.png", "camera": name, "frame": j,
                          "pixels": (v.pixels[sel] - [x0, 0]).tolist(), "points": v.points[sel].tolist()})
    doc = {"format": "raycam-corners", "version": 1, "image_size": [320, 240], "units": "m", "views": views}
    path.write_text(json.dumps(doc))
    return rig, truth


def _cam1_from_cam0(rig):
    """The truth: the sim's poses are rig_from_cam (camera k at its offset), so cam1_from_cam0 = cam1_from_rig rig_from_cam0."""
    p0, p1 = rig.rig_from_cams[0], rig.rig_from_cams[1]
    R = p1.R.T @ p0.R
    return R, p1.R.T @ (p0.t - p1.t)


def test_noise_free_rig_is_exact(tmp_path, capsys):
    rig, truth = _rig_file(tmp_path / "rig.json", 0.0)
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--model", "opencv5",
                 "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "rig of 2 cameras (left, right): OK" in text and "camera_left.json, camera_right.json" in text
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".json") == [
        "camera_left.json", "camera_right.json", "corners.json", "report.json"]
    report = json.loads((out / "report.json").read_text())
    assert report["success"] and report["status"] == "OK" and report["units"] == "m"
    assert [c["name"] for c in report["cameras"]] == list(NAMES) and report["rms_px"] < 1e-4
    R_true, t_true = _cam1_from_cam0(rig)
    c1 = report["cameras"][1]["cam_from_rig"]
    assert np.allclose(c1["t"], t_true, atol=1e-6) and np.allclose(c1["rotvec"], so3_log(R_true), atol=1e-6)
    assert report["cameras"][0]["cam_from_rig"] == {"rotvec": [0.0, 0.0, 0.0], "t": [0.0, 0.0, 0.0]}
    assert len(report["frames"]) == 8 and all(f["posed"] for f in report["frames"])
    assert report["frames"][3]["views"] == {"left": "left03.png", "right": "right03.png"}
    assert all(v["rms_px"] < 1e-4 for v in report["views"])
    # each camera file: its camera, its own views' cam_from_target, the rig's cam_from_rig
    for k, name in enumerate(NAMES):
        cal = raycam.load_calibration(out / f"camera_{name}.json")
        assert (cal.camera.width, cal.camera.height) == (320, 240) and cal.units == "m"
        assert cal.image_names == tuple(f"{name}{j:02d}.png" for j in range(8)) and cal.posed.all()
        assert np.allclose(cal.cam_from_rig.t[1], t_true, atol=1e-6)
        meta = read_camera_file(out / f"camera_{name}.json")[0]["metadata"]
        assert meta["rig_camera"] == name and meta["rig_cameras"] == list(NAMES)
        # a board corner through camera k's file: cam_from_target maps it onto its pixel
        v = next(v for v in load_rig_corners(out / "corners.json").views if v.name == f"{name}02.png")
        pose = cal.pose(f"{name}02.png")
        q, ok = cal.camera.project(v.points @ pose.R.T + pose.t)
        assert ok.all() and np.abs(q - v.pixels).max() < 1e-4
    # the rig frame is camera 0's: the left camera's poses are the rig poses
    left = raycam.load_calibration(out / "camera_left.json")
    rv = report["frames"][5]["rig_from_target"]
    assert np.allclose(so3_log(left.cam_from_target.R[5]), rv["rotvec"], atol=1e-9)
    # the other commands on the folder: show draws the rig (only), export takes a camera file
    capsys.readouterr()
    assert main(["show", "all", str(out)]) == 0 and (out / "rig.png").is_file()
    assert main(["show", "coverage", str(out)]) == 2
    assert "is a rig calibration: raycam show rig" in capsys.readouterr().err
    assert main(["export", str(out / "camera_right.json"), "--format", "opencv", "--out", str(tmp_path / "r.yaml")]) == 0


def test_noisy_rig_baseline_within_noise(tmp_path):
    """0.2 px noise, the default central spline per camera: camera 1's centre in the rig frame
    (the 12 cm baseline) to 2 mm (seeded). (A spline piece's frame may turn against its
    cam_from_rig without changing a ray, so its rotation alone is not compared.)"""
    rig, _ = _rig_file(tmp_path / "rig.json", 0.2, seed=1)
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["model"] == "spline" and 0.1 < report["rms_px"] < 0.4
    R_true, t_true = _cam1_from_cam0(rig)
    c1 = report["cameras"][1]["cam_from_rig"]
    centre = -raycam.geometry.so3_exp(np.array(c1["rotvec"])).T @ np.array(c1["t"])
    assert np.linalg.norm(centre - (-R_true.T @ t_true)) < 2e-3


def test_rig_view_without_partner_and_camera_names(tmp_path):
    """A frame seen by one camera only still calibrates that camera; names that are not plain
    file names give camera_<k>.json."""
    _rig_file(tmp_path / "rig.json", 0.0, drop=("right", 4))
    doc = json.loads((tmp_path / "rig.json").read_text())
    for v in doc["views"]:
        v["camera"] = {"left": "cam A", "right": "cam/B"}[v["camera"]]
    (tmp_path / "rig.json").write_text(json.dumps(doc))
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--model", "opencv5",
                 "--out", str(out), "--quiet"]) == 0
    assert (out / "camera_0.json").is_file() and (out / "camera_1.json").is_file()
    report = json.loads((out / "report.json").read_text())
    assert report["frames"][4]["views"] == {"cam A": "left04.png"} and report["cameras"][1]["file"] == "camera_1.json"
    assert len(raycam.load_calibration(out / "camera_1.json").image_names) == 7


@pytest.mark.parametrize("argv, match", [
    (["--rig"], "--rig needs --corners"),
    (["--rig", "--corners", "{rig}", "--model", "auto"], "--model with --rig must be one of spline"),
    (["--rig", "--images", "a.png", "--board", "chessboard:9x6:25mm"], "--rig takes --corners FILE"),
    (["--corners", "{rig}"], "holds the views of 2 cameras"),
    (["--rig", "--corners", "{one}"], "names no camera"),
])
def test_rig_usage_errors(tmp_path, capsys, argv, match):
    _rig_file(tmp_path / "rig.json", 0.0)
    doc = json.loads((tmp_path / "rig.json").read_text())
    for v in doc["views"]:
        v.pop("camera")
        v.pop("frame")
    (tmp_path / "one.json").write_text(json.dumps(doc))
    argv = [a.format(rig=tmp_path / "rig.json", one=tmp_path / "one.json") for a in argv]
    assert main(["calibrate", *argv, "--out", str(tmp_path / "res")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("raycam calibrate: error: ") and match in err and "Traceback" not in err
    assert not (tmp_path / "res").exists()


def test_disconnected_rig_fails_and_writes_nothing(tmp_path, capsys):
    """No frame holds both cameras: RIG_DISCONNECTED, exit status 1, no folder."""
    _rig_file(tmp_path / "rig.json", 0.0)
    doc = json.loads((tmp_path / "rig.json").read_text())
    for v in doc["views"]:
        v["frame"] = f"{v['camera']}-{v['frame']}"
    (tmp_path / "rig.json").write_text(json.dumps(doc))
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--model", "opencv5",
                 "--out", str(tmp_path / "res"), "--quiet"]) == 1
    assert "RIG_DISCONNECTED" in capsys.readouterr().out and not (tmp_path / "res").exists()


def test_cameras_of_their_own_image_sizes(tmp_path, capsys):
    """``cameras`` gives the right camera a larger image (its corners the same): noise-free still
    exact, and each camera file has its own camera's size (--rig took one size for all)."""
    rig, _ = _rig_file(tmp_path / "rig.json", 0.0)
    doc = json.loads((tmp_path / "rig.json").read_text())
    del doc["image_size"]
    doc["cameras"] = {"left": {"image_size": [320, 240]}, "right": {"image_size": [400, 300]}}
    (tmp_path / "rig.json").write_text(json.dumps(doc))
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--model", "opencv5",
                 "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["success"] and report["rms_px"] < 1e-4
    assert [c["image_size"] for c in report["cameras"]] == [[320, 240], [400, 300]]
    R_true, t_true = _cam1_from_cam0(rig)
    c1 = report["cameras"][1]["cam_from_rig"]
    assert np.allclose(c1["t"], t_true, atol=1e-6) and np.allclose(c1["rotvec"], so3_log(R_true), atol=1e-6)
    for name, size in (("left", (320, 240)), ("right", (400, 300))):
        cal = raycam.load_calibration(out / f"camera_{name}.json")
        assert (cal.camera.width, cal.camera.height) == size
        assert read_camera_file(out / f"camera_{name}.json")[0]["metadata"]["image_size"] == list(size)
    assert load_rig_corners(out / "corners.json").camera_sizes == ((320, 240), (400, 300))
    # a camera with no size, and no file size: one line naming the camera and the two places
    del doc["cameras"]["right"]
    (tmp_path / "rig.json").write_text(json.dumps(doc))
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "camera 'right' has no image size" in err and not (tmp_path / "x").exists()


def test_an_unposed_view_is_named_by_its_frame_not_its_index(tmp_path):
    """The right camera sees frame 'shot4' with too few corners: its start's diagnosis names the
    frame ('shot4'), not 'view4', and the cameras are named in the diagnoses."""
    _rig_file(tmp_path / "rig.json", 0.0)
    doc = json.loads((tmp_path / "rig.json").read_text())
    for v in doc["views"]:
        v["frame"] = f"shot{v['frame']}"
        if v["name"] == "right04.png":
            v["pixels"], v["points"] = v["pixels"][:3], v["points"][:3]
    (tmp_path / "rig.json").write_text(json.dumps(doc))
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--model", "opencv5",
                 "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    right = report["cameras"][1]["start"]["diagnosis"]
    assert "['shot4'] not posed" in right and "view4" not in right
    # a camera that cannot be calibrated (a third one that sees nothing) is named by its name
    rig = load_rig_corners(tmp_path / "rig.json")
    cal = raycam.calibrate_rig_corners(rig.composite().views, (1100, 240), sub_images=rig.sub_images + ((1000, 100),),
                                       model="opencv5", camera_names=rig.cameras + ("ghost",))
    assert cal.status == "CAMERA_FAILED" and cal.diagnosis.startswith("camera 2 ('ghost'): ")
