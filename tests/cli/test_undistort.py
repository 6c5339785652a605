"""raycam undistort: camera + images in, remapped images out (a folder written whole)."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from raycam._atomic import _umask  # noqa: E402
from raycam.cli import main  # noqa: E402
from raycam.io.export import export_camera  # noqa: E402
from raycam.maps import remap  # noqa: E402
from raycam.models import PinholeBrown  # noqa: E402

CAM = PinholeBrown(160, 120, 120.0, 120.0, 79.5, 59.5, dist=(-0.2, 0.05, 0.0, 0.0, 0.0))


def test_undistort_cli(tmp_path, rng, capsys):
    img = rng.integers(0, 255, (120, 160), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    export_camera(CAM, "opencv", tmp_path / "cam.yaml")
    out = tmp_path / "out"
    assert main(["undistort", str(tmp_path / "cam.yaml"), str(tmp_path / "a.png"), "--out", str(out)]) == 0
    got = cv2.imread(str(out / "a.png"), cv2.IMREAD_UNCHANGED)
    mx, my = remap(CAM, "pinhole")
    want = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    assert np.array_equal(got, want)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]  # no temp folder left
    assert (out.stat().st_mode & 0o777) == 0o777 & ~_umask()
    # a failure leaves no output folder
    cv2.imwrite(str(tmp_path / "small.png"), img[:50])
    assert main(["undistort", str(tmp_path / "cam.yaml"), str(tmp_path / "a.png"), str(tmp_path / "small.png"),
                 "--to", "cylindrical", "--out", str(tmp_path / "out2")]) == 2
    assert "is not the camera's 160x120" in capsys.readouterr().err
    assert not (tmp_path / "out2").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out2.")]
    # the images' own folder is never taken for an output folder (it would be replaced whole)
    assert main(["undistort", str(tmp_path / "cam.yaml"), str(tmp_path / "a.png"), "--out", str(tmp_path)]) == 2
    assert "holds files this command does not write" in capsys.readouterr().err
    assert (tmp_path / "a.png").exists() and (tmp_path / "cam.yaml").exists()


def test_undistort_checks_every_image_before_remapping_any(tmp_path, rng, capsys, monkeypatch):
    export_camera(CAM, "opencv", tmp_path / "cam.yaml")
    cv2.imwrite(str(tmp_path / "a.png"), rng.integers(0, 255, (120, 160), dtype=np.uint8))
    (tmp_path / "notes.png").write_text("not an image")

    def no_remap(*args, **kwargs):
        raise AssertionError("an image was remapped before every image was checked")

    monkeypatch.setattr(cv2, "remap", no_remap)
    argv = ["undistort", str(tmp_path / "cam.yaml"), str(tmp_path / "a.png"), str(tmp_path / "notes.png")]
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "cannot read the image" in err and "notes.png" in err and "a.png" not in err
    assert not (tmp_path / "o").exists()
