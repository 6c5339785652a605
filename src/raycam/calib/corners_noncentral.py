"""Calibrate a non-central (or axial) continuous camera from ordinary target corners.

:func:`calibrate_corners_noncentral` fits a :class:`~raycam.models.SplineAxial` or a
:class:`~raycam.models.SplineNoncentral` jointly with one pose per view on the pixel error of all
corners, started from the central spline corner calibration
(:func:`raycam.calib.corners.calibrate_corners` with ``model="spline"``, its setting the lowest
held-out RMS: ``CornerOptions.spline_rule="lowest"``, whatever ``central`` says):

1. **Start.** The central calibration's camera (in the frame of its best-fitting parametric
   model: centre at the origin, z the optical axis) and poses. ``start="central"`` (default):
   the non-central spline in base mode on that central spline
   (:meth:`~raycam.models.SplineNoncentral.from_central`: its grid over the stereographic plane,
   direction corrections and line points on top of the central rays, all zero), which
   reproduces the central camera exactly, so the adjustment starts at the central cost and
   can only go down; ``start="refit"``: a pixel-grid spline (``knots`` intervals along the
   longer image side) fitted to its rays, all through the origin (measured on BabelCalib
   plane: its start reprojects at 0.71 px against the central 0.433, and still 0.49 px with
   24 knots; benchmarks/RESULTS.md, section w-nc). The axial one has its axis on the central
   frame's optical axis (the z axis). ``start="axial"``: the spline in base mode on the lines
   and poses of an axial parametric calibration (:func:`axial_spline_start`), in its frame,
   with an anchored prior (step 3) towards them (on the spherical mirror, 20 views at three
   distances: the axial spline at the Kannala-Brandt axial fit's accuracy instead of 5.5x the
   floor; benchmarks/RESULTS.md, section w-splkb).
2. **Units.** Lengths are divided by the target's size (as the central route does), so the
   result does not depend on the object's unit; poses and the model's lengths are returned in
   the input's unit.
3. **Cost** (:func:`~raycam.calib.corner_bundle.adjust`, Huber at ``loss_scale_px`` then plain
   least squares): the pixel reprojection error of every corner through the model's own
   ``project``, plus a prior in pixels (:class:`PixelPrior`): ``smoothness`` times the second
   differences of ``control - start``, each output converted to pixels: direction components
   (radians for a unit direction) times the camera's median pixels per radian ``f``, lengths
   (line points, axis positions) times ``f / depth`` (``depth`` the median distance of the
   corners from the camera), i.e. the pixel shift that a length change makes at the corners'
   depth. A prior residual of 1 therefore weighs like a 1 px corner error, whatever the unit.
   ``start="axial"`` anchors the prior: the deviation ``control - start`` itself is charged too
   (same weight and scale), since the second differences leave its affine part free.
4. **Gauge** (derived and measured in docs/noncentral_gauge.md). A non-central line field and
   every pose can move together by a translation (axial: along its axis) without changing a
   pixel; on a pixel grid also by a rotation (axial: about the axis), and all directions can
   be scaled together (non-central: all points slid along them); in base mode the rotation is
   no gauge (the base directions are no B-spline), and a single control's direction length or
   point along its line is no gauge anywhere (the spline blends neighbouring controls). With
   smoothness, or on a pixel grid, the prior ties: the frame is the central start's (the mean
   displacement of the control points and the mean rotation of the control directions are
   zero; axial: the mean axis position change and the mean rotation about the axis), and per
   control the change of the direction along itself (and of the point along the line) with a
   small weight (:data:`CONTROL_GAUGE_WEIGHT` px), which keeps the adjustment fast (measured).
   In base mode without smoothness only the exact gauges are fixed, and the data's null space
   besides them (border controls that a handful of corners touch) is tied where it is
   (:meth:`PixelPrior.with_null_ties`), at the start and again where the Huber pass converged:
   noise-free, a device of that family is then recovered exactly where the data determine its
   lines. The
   axial camera's axis is its frame's z axis through the origin (``free_axis``: the axis is
   adjusted too, the frame fixed on the lines, then :func:`axis_frame` puts it back on z).
5. **Damping.** The line field has directions of curvature down to ~1e-11 of the normal
   equations' mean diagonal (weakly supported controls, the directions' lengths): the route's
   Levenberg-Marquardt runs with :data:`~raycam.calib.corner_bundle.ILL_CONDITIONED_DAMPING`
   as its smallest damping, not the default 1e-9, which turns them into a linear crawl
   (measured near the truth: benchmarks/RESULTS.md, section w-ncconv).
6. **Prior weight.** ``smoothness`` as given, or chosen from ``smoothness_grid`` by
   cross-validation over views (:func:`heldout_errors`, the lowest held-out RMS over the
   corners every weight projects). With the folds' own starts (``fold_starts``) only the folds
   are run per weight (the first fold of every weight, then every fold of the
   :data:`WEIGHT_FINALISTS` best on it; the chosen weight's RMS is that of all its folds), and
   the fit on every view is made once, at the chosen weight (benchmarks/RESULTS.md, w-nccost).

The result is a :class:`~raycam.calib.corners.CornerCalibration` whose ``camera`` is the
non-central spline (``rays(pixels)``, ``project(points_cam)``, ``in_domain``), whose
``candidates`` are the central route's plus the non-central fit (held-out RMS by
:func:`heldout_errors` when ``NoncentralOptions.heldout`` or a ``smoothness_grid``), and whose
``status`` is the central route's failure when that failed (e.g. ``TOO_SPARSE``; also when the
corners are too few for the central spline it starts from), or
``NONCENTRAL_UNDETERMINED`` when the non-central fit cannot be trusted: its training RMS more
than :data:`UNDETERMINED_RATIO` times its central start's (a model that contains the central
one fitting worse did not converge, or its prior held it at the start; with
``start="central"`` the fit begins at the central cost, so this now means a prior or a robust
pass that ended above it). Its warning INTRINSICS_UNCERTAIN is its own
(:func:`~raycam.calib.determinacy.predicted_heldout` of the adjusted line field under this cost and
prior), not its central start's. Known limits (benchmarks/RESULTS.md, sections w-q, w-ncconv and
w-nc): the line field is defined only where the training corners support it; a field on the
central grid represents a device only as well as that grid does (a device that is itself a
pixel-grid spline, continued where its lens sees nothing, is represented to ~1.2 px: use
``start="refit"`` with its knots); from the ``"refit"`` start the adjustment of a device that
spline represents still does not reach its exact rays (a curved valley: the accepted
Marquardt factor stays at 1e-7..1e-8, and 1000 iterations per pass leave the rays at
5-7e-4 rad); a device of the base mode's own family, boards at three distances, is recovered
from the base-mode start to 1e-12 rad where every control of a pixel is supported
(docs/noncentral_gauge.md); the spherical mirror's rays are recovered only as well as the corners see its
non-centrality.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._validate import check_choice, check_options, check_options_type, check_positive
from ..geometry.rays import Rays
from .corner_bundle import ILL_CONDITIONED_DAMPING, AdjustResult, CornerTable, adjust
from .corners import (NONCENTRAL_CORNER_MODELS, CandidateScore, CornerCalibration, CornerOptions, _errors,
                      _heldout_fields, _length_scale, _result, _ResultViews, _rms, _rows, calibrate_corners,
                      corner_views)
from .determinacy import predicted_heldout

__all__ = ["NONCENTRAL_MODELS", "AxialStart", "NoncentralOptions", "PixelPrior", "axis_frame", "calibrate_corners_noncentral",
           "axial_spline_start", "first_fold_errors", "heldout_errors", "spline_start", "scaled_lengths", "with_corner_support"]

#: the non-central corner models (one home: :data:`raycam.calib.corners.NONCENTRAL_CORNER_MODELS`)
NONCENTRAL_MODELS = NONCENTRAL_CORNER_MODELS
#: status when the non-central fit is worse than its central start on the training corners
UNDETERMINED = "NONCENTRAL_UNDETERMINED"
#: the non-central fit fails (UNDETERMINED) when its training RMS exceeds the central start's by this factor
UNDETERMINED_RATIO = 1.05
#: pixel step of the central camera's samples the start spline is fitted to
START_STEP_PX = 4.0
#: weight (in pixels) of the global gauge residuals of :class:`PixelPrior` (exact gauge
#: directions: any weight fixes them without changing a pixel)
GAUGE_WEIGHT = 1.0
#: weight (in pixels) of the per-control residuals (a direction's length, a point's position
#: along its line: not gauges, the spline blends neighbouring controls; with smoothness or on a
#: pixel grid, a small weight that keeps the adjustment fast) and, in base mode without
#: smoothness, of the ties of the data's null space (:meth:`PixelPrior.with_null_ties`)
CONTROL_GAUGE_WEIGHT = 1e-3
#: a direction is in the data's null space when its singular value of the column-scaled data
#: Jacobian is below this fraction of the largest (measured at the truth of four devices,
#: boards at three distances: the null space at <= 2.3e-16, the next singular value at >= 2.9e-14;
#: at the route's start 8.6e-17 and 1.2e-11; docs/noncentral_gauge.md)
NULL_RTOL = 1e-15
#: knot intervals of the grid of :func:`axial_start` (the longer side of its stereographic domain)
AXIAL_START_KNOTS = 12
#: with the folds' own starts, a ``smoothness_grid`` is screened by its first fold: every fold is
#: run for this many weights only, those of the lowest first-fold RMS (the cube's two splines:
#: 15 fold adjustments each over three weights, 11 with two finalists; benchmarks/RESULTS.md, w-nccost)
WEIGHT_FINALISTS = 2
#: the starts of :class:`NoncentralOptions` (``start``)
START_CHOICES = ("central", "refit", "axial")
#: the axial spline's axis parameters in the adjustment (:class:`PixelPrior` ``free_axis``):
#: its tilt and its offset from the start's axis, 2 each
AXIS_PARAMS = 4


@dataclass(frozen=True)
class NoncentralOptions:
    """Options of :func:`calibrate_corners_noncentral`.

    Attributes:
        start: ``"central"``: the spline in base mode on the central start (its grid, exact
            central rays at the start); ``"refit"``: a pixel-grid spline of ``knots`` fitted to
            the central rays (module docstring, step 1); ``"axial"``: the spline in base mode
            whose lines are an axial parametric calibration's (:func:`axial_spline_start`; the
            ``axial_start`` given, else ``calibrate_corners(model="kannala-brandt-axial")``),
            with its poses, so that the prior (anchored: :class:`PixelPrior`) pulls towards it.
            The folds of :func:`heldout_errors` start from, and are anchored to, each fold's own
            calibration where :func:`calibrate_corners_noncentral`'s ``fold_starts`` are given
            (``model="auto"``: its candidates' fold fits); otherwise they keep the start fitted
            on every view as the prior's reference, and the held-out RMS is optimistic (measured
            on a lens of the Kannala-Brandt axial family, 0.2 px: the spline held out 0.2754 px
            against that calibration's own cross-validated 0.2784; benchmarks/RESULTS.md,
            w-splkb).
        knots: knot intervals of the ``"refit"`` spline along the longer image side (the
            screens of ``model="auto"`` also use it).
        smoothness: weight of the pixel-unit prior (:class:`PixelPrior`) towards the start.
        loss_scale_px: scale of the Huber pass before the plain least-squares pass.
        max_iterations: Levenberg-Marquardt iterations of each pass.
        central: :class:`~raycam.calib.corners.CornerOptions` of the central start
            (``model="spline"``).
        heldout: also cross-validate the non-central fit over views (``central.folds`` folds;
            one more non-central adjustment per fold, so off by default).
        smoothness_grid: prior weights to choose ``smoothness`` from by cross-validation
            over views (``central.folds`` folds, each adjusted without the fold's views, which
            are then posed with the model fixed; the weight of the lowest held-out RMS wins;
            module docstring, item 6); None: ``smoothness`` as given.
        free_axis: the axial spline's axis (tilt and offset from the central start's optical
            axis) adjusted too, the frame then fixed on the lines (:class:`PixelPrior`); off by
            default: measured, it does not speed the adjustment up and the axis drifts
            (benchmarks/RESULTS.md, section w-ncconv).
    """

    knots: int = 8
    start: str = "central"
    smoothness: float = 0.1
    loss_scale_px: float = 2.0
    max_iterations: int = 100
    central: CornerOptions = field(default_factory=CornerOptions)
    heldout: bool = False
    free_axis: bool = False
    smoothness_grid: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        fn = "NoncentralOptions"
        check_options(self)
        for name in ("knots", "max_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{fn}: {name} must be a positive integer, got {v!r}")
        if self.knots < 2:
            raise ValueError(f"{fn}: knots must be >= 2, got {self.knots!r}")
        check_choice(fn, "start", self.start, START_CHOICES)
        check_positive(fn, "smoothness", self.smoothness, allow_zero=True)
        if self.smoothness_grid is not None:
            grid = tuple(self.smoothness_grid) if isinstance(self.smoothness_grid, (tuple, list)) else None
            if not grid:
                raise ValueError(f"{fn}: smoothness_grid must be a non-empty tuple of weights or None, "
                                 f"got {self.smoothness_grid!r}")
            for w in grid:
                check_positive(fn, "smoothness_grid", w, allow_zero=True)
            object.__setattr__(self, "smoothness_grid", tuple(float(w) for w in grid))
        check_positive(fn, "loss_scale_px", self.loss_scale_px)
        if not isinstance(self.central, CornerOptions):
            raise TypeError(f"{fn}: central must be a CornerOptions, got {type(self.central).__name__}")


# ------------------------------------------------------------------------------ the prior

def _length_outputs(model) -> NDArray[np.bool_]:
    """(N_OUT,) which outputs of a non-central spline are lengths (the rest: direction)."""
    return np.arange(model.N_OUT) >= 3


class PixelPrior:
    """A non-central spline with its prior in pixels, the model :func:`adjust` fits.

    ``params``, ``with_params``, ``project``, ``rays`` and ``unproject`` (the lines'
    directions) are the spline's; :meth:`regularisation` replaces the spline's own (see the
    module docstring): ``smoothness * D2 (scale * (params - reference))`` with ``scale`` ``f``
    on direction outputs and ``f / depth`` on lengths, plus the gauge residuals.

    Args:
        model: a :class:`~raycam.models.SplineAxial` or :class:`~raycam.models.SplineNoncentral`.
        f_px: pixels per radian.
        depth: the corners' median distance from the camera (the model's length unit).
        smoothness: weight of the second differences.
        reference: (P,) the start's parameters (default the model's).
        observed: (M,2) the table's observed pixels: :meth:`project` of M points starts its
            search from them.
        free_axis: (axial models) the axis' tilt and offset are 4 more parameters (after the
            controls), and the frame is fixed on the lines instead: the mean rotation of the
            control directions and the mean displacement of the lines' points on the axis are
            tied to zero; :func:`axis_frame` then puts the adjusted axis back on z.
        anchored: the prior also charges the deviation itself, ``smoothness * scale * (params -
            reference)`` per output of every control (``start="axial"``: the second differences
            alone leave every affine change of the field free, so no weight holds the start).
    """

    def __init__(self, model, f_px: float, depth: float, smoothness: float, reference=None, observed=None,
                 free_axis: bool = False, anchored: bool = False):
        self.model, self.f_px, self.depth, self.smoothness = model, float(f_px), float(depth), float(smoothness)
        self.anchored = bool(anchored)
        self.observed = observed
        self.reference = model.params if reference is None else np.asarray(reference, float)
        self.width, self.height = model.width, model.height
        self._gauge = self._reg_J = None  # the gauge rows, the regularisation's Jacobian: computed once
        self.free_axis = bool(free_axis) and bool(model.axial)
        self._null_offset = np.zeros(0)
        self._null = np.zeros((0, len(self.reference) + (AXIS_PARAMS if self.free_axis else 0)))
        if self.free_axis:  # the axis moves from the start's: tilt (2) and offset (2) in the basis E
            self._axis_ref = (model.axis_point.copy(), model.axis_direction.copy(), _plane_basis(model.axis_direction))
            self._axis = np.zeros(AXIS_PARAMS)

    def restarted(self, model) -> "PixelPrior":
        """This prior (weight, scales, axis freedom, anchoring) on another start ``model``, its
        reference (a fold's own start, :func:`heldout_errors`); no null-space ties."""
        return PixelPrior(model, self.f_px, self.depth, self.smoothness, free_axis=self.free_axis,
                          anchored=self.anchored)

    @property
    def null_dimension(self) -> int:
        """The ties of :meth:`with_null_ties` (0 without them)."""
        return len(self._null)

    @property
    def params(self) -> NDArray[np.float64]:
        return np.r_[self.model.params, self._axis] if self.free_axis else self.model.params

    def with_params(self, params) -> "PixelPrior":
        params = np.asarray(params, float)
        n = self.model.N_OUT * self.model.grid.n_controls
        model = self.model.with_params(params[:n])
        if self.free_axis:
            a0, a, E = self._axis_ref
            tilt, offset = params[n:n + 2], params[n + 2:n + 4]
            model = replace(model, axis_point=a0 + E @ offset, axis_direction=a + E @ tilt)
        out = PixelPrior.__new__(PixelPrior)
        out.__dict__.update(self.__dict__)
        out.model = model
        if self.free_axis:
            out._axis = params[n:n + AXIS_PARAMS].copy()
        return out

    def with_observed(self, observed) -> "PixelPrior":
        """The same prior for another table's corners (their observed pixels start the search)."""
        out = self.with_params(self.params)
        out.observed = observed
        return out

    def project(self, points_cam, *, return_jacobian: bool = False):
        """The spline's projection; for the table's points (as many as ``observed``) the
        solution nearest the observed pixels (a reprojection error is the local one). With a
        free axis, the Jacobian has 4 more columns: a point of the axis moving by ``d a0``
        moves each line by ``d a0``, the axis direction by ``d a``, by ``s d a`` (``s`` the
        line's position on the axis); as the point moving the other way."""
        obs = self.observed
        start = obs if obs is not None and len(obs) == len(np.atleast_2d(points_cam)) else None
        out = self.model.project(points_cam, return_jacobian=return_jacobian, start=start)
        if not (return_jacobian and self.free_axis):
            return out
        pix, valid, dX, dk = out
        m = self.model
        a0, a, E = self._axis_ref
        n_a = np.linalg.norm(a + E @ self._axis[:2])
        dadt = (np.eye(3) - np.outer(m.axis_direction, m.axis_direction)) @ E / n_a
        s = np.zeros(len(pix))
        if valid.any():
            r, ok = m.rays(pix[valid])
            s[np.flatnonzero(valid)[ok]] = (r.origins[ok] - m.axis_point) @ m.axis_direction
        cols = np.concatenate([-s[:, None, None] * (dX @ dadt), -(dX @ E)], axis=2)
        return pix, valid, dX, np.concatenate([dk, np.where(valid[:, None, None], cols, 0.0)], axis=2)

    @property
    def native_corner_blocks(self):
        """The spline's C++ pass of :func:`adjust` (cost, errors, normal-equation blocks), each
        corner's projection started from the observed pixels as :meth:`project`; None with a
        free axis (its 4 columns are NumPy: :func:`adjust` then takes the NumPy route)."""
        if self.free_axis:
            return None
        return self._native_blocks

    def _native_blocks(self, points, pixels, view, R, t, loss, loss_scale, jacobian, intrinsics):
        obs = self.observed
        start = obs if obs is not None and len(obs) == len(points) else None
        return self.model.native_corner_blocks(points, pixels, view, R, t, loss, loss_scale, jacobian, intrinsics,
                                               start=start)

    def rays(self, pixels):
        return self.model.rays(pixels)

    def unproject(self, pixels):
        r, ok = self.model.rays(pixels)
        return r.directions, ok

    def output_scale(self) -> NDArray[np.float64]:
        """(N_OUT,) pixels per unit of each output."""
        return np.where(_length_outputs(self.model), self.f_px / self.depth, self.f_px)

    def data_jacobian(self, table: CornerTable, R, t) -> NDArray[np.float64]:
        """(2M, P + 6V) the pixel errors' Jacobian over the controls (then each view's pose
        update ``(w, dt)`` of :func:`~raycam.calib.corner_bundle.adjust`) at poses (R, t), each
        corner projected from its observed pixel, columns in pixels per unit of
        :meth:`output_scale` (controls) and per radian / per ``depth`` (poses); zero rows where
        a corner does not project. No prior, no gauge rows."""
        from .corner_bundle import _pose_jacobian, _rotate_views

        m = self.model
        R, t = np.asarray(R, float), np.asarray(t, float)
        RX = _rotate_views(R, table)
        _, ok, dX, dk = m.project(RX + t[table.view], return_jacobian=True, start=table.pixels)
        dX, dk = np.where(ok[:, None, None], dX, 0.0), np.where(ok[:, None, None], dk, 0.0)
        Jp = _pose_jacobian(RX, dX) * np.r_[np.ones(3), np.full(3, self.depth)]
        M, V, P = len(table.pixels), len(R), dk.shape[2]
        J = np.zeros((M, 2, P + 6 * V))
        J[:, :, :P] = dk / np.tile(self.output_scale(), m.grid.n_controls)
        cols = P + 6 * table.view[:, None] + np.arange(6)
        J[np.arange(M)[:, None, None], np.arange(2)[None, :, None], cols[:, None, :]] = Jp
        return J.reshape(2 * M, -1)

    def gauge_directions(self, R, t) -> NDArray[np.float64]:
        """(g, P + 6V) the exact gauges at poses (R, t), in the coordinates of
        :meth:`data_jacobian`: motions of the controls and the poses that move no line of any
        pixel (docs/noncentral_gauge.md). The camera frame moved by a translation (non-central:
        3; axial: along the axis, 1) and, on a pixel grid (not base mode), turned (non-central:
        3; axial: about the axis, 1), every direction scaled (1) and (non-central) every point
        slid along its unnormalised direction (1). Not with a free axis."""
        m = self.model
        if self.free_axis:
            raise ValueError("PixelPrior.gauge_directions: not with a free axis")
        k, n = m.N_OUT, m.grid.n_controls
        C = m.control.reshape(n, k)
        h = m.control_directions(C)
        R, t = np.asarray(R, float), np.asarray(t, float)
        V = len(R)
        a0 = m.axis_point if m.axial else np.zeros(3)
        out = []

        def direction(dc, w, dt):
            v = np.r_[(dc * self.output_scale()).ravel(), np.c_[w, dt / self.depth].ravel()]
            return v / np.linalg.norm(v)

        axes = [m.axis_direction] if m.axial else list(np.eye(3))
        for a in axes:  # translations: the lines' points and every pose move by a
            dc = np.zeros((n, k))
            if m.axial:
                dc[:, 3] = 1.0
            else:
                dc[:, 3:] = a
            out.append(direction(dc, np.zeros((V, 3)), np.tile(a, (V, 1))))
        if m.base is None:
            for a in axes:  # rotations about a (axial: about the axis line)
                dc = np.zeros((n, k))
                dc[:, :3] = np.cross(a, h)
                if not m.axial:
                    dc[:, 3:] = np.cross(a, C[:, 3:])
                out.append(direction(dc, np.tile(a, (V, 1)), np.cross(a, t - a0)))
            dc = np.zeros((n, k))
            dc[:, :3] = h  # the directions' common length
            out.append(direction(dc, np.zeros((V, 3)), np.zeros((V, 3))))
            if not m.axial:
                dc = np.zeros((n, k))
                dc[:, 3:] = h  # the points slid along the (unnormalised) directions
                out.append(direction(dc, np.zeros((V, 3)), np.zeros((V, 3))))
        return np.array(out)

    def with_null_ties(self, table: CornerTable, R, t) -> "PixelPrior":
        """The prior with ties of the data's null space at poses (R, t) when it has no
        smoothness and is in base mode (a prior with smoothness charges every direction, a pixel
        grid has its per-control rows, :meth:`_control_rows`: returned as they are): the
        directions of the controls that the corners of ``table`` leave undetermined besides the
        exact gauges (docs/noncentral_gauge.md), the right singular vectors of
        :meth:`data_jacobian` with the exact gauge rows appended whose singular value is below
        :data:`NULL_RTOL` of the largest, tied with :data:`CONTROL_GAUGE_WEIGHT` to where they
        are now (their control part; a control no corner touches has no column and needs none:
        a step never moves it). Called again at a later point, the ties move there: the null
        space of the start is not quite the truth's, and ties held at the start would charge
        the directions the data see at the truth."""
        m = self.model
        if self._per_control():
            return self
        P = m.N_OUT * m.grid.n_controls
        J = self.data_jacobian(table, R, t)
        scale = np.tile(self.output_scale(), m.grid.n_controls)
        G = GAUGE_WEIGHT * np.sqrt(m.grid.n_controls) * self._global_gauge_rows()[:, :P] / scale
        touched = np.flatnonzero(np.any(J != 0.0, axis=0))
        A = np.r_[J, np.c_[G, np.zeros((len(G), J.shape[1] - P))]][:, touched]
        _, sv, Vt = np.linalg.svd(A, full_matrices=False)
        null = Vt[sv < NULL_RTOL * sv[0]]
        rows = np.zeros((len(null), P + (AXIS_PARAMS if self.free_axis else 0)))
        ctrl = touched < P
        rows[:, touched[ctrl]] = null[:, ctrl] * scale[touched[ctrl]]
        out = self.with_params(self.params)
        out._null, out._gauge, out._reg_J = rows, None, None
        dev = self.params - (np.r_[self.reference, np.zeros(AXIS_PARAMS)] if self.free_axis else self.reference)
        out._null_offset = CONTROL_GAUGE_WEIGHT * (rows @ dev)  # tied where they are, not to the reference
        return out

    def _gauge_rows(self) -> NDArray[np.float64]:
        """(G,P) the gauge residuals' Jacobian (constant: linear in params - reference): the
        per-control rows or the null-space ties (:meth:`_per_control`), then the frame's rows
        (docs/noncentral_gauge.md)."""
        if self._gauge is not None:
            return self._gauge
        m = self.model
        if self._per_control():  # the rows of before: per control, and the frame's mean motion
            ties, glob = self._control_rows(), self._global_gauge_rows(exact=False)
        else:
            ties, glob = self._null, self._global_gauge_rows()
        G = np.r_[CONTROL_GAUGE_WEIGHT * ties, GAUGE_WEIGHT * np.sqrt(m.grid.n_controls) * glob]
        self._gauge = G
        return G

    def _per_control(self) -> bool:
        """Whether the gauge rows are the per-control ones of before (:meth:`_control_rows`,
        the frame's mean motion): with smoothness (the prior charges the truth anyway), or on a
        pixel grid; else (base mode, no smoothness) only the exact gauges are fixed and the
        data's null space tied (:meth:`with_null_ties`). Measured (benchmarks/RESULTS.md,
        section w-ncexact): the exact rows alone with smoothness 0.1 leave every real row
        unchanged but take 3.7-7x the Levenberg-Marquardt iterations in ``auto``'s screen (the
        nearly free lengths crawl), and the mirror 6.88 against 6.84 mrad; on the pixel grid's
        "refit" start the axial test device's noise-free rays end at 1.5e-3 rad instead of
        5.6e-4 (its curved valley)."""
        return self.smoothness > 0 or self.model.base is None

    def _control_rows(self) -> NDArray[np.float64]:
        """Per control, the change of its direction along itself (and of its point along its
        line): not gauges (docs/noncentral_gauge.md), a weak regularisation (:meth:`_per_control`)."""
        m = self.model
        k, n = m.N_OUT, m.grid.n_controls
        h = m.control_directions(self.reference.reshape(n, k))
        d = h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)
        rows = np.zeros((n, 1 + (k == 6), n * k + (AXIS_PARAMS if self.free_axis else 0)))
        for i in range(n):
            rows[i, 0, k * i:k * i + 3] = self.f_px * d[i]
            if k == 6:
                rows[i, 1, k * i + 3:k * i + 6] = self.f_px / self.depth * d[i]
        return rows.reshape(-1, rows.shape[2])

    def _global_gauge_rows(self, exact: bool = True) -> NDArray[np.float64]:
        """The rows that fix the exact gauges, means over the controls (docs/noncentral_gauge.md):
        the mean displacement of the lines' points (axial: the mean axis position) and, on a
        pixel grid (not base mode, whose base directions turn only approximately with a
        rotation), the mean rotation of the directions (axial: about the axis) and the mean
        change of the directions' lengths and (non-central) of the points along them. With a
        free axis: the mean rotation and the mean displacement (6), after the length row.
        ``exact=False``: the rows of before (with :meth:`_control_rows`): the mean rotation in
        either mode, no length rows."""
        m = self.model
        k, n = m.N_OUT, m.grid.n_controls
        ref = self.reference.reshape(n, k)
        h = m.control_directions(ref)  # base mode: the base's direction at the control plus its h
        d = h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)
        fx, fl = self.f_px, self.f_px / self.depth
        pixel_grid = m.base is None or not exact  # (the rotation rows)
        rot = np.zeros((3, n * k))
        length = np.zeros((2, n * k))  # a direction's length; a non-central point along its line
        for i in range(n):
            rot[:, k * i:k * i + 3] = fx * _hat(d[i]) / n
            length[0, k * i:k * i + 3] = fx * d[i] / n
            if k == 6:
                length[1, k * i + 3:k * i + 6] = fl * d[i] / n
        length = length[:1 + (k == 6)] if m.base is None and exact else length[:0]
        if k == 6:
            trans = np.zeros((3, n * k))
            for i in range(n):
                trans[:, k * i + 3:k * i + 6] = fl * np.eye(3) / n
            return np.r_[length, rot, trans] if pixel_grid else trans
        if self.free_axis:  # the mean rotation and the mean displacement of the lines' points
            a0, a, E = self._axis_ref
            trans = np.zeros((3, n * k + AXIS_PARAMS))
            trans[:, 3::k][:, :n] = fl * a[:, None] / n
            trans[:, n * k:n * k + 2] = fl * np.mean(ref[:, 3]) * E
            trans[:, n * k + 2:] = fl * E
            return np.r_[np.c_[length, np.zeros((len(length), AXIS_PARAMS))],
                         np.c_[rot, np.zeros((3, AXIS_PARAMS))], trans]
        pos = np.zeros((1, n * k))  # axial: the mean position along the axis, the rotation about it
        pos[0, 3::k] = fl / n
        return np.r_[length, (m.axis_direction @ rot)[None], pos] if pixel_grid else pos

    def regularisation(self, *, sparse: bool = False):
        """(residuals (R,), d residuals / d params (R,P)): the smoothness rows in pixels and the
        gauge rows; the Jacobian CSR with ``sparse`` (as :func:`raycam.calib.corner_bundle.adjust`
        asks: its ``J^T J`` then costs little), else dense. It is constant (the residuals are
        linear in ``params - reference``): built once, then shared by :meth:`with_params`' copies
        (each pass of an adjustment asks for it; building it dense was a fifth of a non-central
        ``auto``'s time, and the dense ``J^T J`` of each adjustment a tenth)."""
        m = self.model
        dev = m.params - self.reference
        if self.free_axis:  # the prior does not charge the axis (the gauge rows place it)
            dev = np.r_[dev, self._axis]
        if self._reg_J is None:
            self._reg_J = self._regularisation_jacobian()
        J, n_prior = self._reg_J
        r = J @ dev
        r[n_prior:n_prior + len(self._null)] -= self._null_offset  # the ties hold their own point
        return r, (J if sparse else J.toarray())

    def _regularisation_jacobian(self):
        """(:meth:`regularisation`'s Jacobian (R,P), CSR; its number of prior rows, before the gauge rows)."""
        from scipy import sparse as sp

        from ..models.spline import _second_differences

        m = self.model
        w = sp.diags(self.smoothness * np.tile(self.output_scale(), m.grid.n_controls))
        Jd = _second_differences(m.grid, m.N_OUT)[0] @ w
        if self.anchored:  # the deviation itself too: a large weight holds the start, not only its curvature
            Jd = sp.vstack([Jd, w])
        if self.free_axis:
            Jd = sp.hstack([Jd, sp.csr_matrix((Jd.shape[0], AXIS_PARAMS))])
        J = sp.vstack([Jd, sp.csr_matrix(self._gauge_rows())], format="csr")
        J.data.flags.writeable = False  # shared by the copies
        return J, Jd.shape[0]


