"""Figures of a corner calibration: coverage, residuals over the image and per image, poses in 3D.

Each function takes a :class:`~raycam.viz.calib_data.CalibrationData` (from
:func:`~raycam.viz.calib_data.load_calibration_dir` or built in Python), writes one image
atomically (PNG unless the file name says otherwise) and returns its path; with ``path=None``
it returns the open matplotlib figure instead (``raycam show --display``). What each figure
shows is described in docs/images_in_camera_out.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._atomic import save_figure_atomic
from .calib_data import CalibrationData
from .coverage import _pyplot

__all__ = ["FIGURES", "corner_coverage_figure", "residual_vectors_figure", "residuals_per_image_figure",
           "poses_figure", "ray_uncertainty_figure", "plot_xyz", "camera_frame_axes", "scene_box", "calibrated_cells", "nice_levels", "draw"]


def _finish(fig, path):
    """Write ``fig`` to ``path`` atomically and close it (returns the path); with ``path`` None,
    return the open figure (for the screen, :func:`raycam.viz.display.show_figures`)."""
    fig.tight_layout()
    if path is None:
        return fig
    # "tight": a key beside the plot or a long title is never cut at the edge of the image
    out = save_figure_atomic(fig, path, dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    return out


def _frame(ax, data: CalibrationData) -> None:
    ax.set_xlim(-0.5, data.width - 0.5)
    ax.set_ylim(data.height - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.plot([-0.5, data.width - 0.5, data.width - 0.5, -0.5, -0.5],
            [-0.5, -0.5, data.height - 0.5, data.height - 0.5, -0.5], color="0.3", lw=1)


def _held_out_key(views, mark: str) -> str:
    """The title's key to the held-out views, only when there are some."""
    n = sum(bool(v.held_out) for v in views)
    return f" ({mark}: {n} held out)" if n else ""


def corner_coverage_figure(data: CalibrationData, path: str | Path | None) -> Path:
    """Every view's corners over the image frame, each view's board outlined (its convex hull)
    in its own colour: which parts of the image the calibration has seen (seed Fig. 2)."""
    from scipy.spatial import ConvexHull, QhullError

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8 * data.height / data.width + 0.8))
    cmap = plt.get_cmap("tab20")
    for i, v in enumerate(data.views):
        c = cmap(i % 20)
        ax.plot(v.pixels[:, 0], v.pixels[:, 1], ".", ms=2.5, color=c)
        if len(v.pixels) >= 3:
            try:
                hull = ConvexHull(v.pixels)
                loop = np.r_[hull.vertices, hull.vertices[:1]]
                ax.plot(v.pixels[loop, 0], v.pixels[loop, 1], lw=1.2, color=c,
                        ls="--" if v.held_out else "-")
            except QhullError:
                pass
    _frame(ax, data)
    n = sum(len(v.pixels) for v in data.views)
    ax.set_title(f"{data.title}: corner coverage, {len(data.views)} views, {n} corners{_held_out_key(data.views, 'dashed')}")
    return _finish(fig, path)


def _residuals(data: CalibrationData):
    have = [v for v in data.views if v.residuals is not None]
    if not have:
        raise ValueError("show: no residuals: the report has none and no camera with poses to compute them")
    return have


