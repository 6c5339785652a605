"""The fleet without Dask (workers=0): corners jobs, failures as rows, resume rules, the command."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

import raycam
from raycam.capture.observations import CornerSet
from raycam.cli import main
from raycam.fleet import FleetJob, calibrate_fleet, read_fleet_csv, records_of
from raycam.io.corners import save_corners


def _run(jobs, out, **kw):
    kw.setdefault("figure", False)
    return records_of(calibrate_fleet(jobs, out=out, workers=0, progress=False, **kw))


@pytest.fixture
def corners_file(tmp_path, rng):
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(3.0)), -1).reshape(-1, 2) * 30.0
    points = np.c_[grid, np.zeros(len(grid))]
    pixels = [grid + 100 + rng.normal(size=2) for _ in range(3)]
    path = tmp_path / "lab7.json"
    save_corners(path, CornerSet.from_arrays(pixels, [points] * 3, (640, 480)))
    return path


@pytest.fixture
def no_calibrate_corners(monkeypatch):
    """Every corners job fails (a stand-in calibration that returns a failed status)."""
    failed = SimpleNamespace(success=False, status="STAND_IN", diagnosis="calibrate_corners not available", warnings=())
    monkeypatch.setattr(raycam, "calibrate_corners", lambda corner_set, *, model: failed)


class _FakeCalibration:
    """What the worker uses of a CornerCalibration."""

    success, status, diagnosis, model, warnings = True, "OK", "", "opencv8", ("FEW_VIEWS",)
    candidates = (SimpleNamespace(chosen=True, heldout_rms_px=0.25),)

    def save(self, path):
        with open(path, "w") as f:
            f.write('{"fake": true}')

    def report(self):
        return {"status": self.status}


def _fake_calibrate_corners(calls):
    def calibrate_corners(corner_set, *, model):
        calls.append((len(corner_set.views), model))
        return _FakeCalibration()
    return calibrate_corners


class TestCornersJobs:
    def test_calls_calibrate_corners_with_the_file_and_model(self, tmp_path, corners_file, monkeypatch):
        calls = []
        monkeypatch.setattr(raycam, "calibrate_corners", _fake_calibrate_corners(calls), raising=False)
        recs = _run([FleetJob("lab7", corners=str(corners_file), model="kannala-brandt")], tmp_path / "out")
        assert calls == [(3, "kannala-brandt")]
        r = recs[0]
        assert (r["status"], r["model"], r["heldout_error"], r["heldout_unit"], r["warnings"]) == \
            ("ok", "opencv8", 0.25, "px", "FEW_VIEWS")
        folder = tmp_path / "out" / "cameras" / "lab7"
        assert sorted(p.name for p in folder.iterdir()) == ["camera.json", "log.txt", "report.json", "result.json"]
        # the same content under another path is the same camera: reused
        moved = tmp_path / "moved.json"
        moved.write_bytes(corners_file.read_bytes())
        again = _run([FleetJob("lab7", corners=str(moved), model="kannala-brandt")], tmp_path / "out")
        assert again[0]["reused"] and calls == [(3, "kannala-brandt")]

    @pytest.mark.parametrize("result, reason", [
        (SimpleNamespace(success=False, status="TOO_FEW_VIEWS", diagnosis="3 views, need 4", warnings=()),
         "TOO_FEW_VIEWS: 3 views, need 4"),
        (RuntimeError("boom"), "RuntimeError: boom"),
        (RuntimeError("two\nlines, \"quoted\""), 'RuntimeError: two lines, "quoted"'),
    ])
    def test_a_failing_camera_is_a_row_not_a_failed_run(self, tmp_path, corners_file, monkeypatch, result, reason):
        def calibrate_corners(corner_set, *, model):
            if isinstance(result, Exception):
                print("about to fail")
                raise result
            return result

        monkeypatch.setattr(raycam, "calibrate_corners", calibrate_corners, raising=False)
        recs = _run([FleetJob("lab7", corners=str(corners_file)), FleetJob("pin", device="pinhole", images=5, step=24,
                                                                            model="central")], tmp_path / "out")
        assert [r["status"] for r in recs] == ["failed", "ok"]
        assert recs[0]["reason"] == reason
        folder = tmp_path / "out" / "cameras" / "lab7"
        assert json.loads((folder / "result.json").read_text())["record"]["reason"] == reason
        assert read_fleet_csv(tmp_path / "out" / "fleet.csv")[0]["reason"] == reason
        assert recs[1]["model"] == "central" and math.isnan(recs[1]["heldout_error"])  # one model: no held-out

    def test_bad_corners_file_names_the_manifest_path(self, tmp_path, monkeypatch):
        monkeypatch.setattr(raycam, "calibrate_corners", _fake_calibrate_corners([]), raising=False)
        bad = tmp_path / "bad.json"
        bad.write_text("{nope")
        recs = _run([FleetJob("lab7", corners=str(bad))], tmp_path / "out")
        assert recs[0]["status"] == "failed"
        assert recs[0]["reason"].startswith(f"ValueError: load_corners: {bad} is not valid JSON")

    def test_unreadable_corners_file_is_retried_next_run(self, tmp_path, corners_file, monkeypatch):
        calls = []
        monkeypatch.setattr(raycam, "calibrate_corners", _fake_calibrate_corners(calls), raising=False)
        missing = tmp_path / "later.json"
        recs = _run([FleetJob("lab7", corners=str(missing))], tmp_path / "out")
        assert recs[0]["status"] == "failed" and "cannot read the corners file" in recs[0]["reason"]
        assert not (tmp_path / "out" / "cameras" / "lab7").exists()  # nothing to resume from
        missing.write_bytes(corners_file.read_bytes())
        assert _run([FleetJob("lab7", corners=str(missing))], tmp_path / "out")[0]["status"] == "ok"


class TestResume:
    def test_failed_cameras_are_kept_unless_retried(self, tmp_path, corners_file, no_calibrate_corners):
        jobs = [FleetJob("lab7", corners=str(corners_file))]
        _run(jobs, tmp_path / "out")
        seen = []
        assert _run(jobs, tmp_path / "out", callback=seen.append)[0]["reused"] and not seen
        recs = _run(jobs, tmp_path / "out", callback=seen.append, retry_failed=True)
        assert not recs[0]["reused"] and len(seen) == 1

    def test_leftovers_of_a_crash_are_removed(self, tmp_path, no_calibrate_corners, corners_file):
        stale = tmp_path / "out" / "cameras" / ".lab7.abc123.tmp"
        stale.mkdir(parents=True)
        (stale / "half.json").write_text("{")
        _run([FleetJob("lab7", corners=str(corners_file))], tmp_path / "out")
        assert sorted(p.name for p in (tmp_path / "out" / "cameras").iterdir()) == ["lab7"]

    @pytest.mark.parametrize("damage", ["result", "missing", "format"])
    def test_an_invalid_folder_is_computed_again(self, tmp_path, corners_file, no_calibrate_corners, damage):
        jobs = [FleetJob("lab7", corners=str(corners_file))]
        _run(jobs, tmp_path / "out")
        folder = tmp_path / "out" / "cameras" / "lab7"
        if damage == "result":
            (folder / "result.json").write_text("{")
        elif damage == "missing":
            (folder / "log.txt").unlink()
        else:
            meta = json.loads((folder / "result.json").read_text())
            meta["version"] = 2
            (folder / "result.json").write_text(json.dumps(meta))
        assert not _run(jobs, tmp_path / "out")[0]["reused"]


class TestArguments:
    @pytest.mark.parametrize("kwargs, match", [
        ({"client": object(), "scheduler": "tcp://127.0.0.1:1"}, "client or scheduler, not both"),
        ({"workers": -1}, "workers must be a non-negative integer"),
        ({"workers": 0, "scheduler": "tcp://127.0.0.1:1"}, "workers sizes a local cluster"),
        ({"workers": 2, "client": object()}, "workers sizes a local cluster"),
    ])
    def test_exceptions(self, tmp_path, kwargs, match):
        with pytest.raises(ValueError, match=match):
            calibrate_fleet([FleetJob("a", device="pinhole")], out=tmp_path, **kwargs)
        with pytest.raises(ValueError, match="no jobs"):
            calibrate_fleet([], out=tmp_path)


class TestCommand:
    def test_manifest_to_fleet_csv_summary_and_figure(self, tmp_path, capsys, corners_file, no_calibrate_corners):
        manifest = tmp_path / "fleet.csv"
        manifest.write_text(f"camera_id,device,corners,images,step,seed\npin,pinhole,,5,24,1\nfish,fisheye,,5,24,2\n"
                            f"lab7,,{corners_file.name},,,\n")
        out = tmp_path / "res"
        assert main(["calibrate-fleet", str(manifest), "--out", str(out), "--workers", "0", "--quiet"]) == 0
        text = capsys.readouterr().out
        assert "3 cameras: 2 ok, 1 failed; 0 reused" in text and "central" in text
        assert "lab7                 STAND_IN: calibrate_corners not available" in text
        rows = read_fleet_csv(out / "fleet.csv")
        assert [(r["camera_id"], r["status"]) for r in rows] == [("pin", "ok"), ("fish", "ok"), ("lab7", "failed")]
        assert (out / "fleet.csv").read_text().startswith("# generated by raycam ")
        assert (out / "fleet_heldout.png").stat().st_size > 5000
        report = json.loads((out / "cameras" / "pin" / "report.json").read_text())
        assert report["generated_by"].endswith("raycam calibrate --device pinhole --images 5 --step 24 --noise-px 0.2 "
                                               "--target grid --seed 1 --model both --threads 1 --out cameras/pin --quiet "
                                               "--no-figure")  # the route, as a command
        assert main(["calibrate-fleet", str(manifest), "--out", str(out), "--workers", "0", "--quiet"]) == 0
        assert "3 reused from a previous run, 0 computed now" in capsys.readouterr().out

    def test_user_errors_exit_2(self, tmp_path, capsys):
        bad = tmp_path / "m.csv"
        bad.write_text("camera_id,device\na,nope\n")
        assert main(["calibrate-fleet", str(bad), "--out", str(tmp_path / "o")]) == 2
        assert "device must be one of" in capsys.readouterr().err
        assert main(["calibrate-fleet", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
        assert main(["calibrate-fleet", str(bad), "--out", str(tmp_path / "o"), "--workers", "-1"]) == 2
        assert "--workers must be from 0 to" in capsys.readouterr().err
        assert main(["calibrate-fleet", str(bad), "--out", str(tmp_path / "o"), "--workers", "2",
                     "--scheduler", "tcp://127.0.0.1:1"]) == 2
        assert "does not go with --scheduler" in capsys.readouterr().err

    def test_all_failed_exits_1(self, tmp_path, corners_file, no_calibrate_corners, capsys):
        manifest = tmp_path / "m.json"
        manifest.write_text(json.dumps([{"camera_id": "lab7", "corners": str(corners_file)}]))
        assert main(["calibrate-fleet", str(manifest), "--out", str(tmp_path / "o"), "--workers", "0", "--quiet",
                     "--no-figure"]) == 1
        assert not (tmp_path / "o" / "fleet_heldout.png").exists()


def test_histogram_one_panel_per_unit(tmp_path):
    pytest.importorskip("matplotlib")
    from raycam.viz.fleet import heldout_histogram

    def rec(status, model, err, unit):
        return {"status": status, "model": model, "heldout_error": err, "heldout_unit": unit}

    recs = [rec("ok", "central", 0.1, "%scene"), rec("ok", "noncentral", 0.3, "%scene"), rec("ok", "opencv8", 0.4, "px"),
            rec("ok", "central", math.inf, "%scene"), rec("ok", "central", math.nan, ""), rec("failed", "", math.nan, "")]
    path = heldout_histogram(recs, tmp_path / "h.png")
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.shape[1] > 1.8 * img.shape[0]  # two panels side by side
    assert heldout_histogram(recs[-2:], tmp_path / "none.png").stat().st_size > 1000  # no error to draw: says so


def test_the_table_is_a_dataframe_when_pandas_is_installed(tmp_path, monkeypatch, corners_file, no_calibrate_corners):
    import sys
    import types

    from raycam.fleet import RECORD_FIELDS

    class DataFrame:
        def __init__(self, records, columns):
            self.records, self.columns = records, columns

        @classmethod
        def from_records(cls, records, columns):
            return cls(records, columns)

        def to_dict(self, orient):
            assert orient == "records"
            return self.records

    monkeypatch.setitem(sys.modules, "pandas", types.SimpleNamespace(DataFrame=DataFrame))
    table = calibrate_fleet([FleetJob("lab7", corners=str(corners_file))], out=tmp_path, workers=0, progress=False,
                            figure=False)
    assert isinstance(table, DataFrame) and table.columns == list(RECORD_FIELDS)
    assert records_of(table)[0]["reason"] == "STAND_IN: calibrate_corners not available"


def test_a_corners_job_runs_the_real_corner_calibration(tmp_path):
    """No fake: a simulated unified camera's corners through the fleet, checked against the truth."""
    from raycam.models import UnifiedOmni
    from raycam.sim.corner_views import simulate_corner_views

    truth = UnifiedOmni(640, 480, 0.8, 300.0, 300.0, 320.0, 240.0)
    corners, _ = simulate_corner_views(truth, 10, np.random.default_rng(5), noise_px=0.2, max_angle_rad=1.0)
    path = tmp_path / "cam.json"
    save_corners(path, corners)
    rec = _run([FleetJob("cam", corners=str(path))], tmp_path / "out")[0]
    assert rec["status"] == "ok", rec["reason"]
    assert rec["heldout_unit"] == "px" and 0.1 < rec["heldout_error"] < 0.5  # ~ the 0.2 px noise, held out
    folder = tmp_path / "out" / "cameras" / "cam"
    report = json.loads((folder / "report.json").read_text())
    assert report["model"] == rec["model"] and report["success"]
    cam = raycam.load_camera(str(folder / "camera.json"))
    seen = np.concatenate([v.pixels for v in corners.views])  # compare where the boards were seen
    lo, hi = seen.min(0) + 20, seen.max(0) - 20
    q = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 8), np.linspace(lo[1], hi[1], 6)), -1).reshape(-1, 2)
    d_true, d_cal = truth.unproject(q)[0], cam.unproject(q)[0]
    # the calibrated frame is the model's own: compare the ray bundles up to a rotation
    U, _, Vt = np.linalg.svd(d_cal.T @ d_true)
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    angle = np.degrees(np.arccos(np.clip(np.sum(d_true @ R.T * d_cal, 1), -1, 1)))
    # a small board 500 units away leaves the focal length weakly determined (0.26 deg at worst
    # measured); a wrong model or frame is degrees off
    assert angle.max() < 0.5, angle.max()


