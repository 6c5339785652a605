"""``raycam reproduce all --report DIR``: every table beside the seed's, a verdict per finding, figures.

One run computes the seed-regime sessions and calibrations once (Tables 3 and 4 share them),
writes ``report.md`` with the seed's numbers beside raycam's, a verdict on each of the seed's
findings (reproduced, or not with what was measured), the figures as PNG (analogues of the
seed's Figs. 2-4) and the raw numbers as JSON, into a folder built under a temporary name and
renamed when complete (:func:`raycam._atomic.atomic_directory`).
"""

from __future__ import annotations

import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

__all__ = ["table5_findings", "build_report"]

#: the seed's largest Table 5 discrepancies (R rad, t %, Center %): "the discrepancies are low"
SEED_TABLE5_MAX = (0.0359, 3.04, 2.78)


def table5_findings(res: dict) -> list[dict]:
    """The seed's Table 5 finding (low discrepancies against plane-based calibration), and how
    raycam's rig calibration compares with plane-based calibration against the truth."""
    if not res["success"]:
        return [dict(finding="Multi-Cam: discrepancies to plane-based calibration are low", seed="R <= 0.036 rad",
                     raycam=f"calibration failed: {res['status']}", reproduced=False)]
    R = max(max(r["R"]) for r in res["rows"])
    t = max(max(r["t"]) for r in res["rows"])
    c = max(r["center"] for r in res["rows"])
    out = [dict(finding="Multi-Cam: discrepancies to plane-based calibration are low",
                seed=f"R <= {SEED_TABLE5_MAX[0]} rad, t <= {SEED_TABLE5_MAX[1]} %, Center <= {SEED_TABLE5_MAX[2]} %",
                raycam=f"R <= {R:.3g} rad, t <= {t:.3g} %, Center <= {c:.3g} %",
                reproduced=bool(R <= SEED_TABLE5_MAX[0] and t <= SEED_TABLE5_MAX[1] and c <= SEED_TABLE5_MAX[2]))]
    rt = res["raycam_truth"]
    plane_R = [max(r["R"]) for r in res["truth"]]
    plane_t = [max(r["t"]) for r in res["truth"]]
    ours_R, ours_t = max(rt["R"]), max(rt["t"])
    out.append(dict(finding="(beyond the seed) against the truth, raycam's rig rotations are as accurate as "
                            "plane-based calibration's (median camera)", seed="not measurable on real data",
                    raycam=f"raycam {ours_R:.3g} rad; plane-based cameras {', '.join(f'{v:.3g}' for v in plane_R)}",
                    reproduced=bool(ours_R <= np.median(plane_R)), beyond=True))
    out.append(dict(finding="(beyond the seed) ... and its translations", seed="not measurable on real data",
                    raycam=(f"raycam {ours_t:.3g} %; plane-based cameras {', '.join(f'{v:.3g}' for v in plane_t)} "
                            f"({ours_t / max(min(plane_t), 1e-300):.2g}x the best one)"),
                    reproduced=bool(ours_t <= np.median(plane_t)), beyond=True))
    return out


def hybrid_findings(rows: list[dict]) -> list[dict]:
    """The seed's Figs. 5-6: "qualitatively correct results" of hybrid structure from motion."""
    out = []
    for r in rows:
        ok = r["success"] and r["rotation_deg"] < 2.0 and r["point_rms_percent"] < 10.0
        metric = ""
        if r["success"] and r["scale_observable"]:
            ok = ok and abs(r["baseline_ratio"] - 1) < 0.1
            metric = f", baseline {r['baseline_ratio']:.3g}x the true one (metric)"
        elif r["success"] and np.isfinite(r.get("scale_sigma", np.nan)):
            from ..pose.relative import RelativePoseOptions
            metric = (f", up to scale: the scale's relative standard deviation {r['scale_sigma']:.2g} is above "
                      f"the bound {RelativePoseOptions().max_scale_sigma:g} for claiming it")
        out.append(dict(finding=f"{r['figure']}: {r['camera1']} + {r['camera2']}, both calibrated by raycam: motion "
                                f"and structure qualitatively correct",
                        seed="qualitatively correct (no numbers)",
                        raycam=(f"failed: {r.get('status')}" if not r["success"] else
                                f"rotation error {r['rotation_deg']:.2g} deg, translation direction "
                                f"{r['translation_dir_deg']:.2g} deg{metric}, {r['points']} points, RMS "
                                f"{r['point_rms_percent']:.2g} % of the scene after alignment"),
                        reproduced=bool(ok)))
    return out


def structured_light_findings(rows: list[dict]) -> list[dict]:
    """Footnote 1 (beyond the seed's numbers): the dense screen route against the sparse corners."""
    out = []
    by = {}
    for r in rows:
        by.setdefault(r["device"], {})[r["route"]] = r
    for dev, m in by.items():
        a, b = m.get("screen patterns"), m.get("grid corners")
        if not (a and b and a["success"] and b["success"]):
            continue
        out.append(dict(finding=f"(footnote 1) {dev}: the structured-light screen calibrates more accurately than "
                                f"grid corners", seed="proposed, not measured",
                        raycam=(f"median ray angle error {a['ray_angle_deg']:.2g} vs {b['ray_angle_deg']:.2g} deg, "
                                f"pose {a['rotation_deg']:.2g} vs {b['rotation_deg']:.2g} deg, "
                                f"{a['calibrated']} vs {b['calibrated']} pixels"),
                        reproduced=bool(a["ray_angle_deg"] < b["ray_angle_deg"]), beyond=True))
    return out


