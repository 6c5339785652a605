"""The fleet's held-out errors: one histogram per unit, failed cameras counted in the title."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import save_figure_atomic
from .coverage import _pyplot

_UNITS = {"%scene": "held-out RMS ray-point distance (% of the scene size)",
          "px": "held-out RMS reprojection error (px)"}


def heldout_histogram(records: list[dict[str, Any]], path: str | Path) -> Path:
    """Histogram of the successful cameras' held-out errors, per unit, with the median marked.

    Args:
        records: fleet records (``status``, ``heldout_error``, ``heldout_unit``, ``model``).
        path: PNG to write (atomically).

    Returns:
        The path written.
    """
    from matplotlib.ticker import MaxNLocator

    plt = _pyplot()
    ok = [r for r in records if r["status"] == "ok"]
    units = sorted({r["heldout_unit"] for r in ok if math.isfinite(r["heldout_error"])}) or ["%scene"]
    fig, axes = plt.subplots(1, len(units), figsize=(6.4 * len(units), 4.2), dpi=110, squeeze=False)
    for ax, unit in zip(axes[0], units):
        rs = [r for r in ok if r["heldout_unit"] == unit and math.isfinite(r["heldout_error"])]
        models = sorted({r["model"] for r in rs})
        values = [np.array([r["heldout_error"] for r in rs if r["model"] == m]) for m in models]
        if rs:
            allv = np.concatenate(values)
            bins = np.histogram_bin_edges(allv, bins=min(30, max(5, len(allv) // 2)))
            ax.hist(values, bins=bins, stacked=True, label=[f"{m} ({len(v)})" for m, v in zip(models, values)])
            med = float(np.median(allv))
            ax.axvline(med, color="k", linestyle="--", linewidth=1, label=f"median {med:.3g}")
            ax.set_ylim(0, max(np.histogram(allv, bins=bins)[0]) * 1.08)
            # above the axes: inside, it covered the bars
            ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=3, frameon=False)
        else:
            ax.text(0.5, 0.5, "no held-out errors", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(_UNITS.get(unit, f"held-out error ({unit})"))
        ax.set_ylabel("cameras")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no 0.5 camera on the axis
    n_failed = sum(r["status"] != "ok" for r in records)
    fig.suptitle(f"Fleet: {len(ok)} cameras calibrated, {n_failed} failed")
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, path, bbox_inches="tight")
    finally:
        plt.close(fig)