def _plane_basis(a: NDArray) -> NDArray:
    """(3,2) an orthonormal basis of the plane perpendicular to the unit vector ``a``."""
    e = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, e)
    e1 /= np.linalg.norm(e1)
    return np.c_[e1, np.cross(a, e1)]


def axis_frame(model, R, t):
    """An axial spline and poses ``cam_from_target`` re-expressed in the frame whose z axis is
    the model's axis, its origin the axis' point nearest the old origin (the rotation is the
    smallest one taking the axis onto z): ``x' = Q (x - c)``. Lines, and pixels, do not change."""
    a, a0 = model.axis_direction, model.axis_point
    c = a0 - (a0 @ a) * a
    z = np.array([0.0, 0.0, 1.0])
    v, cth = np.cross(a, z), float(a @ z)
    Q = np.eye(3) + _hat(v) + _hat(v) @ _hat(v) / (1.0 + cth)  # Rodrigues; the axis is near z

    def moved(ctrl):
        if ctrl is None:
            return None
        ctrl = np.array(ctrl, float)
        ctrl[..., :3] = ctrl[..., :3] @ Q.T
        ctrl[..., 3] += a0 @ a  # the axis point moves from a0 to c along the axis
        return ctrl

    base = None if model.base is None else model.base.rotated(Q)  # its rays turn with the lines'
    out = replace(model, control=moved(model.control), reference=moved(model.reference), axis_point=np.zeros(3),
                  axis_direction=z, base=base)
    return out, Q @ R, (t - c) @ Q.T