def _verdict_table(findings: list[dict]) -> str:
    from .common import markdown_table

    return markdown_table(["finding (seed)", "seed", "raycam", "verdict"],
                          [[f["finding"], f["seed"], f["raycam"],
                            (("holds" if f["reproduced"] else "does not hold") if f.get("beyond")
                             else ("reproduced" if f["reproduced"] else "NOT reproduced"))]
                           for f in findings])


def _coverage_figures(cache: dict, out: Path, progress) -> list[tuple[str, str]]:
    """Seed Fig. 2 analogues: the region each image's grid covers, for the fisheye and the sphere."""
    from ..viz.coverage import coverage_figure
    from .seed_regime import coverage

    figs = []
    for (name, n, *_), (run_, cals) in cache.items():
        if name not in ("seed-fisheye", "seed-spherical-mirror"):
            continue
        cov = coverage(run_, cals)
        fname = f"fig2_{name}.png"
        coverage_figure(run_.corr.pixel_positions, run_.corr.dense()[1], run_.dev.width, run_.dev.height,
                        out / fname, calibrated=cals[0].valid, mask=run_.dev.mask(),
                        title=f"{name}: {n} grids, calibrated pixels shaded")
        figs.append((fname, f"Fig. 2 analogue, {name}: the regions of the {n} calibration grids; "
                            f"{100 * cov['observed']:.0f} % of the image area seen by some grid, "
                            f"{100 * cov['calibrated_central']:.0f} % calibrated (C), "
                            f"{100 * cov['calibrated_noncentral']:.0f} % (NC)"))
        progress(f"figure {fname}")
    return figs


def _findings_note_table4(rows4: list[dict]) -> str:
    """The measured cause of the circle RMS magnitudes (far below the seed's)."""
    from .table4 import SPARSE_POSE_POINTS

    parts = []
    for r in rows4:
        if r["circle_rms_percent"] and r["sparse_circle_rms_percent"]:
            parts.append(f"{r['camera']} {'C' if r['model'] == 'central' else 'NC'} "
                         f"{r['sparse_circle_rms_percent'] / r['circle_rms_percent']:.2g}x")
    return ("The circle RMS values are far below the seed's; the winners are what the seed concluded from. "
            "Measured cause: each turntable grid is posed from all its dense structured-light correspondences "
            f"(thousands of pixels), the seed's from its grid corners (60-100 per image, its Table 3). Posed from "
            f"{SPARSE_POSE_POINTS} random pixels per grid instead, the circle RMS grows by "
            + ", ".join(parts) + ". The rest of the gap: the seed's real data are noisier (its NC residuals are "
            "2-8x ours) and a real turntable wobbles; the simulated one is exact.")