def test_an_images_job_detects_then_calibrates(tmp_path):
    """Rendered chessboard images of a known pinhole (f = 1.2 x width) through an images job:
    corners.json kept, the focal length recovered; a changed image makes the job run again."""
    cv2 = pytest.importorskip("cv2")
    from raycam.capture.boards import parse_board
    from raycam.sim.board_images import board_homography, render_board

    board = parse_board("chessboard:7x5:20mm")
    shots = tmp_path / "shots"
    shots.mkdir()
    for k, (tilt, roll) in enumerate([(-35, 5), (-20, -15), (0, 25), (15, -5), (30, 10), (40, -20)]):
        img, _ = render_board(board, board_homography(board, 320, 240, tilt_deg=tilt, roll_deg=roll), 320, 240,
                              supersample=2)
        cv2.imwrite(str(shots / f"img{k}.png"), img)
    job = FleetJob("cam", image_glob=str(shots / "*.png"), board="chessboard:7x5:20mm", model="opencv8")
    rec = _run([job], tmp_path / "out")[0]
    assert rec["status"] == "ok", rec["reason"]
    folder = tmp_path / "out" / "cameras" / "cam"
    assert len(raycam.load_corners(folder / "corners.json")) == 6
    cam = raycam.load_camera(str(folder / "camera.json"))
    assert abs(cam.fx / (1.2 * 320) - 1) < 0.02
    assert _run([job], tmp_path / "out")[0]["reused"]
    cv2.imwrite(str(shots / "img0.png"), np.flipud(cv2.imread(str(shots / "img0.png"))))
    assert not _run([job], tmp_path / "out")[0]["reused"]


