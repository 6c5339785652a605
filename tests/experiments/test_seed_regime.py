"""The seed-regime devices and sessions reproduce the seed's findings (who wins), not its digits."""

import numpy as np
import pytest

from raycam import sim
from raycam.experiments import seed_regime, table3, table4


@pytest.fixture(scope="module")
def sphere_rows():
    return table3.run(quick=True, devices=table3.QUICK_DEVICES[1:])


def test_seed_devices_are_registered_with_their_regime():
    for label, name in sim.SEED_DEVICES.items():
        dev = sim.device(name)
        assert dev.name == name and dev.seed_regime
        assert name in seed_regime.SESSIONS
    assert sim.device("seed-spherical-mirror").true_class == "axial"


def test_sessions_cover_most_of_the_image():
    # the seed's Fig. 2: 23 fisheye and 24 sphere images covering most of the image
    for name in ("seed-fisheye", "seed-spherical-mirror"):
        run = seed_regime.simulate(name, np.random.default_rng(0), step=10)
        cov = seed_regime.coverage(run)
        assert cov["observed"] > 0.8, (name, cov)
        assert cov["seen3"] > 0.5, (name, cov)


def test_sphere_central_residual_at_least_3x_the_noncentral_on_the_same_observations(sphere_rows):
    c, nc = sphere_rows
    assert c["success"] and nc["success"]
    assert (c["common_images"], c["common_rays"], c["common_points"]) == \
        (nc["common_images"], nc["common_rays"], nc["common_points"])
    assert c["common_rms_percent"] >= 3 * nc["common_rms_percent"]
    (f,) = table3.findings(sphere_rows)
    assert f["reproduced"] and f["finding"].startswith("Sphere")
    # the non-central model is also the more accurate one against the truth here
    assert nc["rotation_deg"] < c["rotation_deg"]


@pytest.mark.parametrize("name", ["seed-fisheye", "seed-hyperbolic-mirror"])
def test_noncentral_started_from_central_never_exceeds_it_and_stays_close(name):
    run = seed_regime.simulate(name, np.random.default_rng(1), images=10, step=9)
    c, nc = seed_regime.calibrate_pair(run.corr)
    assert c.success and nc.success
    assert nc.reference_image == c.reference_image
    common = seed_regime.common_residual(c, nc, run.corr)
    assert common["rays"] > 100 and common["images"] == 10
    assert common["rms_percent_noncentral"] <= common["rms_percent_central"] * (1 + 1e-9)
    # close to central, as the seed's fisheye (0.12 / 0.10) and hyperbolic mirror (0.40 / 0.34)
    assert common["ratio"] < 1.5
    assert "started from the central" in nc.diagnosis or "central calibration" in nc.diagnosis


def test_noise_free_central_device_pair_is_exact():
    run = seed_regime.simulate("seed-fisheye", np.random.default_rng(2), images=8, step=12, noise_px=0.0)
    c, nc = seed_regime.calibrate_pair(run.corr)
    common = seed_regime.common_residual(c, nc, run.corr)
    # a 2 mm pupil shift: the central model has a residual noise-free, the non-central one none
    assert common["rms_percent_noncentral"] < 1e-6 < common["rms_percent_central"]


def test_common_residual_of_failed_calibrations_is_nan():
    from raycam.calib.calibration import failed_calibration

    bad = failed_calibration("central", 3, 10, "TOO_FEW_POINTS", "test")
    out = seed_regime.common_residual(bad, bad, None)
    assert out["rays"] == 0 and np.isnan(out["ratio"])


def test_simulate_rejects_unknown_device():
    with pytest.raises(ValueError, match="seed_regime.simulate: name must be one of .*got 'pinhole'"):
        seed_regime.simulate("pinhole", np.random.default_rng(0))


def test_table4_sphere_noncentral_reconstructs_better():
    rows = table4.run(quick=True)
    (f,) = table4.findings(rows)
    assert f["reproduced"] and f["winner"] == "noncentral"
    c, nc = rows
    assert c["grids"] == nc["grids"] == 7
    assert nc["circle_rms_percent"] < c["circle_rms_percent"]
    # posed from 80 pixels per grid (about the seed's corners per image) the circles are worse
    assert nc["sparse_circle_rms_percent"] > nc["circle_rms_percent"]


def test_omnivergent_rays_are_tangent_to_the_circle():
    dev = sim.device("omnivergent", radius=0.1)
    rays, ok = dev.rays(dev.pixels(7))
    assert ok.all()
    o, d = rays.origins, rays.directions
    assert np.allclose(np.hypot(o[:, 0], o[:, 2]), 0.1) and np.allclose(o[:, 1], 0.0)
    # horizontal direction perpendicular to the radius: the ray touches the circle
    assert np.abs(o[:, 0] * d[:, 0] + o[:, 2] * d[:, 2]).max() < 1e-12
    pix, valid = dev.project(np.array([[0.05, 0.0, 0.05], [3.0, -1.0, 0.0]]))
    assert not valid[0] and valid[1]  # inside the circle nothing is seen


def test_omnivergent_row_is_clearly_noncentral():
    rows = table3.run(quick=True, devices=(table3.DEVICES[-1],))
    c, nc = rows
    assert c["camera"] == "Omnivergent" and c["success"] and nc["success"]
    assert c["common_rms_percent"] >= 3 * nc["common_rms_percent"]
    assert nc["rotation_deg"] < 0.2 < c["rotation_deg"]  # the central model is wrong, not just worse
    (f,) = table3.findings(rows)
    assert f["reproduced"] and f["beyond"]
