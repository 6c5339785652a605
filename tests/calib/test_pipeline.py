"""End-to-end generic calibration (seed section 3.2) on simulated devices."""

import dataclasses

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.pipeline import CalibrationOptions, calibrate, choose_initial_images
from raycam.capture import Correspondences, ImageCorrespondences
from raycam.capture.simulated import correspondences_from_observations
from raycam.experiments.evaluation import calibration_errors
from raycam.experiments.sessions import calibration_session


def session(name, n, noise, rng, step=6):
    dev = sim.device(name)
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, n, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step, pixel_noise_px=noise)
    return dev, poses, correspondences_from_observations(obs, dev.width, planar=True)


def test_central_fisheye_noise_free_is_exact(rng):
    dev, poses, corr = session("fisheye", 12, 0.0, rng)
    cal = calibrate(corr, model="central")
    assert cal.success and cal.posed.sum() >= 10
    err = calibration_errors(cal, corr, dev, poses)
    assert err["ray_angle_deg"]["max"] < 1e-5
    assert err["rotation_deg"]["max"] < 1e-9 and err["translation"]["max"] < 1e-10
    assert cal.statistics.rms < 1e-12
    # the incremental extension calibrated far more pixels than the initial linear set
    assert cal.n_calibrated > 1.3 * cal.linear.valid.sum()
    assert [h["step"] for h in cal.history][0] == "linear"


def test_noncentral_axial_device_noise_free_starts_axial(rng):
    # an axial camera: the non-central linear method is degenerate (note D3), so the pipeline
    # starts from the axial linear method and refines non-centrally; exact without noise
    dev, poses, corr = session("fisheye-noncentral", 14, 0.0, rng)
    cal = calibrate(corr, model="noncentral")
    assert cal.success and "axial_planar" in cal.diagnosis and cal.warnings == ()
    err = calibration_errors(cal, corr, dev, poses)
    assert err["rotation_deg"]["max"] < 1e-6
    # every ray is a free line through >= 2 points, exact; pixels seen once get none
    d = _line_errors(cal, corr, dev, poses, cal.valid)
    assert cal.valid.sum() > 300 and np.max(d) < 1e-9
    assert not (cal.valid & (cal.n_observations < 2)).any()


def test_noncentral_nearly_central_device_starts_central_noise_free(rng):
    # a central device given to the non-central model: the non-central linear method reports
    # the nullity of central rays, so the pipeline starts from the central model; exact
    dev, poses, corr = session("fisheye", 12, 0.0, rng)
    cal = calibrate(corr, model="noncentral")
    assert cal.success and "CAMERA_CENTRAL" in cal.diagnosis
    err = calibration_errors(cal, corr, dev, poses)
    assert err["rotation_deg"]["max"] < 1e-6
    once = cal.valid & (cal.n_observations == 1)
    assert once.sum() > 0 and np.max(_line_errors(cal, corr, dev, poses, cal.valid)) < 1e-9


def _line_errors(cal, corr, dev, poses, sel):
    """Distance of each selected calibrated line to the true ray, at the true ray's origin and
    0.5 m along it (device frame)."""
    dev_from_ref = poses[cal.reference_image]
    truth, _ = dev.rays(corr.pixel_positions[sel])
    o = dev_from_ref.apply(cal.rays.origins[sel])
    d = dev_from_ref.apply_rotation(cal.rays.directions[sel])
    out = []
    for lam in (0.0, 0.5):
        X = truth.origins + lam * truth.directions
        out.append(np.linalg.norm(np.cross(X - o, d), axis=1))
    return np.max(out, axis=0)


def test_central_noise_statistics(rng):
    dev, poses, corr = session("fisheye", 16, 0.2, rng)
    cal = calibrate(corr, model="central")
    err = calibration_errors(cal, corr, dev, poses)
    # 0.2 px on a 143 px focal length is 0.08 deg per observation; poses of a 0.36 m grid at
    # 0.3-0.8 m come out at a fraction of a degree
    assert cal.success and 0.005 < err["ray_angle_deg"]["median"] < 1.5
    assert err["rotation_deg"]["median"] < 2.0
    assert 1e-4 < cal.statistics.rms < 5e-3


