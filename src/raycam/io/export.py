"""Export a calibrated central camera to the files other tools read, and import them back.

Formats (``export_camera(camera, format, path)``):

========================  =====================================================================
``opencv``                pinhole + 8 rational Brown-Conrady coefficients, YAML (or .json/.xml
                          by the file name) with the keys of OpenCV's calibration sample:
                          ``image_width``, ``image_height``, ``camera_matrix``,
                          ``distortion_coefficients``; readable by ``cv2.FileStorage``
``opencv-fisheye``        the same keys, Kannala-Brandt (``cv2.fisheye``), 4 coefficients
``omnidir``               the unified (Mei) model of ``cv2.omnidir``: also ``xi``
``colmap``                one line of COLMAP's ``cameras.txt``: OPENCV, OPENCV_FISHEYE or
                          FULL_OPENCV (``colmap_model``); COLMAP puts (0, 0) at the corner of
                          the top-left pixel, so cx, cy are shifted by +0.5
``mrcal``                 a ``.cameramodel`` (LENSMODEL_OPENCV8), mrcal's Python-literal text
``mrcal-splined``         a ``.cameramodel`` with LENSMODEL_SPLINED_STEREOGRAPHIC (order 3),
                          fitted in the camera's own frame (:mod:`raycam.io.mrcal_splined`)
========================  =====================================================================

Every export fits the parametric model to the camera's rays over its calibrated region
(:func:`raycam.models.fit.fit_parametric`) and reports the fit's RMS and maximum pixel error;
a camera that already is that model is written exactly (error 0). A fit worse than
``warn_rms_px`` warns. A non-central camera is refused, unless ``central_approximation``:
then its ray directions are fitted as if they met in one point and the spread of the rays'
origins is stated in the result's warnings.

:func:`import_camera` reads the same files back as raycam parametric cameras.
"""

from __future__ import annotations

import ast
import datetime as _dt
import os
import re
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._atomic import write_atomic
from .._validate import check_choice, check_input_file, check_positive, parse_float, parse_image_side, read_input_text
from ..geometry.poses import so3_log
from ..models.camera import in_image
from ..models.parametric import KannalaBrandt, PinholeBrown, UnifiedOmni
from ._opencv import open_file_storage, printable

__all__ = ["EXPORT_FORMATS", "COLMAP_MODELS", "ExportResult", "export_camera", "import_camera", "camera_samples"]

#: format -> the model fitted for it
EXPORT_FORMATS = {"opencv": "opencv8", "opencv-fisheye": "kannala-brandt", "omnidir": "unified",
                  "colmap": None, "mrcal": "opencv8", "mrcal-splined": "splined"}