def _hat(v: NDArray) -> NDArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _pixels_per_radian(camera, table: CornerTable, R, t) -> tuple[float, float]:
    """Median pixels per radian of a central camera at the corners, and the corners' median
    distance from the camera (the table's unit)."""
    Xc = np.einsum("mab,mb->ma", R[table.view], table.points) + t[table.view]
    depth = np.linalg.norm(Xc, axis=1)
    _, ok, J, _ = camera.project(Xc / depth[:, None], return_jacobian=True)
    f = np.linalg.norm(J[ok], axis=(1, 2)) / np.sqrt(2.0)
    return float(np.median(f)), float(np.median(depth))


# ------------------------------------------------------------------------------ start

def _start_samples(central, cache: dict | None) -> tuple[NDArray, NDArray]:
    """The central camera's pixels every :data:`START_STEP_PX` where it is in its domain (M,2)
    and their ray directions (M,3), from ``cache`` when there (:func:`spline_start`)."""
    samples = None if cache is None else cache.get("start_samples")
    if samples is None:
        W, H = central.width, central.height
        q = np.stack(np.meshgrid(np.arange(0.0, W, START_STEP_PX), np.arange(0.0, H, START_STEP_PX)), -1).reshape(-1, 2)
        ok = central.in_domain(q)
        d, okd = central.unproject(q[ok])
        samples = q[ok][okd], d[okd]
        if cache is not None:
            cache["start_samples"] = samples
    return samples