def residual_vectors_figure(data: CalibrationData, path: str | Path | None, *, scale: float | None = None,
                            view: str | None = None) -> Path:
    """Residual vectors (reprojected - observed) at the observed corners over the image, all views
    or the one named ``view``, magnified by ``scale`` (default: the median residual drawn as 2 %
    of the image width) and coloured by length (as mrcal's show-residuals)."""
    plt = _pyplot()
    views = _residuals(data)
    if view is not None:
        names = [v.name for v in views]
        if view not in names:
            raise ValueError(f"show: view must be one of {', '.join(map(repr, names))}, got {view!r}")
        views = [views[names.index(view)]]
    q = np.concatenate([v.pixels for v in views])
    r = np.concatenate([v.residuals for v in views])
    ok = np.isfinite(r).all(axis=1)
    q, r = q[ok], r[ok]
    mag = np.linalg.norm(r, axis=1)
    if scale is None:
        med = float(np.median(mag)) if mag.size else 1.0
        scale = 0.02 * data.width / max(med, 1e-12)
        scale = float(max(v for v in nice_levels(scale / 2.01, scale * 1.0001, most=99) if v <= scale))  # 1-2-5 x 10^k
    fig, ax = plt.subplots(figsize=(8.8, 8 * data.height / data.width + 0.8))
    vmax = float(np.percentile(mag, 99)) if mag.size else 1.0
    qv = ax.quiver(q[:, 0], q[:, 1], r[:, 0] * scale, r[:, 1] * scale, mag, angles="xy", scale_units="xy",
                   scale=1.0, cmap="viridis", clim=(0, vmax), width=0.0025)
    # the colours saturate at the 99th percentile: the bar's arrow says so
    fig.colorbar(qv, ax=ax, label="residual length (px)", shrink=0.8,
                 extend="max" if mag.size and float(mag.max()) > vmax else "neither")
    _frame(ax, data)
    rms = float(np.sqrt(np.mean(mag**2))) if mag.size else float("nan")
    which = f" of {view}" if view is not None else ""
    ax.set_title(f"{data.title}: residuals{which} (arrows drawn {scale:.3g}x their length), RMS {rms:.3f} px over "
                 f"{len(mag)} corners", fontsize=10)
    return _finish(fig, path)


def residuals_per_image_figure(data: CalibrationData, path: str | Path | None) -> Path:
    """Per image: RMS residual (bar) and the largest one (dot); held-out images hatched."""
    plt = _pyplot()
    views = _residuals(data)
    rms, mx = [], []
    for v in views:
        m = np.linalg.norm(v.residuals, axis=1)
        m = m[np.isfinite(m)]
        rms.append(float(np.sqrt(np.mean(m**2))) if m.size else np.nan)
        mx.append(float(m.max()) if m.size else np.nan)
    x = np.arange(len(views))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.35 * len(views) + 2), 4.2))
    bars = ax.bar(x, rms, color=["0.6" if v.held_out else "tab:blue" for v in views], label="RMS")
    for b, v in zip(bars, views):
        if v.held_out:
            b.set_hatch("//")
    ax.plot(x, mx, "o", color="tab:red", ms=4, label="max")
    ax.set_xticks(x)
    names, prefix = _without_common_prefix([v.name for v in views])
    # the end of each slanted name at its bar (centred names read as the next bar's)
    ax.set_xticklabels(names, rotation=70, fontsize=7, ha="right", rotation_mode="anchor")
    if prefix:
        ax.set_xlabel(f"image (after the common prefix {prefix!r})", fontsize=8)
    ax.set_ylabel("residual (px)")
    ax.set_title(f"{data.title}: residuals per image{_held_out_key(views, 'grey hatched')}", loc="left")
    # above the bars, beside the title: inside the axes it covered the tallest dots
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize=8, frameon=False, borderaxespad=0.2)
    ax.grid(axis="y", alpha=0.3)
    return _finish(fig, path)


def _without_common_prefix(names: list[str], *, shortest: int = 8) -> tuple[list[str], str]:
    """(the names without the prefix they all share, that prefix) when it is at least
    ``shortest`` characters, ends at a separator, and leaves every name 2 or more (BabelCalib's
    "br0_cam01-2020-05-07-14-01-07.png" x 18 took half the figure), else (names, "")."""
    import os.path

    prefix = os.path.commonprefix(names) if len(names) > 1 else ""
    prefix = prefix[:max(prefix.rfind(c) for c in "-_ ./") + 1]  # whole fields: "13-08" not "3-08"
    if len(prefix) < shortest or min(len(n) for n in names) - len(prefix) < 2:
        return list(names), ""
    return [n[len(prefix):] for n in names], prefix