def test_images_job_checks(tmp_path):
    with pytest.raises(ValueError, match="image_glob and board go together"):
        FleetJob("cam", image_glob="x/*.png")
    with pytest.raises(ValueError, match="exactly one of device, corners and image_glob"):
        FleetJob("cam", corners="c.json", image_glob="x/*.png", board="chessboard:7x5:20mm")
    with pytest.raises(ValueError, match="board"):
        FleetJob("cam", image_glob="x/*.png", board="chessboard:7")
    rec = _run([FleetJob("cam", image_glob=str(tmp_path / "none*.png"), board="chessboard:7x5:20mm")],
               tmp_path / "out")[0]
    assert rec["status"] == "failed" and "cannot read the images: no image matches" in rec["reason"]


def test_ctrl_c_inside_an_in_process_camera_stops_the_fleet(tmp_path, monkeypatch):
    """raycam calibrate turns Ctrl-C into exit 130 (no traceback); run in-process by a fleet
    worker, that must stop the fleet, not be recorded as one failed camera."""
    import io

    import raycam.cli
    from raycam.fleet import worker

    monkeypatch.setattr(raycam.cli, "main", lambda argv: 130)
    job = {"camera_id": "c0", "kind": "simulated", "device": "pinhole", "images": 8, "step": 4, "noise_px": 0.2,
           "target": "grid", "seed": 0, "model": "central"}
    with pytest.raises(KeyboardInterrupt):
        worker._simulated(job, tmp_path, io.StringIO())
