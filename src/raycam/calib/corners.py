"""Calibrate a central camera from ordinary target corners: starts, bundle adjustment, selection.

:func:`calibrate_corners` turns corner detections (pixel (u, v) and target point per corner,
any number of views, planar or 3D targets, partial boards) into a self-contained
:class:`CornerCalibration`:

1. **Input** (:func:`corner_views`): one table of all corners; lengths divided by the target's
   size, so the result does not depend on the unit (mm or km give the same camera).
2. **Start** (:func:`equidistant_start`): an equidistant fisheye (Kannala-Brandt with k = 0)
   centred on the image, its focal length swept over half-diagonal fields of view from 3 to
   150 degrees; for each, every view is posed linearly from the start's rays
   (:func:`~raycam.calib.corner_bundle.pose_from_rays`) and refined on pixel error, and the
   focal length with the lowest robust cost is kept. Nothing is set per data set.
3. **Models** (:data:`CORNER_MODELS`): each candidate is fitted to the start's poses (intrinsics
   only), then bundle-adjusted jointly with all poses (Huber at 2 px, then plain least squares,
   :func:`~raycam.calib.corner_bundle.adjust`), without the start fit's gross outlier corners
   (:func:`gross_outliers`: left out of the fits and the scores below, named in the warning
   CORNERS_REJECTED), but for those the candidate that predicts best (fitted without them)
   fits by the same rule (:func:`readmitted`): every candidate is then fitted and scored again
   with them.
4. **Selection**: k-fold cross-validation over views, scored like the shared real-data
   protocol: each fold's intrinsics fixed, one pose per held-out view fitted on the pixel error
   of all its corners, RMS over all held-out corners; a corner the camera cannot project counts
   as infinite. ``model="auto"`` takes the lowest held-out RMS (within ``parsimony`` of it, the
   model with the fewest parameters) and the result lists every candidate. When that is a
   spline, its setting (:data:`SPLINE_KNOTS` x :data:`SPLINE_SMOOTHNESS`) is chosen by the
   one-standard-error rule: the most regularised setting (the strongest prior, then the fewest
   knots) whose held-out RMS exceeds the best setting's by at most one standard error of the
   difference, paired over the held-out views; the diagnosis says which ("within one standard
   error of ..."). The most flexible setting is fitted only where the held-out curve has not
   turned (:data:`SPLINE_SKIP_TURNED`). Above :data:`AUTO_COMPARE_CORNERS` corners ``auto``
   compares the candidates on a spread subset of the views and fits the chosen one on all.
5. **Beyond the central models** (:data:`AUTO_MODELS`, all in :data:`DEFAULT_CANDIDATES`): the
   axial and non-central splines and the per-pixel model cost up to a few times all the central
   candidates, so each is screened first and fitted only where it can be chosen. The axial and
   non-central splines start in base mode on the central spline calibration built from
   ``auto``'s own fits (its grid and support: every corner the central spline projects, they
   project), or, where an axial parametric candidate is clearly better than the central
   choice, on that fit's lines (``NoncentralOptions.start="axial"``), and must then be clearly
   better than it. Each of their folds starts from, and is anchored to, the start model's fit
   on that fold's own training views (``auto``'s fold fits), so no held-out view enters a
   fold's reference. The screen is one fold
   (:func:`~raycam.calib.corners_noncentral.first_fold_errors`: the spline adjusted from that
   start on the first fold's training views, the fold's views then posed with it fixed): one
   that does not predict those views better than the chosen central model on the same corners
   is not fitted further. The others are calibrated on all views
   (:func:`~raycam.calib.corners_noncentral.calibrate_corners_noncentral`), cross-validated on
   every fold, and returned only when they predict clearly better: no more unprojectable
   held-out corners and a held-out RMS lower by more than :data:`NONCENTRAL_MIN_GAIN_SE`
   standard errors of the difference, paired over the held-out views (the per-view
   differences of the two models' mean squared errors on the same corners). The per-pixel
   model needs the target at a held-out corner's pixel in two training views of its fold;
   where it is not, it is reported as unable to project those corners. The axial parametric
   model (:data:`AXIAL_PARAMETRIC_MODELS`, a Kannala-Brandt whose pupil moves along its axis)
   is fitted and cross-validated with the central candidates on their folds, and returned by
   the same clearly-better rule (and only over a clearly better spline of higher held-out RMS).
   Every candidate is reported with its held-out RMS, its standard error, corners scored / total, time and why it
   was not chosen (or fitted).

Central cameras are returned in the frame of their parametric model (z the optical axis, x
towards +u); a spline, whose rotation the bundle adjustment leaves free, is re-expressed in the
frame of the parametric candidate it started from (:func:`anchor_frame`: its
``frame_rotation`` and every pose change, no pixel does), so exports need no rotation.
``cam_from_target`` holds one pose per view in the input's length unit.
"""

from __future__ import annotations

import math
import time
import warnings as _warnings
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._progress import heartbeat, report, report_to
from .._stats import chi2_ppf
from .._threads import single_blas_thread
from .._validate import as_float_array, check_choice, check_options, check_options_type, check_positive
from ..geometry import Pose
from ..models import KannalaBrandt, KannalaBrandtAxial, PinholeBrown, UnifiedOmni
from .corner_bundle import CornerTable, adjust, pose_from_rays
from .determinacy import predicted_heldout
from ..capture.observations import check_corner_views, check_image_size
from .focal_profile import (FOCAL_UNDETERMINED, FOCAL_WEAKLY_DETERMINED, OTHER_PROFILE_SD, PROFILE_PARSIMONY,
                            focal_profile, weaker)

__all__ = ["AUTO_MODELS", "AXIAL_PARAMETRIC_MODELS", "CORNER_MODELS", "DEFAULT_CANDIDATES", "CornerOptions", "CornerCalibration", "CandidateScore", "anchor_frame",
           "calibrate_corners", "corner_views", "equidistant_start"]

#: candidate models of ``model="auto"`` (name -> builder of the start from a Kannala-Brandt fit):
#: each parametric family at its standard orders, nested, so that the cross-validation also
#: chooses how many distortion terms the data support (fewer terms extrapolate more tamely
#: beyond the region the views cover): OpenCV's pinhole with 8 (rational) and 5 coefficients,
#: Kannala-Brandt, the unified model with (k1, k2, p1, p2) and without distortion (Geyer and
#: Daniilidis' sphere model, exact for every central catadioptric camera), and the spline
CORNER_MODELS = ("opencv8", "opencv5", "kannala-brandt", "unified", "unified-nodist", "spline")
#: the non-central models (:func:`raycam.calib.corners_noncentral.calibrate_corners_noncentral`,
#: started from "spline"), by ``model=`` or as candidates of ``auto``
NONCENTRAL_CORNER_MODELS = ("spline-axial", "spline-noncentral")
#: parametric non-central models, fitted and cross-validated like the central ones (by ``model=``,
#: and by ``auto`` on the central candidates' folds): Kannala-Brandt with a pupil moving along its
#: axis (:class:`~raycam.models.KannalaBrandtAxial`, started from the Kannala-Brandt fit with
#: e = 0; measured in benchmarks/RESULTS.md, section w-kbax). ``auto`` returns one only where it
#: predicts clearly better than the chosen central model (:func:`_clearly_better`, as the
#: non-central splines) and better than a clearly better non-central spline
AXIAL_PARAMETRIC_MODELS = ("kannala-brandt-axial",)
#: and only with a held-out gain of at least this many pixels: below what corner detection
#: resolves (noise-free corners of a central lens gave "clear" gains of 1e-6 px, 0.01-0.3 paired
#: standard errors of numerical noise; the simulated spherical mirror's gains are 0.008-0.08 px)
AXIAL_PARAMETRIC_MIN_GAIN_PX = 1e-3
#: where an axial parametric candidate is clearly better than the central choice, ``auto``'s
#: non-central splines start from it (:func:`_axial_start`) with the anchored prior's weight
#: cross-validated over these (measured on the spherical mirror, 0.2 px: weight 0.1 lets the
#: field drift from the fit, 1 and above keep its rays: benchmarks/RESULTS.md, w-splkb)
AXIAL_SMOOTHNESS_GRID = (0.1, 1.0, 10.0)
#: the per-pixel model (:func:`raycam.calibrate`), a candidate of ``auto``: where its coverage
#: screen passes, calibrated per fold from the fold's central fit (the parametric start) and
#: scored like the central models (:mod:`raycam.calib.corners_perpixel`)
PER_PIXEL_MODEL = "per-pixel"
#: every candidate ``model="auto"`` can compare: the central models, fitted and cross-validated
#: on every call, then the non-central splines (screened by one fold, :func:`_extra_candidates`)
#: and the per-pixel model (screened by its coverage, :mod:`raycam.calib.selection`), each fitted
#: only where its screen says it can be chosen (else reported with the screen's reason)
AUTO_MODELS = CORNER_MODELS + AXIAL_PARAMETRIC_MODELS + NONCENTRAL_CORNER_MODELS + (PER_PIXEL_MODEL,)
#: the default ``CornerOptions.candidates``: every model. Measured (benchmarks/RESULTS.md,
#: "w-ncspeed"; CPU, one process, against the central candidates alone): the seven real rows
#: unchanged; 20 x 100 simulated corners screened in 0.1 s; the BabelCalib plane, whose corners
#: pass both screens, 16 s instead of 7 s (both splines fitted and cross-validated, both fail
#: as NONCENTRAL_UNDETERMINED). (Before the C++ corner pass and the shared central start: 974 s
#: there, so they were opt-in, section "w-auto".)
#: Since "w-ncauto" (the one-fold screen, load 5-8, CPU): 20 x 100 simulated corners 4.4 s with
#: both splines screened; the seven real rows 56 s in all (76 s with every spline fitted);
#: BabelCalib plane 13.4 s, its non-central spline chosen.
DEFAULT_CANDIDATES = AUTO_MODELS
#: the parsimony rule of ``auto`` for the axial and non-central splines (:func:`_clearly_better`):
#: chosen only when their held-out RMS is below the central model's by more than this many
#: standard errors of the difference, paired over the held-out views (the one-standard-error
#: rule, as among the spline's settings). Measured with every spline fitted (no screen,
#: benchmarks/RESULTS.md "w-ncauto"): on 18 simulated central cameras at 0.2 px (5 devices and
#: the 20 x 100 set, 3 seeds) the 36 gains were -6.5 to -1.9 standard errors (a line field
#: overfits: it predicts worse), so one standard error leaves a margin of ~3; the real sets: -3.2
#: to -0.55 where no spline is chosen, BabelCalib plane +1.7 (chosen: 0.396 px on its test views
#: against the central 0.423; at 2 standard errors it was refused), cube +2.8
NONCENTRAL_MIN_GAIN_SE = 1.0
#: ``auto`` screens the axial and non-central splines by their first fold before fitting them
#: on all views (:func:`_extra_candidates`); False fits and cross-validates them everywhere
#: (the measurement of what the screen saves and costs, benchmarks/RESULTS.md "w-ncauto")
NONCENTRAL_FOLD_SCREEN = True
#: a per-pixel ray needs the target at its pixel in this many posed views
PER_PIXEL_MIN_VIEWS = 2
#: states of a candidate: fitted and cross-validated, screened out (not fitted: it cannot be
#: chosen), not applicable to the data, failed to calibrate, not requested (left out of the candidates)
CANDIDATE_STATES = ("scored", "screened", "not applicable", "failed", "not requested")
#: the :data:`raycam.models.fit.FIT_MODELS` family of each parametric candidate (the frame a
#: spline started from it is anchored to)
FIT_FAMILY = {"opencv8": "opencv8", "opencv5": "opencv5", "kannala-brandt": "kannala-brandt",
              "unified": "unified", "unified-nodist": "unified", "kannala-brandt-axial": "kannala-brandt"}