def scene_box(points: np.ndarray, *, margin: float = 0.08) -> tuple[np.ndarray, np.ndarray]:
    """(lo (3,), hi (3,)): the box of ``points`` (N,3) and the camera centre (the origin),
    widened on every side by ``margin`` times its largest side: the limits of the poses figure."""
    P = np.r_[np.asarray(points, float).reshape(-1, 3), np.zeros((1, 3))]
    P = P[np.all(np.isfinite(P), axis=1)]
    lo, hi = P.min(axis=0), P.max(axis=0)
    pad = margin * max(float((hi - lo).max()), 1e-12)
    return lo - pad, hi + pad


def _to_box(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) the distance along each ray (origin o inside the box, direction d) to where it
    leaves the box [lo, hi]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(d > 0, (hi - o) / d, np.where(d < 0, (lo - o) / d, np.inf))
    return np.min(s, axis=1)


def _board_outline(points: np.ndarray) -> np.ndarray | None:
    """Indices of the convex hull of a view's target points in their plane (a closed loop), or
    None (fewer than 3 points, collinear, or not planar)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(points) < 3:
        return None
    X = points - points.mean(axis=0)
    _, sv, Vt = np.linalg.svd(X, full_matrices=False)
    if sv[1] <= 1e-9 * sv[0] or sv[2] > 1e-6 * sv[0]:
        return None
    try:
        hull = ConvexHull(X @ Vt[:2].T)
    except QhullError:
        return None
    return np.r_[hull.vertices, hull.vertices[:1]]


def plot_xyz(P) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (N,3) of a camera frame (x right, y down, z forward) as the 3D plot's x, y, z
    (x, z, -y: the camera's up drawn up)."""
    P = np.atleast_2d(P)
    return P[:, 0], P[:, 2], -P[:, 1]


def camera_frame_axes(ax, lo: np.ndarray, hi: np.ndarray, units: str | None) -> None:
    """A 3D axes over the box ``lo``..``hi`` (camera frame, :func:`plot_xyz`) in true
    proportions: labelled sides, ticks in proportion to each side, the figures' viewpoint."""
    from matplotlib.ticker import MaxNLocator

    size = hi - lo
    unit = f", {units}" if units else ""
    ax.set_xlabel(f"x (right{unit})")
    ax.set_ylabel(f"z (forward{unit})")
    ax.set_zlabel(f"-y (up{unit})")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[2], hi[2])
    ax.set_zlim(-hi[1], -lo[1])
    ax.set_box_aspect(tuple(np.maximum(size[[0, 2, 1]], 1e-3 * size.max())))
    for axis, side in zip((ax.xaxis, ax.yaxis, ax.zaxis), size[[0, 2, 1]]):
        # ticks in proportion to the side: a short side had its labels run together
        axis.set_major_locator(MaxNLocator(nbins=int(np.clip(round(8 * side / size.max()), 3, 8))))
    ax.view_init(elev=20, azim=-65)