def test_choose_initial_images_prefers_overlap():
    V = np.zeros((5, 100), bool)
    V[0, :60] = V[1, 10:70] = V[2, 20:80] = True  # three images overlapping on 40 pixels
    V[3, 90:] = V[4, 85:] = True
    assert choose_initial_images(V, "noncentral", planar=True)[0] == [0, 1, 2]
    assert choose_initial_images(V, "central", planar=False)[0] in ([0, 1], [1, 2])


def test_failure_is_a_result(rng):
    # three images of one pixel each: nothing can be calibrated linearly
    ims = tuple(ImageCorrespondences(np.array([0]), np.array([[0.1 * j, 0.0, 0.0]])) for j in range(3))
    cal = calibrate(Correspondences(ims, 1, planar=True), model="central")
    assert not cal.success and not cal.valid.any() and "linearly" in cal.diagnosis


def test_errors(rng):
    _, _, corr = session("pinhole", 4, 0.0, rng, step=20)
    with pytest.raises(ValueError, match="model must be one of"):
        calibrate(corr, model="axial")
    with pytest.raises(TypeError, match="corr must be a Correspondences"):
        calibrate("corr")
    with pytest.raises(ValueError, match="at least 3 images"):
        calibrate(corr.subset([0, 1]), model="noncentral")
    with pytest.raises(ValueError, match="min_pose_pixels must be a positive integer"):
        CalibrationOptions(min_pose_pixels=0)
    with pytest.raises(ValueError, match="loss must be one of"):
        CalibrationOptions(loss="l1")


def test_to_camera_round_trip(rng, tmp_path):
    dev, poses, corr = session("fisheye", 8, 0.0, rng)
    cal = calibrate(corr, model="central")
    cam = cal.to_camera(corr, dev.width, dev.height)
    px = corr.pixel_positions[cal.valid]
    rays, ok = cam.rays(px)
    assert ok.mean() > 0.99
    assert np.allclose(np.abs(np.einsum("ij,ij->i", rays.directions[ok], cal.rays.directions[cal.valid][ok])), 1, atol=1e-9)
    cam.save(str(tmp_path / "cam.json"))
    assert (tmp_path / "cam.json").exists()


# --- the generic schedule on synthetic ray sets (raycam.calib.bundle.planar_target_problem) ---

from raycam.sim.ray_point import planar_target_problem, target_chain  # noqa: E402
from raycam.geometry import Pose  # noqa: E402


def _truth_in_gauge(pb, cal):
    """Ground-truth poses and rays in the calibration's frame (its reference image)."""
    ref = pb.poses_true[cal.reference_image].inverse()
    return ref, ref @ pb.poses_true


@pytest.mark.parametrize("model", ["noncentral", "central"])
def test_synthetic_noise_free_from_scratch_is_exact(rng, model):
    pb = planar_target_problem(rng, 1500, n_poses=7, central=model == "central", noise=0.0)
    cal = calibrate(pb.correspondences(), model=model)
    assert cal.success and cal.posed.all() and "rejected" not in cal.diagnosis
    ref, truth = _truth_in_gauge(pb, cal)
    ang, dt = truth.distance_to(cal.ref_from_object)
    assert ang.max() < 1e-9 and dt.max() < 1e-9
    v = cal.valid
    assert v.mean() > 0.99  # non-central: a few pixels whose two points nearly coincide stay out
    d_true = ref.apply_rotation(pb.rays_true.directions)[v]
    o_true = ref.apply(pb.rays_true.origins)[v]
    assert np.max(np.linalg.norm(cal.rays.directions[v] - d_true, axis=1)) < 1e-9  # oriented too
    assert np.max(np.linalg.norm(np.cross(cal.rays.origins[v] - o_true, d_true), axis=1)) < 1e-9
    if model == "central":
        assert np.linalg.norm(cal.centre - ref.apply(pb.centre_true)) < 1e-9
    # half-rays: every observation in front of its ray's origin
    ok = v[pb.ray_index]
    X = Pose(cal.ref_from_object.R[pb.pose_index], cal.ref_from_object.t[pb.pose_index], check=False).apply(pb.object_points)
    lam = np.einsum("mi,mi->m", X[ok] - cal.rays.origins[pb.ray_index[ok]], cal.rays.directions[pb.ray_index[ok]])
    assert lam.min() > 0