#: the spline candidate's grid, compared by the same cross-validation as the models: knot
#: intervals along the longer side of the data's stereographic extent (a spacing relative to the
#: data, so nothing depends on the set), times the weight of its smoothness prior towards the
#: parametric fit it starts from (:meth:`raycam.models.spline.SplineCentral.regularisation`)
SPLINE_KNOTS = (6, 10)
SPLINE_SMOOTHNESS = (0.5, 5.0)
#: the spline's setting is chosen among these grid points by the one-standard-error rule
#: (:func:`_one_standard_error`): the most regularised setting, the strongest prior first, then
#: the fewest knots, whose held-out RMS exceeds the best setting's by at most one standard error
#: of that difference, paired over the held-out views. Held-out pixel error cannot see the ray
#: error a weaker prior leaves (the poses absorb it): on the simulated 190 deg fisheye the lowest
#: held-out RMS chose smoothness 0.5, 0.00045 px below smoothness 5 (paired standard error
#: 0.0006 px), and left 2.3 mrad against 1.6. The unpaired standard error (``heldout_se_px``,
#: 0.004 px there) was measured too loose: 0.013 px margins moved BabelCalib's plane from 0.423 to
#: 0.446 px held out (benchmarks/RESULTS.md, "w-onese")
#: ``CornerOptions.spline_rule``: the rule above, or the lowest held-out RMS (the start of the
#: non-central splines: they relax the central spline, and a start more regularised than the
#: data need costs them; measured on the axial test device, noise-free, 15 iterations: held-out
#: 1.25 px from the one-standard-error start against 0.59 px from the lowest, tests/calib/
#: test_corners_noncentral.py::test_smoothness_by_cross_validation)
SPLINE_RULES = ("one-standard-error", "lowest")
#: the spline's most flexible setting (the most knots, the weakest prior) is fitted only when the
#: held-out curve has not turned at the most regularised one (:func:`_spline_turned`): when
#: neither more knots (at its prior) nor a weaker prior (at its knots) predicts better than it,
#: the setting with both is left out (state "screened"). Either rule then chooses as with it
#: unless it would have had the lowest held-out RMS of all settings, against the trend of both
#: of its neighbours. Measured (benchmarks/RESULTS.md, "w-budget"): 0.7 of the 3.4 CPU s of
#: ``auto`` on 20 x 100 corners (its weakly held 336 parameters crawl), the seven real rows'
#: choices and held-out RMS unchanged
SPLINE_SKIP_TURNED = True
#: the spline covers the image within this share of the diagonal from an observed corner
SPLINE_MARGIN = 0.05
#: the spline's start (its prior's reference) is its parametric base with the fewest leading
#: parameters (trailing distortion coefficients held at 0) whose increase of the residual sum
#: of squares, in units of the base's noise variance, is within this quantile of chi-square with
#: the held coefficients' count: coefficients the corners do not determine (a 190 deg fisheye's
#: k3, k4) otherwise set the spline's shape where its own data are weak (benchmarks/RESULTS.md, "w-r")
SPLINE_REFERENCE_QUANTILE = 0.99
#: parameter names of the parametric models' core (never held at 0 by the reduction above)
CORE_PARAMS = ("xi", "fx", "fy", "cx", "cy")
#: statuses of a calibration; only "OK" is a success
#: fewer posed planar views than this give the warning FEW_VIEWS: two views fix a zero-skew
#: pinhole only barely (2 + 2 constraints for fx fy cx cy); measured: 2 posed views of 8, 0.2 px,
#: f 1-18 % off (4 seeds) with status OK and held-out RMS 2-6x the training one
MIN_PLANAR_VIEWS = 3
#: a convex hull of the posed views' corners below this share of the image gives the warning
#: CORNERS_COVER_PART: beyond the hull every model extrapolates (measured: boards in one quadrant
#: scored 100 of 777 held-out corners over the image with status OK; the shared real sets span
#: 0.36-0.72 of their images, Mei's paracatadioptric 0.15, where 46 % of the held-out corners lie
#: outside it)
MIN_COVERED_SHARE = 0.25
STATUSES = ("OK", "TOO_SPARSE", "POOR_FIT", "CENTRE_ON_BOARD_PLANE", "BOARD_PLANES_PARALLEL", FOCAL_UNDETERMINED)
#: planar views whose fitted board planes (in the camera frame) all lie within this angle of
#: each other do not determine a pinhole's focal length (one pose photographed many times):
#: failed as BOARD_PLANES_PARALLEL unless the focal length's profile (:mod:`raycam.calib.focal_profile`)
#: of the chosen model itself rejects 0.5x and 2x (no clearly better held fit) and the boards'
#: centres spread over MIN_BOARD_SHIFT_SPREAD_DEG or more: then the warning of that name. The
#: rule is perspective's, and a fisheye's parallel boards spread across its field can determine
#: f (measured: boards rotated 0.4 rad from facing, only shifted, f within 0-8.7 %,
#: benchmarks/RESULTS.md "w-flat2"). Another model's profile does not speak for the chosen one:
#: with ``model="auto"`` the unified model's profile rejected 0.5x and 2x on a fisheye's shifted
#: boards that the Kannala-Brandt profile left undetermined, and the spline chosen was 67 % off
#: (the same file). Measured (w-robust): 8 noisy views of one pose gave
#: f = 1197 px for 500 with status OK (fitted planes 0.09 deg apart); tilts of +-0.1 rad (11 deg
#: apart) give f = 492. A board shifted without a tilt, fitted at a degenerate far minimum
#: (f = 5500-49500 px) whose noise-fitted planes look 4-19 deg apart, is caught by the profile
#: alone (FOCAL_UNDETERMINED)
MIN_BOARD_TILT_SPREAD_DEG = 3.0
#: parallel boards whose centres are all seen within this angle of each other are one pose
#: photographed many times (one view's information): BOARD_PLANES_PARALLEL fails them whatever
#: the profile says. Measured on 8 copies of one pinhole view (tests/robustness/
#: test_hostile_pass.py): a profile holding the aspect fx / fy too rejected 0.5x and 2x by 2e3-5e4
#: noise variances for the unified and Kannala-Brandt fits (f = 1095-2244 px for 500); the
#: profile with the aspect free leaves f undetermined there, this rule is the second guard
MIN_BOARD_SHIFT_SPREAD_DEG = 3.0
#: a view needs this many corners to be posed
MIN_VIEW_CORNERS = 6
#: half-diagonal fields of view of the focal-length sweep (radians)
SWEEP_HALF_FOV_RAD = np.geomspace(0.05, 2.6, 25)
#: Levenberg-Marquardt iterations of a candidate's intrinsics-only start fit and of its robust
#: joint pass (the plain pass after it has ``CornerOptions.max_iterations``)
START_ITERATIONS = 30
#: relative cost decrease that ends a candidate's joint adjustment: below it the RMS moves by
#: less than 1e-7 of itself (a nearly redundant model, OpenCV's rational one, otherwise crawls
#: along its valley for hundreds of iterations); noise-free data still converge to ~1e-11 px
FIT_TOLERANCE = 1e-7
#: relative cost decrease that ends a cross-validation fold's adjustments (warm-started; the
#: held-out RMS changes by far less than its own sampling error below it)
FOLD_TOLERANCE = 1e-6
#: Levenberg-Marquardt iterations of a cross-validation fold's training adjustment (of the central
#: candidates). Warm-started from the fit on all views, the folds of a spline crawl along a valley
#: its prior barely curves (measured on Bouguet's 25 views: 82 iterations a fold at 180 parameters,
#: some at the cap of 200, each lowering the cost by just over FOLD_TOLERANCE); at 30 its
#: held-out RMS moved by at most 6e-5 px (its standard error 0.0045 px), the cross-validation's
#: time fell from 8.0 to 2.8 s (profiled) and the chosen models of the seven real rows did not change
#: (benchmarks/RESULTS.md, "w-cspeed")
FOLD_ITERATIONS = 30
#: views (those with the most corners) scored in each step of the focal-length sweep
SWEEP_VIEWS = 8
#: the start (the sweep's poses and the Kannala-Brandt fit every candidate starts from) uses every
#: k-th view of a set of more corners than this (and at least START_MIN_VIEWS views); every view is
#: then posed with that start and every candidate fitted on all of them. A start needs no more:
#: measured on 1000 views x 1000 corners it was 19 of the 37 CPU seconds of model opencv5
START_MAX_CORNERS = 100_000
START_MIN_VIEWS = 40
#: ``model="auto"`` on more posed corners than this compares its candidates (fits, folds, the
#: spline's grid, the focal profile, the non-central screens) on a subset of the posed views,
#: evenly spread over the set's order (:func:`_compared_views`: at least AUTO_COMPARE_MIN_VIEWS
#: views and about this many corners), then fits the chosen model once on every posed view; the
#: result's ``compared_views`` names them and its diagnosis says so. The comparison is then as
#: fair as on a set of that size (20 views; the 20 x 100 benchmark set has 2000 corners, the seven
#: real rows are all below the threshold). Measured (benchmarks/RESULTS.md, "w-budget"): on 100
#: views x 1000 corners 64.6 CPU s with every candidate fitted and cross-validated on all corners,
#: 24 with the comparison on 20 views, the same model chosen (opencv8) and the same RMS. The
#: per-pixel model is not a candidate there (it is not refitted on all views)
AUTO_COMPARE_CORNERS = 20_000
AUTO_COMPARE_MIN_VIEWS = 20
#: a posed view whose RMS exceeds this many times the median view RMS (and 1 px) is named in
#: the warning VIEWS_POORLY_FIT (it stays in the calibration)
OUTLIER_VIEW_RATIO = 5.0
#: a corner whose error under the start fit (Kannala-Brandt, every candidate's start, its views
#: re-posed) exceeds GROSS_SIGMAS noise standard deviations (per coordinate, from the median
#: error: a Gaussian's Euclidean error has the median sigma sqrt(2 ln 2)) and GROSS_MIN_PX, and
#: the median error of its GROSS_NEIGHBOURS nearest corners in its view by as much (a jump: a
#: model that does not fit errs smoothly across the image), is a gross outlier (a mislabelled or
#: misdetected corner), unless the candidate of lowest held-out RMS, fitted without it, fits it
#: by the same rule (:func:`readmitted`: a central start's systematic misfit of a lens whose pupil
#: moves is largest at the image edge, and jumps there; the corners that tell the pupil's motion
#: best): those are kept and every candidate fitted and scored again with them. A gross outlier is
#: left out of every candidate's final plain least-squares pass, of its
#: cross-validation folds and of its held-out scores (the non-central splines' screens and fits,
#: through their central start's ``rejected``, and the per-pixel model's folds too: every
#: candidate is scored on the same corners), counted as ``heldout_rejected`` and named in the
#: warning CORNERS_REJECTED (from that mask). Gaussian noise reaches 8 sigma once in 1e14
#: corners; the margin is for the heavier tails of real residuals (4.3 sigma, a 1e-4 tail,
#: flagged one clean corner of 2038 at 0.5 px noise). Not where more than GROSS_MAX_SHARE of the
#: corners would go: a model that does not fit, not a few bad detections. Measured
#: (benchmarks/bench_unseen.py, w-unseen): 3 % of the corners shifted 5-50 px raised the
#: held-out RMS from 0.274 to 0.421 px with every corner in the final pass; left out of the fits
#: but scored, they dominated every candidate's held-out RMS (5.34 +- 0.27 px) and auto chose a
#: spline at 0.573 px. The forced non-central route starts from the fit on every corner
#: (``CornerOptions.reject_outliers`` False): its central start without an axial device's one
#: 30 px noise-free corner left the axial spline at 0.40 px instead of below 0.016 px
GROSS_SIGMAS = 8.0
GROSS_MIN_PX = 1.0
GROSS_NEIGHBOURS = 4
GROSS_MAX_SHARE = 0.1
#: a calibration whose median training error exceeds this share of the image diagonal failed
MAX_MEDIAN_ERROR_DIAGONAL = 0.01
#: a planar view whose board plane passes closer than this share of the board's size to the
#: optical centre is the collapse of issue 10 (every corner on one image line)
MIN_PLANE_DISTANCE = 1e-3


@dataclass(frozen=True)
class CornerOptions:
    """Options of :func:`calibrate_corners`.

    Attributes:
        candidates: models compared by ``model="auto"`` (a subset of :data:`AUTO_MODELS`, at
            least one of :data:`CORNER_MODELS`; default :data:`DEFAULT_CANDIDATES`, all of
            them; the non-central and per-pixel ones are screened before they are fitted,
            see :data:`AUTO_MODELS`); a model left out is reported as "not requested".
        folds: cross-validation folds over views (at most the number of posed views).
        loss_scale_px: scale of the Huber pass before the final plain least-squares pass.
        max_iterations: Levenberg-Marquardt iterations per adjustment.
        parsimony: models whose held-out RMS is within this fraction of the best compete on
            their number of parameters (fewest wins). Default 0: the lowest held-out RMS wins
            (a 1 % margin and the one-standard-error rule chose worse cameras on the real sets,
            benchmarks/RESULTS.md).
        spline_rule: how the spline's setting is chosen among its grid points
            (:data:`SPLINE_RULES`): ``"one-standard-error"`` (default: the most regularised
            setting within one standard error of the best, :func:`_one_standard_error`) or
            ``"lowest"`` (the lowest held-out RMS; the non-central splines start from that one,
            :func:`raycam.calib.corners_noncentral.calibrate_corners_noncentral`).
        reject_outliers: every central candidate's final plain pass, cross-validation folds
            and held-out score leave out the gross outlier corners of the start fit
            (:func:`gross_outliers`, :data:`GROSS_SIGMAS`; the warning CORNERS_REJECTED names
            them either way). False: every corner (the forced non-central splines' start).
    """

    candidates: tuple[str, ...] = DEFAULT_CANDIDATES
    folds: int = 5
    loss_scale_px: float = 2.0
    max_iterations: int = 200
    parsimony: float = 0.0
    spline_rule: str = "one-standard-error"
    reject_outliers: bool = True

    def __post_init__(self) -> None:
        fn = "CornerOptions"
        check_choice(fn, "spline_rule", self.spline_rule, SPLINE_RULES)
        check_options(self)
        object.__setattr__(self, "candidates", tuple(self.candidates))
        if not self.candidates:
            raise ValueError(f"{fn}: candidates must name at least one model")
        for m in self.candidates:
            check_choice(fn, "candidates", m, AUTO_MODELS)
        if not set(self.candidates) & set(CORNER_MODELS):
            raise ValueError(f"{fn}: candidates must name at least one central model ({', '.join(CORNER_MODELS)}): "
                             f"the others start from one, got {self.candidates!r}")
        if isinstance(self.folds, bool) or not isinstance(self.folds, (int, np.integer)) or self.folds < 2:
            raise ValueError(f"{fn}: folds must be an integer >= 2, got {self.folds!r}")
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, (int, np.integer)) \
                or self.max_iterations < 1:
            raise ValueError(f"{fn}: max_iterations must be a positive integer, got {self.max_iterations!r}")
        check_positive(fn, "loss_scale_px", self.loss_scale_px)
        check_positive(fn, "parsimony", self.parsimony, allow_zero=True)
        if not isinstance(self.reject_outliers, (bool, np.bool_)):
            raise TypeError(f"{fn}: reject_outliers must be a bool, got {type(self.reject_outliers).__name__}")


@dataclass(frozen=True)
class CandidateScore:
    """One candidate model of a corner calibration.

    Attributes:
        model: its name (:data:`CORNER_MODELS`).
        n_params: number of intrinsic parameters.
        train_rms_px: RMS pixel error over all training corners (inf if some are not
            projectable).
        heldout_rms_px: cross-validated RMS over all held-out corners (inf if some are not
            projectable, NaN if not computed).
        heldout_unscored: held-out corners the model could not project.
        heldout_scored_rms_px: held-out RMS over the corners it could project.
        chosen: the candidate returned as the camera.
        setting: the spline's grid, ``"knots=K smoothness=S"``; ``""`` for the parametric models.
        heldout_se_px: standard error of ``heldout_scored_rms_px`` with the held-out views as the
            sampled units (the spread of their mean squared errors, weighted by corner count).
        heldout_total: held-out corners to score (every corner of the posed views; 0 when
            nothing could be held out).
        time_s: wall time of its fit and cross-validation (NaN when not fitted).
        state: one of :data:`CANDIDATE_STATES`.
        note: why it was not chosen (or not fitted); ``""`` for the chosen one.
        train_unscored: training corners the model could not project (why ``train_rms_px`` is
            inf: e.g. OpenCV's pinhole models beyond 90 deg off the axis).
        train_scored_rms_px: training RMS over the corners it could project.
        heldout_rejected: held-out corners left out of its score as gross outliers
            (:func:`gross_outliers`, ``CornerOptions.reject_outliers``): neither scored nor
            unprojectable.
        smoothness: the prior weight a non-central spline was fitted with (the one its folds
            chose, where cross-validated; also in ``setting``, for reading); NaN for the others.
    """

    model: str
    n_params: int
    train_rms_px: float
    heldout_rms_px: float
    heldout_unscored: int
    heldout_scored_rms_px: float = float("nan")
    chosen: bool = False
    setting: str = ""
    heldout_se_px: float = float("nan")
    heldout_total: int = 0
    time_s: float = float("nan")
    state: str = "scored"
    note: str = ""
    train_unscored: int = 0
    train_scored_rms_px: float = float("nan")
    heldout_rejected: int = 0
    smoothness: float = float("nan")

    @property
    def heldout_scored(self) -> int:
        """Held-out corners scored (``heldout_total - heldout_unscored - heldout_rejected``; 0
        when not fitted)."""
        return self.heldout_total - self.heldout_unscored - self.heldout_rejected if self.state == "scored" else 0

    def line(self) -> str:
        """One line: label, parameters, held-out RMS with its standard error, corners scored /
        total, time, and the note."""
        if self.state == "scored":
            se = f" +- {self.heldout_se_px:.2g}" if np.isfinite(self.heldout_se_px) else ""
            # an inf RMS says only that some corners are unprojectable: the RMS of the others beside it
            train = (f"inf ({self.train_unscored} unprojectable, {self.train_scored_rms_px:.4g} px on the rest)"
                     if self.train_unscored else "not computed" if np.isnan(self.train_rms_px)
                     else f"{self.train_rms_px:.4g} px")
            held = (f"inf ({self.heldout_scored_rms_px:.4g}{se} px on the scored)" if np.isinf(self.heldout_rms_px)
                    else f"{self.heldout_rms_px:.4g}{se} px")
            rejected = f" ({self.heldout_rejected} rejected)" if self.heldout_rejected else ""
            core = (f"{self.n_params:>4} params  train {train}  held-out {held}  scored {self.heldout_scored}/"
                    f"{self.heldout_total}{rejected}  {self.time_s:.1f} s")
        else:
            core = f"{self.state}" + (f" ({self.time_s:.1f} s)" if np.isfinite(self.time_s) else "")
        tail = "  (chosen)" if self.chosen else (f"  - {self.note}" if self.note else "")
        return f"{self.label:<34} {core}{tail}"

    @property
    def label(self) -> str:
        """The model name with its setting (unique among a calibration's candidates)."""
        return f"{self.model} ({self.setting})" if self.setting else self.model


