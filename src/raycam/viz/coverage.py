"""The seed's Fig. 2: the image regions covered by each image's calibration object."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    """pyplot; on the file backend Agg unless pyplot was already set up (e.g. on screen by
    :func:`raycam.viz.display.interactive_pyplot`, or by the user)."""
    import sys

    try:
        import matplotlib

        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover
        raise ImportError('figures need matplotlib: pip install "raycam[plot]"') from exc
    return plt


def coverage_figure(pixel_positions: np.ndarray, valid: np.ndarray, width: int, height: int, path: str | Path, *,
                    calibrated: np.ndarray | None = None, mask: np.ndarray | None = None,
                    title: str = "") -> Path:
    """Draw, over the image frame, the outline of the region each image's object covers.

    Args:
        pixel_positions: (N,2) (u, v) of each pixel id, on a regular grid.
        valid: (n_images, N) bool, which pixel ids each image observed.
        width, height: image size.
        path: PNG to write (written to a temporary name, then renamed).
        calibrated: (N,) bool, pixels that received a ray (shaded).
        mask: (height, width) bool, the pixels that see anything (outlined dashed).
        title: figure title.

    Returns:
        The path written.
    """
    plt = _pyplot()
    path = Path(path)
    uv = np.asarray(pixel_positions, dtype=np.float64)
    us, vs = np.unique(uv[:, 0]), np.unique(uv[:, 1])
    step = float(np.min(np.diff(us))) if len(us) > 1 else 1.0
    iu = np.round((uv[:, 0] - us[0]) / step).astype(int)
    iv = np.round((uv[:, 1] - vs[0]) / step).astype(int)
    nu, nv = iu.max() + 1, iv.max() + 1
    U = us[0] + step * np.arange(nu)
    Vv = vs[0] + step * np.arange(nv)
    fig, ax = plt.subplots(figsize=(8.8, 6.4 * height / max(width, 1) + 0.6), dpi=110)  # 2.4 in for the key
    if calibrated is not None:
        grid = np.zeros((nv, nu))
        grid[iv, iu] = np.asarray(calibrated, dtype=float)
        ax.imshow(grid, extent=(U[0] - step / 2, U[-1] + step / 2, Vv[-1] + step / 2, Vv[0] - step / 2),
                  cmap="Greys", vmin=0, vmax=4, alpha=0.6, interpolation="nearest")
    if mask is not None:
        ax.contour(np.arange(width), np.arange(height), np.asarray(mask, dtype=float), levels=[0.5],
                   colors="k", linestyles="--", linewidths=0.8)
    colors = plt.cm.tab20(np.linspace(0, 1, max(len(valid), 1)))
    for j, seen in enumerate(np.asarray(valid, dtype=bool)):
        if seen.sum() < 3:
            continue
        grid = np.zeros((nv, nu))
        grid[iv[seen], iu[seen]] = 1.0
        ax.contour(U, Vv, grid, levels=[0.5], colors=[colors[j]], linewidths=1.4)
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(title or f"regions covered by the calibration object in {len(valid)} images", fontsize=10)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    key = [Line2D([], [], color=colors[0], lw=1.4, label="one image's region (a colour each)")]
    if calibrated is not None:
        key.append(Patch(color=plt.cm.Greys(1 / 4), alpha=0.6, label="calibrated pixels"))  # the shading's colour
    if mask is not None:
        key.append(Line2D([], [], color="k", ls="--", lw=0.8, label="edge of the field of view"))
    # beside the image: inside it, the key covered regions and the edge of the field of view (and
    # below a wide one, a rig's, it ran into the axis label)
    ax.legend(handles=key, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    fig.tight_layout()
    from .._atomic import save_figure_atomic

    save_figure_atomic(fig, path, bbox_inches="tight")
    plt.close(fig)
    return path