def test_synthetic_noisy_accuracy(rng):
    sigma = 1e-4
    pb = planar_target_problem(rng, 1500, n_poses=7, noise=sigma)
    cal = calibrate(pb.correspondences(), model="noncentral")
    assert cal.posed.all()
    _, truth = _truth_in_gauge(pb, cal)
    ang, dt = truth.distance_to(cal.ref_from_object)
    assert np.rad2deg(ang.max()) < 0.2 and dt.max() < 1e-3
    assert 0.6 * sigma < cal.statistics.rms < 1.4 * sigma
    assert all(h["rms"] < 2 * sigma for h in cal.history if h["step"] == "added")


def _non_initial_image(pb):
    V = pb.correspondences().dense()[1]
    init = choose_initial_images(V, "noncentral", planar=True)[0]
    return next(k for k in range(len(V)) if k not in init)


def test_image_with_few_calibrated_pixels_is_not_posed(rng):
    pb = planar_target_problem(rng, 800, n_poses=6, noise=0.0)
    j = _non_initial_image(pb)
    keep = (pb.pose_index != j) | (np.cumsum(pb.pose_index == j) <= 10)  # 10 pixels < min_pose_pixels
    pb = dataclasses.replace(pb, ray_index=pb.ray_index[keep], pose_index=pb.pose_index[keep],
                             object_points=pb.object_points[keep])
    cal = calibrate(pb.correspondences(), model="noncentral")
    assert cal.success and not cal.posed[j] and np.isnan(cal.ref_from_object.R[j]).all() and cal.posed.sum() == 5


def test_image_with_wrong_correspondences_is_rejected(rng):
    pb = planar_target_problem(rng, 800, n_poses=6, noise=0.0)
    j = _non_initial_image(pb)
    P = pb.object_points.copy()
    sel = np.flatnonzero(pb.pose_index == j)
    P[sel] = P[rng.permutation(sel)]  # scrambled: no pose explains them
    cal = calibrate(dataclasses.replace(pb, object_points=P).correspondences(), model="noncentral")
    assert not cal.posed[j] and cal.posed.sum() == 5 and f"[{j}] rejected" in cal.diagnosis
    # tried again after every image added since its first rejection, rejected each time
    steps = [(h["step"], h.get("image")) for h in cal.history]
    first = steps.index(("rejected", j))
    assert steps.count(("rejected", j)) == 1 + sum(st == "added" for st, _ in steps[first:])
    _, truth = _truth_in_gauge(pb, cal)
    ang, dt = truth[cal.posed].distance_to(cal.ref_from_object[cal.posed])
    assert ang.max() < 1e-9 and dt.max() < 1e-9  # the others are unaffected


def test_max_pose_rms_rejects(rng):
    pb = planar_target_problem(rng, 800, n_poses=6, noise=1e-4)
    cal = calibrate(pb.correspondences(), model="noncentral", options=CalibrationOptions(max_pose_rms=1e-7))
    n_init = len(cal.linear.ref_from_object)
    assert cal.success and cal.posed.sum() == n_init and "rejected" in cal.diagnosis
    rej = [h for h in cal.history if h["step"] == "rejected"]
    assert rej and all(h["pose_rms"] > 1e-7 for h in rej)
    with pytest.raises(ValueError, match="CalibrationOptions: max_pose_rms must be finite and positive"):
        CalibrationOptions(max_pose_rms=0.0)


def test_bundle_after_each_image_prevents_drift():
    """A chain of partially overlapping target positions (note 5.4): posing image after image
    from rays fitted to few points drifts; an adjustment after each image holds it."""
    rng = np.random.default_rng(1)
    pb = planar_target_problem(rng, 2500, noise=3e-5, cam_from_target=target_chain(rng, n_positions=7),
                               max_views=6, mean_views=3.6)
    corr = pb.correspondences()
    worst, final = {}, {}
    for each in (True, False):
        cal = calibrate(corr, model="noncentral", options=CalibrationOptions(bundle_each_image=each))
        assert cal.success and cal.posed.all() and "noncentral_planar" in cal.diagnosis
        _, truth = _truth_in_gauge(pb, cal)
        worst[each] = max(truth[h["image"]].distance_to(Pose(h["rotation"], h["translation"]))[0]
                          for h in cal.history if h["step"] == "added")
        final[each] = np.max(truth.distance_to(cal.ref_from_object)[0])
    assert worst[False] > 3 * worst[True]
    # the final adjustment brings both runs to (nearly) the same accuracy
    assert abs(np.rad2deg(final[False] - final[True])) < 0.05 and np.rad2deg(max(final.values())) < 0.5