@dataclass(frozen=True, eq=False)
class CornerCalibration:
    """A self-contained corner calibration.

    Attributes:
        camera: the calibrated central model (``project``, ``unproject``, ``save``), in its own
            frame; None when no model could be fitted.
        model: name of the chosen model.
        status: ``"OK"`` or a failure code of :data:`STATUSES`; ``success`` is ``status == "OK"``.
        diagnosis: a sentence on what happened.
        warnings: named doubts (``VIEWS_NOT_POSED``, ``IMAGE_SIZE_GUESSED``,
            ``BOARD_SIDES_MIXED``, ``TARGET_MIRRORED``, ``HELDOUT_UNPROJECTABLE``, ``CORNERS_REJECTED``,
            ``VIEWS_POORLY_FIT``, ``FOCAL_WEAKLY_DETERMINED``, ``BOARD_PLANES_PARALLEL``, ``FEW_VIEWS``,
            ``CORNERS_COVER_PART``, ``INTRINSICS_UNCERTAIN``, ``NONCENTRAL_REFIT_FAILED``).
        image_size: (width, height).
        view_names: (V,) names of the views.
        cam_from_target: (V,) batch of poses (input length unit); NaN for views not posed.
        posed: (V,) bool.
        view_rms_px: (V,) RMS training pixel error per view, NaN where not posed.
        view_errors_px: per view, (N_j,) Euclidean pixel error of each corner (NaN where not posed).
        camera_side: per view ``"+z"`` / ``"-z"``: the side of a planar target (its z = 0 plane)
            the camera is on; ``"3d"`` for a non-planar target; ``""`` where not posed.
        candidates: every candidate's :class:`CandidateScore`.
        rms_px: RMS over all training corners of the posed views.
        units: the input's length unit.
        compared_views: names of the views ``model="auto"`` compared the candidates on when
            that was a subset (:data:`AUTO_COMPARE_CORNERS`); empty: all posed views.
        rejected: per view, (N_j,) bool: the corners the fits and scores left out as gross
            outliers (:func:`gross_outliers`, named in the warning CORNERS_REJECTED); empty
            when none were left out (or ``CornerOptions.reject_outliers`` is False). The
            non-central splines started from this calibration leave out the same corners.
    """

    camera: object
    model: str
    status: str
    diagnosis: str
    warnings: tuple[str, ...]
    image_size: tuple[int, int]
    view_names: tuple[str, ...]
    cam_from_target: Pose
    posed: NDArray[np.bool_]
    view_rms_px: NDArray[np.float64]
    view_errors_px: tuple[NDArray[np.float64], ...]
    camera_side: tuple[str, ...]
    candidates: tuple[CandidateScore, ...]
    rms_px: float
    units: str = "mm"
    compared_views: tuple[str, ...] = ()
    rejected: tuple[NDArray[np.bool_], ...] = ()

    @property
    def success(self) -> bool:
        return self.status == "OK"

    def summary(self) -> str:
        if not self.success:
            return f"corner calibration failed: {self.status}: {self.diagnosis}"
        cands = ", ".join(f"{c.label} {c.heldout_rms_px:.4g}" if c.state == "scored" else f"{c.label} {c.state}"
                          for c in self.candidates)
        return (f"{self.model}: {int(self.posed.sum())}/{len(self.posed)} views posed, training RMS "
                f"{self.rms_px:.4g} px; held-out RMS per candidate: {cands}"
                + (f"; warnings: {', '.join(self.warnings)}" if self.warnings else ""))

    def save(self, path, *, generated_by: str | None = None) -> None:
        """Write the camera with its calibration block (the frame and every view's
        cam_from_target; read back by :func:`raycam.load_calibration`) and metadata (image size,
        units, chosen model, status), atomically.

        Raises:
            ValueError: the calibration failed (there is no camera to save).
        """
        from ..io.calibration_file import save_calibration

        if not self.success:
            raise ValueError(f"CornerCalibration.save: the calibration failed ({self.status}); there is no camera")
        if self.model in AXIAL_PARAMETRIC_MODELS:
            frame = (f"the camera frame of the calibrated {self.model} model: z its optical axis (every ray meets "
                     "it), the pupil of the axis ray at the origin, x towards +u; poses map the target's frame into it")
        elif self.model in NONCENTRAL_CORNER_MODELS:  # no centre: the central start's frame (corners_noncentral)
            frame = (f"the camera frame of the {self.model} model: the frame of the central calibration it started "
                     "from (that model's centre at the origin, z its optical axis; an axial camera's axis is the z "
                     "axis); poses map the target's frame into it")
        else:
            frame = (f"the camera frame of the calibrated {self.model} model: its centre at the origin, axes as the "
                     "model's project() takes them (z its optical axis); poses map the target's frame into it")
        meta = {"image_size": list(self.image_size), "units": self.units, "chosen_model": self.model,
                "status": self.status}
        if generated_by is not None:
            meta["generated_by"] = generated_by
        # a mirrored target's pose is not a rotation (det -1): left out of the block, named here
        R = np.where(self.posed[:, None, None], self.cam_from_target.R, np.eye(3))
        proper = self.posed & (np.linalg.det(R) > 0)
        if (self.posed & ~proper).any():
            meta["mirrored_views"] = [n for n, m in zip(self.view_names, self.posed & ~proper) if m]
        save_calibration(path, self.camera, frame=frame, image_names=list(self.view_names),
                         cam_from_target=self.cam_from_target, posed=proper, units=self.units, metadata=meta)

    def report(self) -> dict:
        """A JSON-ready dict: candidates, per-view poses (rotation vector, t), residuals, warnings."""
        from ..geometry import so3_log

        views = []
        for j, name in enumerate(self.view_names):
            entry = {"name": name, "posed": bool(self.posed[j]), "camera_side": self.camera_side[j],
                     "rms_px": _num(self.view_rms_px[j]),
                     "errors_px": [_num(e) for e in self.view_errors_px[j]]}
            if self.posed[j]:
                entry["cam_from_target"] = {"rotvec": so3_log(self.cam_from_target.R[j]).tolist(),
                                            "t": self.cam_from_target.t[j].tolist()}
            views.append(entry)
        return {"status": self.status, "success": self.success, "diagnosis": self.diagnosis,
                "warnings": list(self.warnings), "model": self.model, "image_size": list(self.image_size),
                "units": self.units, "rms_px": _num(self.rms_px),
                "candidates": [{"model": c.model, "setting": c.setting, "label": c.label, "state": c.state,
                                "n_params": c.n_params, "train_rms_px": _num(c.train_rms_px),
                                "train_unscored": c.train_unscored, "train_scored_rms_px": _num(c.train_scored_rms_px),
                                "heldout_rms_px": _num(c.heldout_rms_px), "heldout_unscored": c.heldout_unscored,
                                "heldout_scored": c.heldout_scored, "heldout_total": c.heldout_total,
                                "heldout_rejected": c.heldout_rejected,
                                "heldout_scored_rms_px": _num(c.heldout_scored_rms_px),
                                "heldout_se_px": _num(c.heldout_se_px), "time_s": _num(c.time_s),
                                "chosen": c.chosen, "note": c.note} for c in self.candidates],
                "compared_views": list(self.compared_views), "views": views}


def _num(x: float):
    """A float for JSON: None (JSON null) for NaN and infinities alike, so that every JSON reader
    loads the report; which one it was, the report says beside it: a view not ``posed``, a
    candidate's ``state`` and ``note``, ``heldout_unscored`` > 0 (held-out corners it cannot
    project: an infinite held-out RMS)."""
    x = float(x)
    return x if math.isfinite(x) else None


# ------------------------------------------------------------------------------ input

def corner_views(corners, image_size=None, *, func: str = "calibrate_corners"):
    """Names, pixels, points and image size from a CornerSet or a list of views.

    A view is an object with ``pixels`` and ``points`` attributes (a ``CornerView``), a dict
    with those keys, or a pair ``(pixels, points)``.

    Returns:
        names (V,), pixels list of (N_j,2), points list of (N_j,3), (width, height), units,
        and whether the image size was guessed from the pixels.
    """
    units = getattr(corners, "units", "mm")
    views = getattr(corners, "views", corners)
    if image_size is None:
        image_size = getattr(corners, "image_size", None)
    if isinstance(views, (str, bytes)) or not hasattr(views, "__len__"):
        raise TypeError(f"{func}: corners must be a CornerSet or a list of views, got {type(corners).__name__}")
    names, pixels, points = [], [], []
    for j, v in enumerate(views):
        if isinstance(v, dict):
            q, X, name = v.get("pixels"), v.get("points"), v.get("name", f"view{j}")
        elif isinstance(v, (tuple, list)) and len(v) == 2:
            (q, X), name = v, f"view{j}"
        elif hasattr(v, "pixels") and hasattr(v, "points"):
            q, X, name = v.pixels, v.points, getattr(v, "name", f"view{j}")
        else:
            raise TypeError(f"{func}: corners[{j}] must be a CornerView, a dict or a (pixels, points) pair, "
                            f"got {type(v).__name__}")
        q = as_float_array(func, f"corners[{j}].pixels", q, (None, 2))
        X = as_float_array(func, f"corners[{j}].points", X, (None, 3))
        if len(q) != len(X):
            raise ValueError(f"{func}: corners[{j}] has {len(q)} pixels but {len(X)} points")
        names.append(str(name))
        pixels.append(q)
        points.append(X)
    guessed = image_size is None
    if guessed:
        if not pixels or not any(len(q) for q in pixels):
            raise ValueError(f"{func}: image_size is needed when no view has corners")
        allq = np.concatenate(pixels)
        image_size = (int(math.ceil(allq[:, 0].max())) + 1, int(math.ceil(allq[:, 1].max())) + 1)
    size = check_image_size(func, image_size)
    check_corner_views(func, names, pixels, points, size, distinct_views=True)
    return names, pixels, points, size, units, guessed


def _length_scale(points: list[NDArray[np.float64]]) -> float:
    """The target's size: median over views of the RMS distance of the points from their mean."""
    spreads = [np.sqrt(np.mean(np.sum((X - X.mean(0)) ** 2, axis=1))) for X in points if len(X) >= 2]
    spreads = [s for s in spreads if s > 0]
    return float(np.median(spreads)) if spreads else 1.0


def _is_planar(X: NDArray[np.float64]) -> bool:
    Xc = X - X.mean(0)
    s = np.linalg.svd(Xc, compute_uv=False)
    return bool(s[2] < 1e-6 * max(s[0], 1e-300))


# ------------------------------------------------------------------------------ starts

def _pose_views(camera, table: CornerTable, R0=None, t0=None, *, iterations: int = 30,
                loss: str = "squared", loss_scale_px: float = 2.0, linear: bool = True, tolerance: float = 1e-9):
    """Pose every view with intrinsics fixed: the linear pose from the camera's rays (and the
    given start poses where finite), each refined on pixel error; per view the lower RMS wins.

    Returns R (V,3,3), t (V,3) (NaN where no pose was found) and errors (M,) (inf there)."""
    V, b = table.n_views, table.bounds
    seeds = []
    d, ok = camera.unproject(table.pixels)
    Rl, tl = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    for j in range(V if linear or R0 is None else 0):
        heartbeat(lambda: f"  linear poses: view {j + 1} of {V}")
        s = slice(b[j], b[j + 1])
        sol = pose_from_rays(table.points[s], np.where(ok[s, None], d[s], np.nan))
        if sol is not None:
            Rl[j], tl[j] = sol
    if linear or R0 is None:
        seeds.append((Rl, tl))
    if R0 is not None:
        seeds.append((np.asarray(R0, float), np.asarray(t0, float)))
    R, t = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    errors = np.full(len(table.pixels), np.inf)
    best = np.full(V, np.inf)
    for Rs, ts in seeds:
        have = np.flatnonzero(np.all(np.isfinite(Rs.reshape(V, -1)), axis=1) & np.all(np.isfinite(ts), axis=1))
        if not have.size:
            continue
        sub = table.subset(have)
        res = adjust(camera, sub, Rs[have], ts[have], free_intrinsics=False, loss=loss,
                     loss_scale_px=loss_scale_px, max_iterations=iterations, tolerance=tolerance)
        rms = res.view_rms(sub)
        bs = sub.bounds
        for k, j in enumerate(have):
            score = rms[k] if np.isfinite(rms[k]) else np.inf
            if score < best[j] or (not np.isfinite(best[j]) and not np.isfinite(R[j, 0, 0])):
                best[j] = score
                R[j], t[j] = res.R[k], res.t[k]
                errors[b[j]:b[j + 1]] = res.errors_px[bs[k]:bs[k + 1]]
    return R, t, errors


def _index_ranges(indices) -> str:
    """Sorted indices as runs and strides: ``0-4, 10, 15, 20`` (a run of consecutive
    indices as ``a-b``; a stride of three or more as ``a, a+k, ..., b`` when it is long)."""
    idx = sorted(int(i) for i in indices)
    if len(idx) > 4 and len(set(np.diff(idx))) == 1:
        k = idx[1] - idx[0]
        return f"{idx[0]}-{idx[-1]}" if k == 1 else f"{idx[0]}, {idx[1]}, ..., {idx[-1]} (every {k}th)"
    return ", ".join(str(i) for i in idx)


def _compared_views(table: CornerTable) -> NDArray[np.int64]:
    """The views ``model="auto"`` compares its candidates on: all of them, or, above
    :data:`AUTO_COMPARE_CORNERS` corners, about that many corners' worth of views (at least
    :data:`AUTO_COMPARE_MIN_VIEWS`) evenly spread over the views' order (deterministic)."""
    V, total = table.n_views, len(table.pixels)
    if total <= AUTO_COMPARE_CORNERS or V <= AUTO_COMPARE_MIN_VIEWS:
        return np.arange(V)
    n = min(V, max(AUTO_COMPARE_MIN_VIEWS, math.ceil(V * AUTO_COMPARE_CORNERS / total)))
    return np.unique(np.round(np.linspace(0, V - 1, n)).astype(np.int64))


