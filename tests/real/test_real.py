"""Generic calibration of real third-party data (skipped cleanly without ../shared/data/real).

The thresholds are the measured values (docs/real_data.md, with the commands) plus a margin.
"""

from pathlib import Path

import numpy as np
import pytest

from raycam.calib.pipeline import calibrate
from raycam.capture.datasets import (
    TargetDataset,
    TargetView,
    load_babelcalib,
    load_bouguet_mono,
    load_bouguet_stereo,
    load_ocamcalib,
)
from raycam.calib import calibrate_rig
from raycam.capture.real import (
    dataset_correspondences,
    evaluate_held_out,
    board_frames,
    camera_side,
    lattice_indices,
    rig_centres,
    sample_grid,
)


# ------------------------------------------------------------------ synthetic (no data needed)

def _two_boards():
    """Two 6 x 5 boards (step 20) on the faces x = 0 and z = 0 of a cube, 20 from the edge."""
    g = np.stack(np.meshgrid(np.arange(6), np.arange(5)), -1).reshape(-1, 2) * 20.0 + 20.0
    return np.r_[np.c_[g, np.zeros(len(g))], np.c_[np.zeros(len(g)), g[:, 1], g[:, 0]]]


def _pinhole_dataset(rng, width=320, height=240, n_views=3, shift=0.0, target=None):
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    if target is None:
        g = np.stack(np.meshgrid(np.arange(8), np.arange(6)), -1).reshape(-1, 2) * 20.0
        target = np.c_[g, np.zeros(len(g))]
    views, poses = [], []
    for j in range(n_views):
        a = rng.normal(size=3) * 0.15
        from raycam.geometry import so3_exp

        R = so3_exp(a)
        t = np.array([-70.0 + shift, -50.0, 400.0 + 30 * j])
        Xc = target @ R.T + t
        x = Xc @ K.T
        views.append(TargetView(f"v{j}", x[:, :2] / x[:, 2:], target.copy(), np.arange(len(target))))
        poses.append((R, t))
    return TargetDataset("synthetic", width, height, views, target, "mm", "raycam", Path(".")), K, poses


def test_lattice_indices_and_errors():
    P = np.array([[0, 0, 0], [30, 0, 0], [0, 30, 0], [60, 30, 0.0]])
    np.testing.assert_array_equal(lattice_indices(P), [[0, 0], [0, 1], [1, 0], [1, 2]])
    with pytest.raises(ValueError, match="lattice_indices: points must lie on z = 0"):
        lattice_indices(P + [0, 0, 1.0])
    with pytest.raises(ValueError, match="lattice_indices: points are not on a square lattice"):
        lattice_indices(np.r_[P, [[10.0, 0, 0]]], spacing=30.0)
    with pytest.raises(ValueError, match=r"lattice_indices: points must have shape \(K,3\)"):
        lattice_indices(P[:, :2])
    with pytest.raises(ValueError, match="sample_grid: step must be >= 1"):
        sample_grid(10, 10, 0)


def test_sample_pixels_see_the_exact_target_point(rng):
    """A pinhole sees a plane through a homography, so the per-cell homography interpolation is
    exact: each sample pixel's interpolated target point projects back onto that pixel."""
    ds, K, poses = _pinhole_dataset(rng)
    corr = dataset_correspondences(ds, step=7, method="homography")
    assert corr.planar and corr.n_images == 3
    for im, (R, t) in zip(corr.images, poses):
        assert len(im) > 100
        x = (im.object_points @ R.T + t) @ K.T
        np.testing.assert_allclose(x[:, :2] / x[:, 2:], corr.pixel_positions[im.pixel_ids], atol=1e-9)


def test_board_frames_split_a_cube_target():
    P = _two_boards()
    boards = board_frames(P)
    assert sorted(len(i) for i, _, _ in boards) == [30, 30]
    for idx, origin, axes in boards:
        np.testing.assert_allclose(axes @ axes.T, np.eye(2), atol=1e-12)
        local = (P[idx] - origin) @ axes.T
        np.testing.assert_allclose(origin + local @ axes, P[idx], atol=1e-12)
        assert np.allclose(local / 20.0, np.rint(local / 20.0))  # lattice aligned
    with pytest.raises(ValueError, match="board_frames: the corners of a board are not coplanar"):
        bent = P[:30].copy()
        bent[bent[:, 1] == 100.0, 2] = 5.0  # one row lifted off the plane, still neighbours
        board_frames(bent)


