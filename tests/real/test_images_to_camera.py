"""From Bouguet's 25 real images to a camera, through `raycam calibrate --images --board` alone
(issue 11): every board found, held-out error within 5 % of OpenCV's calibrateCamera on the
same detections, focal length and principal point within 2 sigma of Bouguet's reference.
Skipped cleanly without ../shared/data/real or OpenCV."""

import json

import numpy as np
import pytest
from scipy.optimize import least_squares

from raycam.cli import main

cv2 = pytest.importorskip("cv2")
BOARD = "chessboard:12x13:30mm"


def _refit_pose(project, X, q, rvec, tvec):
    """Intrinsics fixed: the pose minimising the pixel error of all corners; returns errors (N,)."""
    def res(x):
        R = cv2.Rodrigues(x[:3])[0]
        r = (project(X @ R.T + x[3:]) - q).ravel()
        return np.where(np.isfinite(r), r, 1e6)

    sol = least_squares(res, np.r_[rvec.ravel(), tvec.ravel()], method="lm")
    return np.linalg.norm(sol.fun.reshape(-1, 2), axis=1)


@pytest.fixture(scope="module")
def calibrated(real_data, tmp_path_factory):
    folder = real_data / "bouguet_calib_example_mono"
    if not folder.is_dir():
        pytest.skip(f"{folder} not present")
    tmp = tmp_path_factory.mktemp("bouguet")
    images = [str(folder / f"Image{i}.tif") for i in range(1, 26)]
    assert main(["detect", "--board", BOARD, *images, "--out", str(tmp / "all.json"), "--quiet"]) == 0
    assert main(["calibrate", "--images", *images[:20], "--board", BOARD, "--out", str(tmp / "cal"), "--quiet"]) == 0
    assert main(["calibrate", "--images", *images[:20], "--board", BOARD, "--model", "opencv8", "--out",
                 str(tmp / "cal8"), "--quiet"]) == 0
    ref = json.loads((folder / "reference_calibration.json").read_text())["20img"]
    return tmp, json.loads((tmp / "all.json").read_text()), ref


def test_every_board_found(calibrated):
    _, corners, _ = calibrated
    assert len(corners["views"]) == 25
    assert all(len(v["pixels"]) == 156 for v in corners["views"])


def test_heldout_error_within_5_percent_of_opencv_and_intrinsics_of_bouguet(calibrated):
    import raycam

    tmp, corners, ref = calibrated
    cam = raycam.load_camera(str(tmp / "cal" / "camera.json"))
    views = corners["views"]
    obj = [np.asarray(v["points"], np.float32) for v in views]
    img = [np.asarray(v["pixels"], np.float32) for v in views]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj[:20], img[:20], (640, 480), None, None)
    errors = {"raycam": [], "opencv": []}
    for X, q in zip(obj[20:], img[20:]):
        X, q = X.astype(float), q.astype(float)
        _, rvec, tvec = cv2.solvePnP(X, q, K, dist)
        errors["opencv"].append(_refit_pose(lambda P: cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, dist)[0][:, 0],
                                            X, q, rvec, tvec))
        errors["raycam"].append(_refit_pose(lambda P: cam.project(P)[0], X, q, rvec, tvec))
    heldout = {k: float(np.sqrt(np.mean(np.concatenate(e) ** 2))) for k, e in errors.items()}
    assert heldout["raycam"] <= 1.05 * heldout["opencv"], heldout
    # Bouguet's *_error are three standard deviations (the toolbox's convention). The intrinsics
    # are compared in the pinhole family Bouguet's toolbox fits (auto picks the generic spline,
    # whose focal length and principal point are not parameters)
    cam8 = raycam.load_camera(str(tmp / "cal8" / "camera.json"))
    for got, want, err3 in ((cam8.fx, ref["fc"][0], ref["fc_error"][0]), (cam8.fy, ref["fc"][1], ref["fc_error"][1]),
                            (cam8.cx, ref["cc"][0], ref["cc_error"][0]), (cam8.cy, ref["cc"][1], ref["cc_error"][1])):
        assert abs(got - want) <= 2 * err3 / 3, (got, want, err3)
