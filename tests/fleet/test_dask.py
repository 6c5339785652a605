"""The issue's three tests: a fleet on a 2-worker LocalCluster checked against the ground truth,
a worker killed mid-run, and a re-run that computes nothing."""

from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from raycam import sim  # noqa: E402
from raycam.fleet import calibrate_fleet, read_fleet_csv, records_of  # noqa: E402
from raycam.fleet.runner import local_cluster  # noqa: E402
from raycam.models import GenericCamera  # noqa: E402

from _fleet_sim import FLEET, comparable, fleet_jobs, kabsch_angles_deg  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    """One 2-worker LocalCluster (processes, one thread each) for the module; the tests that kill
    workers leave it with 2 workers again (the nannies restart them)."""
    with local_cluster(2) as c, distributed.Client(c) as client:
        yield c, client


def _set_allowed_failures(n, dask_scheduler=None):
    before = dask_scheduler.allowed_failures
    dask_scheduler.allowed_failures = n
    return before


@pytest.fixture(scope="module")
def fleet_run(cluster, tmp_path_factory):
    out = tmp_path_factory.mktemp("fleet")
    table = calibrate_fleet(fleet_jobs(), cluster[1], out=out, progress=False)
    return out, records_of(table)


def test_eight_cameras_on_two_workers_match_the_ground_truth(fleet_run):
    out, records = fleet_run
    assert [r["camera_id"] for r in records] == [cid for cid, _, _ in FLEET]
    assert read_fleet_csv(out / "fleet.csv") == records
    assert len({r["worker"] for r in records}) == 2  # both workers took cameras
    for (cid, dev_name, _), r in zip(FLEET, records):
        assert r["status"] == "ok", (cid, r["reason"])
        assert not r["reused"] and r["time_s"] > 0
        # the held-out prediction error of a 0.2 px session: a fraction of a percent of the scene
        assert 0 < r["heldout_error"] < 1.5 and r["heldout_unit"] == "%scene", cid
        folder = out / "cameras" / cid
        assert (folder / f"camera_{r['model']}.json").exists() and (folder / "log.txt").exists()
        meta = json.loads((folder / "result.json").read_text())
        assert meta["job"]["device"] == dev_name and meta["record"]["model"] == r["model"]
        # the route's own comparison with the true rays and poses
        assert r["truth_ray_angle_deg"] < 2.0, cid
        dev = sim.device(dev_name)
        if dev_name == "stereo-rig":  # two centres 12 cm apart: the non-central model predicts better
            assert r["model"] == "noncentral"
            continue
        assert r["model"] == "central", cid
        # independently of the route: the calibrated directions are the device's, up to a rotation
        cam = GenericCamera.load(str(folder / "camera_central.json"))
        px = cam.grid.pixels().reshape(-1, 2)[cam.mask.ravel()]
        mine = cam.directions.reshape(-1, 3)[cam.mask.ravel()]
        truth, ok = dev.rays(px)
        assert ok.mean() > 0.95
        ang = kabsch_angles_deg(mine[ok], truth.directions[ok])
        assert np.median(ang) < 2.0 and len(ang) >= 15, (cid, np.median(ang), len(ang))
    assert not list((out / "cameras").glob(".*"))  # no temporary folder left


def test_rerun_recomputes_nothing(fleet_run, cluster):
    out, first = fleet_run
    stamps = {p: p.stat().st_mtime_ns for p in (out / "cameras").rglob("*")}
    seen = []
    again = records_of(calibrate_fleet(fleet_jobs(), cluster[1], out=out, progress=False, figure=False,
                                       callback=seen.append))
    assert seen == []  # no camera was computed or committed
    assert all(r["reused"] for r in again)
    assert [r["time_s"] for r in again] == pytest.approx([r["time_s"] for r in first], rel=1e-5)
    assert comparable(again) == comparable(first)
    assert {p: p.stat().st_mtime_ns for p in (out / "cameras").rglob("*")} == stamps
    # a damaged folder is not complete and valid: only that camera is computed again
    victim = out / "cameras" / "fish2" / "log.txt"
    victim.write_text("damaged")
    third = records_of(calibrate_fleet(fleet_jobs(), cluster[1], out=out, progress=False, figure=False,
                                       callback=seen.append))
    assert [r["camera_id"] for r in seen] == ["fish2"]
    assert [r["camera_id"] for r in third if not r["reused"]] == ["fish2"]
    assert comparable(third) == comparable(first)
    assert victim.read_text() != "damaged"
    # a changed job (another seed) is another camera: computed again
    jobs = fleet_jobs()
    jobs[0]["seed"] = 5
    fourth = records_of(calibrate_fleet(jobs, cluster[1], out=out, progress=False, figure=False))
    assert [r["camera_id"] for r in fourth if not r["reused"]] == ["pin1"]