def spline_start(central, model: str, knots: int, cache: dict | None = None, start: str = "refit"):
    """``start="central"``: the spline of ``model`` in base mode on the central spline
    (:meth:`~raycam.models.SplineNoncentral.from_central`, exact). ``"refit"``: the
    non-central spline of ``model`` fitted to a central camera's rays (all through the
    origin), sampled every :data:`START_STEP_PX` pixels where it is in its domain; the axial
    one's axis is the z axis through the origin. ``cache``: a dict kept for one ``central``
    camera, holding its samples once computed (the inverse warp of a whole image grid, most of
    whose pixels outside the domain fail slowly: 3.5 s CPU on a 1280 x 800 fisheye)."""
    from ..models import SplineAxial, SplineNoncentral

    if start == "central":
        if model == "spline-axial":
            return SplineAxial.from_central(central, np.zeros(3), np.array([0.0, 0.0, 1.0]))
        return SplineNoncentral.from_central(central)
    q, d = _start_samples(central, cache)
    W, H = central.width, central.height
    if model == "spline-axial":
        keep = 1.0 - d[:, 2] ** 2 > 1e-9  # a ray along the axis has no position on it
        q, d = q[keep], d[keep]
        return SplineAxial.fit(q, Rays(np.zeros_like(d), d), W, H, np.zeros(3), np.array([0.0, 0.0, 1.0]),
                               grid=knots)
    return SplineNoncentral.fit(q, Rays(np.zeros_like(d), d), W, H, grid=knots)


