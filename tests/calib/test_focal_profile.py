"""Boards shifted, never tilted (issue 10, "no confident wrong answer"): the focal length's
profile (:mod:`raycam.calib.focal_profile`) fails them as FOCAL_UNDETERMINED.

Before: ``calibrate_corners(model="opencv5")`` on 10 views of a board facing a 500 px pinhole,
only shifted, returned status OK with f = 3660-20024 px at 0.2 and 1 px noise (seeds 0-2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import raycam
from raycam.calib.corner_bundle import CornerTable, adjust
from raycam.calib.corners import STATUSES
from raycam.calib.focal_profile import (FOCAL_UNDETERMINED, FOCAL_WEAKLY_DETERMINED, FocalProfile, _FocalHeld,
                                        focal_profile)
from raycam.geometry import so3_exp, so3_log
from raycam.models import KannalaBrandt, PinholeBrown, UnifiedOmni
from raycam.sim.corner_views import simulate_corner_views, simulate_shifted_corner_views

PINHOLE = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(0.0,) * 5)
FISHEYE = KannalaBrandt(800, 800, 250.0, 250.0, 399.5, 399.5, k=(0.02, -0.01, 0.0, 0.0))


def _shifted(seed, noise, camera=PINHOLE, jitter=0.0, rotvec=(0.0, 0.0, 0.0), n=10):
    wide = camera is FISHEYE
    cs, _ = simulate_shifted_corner_views(camera, n, np.random.default_rng(seed), noise_px=noise, rotvec_rad=rotvec,
                                          max_angle_rad=1.2 if wide else 0.35, tilt_jitter_rad=jitter)
    return cs


# ------------------------------------------------------------------ the generator

def test_shifted_views_share_one_orientation_and_project_exactly(rng):
    rv = np.array([0.1, -0.4, 0.05])
    cs, poses = simulate_shifted_corner_views(PINHOLE, 6, rng, rotvec_rad=rv, distance=600.0, distance_spread=100.0)
    assert len(cs.views) == 6
    assert np.allclose(poses.R, so3_exp(rv)[None], atol=1e-15)  # never tilted
    d = np.linalg.norm(poses.t, axis=1)
    assert np.ptp(poses.t[:, 0]) > 10 and np.all((d >= 500 - 1e-9) & (d <= 700 + 1e-9))
    for v, R, t in zip(cs.views, poses.R, poses.t):
        q, ok = PINHOLE.project(v.points @ R.T + t)
        assert ok.all() and np.abs(q - v.pixels).max() < 1e-9


def test_shifted_views_jitter_and_side(rng):
    cs, poses = simulate_shifted_corner_views(PINHOLE, 8, rng, tilt_jitter_rad=0.01, side="+z")
    angles = [np.linalg.norm(so3_log(R @ poses.R[0].T)) for R in poses.R[1:]]
    assert 0 < min(angles) and max(angles) < 0.1
    centres = np.einsum("vji,vj->vi", poses.R, -poses.t)  # the camera centre in the target frame
    assert np.all(centres[:, 2] > 0)  # the camera on the board's +z side
    noisy, _ = simulate_shifted_corner_views(PINHOLE, 8, np.random.default_rng(1), noise_px=1.0, max_angle_rad=0.6)
    for v in noisy.views:  # noise never moves a corner out of the image
        assert np.all((v.pixels >= -0.5) & (v.pixels <= [639.5, 479.5]))


# ------------------------------------------------------------------ the held model

@pytest.mark.parametrize("model", [PinholeBrown(640, 480, 510.0, 490.0, 320.0, 240.0, dist=(0.1, -0.02, 0.001, 0.0, 0.0)),
                                   UnifiedOmni(640, 480, 0.8, 900.0, 880.0, 320.0, 240.0, dist=(0.01, 0.0, 0.0, 0.0))])
def test_held_model_jacobian_and_focal_length(model, rng):
    held = _FocalHeld(model, 2.0)
    names = list(model.param_names)
    g = 1 + (model.params[names.index("xi")] if "xi" in names else 0.0)
    p = held.params + rng.normal(size=len(held.params)) * 1e-3
    moved = held.with_params(p)
    g2 = 1 + (moved.model.params[names.index("xi")] if "xi" in names else 0.0)
    # the focal length near the axis (sqrt(fx fy) / (1 + xi) for the unified model) stays twice
    # the start's; the aspect is free (its last parameter, ln(fx / fy) / 2)
    assert np.isclose(np.sqrt(moved.model.fx * moved.model.fy) / g2, 2 * np.sqrt(model.fx * model.fy) / g, rtol=1e-12)
    assert np.isclose(held.params[-1], 0.5 * np.log(model.fx / model.fy), rtol=1e-12)
    assert np.isclose(moved.model.fx / moved.model.fy, np.exp(2 * p[-1]), rtol=1e-12)
    X = np.c_[rng.uniform(-0.3, 0.3, (20, 2)), np.ones(20)]
    q, ok, _, J = moved.project(X, return_jacobian=True)
    assert ok.all() and J.shape == (20, 2, len(p))
    for k in range(len(p)):
        dp = np.zeros(len(p))
        dp[k] = 1e-6
        num = (held.with_params(p + dp).project(X)[0] - held.with_params(p - dp).project(X)[0]) / 2e-6
        assert np.allclose(J[:, :, k], num, atol=1e-4 * max(1.0, np.abs(num).max()))


# ------------------------------------------------------------------ the profile itself

def test_profile_of_an_ordinary_set_rejects_half_and_twice_the_focal_length():
    cs, poses = simulate_corner_views(PINHOLE, 8, np.random.default_rng(0), noise_px=0.2, max_angle_rad=0.35)
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    fit = adjust(PINHOLE, table, poses.R, poses.t, max_iterations=50)
    prof = focal_profile(fit, table)
    assert isinstance(prof, FocalProfile) and prof.determined and not prof.weak
    assert min(prof.rises) > 1e3 and abs(prof.noise_px / 0.2 - 1) < 0.1  # the fit's noise estimate
    assert prof.relative_sd < 0.03


def test_profile_of_a_shifted_set_does_not():
    cs, poses = simulate_shifted_corner_views(PINHOLE, 10, np.random.default_rng(0), noise_px=0.2)
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    fit = adjust(PINHOLE, table, poses.R, poses.t, max_iterations=50)  # started at the truth
    prof = focal_profile(fit, table)
    assert not prof.determined and prof.weak and min(prof.rises) < prof.threshold
    assert prof.scales == (0.5,) and "held at 0.5x the fitted one" in prof.sentence()  # 2x not needed


def test_profile_does_not_apply_without_degrees_of_freedom_or_a_focal_length():
    cs, poses = simulate_corner_views(PINHOLE, 2, np.random.default_rng(0), noise_px=0.2)
    table = CornerTable.from_views([v.pixels[:5] for v in cs.views], [v.points[:5] for v in cs.views])
    fit = adjust(PINHOLE, table, poses.R, poses.t, max_iterations=5)
    assert focal_profile(fit, table) is None  # 20 coordinates for 9 + 2 x 6 unknowns

    class NoFocal:
        param_names = ("a",)
        params = np.zeros(1)

    assert focal_profile(type("Fit", (), {"model": NoFocal(), "errors_px": np.zeros(40)})(), table) is None


# ------------------------------------------------------------------ calibrate_corners

@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("noise", [0.0, 0.2, 1.0])
def test_boards_shifted_never_tilted_fail(seed, noise, tmp_path):
    # before: status OK with f = 3660-20024 px for 500 at 0.2 and 1 px (noise-free: already
    # BOARD_PLANES_PARALLEL, the exact fit's planes being parallel)
    cal = raycam.calibrate_corners(_shifted(seed, noise), model="opencv5")
    assert not cal.success, (cal.status, cal.camera.fx)
    assert cal.status == (FOCAL_UNDETERMINED if noise else "BOARD_PLANES_PARALLEL"), cal.diagnosis
    assert "do not determine the focal length" in cal.diagnosis
    if noise:
        assert "tilt the board" in cal.diagnosis and "held at 0.5x" in cal.diagnosis
        with pytest.raises(ValueError, match="the calibration failed \\(FOCAL_UNDETERMINED\\)"):
            cal.save(tmp_path / "camera.json")


@pytest.mark.parametrize("seed", [0, 2])
@pytest.mark.parametrize("noise", [0.2, 1.0])
def test_boards_shifted_with_a_tiny_tilt_jitter_fail(seed, noise):
    # 0.02 rad of jitter (noise-free: exact, OK); before: OK with f = 350-1132 px for 500
    cal = raycam.calibrate_corners(_shifted(seed, noise, jitter=0.02), model="opencv5")
    assert cal.status == FOCAL_UNDETERMINED, (cal.status, cal.camera.fx)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("noise", [0.0, 0.2, 1.0])
def test_tilts_of_a_tenth_of_a_radian_calibrate(seed, noise):
    cal = raycam.calibrate_corners(_shifted(seed, noise, jitter=0.1), model="opencv5")
    assert cal.success, cal.diagnosis
    err = abs(cal.camera.fx / 500 - 1)
    if noise <= 0.2:
        assert err < (1e-6 if noise == 0 else 0.03) and FOCAL_WEAKLY_DETERMINED not in cal.warnings
    else:  # measured 2-11 %: within 3 % or named as weak, never a silent error
        assert err < 0.03 or FOCAL_WEAKLY_DETERMINED in cal.warnings, (cal.camera.fx, cal.warnings)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_ordinary_sets_unchanged(seed, noise):
    cs, _ = simulate_corner_views(PINHOLE, 10, np.random.default_rng(seed), noise_px=noise, max_angle_rad=0.35)
    cal = raycam.calibrate_corners(cs, model="opencv5")
    assert cal.success and not any("FOCAL" in w for w in cal.warnings), cal.diagnosis
    assert abs(cal.camera.fx / 500 - 1) < (1e-6 if noise == 0 else 0.01)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fisheye_boards_shifted_never_tilted_fail(seed):
    for noise in (0.2, 1.0):
        cal = raycam.calibrate_corners(_shifted(seed, noise, camera=FISHEYE), model="kannala-brandt")
        assert not cal.success, (noise, cal.camera.fx)
        assert cal.status in (FOCAL_UNDETERMINED, "BOARD_PLANES_PARALLEL")


def test_auto_fails_a_shifted_set_too():
    cal = raycam.calibrate_corners(_shifted(0, 0.2))
    assert cal.status == FOCAL_UNDETERMINED, cal.diagnosis


def test_status_is_listed_and_the_cli_writes_nothing(tmp_path, capsys):
    from raycam.cli import main
    from raycam.io.corners import save_corners

    assert FOCAL_UNDETERMINED in STATUSES
    save_corners(tmp_path / "c.json", _shifted(1, 0.2))
    out = tmp_path / "res"
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "opencv5", "--out", str(out)]) == 1
    text = capsys.readouterr()
    assert FOCAL_UNDETERMINED in text.out + text.err and not out.exists()


def test_a_clearly_better_held_fit_is_not_an_undetermined_focal_length():
    # measured: a Kannala-Brandt fit of an axial device rose by 315 at 0.5x and fell by 14.6 noise
    # variances at 2x (a local minimum of a model that does not fit): a warning, not a failure
    prof = FocalProfile((0.5, 2.0), (315.0, -14.6), 1.31, 6.63)
    assert prof.determined and prof.better and prof.weak
    flat = FocalProfile((0.5, 2.0), (10.8, -1.5), 0.2, 6.63)
    assert not flat.determined and not flat.better
    good = FocalProfile((0.5, 2.0), (5e4, 2e4), 0.2, 6.63)
    assert good.determined and not good.better and not good.weak and np.isclose(good.relative_sd, np.log(2) / np.sqrt(2e4))


# ------------------------------------------------------------------ the profile's near probes, the aspect, the floor

def test_near_probes_count_for_the_weak_test_only():
    # a fisheye's profile measured flat to 1.25x behind a cliff at 0.5x (0.5x: 8e7, 2x: 134):
    # the far probes alone claim sd(ln f) = 0.06; the near ones say 0.24
    prof = FocalProfile((0.5, 2.0), (8.26e7, 134.0), 0.2, 6.63, near_scales=(0.8, 1.25), near_rises=(0.875, 3.67))
    assert prof.determined and not prof.better and prof.weak
    assert np.isclose(prof.relative_sd, np.log(1.25) / np.sqrt(0.875))
    far_only = FocalProfile((0.5, 2.0), (8.26e7, 134.0), 0.2, 6.63)
    assert not far_only.weak and np.isclose(far_only.relative_sd, np.log(2) / np.sqrt(134.0))
    assert "at 0.8x and 1.25x the fitted one, the squared pixel error rose by 0.875 and 3.67" in prof.sentence()
    lower = FocalProfile((0.5, 2.0), (5e4, 2e4), 0.2, 6.63, near_scales=(0.8, 1.25), near_rises=(-9.0, 40.0))
    assert lower.determined and lower.better and lower.relative_sd == float("inf")  # a clearly better fit near


def _fit(cs, poses, camera=PINHOLE):
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    return adjust(camera, table, poses.R, poses.t, max_iterations=50), table


def test_near_scales_probed_once_the_far_ones_reject():
    cs, poses = simulate_corner_views(PINHOLE, 8, np.random.default_rng(0), noise_px=0.2, max_angle_rad=0.35)
    prof = focal_profile(*_fit(cs, poses))
    assert prof.near_scales == (0.8, 1.25) and min(prof.near_rises) > 100 and not prof.weak
    assert focal_profile(*_fit(cs, poses), near_scales=()).near_scales == ()
    cs, poses = simulate_shifted_corner_views(PINHOLE, 10, np.random.default_rng(0), noise_px=0.2)
    assert focal_profile(*_fit(cs, poses)).near_scales == ()  # undetermined already: not probed


def test_noise_free_rises_are_measured_against_the_noise_floor():
    from raycam.calib.focal_profile import NOISE_FLOOR_PX

    cs, poses = simulate_corner_views(PINHOLE, 8, np.random.default_rng(1), max_angle_rad=0.35)
    prof = focal_profile(*_fit(cs, poses))
    assert prof.noise_px == NOISE_FLOOR_PX and prof.determined and not prof.weak


def test_held_unified_model_stays_on_its_xi_bound(rng):
    model = UnifiedOmni(640, 480, 0.0, 900.0, 880.0, 320.0, 240.0)
    held = _FocalHeld(model, 1.5)
    k = list(model.param_names).index("xi")  # xi's place among the free parameters (fx, fy held)
    p = held.params.copy()
    p[k] = -0.01  # a step below the bound is the step along it
    moved = held.with_params(p)
    assert moved.model.xi == 0.0 and np.isclose(np.sqrt(moved.model.fx * moved.model.fy), 1.5 * np.sqrt(900 * 880))
    X = np.c_[rng.uniform(-0.3, 0.3, (10, 2)), np.ones(10)]
    J = moved.project(X, return_jacobian=True)[3]
    assert np.all(J[:, :, k] == 0) and np.any(held.project(X, return_jacobian=True)[3][:, :, k] != 0)


@pytest.mark.parametrize("start", [(500.0, 500.0, 319.5, 239.5), (673.4, 633.9, 315.9, 246.2)])
def test_the_parallel_family_with_the_aspect_free_is_undetermined(start):
    # boards rotated 0.4 rad from facing, only shifted, noise-free, fitted by the unified model from
    # the truth and from where auto's fit ended (fx / fy = 1.06, f 35 % off), xi at its bound 0:
    # exact at both. Before (the aspect held, xi's step below 0 refused, no noise floor) the
    # profile rose by 1e29-1e31 noise variances at 0.5x and 2x: a determined f
    cs, poses = simulate_shifted_corner_views(PINHOLE, 10, np.random.default_rng(1), max_angle_rad=0.35,
                                              rotvec_rad=(0.0, -0.4, 0.1))
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    fit = adjust(UnifiedOmni(640, 480, 0.0, *start), table, poses.R, poses.t, max_iterations=200)
    assert fit.model.xi < 1e-12 and np.sqrt(np.mean(fit.errors_px ** 2)) < 1e-9
    prof = focal_profile(fit, table)
    assert not prof.determined and prof.scales == (0.5,), prof.sentence()


# ------------------------------------------------------------------ parallel boards: the profile decides

@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_fisheye_boards_rotated_and_shifted_calibrate_with_a_warning(seed, noise):
    # before: BOARD_PLANES_PARALLEL although f was within 0-2.1 % (a perspective rule on a fisheye)
    cal = raycam.calibrate_corners(_shifted(seed, noise, camera=FISHEYE, rotvec=(0.0, -0.4, 0.1)),
                                   model="kannala-brandt")
    assert cal.success and "BOARD_PLANES_PARALLEL" in cal.warnings, cal.diagnosis
    assert "yet the focal length is determined" in cal.diagnosis
    assert abs(cal.camera.fx / 250 - 1) < (1e-6 if noise == 0 else 0.03)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fisheye_boards_rotated_and_shifted_at_one_pixel_are_never_confidently_wrong(seed):
    cal = raycam.calibrate_corners(_shifted(seed, 1.0, camera=FISHEYE, rotvec=(0.0, -0.4, 0.1)),
                                   model="kannala-brandt")
    err = abs(cal.camera.fx / 250 - 1)
    assert not cal.success or err < 0.05 or FOCAL_WEAKLY_DETERMINED in cal.warnings, (cal.status, err)


@pytest.mark.parametrize("model", ["opencv5", "auto"])
@pytest.mark.parametrize("seed", [0, 1])
def test_pinhole_boards_rotated_and_shifted_still_fail(model, seed):
    # one orientation: 2 constraints on 4 intrinsics; the profile says so, the status stays
    cal = raycam.calibrate_corners(_shifted(seed, 0.2, rotvec=(0.0, -0.4, 0.1)), model=model)
    assert cal.status == "BOARD_PLANES_PARALLEL", (cal.status, cal.model, cal.camera.fx)


def test_a_fisheye_flat_up_to_a_cliff_is_not_a_confident_answer():
    # before: OK with f +20.8 % and no warning (rises 8e7 at 0.5x, 134 at 2x; the truth at 0.83x)
    cal = raycam.calibrate_corners(_shifted(2, 0.2, camera=FISHEYE, jitter=0.02), model="kannala-brandt")
    assert not cal.success or FOCAL_WEAKLY_DETERMINED in cal.warnings, (cal.status, cal.camera.fx)


def test_spread_of_directions_and_of_planes():
    from raycam.calib.corners import _spread_deg

    assert _spread_deg([[0, 0, 1.0]]) == float("inf")
    up, tilted = [0, 0, 1.0], [0, np.sin(0.1), np.cos(0.1)]
    assert np.isclose(_spread_deg([up, tilted]), np.degrees(0.1))
    assert np.isclose(_spread_deg([up, [0, 0, -2.0]]), 0.0)  # one plane, either normal
    assert np.isclose(_spread_deg([up, [0, 0, -2.0]], axial=False), 180.0)  # opposite directions


# ------------------------------------------------------------------ auto: the chosen model is profiled too

def test_the_weaker_verdict_is_kept_and_the_other_profile_with_it():
    from raycam.calib.focal_profile import weaker

    flat = FocalProfile((0.5,), (1.2,), 0.2, 6.63, model="kannala-brandt")
    better = FocalProfile((0.5, 2.0), (315.0, -14.6), 0.2, 6.63, model="b")
    weak = FocalProfile((0.5, 2.0), (1e8, 6.7), 0.2, 6.63, model="kannala-brandt")  # sd ln 2 / sqrt(6.7) = 0.27
    good = FocalProfile((0.5, 2.0), (5e7, 3.6e4), 0.2, 6.63, model="unified-nodist")
    order = [flat, better, weak, good]  # undetermined, a clearly better held fit, weak, determined
    for i, a in enumerate(order):
        for b in order[i + 1:]:
            for first, second in ((a, b), (b, a)):
                out = weaker(first, second)
                assert out.model == a.model and out.rises == a.rises and out.others == (b,)
    tie = weaker(good, dataclasses.replace(good, model="other"))
    assert tie.model == "unified-nodist" and tie.others[0].model == "other"  # the first on a tie
    assert weaker(weaker(good, weak), flat).others == (weak, good)  # every profile kept
    assert "unified-nodist refitted with the focal length held at 0.5x and 2x" in good.sentence()


@pytest.mark.parametrize("noise, status", [(0.2, "OK"), (1.0, FOCAL_UNDETERMINED)])
def test_auto_profiles_the_model_it_chose(noise, status):
    # before: auto chose Kannala-Brandt with f -16.8 % / -31.4 % and status OK, no warning: the
    # profiled unified-nodist rejected 0.5x and 2x (sd(ln f) 0.009 / 0.045), Kannala-Brandt's own
    # profile rises by 6.7 / 2.9 noise variances at 2x
    cal = raycam.calibrate_corners(_shifted(1, noise, camera=FISHEYE, jitter=0.02))
    assert cal.model == "kannala-brandt" and cal.status == status, (cal.status, cal.model)
    assert abs(cal.camera.fx / 250 - 1) > 0.05  # f is wrong here: the verdict must say so
    if status == "OK":
        assert FOCAL_WEAKLY_DETERMINED in cal.warnings
    assert "kannala-brandt refitted with the focal length held at 0.5x" in cal.diagnosis, cal.diagnosis


def test_auto_rotated_and_shifted_fisheye_calibrates_when_its_chosen_model_is_determined():
    # before: BOARD_PLANES_PARALLEL with opencv8 chosen and f +2.5 %: only unified-nodist was
    # profiled (sd(ln f) 0.0055), and another model's profile does not speak for the chosen one;
    # opencv8's own profile rejects 0.5x and 2x (rises 473 and 1594 noise variances)
    cal = raycam.calibrate_corners(_shifted(0, 0.2, camera=FISHEYE, rotvec=(0.0, -0.4, 0.1)))
    assert cal.model == "opencv8" and cal.success and "BOARD_PLANES_PARALLEL" in cal.warnings, cal.diagnosis
    assert "yet the focal length is determined: opencv8 refitted" in cal.diagnosis
    assert abs(cal.camera.fx / 250 - 1) < 0.03
