"""The mrcal LENSMODEL_SPLINED_STEREOGRAPHIC export: the written .cameramodel, read as plain text
and projected by a second implementation written here from mrcal's description (a scalar loop,
sharing nothing with raycam.io.mrcal_splined), reproduces the camera within the reported fit
error; exact on a camera the model represents exactly; errors are clean."""

from __future__ import annotations

import ast
import math
import re

import numpy as np
import pytest

from raycam.io import export_camera, import_camera
from raycam.io.mrcal_splined import MrcalSplined, fit_mrcal_splined, parse_lensmodel
from raycam.models import KannalaBrandt, PinholeBrown, SplineCentral

KB = KannalaBrandt(640, 480, 250.0, 251.0, 321.0, 239.0, k=(0.01, -0.005, 0.001, 0.0))


def _reference_project(model: dict, p) -> tuple[float, float]:
    """mrcal's splined stereographic projection of one point, from its documentation."""
    cfg = dict(re.findall(r"(order|Nx|Ny|fov_x_deg)=(\d+)", model["lensmodel"]))
    nx, ny, fov = int(cfg["Nx"]), int(cfg["Ny"]), float(cfg["fov_x_deg"])
    assert int(cfg["order"]) == 3
    fx, fy, cx, cy = model["intrinsics"][:4]
    ctrl = model["intrinsics"][4:]
    x, y, z = p
    norm = math.sqrt(x * x + y * y + z * z)
    ux, uy = 2 * x / (norm + z), 2 * y / (norm + z)
    u_edge = 2 * math.tan(math.radians(fov) / 2 / 2)
    seg = (nx - 1 - 2) / (2 * u_edge)
    ix, iy = ux * seg + (nx - 1) / 2, uy * seg + (ny - 1) / 2
    ix0 = min(max(int(math.floor(ix)), 1), nx - 3)
    iy0 = min(max(int(math.floor(iy)), 1), ny - 3)

    def basis(t):
        return [(1 - t) ** 3 / 6, (3 * t**3 - 6 * t**2 + 4) / 6, (-3 * t**3 + 3 * t**2 + 3 * t + 1) / 6, t**3 / 6]

    bx, by = basis(ix - ix0), basis(iy - iy0)
    dux = duy = 0.0
    for j in range(4):
        for i in range(4):
            k = 2 * ((iy0 - 1 + j) * nx + (ix0 - 1 + i))
            dux += by[j] * bx[i] * ctrl[k]
            duy += by[j] * bx[i] * ctrl[k + 1]
    return (ux + dux) * fx + cx, (uy + duy) * fy + cy


def _read(path):
    text = re.sub(r"#[^\n]*", "", path.read_text())
    return ast.literal_eval(text.strip())


@pytest.mark.parametrize("camera", [KB, SplineCentral.from_camera(KB, 6), PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0,
                                                                                   dist=(-0.2, 0.05, 0.0, 0.0, 0.0))],
                         ids=["kannala-brandt", "spline", "pinhole"])
def test_written_file_projects_like_the_camera(camera, rng, tmp_path):
    path = tmp_path / "cam.cameramodel"
    res = export_camera(camera, "mrcal-splined", path)
    model = _read(path)
    assert model["lensmodel"] == res.camera.lensmodel and model["imagersize"] == [640, 480]
    assert model["rt_cam_ref"] == [0.0] * 6 and len(model["intrinsics"]) == 4 + 2 * res.camera.nx * res.camera.ny
    assert res.rms_px < 0.01 and res.max_px < 0.05, res
    q = np.c_[rng.uniform(5, 635, 300), rng.uniform(5, 475, 300)]
    d, ok = camera.unproject(q)
    mine = np.array([_reference_project(model, p) for p in d[ok]])
    # the independent projection of the file: within the reported maximum fit error of the camera
    assert np.abs(np.linalg.norm(mine - q[ok], axis=1)).max() <= 1.5 * res.max_px + 1e-9
    # and raycam's MrcalSplined agrees with it to rounding
    np.testing.assert_allclose(res.camera.project(d[ok])[0], mine, atol=1e-9)
    back = import_camera(path)
    assert isinstance(back, MrcalSplined) and np.array_equal(back.intrinsics, res.camera.intrinsics)


def test_pure_stereographic_camera_is_exact(tmp_path):
    sp = SplineCentral.from_camera(KB, 6)
    st = sp.with_params(np.zeros_like(sp.params))  # pixel = f q + c, q = xy / (|p| + z): mrcal's base, f / 2
    res = export_camera(st, "mrcal-splined", tmp_path / "s.cameramodel")
    assert res.max_px < 1e-9
    np.testing.assert_allclose([res.camera.fx, res.camera.fy], [st.fx / 2, st.fy / 2], rtol=1e-12)
    np.testing.assert_allclose([res.camera.cx, res.camera.cy], [st.cx, st.cy], atol=1e-9)
    assert np.abs(res.camera.control).max() < 1e-10


def test_knots_cover_the_field_of_view():
    """A 190 degree fisheye: the knots reach every calibrated ray, Ny follows the aspect ratio."""
    wide = KannalaBrandt(800, 600, 240.0, 240.0, 399.5, 299.5)  # 191 deg across, 238 deg on the diagonal
    v, u = np.mgrid[0:600:10, 0:800:10]
    q = np.c_[u.ravel(), v.ravel()].astype(float)
    d, ok = wide.unproject(q)
    cam = fit_mrcal_splined(q[ok], d[ok], 800, 600, nx=20)
    assert cam.project(d[ok])[1].all() and cam.fov_x_deg > 180
    assert parse_lensmodel(cam.lensmodel) == (3, 20, cam.ny, cam.fov_x_deg) and 12 <= cam.ny <= 20
    err = np.linalg.norm(cam.project(d[ok])[0] - q[ok], axis=1)
    assert err.max() < 0.1


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="parse_lensmodel: .*order=2.*: only order=3 with"):
        parse_lensmodel("LENSMODEL_SPLINED_STEREOGRAPHIC_order=2_Nx=16_Ny=12_fov_x_deg=120")
    with pytest.raises(ValueError, match="parse_lensmodel: expected"):
        parse_lensmodel("LENSMODEL_OPENCV8")
    with pytest.raises(ValueError, match="needs 388 finite intrinsics, got 3"):
        MrcalSplined.from_intrinsics("LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=120", [1, 2, 3], 9, 9)
    q = np.zeros((10, 2))
    with pytest.raises(ValueError, match="fit_mrcal_splined: a direction points straight backwards"):
        fit_mrcal_splined(q, np.tile([0.0, 0.0, -1.0], (10, 1)), 9, 9)
    with pytest.raises(ValueError, match="fit_mrcal_splined: need at least 8 pixels"):
        fit_mrcal_splined(q[:3], np.tile([0.0, 0.0, 1.0], (3, 1)), 9, 9)
    with pytest.raises(ValueError, match="fit_mrcal_splined: nx must be >= 4"):
        fit_mrcal_splined(*[a[::40] for a in _kb_samples()], 640, 480, nx=3)


def _kb_samples():
    v, u = np.mgrid[0:480:8, 0:640:8]
    q = np.c_[u.ravel(), v.ravel()].astype(float)
    d, ok = KB.unproject(q)
    return q[ok], d[ok]