class AxialStart(NamedTuple):
    """An axial parametric calibration the splines start from (``start="axial"``): its camera
    (e.g. a :class:`~raycam.models.KannalaBrandtAxial`, lengths in the input's unit) and its
    poses ``cam_from_target`` per view of the corners, ``R`` (V,3,3) and ``t`` (V,3) (NaN: not
    posed)."""

    camera: object
    R: NDArray[np.float64]
    t: NDArray[np.float64]


def axial_spline_start(central, axial, model: str, cache: dict | None = None):
    """The spline of ``model`` in base mode whose lines are the axial camera ``axial``'s, in
    its frame (axial: its axis, the z axis through the origin), sampled where the central
    spline ``central`` is in its domain (:func:`spline_start`'s samples, every
    :data:`START_STEP_PX` pixels, where ``axial`` has a ray): the base a central spline fitted to
    ``axial``'s directions on a grid of :data:`AXIAL_START_KNOTS` intervals over them (the
    central start's grid is too coarse for a parametric model's: measured on the spherical
    mirror's Kannala-Brandt axial fit, 0.74 mrad RMS on the central grid, 0.32 on 12 knots), then
    every output's controls the least-squares B-spline
    (:func:`~raycam.models.spline_noncentral.least_squares_controls`) of what is left: the
    direction corrections ``d_axial - d_base`` and the points, ``axial``'s origins (axial: their
    position on the axis). The result is the prior's reference, so the prior pulls towards
    ``axial``'s lines, not towards a central camera. ``cache``: as :func:`spline_start`'s, also
    holding each result by ``model`` and ``axial``'s class, size and parameters (``auto``'s
    screen and fit of each spline start from the same fold fits: 1 s CPU each on the BabelCalib
    cube)."""
    from ..models import SplineCentral
    from ..models.spline import SplineGrid
    from ..models.spline_noncentral import least_squares_controls

    key = None if cache is None or not hasattr(axial, "params") else \
        ("axial_spline_start", model, type(axial), axial.width, axial.height, np.asarray(axial.params).tobytes())
    if key is not None and key in cache:
        return cache[key]
    q = _start_samples(central, cache)[0]
    r, ok = axial.rays(q)
    q, r = q[ok], r[np.flatnonzero(ok)]
    base = SplineCentral.fit(q, r.directions, central.width, central.height,
                             grid=SplineGrid.covering(r.directions, count=AXIAL_START_KNOTS))
    m = spline_start(base, model, 0, start="central")
    g, ok = m.grid_coords(q)
    h = r.directions[ok] - m._base_directions(g[ok], False)[0]
    points = r.origins[ok][:, 2:] if m.axial else r.origins[ok]  # axial: on the z axis through the origin
    control = least_squares_controls(m.grid, g[ok], np.c_[h, points])
    out = replace(m, control=control, reference=control)
    if key is not None:
        cache[key] = out
    return out


