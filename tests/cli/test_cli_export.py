"""raycam export: camera file in, peer file out."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("cv2")

from raycam.cli import main  # noqa: E402
from raycam.io.export import import_camera  # noqa: E402
from raycam.models import KannalaBrandt  # noqa: E402


def test_export_cli(tmp_path, capsys):
    cam = KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0, k=(0.05, -0.01, 0.002, 0.0))
    cam.to_generic(step=16).save(str(tmp_path / "camera.json"))
    out = tmp_path / "cameras.txt"
    assert main(["export", str(tmp_path), "--format", "colmap", "--colmap-model", "OPENCV_FISHEYE",
                 "--out", str(out)]) == 0
    assert "fit RMS" in capsys.readouterr().out
    back = import_camera(out)
    assert isinstance(back, KannalaBrandt) and np.allclose(back.params, cam.params, atol=1e-4)
    assert main(["export", str(tmp_path / "none"), "--format", "opencv", "--out", str(tmp_path / "c.yaml")]) == 2
    assert "no camera file" in capsys.readouterr().err


def test_export_cli_mrcal_splined(tmp_path, capsys):
    """A GenericCamera (the per-pixel route's) to LENSMODEL_SPLINED_STEREOGRAPHIC: fitted in the
    best-fitting Kannala-Brandt frame, the error printed, the file read back."""
    from raycam.io.mrcal_splined import MrcalSplined

    cam = KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0, k=(0.05, -0.01, 0.002, 0.0))
    cam.to_generic(step=16).save(str(tmp_path / "camera.json"))
    out = tmp_path / "cam.cameramodel"
    assert main(["export", str(tmp_path), "--format", "mrcal-splined", "--splined-nx", "12", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    rms = float(text.split("fit RMS ")[1].split(" px")[0])
    assert rms < 0.01
    back = import_camera(out)
    assert isinstance(back, MrcalSplined) and back.nx == 12
    q = np.array([[320.0, 240.0], [40.0, 30.0], [600.0, 450.0]])
    np.testing.assert_allclose(back.project(cam.unproject(q)[0])[0], q, atol=0.05)