def _start_views(table: CornerTable) -> NDArray[np.int64]:
    """The views of the start: all of them, or every k-th of a set of more than
    :data:`START_MAX_CORNERS` corners (at least :data:`START_MIN_VIEWS` views)."""
    V, total = table.n_views, len(table.pixels)
    stride = max(1, min(math.ceil(total / START_MAX_CORNERS), V // START_MIN_VIEWS))
    return np.arange(0, V, stride)


def equidistant_start(table: CornerTable, width: int, height: int, views=None):
    """The focal-length sweep of an equidistant camera (see the module docstring).

    Returns (camera, R (V,3,3), t (V,3)) of the best focal length, the poses refined on a
    robust pixel error (NaN for views that could not be posed, and for views not in ``views``
    (default all): the sweep scores the views of most corners among those).
    """
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    rmax = math.hypot(width, height) / 2.0
    c = 0.01 * rmax  # robust scale of the sweep: 1 % of the half diagonal
    views = np.arange(table.n_views) if views is None else np.asarray(views)
    counts = np.diff(table.bounds)[views]
    few = table.subset(views[np.sort(np.argsort(-counts, kind="stable")[:SWEEP_VIEWS])])
    best = None
    for theta in SWEEP_HALF_FOV_RAD:
        f = rmax / theta
        cam = KannalaBrandt(width, height, f, f, cx, cy)
        _, _, e = _pose_views(cam, few, iterations=10, loss="huber", loss_scale_px=c)
        e = np.minimum(e, 1e3 * c)
        score = float(np.sum(np.where(e <= c, e * e, 2 * c * e - c * c)))
        if best is None or score < best[0]:
            best = (score, cam)
    R, t = np.full((table.n_views, 3, 3), np.nan), np.full((table.n_views, 3), np.nan)
    R[views], t[views], _ = _pose_views(best[1], table.subset(views), iterations=10, loss="huber", loss_scale_px=c)
    return best[1], R, t


def _start_for(name: str, kb: KannalaBrandt):
    """Start models of candidate ``name`` from the Kannala-Brandt fit (same centre and scale)."""
    w, h = kb.width, kb.height
    if name == "kannala-brandt":
        return [kb]
    if name == "kannala-brandt-axial":  # the central fit itself at e = 0, the joint adjustment frees e
        return [KannalaBrandtAxial(w, h, kb.fx, kb.fy, kb.cx, kb.cy, k=kb.k)]
    if name in ("opencv8", "opencv5"):
        return [PinholeBrown(w, h, kb.fx, kb.fy, kb.cx, kb.cy, dist=(0.0,) * int(name[-1]))]
    if name in ("unified", "unified-nodist"):
        # near the axis the unified model's focal length is (1 + xi) times the equidistant one
        return [UnifiedOmni(w, h, xi, (1 + xi) * kb.fx, (1 + xi) * kb.fy, kb.cx, kb.cy,
                            dist=(0.0,) * 4 if name == "unified" else ()) for xi in (0.5, 1.0, 2.0)]
    raise ValueError(f"calibrate_corners: unknown model {name!r}; known: {', '.join(CORNER_MODELS + AXIAL_PARAMETRIC_MODELS)}")


class _Truncated:
    """A parametric model whose parameters after the first ``n_free`` are held at 0: its
    ``params`` are the free ones (the interface :func:`~raycam.calib.corner_bundle.adjust`
    fits)."""

    def __init__(self, model, n_free: int):
        p = model.params.copy()
        p[n_free:] = 0.0
        self.model, self.n_free = model.with_params(p), n_free
        self.width, self.height = model.width, model.height

    @property
    def params(self):
        return self.model.params[:self.n_free]

    def with_params(self, params):
        return _Truncated(self.model.with_params(np.r_[params, self.model.params[self.n_free:]]), self.n_free)

    def project(self, points, *, return_jacobian: bool = False):
        out = self.model.project(points, return_jacobian=return_jacobian)
        return out if not return_jacobian else (*out[:3], out[3][:, :, :self.n_free])

    def unproject(self, pixels):
        return self.model.unproject(pixels)


def _spline_reference(base, table: CornerTable, keep: NDArray[np.bool_] | None = None):
    """The spline's start: the parametric fit ``base`` (an adjustment result on ``table``)
    reduced to its fewest leading parameters that fit as well (:data:`SPLINE_REFERENCE_QUANTILE`),
    on the rows ``keep`` of ``table`` (default all; the gross outliers left out, as the fit did).
    Returns (adjustment result, parameters kept)."""
    model = base.model
    P = len(model.params)
    n_core = sum(nm in CORE_PARAMS for nm in getattr(model, "param_names", ()))
    table, e_base = _rows(table, keep), base.errors_px if keep is None else base.errors_px[keep]
    ok = np.isfinite(e_base)
    rss = float(np.sum(e_base[ok] ** 2))
    dof = 2 * int(ok.sum()) - P - 6 * table.n_views
    if not 0 < n_core < P or dof <= 0 or rss <= 0:
        return base, P
    var = rss / dof
    for n in range(n_core, P):  # the fewest first
        if not np.any(model.params[n:]):  # held at 0 already
            return base, n
        res = adjust(_Truncated(model, n), table, base.R, base.t, loss="squared", max_iterations=START_ITERATIONS,
                     tolerance=FIT_TOLERANCE)
        e = res.errors_px
        if np.all(np.isfinite(e)) and (float(np.sum(e * e)) - rss) / var <= chi2_ppf(SPLINE_REFERENCE_QUANTILE, P - n):
            return replace(res, model=res.model.model), n
    return base, P


#: the spline's start samples its parametric model every SPLINE_START_STEP_PX pixels, on images of
#: more than SPLINE_START_PIXELS pixels at a step that keeps that many samples (the spline's few
#: knots need no more; measured on 4000 x 3000 at 4 px: 129 of the 141 s of model "auto",
#: benchmarks/bench_unseen.py, w-unseen). Up to 1280 x 1024 (every real set) the step is 4 px.
SPLINE_START_STEP_PX = 4.0
SPLINE_START_PIXELS = 1280 * 1024


def _spline_start(camera, pixels: NDArray[np.float64], knots: int, smoothness: float, cache: dict | None = None):
    """The central B-spline (:class:`raycam.models.spline.SplineCentral`) through a parametric
    fit's projection over the image region near the observed corners (within
    ``SPLINE_MARGIN`` of the image diagonal of one), ``knots`` intervals along the
    longer side of its stereographic domain, its prior of weight ``smoothness`` towards that fit. (Over the whole image of a fisheye the domain
    reaches directions far beyond the data and the knots become too coarse where it is.)
    ``cache``: a dict kept across the settings of one calibration (same camera and pixels),
    which holds the pixel mask and the camera's samples (they do not depend on the setting) and
    the fitted start of each knot count: the smoothness is only the model's prior weight (the
    control values, grid and support of :meth:`SplineCentral.fit` do not depend on it), so the
    settings of one knot count share one fit (the same start, half the fits)."""
    from scipy.spatial import cKDTree

    from ..models.spline import SplineCentral, image_grid, stereographic

    cache = {} if cache is None else cache
    w, h = camera.width, camera.height
    step = SPLINE_START_STEP_PX * max(1.0, math.sqrt(w * h / SPLINE_START_PIXELS))
    if "mask" not in cache:
        # the control values are fitted to the parametric start over every pixel whose direction
        # lies in the grid's domain, so that the prior's reference carries the parametric shape
        # where the corners are sparse (not the spline's continuation of it from near the corners)
        W, H, q = image_grid("calibrate_corners", camera, "unproject", step)
        # the pixels near a corner; from_camera reads the mask at these samples only
        iu, iv = q[:, 0].astype(int), q[:, 1].astype(int)
        mask = np.zeros((H, W), bool)
        mask[iv, iu] = cKDTree(pixels).query(np.c_[iu, iv].astype(float), k=1)[0] <= SPLINE_MARGIN * math.hypot(W, H)
        cache["mask"] = mask
        d, ok = camera.unproject(q)
        qs, okq, _ = stereographic(np.where(ok[:, None], d, 1.0), False)
        cache["samples"] = (W, H, q, d, ok & okq, qs)
    if ("knots", knots) not in cache:
        near = SplineCentral.from_camera(camera, knots, mask=cache["mask"], step=step)
        # the support counted in samples every SPLINE_START_STEP_PX pixels, whatever the step
        support = near.support * (step / SPLINE_START_STEP_PX) ** 2
        W, H, q, d, ok, qs = cache["samples"]
        keep = ok & near.grid.weights(qs)[3]
        cache["knots", knots] = SplineCentral.fit(q[keep], d[keep], W, H, grid=near.grid)._replace(support=support)
    return cache["knots", knots]._replace(smoothness=smoothness)


def _fit_model(starts, table: CornerTable, R, t, opts: CornerOptions, keep: NDArray[np.bool_] | None = None):
    """Intrinsics to the start's poses, then the joint adjustment (robust, then plain) on the
    rows ``keep`` of ``table``; default (None): every row, the plain pass on all but the gross
    outliers the robust pass leaves (:func:`gross_outliers`) unless ``opts.reject_outliers`` is
    False. Every corner's error from the result. (A known ``keep`` leaves the outliers out of
    the first passes too: measured, 150 views with 3 % of the corners shifted 5-50 px, they made
    opencv8's fit 4.9x slower, benchmarks/RESULTS.md "w-outl".)"""
    fitted = _rows(table, keep)
    best = None
    for m in starts:  # a few iterations from each start, then the best one continued
        res = adjust(m, fitted, R, t, free_poses=False, loss="squared",
                     max_iterations=START_ITERATIONS // 3 if len(starts) > 1 else START_ITERATIONS)
        if best is None or res.cost < best.cost:
            best = res
    if len(starts) > 1 and not best.converged:
        best = adjust(best.model, fitted, R, t, free_poses=False, loss="squared", max_iterations=START_ITERATIONS)
    res = adjust(best.model, fitted, R, t, loss="huber", loss_scale_px=opts.loss_scale_px,
                 max_iterations=START_ITERATIONS, tolerance=FIT_TOLERANCE)
    if keep is None:
        keep = ~gross_outliers(res.errors_px, table.pixels, table.view) if opts.reject_outliers else \
            np.ones(len(table.pixels), bool)
    return _plain_pass(res, table, keep, opts)


def _plain_pass(res, table: CornerTable, keep: NDArray[np.bool_], opts: CornerOptions):
    """The joint plain least-squares adjustment from the adjustment ``res`` on the rows ``keep``
    of ``table``; every corner's error from the result."""
    if keep.all():
        return adjust(res.model, table, res.R, res.t, loss="squared", max_iterations=opts.max_iterations,
                      tolerance=FIT_TOLERANCE)
    fit = adjust(res.model, _rows(table, keep), res.R, res.t, loss="squared", max_iterations=opts.max_iterations,
                 tolerance=FIT_TOLERANCE)
    return replace(fit, errors_px=_errors(fit.model, table, fit.R, fit.t))


def _rows(table: CornerTable, keep: NDArray[np.bool_] | None) -> CornerTable:
    """The corners ``keep`` of ``table`` (every view kept, perhaps empty); ``table`` itself
    when ``keep`` is None or keeps every corner."""
    if keep is None or keep.all():
        return table
    return CornerTable(table.pixels[keep], table.points[keep], table.view[keep], table.n_views)


def _heldout_fields(e: NDArray[np.float64], view: NDArray[np.int64], rejected: int = 0) -> dict:
    """The held-out fields of a :class:`CandidateScore` from its held-out errors ``e`` (M,)
    (inf: a corner it cannot project; NaN: not scored, e.g. one of the ``rejected`` gross
    outliers left out) of the corners of the views ``view`` (M,)."""
    return {"heldout_rms_px": _rms(e[~np.isnan(e)]), "heldout_unscored": int(np.count_nonzero(np.isinf(e))),
            "heldout_scored_rms_px": _rms(e[np.isfinite(e)]), "heldout_se_px": _rms_standard_error(e, view),
            "heldout_rejected": rejected}


def gross_outliers(errors_px: NDArray[np.float64], pixels: NDArray[np.float64],
                   view: NDArray[np.int64], max_share: float = GROSS_MAX_SHARE) -> NDArray[np.bool_]:
    """(M,) bool: the corners whose pixel error is a gross outlier: above the limit
    (:data:`GROSS_SIGMAS`) and above the median error of its :data:`GROSS_NEIGHBOURS` nearest
    corners (by pixel) in its view by that limit again, a jump (a model that does not fit
    errs smoothly across the image: neighbouring corners share its error); none where more
    than ``max_share`` of them would be. ``pixels`` (M,2) and ``view`` (M,) of the corners."""
    from scipy.spatial import cKDTree

    e = np.asarray(errors_px, float)
    fin = np.isfinite(e)
    out = np.zeros(len(e), bool)
    if not fin.any():
        return out
    sigma = float(np.median(e[fin])) / math.sqrt(2 * math.log(2))  # the Rayleigh median
    limit = max(GROSS_SIGMAS * sigma, GROSS_MIN_PX)
    with np.errstate(invalid="ignore"):
        high = np.flatnonzero(fin & (e > limit))
    if len(high) > max_share * fin.sum():
        return out
    for j in np.unique(view[high]):
        rows = np.flatnonzero((view == j) & fin)
        k = min(GROSS_NEIGHBOURS + 1, len(rows))
        if k < 2:
            continue
        mine = high[view[high] == j]
        nb = rows[cKDTree(pixels[rows]).query(pixels[mine], k=k)[1][:, 1:]]  # the first is the corner itself
        out[mine] = e[mine] > np.median(e[nb], axis=1) + limit
    return out


def readmitted(gross: NDArray[np.bool_], model, table: CornerTable, R0, t0, loss_scale_px: float) -> NDArray[np.bool_]:
    """(M,) bool: the corners of ``gross`` (the start fit's gross outliers among the M corners of
    ``table``) that ``model`` fits: every view re-posed with its intrinsics fixed (Huber, from the
    poses R0 (V,3,3), t0 (V,3) and the linear ones, as the start's screen), projectable and no gross
    outlier by the same rule (:func:`gross_outliers`; its share limit aside: only the start's
    few corners are judged again)."""
    _, _, e = _pose_views(model, table, R0, t0, loss="huber", loss_scale_px=loss_scale_px)
    return gross & np.isfinite(e) & ~gross_outliers(e, table.pixels, table.view, max_share=1.0)


def _cross_validate(fit, table: CornerTable, fold_of: NDArray[np.int64], opts: CornerOptions,
                    fold_iterations: int | None = None, fold_fits: dict | None = None,
                    keep: NDArray[np.bool_] | None = None, warm: dict | None = None):
    """Held-out errors (M,) of the fitted model, view j held out in fold ``fold_of[j]``
    (warm-started from the fit on all views; each fold re-adjusted on its training views, at
    most ``fold_iterations`` iterations (default ``opts.max_iterations``), then the held-out
    views posed with those intrinsics fixed). ``fold_fits``: filled with fold -> (its training
    views, their adjustment), the start of the per-pixel candidate's folds. ``keep``: the rows
    adjusted and posed on (default all); the others' held-out errors are NaN (not scored).
    ``warm``: a ``fold_fits`` of the same folds, each fold's adjustment started from its own there
    (the same candidate on nearly the same corners) instead of the fit on all views."""
    train_iterations = opts.max_iterations if fold_iterations is None else min(fold_iterations, opts.max_iterations)
    V = table.n_views
    errors = np.full(len(table.pixels), np.inf)
    some = _rows(table, keep)
    table_row = np.arange(len(table.pixels)) if keep is None else np.flatnonzero(keep)  # of each row of some
    for k in np.unique(fold_of):
        test = [j for j in range(V) if fold_of[j] == k]
        train = [j for j in range(V) if fold_of[j] != k]
        m0, R0, t0 = (fit.model, fit.R[train], fit.t[train]) if warm is None else \
            (warm[int(k)][1].model, warm[int(k)][1].R, warm[int(k)][1].t)
        res = adjust(m0, some.subset(train), R0, t0, loss="squared", max_iterations=train_iterations,
                     tolerance=FOLD_TOLERANCE)
        if fold_fits is not None:
            fold_fits[int(k)] = (train, res)
        _, _, e = _pose_views(res.model, some.subset(test), fit.R[test], fit.t[test], iterations=opts.max_iterations,
                              linear=False, tolerance=FOLD_TOLERANCE)
        errors[table_row[np.isin(some.view, test)]] = e  # subset keeps the rows' order (views ascending)
    if keep is not None:
        errors[~keep] = np.nan
    return errors


def _errors(model, table: CornerTable, R, t) -> NDArray[np.float64]:
    """(M,) pixel error of every corner of ``table`` at these poses (inf where not projectable)."""
    return adjust(model, table, R, t, free_intrinsics=False, free_poses=False, max_iterations=0).errors_px


def _rms(e: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(e * e))) if e.size else float("nan")


def _rms_standard_error(e: NDArray[np.float64], view: NDArray[np.int64],
                        reference: NDArray[np.float64] | None = None) -> float:
    """Standard error of the RMS of the finite errors ``e``, the views being the sampled units:
    the weighted spread of the per-view mean squared errors (delta method for the root). With
    ``reference`` (errors of the same corners under another model): the standard error of
    ``RMS(e) - RMS(reference)``, paired over the views (the spread of their per-view differences
    of mean squared error, divided by ``RMS(e) + RMS(reference)``), on the corners finite in both."""
    ok = np.isfinite(e) if reference is None else np.isfinite(e) & np.isfinite(reference)
    views, inv = np.unique(view[ok], return_inverse=True)
    if len(views) < 2:
        return float("nan")
    n = np.bincount(inv).astype(float)
    sq = e[ok] ** 2 if reference is None else e[ok] ** 2 - reference[ok] ** 2
    mse = np.bincount(inv, weights=sq) / n
    w = n / n.sum()
    mean = float(w @ mse)
    var = len(views) / (len(views) - 1) * float(np.sum(w * w * (mse - mean) ** 2))
    scale = 2 * np.sqrt(mean) if reference is None else _rms(e[ok]) + _rms(reference[ok])
    return float(np.sqrt(var) / scale) if scale > 0 else 0.0


# ------------------------------------------------------------------------------ entry

@single_blas_thread()  # its adjustments' small factorisations: one BLAS thread, set once (raycam._threads)
def calibrate_corners(corners, image_size=None, *, model: str = "auto",
                      options: CornerOptions | None = None, progress=None) -> CornerCalibration:
    """Calibrate a central camera from target corners (see the module docstring).

    Args:
        corners: a ``CornerSet`` (its ``image_size`` and ``units`` are used), or a list of
            views: ``CornerView`` objects, dicts with ``pixels`` (N,2) and ``points`` (N,3)
            (and optionally ``name``), or ``(pixels, points)`` pairs. Pixels have (0, 0) at the
            centre of the top-left pixel; points are in the target frame (planar or 3D).
        image_size: (width, height); default the CornerSet's, else guessed from the pixels
            (warning ``IMAGE_SIZE_GUESSED``).
        model: ``"auto"`` (cross-validated choice among ``options.candidates``) or one of
            :data:`CORNER_MODELS`, or of :data:`NONCENTRAL_CORNER_MODELS` (an axial or
            non-central spline started from the central spline calibration, with the
            defaults of :class:`~raycam.calib.corners_noncentral.NoncentralOptions`), or of
            :data:`AXIAL_PARAMETRIC_MODELS` (fitted as the central models are, from the
            Kannala-Brandt fit with the pupil fixed, e = 0, then every parameter free; its
            pupil ``e`` in the input's length unit).
        options: :class:`CornerOptions`.
        progress: None, or a function of one str called with a line per stage (the start,
            each candidate's fit and folds, the non-central and per-pixel screens) and one at
            least every 10 s inside a long adjustment (``raycam calibrate`` prints them).

    Returns:
        A :class:`CornerCalibration`; a failure (too few corners, no model fits, a collapsed
        pose) has ``success`` False and a named ``status``, never an exception.

    Raises:
        TypeError, ValueError: malformed input (named by argument).
    """
    fn = "calibrate_corners"
    if progress is not None:
        with report_to(progress):
            return calibrate_corners(corners, image_size, model=model, options=options)
    opts = check_options_type(fn, options, CornerOptions)
    check_choice(fn, "model", model, ("auto",) + CORNER_MODELS + AXIAL_PARAMETRIC_MODELS + NONCENTRAL_CORNER_MODELS)
    if model in NONCENTRAL_CORNER_MODELS:
        from .corners_noncentral import NoncentralOptions, calibrate_corners_noncentral

        return calibrate_corners_noncentral(corners, image_size, model=model, options=NoncentralOptions(central=opts))
    names, pixels, points, (w, h), units, guessed = corner_views(corners, image_size, func=fn)
    V = len(names)
    warn: list[str] = ["IMAGE_SIZE_GUESSED"] if guessed else []
    notes: list[str] = []
    central = tuple(m for m in opts.candidates if m in CORNER_MODELS)
    axial_parametric = tuple(m for m in opts.candidates if m in AXIAL_PARAMETRIC_MODELS) if model == "auto" else ()
    candidates = central + axial_parametric if model == "auto" else (model,)
    if model == "spline":  # a spline starts from the best parametric candidate
        candidates = central if "spline" in central else central + ("spline",)
    extra = tuple(m for m in opts.candidates if m not in CORNER_MODELS + AXIAL_PARAMETRIC_MODELS) \
        if model == "auto" else ()
    # the candidates not requested (left out of the options) are listed too, with that reason
    skipped = tuple(m for m in AUTO_MODELS if m not in opts.candidates and m not in CORNER_MODELS) \
        if model == "auto" else ()
    usable = [j for j in range(V) if len(pixels[j]) >= MIN_VIEW_CORNERS]
    planar_views = [j for j in usable if _is_planar(points[j])]
    n_corners = sum(len(pixels[j]) for j in usable)
    n_min_params = min(len(_start_for(m, KannalaBrandt(w, h, 1.0, 1.0, 0.0, 0.0))[0].params)
                       for m in candidates if m != "spline") if set(candidates) - {"spline"} else 8
    need_views = 1 if len(planar_views) < len(usable) else 2
    if len(usable) < need_views or 2 * n_corners < 2 * (n_min_params + 6 * len(usable)):
        return _failed(names, (w, h), units, "TOO_SPARSE", (
            f"{len(usable)} view(s) with >= {MIN_VIEW_CORNERS} corners, {n_corners} corners in all: a central "
            f"model of {n_min_params} parameters plus 6 per view needs at least {need_views} view(s) and twice as "
            f"many corner coordinates as unknowns"), warn)
    scale = _length_scale([points[j] for j in usable])
    mirrored = False
    table = CornerTable.from_views([pixels[j] for j in usable], [points[j] / scale for j in usable])
    start = _start_views(table)
    report(f"start: equidistant focal-length sweep on {min(SWEEP_VIEWS, len(usable))} views, then "
           f"{'all ' + str(len(usable)) if len(start) == len(usable) else f'{len(start)} of {len(usable)}'} views "
           f"posed ({int(np.sum(np.diff(table.bounds)[start]))} corners)")
    kb0, R, t = equidistant_start(table, w, h, start)
    if len(planar_views) < len(usable) and _count_posed(R) < len(start) / 2:
        # a 3D target whose points the rays see mirrored (a left-handed target frame)
        flip = np.array([1.0, -1.0, 1.0])
        table_m = CornerTable(table.pixels, table.points * flip, table.view, table.n_views)
        kb_m, R_m, t_m = equidistant_start(table_m, w, h, start)
        if _count_posed(R_m) > _count_posed(R):
            table, kb0, R, t, mirrored = table_m, kb_m, R_m, t_m, True
            warn.append("TARGET_MIRRORED")
            notes.append("the 3D target's points fit only mirrored (x, -y, z): its frame is left-handed; the poses "
                         "are of the mirrored target")
    have = np.flatnonzero(np.isfinite(R[:, 0, 0]))
    # the Kannala-Brandt fit is the start of every candidate; views posed after it are re-posed
    sub = table.subset(have)
    report(f"start: Kannala-Brandt fit on {len(have)} posed views")
    kb = _fit_model(_start_for("kannala-brandt", kb0), sub, R[have], t[have], opts)
    Rk, tk = np.full_like(R, np.nan), np.full_like(t, np.nan)
    Rk[have], tk[have] = kb.R, kb.t
    Rk, tk, e_kb = _pose_views(kb.model, table, Rk, tk, loss="huber", loss_scale_px=opts.loss_scale_px)
    have = np.flatnonzero(np.isfinite(Rk[:, 0, 0]))
    sub = table.subset(have)
    # the gross outliers of the start (every candidate's start): left out of every candidate's
    # final pass, of its folds' adjustments and of its held-out scores (NaN there)
    gross = gross_outliers(e_kb[np.isin(table.view, have)], sub.pixels, sub.view)
    clean = ~gross if opts.reject_outliers else np.ones(len(sub.pixels), bool)
    # model="auto" on a large set compares its candidates on a spread subset of the posed views
    # (their positions cmp in have), then fits the chosen one on all of them (AUTO_COMPARE_CORNERS)
    cmp = _compared_views(sub) if model == "auto" else np.arange(len(have))
    whole = len(cmp) == len(have)
    csub, Rc, tc = (sub, Rk[have], tk[have]) if whole else (sub.subset(cmp), Rk[have[cmp]], tk[have[cmp]])
    rows_c = np.flatnonzero(np.isin(sub.view, cmp))  # csub's rows in sub (cmp ascending)
    clean_c = clean[rows_c]  # the compared corners' outlier mask (csub's rows)
    compared = () if whole else tuple(names[usable[have[i]]] for i in cmp)
    if not whole:
        report(f"auto: comparing the candidates on {len(cmp)} of the {len(have)} posed views "
               f"({len(csub.pixels)} of {len(sub.pixels)} corners), spread over the set")
        notes.append(f"the candidates were compared on {len(cmp)} of the {len(have)} posed views ({len(csub.pixels)} "
                     f"of {len(sub.pixels)} corners, more than {AUTO_COMPARE_CORNERS}: input views "
                     f"{_index_ranges([usable[have[i]] for i in cmp])}, the result's compared_views), the chosen "
                     f"model then fitted on every posed view")
        compared_note = notes[-1]
    folds = min(opts.folds, len(cmp))
    fold_of = np.arange(len(cmp)) % max(folds, 1)
    fits, scores, heldout, fold_fits = {}, [], {}, {}  # heldout: label -> held-out error per corner
    base_label = None  # the parametric candidate the spline starts from, and is anchored to
    # parametric candidates first: the spline starts from the best of them
    jobs = [(m, "") for m in candidates if m != "spline"]
    if "spline" in candidates:
        flexible = f"knots={max(SPLINE_KNOTS)} smoothness={min(SPLINE_SMOOTHNESS):g}"  # fitted last, if at all
        jobs += [("spline", g) for g in _SPLINE_GRID if g != flexible] + [("spline", flexible)]
    deferred = []  # the spline settings left out (SPLINE_SKIP_TURNED)

    def scored(name, setting, fit, t_start, warm=None):
        """The candidate's adjustment ``fit`` on the compared corners but the gross outliers
        (``clean_c``), cross-validated (into fits, fold_fits and heldout by its label; its folds
        started from ``warm``'s, :func:`_cross_validate`); its :class:`CandidateScore`
        (``t_start``: the clock when its work began)."""
        label = CandidateScore(name, 0, 0.0, 0.0, 0, setting=setting).label
        fits[label] = fit
        fin = np.isfinite(fit.errors_px)  # False: corners it cannot project (beyond 90 deg for a pinhole)
        if folds >= 2:
            report(f"{label}: training RMS {_rms(fit.errors_px[fin]):.4g} px"
                   f"{'' if fin.all() else f' ({np.count_nonzero(~fin)} corners unprojectable)'}; cross-validating "
                   f"({folds} folds)")
        # one posed view (a 3D target) leaves nothing to hold out: selection by training error
        fold_fits[label] = {}
        e_cv = heldout[label] = _cross_validate(fit, csub, fold_of, opts, FOLD_ITERATIONS, fold_fits[label],
                                                clean_c, warm) if folds >= 2 else np.full(len(csub.pixels), np.nan)
        held = _heldout_fields(e_cv, csub.view, int(np.count_nonzero(~clean_c)) if folds >= 2 else 0)
        return CandidateScore(name, len(fit.model.params), _rms(fit.errors_px), setting=setting,
                              heldout_total=len(csub.pixels) if folds >= 2 else 0,
                              time_s=time.perf_counter() - t_start, train_unscored=int(np.count_nonzero(~fin)),
                              train_scored_rms_px=_rms(fit.errors_px[fin]), **held)

    start_cache: dict = {}  # the spline start's samples, shared by its settings
    for name, setting in jobs:
        t_start = time.perf_counter()
        if name == "spline":
            if not scores:
                notes.append("spline: no parametric fit to start from")
                break
            turned = _spline_turned(scores) if SPLINE_SKIP_TURNED and setting == flexible else ""
            if turned:
                deferred.append(CandidateScore(name, 0, float("nan"), float("nan"), 0, setting=setting,
                                               heldout_total=len(csub.pixels), state="screened", note=turned))
                continue
            if base_label is None:
                base_label = _select([sc for sc in scores if sc.model in CORNER_MODELS], opts.parsimony)
                report(f"spline: starting from {base_label} (its reduced reference, the start's samples)")
                base, kept = _spline_reference(fits[base_label], csub, clean_c)
                notes.append(f"spline: started from {base_label} with its first {kept} of "
                             f"{len(fits[base_label].model.params)} parameters")
            knots, smooth = _setting_values(setting)
            starts, R0, t0 = [_spline_start(base.model, csub.pixels, knots, smooth, start_cache)], base.R, base.t
        else:
            # every candidate, Kannala-Brandt too, starts from the start fit and the views re-posed
            # with it (measured: refitting Kannala-Brandt from there lowered mei_para's held-out RMS
            # from 3.4 to 0.42 px, the first fit having stopped in a poor minimum)
            starts, R0, t0 = _start_for(name, kb.model), Rc, tc
        label = CandidateScore(name, 0, 0.0, 0.0, 0, setting=setting).label
        n_par = len(starts[0].params)
        if 2 * len(csub.pixels) < 2 * (n_par + 6 * len(cmp)):
            notes.append(f"{label}: too few corners for its {n_par} parameters")
            continue
        report(f"{label}: fitting {n_par} parameters and {len(cmp)} poses ({len(csub.pixels)} corners)")
        scores.append(scored(name, setting, _fit_model(starts, csub, R0, t0, opts, clean_c), t_start))
    if not scores:
        return _failed(names, (w, h), units, "TOO_SPARSE", "; ".join(notes), warn)
    # a corner the start flagged is a gross outlier only if the candidate that predicts best, fitted
    # without it, does not fit it either (GROSS_SIGMAS); where some are kept, every candidate is fitted
    # and scored again, from its own fit, on the corners kept (each compared on the same corners)
    judge = _select(scores, 0.0)
    back = readmitted(gross, fits[judge].model, sub, Rk[have], tk[have], opts.loss_scale_px) if gross.any() \
        else np.zeros_like(gross)
    readmit_note = ""  # also in a non-central winner's diagnosis (built from its own notes)
    if back.any():
        gross = gross & ~back
        readmit_note = (f"{np.count_nonzero(back)} corner(s) the start flagged as gross outliers fit {judge} (the "
                        f"lowest held-out RMS): kept" + (", every candidate fitted again with them"
                                                         if opts.reject_outliers else ""))
        notes.append(readmit_note)
    if back.any() and opts.reject_outliers:
        clean = ~gross
        clean_c = clean[rows_c]
        report(f"{np.count_nonzero(back)} corner(s) the start flagged fit {judge}: every candidate fitted again "
               f"with them")
        for k, sc in enumerate(scores):  # its plain pass and folds again, each from its own (robust passes done)
            scores[k] = scored(sc.model, sc.setting, _plain_pass(fits[sc.label], csub, clean_c, opts),
                               time.perf_counter() - sc.time_s, fold_fits[sc.label] or None)
    if model == "auto":  # among the central models (an axial parametric one must be clearly better: below)
        chosen = _select([sc for sc in scores if sc.model in CORNER_MODELS] or scores, opts.parsimony)
    else:  # the forced model; among the spline's settings by the one-standard-error rule below
        chosen = _select([sc for sc in scores if sc.model == model] or scores, opts.parsimony)
    spline_best, margin = None, {}  # the spline's lowest held-out setting (when the spline is chosen), its margins
    if opts.spline_rule == "one-standard-error" and next(sc for sc in scores if sc.label == chosen).model == "spline":
        chosen, spline_best, margin = _one_standard_error([sc for sc in scores if sc.model == "spline"], heldout,
                                                          csub.view)
        notes.append(_one_standard_error_note(scores, chosen, spline_best, margin))
    best = next(sc for sc in scores if sc.label == chosen)
    # do the views determine f? Profiled on the parametric fit with the fewest parameters within
    # PROFILE_PARSIMONY of the best parametric held-out RMS (focal_profile's docstring), else the best;
    # then on the chosen model too (a spline: the parametric model it starts from), the weaker verdict kept
    focal = None
    if len(planar_views) == len(usable):
        par = [sc for sc in scores if sc.model != "spline" and (model != "auto" or sc.model in CORNER_MODELS)]

        def profile(of):
            # the profile of the corners the fit adjusted
            prof = focal_profile(replace(fits[of], errors_px=fits[of].errors_px[clean_c]), _rows(csub, clean_c))
            return prof if prof is None else replace(prof, model=next(sc.model for sc in par if sc.label == of))

        for label in dict.fromkeys(_select(par, p) for p in (PROFILE_PARSIMONY, 0.0)) if par else ():
            focal = profile(label)
            if focal is not None:
                break
        own = base_label if best.model == "spline" else chosen
        if focal is not None and own in fits and own != label and focal.determined and \
                focal.relative_sd > OTHER_PROFILE_SD:  # else that profile is taken to be determined too
            mine = profile(own)
            focal = focal if mine is None else weaker(mine, focal)
    done = _ResultViews(sub, have, usable, names, pixels, points, (w, h), units, scale, mirrored, focal,
                        (gross, opts.reject_outliers))
    # the compared views' result (the non-central splines' start and screens): every posed view, or the
    # subset, the other posed views left out on purpose (its compared_views names the subset)
    done_cmp = done if whole else done._replace(
        sub=csub, have=have[cmp], rejected=(gross[rows_c], opts.reject_outliers),
        omitted=frozenset(int(usable[have[i]]) for i in np.setdiff1d(np.arange(len(have)), cmp)))
    anchored: dict = {}  # a spline's anchored fit by label, computed once

    def spline_calibration(fit=None, on=done_cmp, anchor=anchored):
        """model="spline"'s result from these fits (the non-central splines' start); ``fit``:
        the chosen setting's fit on the views of ``on`` instead of that on the compared views."""
        label = _select([sc for sc in scores if sc.model == "spline" and sc.state == "scored"], opts.parsimony)
        return _finish(fits[label] if fit is None else fit, _with_notes(tuple(scores), label), base_label, on,
                       list(warn), list(notes), anchor, determinacy=False)

    def spline_fold_starts():
        """fold -> the chosen central spline setting's fit on that fold's training views (an
        :class:`~raycam.calib.corners_noncentral.AxialStart`: camera, poses over the input's
        views, NaN elsewhere, input units), in the frame :func:`spline_calibration` anchored
        (its rotation, a gauge of a central camera): the non-central splines' folds start from
        them (after spline_calibration())."""
        label = _select([sc for sc in scores if sc.model == "spline" and sc.state == "scored"], opts.parsimony)
        R_g = anchored[label][0].R[0] @ fits[label].R[0].T if label in anchored else np.eye(3)
        return {k: _as_start(replace(res, model=res.model.rotated(R_g), R=R_g @ res.R, t=res.t @ R_g.T),
                             views_c[train], V, scale) for k, (train, res) in fold_fits[label].items()}

    def fitted_on_all(label):
        """The central candidate ``label`` fitted on every posed view (the comparison having run
        on a subset): from its fit there (a spline: from its parametric start, over every corner),
        every view re-posed with it, then the joint adjustment of :func:`_fit_model`."""
        sc = next(sc for sc in scores if sc.label == label)
        report(f"{label}: fitting on all {len(have)} posed views ({len(sub.pixels)} corners)")
        start = base.model if sc.model == "spline" else fits[label].model
        R, t, _ = _pose_views(start, sub, Rk[have], tk[have], linear=False, iterations=10)
        lost = ~np.isfinite(R[:, 0, 0])
        R[lost], t[lost] = Rk[have][lost], tk[have][lost]
        if sc.model == "spline":
            start = _spline_start(start, sub.pixels, *_setting_values(sc.setting))
        return _fit_model([start], sub, R, t, opts, clean)

    if not whole and PER_PIXEL_MODEL in extra:
        extra = tuple(m for m in extra if m != PER_PIXEL_MODEL)
        skipped += (PER_PIXEL_MODEL,)
    loose = focal is not None and (not focal.determined or focal.better or focal.weak)
    # the non-central splines' start: a clearly better axial parametric fit (its folds' own fits), else the central
    views_c = np.asarray(usable)[have[cmp]]  # the input's view of each compared view
    ax_start = None if loose or not extra else _axial_start(scores, best, fits, fold_fits, heldout, csub, views_c,
                                                            V, scale)
    if extra:
        report(f"{', '.join(extra)}: screening against {chosen}")
    others, (winner, gain), per_pixel = _extra_candidates(
        extra, corners, image_size, fits[chosen], best, csub, fold_of, opts,
        spline_calibration if any(sc.model == "spline" for sc in scores) else None, fold_fits[chosen],
        heldout[chosen], views_c, clean_c, ax_start, spline_fold_starts)
    if per_pixel is not None and winner is None:  # the per-pixel model predicts held-out corners best
        chosen = next(sc.label for sc in others if sc.model == PER_PIXEL_MODEL)
    axial_won = ""  # an axial parametric candidate clearly better than the central choice and the splines
    for k, sc in enumerate(scores):
        if sc.model not in axial_parametric or sc.state != "scored":
            continue
        if loose:
            # a pupil moving along the axis trades with f and the boards' distances: where the views
            # leave f loose (boards shifted, never tilted) they cannot tell a moving pupil either
            scores[k] = replace(sc, note=f"not applicable: the views do not determine the focal length well "
                                         f"({focal.sentence()}), so they cannot determine a moving pupil")
            continue
        g = _paired_gain(heldout[sc.label], csub.view, heldout[best.label], csub.view)
        clear = _clearly_better(sc, best, g) and g.gain >= AXIAL_PARAMETRIC_MIN_GAIN_PX
        rival = winner.candidates[-1] if winner is not None else \
            next(o for o in others if o.model == PER_PIXEL_MODEL) if per_pixel is not None else None
        if clear and rival is not None and rival.heldout_rms_px <= sc.heldout_rms_px:
            scores[k] = replace(sc, note=f"clearly better than {best.label} ({_gain_text(g, best.label)}), but "
                                         f"{rival.label} has the lower held-out RMS ({sc.heldout_rms_px:.4g} vs "
                                         f"{rival.heldout_rms_px:.4g} px)")
        elif clear:
            axial_won, gain = sc.label, _gain_text(g, best.label)
        elif _clearly_better(sc, best, g):  # by a gain no detector resolves
            scores[k] = replace(sc, note=f"not chosen: its gain over {best.label} ({_gain_text(g, best.label)}) is "
                                         f"below {AXIAL_PARAMETRIC_MIN_GAIN_PX:g} px")
        else:
            scores[k] = replace(sc, note=_not_clearly_better_note(sc, best, g))
    if axial_won:  # it replaces the central choice and any non-central spline or per-pixel model
        others = tuple(replace(o, note=f"{o.note}, but {axial_won} has the lower held-out RMS")
                       if o.note.startswith("clearly better") else o for o in others)
        winner, per_pixel = None, None
        notes.append(f"{axial_won} chosen: clearly better than {best.label} ({gain})")
    others += tuple(CandidateScore(m, 0, float("nan"), float("nan"), 0, state="not requested",
                                   note="not requested: not in CornerOptions.candidates") if m not in opts.candidates
                    else CandidateScore(m, 0, float("nan"), float("nan"), 0, state="not applicable", note=(
                        f"not applicable: auto compared the candidates on a subset of the views (more than "
                        f"{AUTO_COMPARE_CORNERS} corners), and the per-pixel model is not refitted on all views"))
                    for m in skipped)
    scores = _with_notes(_grid_order(tuple(scores) + tuple(deferred)) + others, chosen, spline_best,
                         margin if spline_best else None)
    if axial_won:  # it replaces the choice, whose note says why
        scores = tuple(replace(sc, chosen=sc.label == axial_won, note="" if sc.label == axial_won else
                               f"{axial_won} predicts clearly better ({gain})" if sc.label == chosen else sc.note)
                       for sc in scores)
        chosen = axial_won
    spline_on_all = None  # the central spline fitted on every posed view (a subset's non-central winner's start)
    # the winner's label among the scores: its fit's on the compared views (a refit on every view is not
    # cross-validated, so its setting lacks the weights' held-out RMS)
    won = winner.candidates[-1].label if winner is not None else ""
    if winner is not None and not whole:  # fitted on every posed view, from the central spline fitted there
        from .corners_noncentral import calibrate_corners_noncentral

        label = _select([sc for sc in scores if sc.model == "spline" and sc.state == "scored"], opts.parsimony)
        spline_on_all = label, fitted_on_all(label)
        cen = spline_calibration(spline_on_all[1], done, {})
        report(f"{winner.model}: fitting on all {len(have)} posed views ({len(sub.pixels)} corners)")
        # at the prior weight of its fit on the compared views (from the axial start: the one their
        # folds chose; the axial parametric model fitted on every posed view there)
        nco = replace(_noncentral_options(replace(opts, candidates=tuple(m for m in opts.candidates
                                                                         if m in CORNER_MODELS)), ax_start is not None),
                      heldout=False, smoothness_grid=None, smoothness=winner.candidates[-1].smoothness)
        refit = calibrate_corners_noncentral(corners, image_size, model=winner.model, options=nco,
                                             central_calibration=cen)
        if refit.success and refit.candidates and refit.candidates[-1].model == winner.model:
            winner = refit
        else:  # the central model stays: its fit on every view below
            why = (f"{won} predicted clearly better on the compared views ({gain}), but its fit on all {len(have)} "
                   f"posed views failed ({refit.status}: {refit.diagnosis}), so {chosen} is returned")
            warn.append("NONCENTRAL_REFIT_FAILED")
            notes.append(why)
            scores = tuple(replace(sc, note=why) if sc.label == won else sc for sc in scores)
            winner = None
    if winner is not None:  # a non-central spline predicts clearly better than the chosen central model
        scores = tuple(replace(sc, chosen=sc.label == won, note="" if sc.label == won else
                               f"{won} predicts clearly better ({gain})" if sc.label == chosen else sc.note)
                       for sc in scores)
        rest = winner.diagnosis.removeprefix(f"model {winner.model} chosen by cross-validated held-out error; ")
        return replace(winner, candidates=scores, compared_views=compared,
                       diagnosis=f"model {won} chosen by cross-validated held-out error, "
                       f"clearly better than {best.label if ax_start is None else ax_start[2].label} ({gain}); " +
                       ("" if whole else compared_note + "; ") +
                       (readmit_note + "; " if readmit_note else "") + rest)
    if per_pixel is not None:
        notes.append(f"the per-pixel camera's frame has the centre and axes of {best.label} (its start)")
    if per_pixel is not None:
        final = per_pixel
    elif whole:
        final = fits[chosen]
    else:
        final = spline_on_all[1] if spline_on_all and spline_on_all[0] == chosen else fitted_on_all(chosen)
    if hasattr(final.model, "scaled_lengths"):  # an axial model's pupil, in the input's length unit
        final = replace(final, model=final.model.scaled_lengths(scale))
    cal = _finish(final, scores, base_label, done, warn, notes, anchored if whole else {})
    return replace(cal, compared_views=compared) if compared else cal


def _finish(fit, scores, base_label, done, warn: list, notes: list, anchored: dict, *,
            determinacy: bool = True) -> CornerCalibration:
    """The :class:`CornerCalibration` of the chosen candidate of ``scores`` (its adjustment
    ``fit``): warnings, a spline's frame anchored to ``base_label``'s family, the result over all
    views (``done``: the table and views of :func:`calibrate_corners`). Appends to ``warn`` and
    ``notes``; ``anchored`` keeps the anchored fits by label (:func:`anchor_frame` once each);
    ``determinacy``: as :func:`_result`'s."""
    sc = next(sc for sc in scores if sc.chosen)
    if sc.heldout_unscored:
        warn.append("HELDOUT_UNPROJECTABLE")
        notes.append(f"{sc.label} (the best candidate) cannot project some held-out corners: it does not cover the "
                     f"whole image")
    if hasattr(fit.model, "rotated"):  # a spline: its frame anchored to the parametric model
        angle = float("nan")
        if base_label is not None:
            if sc.label not in anchored:
                anchored[sc.label] = anchor_frame(fit, FIT_FAMILY[base_label])
            fit, angle = anchored[sc.label]
        notes.append(f"the spline's camera frame has the axes of its best-fitting {FIT_FAMILY.get(base_label)} model "
                     f"({angle:.3g} deg from the adjustment's frame)" if np.isfinite(angle) else
                     "the spline's camera frame is the adjustment's: no parametric model could be fitted to anchor it")
    return _result(fit, done, warn, notes, scores, sc.model, determinacy=determinacy)


def anchor_frame(fit, family: str):
    """Re-express a fitted :class:`~raycam.models.spline.SplineCentral` and its poses in the
    frame of its best-fitting parametric model ``family`` (a name of
    :data:`raycam.models.fit.FIT_MODELS`): centre at the origin, z that model's optical axis, x
    towards +u.

    The bundle adjustment leaves the spline's rotation free (a gauge: rotating the frame and
    every pose together changes no pixel). The parametric model and its rotation
    ``model_from_spline`` are fitted to the spline's rays over its supported region
    (:func:`raycam.models.fit.fit_parametric` with ``fit_rotation``, the samples of
    :func:`raycam.io.export.camera_samples`, as an export does), and the camera becomes
    ``camera.rotated(R)``, every pose ``R @ cam_from_target``: the pixels of every corner
    are unchanged (to rounding) and an export needs no rotation.

    Args:
        fit: an adjustment result (``model``, ``R``, ``t``: poses ``cam_from_target``).
        family: the parametric model whose axes the frame takes.

    Returns:
        (the result in the new frame, the rotation's angle in degrees); the result unchanged
        (angle NaN) when the parametric fit fails.
    """
    from ..geometry import so3_log
    from ..io.export import camera_samples
    from ..models.fit import fit_parametric

    cam = fit.model
    q, d, _ = camera_samples(cam)
    try:
        par = fit_parametric(q, d, family, cam.width, cam.height, fit_rotation=True)
    except ValueError:
        return fit, float("nan")
    R = par.rotation
    if not np.all(np.isfinite(R)):
        return fit, float("nan")
    angle = float(np.degrees(np.linalg.norm(so3_log(R))))
    return replace(fit, model=cam.rotated(R), R=R @ fit.R, t=fit.t @ R.T), angle


def _axial_start(scores, best: CandidateScore, fits: dict, fold_fits: dict, heldout: dict, sub: CornerTable,
                 views, n_views: int, scale: float):
    """The axial parametric candidate the non-central splines of ``model="auto"`` start from, or
    None: the one of lowest held-out RMS among those clearly better than the central choice
    ``best`` (:func:`_clearly_better`, by :data:`AXIAL_PARAMETRIC_MIN_GAIN_PX` at least), as
    (its :class:`~raycam.calib.corners_noncentral.AxialStart`; fold -> its fit on that fold's
    training views, from ``fold_fits``, as an AxialStart: the folds' own starts; its
    :class:`CandidateScore`; its held-out error per corner of ``sub``). ``views``: the input's
    view of each of ``sub``'s views; ``n_views``: the input's views; ``scale``: the length unit
    of ``fits`` (input units per unit), as :func:`calibrate_corners` divides the points."""
    clear = []
    for sc in scores:
        if sc.model in AXIAL_PARAMETRIC_MODELS and sc.state == "scored" and fold_fits.get(sc.label):
            g = _paired_gain(heldout[sc.label], sub.view, heldout[best.label], sub.view)
            if _clearly_better(sc, best, g) and g.gain >= AXIAL_PARAMETRIC_MIN_GAIN_PX:
                clear.append(sc)
    if not clear:
        return None
    sc = min(clear, key=lambda c: c.heldout_rms_px)
    folds = {k: _as_start(res, views[train], n_views, scale) for k, (train, res) in fold_fits[sc.label].items()}
    return _as_start(fits[sc.label], views, n_views, scale), folds, sc, heldout[sc.label]


def _as_start(fit, views, n_views: int, scale: float):
    """An adjustment ``fit`` of the input's views ``views`` (lengths in units of ``scale``) as
    an :class:`~raycam.calib.corners_noncentral.AxialStart` over the ``n_views`` input views
    (NaN poses elsewhere), in the input's length unit."""
    from .corners_noncentral import AxialStart

    R, t = np.full((n_views, 3, 3), np.nan), np.full((n_views, 3), np.nan)
    R[views], t[views] = fit.R, fit.t * scale
    m = fit.model
    return AxialStart(m.scaled_lengths(scale) if hasattr(m, "scaled_lengths") else m, R, t)


def _noncentral_options(central: "CornerOptions", axial: bool):
    """``model="auto"``'s :class:`~raycam.calib.corners_noncentral.NoncentralOptions` for its
    non-central splines (cross-validated over views): from the central spline at the default
    weight, or (``axial``) from an axial parametric fit with its anchored prior's weight
    cross-validated over :data:`AXIAL_SMOOTHNESS_GRID`."""
    from .corners_noncentral import NoncentralOptions

    opts = NoncentralOptions(central=central, heldout=True)
    return replace(opts, start="axial", smoothness=AXIAL_SMOOTHNESS_GRID[1],
                   smoothness_grid=AXIAL_SMOOTHNESS_GRID) if axial else opts


def _extra_candidates(extra, corners, image_size, fit, best: CandidateScore, sub: CornerTable, fold_of, opts,
                      spline_calibration, fold_fits: dict, best_errors, views, keep: NDArray[np.bool_],
                      axial_start=None, spline_folds=None):
    """The non-central and per-pixel candidates of ``model="auto"`` against the chosen central
    model ``best`` (its adjustment ``fit`` on ``sub``, ``fold_fits`` its folds' adjustments,
    ``best_errors`` its held-out error per corner of ``sub``; ``views``: the input's view of
    each of ``sub``'s views; ``keep``: the rows of ``sub`` the central candidates were fitted
    and scored on, all but the gross outliers: every candidate here leaves out the same, the
    non-central splines through their central start's ``rejected``).

    The axial and non-central splines (base mode on the central spline: every corner the
    central spline projects, they project) are screened by one fold
    (:func:`~raycam.calib.corners_noncentral.first_fold_errors`: adjusted from the central start
    on that fold's training views, its held-out views posed): a spline that does not predict
    them better than ``best`` on the same corners is not fitted further (the fit on all views
    and the other folds, most of its cost). The others are fitted on all views,
    cross-validated on every fold and chosen by :func:`_clearly_better`. Where the central
    spline's calibration (their start) failed, they are not applicable and not screened
    (:func:`~raycam.calib.corners_noncentral.calibrate_corners_noncentral` returns that
    failure as it is: parallel boards fail fast). The per-pixel model
    is screened by its coverage (:func:`raycam.calib.selection.heldout_uncovered`), then
    calibrated per fold.

    Returns (their :class:`CandidateScore`, (the non-central :class:`CornerCalibration` that
    predicts clearly better than ``best`` or None, the sentence of its gain), the per-pixel
    model's adjustment on all views (its camera and poses) where it predicts better than
    ``best`` (:func:`_select`) or None).
    ``spline_calibration``: None when no central spline was fitted, else a function returning
    ``model="spline"``'s :class:`CornerCalibration` from the same fits (the non-central splines'
    start, computed once and only if one of them is fitted). ``axial_start``: None, or
    :func:`_axial_start`'s (an axial parametric fit clearly better than ``best``): the
    non-central splines then start from its lines and poses, each fold from its own fold's fit
    (``NoncentralOptions.start="axial"``), and are screened and judged against it, not
    ``best``: a spline anchored to that fit replaces it only where it predicts clearly better
    than it. ``spline_folds``: None, or (the central start) a function returning fold -> the
    central spline fitted on that fold's training views (after ``spline_calibration()``), each
    fold's start."""
    from .selection import heldout_uncovered

    out, winner, gain, per_pixel = [], None, "", None
    total = len(sub.pixels)
    if extra and best.heldout_total == 0:
        return tuple(CandidateScore(m, 0, float("nan"), float("nan"), 0, state="not applicable",
                                    note="not applicable: one posed view, nothing to hold out") for m in extra), (None, ""), None
    nc = [m for m in extra if m in NONCENTRAL_CORNER_MODELS]
    if nc and spline_calibration is None:
        why = ("not applicable: they start from the central spline, which is not among the candidates"
               if "spline" not in opts.candidates else "not applicable: too few corners for the central spline they "
               "start from")
        out += [CandidateScore(m, 0, float("nan"), float("nan"), 0, heldout_total=total, state="not applicable",
                               note=why) for m in nc]
        nc = []
    if nc:
        from .corners_noncentral import calibrate_corners_noncentral, first_fold_errors

        nco = _noncentral_options(replace(opts, candidates=tuple(m for m in opts.candidates if m in CORNER_MODELS)),
                                  axial_start is not None)
        # the reference a spline must beat: the fit it starts from (an axial one), else the central choice
        start, folds, ref, ref_errors = (None, None, best, best_errors) if axial_start is None else axial_start
        cen, start_cache = None, {}
        for m in nc:
            t0 = time.perf_counter()
            if cen is None:
                cen = spline_calibration()
                if cen.success and start is None and spline_folds is not None:
                    folds = spline_folds()
            if not cen.success:  # calibrate_corners_noncentral returns a failed start as it is: nothing to screen
                out.append(CandidateScore(m, 0, float("nan"), float("nan"), 0, heldout_total=total,
                                          state="not applicable", note=f"not applicable: the central spline it "
                                          f"starts from failed ({cen.status})"))
                continue
            if NONCENTRAL_FOLD_SCREEN:
                report(f"{m}: screening on one fold against {ref.label}")
                g = _paired_gain(*first_fold_errors(corners, image_size, cen, model=m, options=nco,
                                                    start_cache=start_cache, axial_start=start, fold_starts=folds),
                                 ref_errors, views[sub.view])
            if NONCENTRAL_FOLD_SCREEN and not (g.n_views and g.gain > 0.0):  # the fit on all views not made
                out.append(CandidateScore(m, 0, float("nan"), float("nan"), 0, heldout_total=total,
                                          time_s=time.perf_counter() - t0, state="screened",
                                          setting="grid=central" if start is None else f"start={ref.label}",
                                          note=_screen_note(g, ref.label, nco.central.folds,
                                                            "central" if start is None else ref.label)))
                continue
            details: dict = {}
            cal = calibrate_corners_noncentral(corners, image_size, model=m, options=nco, central_calibration=cen,
                                               start_cache=start_cache, details=details, axial_start=start,
                                               fold_starts=folds)
            spent = time.perf_counter() - t0
            if not cal.success or not cal.candidates or cal.candidates[-1].model != m:
                out.append(CandidateScore(m, 0, float("nan"), float("nan"), 0, heldout_total=total, time_s=spent,
                                          state="failed", note=f"failed: {cal.status}: {cal.diagnosis}"))
                continue
            own = replace(cal.candidates[-1], chosen=False, heldout_total=total, time_s=spent)
            g = _paired_gain(details["heldout_errors"], details["views"], ref_errors, views[sub.view])
            clear = _clearly_better(own, ref, g)
            own = replace(own, note=f"clearly better than {ref.label} ({_gain_text(g, ref.label)})" if clear else
                          _not_clearly_better_note(own, ref, g))
            out.append(own)
            if clear and (winner is None or own.heldout_rms_px < winner.candidates[-1].heldout_rms_px):
                winner, gain = cal, _gain_text(g, ref.label)
        if winner is not None:  # a second spline clearly better too: the winner predicts better still
            won = winner.candidates[-1].label
            out = [replace(sc, note=f"{sc.note}, but {won} has the lower held-out RMS ({sc.heldout_rms_px:.4g} vs "
                                    f"{winner.candidates[-1].heldout_rms_px:.4g} px)")
                   if sc.model in nc and sc.note.startswith("clearly better") and sc.label != won else sc for sc in out]
    if PER_PIXEL_MODEL in extra:
        t0 = time.perf_counter()
        n_un = int(np.count_nonzero(heldout_uncovered(sub.pixels, sub.view, fold_of, PER_PIXEL_MIN_VIEWS)))
        if n_un > best.heldout_unscored:
            note = (f"screened (not calibrated): {n_un} of {total} held-out corners lie where fewer than "
                    f"{PER_PIXEL_MIN_VIEWS} training views of their fold see the target, so it cannot project them "
                    f"(held-out inf)")
            out.append(CandidateScore(PER_PIXEL_MODEL, 0, float("nan"), float("inf"), n_un, heldout_total=total,
                                      time_s=time.perf_counter() - t0, state="screened", note=note))
        else:
            sc, per_pixel = _per_pixel_candidate(fit, best, sub, fold_of, fold_fits, opts, t0, keep)
            out.append(sc)
    return tuple(out), (winner, gain), per_pixel


def _per_pixel_candidate(fit, best: CandidateScore, sub: CornerTable, fold_of, fold_fits: dict, opts, t0: float,
                         keep: NDArray[np.bool_] | None = None):
    """The per-pixel candidate calibrated per fold from the fold's central fit and scored on its
    held-out corners (:mod:`raycam.calib.corners_perpixel`; the held-out views posed as the
    central candidates' are, :func:`_cross_validate`), on the rows ``keep`` of ``sub`` (default
    all; the others' held-out errors NaN, not scored, as the central candidates'). Returns (its
    :class:`CandidateScore`, its adjustment on all views (every row's error) where it predicts
    better than ``best`` by :func:`_select`, else None)."""
    from .corners_perpixel import FixedRays, calibrate_fold, grid_step

    w, h = fit.model.width, fit.model.height
    total, some = len(sub.pixels), _rows(sub, keep)
    b = some.bounds
    views = range(sub.n_views)
    px = [some.pixels[b[j]:b[j + 1]] for j in views]
    X = [some.points[b[j]:b[j + 1]] for j in views]
    errors, rays, failed = np.full(len(some.pixels), np.inf), [], []
    setting = f"step={grid_step(w, h)}"
    for k, (train, res) in sorted(fold_fits.items()):
        test = [j for j in views if fold_of[j] == k]
        try:
            cal, cam, n = calibrate_fold(res.model, res.R, res.t, [px[j] for j in train], [X[j] for j in train], w, h)
        except ValueError as exc:  # corners that are no lattice: nothing to interpolate
            return CandidateScore(PER_PIXEL_MODEL, 0, float("nan"), float("nan"), 0, heldout_total=total,
                                  time_s=time.perf_counter() - t0, state="failed", setting=setting,
                                  note=f"failed: the corners cannot be interpolated to pixels ({exc})"), None
        if cam is None:
            failed.append(f"fold {k}: {cal.status}")
            continue
        rays.append(n)
        ht = some.subset(test)
        _, _, e = _pose_views(FixedRays(cam), ht, fit.R[test], fit.t[test], iterations=opts.max_iterations,
                              linear=False, tolerance=FOLD_TOLERANCE)
        hb = ht.bounds
        for i, j in enumerate(test):
            errors[b[j]:b[j + 1]] = e[hb[i]:hb[i + 1]]
    if some is not sub:  # the rejected rows not scored (NaN)
        errors, kept = np.full(total, np.nan), errors
        errors[keep] = kept
    note = f"calibration failed in {', '.join(failed)} (its held-out corners inf)" if failed else ""
    sc = CandidateScore(PER_PIXEL_MODEL, 2 * max(rays, default=0), float("nan"), setting=setting, heldout_total=total,
                        time_s=time.perf_counter() - t0, note=note,
                        **_heldout_fields(errors, sub.view, total - len(some.pixels)))
    if not _per_pixel_wins(best, sc, opts.parsimony):
        return sc, None
    # it predicts best: the per-pixel camera of all views, from the chosen fit, and their poses
    cal, cam, _ = calibrate_fold(fit.model, fit.R, fit.t, px, X, w, h)
    if cam is None:
        return replace(sc, note=f"predicts best, but its calibration on all views failed ({cal.status})"), None
    res = adjust(FixedRays(cam), some, fit.R, fit.t, free_intrinsics=False, loss="squared",
                 max_iterations=opts.max_iterations, tolerance=FIT_TOLERANCE)
    if some is not sub:  # every row's error, the rejected ones too (as the central fits')
        res = replace(res, errors_px=_errors(FixedRays(cam), sub, res.R, res.t))
    return replace(sc, train_rms_px=_rms(res.errors_px), time_s=time.perf_counter() - t0), replace(res, model=cam)


def _per_pixel_wins(best: CandidateScore, per_pixel: CandidateScore, parsimony: float) -> bool:
    """The per-pixel candidate replaces the chosen central ``best`` on the central candidates'
    own rule (:func:`_select`: fewest unprojectable held-out corners, then the lowest RMS)."""
    return _select([best, per_pixel], parsimony) == per_pixel.label


@dataclass(frozen=True)
class PairedGain:
    """A candidate's held-out RMS against a reference's on the same corners (the views both
    scored), and the standard error of their difference paired over those views."""

    rms: float
    rms_ref: float
    se: float
    n_corners: int
    n_views: int

    @property
    def gain(self) -> float:
        """The reference's RMS minus the candidate's (positive: the candidate predicts better)."""
        return self.rms_ref - self.rms


def _paired_gain(e, views, e_ref, views_ref) -> PairedGain:
    """:class:`PairedGain` of the held-out errors ``e`` (M,) of the corners of the views
    ``views`` (M,) (indices into the input's views) against ``e_ref`` (M',) on ``views_ref``
    (M',), on the corners finite in both of the views both hold. The two tables are built view
    by view from the same corners in the same order, so a view's corners pair one to one; a
    view whose corner counts differ is left out."""
    e, views, e_ref, views_ref = (np.asarray(x) for x in (e, views, e_ref, views_ref))
    common = [v for v in np.intersect1d(views, views_ref)
              if np.count_nonzero(views == v) == np.count_nonzero(views_ref == v)]
    a, b = e[np.isin(views, common)], e_ref[np.isin(views_ref, common)]
    view = views[np.isin(views, common)]
    ok = np.isfinite(a) & np.isfinite(b)
    if not ok.any():
        return PairedGain(float("nan"), float("nan"), float("nan"), 0, 0)
    return PairedGain(_rms(a[ok]), _rms(b[ok]), _rms_standard_error(a, view, b), int(np.count_nonzero(ok)),
                      len(np.unique(view[ok])))


def _clearly_better(nc: CandidateScore, c: CandidateScore, g: PairedGain) -> bool:
    """The parsimony rule of the corner route: a non-central candidate replaces the central
    ``c`` only if it projects as many held-out corners and, on the corners both project, its
    held-out RMS is lower by more than :data:`NONCENTRAL_MIN_GAIN_SE` standard errors of the
    difference, paired over the held-out views (``g``: the per-view differences of their mean
    squared errors, so the spread between views, which both share, cancels)."""
    if nc.state != "scored" or nc.heldout_unscored > c.heldout_unscored or g.n_views < 2:
        return False
    return bool(np.isfinite(g.se) and g.gain > NONCENTRAL_MIN_GAIN_SE * g.se)


def _screen_note(g: PairedGain, ref: str, folds: int, start: str = "central") -> str:
    """Why a non-central spline was screened by its first fold (:func:`_extra_candidates`;
    ``start``: what it started from)."""
    if not g.n_views:
        return f"screened (not fitted): no held-out corner of its first fold scored by both it and {ref}"
    return (f"screened (not fitted on all views): adjusted from the {start} start on the views of its first fold's "
            f"training set, it predicts that fold's {g.n_views} held-out views no better than {ref} ({g.rms:.4g} vs "
            f"{g.rms_ref:.4g} px on the same {g.n_corners} corners), so it cannot be clearly better; the other "
            f"{folds - 1} folds not run")


def _gain_text(g: PairedGain, ref: str) -> str:
    z = g.gain / g.se if g.se > 0 else float("inf")
    return (f"held out {g.rms:.4g} px against {g.rms_ref:.4g} px of {ref} on the same {g.n_corners} corners of "
            f"{g.n_views} views: gain {g.gain:.3g} px, {z:.2g} paired standard errors ({g.se:.2g} px)")


def _not_clearly_better_note(nc: CandidateScore, c: CandidateScore, g: PairedGain) -> str:
    """Why the scored non-central ``nc`` is not chosen over ``c`` (:func:`_clearly_better`)."""
    if nc.heldout_unscored > c.heldout_unscored:
        return f"{nc.heldout_unscored} of {nc.heldout_total} held-out corners unprojectable (held-out inf)"
    if g.n_views < 2 or not np.isfinite(g.se):
        return f"not comparable with {c.label}: fewer than 2 held-out views scored by both"
    return (f"not clearly better than {c.label}: {_gain_text(g, c.label)}; it needs a gain above "
            f"{NONCENTRAL_MIN_GAIN_SE:g} paired standard error{'' if NONCENTRAL_MIN_GAIN_SE == 1 else 's'}")


def _with_notes(scores, chosen: str, spline_best: str | None = None, margin: dict | None = None):
    """The candidates with ``chosen`` set and, for the scored ones not chosen, why.
    ``spline_best``: the spline's lowest held-out setting, from which the one-standard-error
    rule chose ``chosen`` (the other candidates are compared with it); ``margin``: the rule's
    paired standard error of each spline setting's difference from it."""
    best = next(sc for sc in scores if sc.label == (spline_best or chosen))
    pick = next(sc for sc in scores if sc.label == chosen)
    # the other families are compared with the spline's lowest setting, which won the family
    # its place; named as such where the rule then chose another setting
    lowest = "" if best is pick else (f"; {best.setting} is the spline's lowest setting, from which the "
                                      f"one-standard-error rule chose {pick.setting}")
    out = []
    for sc in scores:
        note = sc.note
        if sc.label == chosen:
            note = ""
        elif sc.state == "scored" and not note:
            if spline_best is not None and sc.model == "spline" and sc.heldout_unscored == best.heldout_unscored:
                se = margin.get(sc.label, float("nan"))
                gap = f"{sc.heldout_scored_rms_px:.4g} vs {best.heldout_scored_rms_px:.4g} px, paired standard error {se:.2g} px"
                note = (f"the lowest held-out RMS, but {pick.setting}, within one standard error of it, is more "
                        f"regularised (stronger prior, then fewer knots)" if sc.label == best.label else
                        f"within one standard error of {best.label} ({gap}), but {pick.setting} is more regularised "
                        f"(stronger prior, then fewer knots)" if sc.label in margin and
                        sc.heldout_scored_rms_px - best.heldout_scored_rms_px <= se else
                        f"held-out RMS more than one standard error above {best.label}'s ({gap})")
            elif sc.heldout_unscored > best.heldout_unscored:
                note = f"{sc.heldout_unscored} of {sc.heldout_total} held-out corners unprojectable (held-out inf)"
            elif sc.heldout_scored_rms_px >= best.heldout_scored_rms_px:
                note = (f"held-out RMS above that of {best.label} ({sc.heldout_scored_rms_px:.4g} vs "
                        f"{best.heldout_scored_rms_px:.4g} px){lowest}")
            elif best.n_params < sc.n_params:
                note = f"within parsimony of {best.label}, which has fewer parameters"
            else:  # a lower held-out RMS than the chosen model with as many parameters: a forced model
                note = (f"held-out RMS below {best.label}'s ({sc.heldout_scored_rms_px:.4g} vs "
                        f"{best.heldout_scored_rms_px:.4g} px), but model {best.model!r} was requested")
        out.append(replace(sc, chosen=sc.label == chosen, note=note))
    return tuple(out)


def _select(scores, parsimony: float) -> str:
    """The candidate with the fewest unprojectable held-out corners, then the lowest held-out RMS
    over the others; within ``parsimony`` of that RMS, the one with the fewest parameters."""
    def key(sc):
        return sc.heldout_unscored, (sc.heldout_scored_rms_px if np.isfinite(sc.heldout_scored_rms_px)
                                     else sc.train_rms_px)

    best = min(scores, key=key)
    near = [sc for sc in scores if sc.heldout_unscored == best.heldout_unscored
            and key(sc)[1] <= (1 + parsimony) * key(best)[1]]
    return min(near, key=lambda sc: (sc.n_params, key(sc)[1])).label


#: the spline's settings in the report's order
_SPLINE_GRID = tuple(f"knots={k} smoothness={s:g}" for k in SPLINE_KNOTS for s in SPLINE_SMOOTHNESS)


def _grid_order(scores: tuple) -> tuple:
    """The candidates with the spline's settings (contiguous, fitted in another order) in grid order."""
    spl = [i for i, sc in enumerate(scores) if sc.model == "spline"]
    if not spl:
        return scores
    ordered = sorted((scores[i] for i in spl), key=lambda sc: _SPLINE_GRID.index(sc.setting))
    return scores[:spl[0]] + tuple(ordered) + scores[spl[-1] + 1:]


def _spline_turned(scores) -> str:
    """Why the spline's most flexible setting is not fitted (:data:`SPLINE_SKIP_TURNED`), or ""
    where it is: its two neighbours of the most regularised setting, more knots and a weaker
    prior, each predict no better than that one (no fewer unprojectable held-out corners and
    no lower held-out RMS)."""
    by = {sc.setting: sc for sc in scores if sc.model == "spline" and sc.state == "scored"}
    lo, hi = min(SPLINE_SMOOTHNESS), max(SPLINE_SMOOTHNESS)
    ref, knots, prior = (by.get(f"knots={k} smoothness={sm:g}") for k, sm in
                         ((min(SPLINE_KNOTS), hi), (max(SPLINE_KNOTS), hi), (min(SPLINE_KNOTS), lo)))
    if ref is None or knots is None or prior is None or len({ref.label, knots.label, prior.label}) < 3:
        return ""

    def key(sc):
        return sc.heldout_unscored, sc.heldout_scored_rms_px

    if not (key(knots) >= key(ref) and key(prior) >= key(ref)):
        return ""
    return (f"screened (not fitted): the held-out curve has turned at {ref.setting} ({ref.heldout_scored_rms_px:.4g} "
            f"px): neither more knots ({knots.setting}: {knots.heldout_scored_rms_px:.4g} px) nor a weaker prior "
            f"({prior.setting}: {prior.heldout_scored_rms_px:.4g} px) predicts better, so the setting with both is "
            f"not fitted")


def _setting_values(setting: str) -> tuple[int, float]:
    """(knots, smoothness) of a spline setting ``"knots=K smoothness=S"``."""
    knots, smooth = (float(x.split("=")[1]) for x in setting.split())
    return int(knots), smooth


def _one_standard_error(settings, heldout: dict, view: NDArray[np.int64]) -> tuple[str, str, dict]:
    """The one-standard-error rule among one model's settings (the spline's grid points).

    Among the settings with the fewest unprojectable held-out corners, the best is the lowest
    held-out RMS (training RMS when nothing was held out); the chosen is the most regularised
    setting, ordered by the strongest prior (largest smoothness) first, then the fewest knots,
    whose held-out RMS exceeds the best's by at most one standard error of that difference,
    paired over the held-out views (:func:`_rms_standard_error` with the best's errors as
    ``reference``; the settings are scored on the same corners, so the pairing removes the
    spread between views that both share). ``heldout``: label -> held-out error per corner;
    ``view``: the view of each corner.

    Returns (the chosen label, the best label, label -> paired standard error of its difference
    from the best, for the settings compared)."""
    best = next(sc for sc in settings if sc.label == _select(settings, 0.0))
    ref = heldout.get(best.label)
    if ref is None or not np.isfinite(best.heldout_scored_rms_px):  # nothing held out
        return best.label, best.label, {}
    margin = {sc.label: _rms_standard_error(heldout[sc.label], view, ref) for sc in settings
              if sc.heldout_unscored == best.heldout_unscored and sc.label in heldout}
    near = [sc for sc in settings if sc.label in margin
            and sc.heldout_scored_rms_px - best.heldout_scored_rms_px <= np.nan_to_num(margin[sc.label])]

    def order(sc):
        knots, smooth = _setting_values(sc.setting)
        return -smooth, knots, sc.heldout_scored_rms_px

    return min(near, key=order).label, best.label, margin


def _one_standard_error_note(scores, chosen: str, best: str, margin: dict) -> str:
    """The diagnosis' sentence on the spline setting the one-standard-error rule chose."""
    c, b = (next(sc for sc in scores if sc.label == x) for x in (chosen, best))
    if chosen == best:
        return (f"spline: {c.setting} chosen: the lowest held-out RMS ({c.heldout_scored_rms_px:.4g} px), no more "
                f"regularised setting within one standard error of it")
    return (f"spline: {c.setting} chosen: the most regularised setting (strongest prior, then fewest knots) within "
            f"one standard error of {b.setting} ({c.heldout_scored_rms_px:.4g} vs {b.heldout_scored_rms_px:.4g} px "
            f"held out, paired standard error {margin.get(chosen, float('nan')):.2g} px)")


def _count_posed(R) -> int:
    return int(np.count_nonzero(np.isfinite(R[:, 0, 0])))


def _hull_share(pixels: NDArray[np.float64], size) -> float:
    """The area of the convex hull of ``pixels`` (M,2) over the image's ``size`` (w, h); 0 for
    fewer than 3 points or collinear ones."""
    from scipy.spatial import ConvexHull, QhullError

    if len(pixels) < 3:
        return 0.0
    try:
        return float(ConvexHull(pixels).volume) / (size[0] * size[1])  # in 2-D, volume is the area
    except QhullError:
        return 0.0


class _ResultViews(NamedTuple):
    """What :func:`_result` needs besides the fit: the fit's table and the input's views.

    ``sub``: the fitted table (its views ``have``, positions in ``usable``, the input views with
    enough corners); ``names``, ``pixels``, ``points``: the input's views; ``size``: (w, h);
    ``units``, ``scale`` (the table's lengths times it are the input's), ``mirrored`` (a 3D
    target's frame flipped in y); ``focal``: the
    :class:`~raycam.calib.focal_profile.FocalProfile` of the profiled parametric fit (None: not
    run); ``rejected``: (the gross outliers (M,) of ``sub``, whether the fits left them out), for
    the warning CORNERS_REJECTED (None: not looked for); ``omitted``: input views left out of
    the fit on purpose (``model="auto"``'s comparison on a subset): not named as not posed."""

    sub: CornerTable
    have: NDArray[np.int64]
    usable: list
    names: list
    pixels: list
    points: list
    size: tuple
    units: str
    scale: float
    mirrored: bool
    focal: object = None
    rejected: tuple | None = None
    omitted: frozenset = frozenset()


def _result(fit, done: _ResultViews, warn, notes, scores, chosen, *, determinacy: bool = True) -> CornerCalibration:
    """The :class:`CornerCalibration` of ``fit`` on the views of ``done``, its status and warnings.
    ``determinacy`` False: INTRINSICS_UNCERTAIN not looked for (the non-central splines' central
    start, whose own prediction they drop: :func:`~raycam.calib.corners_noncentral.calibrate_corners_noncentral`)."""
    sub, have, usable, names, pixels, points, size, units, scale, mirrored, focal, rejected, omitted = done
    V = len(names)
    R, t = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    posed = np.zeros(V, bool)
    errs = [np.full(len(q), np.nan) for q in pixels]
    view_rms = np.full(V, np.nan)
    rms_sub = fit.view_rms(sub)
    b = sub.bounds
    flip = np.diag([1.0, -1.0, 1.0]) if mirrored else np.eye(3)
    for k, i in enumerate(have):
        j = usable[i]
        posed[j] = True
        R[j], t[j] = fit.R[k] @ flip, fit.t[k] * scale
        errs[j] = fit.errors_px[b[k]:b[k + 1]].copy()
        view_rms[j] = rms_sub[k]
    side = []
    status, diagnosis = "OK", f"model {chosen} chosen by {'cross-validated held-out' if len(scores) > 1 else 'its'} error"
    collapsed, normals_cam, centres_cam = [], [], []
    for j in range(V):
        if not posed[j]:
            side.append("")
            continue
        X = points[j]
        centre = -R[j].T @ t[j]  # the camera centre in the target frame
        if not _is_planar(X):
            side.append("3d")
            continue
        # the distance of the centre from the view's board plane, against the board's size
        mu = X.mean(0)
        normal = np.linalg.svd(X - mu, full_matrices=False)[2][2]  # thin: the same V, no (N,N) U
        normals_cam.append(R[j] @ normal)
        centres_cam.append(R[j] @ mu + t[j])
        size_j = float(np.sqrt(np.mean(np.sum((X - mu) ** 2, axis=1))))
        if abs(float((centre - mu) @ normal)) < MIN_PLANE_DISTANCE * size_j:
            collapsed.append(names[j])
        on_z0 = np.abs(X[:, 2]).max() <= 1e-9 * max(size_j, 1e-300)
        side.append(("+z" if centre[2] > 0 else "-z") if on_z0 else "plane")
    planar_sides = {s for s in side if s in ("+z", "-z")}
    if len(planar_sides) > 1:
        warn.append("BOARD_SIDES_MIXED")
        notes.append("the camera is on the +z side of some boards and the -z side of others (a board seen from "
                     "behind, or boards whose coordinates are mirrored): check the corner ordering")
    med = np.nanmedian(view_rms) if posed.any() else np.nan
    outliers = [names[j] for j in range(V) if posed[j] and view_rms[j] > max(OUTLIER_VIEW_RATIO * med, 1.0)]
    if outliers:
        warn.append("VIEWS_POORLY_FIT")
        notes.append(f"view(s) {outliers} reproject more than {OUTLIER_VIEW_RATIO:g}x the median view RMS "
                     f"({med:.3g} px) and above 1 px: check their corners (wrong ordering, a moved board)")
    not_posed = [names[j] for j in range(V) if not posed[j] and j not in omitted]
    if not_posed:
        warn.append("VIEWS_NOT_POSED")
        notes.append(f"view(s) {not_posed} not posed (too few corners, or no pose fits them)")
    n_planar = sum(s in ("+z", "-z", "plane") for s in side)
    if 0 < n_planar < MIN_PLANAR_VIEWS and "3d" not in side:
        warn.append("FEW_VIEWS")
        notes.append(f"only {n_planar} planar view(s) posed: the intrinsics rest on {n_planar} board orientation(s) "
                     f"(2 constraints each), so the focal length and distortion are weakly determined; calibrate "
                     f"from at least {MIN_PLANAR_VIEWS} views, the board tilted differently in each")
    covered = _hull_share(sub.pixels, size)
    if covered < MIN_COVERED_SHARE:
        warn.append("CORNERS_COVER_PART")
        notes.append(f"the posed views' corners span {100 * covered:.0f} % of the image (their convex hull): beyond "
                     f"it the camera is extrapolated; calibrate with boards reaching the image's edges and corners")
    allerr = np.concatenate([errs[j] for j in range(V) if posed[j]])
    left = [np.zeros(len(q), bool) for q in pixels]  # the corners the fits left out, per view
    if rejected is not None and rejected[1]:
        for k, i in enumerate(have):
            left[usable[i]] = rejected[0][b[k]:b[k + 1]].copy()
    if rejected is not None and rejected[0].any():
        warn.append("CORNERS_REJECTED")
        notes.append(_rejected_corners([(names[usable[i]], np.flatnonzero(rejected[0][b[k]:b[k + 1]]))
                                        for k, i in enumerate(have)], rejected[1]))
    diag = math.hypot(*size)
    if np.median(allerr) > MAX_MEDIAN_ERROR_DIAGONAL * diag:
        status = "POOR_FIT"
        diagnosis = (f"the median training error {np.median(allerr):.3g} px exceeds "
                     f"{100 * MAX_MEDIAN_ERROR_DIAGONAL:g} % of the image diagonal: no model explains the corners"
                     + _rig_hint(names, points))
    if focal is not None and chosen == "spline":  # say which model's f the verdict is about
        focal = replace(focal, model=f"{focal.model} (the parametric model the spline starts from, or the simplest "
                        f"good one: the spline itself is not profiled)")
    if focal is not None and not focal.determined and status == "OK":
        status = FOCAL_UNDETERMINED
        diagnosis = ("the views do not determine the focal length: " + focal.sentence() + ": a focal length half or "
                     "twice the fitted one explains the corners as well (boards shifted between images but never "
                     "tilted, one orientation in every view, fit a whole family of focal lengths): tilt the board "
                     "by 20-45 deg about different axes between images")
    elif focal is not None and focal.better:
        warn.append(FOCAL_WEAKLY_DETERMINED)
        notes.append(f"the focal length may be wrong: {focal.sentence()}, a lower cost than the fit's (a local "
                     "minimum, or a model that does not fit the camera)")
    elif focal is not None and focal.weak:
        warn.append(FOCAL_WEAKLY_DETERMINED)
        notes.append(f"the focal length is only weakly determined (the profile's standard deviation of ln f is "
                     f"{focal.relative_sd:.2g}): {focal.sentence()}; tilt the board more between images")
    spread = _spread_deg(normals_cam)
    if "3d" not in side and len(normals_cam) >= 2 and spread < MIN_BOARD_TILT_SPREAD_DEG:
        planes = f"the board planes of the {len(normals_cam)} posed views span {spread:.2g} deg"
        # the profile speaks for the chosen camera's f only when it profiled that model (a rigid
        # model's profile can pin an f the data leave free: module constants above)
        own = focal is not None and focal.determined and not focal.better and \
            any(p.model == chosen for p in (focal, *focal.others))
        if not own or _spread_deg(centres_cam, axial=False) < MIN_BOARD_SHIFT_SPREAD_DEG:
            status = "BOARD_PLANES_PARALLEL"
            diagnosis = (f"{planes} (at least {MIN_BOARD_TILT_SPREAD_DEG:g} needed): such views do not determine the "
                         "focal length (tilt the board between images; is one image given many times?)")
        else:  # a perspective rule: a wide lens's parallel boards across its field can determine f
            warn.append("BOARD_PLANES_PARALLEL")
            notes.append(f"{planes} (a pinhole needs {MIN_BOARD_TILT_SPREAD_DEG:g}), yet the focal length is "
                         f"determined: {focal.sentence()}; tilt the board between images to be sure")
    if collapsed:
        status = "CENTRE_ON_BOARD_PLANE"
        diagnosis = (f"the optical centre lies on the board plane of view(s) {collapsed}: a degenerate pose "
                     f"(every corner on one image line), not a calibration")
    if determinacy and status == "OK" and callable(getattr(fit.model, "unproject", None)):  # central: its covariance
        clean = sub if rejected is None or not rejected[1] else _rows(sub, ~rejected[0])
        pred = predicted_heldout(fit.model, clean, fit.R, fit.t)
        if pred is not None and pred.uncertain:
            warn.append("INTRINSICS_UNCERTAIN")
            notes.append(pred.note())
    if notes:
        diagnosis += "; " + "; ".join(notes)
    if not_posed:
        _warnings.warn(f"calibrate_corners: view(s) {not_posed} could not be posed", stacklevel=3)
    return CornerCalibration(fit.model, chosen, status, diagnosis, tuple(dict.fromkeys(warn)), size, tuple(names),
                             Pose(R, t, check=False), posed, view_rms, tuple(errs), tuple(side), scores,
                             _rms(allerr), units, tuple(names[j] for j in range(V) if posed[j]) if omitted else (),
                             tuple(left) if any(m.any() for m in left) else ())


def _rejected_corners(rows_by_view, left_out: bool) -> str:
    """The note of the warning CORNERS_REJECTED: the gross outliers (:func:`gross_outliers`),
    ``rows_by_view`` (view name, rows); ``left_out``: whether the fits left them out."""
    bad = [(n, rows) for n, rows in rows_by_view if len(rows)]
    shown = "; ".join(f"{n!r} rows {', '.join(map(str, rows[:8]))}{', ...' if len(rows) > 8 else ''}"
                      for n, rows in bad[:10]) + ("; ..." if len(bad) > 10 else "")
    fate = "left out of every candidate's fits and scores" if left_out else "kept (reject_outliers False)"
    return (f"{sum(len(r) for _, r in bad)} corner(s) in {len(bad)} view(s) lie far off the calibrated camera "
            f"(gross outliers: a mislabelled or misdetected corner?), {fate}: {shown}")


def _spread_deg(vectors, axial: bool = True) -> float:
    """The largest angle (degrees) between two of these vectors (inf for fewer than two);
    ``axial``: between the lines along them (the planes with these unit normals)."""
    if len(vectors) < 2:
        return float("inf")
    N = np.asarray(vectors, float)
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    c = N @ N.T
    return float(np.degrees(np.arccos(np.clip((np.abs(c) if axial else c).min(), -1.0, 1.0))))


def _rig_hint(names, points) -> str:
    """The POOR_FIT diagnosis' pointer to the rig route: a board point twice in one view is a
    rig image (several cameras side by side, a corner seen by two of them)."""
    twice = [nm for nm, X in zip(names, points) if len(np.unique(X, axis=0)) < len(X)]
    route = ("calibrate it with raycam.calibrate_rig_corners(corners, sub_images=[(x0, width), ...]), one camera "
             "per sub-image (docs/corner_calibration.md, 'Rigs')")
    if twice:
        eg = ", ".join(twice[:3]) + (", ..." if len(twice) > 3 else "")
        return (f" ({len(twice)} of {len(names)} views ({eg}) hold the same board point at two pixels: a rig of "
                f"cameras side by side in one image, which no single camera model fits: {route})")
    return f" (is the image several cameras side by side? then {route})"


def _failed(names, size, units, status, diagnosis, warn, scores=()) -> CornerCalibration:
    V = len(names)
    return CornerCalibration(None, "", status, diagnosis, tuple(warn), size, tuple(names),
                             Pose(np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan), check=False),
                             np.zeros(V, bool), np.full(V, np.nan), tuple(np.zeros(0) for _ in names),
                             tuple("" for _ in names), tuple(scores), float("nan"), units)