def test_cube_target_sample_pixels_are_exact(rng):
    """Per board, the homography interpolation is exact for a pinhole; the points are returned
    in the 3D target frame, on the right board."""
    ds, K, poses = _pinhole_dataset(rng, target=_two_boards())
    corr = dataset_correspondences(ds, step=5, method="homography")
    assert not corr.planar
    for im, (R, t) in zip(corr.images, poses):
        assert len(im) > 50
        on_a_face = np.isclose(im.object_points[:, 0], 0) | np.isclose(im.object_points[:, 2], 0)
        assert on_a_face.all()
        x = (im.object_points @ R.T + t) @ K.T
        np.testing.assert_allclose(x[:, :2] / x[:, 2:], corr.pixel_positions[im.pixel_ids], atol=1e-9)


def test_camera_side_from_image_orientation(rng):
    """The synthetic pinhole looks at the grid from its -z side; turning the target frame by
    180 degrees about x (same pixels) puts the camera on the +z side, and the conversion turns
    it back so that the planar methods see the camera on the -z side."""
    ds, K, poses = _pinhole_dataset(rng)
    assert camera_side(ds) == "-z"
    flip = np.diag([1.0, -1.0, -1.0])
    turned = TargetDataset("turned", ds.width, ds.height,
                           [TargetView(v.image, v.pixels, v.points @ flip, v.point_ids) for v in ds.views],
                           ds.target_points @ flip, "mm", "raycam", Path("."))
    assert camera_side(turned) == "+z"
    a = dataset_correspondences(ds, step=9, method="homography")
    b = dataset_correspondences(turned, step=9, method="homography")
    assert b.metadata["target_frame_rotation"] == flip.tolist()
    for ia, ib in zip(a.images, b.images):
        np.testing.assert_array_equal(ia.pixel_ids, ib.pixel_ids)
        np.testing.assert_allclose(ia.object_points, ib.object_points, atol=1e-9)
    with pytest.raises(ValueError, match="dataset_correspondences: side must be one of"):
        dataset_correspondences(ds, side="front")


def test_rig_images_side_by_side(rng):
    left, K, poses = _pinhole_dataset(rng)
    right, _, _ = _pinhole_dataset(np.random.default_rng(1), shift=-40.0)
    corr = dataset_correspondences([left, right], step=8, method="homography", views=[0, 2])
    n_half = len(sample_grid(left.width, left.height, 8))
    assert corr.n_pixels == 2 * n_half and corr.metadata["widths"] == [320, 320]
    np.testing.assert_array_equal(corr.pixel_positions[n_half:], sample_grid(320, 240, 8) + [320, 0])
    alone = dataset_correspondences(right, step=8, method="homography", views=[0, 2])
    for both, one in zip(corr.images, alone.images):
        sel = both.pixel_ids >= n_half
        np.testing.assert_array_equal(both.pixel_ids[sel] - n_half, one.pixel_ids)
        np.testing.assert_allclose(both.object_points[sel], one.object_points, atol=1e-12)
    with pytest.raises(ValueError, match="dataset_correspondences: the data sets of a rig must have the same number"):
        dataset_correspondences([left, _pinhole_dataset(rng, n_views=2)[0]])
    with pytest.raises(ValueError, match=r"dataset_correspondences: views must be in \[0, 3\)"):
        dataset_correspondences(left, views=[3])
    with pytest.raises(ValueError, match="dataset_correspondences: method must be one of"):
        dataset_correspondences(left, method="spline")


# ------------------------------------------------------------------ real data

def _opencv_held_out(ds, train, test):
    cv2 = pytest.importorskip("cv2")
    obj = [ds.views[j].points.astype(np.float32) for j in train]
    img = [ds.views[j].pixels.astype(np.float32) for j in train]
    _, K, dist, _, _ = cv2.calibrateCamera(obj, img, (ds.width, ds.height), None, None)
    e = []
    for j in test:
        v = ds.views[j]
        _, rv, tv = cv2.solvePnP(v.points, v.pixels, K, dist)
        p, _ = cv2.projectPoints(v.points, rv, tv, K, dist)
        e.append(np.linalg.norm(p.reshape(-1, 2) - v.pixels, axis=1))
    e = np.concatenate(e)
    return float(np.sqrt(np.mean(e ** 2)))


