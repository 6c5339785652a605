"""Shared pieces of the seed's experiments: simulated calibration runs, circle and point fits,
Markdown tables.

Every experiment draws all its randomness from one ``numpy.random.Generator`` seeded by the
caller, so a run is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose

__all__ = ["SimulatedRun", "simulate_calibration", "fit_circle_3d", "CircleFit", "markdown_table", "text_table",
           "percent", "pyplot"]

#: the calibration grid of every experiment: 12 x 9 corners, 3 cm apart (0.39 x 0.30 m board)
GRID = dict(nx=12, ny=9, spacing=0.03)
#: session overlap of the experiments (``calibration_session(reach=...)``): a new grid centre
#: within 0.3 image radii of a used one, so that about half the pixels see >= 3 grids. A
#: reach of 0.8 leaves most pixels seen once or twice, which starves the non-central model
#: (a line through 2 points fits exactly); see :mod:`raycam.experiments.overlap`.
REACH = 0.3


@dataclass(frozen=True, eq=False)
class SimulatedRun:
    """A simulated calibration session and its correspondences.

    Attributes:
        name: device name; dev: the device; target: the calibration grid.
        poses: (n_images,) true ``cam_from_target`` per image.
        corr: the dense correspondences (:class:`raycam.capture.Correspondences`).
        noise_px: pixel (decoding) noise sigma of the observations.
    """

    name: str
    dev: object
    target: object
    poses: list
    corr: object
    noise_px: float


def simulate_calibration(name: str, n_images: int, noise_px: float, rng: np.random.Generator, *,
                         step: int = 4, poses: list[Pose] | None = None, reach: float = REACH,
                         grid: dict | None = None, distance_radii: tuple[float, float] = (1.5, 4.0)) -> SimulatedRun:
    """A calibration session of the simulated device ``name`` (grid swept across the field of view).

    Args:
        name: a :data:`raycam.sim.DEVICES` name.
        n_images: images of the grid (ignored when ``poses`` is given).
        noise_px: pixel noise sigma (structured-light decoding error), px.
        rng: the random generator.
        step: calibrate every ``step``-th pixel.
        poses: explicit ``cam_from_target`` poses instead of a session.
        reach: overlap of the session (see :data:`REACH`).
        grid: the grid's ``PlanarGrid`` arguments (default :data:`GRID`).
        distance_radii: grid distance along the ray of its centre pixel, in grid radii.
    """
    from .. import sim
    from ..capture.simulated import correspondences_from_observations
    from .sessions import calibration_session

    dev = sim.device(name)
    target = sim.PlanarGrid(**(GRID if grid is None else grid))
    if poses is None:
        poses = calibration_session(dev, target, n_images, rng, n_initial=min(4, n_images), reach=reach,
                                    distance_radii=distance_radii)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step, pixel_noise_px=noise_px)
    meta = {"device": name, "noise_px": noise_px, "step": step, "width": dev.width, "height": dev.height}
    corr = correspondences_from_observations(obs, dev.width, height=dev.height, planar=True, metadata=meta)
    return SimulatedRun(name, dev, target, list(poses), corr, float(noise_px))


@dataclass(frozen=True)
class CircleFit:
    """A least-squares circle in 3D.

    Attributes:
        centre: (3,) circle centre; normal: (3,) unit normal of its plane; radius: radius.
        rms: RMS distance of the points from the circle (object units).
        rms_plane, rms_in_plane: RMS of the out-of-plane and the in-plane (radial) residuals.
    """

    centre: NDArray[np.float64]
    normal: NDArray[np.float64]
    radius: float
    rms: float
    rms_plane: float
    rms_in_plane: float


def fit_circle_3d(points: NDArray[np.float64]) -> CircleFit:
    """Least-squares circle through 3D points: plane fit (SVD), then a 2D circle in the plane.

    The plane is the total-least-squares plane of the points; in it the circle solves the
    algebraic (Kasa) fit ``x^2 + y^2 + a x + b y + c = 0`` in the least-squares sense, which is
    the geometric fit up to O(noise^2) for points spread along an arc. The reported residual of
    point i is ``sqrt(h_i^2 + (|p_i - c| - r)^2)`` with ``h_i`` its distance from the plane.

    Args:
        points: (N,3), N >= 3, not collinear.

    Raises:
        ValueError: fewer than 3 points, non-finite points, or collinear points.
    """
    from .._validate import as_float_array

    P = as_float_array("fit_circle_3d", "points", points, (None, 3))
    if len(P) < 3:
        raise ValueError(f"fit_circle_3d: points must hold at least 3 points, got {len(P)}")
    m = P.mean(axis=0)
    _, s, Vt = np.linalg.svd(P - m)
    if s[1] <= 1e-12 * max(s[0], 1e-300):
        raise ValueError("fit_circle_3d: points are collinear (no circle)")
    e1, e2, n = Vt
    x, y, h = (P - m) @ e1, (P - m) @ e2, (P - m) @ n
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    (a, b, c), *_ = np.linalg.lstsq(A, -(x * x + y * y), rcond=None)
    cx, cy = -a / 2, -b / 2
    r = float(np.sqrt(max(cx * cx + cy * cy - c, 0.0)))
    radial = np.hypot(x - cx, y - cy) - r
    return CircleFit(m + cx * e1 + cy * e2, n, r, float(np.sqrt(np.mean(h * h + radial * radial))),
                     float(np.sqrt(np.mean(h * h))), float(np.sqrt(np.mean(radial * radial))))


def percent(value: float, scene_size: float) -> float:
    """``100 * value / scene_size``: a length in % of the scene size (the seed's unit)."""
    return 100.0 * float(value) / float(scene_size)


def markdown_table(header: list[str], rows: list[list]) -> str:
    """A GitHub Markdown table; floats with 4 significant digits, None as an empty cell."""
    def cell(v):
        if v is None:
            return ""
        if isinstance(v, float):
            return "nan" if not np.isfinite(v) else f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def text_table(header: list[str], rows: list[list], widths: list[int]) -> str:
    """A fixed-width text table (columns of at least ``widths`` characters, wider where a header
    or a cell needs it: headers were cut, "ray angle median / p9"; None as an empty cell)."""
    cells = [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max([w, len(h) + 2] + [len(r[i]) + 2 for r in cells if i < len(r)])
              for i, (h, w) in enumerate(zip(header, widths))]
    lines = ["".join(f"{h:<{w}}" for h, w in zip(header, widths))]
    lines += ["".join(f"{c:<{w}}" for c, w in zip(r, widths)) for r in cells]
    return "\n".join(line.rstrip() for line in lines)


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (matplotlib is optional: ImportError)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, *, dpi: int = 110) -> None:
    """Write an experiment's figure atomically (:func:`raycam._atomic.save_figure_atomic`) with
    a tight box (nothing at the edge cut: labels, keys beside the axes) and close it."""
    from .._atomic import save_figure_atomic

    try:
        save_figure_atomic(fig, path, dpi=dpi, bbox_inches="tight")
    finally:
        pyplot().close(fig)


def failed_label(ax, x: float, status, *, color, fontsize: float = 7) -> None:
    """Write ``failed: <status>`` upright in a figure's slot at ``x`` where a run failed (no bar
    or marker to draw), from just above the axis' bottom edge whatever its scale."""
    ax.text(x, 0.03, f"failed: {status}", transform=ax.get_xaxis_transform(), rotation=90,
            ha="center", va="bottom", fontsize=fontsize, color=color)


def decimal_log_axis(axis, *, subs=(1.0, 2.0, 5.0)) -> None:
    """Label a log-scaled axis (``ax.yaxis``) in plain decimals at ``subs`` times its decades
    (``(1.0,)`` for a long range) and no minor labels (matplotlib's default wrote "3x10^-1" at
    every minor tick of a short range)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=subs, numticks=12))
    axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.3g}"))
    axis.set_minor_formatter(NullFormatter())

