"""``raycam show rig DIR``: a rig's cameras (centres, axes, names) in the rig frame."""

import json

import numpy as np
import pytest

from raycam.cli import main
from raycam.geometry import Pose, so3_exp, so3_log
from raycam.viz.rig_figure import is_rig_dir, load_rig_dir, rig_figure

pytest.importorskip("matplotlib")


def _rig_dir(tmp_path, *, right_pose=True):
    """A rig folder as raycam calibrate --rig writes it: camera 'right' 0.12 m to the right of
    'left', turned 10 deg about y; two frames, one posed (the board 1 m ahead)."""
    R1 = so3_exp([0.0, np.radians(10.0), 0.0])
    c1 = np.array([0.12, 0.0, 0.0])
    right = {"rotvec": so3_log(R1).tolist(), "t": (-R1 @ c1).tolist()} if right_pose else None
    board = np.array([[x, y, 0.0] for x in (0.0, 0.1, 0.2) for y in (0.0, 0.1)])
    report = {"rig": True, "status": "OK", "units": "m",
              "cameras": [{"name": "left", "cam_from_rig": {"rotvec": [0, 0, 0], "t": [0, 0, 0]}},
                          {"name": "right", "cam_from_rig": right}],
              "frames": [{"name": "1", "posed": True, "rig_from_target": {"rotvec": [0, 0, 0], "t": [-0.1, 0, 1.0]}},
                         {"name": "2", "posed": False, "rig_from_target": None}]}
    views = [{"name": f"{c}{f}.png", "camera": c, "frame": f, "pixels": [[1.0, 1.0]] * 0, "points": []}
             for f in (1, 2) for c in ("left", "right")]
    views[0]["pixels"], views[0]["points"] = [[1.0 + k, 2.0] for k in range(6)], board.tolist()
    corners = {"format": "raycam-corners", "version": 1, "image_size": [320, 240], "units": "m", "views": views}
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "report.json").write_text(json.dumps(report))
    (tmp_path / "corners.json").write_text(json.dumps(corners))
    return tmp_path, c1, R1, board


def test_the_rig_figure_puts_each_camera_at_its_centre_with_its_name(tmp_path):
    folder, c1, R1, board = _rig_dir(tmp_path)
    assert is_rig_dir(folder)
    data = load_rig_dir(folder)
    assert data.names == ("left", "right") and data.units == "m"
    np.testing.assert_allclose(data.cam_from_rig.center, [np.zeros(3), c1], atol=1e-12)
    assert len(data.boards) == 1  # the posed frame only, in the rig frame
    np.testing.assert_allclose(np.sort(data.boards[0], axis=0), np.sort(board + [-0.1, 0, 1.0], axis=0), atol=1e-12)
    fig = rig_figure(data, None)
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert "0: left" in texts and "1: right" in texts
    assert "camera 1 at 0.12 m from camera 0" in ax.get_title()
    # each camera's z axis (blue) starts at its centre and points along its optical axis (plot: x, z, -y)
    blue = [ln for ln in ax.lines if ln.get_color() == "b"]
    assert len(blue) == 2
    x, y, z = blue[1].get_data_3d()
    d = np.array([x[1] - x[0], -(z[1] - z[0]), y[1] - y[0]])  # back to rig x, y, z
    np.testing.assert_allclose([x[0], -z[0], y[0]], c1, atol=1e-12)
    np.testing.assert_allclose(d / np.linalg.norm(d), R1[2], atol=1e-12)
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_show_rig_writes_the_figure_and_refuses_the_wrong_folder(tmp_path, capsys):
    folder, *_ = _rig_dir(tmp_path / "rig")
    assert main(["show", "rig", str(folder), "--out", str(tmp_path / "r.png")]) == 0
    # 'all' on a rig's folder is that one figure, so --out names it (it was refused as several)
    assert main(["show", "all", str(folder), "--out", str(tmp_path / "all.png")]) == 0
    assert (tmp_path / "all.png").stat().st_size > 0
    assert (tmp_path / "r.png").stat().st_size > 1000
    assert main(["show", "residuals", str(folder)]) == 2
    assert "is a rig calibration: raycam show rig" in capsys.readouterr().err
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "report.json").write_text(json.dumps({"status": "OK"}))
    assert main(["show", "rig", str(tmp_path / "one")]) == 2
    assert "is not a rig calibration" in capsys.readouterr().err


def test_a_failed_rig_without_poses_is_one_line(tmp_path, capsys):
    folder, *_ = _rig_dir(tmp_path / "rig", right_pose=False)
    assert main(["show", "rig", str(folder), "--out", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "camera(s) 'right' have no cam_from_rig" in err
    assert not (tmp_path / "r.png").exists()


def test_bouguet_stereo_as_a_rig_file_drawn(tmp_path, real_data, capsys):
    """Bouguet's stereo example as a rig file (frame = the image number): calibrated with
    opencv5, the right camera's cam_from_rig t is the toolbox's T within 3 of its standard
    errors, and show rig draws it (docs/images_in_camera_out.md's figure)."""
    import re

    from raycam.capture.datasets import load_bouguet_stereo

    left, right = load_bouguet_stereo(real_data)
    views = [{"name": v.image, "camera": side, "frame": int(re.findall(r"\d+", v.image)[-1]),
              "pixels": v.pixels.tolist(), "points": v.points.tolist()}
             for side, ds in (("left", left), ("right", right)) for v in ds.views]
    (tmp_path / "rig.json").write_text(json.dumps({"format": "raycam-corners", "version": 1, "units": "mm",
                                                   "image_size": [left.width, left.height], "views": views}))
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "rig.json"), "--rig", "--model", "opencv5",
                 "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    ref = left.reference["stereo_results"]
    t = np.array(report["cameras"][1]["cam_from_rig"]["t"])
    assert np.all(np.abs(t - ref["T"]) < 3 * np.array(ref["T_error"])), (t, ref["T"])
    assert main(["show", "rig", str(out), "--out", str(tmp_path / "rig.png")]) == 0
    data = load_rig_dir(out)
    assert data.names == ("left", "right") and len(data.boards) == 14
    np.testing.assert_allclose(data.cam_from_rig.center[1], Pose(np.array(ref["R"]), np.array(ref["T"])).center,
                               atol=1.5)