def poses_figure(data: CalibrationData, path: str | Path | None, *, n_rays: int = 7) -> Path:
    """3D, camera frame: the boards at their poses (cam_from_target), outlined and filled in
    their colour and named, the camera at the origin with its axes, and a fan of rays through a
    grid of pixels (seed Fig. 4), drawn up to the edge of the scene. The axes span the boards and
    the camera with an 8 % margin (:func:`scene_box`), in true proportions."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    plt = _pyplot()
    posed = [v for v in data.views if v.pose is not None and v.points is not None and len(v.points)]
    if not posed:
        raise ValueError("show: no poses (cam_from_target) in the report")
    fig = plt.figure(figsize=(8.5, 7.5))
    # drawn in order (boards, rays, then the camera on top), not sorted by depth: the camera at
    # the origin stays visible in front of boards a few centimetres away
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    cmap = plt.get_cmap("tab20")
    boards = [v.points @ v.pose[0].T + v.pose[1] for v in posed]
    origins = np.zeros((0, 3))
    fan = None
    if data.camera is not None and (hasattr(data.camera, "rays") or hasattr(data.camera, "unproject")):
        U, V = np.meshgrid(np.linspace(0, data.width - 1, n_rays), np.linspace(0, data.height - 1, n_rays))
        q = np.c_[U.ravel(), V.ravel()]
        if hasattr(data.camera, "rays"):
            rays, ok = data.camera.rays(q)
            fan = rays.origins[ok], rays.directions[ok]
        else:
            d, ok = data.camera.unproject(q)
            fan = np.zeros((int(ok.sum()), 3)), d[ok]
        origins = fan[0]
    lo, hi = scene_box(np.concatenate(boards + [origins]))
    size = hi - lo

    xyz = plot_xyz
    named = len(posed) <= 12 and all(len(v.name) <= 16 for v in posed)
    anchors = []  # per board, where its label may go: its centre, its outline's corners, their midpoints
    for i, (v, P) in enumerate(zip(posed, boards)):
        c = cmap(i % 20)
        loop = _board_outline(v.points)
        if loop is not None:
            x, y, z = xyz(P[loop])
            ax.add_collection3d(Poly3DCollection([np.c_[x, y, z]], facecolor=(*c[:3], 0.15), edgecolor=c, lw=1.0))
        ax.scatter(*xyz(P), s=1, color=c, depthshade=False)
        centre = P.mean(axis=0)
        rim = P[loop[:-1]] if loop is not None else P
        rim = np.r_[rim, 0.5 * (rim + np.roll(rim, -1, axis=0))] if loop is not None else rim
        anchors.append(np.c_[xyz(np.r_[centre[None], 0.8 * rim + 0.2 * centre])])
    if fan is not None and len(fan[0]):
        o, d = fan
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        # to a little beyond the far boards, or to the edge of the scene where a ray leaves it first
        reach = 1.1 * float(np.percentile(np.linalg.norm(np.concatenate(boards), axis=1), 90))
        e = o + d * np.minimum(0.999 * _to_box(o, d, lo, hi), reach)[:, None]
        for a, b in zip(o, e):
            x, y, z = xyz(np.array([a, b]))
            ax.plot(x, y, z, color="0.45", lw=0.5, alpha=0.6)
    L = 0.12 * float(size.max())
    ax.scatter([0], [0], [0], s=40, color="k", marker="o", depthshade=False)
    for axis, col, name in zip(np.eye(3), ("r", "g", "b"), ("x", "y", "z")):
        x, y, z = xyz(np.array([np.zeros(3), axis * L]))
        ax.plot(x, y, z, color=col, lw=2.5)
        ax.text(x[1], y[1], z[1], name, color=col, fontsize=9, fontweight="bold")
    camera_frame_axes(ax, lo, hi, data.units)
    for i, (v, at) in enumerate(zip(posed, _spread_labels(ax, anchors))):
        ax.text(*at, v.name if named else str(i + 1), fontsize=7, ha="center", va="center",
                bbox=dict(boxstyle="round,pad=0.15", fc="white", ec=cmap(i % 20), lw=0.8, alpha=0.85))
    if not named:  # the key from number to image name, beside the plot
        from matplotlib.patches import Patch

        key = [Patch(facecolor=(*cmap(i % 20)[:3], 0.5), edgecolor=cmap(i % 20), label=f"{i + 1}: {v.name}")
               for i, v in enumerate(posed)]
        ax.legend(handles=key, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=6,
                  ncol=1 + (len(key) - 1) // 30, title="boards", title_fontsize=7, frameon=False)
    ax.set_title(f"{data.title}: {len(posed)} board poses in the camera frame\n"
                 "(black: the camera centre, its x y z axes; grey: rays of a grid of pixels)", fontsize=10)
    return _finish(fig, path)


def _spread_labels(ax, anchors: list[np.ndarray], *, clear: float = 20.0) -> list[np.ndarray]:
    """One position per board (plot coordinates) among its candidates ``anchors`` (K_i,3), the
    first its centre: greedily, the centre when no label placed before lies within ``clear``
    (display px, about a label's size), else the candidate farthest on screen from them (boards
    seen edge-on or stacked had their labels printed on top of each other)."""
    from mpl_toolkits.mplot3d import proj3d

    M = ax.get_proj()
    placed: list[np.ndarray] = []
    out = []
    for cand in anchors:
        x, y, _ = proj3d.proj_transform(cand[:, 0], cand[:, 1], cand[:, 2], M)
        screen = ax.transData.transform(np.c_[x, y])
        k = 0
        if placed:
            gap = np.min(np.linalg.norm(screen[:, None, :] - np.asarray(placed)[None], axis=2), axis=1)
            k = 0 if gap[0] >= clear else int(np.argmax(gap))
        placed.append(screen[k])
        out.append(cand[k])
    return out


def _view_hulls(data: CalibrationData) -> list[np.ndarray]:
    """Per view, (K,2) the convex hull (vertices in order) of its finite corners: the image
    region its board covers (views with fewer than 3 corners, or collinear ones, have none)."""
    from scipy.spatial import ConvexHull, QhullError

    hulls = []
    for vw in data.views:
        pts = vw.pixels[np.all(np.isfinite(vw.pixels), axis=1)]
        if len(pts) >= 3:
            try:
                hulls.append(pts[ConvexHull(pts).vertices])
            except QhullError:
                pass
    return hulls


def _near_polygon(q: np.ndarray, loop: np.ndarray, pad: float) -> np.ndarray:
    """(N,) bool: the points ``q`` (N,2) within ``pad`` of the polygon ``loop``'s edges."""
    a, b = loop, np.roll(loop, -1, axis=0)  # the edges a -> b
    ab = b - a
    s = np.clip(np.einsum("nek,ek->ne", q[:, None, :] - a[None], ab) / np.maximum(np.sum(ab * ab, axis=1), 1e-300),
                0.0, 1.0)
    return np.min(np.linalg.norm(q[:, None, :] - (a[None] + s[..., None] * ab[None]), axis=2), axis=1) <= pad


