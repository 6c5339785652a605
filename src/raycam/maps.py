"""Undistortion and reprojection maps: a camera's image seen as another projection.

``remap(camera, to=...)`` returns float32 ``map_x, map_y`` (H,W) for ``cv2.remap``: output
pixel (u, v) shows the source pixel ``(map_x[v, u], map_y[v, u])``. Pixels (0, 0) = centre of
the top-left pixel on both sides. Output pixels whose direction the camera does not see are
NaN in both maps (``cv2.remap`` then writes the border value).

Output projections (output pixel -> direction in the output frame; ``rotation`` R =
``out_from_cam`` turns it into the camera frame by R^T, like OpenCV's rectification R):

- ``pinhole``: ((u - cx)/fx, (v - cy)/fy, 1); by default the source's own K for a pinhole
  source (as ``cv2.initUndistortRectifyMap(K, D, None, K, ...)``), else the source's own scale
  on its optical axis (pixels per radian there, scaled with the output size) centred in the
  output, so the centre of a distorted or fisheye image keeps its resolution (a 90 degree view
  where the camera does not see its axis);
- ``equirectangular``: longitude (u - cx)/fx and latitude (v - cy)/fy in radians, by default
  360 x 180 degrees;
- ``cylindrical``: longitude (u - cx)/fx, height (v - cy)/fy on the unit cylinder, by default
  180 degrees wide with fy = fx;
- ``cubemap``: six 90 degree pinhole faces side by side, in the order front (+z), right (+x),
  back (-z), left (-x), up (-y), down (+y); ``size`` is the face size.

For the parametric models (PinholeBrown, KannalaBrandt, UnifiedOmni) the per-pixel work is
done in C++ (``cpp/include/raycam/remap.h``); a GenericCamera source is projected with
:meth:`GenericCamera.project` in chunks (slower; a progress bar shows it).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_float_array, check_choice
from .models.camera import focal_on_axis
from .models.generic import GenericCamera
from .models.parametric import KannalaBrandt, PinholeBrown, UnifiedOmni

__all__ = ["PROJECTIONS", "remap", "output_directions"]

PROJECTIONS = ("pinhole", "equirectangular", "cylindrical", "cubemap")
_KIND = {"pinhole": 0, "equirectangular": 1, "cylindrical": 2}
_CUBE_FACES = {  # out_from_cam of each face: rows are the face's x, y, z axes in the camera frame
    "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "right": ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
    "back": ((-1, 0, 0), (0, 1, 0), (0, 0, -1)),
    "left": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
    "up": ((1, 0, 0), (0, 0, -1), (0, 1, 0)),
    "down": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
}
_CHUNK = 1 << 16


#: the largest side of a map (16384^2 pixels: two float32 maps of 2 GiB; a larger one is a typo)
MAX_MAP_SIDE = 16384


def _size(func: str, size, default: tuple[int, int]) -> tuple[int, int]:
    if size is None:
        return default
    s = (size, size) if isinstance(size, (int, np.integer)) else tuple(size)
    if len(s) != 2 or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) and 0 < x <= MAX_MAP_SIDE
                              for x in s):
        raise ValueError(f"{func}: size must be (width, height), two positive integers up to {MAX_MAP_SIDE}, "
                         f"got {size!r}")
    return int(s[0]), int(s[1])


def _fov_pair(func: str, fov, default: tuple[float, float]) -> tuple[float, float]:
    if fov is None:
        return default
    f = (float(fov), None) if np.isscalar(fov) else tuple(float(x) for x in fov)
    if len(f) != 2 or not all(x is None or (0 < x <= 360) for x in f):
        raise ValueError(f"{func}: fov must be degrees in (0, 360], or a pair (horizontal, vertical), got {fov!r}")
    return f[0], f[1]


def _source(camera):
    """(kind, params, extra) of a parametric camera for the C++ kernel, or None."""
    if isinstance(camera, PinholeBrown):
        k = np.zeros(8)
        k[: len(camera.dist)] = camera.dist
        return 0, np.r_[camera.fx, camera.fy, camera.cx, camera.cy, k], np.array([camera._max_r2])
    if isinstance(camera, KannalaBrandt):
        return 1, camera.params.astype(np.float64), np.array([camera._theta_max])
    if isinstance(camera, UnifiedOmni):
        d = np.zeros(4)
        d[: len(camera.dist)] = camera.dist
        return 2, np.r_[camera.xi, camera.fx, camera.fy, camera.cx, camera.cy, d], np.array([camera._pin._max_r2])
    return None


def _view(func: str, camera, to: str, size, fov, camera_matrix) -> tuple[tuple[int, int], NDArray]:
    """Output size and (fx, fy, cx, cy) of a single (non-cube) view."""
    if to == "pinhole":
        w, h = _size(func, size, (camera.width, camera.height))
        if camera_matrix is not None:
            K = as_float_array(func, "camera_matrix", camera_matrix, (3, 3))
            return (w, h), np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
        if fov is None and isinstance(camera, PinholeBrown) and size is None:
            return (w, h), np.array([camera.fx, camera.fy, camera.cx, camera.cy])
        native = None if fov is not None else focal_on_axis(camera)
        if native is not None:
            # the source's own scale on its optical axis (a distorted or fisheye camera's
            # centre keeps its resolution), scaled with the output size
            return (w, h), np.array([native[0] * w / camera.width, native[1] * h / camera.height,
                                     (w - 1) / 2, (h - 1) / 2])
        fh, _ = _fov_pair(func, fov, (90.0, None))
        if fh >= 180:
            raise ValueError(f"{func}: a pinhole view needs fov below 180 degrees, got {fh}")
        f = 0.5 * w / math.tan(math.radians(fh) / 2)
        return (w, h), np.array([f, f, (w - 1) / 2, (h - 1) / 2])
    if camera_matrix is not None:
        raise ValueError(f"{func}: camera_matrix is for to='pinhole' only")
    if to == "equirectangular":
        fh, fv = _fov_pair(func, fov, (360.0, 180.0))
        fv = fv if fv is not None else min(fh / 2, 180.0)
        w, h = _size(func, size, (camera.width, max(1, round(camera.width * fv / fh))))
        return (w, h), np.array([w / math.radians(fh), h / math.radians(fv), (w - 1) / 2, (h - 1) / 2])
    fh, fv = _fov_pair(func, fov, (180.0, None))
    w, h = _size(func, size, (camera.width, camera.height))
    fx = w / math.radians(fh)
    fy = fx if fv is None else 0.5 * h / math.tan(math.radians(min(fv, 179.0)) / 2)
    return (w, h), np.array([fx, fy, (w - 1) / 2, (h - 1) / 2])


def output_directions(to: str, out_params: ArrayLike, width: int, height: int) -> NDArray[np.float64]:
    """(height, width, 3) directions in the output frame of each output pixel (NumPy; the C++
    kernel's reference)."""
    fx, fy, cx, cy = np.asarray(out_params, float)
    a = (np.arange(width) - cx) / fx
    b = (np.arange(height) - cy) / fy
    A, B = np.meshgrid(a, b)
    if to == "pinhole":
        return np.stack([A, B, np.ones_like(A)], axis=-1)
    if to == "equirectangular":
        return np.stack([np.cos(B) * np.sin(A), np.sin(B), np.cos(B) * np.cos(A)], axis=-1)
    if to == "cylindrical":
        return np.stack([np.sin(A), B, np.cos(A)], axis=-1)
    raise ValueError(f"output_directions: to must be one of 'pinhole', 'equirectangular', 'cylindrical', got {to!r}")


def _single(camera, to: str, out_params: NDArray, R: NDArray, w: int, h: int, progress: bool):
    src = _source(camera)
    map_x = np.empty((h, w), np.float32)
    map_y = np.empty((h, w), np.float32)
    if src is not None:
        from . import _core

        kind, p, extra = src
        _core.remap_map(_KIND[to], np.ascontiguousarray(out_params, np.float64), np.ascontiguousarray(R, np.float64),
                        kind, np.ascontiguousarray(p), np.ascontiguousarray(extra), map_x, map_y)
        return map_x, map_y
    if not hasattr(camera, "project"):
        raise TypeError(f"remap: camera must be a parametric camera or a GenericCamera, got {type(camera).__name__}")
    if getattr(camera, "kind", "central") != "central":
        raise ValueError(f"remap: the camera is {camera.kind}: its pixels do not see directions but lines, so "
                         "there is no single reprojection map; export its central approximation first")
    from tqdm import tqdm

    d = (output_directions(to, out_params, w, h).reshape(-1, 3) @ R)  # rows: R^T d_out
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    centre = getattr(camera, "center", None)
    origin = np.zeros(3) if centre is None else np.asarray(centre, float)
    fx, fy = map_x.reshape(-1), map_y.reshape(-1)
    # A GenericCamera's native projection fails on every direction outside its calibrated region
    # and on a few inside it; its multi-start NumPy retry costs ~0.15 ms a point, so retrying
    # every failure spent 35 of 36 s CPU on a 640 x 480 map where all but ~1e-3 of the failures
    # lie outside. Only failures next to a projected pixel are retried, growing until a ring
    # adds none: the same map unless a region is cut off from the rest by native failures.
    fast = {"retry": False} if isinstance(camera, GenericCamera) else {}
    for s in tqdm(range(0, len(d), _CHUNK), desc="remap", unit="chunk", disable=not progress):
        _project_into(camera, origin + d[s:s + _CHUNK], fx[s:s + _CHUNK], fy[s:s + _CHUNK], **fast)
    if fast:
        from scipy.ndimage import binary_dilation

        tried = np.isfinite(map_x)
        while True:
            ring = np.flatnonzero((binary_dilation(np.isfinite(map_x), np.ones((3, 3), bool)) & ~tried).ravel())
            if ring.size == 0:
                break
            tried.ravel()[ring] = True
            if not _project_into(camera, origin + d[ring], fx, fy, at=ring):
                break
    return map_x, map_y


def _project_into(camera, X: NDArray, fx: NDArray, fy: NDArray, *, at: NDArray | None = None, **kwargs) -> int:
    """Project the (N,3) points ``X`` and write the pixels into the flat maps ``fx, fy`` (all of
    them, or at the indices ``at``), NaN where not projected; returns how many were."""
    pix, ok = camera.project(X, **kwargs)[:2]
    pix = np.where(ok[:, None], pix, np.nan)
    sel = slice(None) if at is None else at
    fx[sel], fy[sel] = pix[:, 0], pix[:, 1]
    return int(np.count_nonzero(ok))


def remap(camera, to: str = "pinhole", size=None, fov=None, *, camera_matrix: ArrayLike | None = None,
          rotation: ArrayLike | None = None, progress: bool = True) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Maps that show ``camera``'s image as another projection, for ``cv2.remap``.

    Args:
        camera: PinholeBrown, KannalaBrandt, UnifiedOmni, or a central GenericCamera.
        to: one of :data:`PROJECTIONS`.
        size: output (width, height); for ``cubemap`` the face size (an int or (s, s)).
            Defaults: the camera's size (pinhole, cylindrical), width x width/2
            (equirectangular), height/2 (cubemap face).
        fov: degrees: pinhole and cylindrical the horizontal field of view (cylindrical also a
            pair (horizontal, vertical)), equirectangular (horizontal, vertical).
        camera_matrix: (3,3) the output K for ``pinhole`` (overrides ``fov``).
        rotation: (3,3) ``out_from_cam`` (default identity): the output view's orientation.
        progress: progress bar for a GenericCamera source.

    Returns:
        map_x, map_y: (H,W) float32 source pixel positions, NaN where the camera does not see.

    Raises:
        ValueError: an unknown projection, bad size / fov / matrices.
    """
    func = "remap"
    check_choice(func, "to", to, PROJECTIONS)
    if not hasattr(camera, "width") or not hasattr(camera, "height"):
        raise TypeError(f"{func}: camera must be a camera model, got {type(camera).__name__}")
    R = np.eye(3) if rotation is None else as_float_array(func, "rotation", rotation, (3, 3))
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ValueError(f"{func}: rotation must be a rotation matrix (orthonormal, det +1)")
    if to != "cubemap":
        (w, h), out = _view(func, camera, to, size, fov, camera_matrix)
        return _single(camera, to, out, R, w, h, progress)
    if fov is not None or camera_matrix is not None:
        raise ValueError(f"{func}: a cubemap's faces are 90 degree pinholes: no fov or camera_matrix")
    s, s2 = _size(func, size, (max(1, camera.height // 2),) * 2)
    if s != s2:
        raise ValueError(f"{func}: cubemap faces are square, got size {size!r}")
    out = np.array([s / 2, s / 2, (s - 1) / 2, (s - 1) / 2])
    faces = [_single(camera, "pinhole", out, np.asarray(F, float) @ R, s, s, progress) for F in _CUBE_FACES.values()]
    return np.hstack([f[0] for f in faces]), np.hstack([f[1] for f in faces])