def with_corner_support(model, pixels: NDArray[np.float64]):
    """The model with the corners' support, its threshold lowered (if need be) so that every
    corner is :meth:`in_domain` (the central route's margin does the same for its spline). In
    base mode the support is its central spline's (the same grid; that route's margin), so the
    non-central camera covers what the central one covers (measured: every held-out corner of
    the seven real sets, against 780 of 936 on Bouguet mono with the corners' own support)."""
    b = model.base
    m = model.with_support(pixels) if b is None or b.support is None else \
        model._replace(support=b.support, min_support=b.min_support)
    g, ok = m.grid_coords(pixels)
    s = m.support.ravel()[m.grid.cell_controls(g[ok])].min(axis=1)
    return replace(m, min_support=float(min(m.min_support, 0.999 * s.min())))


def scaled_lengths(model, factor: float):
    """The non-central spline with every length (line points, axis position) times ``factor``."""
    L = _length_outputs(model)
    c = model.control.copy()
    c[..., L] *= factor
    ref = None
    if model.reference is not None:
        ref = model.reference.copy()
        ref[..., L] *= factor
    changes = {"control": c, "reference": ref}
    if model.axial:
        changes["axis_point"] = model.axis_point * factor
    return replace(model, **changes)


# ------------------------------------------------------------------------------ fit

def _fit(prior: PixelPrior, table: CornerTable, R, t, opts: NoncentralOptions) -> AdjustResult:
    """The adjustment of the route: Huber at ``loss_scale_px``, then plain least squares; without
    smoothness, the data's null space tied (:meth:`PixelPrior.with_null_ties`) at the start, and
    again where the Huber pass converged (measured: ties kept at the start charge the truth,
    4.5e-8 px and rays 1.5e-9 rad, re-tied there 9.6e-12 px and 1.0e-12 rad; re-tied where it
    had not converged, 0.3 px, it stalls: docs/noncentral_gauge.md)."""
    res = adjust(prior.with_null_ties(table, R, t), table, R, t, loss="huber", loss_scale_px=opts.loss_scale_px,
                 max_iterations=opts.max_iterations, tolerance=1e-7, min_damping=ILL_CONDITIONED_DAMPING)
    # converged, the ties move to the null space there (the truth's, noise-free), else stay
    model = res.model.with_null_ties(table, res.R, res.t) if res.converged else res.model
    return adjust(model, table, res.R, res.t, loss="squared", max_iterations=opts.max_iterations,
                  tolerance=1e-10, min_damping=ILL_CONDITIONED_DAMPING)


def heldout_errors(fit: AdjustResult, table: CornerTable, fold_of, max_iterations: int,
                   folds=None, keep: NDArray[np.bool_] | None = None,
                   starts: dict | None = None) -> NDArray[np.float64]:
    """(M,) held-out pixel errors of a non-central fit by views: per fold, the fit re-adjusted
    (warm) on the other views, then the fold's views posed (from the fit's poses) with that
    model fixed; each table's projections start from its own observed pixels. inf: a corner
    the model cannot project. ``folds``: the folds to run (default all); the corners of the
    others are NaN. ``keep``: the rows of ``table`` adjusted, posed and scored (default all:
    the central route's gross outliers left out, :attr:`CornerCalibration.rejected`); the
    others are NaN. ``starts``: None, or fold -> (its own start model, poses R (V,3,3) and t
    (V,3) of the table's views) from a fit on its training views only (:func:`_fold_starts`):
    the fold is adjusted from there, that start its prior's reference (:meth:`PixelPrior.restarted`)
    instead of the fit's, so no held-out view enters the fold's reference."""
    fold_of = np.asarray(fold_of)
    run = np.unique(fold_of) if folds is None else np.asarray(folds)
    some = _rows(table, keep)
    errors = np.where(np.isin(fold_of[some.view], run), np.inf, np.nan)
    b = some.bounds
    for k in run:
        test, train = np.flatnonzero(fold_of == k), np.flatnonzero(fold_of != k)
        sub, ht = some.subset(train), some.subset(test)
        m0, R0, t0 = (fit.model, fit.R, fit.t) if starts is None else starts[int(k)]
        if starts is not None:  # the fit's prior on the fold's own start (ties: without smoothness only)
            m0 = fit.model.restarted(m0).with_null_ties(sub, R0[train], t0[train])
        res = adjust(m0.with_observed(sub.pixels), sub, R0[train], t0[train], loss="squared",
                     max_iterations=max_iterations, tolerance=1e-10, min_damping=ILL_CONDITIONED_DAMPING)
        held = adjust(res.model.with_observed(ht.pixels), ht, fit.R[test], fit.t[test], free_intrinsics=False,
                      loss="squared", max_iterations=max_iterations, tolerance=1e-10)
        hb = ht.bounds
        for i, j in enumerate(test):
            errors[b[j]:b[j + 1]] = held.errors_px[hb[i]:hb[i + 1]]
    if some is table:
        return errors
    full = np.full(len(table.pixels), np.nan)
    full[keep] = errors
    return full


def _common_rms(errors: dict) -> dict:
    """RMS of each weight's held-out errors over the corners every weight projects."""
    ok = np.logical_and.reduce([np.isfinite(e) for e in errors.values()])
    return {w: _rms(e[ok]) if ok.any() else float("inf") for w, e in errors.items()}


def _problem(pixels, points, cen: CornerCalibration, model: str, opts: NoncentralOptions, start_cache, fn: str,
             axial: AxialStart | None = None, fold_starts: dict | None = None):
    """The adjustment's data from the central start ``cen``: (its posed views, the length
    scale, their table (lengths divided by it), the poses, pixels per radian, the corners'
    depth, the start model of ``model``, the fold of each posed view, the rows of the table
    to fit and score: all but the gross outliers ``cen`` left out (None: every row), the folds'
    own starts (:func:`_fold_starts` of ``fold_starts``; None: the folds start from the fit on
    all views)). ``axial`` (``start="axial"``): the start model is :func:`axial_spline_start` of
    its camera and the poses its own (it must pose every view ``cen`` posed)."""
    posed = np.flatnonzero(cen.posed)
    scale = _length_scale([points[j] for j in posed])
    table = CornerTable.from_views([pixels[j] for j in posed], [points[j] / scale for j in posed])
    keep = None
    if cen.rejected:
        if [len(cen.rejected[j]) for j in posed] != [len(pixels[j]) for j in posed]:
            raise ValueError(f"{fn}: central_calibration.rejected does not match the corners' views (a central "
                             f"calibration of other corners?)")
        keep = ~np.concatenate([cen.rejected[j] for j in posed])
        keep = None if keep.all() else keep
    if opts.start == "axial":
        if axial is None or not np.isfinite(axial.R[posed]).all() or not np.isfinite(axial.t[posed]).all():
            raise ValueError(f"{fn}: start='axial' needs an axial_start that poses every view the central "
                             f"calibration posed")
        R0, t0 = axial.R[posed], axial.t[posed] / scale
        start = axial_spline_start(cen.camera, axial.camera.scaled_lengths(1.0 / scale), model, start_cache)
    else:
        R0, t0 = cen.cam_from_target.R[posed], cen.cam_from_target.t[posed] / scale
        start = spline_start(cen.camera, model, opts.knots, start_cache, opts.start)
    f_px, depth = _pixels_per_radian(cen.camera, table, R0, t0)
    start = with_corner_support(start, table.pixels)
    fold_of = np.arange(len(posed)) % min(opts.central.folds, len(posed))
    starts = None if fold_starts is None else \
        _fold_starts(fold_starts, cen.camera, model, opts, posed, scale, table, fold_of, R0, t0, start_cache, fn)
    return posed, scale, table, R0, t0, f_px, depth, start, fold_of, keep, starts