def test_bouguet_mono_held_out_matches_opencv(real_data):
    """Generic central calibration on views 1-20, poses of views 21-25 re-estimated with the
    calibration fixed. Measured: 0.172 px over 760 of 780 corners; OpenCV 0.171 px."""
    ds = load_bouguet_mono(real_data)
    train, test = range(20), range(20, 25)
    corr = dataset_correspondences(ds, step=16, views=train)
    cal = calibrate(corr, model="central")
    assert cal.success and cal.posed.all()
    assert cal.statistics.rms < 0.15  # mm; measured 0.096
    ev = evaluate_held_out(cal.to_camera(corr, ds.width, ds.height), [ds.views[j] for j in test])
    assert ev.n_points >= 0.95 * (ev.n_points + ev.n_missing)
    assert all(v.success for v in ev.views)
    cv_rms = _opencv_held_out(ds, train, test)
    assert ev.rms_px < 0.22
    assert ev.rms_px < 1.2 * cv_rms
    # the rays against Bouguet's reference rays of the same pixels, after the best rotation
    import cv2
    from raycam.geometry import project_to_so3

    ref = ds.reference["20img"]
    K = np.array([[ref["fc"][0], 0, ref["cc"][0]], [0, ref["fc"][1], ref["cc"][1]], [0, 0, 1]])
    D = cal.rays.directions[cal.valid]
    x = cv2.undistortPoints(corr.pixel_positions[cal.valid].reshape(-1, 1, 2), K, np.asarray(ref["kc"])).reshape(-1, 2)
    d_ref = np.c_[x, np.ones(len(x))] / np.linalg.norm(np.c_[x, np.ones(len(x))], axis=1, keepdims=True)
    R = project_to_so3(D.T @ d_ref)
    ang = np.degrees(np.arccos(np.clip(np.sum(d_ref @ R.T * D, axis=1), -1, 1)))
    assert np.median(ang) < 0.03 and ang.max() < 0.1  # measured 0.015 and 0.043 deg


def test_babelcalib_plane_held_out(real_data):
    """Train split -> test split of BabelCalib's OV fisheye plane (step 16, per-cell
    homographies to keep it fast). Measured 0.499 px; 0.430 px at step 10 with "poly"."""
    train, test = load_babelcalib("ov_plane", "train", real_data), load_babelcalib("ov_plane", "test", real_data)
    corr = dataset_correspondences(train, step=16, method="homography")
    cal = calibrate(corr, model="central")
    assert cal.success and cal.posed.all()
    ev = evaluate_held_out(cal.to_camera(corr, train.width, train.height), test.views)
    assert all(v.success for v in ev.views)
    assert ev.n_points >= 0.95 * (ev.n_points + ev.n_missing)  # measured 2638 of 2723
    assert ev.rms_px < 0.6  # measured 0.499


def test_babelcalib_cube_held_out(real_data):
    """The cube (4 boards, a 3D object per image) with the central 3D linear method. Measured
    at step 16 (homography): 15/15 posed, held-out 0.377 px over 1273 of 1446 corners."""
    train, test = load_babelcalib("ov_cube", "train", real_data), load_babelcalib("ov_cube", "test", real_data)
    corr = dataset_correspondences(train, step=16, method="homography")
    assert not corr.planar
    cal = calibrate(corr, model="central")
    assert cal.success and cal.posed.all() and cal.linear.method == "central_3d"
    ev = evaluate_held_out(cal.to_camera(corr, train.width, train.height), test.views)
    assert all(v.success for v in ev.views)
    assert ev.n_points >= 0.85 * (ev.n_points + ev.n_missing)
    assert ev.rms_px < 0.5
    # the non-central model: central start, a better fit, a worse prediction (overfitting;
    # measured at step 10 / poly: 0.017 % vs 0.020 %, held-out 0.98 px vs 0.32 px)
    nc = calibrate(corr, model="noncentral")
    assert nc.success and nc.posed.all() and "central model" in nc.diagnosis
    assert nc.statistics.rms < cal.statistics.rms
    ev_nc = evaluate_held_out(nc.to_camera(corr, train.width, train.height), test.views)
    assert ev_nc.rms_px > ev.rms_px


def test_catadioptric_coverage_limits_the_generic_method(real_data):
    """The OCamCalib/Mei sets put the board at different places around the mirror: no sample
    pixel is seen in more than 3 views, so free (non-central) lines are determined only where
    3 views overlap. The pipeline then starts from the central model (CAMERA_CENTRAL from the
    linear method) and refines non-centrally."""
    ds = load_ocamcalib("VMRImage", real_data)
    corr = dataset_correspondences(ds, step=8)
    _, V = corr.dense()
    seen = V.sum(axis=0)
    assert seen.max() == 3 and 100 < (seen == 3).sum() < 400  # measured 218
    central = calibrate(corr, model="central")
    nonc = calibrate(corr, model="noncentral")
    assert central.success and central.posed.sum() == 8  # views 2 and 3 overlap only each other
    assert nonc.success and "initialised with the central model" in nonc.diagnosis
    # on the same observations the free lines fit at least as well as rays through one centre
    assert nonc.statistics.rms <= central.statistics.rms
    assert central.statistics.rms_percent < 0.05 and nonc.statistics.rms_percent < 0.05  # measured 0.019, 0.010

    mei = load_ocamcalib("Mei_paracatadioptric", real_data)
    _, Vm = dataset_correspondences(mei, step=8).dense()
    assert Vm.sum(axis=0).max() == 3 and (Vm.sum(axis=0) == 3).sum() < 60  # measured 29


