"""The classifier on every simulated device of raycam.sim, and the ``raycam classify`` command."""

from __future__ import annotations

import numpy as np
import pytest

sim = pytest.importorskip("raycam.sim")

from raycam.classify.devices import classify_device, device_rays, perturb_rays  # noqa: E402
from raycam.cli import main  # noqa: E402

REALISTIC_SIGMA = 1e-4  # 0.1 mm at a 1 m scene (metres, raycam.sim's unit)


@pytest.mark.parametrize("name", list(sim.DEVICES))
def test_every_device_is_classified_correctly_at_realistic_noise(name, rng):
    """The confusion table's realistic column (docs/classify.md) must be all correct."""
    dev = sim.device(name)
    res = classify_device(dev, REALISTIC_SIGMA, rng, step=24 if dev.height > 1 else 8)
    assert res.name == dev.true_class, str(res)


def test_misaligned_mirror_reports_its_deviation(rng):
    dev = sim.device("hyperbolic-mirror-misaligned")
    res = classify_device(dev, 1e-5, rng, step=24)
    assert res.name == "noncentral"
    c = res.candidate("central")
    assert c.rms_sigma > 10 and not c.accepted
    assert "nearest simpler class" in str(res) and f"{c.rms:.3g}" in str(res)
    # the aligned mirror is central with its centre at the near focus, to the noise level
    good = classify_device(sim.device("hyperbolic-mirror"), 1e-5, rng, step=24)
    assert good.name == "central"
    np.testing.assert_allclose(good.points[0], sim.device("hyperbolic-mirror").entities["points"][0], atol=2e-5)


def test_noise_free_device_entities_are_exact(rng):
    dev = sim.device("spherical-mirror")
    res = classify_device(dev, 1e-9, rng, step=24)
    assert res.name == "axial"
    axis = dev.entities["lines"][0]
    L = res.lines[0]
    assert min(np.abs(L - axis).max(), np.abs(L + axis).max()) < 1e-7


def test_perturb_rays_noise_model(rng):
    """Displacement at the origin is sigma per axis perpendicular to the ray."""
    rays = device_rays(sim.device("pinhole"), step=8)
    noisy = perturb_rays(rays, 1e-3, rng)
    v = rays.origins - noisy.origins
    off = v - np.einsum("ij,ij->i", v, noisy.directions)[:, None] * noisy.directions
    assert np.sqrt(np.mean(np.sum(off**2, axis=1)) / 2) == pytest.approx(1e-3, rel=0.05)
    with pytest.raises(ValueError, match="perturb_rays: distance must be finite and positive"):
        perturb_rays(rays, 1e-3, rng, distance=0.0)


def test_cli_prints_class_entities_and_residuals(capsys):
    assert main(["classify", "--device", "stereo-rig", "--step", "24", "--noise", "1e-4"]) == 0
    out = capsys.readouterr().out
    assert "class: axial   (true class: axial)" in out
    assert "  line  d (" in out  # the fitted baseline
    for name in ("single-ray", "central", "x-slit", "axial", "noncentral"):
        assert f"\n{name} " in out
    assert "RMS residual" in out


def test_cli_bad_arguments(capsys):
    assert main(["classify", "--device", "no-such-device"]) == 2
    assert "device: name must be one of" in capsys.readouterr().err
    assert main(["classify", "--device", "pinhole", "--noise", "-1"]) == 2
    assert "--noise must be a positive number" in capsys.readouterr().err
    assert main(["classify", "--device", "pinhole", "--step", "0"]) == 2
    assert "--step must be a positive integer" in capsys.readouterr().err


def test_cli_classifies_a_camera_file(tmp_path, capsys):
    """--camera: the rays of a saved camera as they are (a stereo rig's: axial; a fisheye: central)."""
    from raycam import sim
    from raycam.models import GenericCamera, KannalaBrandt

    dev = sim.device("stereo-rig")
    pix = dev.pixels(16)
    rays, valid = dev.rays(pix)
    cam = GenericCamera.from_rays(pix[valid], rays[valid], kind="noncentral", width=dev.width, height=dev.height)
    cam.save(str(tmp_path / "rig.json"))
    assert main(["classify", "--camera", str(tmp_path / "rig.json"), "--noise", "1e-6", "--step", "16"]) == 0
    out = capsys.readouterr().out
    assert "GenericCamera" in out and "class: axial" in out
    KannalaBrandt(640, 480, 200.0, 200.0, 320.0, 240.0, k=(0.01, 0.0, 0.0, 0.0)).save(str(tmp_path / "kb.json"))
    assert main(["classify", "--camera", str(tmp_path / "kb.json"), "--noise", "1e-6", "--step", "32"]) == 0
    assert "class: central" in capsys.readouterr().out


def test_cli_camera_file_errors(tmp_path, capsys):
    assert main(["classify", "--camera", str(tmp_path / "none.json"), "--noise", "1e-6"]) == 2
    assert "no camera file" in capsys.readouterr().err
    assert main(["classify", "--camera", str(tmp_path / "none.json")]) == 2
    assert "--noise is required with --camera" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # one source only: argparse's usage error
        main(["classify", "--camera", "x.json", "--device", "pinhole"])
    assert "not allowed with argument" in capsys.readouterr().err