def _fold_starts(fold_starts: dict, central, model: str, opts: NoncentralOptions, posed, scale: float,
                 table: CornerTable, fold_of, R0, t0, cache, fn: str) -> dict:
    """fold -> (the spline start of ``model`` on that fold's own calibration (``fold_starts``:
    fold -> :class:`AxialStart`-like (camera, R, t); ``opts.start``: of the axial model,
    :func:`axial_spline_start` on the central samples; else of the central spline,
    :func:`spline_start`), with the corners' support; its poses R (V,3,3) and t (V,3) of the
    posed views, lengths divided by ``scale``; at the fold's held-out views, which it does not
    pose, the poses ``R0``, ``t0`` of the fit on all views: only where posing them starts).
    Raises ValueError (naming ``fold_starts``) unless each fold's calibration poses exactly its
    training views: one that posed a held-out view was fitted with it."""
    out = {}
    for k in np.unique(fold_of):
        fa = fold_starts.get(int(k))
        test = fold_of == k
        ok = None if fa is None else np.isfinite(fa.R[posed][:, 0, 0]) & np.isfinite(fa.t[posed][:, 0])
        if fa is None or not ok[~test].all() or ok[test].any():
            raise ValueError(f"{fn}: fold_starts[{int(k)}] must pose exactly the training views of fold {int(k)} "
                             f"(posed view j is in fold j % {len(np.unique(fold_of))})")
        R, t = np.where(test[:, None, None], R0, fa.R[posed]), np.where(test[:, None], t0, fa.t[posed] / scale)
        m = axial_spline_start(central, fa.camera.scaled_lengths(1.0 / scale), model, cache) \
            if opts.start == "axial" else spline_start(fa.camera, model, opts.knots, None, opts.start)
        out[int(k)] = (with_corner_support(m, table.pixels), R, t)
    return out


def first_fold_errors(corners, image_size, central_calibration: CornerCalibration, *, model: str,
                      options: NoncentralOptions | None = None, start_cache: dict | None = None,
                      max_iterations: int | None = None, axial_start: AxialStart | None = None,
                      fold_starts: dict | None = None):
    """The cheap screen of ``model="auto"``: the held-out errors of the first fold (views 0,
    ``folds``, 2 ``folds``, ... of the central start's posed views) of ``model`` adjusted from
    its start (the central camera, :func:`spline_start`) and the central poses on the other
    views only (plain least squares, at most ``max_iterations``, default
    ``options.max_iterations``), the fold's views then posed with that model fixed: what one
    fold of :func:`heldout_errors` measures, without the fit on all views first.
    ``axial_start``: with ``options.start="axial"``, the axial calibration the spline starts
    from (:func:`axial_spline_start`, its poses), as :func:`calibrate_corners_noncentral`'s;
    ``fold_starts``: as there (the first fold's own start).

    Returns:
        (errors (M,) per corner of the posed views, NaN outside the first fold and at the
        gross outliers the central calibration left out (:attr:`CornerCalibration.rejected`:
        neither fitted nor scored), inf where the model cannot project; the view of each
        corner (M,), an index into ``corners``' views); (empty, empty) when fewer than 2 views
        are posed.
    """
    opts = check_options_type("first_fold_errors", options, NoncentralOptions)
    _, pixels, points, _, _, _ = corner_views(corners, image_size, func="first_fold_errors")
    posed, _, table, R0, t0, f_px, depth, start, fold_of, keep, starts = _problem(
        pixels, points, central_calibration, model, opts, start_cache, "first_fold_errors", axial_start, fold_starts)
    if len(posed) < 2:
        return np.zeros(0), np.zeros(0, np.int64)
    prior = PixelPrior(start, f_px, depth, opts.smoothness, observed=table.pixels, free_axis=opts.free_axis,
                       anchored=opts.start == "axial")
    fit = AdjustResult(prior, R0, t0, np.zeros(0), 0.0, 0, False)
    e = heldout_errors(fit, table, fold_of, opts.max_iterations if max_iterations is None else max_iterations,
                       folds=[0], keep=keep, starts=starts)
    return e, posed[table.view]


# ------------------------------------------------------------------------------ entry