def test_bouguet_stereo_as_one_noncentral_camera(real_data):
    """Left and right images side by side as ONE non-central camera (per-camera central start,
    joint non-central adjustment). Measured at step 16: all 14 pairs posed, RMS 0.093 mm, the
    centres of the two halves 99.68 mm apart; Bouguet's stereo T is 99.81 mm."""
    left, right = load_bouguet_stereo(real_data)
    rig = calibrate_rig([left, right], step=16)
    assert rig.posed.all() and rig.bundle.rms < 0.15
    corr = dataset_correspondences([left, right], step=16)
    centres, rms, n = rig_centres(rig, corr)
    assert (n > 300).all() and (rms < 1.0).all()  # mm; measured 0.50, 0.60
    ref = left.reference["stereo_results"]
    T = np.linalg.norm(ref["T"])
    assert abs(np.linalg.norm(centres[1] - centres[0]) - T) < 0.005 * T
    # each half's frame: the rotation mapping Bouguet's rays of the same pixels onto ours
    cv2 = pytest.importorskip("cv2")
    from raycam.geometry import project_to_so3, so3_log

    u = corr.pixel_positions[:, 0]
    rot = []
    for k, side in enumerate(("left", "right")):
        sel = rig.valid & ((u >= left.width) == (k == 1))
        Kk = np.array([[ref[f"fc_{side}"][0], 0, ref[f"cc_{side}"][0]], [0, ref[f"fc_{side}"][1], ref[f"cc_{side}"][1]], [0, 0, 1]])
        x = cv2.undistortPoints((corr.pixel_positions[sel] - [k * left.width, 0]).reshape(-1, 1, 2), Kk,
                                np.asarray(ref[f"kc_{side}"])).reshape(-1, 2)
        d_ref = np.c_[x, np.ones(len(x))] / np.linalg.norm(np.c_[x, np.ones(len(x))], axis=1, keepdims=True)
        R = project_to_so3(rig.rays.directions[sel].T @ d_ref)
        ang = np.arccos(np.clip(np.sum(d_ref @ R.T * rig.rays.directions[sel], axis=1), -1, 1))
        assert np.degrees(np.median(ang)) < 0.1  # measured 0.048, 0.044 deg (a mirrored camera: 17 deg)
        rot.append(R)
    R_rl, T_rl = rot[1].T @ rot[0], rot[1].T @ (centres[0] - centres[1])
    assert np.linalg.norm(T_rl - ref["T"]) < 1.0  # mm; measured 0.30
    assert np.degrees(np.linalg.norm(so3_log(np.asarray(ref["R"]).T @ R_rl))) < 0.2  # measured 0.069 deg
    with pytest.raises(ValueError, match="calibrate_rig: datasets must hold >= 2 cameras"):
        calibrate_rig([left])


def test_cli_calibrate_dataset(real_data, tmp_path, capsys):
    from raycam.cli import main

    rc = main(["calibrate-dataset", "vmrimage", "--model", "central", "--step", "16", "--quiet",
               "--root", str(real_data), "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "camera_central.json").exists() and (tmp_path / "report.json").exists()
    assert "central" in capsys.readouterr().out
    assert main(["calibrate-dataset", "vmrimage", "--step", "0", "--root", str(real_data), "--out", str(tmp_path)]) == 2


def test_cli_calibrate_dataset_that_fails_writes_nothing(real_data, tmp_path, capsys, monkeypatch):
    # before: report.json of the failure written into --out, as if it were a result
    import raycam.cli._output as output
    from raycam.cli import main

    monkeypatch.setattr(output, "usable", lambda cal: (False, "TOO_SPARSE", "forced by the test"))
    out = tmp_path / "cal"
    rc = main(["calibrate-dataset", "vmrimage", "--model", "central", "--step", "16", "--quiet",
               "--root", str(real_data), "--out", str(out)])
    assert rc == 1 and not out.exists()
    assert "calibration failed: nothing written" in capsys.readouterr().out
