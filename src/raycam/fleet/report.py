"""The fleet's summary table: counts, per-model held-out errors, time, and the failed cameras."""

from __future__ import annotations

import math
from typing import Any, Iterable

import numpy as np

__all__ = ["format_summary", "records_of"]


def records_of(table) -> list[dict[str, Any]]:
    """The records of :func:`calibrate_fleet`'s table (a DataFrame or a list of dicts)."""
    if hasattr(table, "to_dict"):
        return table.to_dict("records")
    return list(table)


def _stats(values: Iterable[float]) -> str:
    v = np.array([x for x in values if not math.isnan(x)])
    if not len(v):
        return f"{'-':>10}{'-':>10}{'-':>10}"
    return f"{np.median(v):>10.4g}{np.percentile(v, 90):>10.4g}{v.max():>10.4g}"


def format_summary(table, *, elapsed_s: float | None = None) -> str:
    """A text table: one line per (model, held-out unit) of the successful cameras with the
    median / p90 / max held-out error and median time, then the failed cameras and reasons."""
    recs = records_of(table)
    ok = [r for r in recs if r["status"] == "ok"]
    failed = [r for r in recs if r["status"] != "ok"]
    reused = sum(bool(r["reused"]) for r in recs)
    head = (f"{len(recs)} camera{'s' if len(recs) != 1 else ''}: {len(ok)} ok, {len(failed)} failed; {reused} reused from a previous run, "
            f"{len(recs) - reused} computed now" + (f", in {elapsed_s:.1f} s" if elapsed_s is not None else ""))
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in ok:
        groups.setdefault((r["model"], r["heldout_unit"]), []).append(r)
    w = max([14] + [len(m) + 2 for m, _ in groups])  # "kannala-brandt" ran into its unit
    lines = [head, "", f"{'model':<{w}}{'unit':<8}{'cameras':>8}{'held-out error':>30}{'time (s)':>10}",
             f"{'':<{w}}{'':<8}{'':>8}{'median':>10}{'p90':>10}{'max':>10}{'median':>10}"]
    for (model, unit), rs in sorted(groups.items()):
        times = [r["time_s"] for r in rs if not math.isnan(r["time_s"])]
        lines.append(f"{model:<{w}}{unit:<8}{len(rs):>8d}{_stats(r['heldout_error'] for r in rs)}"
                     f"{(np.median(times) if times else math.nan):>10.2f}")
    if failed:
        lines += ["", "failed cameras:"]
        lines += [f"  {r['camera_id']:<20} {r['reason']}" for r in failed]
    return "\n".join(lines)