def test_central_start_that_fits_poorly_is_flagged(rng, monkeypatch):
    """A non-central result refined from a central start is flagged when the central model fits
    the data much worse than the result and poorly in absolute terms (thresholds lowered here so
    an axial device with a 5 mm pupil shift trips it; the defaults, 5x and 0.5 % of the scene,
    are for cameras far from central)."""
    import raycam.calib.engine as engine

    dev, poses, corr = session("fisheye-noncentral", 14, 0.2, rng)  # noisy: the central start is used
    cal = calibrate(corr, model="noncentral")
    assert cal.success and "central model" in cal.diagnosis and "CENTRAL_START_POOR" not in cal.warnings
    monkeypatch.setattr(engine, "CENTRAL_START_MAX_RMS_RATIO", 1.0)
    monkeypatch.setattr(engine, "CENTRAL_START_MAX_RMS_PERCENT", 0.0)
    flagged = calibrate(corr, model="noncentral")
    assert flagged.warnings == cal.warnings + ("CENTRAL_START_POOR",) and "WARNING" in flagged.diagnosis
    # the flag does not change the result itself
    assert np.array_equal(flagged.valid, cal.valid)


def _accuracy_session(name, n, noise, rig=False):
    """One session of raycam.experiments.accuracy (docs/calibration_accuracy.md), seed 0."""
    from raycam.experiments.common import GRID, REACH, simulate_calibration
    from raycam.experiments.table5 import rig_poses

    rng = np.random.default_rng(0)
    target = sim.PlanarGrid(**GRID)
    poses = rig_poses(n, rng, target) if rig else calibration_session(sim.device(name), target, n, rng, reach=REACH,
                                                                      n_initial=4)
    simulate_calibration(name, n, 0.0, rng, poses=poses, step=4)  # the experiment's noise-free run first
    return simulate_calibration(name, n, noise, rng, poses=poses, step=4)


def test_undetermined_poses_are_dropped_not_returned(monkeypatch):
    """The misaligned hyperbolic mirror at 0.2 px with the non-central model: three images whose
    pixels are seen by too few other images have first-order rotation sigma 10-100 deg; kept, they
    came out 12-139 deg wrong while success was reported. They are dropped and said so."""
    import raycam.calib.engine as engine

    run = _accuracy_session("hyperbolic-mirror-misaligned", 24, 0.2)
    cal = calibrate(run.corr, model="noncentral")
    assert cal.success and "IMAGES_DROPPED" in cal.warnings and "dropped" in cal.diagnosis
    dropped = [h for h in cal.history if h["step"] == "dropped"]
    assert len(dropped) >= 1 and all(h["rotation_sigma_deg"] > 5 for h in dropped)
    assert not any(cal.posed[h["image"]] for h in dropped)
    err = calibration_errors(cal, run.corr, run.dev, run.poses)
    assert err["rotation_deg"]["max"] < 3.0  # measured 1.06
    kept = cal.posed & np.isfinite(cal.pose_sigma_deg)
    assert np.all(cal.pose_sigma_deg[kept] < 2.0) and cal.pose_sigma_deg[cal.reference_image] == 0
    # the test can fail: without the rule the same data give a badly wrong, confident pose
    monkeypatch.setattr(engine, "POSE_SIGMA_OUTLIER", np.inf)
    bad = calibrate(run.corr, model="noncentral")
    assert bad.success and bad.warnings == ()
    assert calibration_errors(bad, run.corr, run.dev, run.poses)["rotation_deg"]["max"] > 10  # measured 139