def calibrated_cells(data: CalibrationData, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(len(v), len(u)) bool: the grid cells (centres u x v) of the region the calibration's
    corners support: within half a cell of the image region of some view's board (the convex
    hull of its corners; the union over the views, so a hole no board covers, such as the
    blind centre of a catadioptric image, stays out), and where the camera says a pixel is in
    its domain (a spline's data support, ``camera.in_domain``). Beyond it an uncertainty is an
    extrapolation of the model, not a measurement."""
    from matplotlib.path import Path as _Path

    U, V = np.meshgrid(u, v)
    q = np.c_[U.ravel(), V.ravel()]
    pad = 0.5 * max(float(np.max(np.diff(u))) if len(u) > 1 else 0.0, float(np.max(np.diff(v))) if len(v) > 1 else 0.0)
    keep = np.zeros(len(q), bool)
    for loop in _view_hulls(data):
        near_box = np.all((q >= loop.min(axis=0) - pad) & (q <= loop.max(axis=0) + pad), axis=1) & ~keep
        i = np.flatnonzero(near_box)
        inside = _Path(loop).contains_points(q[i])
        keep[i[inside]] = True
        rest = i[~inside]
        keep[rest[_near_polygon(q[rest], loop, pad)]] = True
    in_domain = getattr(data.camera, "in_domain", None)
    if callable(in_domain):
        keep &= np.asarray(in_domain(q), bool)
    return keep.reshape(U.shape)


def nice_levels(lo: float, hi: float, *, most: int = 6) -> np.ndarray:
    """Round values strictly between ``lo`` and ``hi`` (0 < lo < hi): powers of ten, else 1, 2, 5
    times them, else finer steps, the first series with 3 values inside (the finest one when none
    has); at most ``most`` of them, evenly thinned: the contour levels and colour-bar ticks of a
    log-scaled map."""
    for mantissas in ((1,), (1, 2, 5), (1, 2, 3, 5), (1, 1.5, 2, 3, 5, 7), (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8)):
        decades = np.arange(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
        vals = np.array([m * 10.0**d for d in decades for m in mantissas])
        vals = vals[(vals > lo * (1 + 1e-9)) & (vals < hi * (1 - 1e-9))]
        if len(vals) >= 3:
            break
    if len(vals) > most:
        vals = vals[np.round(np.linspace(0, len(vals) - 1, most)).astype(int)]
    return vals


def _fine_map(data: CalibrationData, u: np.ndarray, v: np.ndarray, sig: np.ndarray):
    """The coarse sigma grid (v x u) on a grid of about 320 cells across the image: log(sigma)
    interpolated bilinearly (sigma is smooth over the image; drawn per coarse cell, the map
    looked blocky), masked where the nearest coarse cell has no value and beyond the corners'
    region (:func:`calibrated_cells` on the fine grid, so its edge follows the boards' outlines).
    Returns (fu, fv, sigma (len(fv), len(fu)) with NaN where not shown, the coarse mask kept)."""
    from scipy.interpolate import RegularGridInterpolator
    from scipy.ndimage import distance_transform_edt

    finite = np.isfinite(sig)
    _, (iv, iu) = distance_transform_edt(~finite, return_indices=True)  # NaN cells take their nearest value
    logsig = np.log(sig[iv, iu])
    step = max(1.0, max(data.width, data.height) / 320.0)
    fu = np.linspace(u[0], u[-1], max(2, int(math.ceil((u[-1] - u[0]) / step)) + 1))
    fv = np.linspace(v[0], v[-1], max(2, int(math.ceil((v[-1] - v[0]) / step)) + 1))
    FU, FV = np.meshgrid(fu, fv)
    q = np.c_[FV.ravel(), FU.ravel()]
    val = RegularGridInterpolator((v, u), logsig, method="linear")(q).reshape(FU.shape)
    has = RegularGridInterpolator((v, u), finite.astype(float), method="nearest")(q).reshape(FU.shape) > 0.5
    keep = calibrated_cells(data, fu, fv) & has
    return fu, fv, np.where(keep, np.exp(val), np.nan)


#: contour labels (fractions of the image's longer side): a contour piece shorter than
#: LABEL_MIN_LENGTH gets none, a label keeps LABEL_EDGE_CLEARANCE from the edge of the drawn
#: region, LABEL_GAP from every other label and LABEL_SPACING from the labels of its own level
#: (matplotlib's own placement put them on the short pieces where the contours meet the rim of a
#: catadioptric image's boards, over the edge)
LABEL_MIN_LENGTH, LABEL_EDGE_CLEARANCE, LABEL_GAP, LABEL_SPACING = 0.06, 0.02, 0.05, 0.25


def contour_label_positions(fu: np.ndarray, fv: np.ndarray, shown: np.ndarray, allsegs, size: float) -> list:
    """Where to label contour lines: on each piece at least ``LABEL_MIN_LENGTH * size`` long,
    its point farthest inside the drawn region (``shown``, (len(fv), len(fu)) bool on the grid
    fu x fv) among those ``LABEL_GAP * size`` from every label placed before (the longest pieces
    first) and ``LABEL_SPACING * size`` from those of its level, if that point is
    ``LABEL_EDGE_CLEARANCE * size`` inside.

    Args:
        allsegs: per level, the (N,2) vertex arrays of its pieces (``QuadContourSet.allsegs``).
        size: the image's longer side in pixels.

    Returns:
        [(u, v), ...] for ``Axes.clabel(..., manual=...)``.
    """
    from scipy.ndimage import distance_transform_edt

    step = max(float(fu[1] - fu[0]), float(fv[1] - fv[0]))
    inside = distance_transform_edt(np.pad(shown, 1))[1:-1, 1:-1] * step  # px to the nearest cell not drawn

    def length(seg):
        return float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1)))

    pieces = [(lev, seg) for lev, segs in enumerate(allsegs) for seg in segs
              if len(seg) >= 2 and length(seg) >= LABEL_MIN_LENGTH * size]
    pieces.sort(key=lambda p: -length(p[1]))
    out: list[tuple[float, float]] = []
    levels: list[int] = []
    for lev, seg in pieces:
        iu = np.clip(np.rint((seg[:, 0] - fu[0]) / (fu[1] - fu[0])).astype(int), 0, len(fu) - 1)
        iv = np.clip(np.rint((seg[:, 1] - fv[0]) / (fv[1] - fv[0])).astype(int), 0, len(fv) - 1)
        clear = inside[iv, iu].astype(float)
        if out:
            d = np.linalg.norm(seg[:, None, :] - np.array(out)[None], axis=2)
            near = np.where(np.array(levels) == lev, LABEL_SPACING, LABEL_GAP) * size
            clear = np.where(np.all(d >= near, axis=1), clear, 0.0)
        k = int(np.argmax(clear))
        if clear[k] >= LABEL_EDGE_CLEARANCE * size:
            out.append((float(seg[k, 0]), float(seg[k, 1])))
            levels.append(lev)
    return out


def ray_uncertainty_figure(data: CalibrationData, path: str | Path | None) -> Path:
    """The first-order angular standard deviation of each pixel's ray over the image (the
    report's ``ray_uncertainty`` grid, raycam.calib.ray_uncertainty, interpolated smoothly), as
    colour with contour lines at round values, the calibration's corners as small dots: where
    the camera is known well (inside the boards' coverage) and where it is extrapolated (not
    drawn). A non-central or axial camera (the grid has ``position_sigma``): a second panel
    beside it, the standard deviation of each pixel's line position at the report's
    ``reference_depth`` (the corners' median distance)."""
    plt = _pyplot()
    ru = data.ray_uncertainty
    if not isinstance(ru, dict) or not ru.get("available", "sigma_deg" in ru):
        why = ru.get("reason", "no reason given") if isinstance(ru, dict) else (
            "the report has no ray_uncertainty (written by the corner route of raycam calibrate, --corners or "
            "--images; a per-pixel calibration has no intrinsics covariance)")
        raise ValueError(f"show: the ray uncertainty is not available: {why}")
    keys = ["sigma_deg"] + (["position_sigma"] if "position_sigma" in ru else [])
    try:
        u, v = np.asarray(ru["u"], float), np.asarray(ru["v"], float)
        grids = [np.array([[np.nan if x is None else x for x in row] for row in ru[k]], float) for k in keys]
        depth = float(ru["reference_depth"]) if len(keys) > 1 else None
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"show: the report's ray_uncertainty is malformed ({type(exc).__name__}: {exc})") from None
    if depth is not None and not (np.isfinite(depth) and depth > 0):
        raise ValueError(f"show: the report's ray_uncertainty is malformed: reference_depth {depth!r}, needs a "
                         "positive distance")
    fines = []
    for key, sig in zip(keys, grids):
        if (sig.shape != (len(v), len(u)) or len(u) < 2 or len(v) < 2 or not np.isfinite(sig).any()
                or np.nanmin(sig) <= 0 or np.any(np.diff(u) <= 0) or np.any(np.diff(v) <= 0)):
            raise ValueError(f"show: the report's ray_uncertainty is malformed: {key} {sig.shape} on a "
                             f"{len(u)} x {len(v)} grid, needs positive values on increasing u and v")
        fu, fv, fine = _fine_map(data, u, v, sig)
        if not (np.isfinite(np.where(calibrated_cells(data, u, v), sig, np.nan)).any() and np.isfinite(fine).any()):
            raise ValueError("show: the report's ray_uncertainty has no value inside the region of the corners")
        fines.append((fu, fv, fine))
    n = len(fines)
    fig, axes = plt.subplots(1, n, figsize=(8.8 * n, 8 * data.height / data.width + 0.8), squeeze=False)
    noise = ru.get("sigma_px")
    note = f", corner noise {noise:.3g} px" if isinstance(noise, (int, float)) else ""
    units = data.units or "length unit"
    what = [("ray direction 1 sigma (deg, log scale)", "ray uncertainty (1 sigma)", "deg")]
    if depth is not None:
        what.append((f"line position 1 sigma at {depth:.4g} {units} (log scale)",
                     f"line position uncertainty (1 sigma) at the corners' depth, {depth:.4g} {units},", units))
    for ax, (fu, fv, fine), (label, title, unit) in zip(axes[0], fines, what):
        _uncertainty_panel(fig, ax, data, fu, fv, fine, label)
        ax.set_title(f"{data.title}: {title} over the boards' region\nmedian {np.nanmedian(fine):.3g} {unit}, max "
                     f"{np.nanmax(fine):.3g} {unit}{note}" + ("; the frame's rigid motion removed" if n > 1 else "") +
                     "\n(cyan dots: the corners; dashed: the edge of the boards' region; grey: beyond it, or no ray)",
                     fontsize=9)
    return _finish(fig, path)


def _uncertainty_panel(fig, ax, data: CalibrationData, fu, fv, fine, label: str) -> None:
    """One map of :func:`ray_uncertainty_figure`: log colour, round contours, corners, region edge."""
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.set_facecolor("0.85")
    lo, hi = float(np.nanmin(fine)), float(np.nanmax(fine))
    norm = LogNorm(lo, max(hi, lo * 1.01))
    su, sv = (fu[-1] - fu[0]) / (len(fu) - 1), (fv[-1] - fv[0]) / (len(fv) - 1)
    image = ax.imshow(np.ma.masked_invalid(fine), extent=(fu[0] - su / 2, fu[-1] + su / 2, fv[-1] + sv / 2,
                                                          fv[0] - sv / 2),
                      origin="upper", interpolation="nearest", cmap="magma", norm=norm)
    bar = fig.colorbar(image, ax=ax, label=label, shrink=0.8)
    levels = nice_levels(lo, hi) if hi > lo * 1.05 else np.zeros(0)
    if len(levels):  # the same round values on the bar as on the contours, in decimals
        bar.set_ticks(np.r_[lo, levels, hi] if len(levels) < 2 else levels)
    bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.2g}"))
    bar.ax.yaxis.set_minor_formatter(NullFormatter())
    if len(levels):
        cs = ax.contour(fu, fv, np.ma.masked_invalid(fine), levels=levels, colors="w", linewidths=0.7)
        where = contour_label_positions(fu, fv, np.isfinite(fine), cs.allsegs, max(data.width, data.height))
        if where:
            ax.clabel(cs, fmt=lambda x: f"{x:.2g}", fontsize=7, manual=where)
    for view in data.views:
        ax.plot(view.pixels[:, 0], view.pixels[:, 1], ".", ms=1.0, color="c", alpha=0.5)
    ax.contour(fu, fv, np.isfinite(fine).astype(float), levels=[0.5], colors="c", linewidths=0.8,
               linestyles="--")
    _frame(ax, data)


#: name -> figure function, for ``raycam show``
FIGURES = {"coverage": corner_coverage_figure, "residuals": residual_vectors_figure,
           "residuals-per-image": residuals_per_image_figure, "poses": poses_figure,
           "uncertainty": ray_uncertainty_figure}


def draw(what: str, data: CalibrationData, path: str | Path | None, *, view: str | None = None) -> Path:
    """Draw figure ``what`` (a key of :data:`FIGURES`) to ``path``; ``view`` names one image
    for ``residuals``."""
    from .._validate import check_choice

    check_choice("show", "what", what, FIGURES)
    if view is not None:
        if what != "residuals":
            raise ValueError(f"show: view is for the residuals figure only, got what={what!r}")
        return residual_vectors_figure(data, path, view=view)
    return FIGURES[what](data, path)