def test_killed_worker_gives_the_single_process_result(tmp_path, cluster):
    names = ("pin2", "fish1", "xslit2", "rig1", "fnc1")
    single = records_of(calibrate_fleet(fleet_jobs(names), out=tmp_path / "single", workers=0, progress=False,
                                        figure=False))
    local, client = cluster
    client.wait_for_workers(2)
    killed = []

    def kill_a_busy_worker(_record):
        if killed:
            return
        busy = [addr for addr, keys in client.processing().items() if keys]
        if not busy:
            return
        nanny = next(n for n in local.workers.values() if n.worker_address == busy[0])
        os.kill(nanny.pid, signal.SIGKILL)  # the nanny starts a new worker process
        killed.append(busy[0])

    table = calibrate_fleet(fleet_jobs(names), client, out=tmp_path / "dask", progress=False, figure=False,
                            callback=kill_a_busy_worker)
    assert killed, "no worker was busy when the first camera finished"
    records = records_of(table)
    assert all(r["status"] == "ok" for r in records), [r["reason"] for r in records]
    assert comparable(records) == comparable(single)
    for cid in names:  # identical files: the camera sidecars are named by their SHA-256
        a = sorted(p.name for p in (tmp_path / "single" / "cameras" / cid).iterdir())
        b = sorted(p.name for p in (tmp_path / "dask" / "cameras" / cid).iterdir())
        assert a == b, cid
        ra = json.loads((tmp_path / "single" / "cameras" / cid / "report.json").read_text())
        rb = json.loads((tmp_path / "dask" / "cameras" / cid / "report.json").read_text())
        assert json.dumps(ra["models"], sort_keys=True) == json.dumps(rb["models"], sort_keys=True)
    assert not any(math.isnan(r["heldout_error"]) for r in records)


def test_a_camera_that_kills_its_workers_is_a_failed_row(tmp_path, monkeypatch, cluster):
    import cloudpickle

    import _fleet_sim
    from raycam.fleet import runner

    cloudpickle.register_pickle_by_value(_fleet_sim)  # the workers cannot import the tests
    monkeypatch.setattr(runner, "run_job", _fleet_sim.run_job_or_die)
    jobs = [{"camera_id": "doomed", "device": "pinhole"}] + fleet_jobs(("pin2",))
    client = cluster[1]
    client.wait_for_workers(2)
    before = client.run_on_scheduler(_set_allowed_failures, 0)  # the first death is final
    try:
        recs = records_of(calibrate_fleet(jobs, client, out=tmp_path, progress=False, figure=False))
    finally:
        client.run_on_scheduler(_set_allowed_failures, before)
    assert recs[0]["status"] == "failed" and recs[0]["reason"].startswith("worker lost: KilledWorker"), recs[0]
    assert recs[1]["status"] == "ok"
    assert not (tmp_path / "cameras" / "doomed").exists()  # nothing stored: the next run tries it again
    assert read_fleet_csv(tmp_path / "fleet.csv")[0]["reason"] == recs[0]["reason"]


def test_no_scheduler_at_the_address_is_a_user_error(tmp_path, capsys):
    import dask

    from raycam.cli import main

    manifest = tmp_path / "m.csv"
    manifest.write_text("camera_id,device\na,pinhole\n")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert main(["calibrate-fleet", str(manifest), "--out", str(tmp_path / "o"), "--quiet",
                     "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "raycam calibrate-fleet: error:" in capsys.readouterr().err
    assert [r["status"] for r in read_fleet_csv(tmp_path / "o" / "fleet.csv")] == ["pending"]


def test_the_command_starts_its_own_local_cluster(tmp_path, capsys):
    from raycam.cli import main

    manifest = tmp_path / "m.json"
    manifest.write_text(json.dumps([{"camera_id": "pin", "device": "pinhole", "images": 5, "step": 24,
                                     "model": "central"}]))
    assert main(["calibrate-fleet", str(manifest), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet",
                 "--no-figure"]) == 0
    assert "1 camera: 1 ok, 0 failed" in capsys.readouterr().out
    (rec,) = read_fleet_csv(tmp_path / "o" / "fleet.csv")
    assert rec["status"] == "ok" and rec["worker"].startswith("tcp://127.0.0.1:")