def test_axial_rig_without_rig_cameras_fails_and_with_them_is_accurate():
    """A stereo rig (axial, 12 cm baseline) at 0.2 px, grids parallel to its baseline: the axial
    linear method resolves no image set, and a central start converged to 132 deg pose errors.
    Without rig_cameras the calibration fails with CAMERA_AXIAL; with them each camera starts
    centrally and the joint non-central refinement is accurate."""
    run = _accuracy_session("stereo-rig", 6, 0.2, rig=True)
    cal = calibrate(run.corr, model="noncentral")
    assert not cal.success and cal.status == "CAMERA_AXIAL" and "rig_cameras" in cal.diagnosis
    assert not cal.valid.any() and not cal.posed.any()
    cams = run.dev.camera_of(run.corr.pixel_positions)
    rig = calibrate(run.corr, model="noncentral", rig_cameras=cams)
    assert rig.success and rig.posed.all() and rig.rig is not None
    err = calibration_errors(rig, run.corr, run.dev, run.poses)
    assert err["rotation_deg"]["max"] < 0.5 and err["ray_angle_deg"]["median"] < 0.2  # measured 0.12, 0.08
    assert abs(np.linalg.norm(rig.rig.centres[1] - rig.rig.centres[0]) - 0.12) < 1e-3
    assert len(rig.rig.cameras) == 2 and all(c.model == "central" for c in rig.rig.cameras)


def test_rig_cameras_noise_free_is_exact_and_bad_input_raises():
    run = _accuracy_session("stereo-rig", 6, 0.0, rig=True)
    u = run.corr.pixel_positions[:, 0]
    cams = (u > run.dev.sub_image_bounds()[0][1]).astype(int)
    rig = calibrate(run.corr, model="noncentral", rig_cameras=cams)
    err = calibration_errors(rig, run.corr, run.dev, run.poses)
    assert err["rotation_deg"]["max"] < 1e-9 and err["ray_angle_deg"]["max"] < 1e-5
    with pytest.raises(ValueError, match="calibrate: rig_cameras needs model='noncentral'"):
        calibrate(run.corr, model="central", rig_cameras=cams)
    with pytest.raises(ValueError, match=r"calibrate: rig_cameras must have shape"):
        calibrate(run.corr, rig_cameras=cams[:-1])
    with pytest.raises(ValueError, match="calibrate: rig_cameras must label pixels with cameras 0..G-1"):
        calibrate(run.corr, rig_cameras=np.zeros_like(cams))
    with pytest.raises(ValueError, match="calibrate: rig_cameras must label pixels with cameras 0..G-1"):
        calibrate(run.corr, rig_cameras=2 * cams)
    with pytest.raises(ValueError, match="calibrate: rig_cameras must be >= -1"):
        calibrate(run.corr, rig_cameras=cams - 2)
    with pytest.raises(TypeError, match="calibrate: rig_cameras must hold integers"):
        calibrate(run.corr, rig_cameras=cams + 0.5)


def test_low_overlap_session_is_flagged():
    """Sessions where few pixels are seen in >= 3 posed images (reach 0.8: 7 % on the spherical
    mirror) ended with poses tens of degrees off that the pose uncertainty does not show; they
    are flagged. The overlapping session (reach 0.3) is not."""
    from raycam.experiments.common import simulate_calibration

    low = simulate_calibration("spherical-mirror", 16, 0.2, np.random.default_rng(0), reach=0.8, step=4)
    cal = calibrate(low.corr, model="central")
    assert cal.success and "LOW_OVERLAP" in cal.warnings and "WARNING" in cal.diagnosis
    assert calibration_errors(cal, low.corr, low.dev, low.poses)["rotation_deg"]["max"] > 10  # measured 111
    good = simulate_calibration("spherical-mirror", 24, 0.2, np.random.default_rng(0), reach=0.3, step=4)
    cal = calibrate(good.corr, model="central")
    assert cal.success and "LOW_OVERLAP" not in cal.warnings
    assert calibration_errors(cal, good.corr, good.dev, good.poses)["rotation_deg"]["max"] < 2  # measured 0.89