#: COLMAP model -> (fitted model, number of distortion coefficients written)
COLMAP_MODELS = {"OPENCV": ("opencv5", 4), "FULL_OPENCV": ("opencv8", 8), "OPENCV_FISHEYE": ("kannala-brandt", 4)}
_COLMAP_SHIFT = 0.5  # COLMAP pixel = raycam pixel + 0.5
_MAX_RAYS = 20000


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_camera` wrote.

    Attributes:
        path: the file.
        format: the format name (and COLMAP model, e.g. ``colmap:FULL_OPENCV``).
        camera: the camera written (a parametric model, or a
            :class:`~raycam.io.mrcal_splined.MrcalSplined`; raycam pixel convention).
        rms_px, max_px: the fit's pixel error over the calibrated region (0 for an exact write).
        n: number of rays the error is over.
        warnings: poor fit, central approximation of a non-central camera, ...
    """

    path: Path
    format: str
    camera: object  # PinholeBrown | KannalaBrandt | UnifiedOmni | MrcalSplined
    rms_px: float
    max_px: float
    n: int
    warnings: tuple[str, ...] = field(default=())

    def __str__(self) -> str:
        s = f"{self.format} -> {self.path}: fit RMS {self.rms_px:.4f} px, max {self.max_px:.4f} px over {self.n} rays"
        return s + "".join(f"\n  warning: {w}" for w in self.warnings)


# ---------------------------------------------------------------- rays of a camera

def camera_samples(camera, *, step: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Calibrated (pixels (N,2), directions (N,3), origins (N,3)) of a camera, in the image.

    A :class:`~raycam.models.GenericCamera` gives its calibrated samples; a parametric camera
    is sampled on a grid of ``step`` pixels (default: about 40 samples across; the last row
    and column included). At most
    20000 rays, an even subset of them.
    """
    from ..models.generic import GenericCamera
    from ..models.spline import image_grid

    if isinstance(camera, GenericCamera):
        q = camera.sample_pixels if camera.grid is None else camera.grid.pixels().reshape(-1, 2)
        m = np.asarray(camera.mask).reshape(-1)
        rays, ok = camera.rays(q[m])
        q, d, o = q[m][ok], rays.directions[ok], rays.origins[ok]
    elif all(hasattr(camera, a) for a in ("width", "height", "unproject")) and getattr(camera, "central", True):
        # a parametric or continuous central camera (SplineCentral: only where its data reached)
        # the last column and row too, so that the fit and its error reach the image's edges
        _, _, q = image_grid("export_camera", camera, "unproject", step or max(1, max(camera.width, camera.height) // 40))
        d, ok = camera.unproject(q)
        if hasattr(camera, "in_domain"):
            ok &= np.asarray(camera.in_domain(q), bool)
        q, d = q[ok], d[ok]
        o = np.zeros_like(d)
    elif hasattr(camera, "rays") and not getattr(camera, "central", True):
        # a continuous or parametric axial / non-central camera: its lines on the same grid
        _, _, q = image_grid("export_camera", camera, "rays", step or max(1, max(camera.width, camera.height) // 40))
        rays, ok = camera.rays(q)
        if hasattr(camera, "in_domain"):
            ok &= np.asarray(camera.in_domain(q), bool)
        d = rays.directions[ok]
        q, d, o = q[ok], d / np.linalg.norm(d, axis=1, keepdims=True), rays.origins[ok]
    else:
        raise TypeError(f"export_camera: camera must be a GenericCamera, a central camera with width, height and "
                        f"unproject, or a non-central one with rays, got {type(camera).__name__}")
    inside = in_image(q, camera.width, camera.height)
    keep = np.flatnonzero(inside)
    if len(keep) > _MAX_RAYS:  # a dense per-pixel camera: an even subset is plenty for 12 parameters
        keep = keep[np.linspace(0, len(keep) - 1, _MAX_RAYS).astype(int)]
    return q[keep], d[keep], o[keep]


def _exact(camera, model: str):
    """``camera`` as ``model`` without a fit, or None when it is another model."""
    if model in ("opencv8", "opencv5") and isinstance(camera, PinholeBrown):
        k = np.zeros(8)
        k[: len(camera.dist)] = camera.dist
        if model == "opencv5" and np.any(k[5:]):
            return None
        return PinholeBrown(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy,
                            dist=tuple(k if model == "opencv8" else k[:5]))
    if model == "kannala-brandt" and isinstance(camera, KannalaBrandt):
        return camera
    if model == "unified" and isinstance(camera, UnifiedOmni):
        dist = camera.dist or (0.0, 0.0, 0.0, 0.0)
        return UnifiedOmni(camera.width, camera.height, camera.xi, camera.fx, camera.fy, camera.cx, camera.cy, dist=dist)
    return None


def _errors(camera, q: NDArray, d: NDArray) -> NDArray[np.float64]:
    pix, ok = camera.project(d)
    return np.where(ok, np.linalg.norm(pix - q, axis=1), np.inf)


def _fix_k3(fit_cam: PinholeBrown, q: NDArray, d: NDArray) -> PinholeBrown:
    """Refit an opencv5 camera with k3 = 0 (COLMAP's OPENCV has k1, k2, p1, p2 only)."""
    from scipy.optimize import least_squares

    free = np.array([0, 1, 2, 3, 4, 5, 6, 7])
    p0 = fit_cam.params.copy()
    p0[8] = 0.0

    def cam(p):
        full = p0.copy()
        full[free] = p
        return fit_cam.with_params(full)

    def res(p):
        pix, ok = cam(p).project(d)
        r = pix - q
        r[~ok] = 0.0
        return r.ravel()

    def jac(p):
        _, ok, _, dk = cam(p).project(d, return_jacobian=True)
        J = np.nan_to_num(dk[:, :, free])
        J[~ok] = 0.0
        return J.reshape(-1, len(free))

    sol = least_squares(res, p0[free], jac=jac, method="lm")
    return cam(sol.x)


def _parametric_for(camera, model: str, *, central_approximation: bool, func: str):
    """(parametric camera, rms, max, n, warnings, model_from_camera rotation) for writing
    ``camera`` as ``model``."""
    from ..models.fit import fit_parametric

    fit_model = "opencv5" if model == "opencv4" else model
    exact = _exact(camera, model if model != "opencv4" else "opencv5")
    if exact is not None and (model != "opencv4" or exact.dist[4] == 0.0):
        q, d, _ = camera_samples(exact)
        return exact, 0.0, 0.0, len(q), [], np.eye(3)
    q, d, notes = _central_samples(camera, model, central_approximation=central_approximation, func=func)
    # the model's own frame (z its optical axis): a generic camera's frame is the calibration's
    # (a board's, or wherever the bundle adjustment's free rotation left it)
    fit = fit_parametric(q, d, fit_model, camera.width, camera.height, fit_rotation=True)
    cam = fit.camera
    _note_rotation(notes, model, fit.rotation)
    d = d @ fit.rotation.T
    if model == "opencv4":
        cam = _fix_k3(cam, q, d)
    return (cam, *_error_summary(cam, q, d, model, notes), notes, fit.rotation)


def _note_rotation(notes: list[str], model: str, R: NDArray) -> None:
    # the angle from the rotation vector: arccos of the trace has a rounding floor of ~1e-6 deg
    angle = float(np.degrees(np.linalg.norm(so3_log(R))))
    if angle > 1e-6:
        notes.append(f"the {model} model's frame is rotated {angle:.4g} deg from the camera's (rotation vector "
                     f"model_from_camera {np.round(so3_log(R), 9).tolist()}): poses given in the "
                     "camera's frame need it")


def _error_summary(cam, q: NDArray, d: NDArray, model: str, notes: list[str]) -> tuple[float, float, int]:
    """(rms, max, n) pixel error of ``cam`` on the samples; rays outside its domain noted."""
    err = _errors(cam, q, d)
    ok = np.isfinite(err)
    if not ok.all():
        notes.append(f"{int((~ok).sum())} of {len(q)} calibrated rays are outside the {model} model's domain")
    rms = float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else float("nan")
    return rms, float(err[ok].max()) if ok.any() else float("nan"), int(ok.sum())


def _splined_for(camera, *, nx: int, central_approximation: bool, func: str):
    """(MrcalSplined, rms, max, n, warnings, model_from_camera rotation): the splined model fitted in the camera's own frame
    (a central model's), or, for a GenericCamera (whose frame is its calibration's), in the frame
    of the Kannala-Brandt model that fits its rays best (z the optical axis; stated)."""
    from ..models.fit import fit_parametric
    from ..models.generic import GenericCamera
    from .mrcal_splined import fit_mrcal_splined

    q, d, notes = _central_samples(camera, "LENSMODEL_SPLINED_STEREOGRAPHIC", central_approximation=central_approximation,
                                   func=func)
    if isinstance(camera, GenericCamera):  # the error over the calibrated samples themselves
        R = fit_parametric(q, d, "kannala-brandt", camera.width, camera.height, fit_rotation=True).rotation
        _note_rotation(notes, "splined", R)
        d = d @ R.T
        cam = fit_mrcal_splined(q, d, camera.width, camera.height, nx=nx)
        return (cam, *_error_summary(cam, q, d, "splined", notes), notes, R)
    cam = fit_mrcal_splined(q, d, camera.width, camera.height, nx=nx)
    # a continuous camera: the error on a grid twice as dense as the fitted one (between the samples too)
    qe, de, _ = camera_samples(camera, step=max(1, max(camera.width, camera.height) // 80))
    return (cam, *_error_summary(cam, qe, de, "splined", notes), notes, np.eye(3))


def _kind(camera) -> str:
    """``camera``'s kind, one of :data:`raycam.models.generic.KINDS`: a GenericCamera's own, else
    from the model's ``central`` and ``axial`` flags (a model without them is central)."""
    from ..models.generic import GenericCamera

    if isinstance(camera, GenericCamera):
        return camera.kind
    return "central" if getattr(camera, "central", True) else "axial" if getattr(camera, "axial", False) else "noncentral"


def _central_samples(camera, model: str, *, central_approximation: bool, func: str):
    """(pixels, directions, notes): the camera's calibrated samples; a non-central camera is
    refused unless ``central_approximation`` (then the rays' spread is noted)."""
    notes: list[str] = []
    kind = _kind(camera)
    if kind != "central":
        if not central_approximation:
            raise ValueError(f"{func}: the camera is {kind}, and {model} describes central cameras only; "
                             "pass central_approximation=True (CLI: --central-approximation) to export the best "
                             "central approximation with its error stated")
    q, d, o = camera_samples(camera)
    if kind != "central":
        # the point nearest to all rays (least squares), and how far the rays pass from it
        P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        c = np.linalg.lstsq(P.sum(0), np.einsum("nij,nj->i", P, o), rcond=None)[0]
        w = (c - o) - np.sum((c - o) * d, axis=1, keepdims=True) * d
        spread = np.linalg.norm(w, axis=1)
        notes.append(f"non-central camera exported as its central approximation: the rays pass the best common "
                     f"point by {np.sqrt(np.mean(spread ** 2)):.3g} RMS, {spread.max():.3g} max (scene units); "
                     "the pixel error below is that of the directions only")
    if len(q) < 8:
        raise ValueError(f"{func}: the camera has {len(q)} calibrated rays in the image, need at least 8")
    return q, d, notes


# ---------------------------------------------------------------- writers

_ROTATION_NOTE = ("the model's frame from the raycam camera's (rotation vector, rad): a pose cam_from_target of "
                  "the calibration maps into the model's frame as R = exp(rvec) R_cam, t = exp(rvec) t_cam")


def _header_line(fmt: str) -> str:
    from .. import __version__

    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    argv = " ".join(sys.argv) if sys.argv and sys.argv[0] else "python"
    return printable(f"generated by raycam {__version__} on {now}: {argv} ({fmt})")  # an argv not UTF-8


def _write_opencv(path: Path, cam, fmt: str, rms: float, mx: float, rvec: NDArray) -> None:
    import cv2

    ext = path.suffix.lower() if path.suffix.lower() in (".yaml", ".yml", ".json", ".xml") else ".yaml"
    fs = cv2.FileStorage(ext, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.writeComment(_header_line(fmt))
    fs.write("image_width", int(cam.width))
    fs.write("image_height", int(cam.height))
    K = np.array([[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]])
    fs.write("camera_matrix", K)
    if fmt == "opencv":
        D, model = np.asarray(cam.dist, float).reshape(1, -1), "rational_polynomial"
    elif fmt == "opencv-fisheye":
        D, model = np.asarray(cam.k, float).reshape(1, 4), "fisheye"
    else:
        D, model = np.asarray(cam.dist, float).reshape(1, 4), "omnidir"
        fs.write("xi", np.array([[cam.xi]]))
    fs.write("distortion_coefficients", D)
    fs.write("distortion_model", model)
    fs.write("fit_rms_px", float(rms))
    fs.write("fit_max_px", float(mx))
    fs.writeComment(_ROTATION_NOTE)
    fs.write("model_from_camera_rvec", np.asarray(rvec, float).reshape(1, 3))
    text = fs.releaseAndGetString()
    write_atomic(path, text)


def _colmap_line(cam, colmap_model: str, camera_id: int = 1) -> str:
    p = cam.params.copy()
    p[2:4] += _COLMAP_SHIFT
    n = COLMAP_MODELS[colmap_model][1]
    vals = list(p[:4]) + list(p[4:4 + n])
    return f"{camera_id} {colmap_model} {cam.width} {cam.height} " + " ".join(repr(float(x)) for x in vals)


def _write_colmap(path: Path, cam, colmap_model: str, rvec: NDArray) -> None:
    text = ("# " + _header_line(f"colmap {colmap_model}") + "\n"
            f"# {_ROTATION_NOTE}: model_from_camera_rvec {' '.join(repr(float(x)) for x in rvec)}\n"
            "# Camera list with one line of data per camera:\n"
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
            "# Number of cameras: 1\n" + _colmap_line(cam, colmap_model) + "\n")
    write_atomic(path, text)


def _write_mrcal(path: Path, cam, rms: float, mx: float, rvec: NDArray) -> None:
    """A .cameramodel of an OPENCV8 (PinholeBrown) or a splined (MrcalSplined) camera."""
    lens = getattr(cam, "lensmodel", "LENSMODEL_OPENCV8")
    vals = ", ".join(repr(float(x)) for x in cam.params)
    text = ("# " + _header_line(f"mrcal {lens}") + "\n"
            f"# fit to the calibrated rays: RMS {rms:.6g} px, max {mx:.6g} px\n"
            f"# {_ROTATION_NOTE}: model_from_camera_rvec {' '.join(repr(float(x)) for x in rvec)}\n"
            "{\n"
            f"    'lensmodel': '{lens}',\n"
            "    # intrinsics are fx,fy,cx,cy,distortion0,distortion1,....\n"
            f"    'intrinsics': [ {vals},],\n"
            "    # extrinsics are rt_fromref\n"
            "    'extrinsics': [ 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,],\n"
            "    'rt_cam_ref': [ 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,],\n"
            f"    'imagersize': [ {int(cam.width)}, {int(cam.height)},],\n"
            "}\n")
    write_atomic(path, text)


#: the most knots across a mrcal-splined export may have (mrcal's own models use 10 to 60)
MAX_SPLINED_NX = 64


def export_camera(camera, format: str, path: str | os.PathLike, *, colmap_model: str = "FULL_OPENCV",
                  warn_rms_px: float = 0.25, central_approximation: bool = False, splined_nx: int = 16) -> ExportResult:
    """Write ``camera`` in another tool's format.

    Args:
        camera: a central :class:`~raycam.models.GenericCamera` or a parametric camera.
        format: one of :data:`EXPORT_FORMATS`.
        path: the file to write (atomically).
        colmap_model: for ``colmap``: OPENCV, FULL_OPENCV or OPENCV_FISHEYE.
        warn_rms_px: a fit with a larger RMS pixel error warns (``UserWarning``).
        central_approximation: export a non-central camera as its best central approximation.
        splined_nx: for ``mrcal-splined``: knots across (Nx); Ny and fov_x_deg follow from the
            calibrated region (:func:`raycam.io.mrcal_splined.fit_mrcal_splined`).

    Returns:
        :class:`ExportResult` with the fit's RMS and max pixel error.

    Raises:
        ValueError: an unknown format or COLMAP model, a non-central camera (see above),
            too few calibrated rays.
    """
    func = "export_camera"
    check_choice(func, "format", format, EXPORT_FORMATS)
    check_positive(func, "warn_rms_px", warn_rms_px, allow_zero=True)
    if (isinstance(splined_nx, bool) or not isinstance(splined_nx, (int, np.integer))
            or not 4 <= splined_nx <= MAX_SPLINED_NX):  # the fit's design matrix grows with nx^2
        raise ValueError(f"{func}: splined_nx must be an integer from 4 to {MAX_SPLINED_NX}, got {splined_nx!r}")
    path = Path(path)
    if format == "colmap":
        check_choice(func, "colmap_model", colmap_model, COLMAP_MODELS)
        model = {"OPENCV": "opencv4", "FULL_OPENCV": "opencv8", "OPENCV_FISHEYE": "kannala-brandt"}[colmap_model]
    else:
        model = EXPORT_FORMATS[format]
    if format == "mrcal-splined":
        cam, rms, mx, n, notes, R = _splined_for(camera, nx=splined_nx, central_approximation=central_approximation,
                                              func=func)
    else:
        cam, rms, mx, n, notes, R = _parametric_for(camera, model, central_approximation=central_approximation,
                                                 func=func)
    if not (rms <= warn_rms_px):
        notes.append(f"the {model} model fits the camera poorly: RMS {rms:.3g} px, max {mx:.3g} px "
                     f"(warn_rms_px={warn_rms_px})")
    for note in notes:
        warnings.warn(f"{func}: {note}", UserWarning, stacklevel=2)
    # the model's frame against the camera's, in the file: the calibration's poses (camera.json's
    # cam_from_target, in the camera's frame) reproject with the exported model once rotated by it
    rvec = np.round(so3_log(R), 12) + 0.0
    if format in ("opencv", "opencv-fisheye", "omnidir"):
        _write_opencv(path, cam, format, rms, mx, rvec)
    elif format == "colmap":
        _write_colmap(path, cam, colmap_model, rvec)
    else:
        _write_mrcal(path, cam, rms, mx, rvec)
    name = f"colmap:{colmap_model}" if format == "colmap" else format
    return ExportResult(path, name, cam, rms, mx, n, tuple(notes))


# ---------------------------------------------------------------- readers

def _guess_format(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".cameramodel"):
        return "mrcal"
    if name.endswith(".txt"):
        return "colmap"
    return "opencv"


def _read_opencv(path: Path, func: str):
    fs = open_file_storage(func, path)
    try:
        def mat(*keys):
            for k in keys:
                node = fs.getNode(k)
                if not node.empty():
                    return node.mat()
            return None

        K = mat("camera_matrix", "K", "cameraMatrix")
        D = mat("distortion_coefficients", "D", "dist_coeffs", "distCoeffs")
        xi = mat("xi")
        w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
        model = fs.getNode("distortion_model").string() if not fs.getNode("distortion_model").empty() else ""
    finally:
        fs.release()
    if K is None or np.shape(K) != (3, 3):
        raise ValueError(f"{func}: {path} has no 3x3 camera_matrix")
    if not (w > 0 and h > 0):
        raise ValueError(f"{func}: {path} has no image_width / image_height")
    D = np.zeros(0) if D is None else np.asarray(D, float).ravel()
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if abs(K[0, 1]) > 1e-12 * abs(fx):
        raise ValueError(f"{func}: {path}: a skewed camera_matrix (K[0,1] = {K[0, 1]}) is not supported")
    w, h = int(w), int(h)
    if xi is not None:
        if len(D) != 4:
            raise ValueError(f"{func}: {path}: omnidir needs 4 distortion coefficients, got {len(D)}")
        return UnifiedOmni(w, h, float(np.ravel(xi)[0]), fx, fy, cx, cy, dist=tuple(D))
    if model == "fisheye":
        if len(D) != 4:
            raise ValueError(f"{func}: {path}: fisheye needs 4 distortion coefficients, got {len(D)}")
        return KannalaBrandt(w, h, fx, fy, cx, cy, k=tuple(D))
    if len(D) > 8 and np.any(D[8:]):
        raise ValueError(f"{func}: {path}: thin-prism / tilt coefficients (beyond 8) are not supported")
    k = np.zeros(8)
    k[: min(len(D), 8)] = D[:8]
    return PinholeBrown(w, h, fx, fy, cx, cy, dist=tuple(k) if np.any(k[5:]) else tuple(k[:5]))


def _read_colmap(path: Path, func: str, camera_id: int | None):
    for k, line in enumerate(read_input_text(func, path).splitlines()):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        where = f"{path}: line {k + 1}"
        if len(parts) < 4 or not parts[0].isdigit():  # a truncated line was an IndexError
            raise ValueError(f"{func}: {where} must be 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...', got {line[:60]!r}")
        if camera_id is not None and int(parts[0]) != camera_id:
            continue
        model = parts[1]
        w, h = (parse_image_side(func, f"{where}: {name}", x) for name, x in (("WIDTH", parts[2]), ("HEIGHT", parts[3])))
        p = np.array([parse_float(func, f"{where}: PARAMS", x) for x in parts[4:]])
        if model not in COLMAP_MODELS and model not in ("PINHOLE", "SIMPLE_PINHOLE"):
            raise ValueError(f"{func}: COLMAP model must be one of "
                             f"{', '.join(list(COLMAP_MODELS) + ['PINHOLE', 'SIMPLE_PINHOLE'])}, got {model!r}")
        if model == "SIMPLE_PINHOLE":
            p = np.r_[p[0], p]
        want = 4 + COLMAP_MODELS.get(model, (None, 0))[1]
        if len(p) != want:
            raise ValueError(f"{func}: {path}: {model} needs {want} parameters, got {len(p)}")
        fx, fy, cx, cy = p[0], p[1], p[2] - _COLMAP_SHIFT, p[3] - _COLMAP_SHIFT
        if model == "OPENCV_FISHEYE":
            return KannalaBrandt(w, h, fx, fy, cx, cy, k=tuple(p[4:]))
        k = np.zeros(8)
        k[: len(p) - 4] = p[4:] if model != "OPENCV" else np.r_[p[4:8]]
        return PinholeBrown(w, h, fx, fy, cx, cy, dist=tuple(k) if np.any(k[5:]) else tuple(k[:5]))
    raise ValueError(f"{func}: {path} holds no camera" + (f" with id {camera_id}" if camera_id is not None else ""))


def _read_mrcal(path: Path, func: str):
    text = re.sub(r"#[^\n]*", "", read_input_text(func, path))
    try:
        d = ast.literal_eval(text.strip())
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError) as exc:  # truncated, foreign, nested
        raise ValueError(f"{func}: {path} is not an mrcal .cameramodel ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:80]})") from None
    if not isinstance(d, dict) or not {"lensmodel", "intrinsics", "imagersize"} <= set(d):
        raise ValueError(f"{func}: {path} needs the keys lensmodel, intrinsics, imagersize")
    size = d["imagersize"]
    if not isinstance(size, (list, tuple)) or len(size) != 2:
        raise ValueError(f"{func}: {path}: imagersize must be [width, height], got {str(size)[:40]}")
    d["imagersize"] = [parse_image_side(func, f"{path}: imagersize", x) for x in size]
    p = d["intrinsics"]
    if not isinstance(p, (list, tuple)) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p):
        raise ValueError(f"{func}: {path}: intrinsics must be a list of numbers")
    try:
        lens, p = d["lensmodel"], np.array(p, float)
    except OverflowError:  # a whole number of hundreds of digits
        raise ValueError(f"{func}: {path}: intrinsics must be finite numbers, got one too large for a float") from None
    if not np.isfinite(p).all():  # 1e999 reads as inf
        raise ValueError(f"{func}: {path}: intrinsics must be finite, got {p[~np.isfinite(p)][0]}")
    if isinstance(lens, str) and lens.startswith("LENSMODEL_SPLINED_STEREOGRAPHIC_"):
        from .mrcal_splined import MrcalSplined

        w, h = (int(x) for x in d["imagersize"])
        return MrcalSplined.from_intrinsics(lens, p, w, h)
    n = {"LENSMODEL_PINHOLE": 4, "LENSMODEL_OPENCV4": 8, "LENSMODEL_OPENCV5": 9, "LENSMODEL_OPENCV8": 12}
    if lens not in n:
        raise ValueError(f"{func}: lensmodel must be one of {', '.join(n)}, got {lens!r}")
    if len(p) != n[lens]:
        raise ValueError(f"{func}: {lens} needs {n[lens]} intrinsics, got {len(p)}")
    rt = np.asarray(d.get("rt_cam_ref", d.get("extrinsics", np.zeros(6))), float)
    if np.any(rt):
        warnings.warn(f"{func}: {path}: rt_cam_ref {rt.tolist()} ignored (the camera's own frame is used)",
                      UserWarning, stacklevel=3)
    w, h = (int(x) for x in d["imagersize"])
    k = np.zeros(8)
    k[: len(p) - 4] = p[4:]
    return PinholeBrown(w, h, *p[:4], dist=tuple(k) if np.any(k[5:]) else tuple(k[:5]))


def import_camera(path: str | os.PathLike, format: str | None = None, *, camera_id: int | None = None):
    """Read a camera exported by raycam or another tool as a raycam parametric camera.

    Args:
        path: an OpenCV YAML/JSON/XML (``camera_matrix``, ``distortion_coefficients``, and
            ``xi`` for omnidir or ``distortion_model: fisheye``), a COLMAP ``cameras.txt`` or an
            mrcal ``.cameramodel`` (LENSMODEL_PINHOLE / OPENCV4 / OPENCV5 / OPENCV8, and
            SPLINED_STEREOGRAPHIC order 3 as a :class:`~raycam.io.mrcal_splined.MrcalSplined`,
            which projects only).
        format: "opencv" (also covers opencv-fisheye and omnidir), "colmap" or "mrcal";
            default from the file name.
        camera_id: for COLMAP, which camera (default the first).

    Returns:
        PinholeBrown, KannalaBrandt or UnifiedOmni in raycam's pixel convention.
    """
    func = "import_camera"
    path = Path(path)
    check_input_file(func, path)  # a pipe or a folder was "no such file"
    fmt = _guess_format(path) if format is None else check_choice(func, "format", format,
                                                                  ("opencv", "opencv-fisheye", "omnidir", "colmap", "mrcal"))
    if fmt in ("opencv", "opencv-fisheye", "omnidir"):
        return _read_opencv(path, func)
    if fmt == "colmap":
        return _read_colmap(path, func, camera_id)
    return _read_mrcal(path, func)