def calibrate_corners_noncentral(corners, image_size=None, *, model: str = "spline-axial",
                                 options: NoncentralOptions | None = None,
                                 central_calibration: CornerCalibration | None = None,
                                 start_cache: dict | None = None,
                                 details: dict | None = None,
                                 axial_start: AxialStart | None = None,
                                 fold_starts: dict | None = None) -> CornerCalibration:
    """Calibrate an axial or non-central spline camera from target corners (module docstring).

    Args:
        corners, image_size: as :func:`raycam.calib.corners.calibrate_corners`.
        model: ``"spline-axial"`` or ``"spline-noncentral"``.
        options: :class:`NoncentralOptions`.
        central_calibration: the central start, ``calibrate_corners(corners, image_size,
            model="spline", options=options.central)`` if already computed (``model="auto"``
            has it from its own fits); None: computed here.
        start_cache: a dict shared by the calls with the same ``central_calibration`` (the
            central camera's samples of :func:`spline_start`, computed once).
        details: None, or a dict filled with ``"heldout_errors"`` (M,) (the held-out error of
            every corner of the posed views, NaN where not computed) and ``"views"`` (M,)
            (each corner's view, an index into ``corners``' views).
        axial_start: with ``options.start="axial"``, the :class:`AxialStart` to start from
            (e.g. a Kannala-Brandt axial calibration already made); None: calibrated here
            (``calibrate_corners(model="kannala-brandt-axial", options=options.central)``).
        fold_starts: None, or fold -> the calibration (an :class:`AxialStart`: camera, poses R
            (V,3,3) and t (V,3) over ``corners``' views) of the start's model (the axial one with
            ``start="axial"``, else the central spline, in ``central_calibration``'s frame)
            fitted on that fold's training views only (fold ``j % central.folds`` of the
            ``j``-th view ``central_calibration`` posed; NaN poses at the fold's held-out
            views): each fold of the cross-validation then starts from, and its prior is
            anchored to, its own (:func:`heldout_errors`), so no held-out view enters a fold.
            None: the folds keep the start fitted on every view (``model="auto"`` passes its
            candidates' fold fits).

    Returns:
        A :class:`~raycam.calib.corners.CornerCalibration` whose camera is the spline (its
        lengths and the poses in the input's unit); a failure has ``success`` False and a
        named ``status`` (the central start's, or ``NONCENTRAL_UNDETERMINED``).

    Raises:
        TypeError, ValueError: malformed input (named by argument).
    """
    fn = "calibrate_corners_noncentral"
    opts = check_options_type(fn, options, NoncentralOptions)
    check_choice(fn, "model", model, NONCENTRAL_MODELS)
    names, pixels, points, size, units, _ = corner_views(corners, image_size, func=fn)
    # the start: the central spline of the lowest held-out RMS (CornerOptions.spline_rule)
    cen = calibrate_corners(corners, image_size, model="spline",  # on every corner (corners.GROSS_SIGMAS)
                            options=replace(opts.central, spline_rule="lowest", reject_outliers=False)) \
        if central_calibration is None else central_calibration
    if not cen.success:
        return cen
    if cen.model != "spline":  # the spline had too few corners: the forced model fell back to a parametric one
        return replace(cen, camera=None, model="", status="TOO_SPARSE",
                       diagnosis=f"{model} starts from a central spline, and the corners are too few for one (the "
                                 f"central route chose {cen.model}: {cen.diagnosis})")
    if opts.start == "axial" and axial_start is None:
        ax = calibrate_corners(corners, image_size, model="kannala-brandt-axial",
                               options=replace(opts.central, reject_outliers=False))
        if not ax.success:
            return replace(ax, camera=None, model="", diagnosis=f"{model} starts from a Kannala-Brandt axial "
                                                                 f"calibration, which failed: {ax.diagnosis}")
        axial_start = AxialStart(ax.camera, ax.cam_from_target.R, ax.cam_from_target.t)
    posed, scale, table, R0, t0, f_px, depth, start, fold_of, keep, starts = _problem(pixels, points, cen, model, opts,
                                                                                     start_cache, fn, axial_start,
                                                                                     fold_starts)
    # the corners fitted and scored: all but the central start's rejected gross outliers
    kept = _rows(table, keep)
    folds = len(np.unique(fold_of))
    weights = opts.smoothness_grid if opts.smoothness_grid is not None and folds >= 2 else (opts.smoothness,)

    def prior(w: float) -> PixelPrior:
        return PixelPrior(start, f_px, depth, w, observed=kept.pixels, free_axis=opts.free_axis,
                          anchored=opts.start == "axial")

    fits, cv, first = {}, {}, {}  # first: the first-fold RMS of the weights screened out by it
    if len(weights) > 1 and starts is not None:
        # the folds alone choose the weight (each from its own start: no fit on every view needed,
        # the held-out views posed from the start's poses, as in first_fold_errors): the first fold
        # of every weight, then the other folds of the WEIGHT_FINALISTS best on it
        unfit = {w: AdjustResult(prior(w), R0, t0, np.zeros(0), 0.0, 0, False) for w in weights}
        e0 = {w: heldout_errors(unfit[w], table, fold_of, opts.max_iterations, folds=[0], keep=keep, starts=starts)
              for w in weights}
        first = _common_rms(e0)
        finalists = sorted(weights, key=first.get)[:WEIGHT_FINALISTS]
        for w in weights:
            if w in finalists:
                e = heldout_errors(unfit[w], table, fold_of, opts.max_iterations, folds=np.unique(fold_of)[1:],
                                   keep=keep, starts=starts)
                cv[w] = np.where(fold_of[table.view] == 0, e0[w], e)
        first = {w: r for w, r in first.items() if w not in cv}
    elif len(weights) > 1:  # the folds start from the fit on every view at their weight
        for w in weights:
            fits[w] = _fit(prior(w), kept, R0, t0, opts)
            cv[w] = heldout_errors(fits[w], table, fold_of, opts.max_iterations, keep=keep)
    smoothness = min(cv, key=_common_rms(cv).get) if cv else weights[0]
    res = fits[smoothness] if smoothness in fits else _fit(prior(smoothness), kept, R0, t0, opts)
    # every corner's error (the rejected ones too, as the central route's), and the central start's
    # training RMS on the corners fitted (what the fit is compared with)
    errors, cen_rms = res.errors_px, cen.rms_px
    if keep is not None:
        errors = _errors(res.model.with_observed(table.pixels), table, res.R, res.t)
        cen_rms = _rms(np.concatenate([cen.view_errors_px[j] for j in posed])[keep])
    m_fit, R_fit, t_fit = res.model.model, res.R, res.t
    if m_fit.axial:  # the documented frame: the axis is z through the origin
        m_fit, R_fit, t_fit = axis_frame(m_fit, R_fit, t_fit)
    fit = replace(res, model=scaled_lengths(m_fit, scale), R=R_fit, t=t_fit * scale, errors_px=errors)
    # scored like the central candidates: training RMS, and held out over views
    e_cv = cv.get(smoothness, np.full(len(table.pixels), np.nan))
    # a fit that reprojects worse than its start is refused (UNDETERMINED, below): its folds are not run
    worse = not _rms(res.errors_px) <= UNDETERMINED_RATIO * cen_rms + 1e-9
    if opts.heldout and not cv and folds >= 2 and not worse:
        e_cv = heldout_errors(res, table, fold_of, opts.max_iterations, keep=keep, starts=starts)
    if details is not None:
        details.update(heldout_errors=e_cv, views=posed[table.view])
    held_out = bool(cv) or not np.isnan(e_cv).all()
    own = CandidateScore(model, len(start.params), _rms(errors), chosen=True, smoothness=smoothness,
                         heldout_total=len(table.pixels) if held_out else 0,
                         **_heldout_fields(e_cv, table.view, len(table.pixels) - len(kept.pixels) if held_out else 0),
                         setting={"refit": f"knots={opts.knots}", "central": "grid=central",
                                  "axial": f"start=kannala-brandt-axial knots={AXIAL_START_KNOTS}"}[opts.start] +
                         f" smoothness={smoothness:g}" + (
                             " (cross-validated: " + ", ".join(f"{w:g}: {e:.4g} px" for w, e in _common_rms(cv).items())
                             + "".join(f"; {w:g}: first fold {e:.4g} px" for w, e in first.items()) + ")"
                             if cv else ""))
    scores = tuple(replace(c, chosen=False) for c in cen.candidates) + (own,)
    notes = [f"{model} started from the central spline calibration (training RMS {cen.rms_px:.4g} px) and adjusted "
             f"with the poses; its frame: the central start's (see raycam.calib.corners_noncentral)"
             if opts.start != "axial" else
             f"{model} started from the lines and poses of an axial parametric calibration "
             f"({axial_start.camera.MODEL}), its prior pulling towards them, and adjusted with the poses; its frame: "
             f"that calibration's (see raycam.calib.corners_noncentral)"]
    # the table holds the posed views only: rebuild the result over all views (those the central
    # start left out on purpose, model="auto"'s comparison on a subset, not named as not posed);
    # the rejected gross outliers named as the central route names them (CORNERS_REJECTED)
    compared = set(cen.compared_views)
    omitted = frozenset(j for j, n in enumerate(names) if compared and n not in compared)
    done = _ResultViews(table, np.arange(len(posed)), list(posed), names, pixels, points, size, units, scale, False,
                        rejected=None if keep is None else (~keep, True), omitted=omitted)
    # the central start's warnings stand, but those about its own fit's corners and covariance:
    # CORNERS_REJECTED is named again by _result where this fit left corners out, and said to be
    # kept where it did not (a line field may explain a corner a central model cannot)
    warn = [x for x in cen.warnings if x not in ("CORNERS_REJECTED", "INTRINSICS_UNCERTAIN")]
    if keep is None and "CORNERS_REJECTED" in cen.warnings:
        warn.append("CORNERS_REJECTED")
        notes.append("the central start found gross outliers (CORNERS_REJECTED; its diagnosis names them); this fit "
                     "keeps every corner (the start's reject_outliers was False)")
    # the fit's own determinacy (raycam.calib.determinacy), under the cost and gauge it was adjusted with
    pred = None if worse else predicted_heldout(res.model, kept, res.R, res.t)
    if pred is not None and pred.uncertain:
        warn.append("INTRINSICS_UNCERTAIN")
        notes.append(pred.note(model))
    out = _result(AdjustResult(fit.model, fit.R, fit.t / scale, fit.errors_px, fit.cost, fit.iterations,
                               fit.converged), done, warn, notes, scores, model)
    if out.success and worse:
        rest = out.diagnosis.removeprefix(f"model {model} chosen by cross-validated held-out error; ")  # not chosen
        out = replace(out, status=UNDETERMINED,
                      diagnosis=f"the {model} fit reprojects the training corners worse ({_rms(res.errors_px):.4g} px) "
                                f"than its central start ({cen_rms:.4g} px): not a calibration; " + rest)
    return out