def test_review_regressions_repeated_image_noisy_central_camera_and_excluded_rig_pixels():
    """Found in review: (1) an image given twice (coincident points on the rays only it sees)
    crashed the pose uncertainty; (2) one CAMERA_AXIAL among noisy candidates sent a central
    fisheye to the axial start, which "succeeded" with 179 deg poses; (3) rig pixels labelled
    -1 were calibrated anyway."""
    from raycam.experiments.common import simulate_calibration

    run = simulate_calibration("fisheye", 12, 0.2, np.random.default_rng(0), step=6)
    P, V = run.corr.dense()
    k = int(np.argmax((V & (V.sum(0) == 1)).sum(1)))
    twice = dataclasses.replace(run.corr, images=run.corr.images + (run.corr.images[k], run.corr.images[k]))
    cal = calibrate(twice, model="noncentral")
    assert cal.success and np.all(np.isfinite(cal.pose_sigma_deg[cal.posed & np.isfinite(cal.pose_sigma_deg)]))

    noisy = simulate_calibration("fisheye", 16, 0.5, np.random.default_rng(1), step=6)
    cal = calibrate(noisy.corr, model="noncentral")
    assert cal.success and "axial_planar (" not in cal.diagnosis.split(";")[0]
    assert calibration_errors(cal, noisy.corr, noisy.dev, noisy.poses)["rotation_deg"]["max"] < 10  # measured 2.9

    rig = _accuracy_session("stereo-rig", 6, 0.2, rig=True)
    cams = rig.dev.camera_of(rig.corr.pixel_positions)
    drop = np.flatnonzero(cams == 1)[::2]
    cams[drop] = -1
    cal = calibrate(rig.corr, model="noncentral", rig_cameras=cams)
    assert cal.success and not cal.valid[drop].any() and cal.valid[cams == 1].sum() > 500


def test_rig_cameras_are_chained_through_shared_images():
    """Camera 2 of the three-camera rig shares no image with camera 0, only with camera 1: the
    rig is registered through camera 1 and the calibration is exact noise-free. With camera 1's
    pixels left out the rig is not observable, and the result says so."""
    from raycam.experiments.common import GRID, simulate_calibration
    from raycam.experiments.table5 import rig_poses

    rng = np.random.default_rng(0)
    run = simulate_calibration("three-camera-rig", 6, 0.0, rng, poses=rig_poses(6, rng, sim.PlanarGrid(**GRID)), step=4)
    cams = run.dev.camera_of(run.corr.pixel_positions)
    ims = []
    for j, im in enumerate(run.corr.images):
        c = cams[im.pixel_ids]
        keep = ~((c == 0) & (j >= 3)) & ~((c == 2) & (j < 3))
        ims.append(dataclasses.replace(im, pixel_ids=im.pixel_ids[keep], object_points=im.object_points[keep],
                                       valid=im.valid[keep]))
    corr = dataclasses.replace(run.corr, images=tuple(ims))
    cal = calibrate(corr, model="noncentral", rig_cameras=cams)
    assert cal.success and len(cal.rig.cameras) == 3
    err = calibration_errors(cal, corr, run.dev, run.poses)
    assert err["rotation_deg"]["max"] < 1e-9 and err["ray_angle_deg"]["max"] < 1e-5
    two = np.where(cams == 1, -1, np.where(cams == 2, 1, cams))  # cameras 0 and (old) 2 only
    bad = calibrate(corr, model="noncentral", rig_cameras=two)
    assert not bad.success and "not observable" in bad.diagnosis


def test_central_3d_candidates_are_the_distinct_pairs_by_overlap():
    """Two different images, each pair once, most shared pixels first (never an image with itself)."""
    rng = np.random.default_rng(0)
    V = rng.random((4, 200)) < np.array([[0.9], [0.7], [0.5], [0.3]])
    cands = choose_initial_images(V, "central", planar=False, count=10)
    assert sorted(map(tuple, cands)) == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    shared = [int((V[a] & V[b]).sum()) for a, b in cands]
    assert shared == sorted(shared, reverse=True) and cands[0] == [0, 1]


@pytest.mark.parametrize("n, seed, low", [(4, 0, True), (4, 1, False)])
def test_low_overlap_is_the_share_seen_in_three_images(n, seed, low):
    """LOW_OVERLAP warns when fewer than MIN_SEEN3_SHARE of the calibrated pixels are seen in
    >= 3 posed images (4 images, seed 1: 32 % seen 3 times, 15 % seen 4 times: no warning)."""
    from raycam.calib.pipeline import MIN_SEEN3_SHARE

    rng = np.random.default_rng(seed)
    dev = sim.device("fisheye")
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, n, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=8)
    cal = calibrate(correspondences_from_observations(obs, dev.width, planar=True), model="central")
    share = np.mean(cal.n_observations[cal.valid] >= 3)
    assert cal.success and (share < MIN_SEEN3_SHARE) == low
    assert ("LOW_OVERLAP" in cal.warnings) == low