def build_report(out: str | Path, *, quick: bool = False, seed: int = 0, plot: bool = True,
                 progress=None, argv: list[str] | None = None) -> Path:
    """Run Tables 3-5 and write the report folder ``out`` (``report.md``, PNGs, ``results.json``).

    Args:
        out: the folder to (re)create atomically.
        quick: small sessions (seconds; the tests).
        seed: random seed of every experiment.
        plot: draw the PNGs (needs matplotlib).
        progress: called with one line per step (default: print to stderr with the elapsed time).
        argv: the command line, recorded in the report.

    Returns:
        The folder written.
    """
    from .. import __version__
    from .._atomic import atomic_directory, write_atomic
    from ..cli._output import jsonable
    from . import hybrid_sfm, structured_light, table3, table4, table5

    t0 = time.perf_counter()
    if progress is None:
        def progress(msg):
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)
    cache: dict = {}
    rows3 = table3.run(quick=quick, seed=seed, progress=progress, cache=cache)
    rows4 = table4.run(quick=quick, seed=seed, progress=progress, cache=cache)
    progress("table5: three-camera rig vs plane-based calibration")
    try:
        res5 = table5.run(quick=quick, seed=seed)
    except ImportError as exc:  # the plane-based reference is OpenCV's (the "vision" extra)
        progress(f"table5 skipped: {exc}")
        res5 = None
    rows_h = hybrid_sfm.run(quick=quick, seed=seed, progress=progress)
    rows_s = structured_light.run(quick=quick, seed=seed, progress=progress)
    f3, f4 = table3.findings(rows3), table4.findings(rows4)
    f5 = ((table5_findings(res5) if res5 is not None else [])
          + hybrid_findings(rows_h) + structured_light_findings(rows_s))
    out = Path(out)
    with atomic_directory(out) as tmp:
        figs = []
        if plot:
            try:
                captions = {"table3": "Table 3: residuals and errors vs truth",
                            "table4": "Table 4 (Fig. 3 bottom analogue): a grid corner on the turntable, circle fits",
                            "table5": "Fig. 4 analogue: rig rays and grids",
                            "hybrid_sfm": "Figs. 5-6 analogues: hybrid SfM on raycam-calibrated cameras (top view)",
                            "structured_light": "Footnote 1: structured-light screen vs grid corners, ray errors"}
                for name, mod, res in (("table3", table3, rows3), ("table4", table4, rows4), ("table5", table5, res5),
                                       ("hybrid_sfm", hybrid_sfm, rows_h),
                                       ("structured_light", structured_light, rows_s)):
                    if res is None:
                        continue
                    mod.plot(res, tmp / f"{name}.png")
                    figs.append((f"{name}.png", captions[name]))
                    progress(f"figure {name}.png")
                figs = _coverage_figures(cache, tmp, progress) + figs
            except ImportError as exc:
                progress(f"figures skipped: {exc}")
        elapsed = time.perf_counter() - t0
        cmd = " ".join(argv) if argv else f"raycam reproduce all --report {out}" + (" --quick" if quick else "")
        seed_f = [f for f in f3 + f4 + f5 if not f.get("beyond")]
        n_ok = sum(f["reproduced"] for f in seed_f)
        text = [f"# generated by raycam {__version__} on {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC}: {cmd}",
                "", "# The seed's experiments (section 7) on raycam's simulators", "",
                f"Seed {seed}{', quick (small sessions)' if quick else ''}; {elapsed:.0f} s on this machine "
                "(shared with other jobs: timings are indicative). 0.2 px pixel (decoding) noise. Devices: the "
                "seed-regime simulators (`raycam.sim.SEED_DEVICES`, docs/devices.md); sessions: "
                "`raycam.experiments.seed_regime.SESSIONS`; the non-central calibration starts from the central "
                "one and both residuals are measured on the same images and rays.", "",
                f"## Verdicts: {n_ok} of {len(seed_f)} of the seed's findings reproduced", "",
                _verdict_table(f3 + f4 + f5), "",
                "## Table 3: bundle adjustment statistics", "",
                "Columns Images/Rays/Points/RMS: for the C/NC pairs, the observations both models share (the "
                "non-central adjustment's data); own BA RMS: each model's own adjustment. Coverage: share of the "
                "image area (mask on the pixel grid) seen by some grid / calibrated.", "",
                table3.to_markdown(rows3), "",
                "## Table 4: circle fits, turntable sequences", "",
                "Circle RMS: over every grid point's least-squares circle (% of the scene size); corner: the one "
                "point drawn in table4.png.", "",
                table4.to_markdown(rows4), "", _findings_note_table4(rows4), "",
                "## Table 5: three-camera rig as one non-central camera vs plane-based calibration", "",
                "Seed: camera 1 R 0.0117 / 0.0359, t 0.56 / 3.04, Center 2.78; camera 2 0.0149 / 0.0085, 0.44 / 2.80, "
                "2.17; camera 3 0.0088 / 0.0249, 0.53 / 2.59, 1.16.", "",
                table5.to_markdown(res5) if res5 is not None else
                "Not run: the plane-based reference needs OpenCV (`pip install \"raycam[vision]\"`).", "",
                "## Figs. 5-6: structure from motion with hybrid camera setups", "",
                "Each camera calibrated by raycam first (pinhole and fisheye central, the stereo rig as one "
                "non-central camera); the reconstruction uses only the calibrated rays. Matches: true projections "
                f"with {hybrid_sfm.MATCH_NOISE_PX} px noise.", "",
                hybrid_sfm.to_markdown(rows_h), "",
                "## Footnote 1: the structured-light screen against grid corners", "",
                f"Screen patterns: Gray code + phase shift at {structured_light.PITCH * 1e3:g} mm screen pixels, "
                f"rendered with intensity noise {structured_light.INTENSITY_NOISE} and decoded; grid corners: "
                f"{structured_light.CORNER_NOISE_PX} px noise, interpolated to the same pixels. Central model, "
                "same poses.", "",
                structured_light.to_markdown(rows_s), ""]
        if figs:
            text += ["## Figures", ""] + [f"![{cap}]({f})\n\n{cap}\n" for f, cap in figs]
        text += ["## Not in this report", "",
                 "The accuracy and overlap studies of the former devices (`raycam reproduce accuracy`, "
                 "`raycam reproduce overlap`); see docs/reproduction.md and docs/calibration_accuracy.md."]
        write_atomic(tmp / "report.md", "\n".join(text) + "\n")
        write_atomic(tmp / "results.json", json.dumps(jsonable(dict(table3=rows3, table4=rows4, table5=res5,
                                                                    hybrid_sfm=rows_h, structured_light=rows_s,
                                                                    findings=f3 + f4 + f5, seconds=elapsed),
                                                               drop=("cal", "dev", "corr", "target", "poses", "circle")),
                                                      indent=1, allow_nan=False))
    progress(f"wrote {out}/report.md ({n_ok} of {len(seed_f)} of the seed's findings reproduced)")
    return out
