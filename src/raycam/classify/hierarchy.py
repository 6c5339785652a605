"""The camera hierarchy of seed Table 1 and the selection of the class that explains a ray set.

A class is the set of lines (rays) meeting given points and lines. In the 4-dimensional space
of lines it is a family of dimension ``dim``; a ray has ``codim = 4 - dim`` residual components
with respect to it; its entities have ``n_params`` degrees of freedom:

==================== ================================ === ===== ========
class                entities (Table 1)               dim codim n_params
==================== ================================ === ===== ========
single-ray           2 points                         0   4     4
central-1d           1 point, 1 line                  1   3     5
central              1 point                          2   2     3
noncentral-1d        3 coplanar lines, no common pt   2   2     3
two-coplanar-lines   2 coplanar lines                 2   2     5
x-slit               2 skew lines                     2   2     8
axial                1 line                           3   1     4
noncentral           none                             4   0     0
==================== ================================ === ===== ========

Selection is a chi-square goodness-of-fit test per class followed by Occam's rule. With
``e_i`` the residual norm of ray i (scene units), ``chi2 = sum_i e_i^2 / sigma^2`` follows
chi-square with ``dof = codim N - n_params`` degrees of freedom when the rays belong to the
class and carry the documented noise. A class is *accepted* when its fit is valid and
``chi2 / (1 + tol)^2 <= chi2.ppf(1 - alpha, dof)``: the residuals are consistent with a noise
level of at most ``(1 + tol) sigma`` at significance ``alpha`` (the level-alpha test of that
composite hypothesis). The selected class is the simplest accepted one, in the order
(dim, n_params, chi2 / dof); non-central (no constraint) is always accepted.
docs/classify.md explains the choice (and why not GRIC).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from .._stats import chi2_ppf, chi2_sf
from .._validate import check_options
from . import fits
from .fits import Fit, Frame

__all__ = ["ClassSpec", "CLASSES", "CLASS_NAMES", "ClassifyOptions", "CandidateFit", "Classification", "select"]


@dataclass(frozen=True)
class ClassSpec:
    """One class of seed Table 1: its name, description, sizes and entity fit."""

    name: str
    entities: str
    dim: int
    n_params: int
    fit: Callable[[Frame, float], Fit] | None

    @property
    def codim(self) -> int:
        return 4 - self.dim


CLASSES: tuple[ClassSpec, ...] = (
    ClassSpec("single-ray", "2 points", 0, 4, fits.fit_single_ray),
    ClassSpec("central-1d", "1 point and 1 line", 1, 5, fits.fit_central_1d),
    ClassSpec("central", "1 point", 2, 3, fits.fit_central),
    ClassSpec("noncentral-1d", "3 coplanar lines without a common point", 2, 3, fits.fit_plane),
    ClassSpec("two-coplanar-lines", "2 coplanar lines", 2, 5, fits.fit_two_coplanar_lines),
    ClassSpec("x-slit", "2 skew lines", 2, 8, fits.fit_x_slit),
    ClassSpec("axial", "1 line", 3, 4, fits.fit_axial),
    ClassSpec("noncentral", "none", 4, 0, None),
)
CLASS_NAMES: tuple[str, ...] = tuple(c.name for c in CLASSES)
_SPEC = {c.name: c for c in CLASSES}

# What the residual of a class measures, for the summary.
_WHAT = {
    "single-ray": "the best single line (its two points)",
    "central-1d": "the best centre and plane",
    "central": "the best centre",
    "noncentral-1d": "the best plane",
    "two-coplanar-lines": "the best pair of coplanar lines",
    "x-slit": "the best two slits",
    "axial": "the best axis",
}


@dataclass(frozen=True)
class CandidateFit:
    """The fit of one class, in scene units.

    Attributes:
        name: class name.
        points: (k,3) finite points (scene frame).
        points_at_infinity: (j,3) unit directions of points at infinity (e.g. the centre of
            an orthographic camera).
        lines: (l,6) lines [d, m] (scene frame, |d| = 1); a row with d = 0 is the line at
            infinity of the planes with normal m (rays meet it iff they are parallel to them).
        rms: sqrt(mean_i e_i^2): the RMS over rays of the ray-to-entities residual norm
            (for one point or one line: the RMS ray-entity distance), scene units.
        rms_sigma: rms / sigma.
        expected_rms_sigma: sqrt(codim): the value of rms_sigma under noise alone.
        chi2: sum_i e_i^2 / sigma^2.
        dof: codim N - n_params (degrees of freedom of chi2 under noise alone).
        p_value: chi-square tail probability of chi2 at sigma (NaN when dof <= 0).
        threshold: the largest accepted chi2: ``(1 + tol)^2 chi2.ppf(1 - alpha, dof)``.
        valid: the fit is a proper instance of the class (False for an x-slit whose slits
            are coplanar or coincident within SKEW_Z standard errors: a degenerate fit).
        accepted: valid, dof > 0 and chi2 <= threshold (always True for non-central).
    """

    name: str
    points: NDArray[np.float64]
    points_at_infinity: NDArray[np.float64]
    lines: NDArray[np.float64]
    rms: float
    rms_sigma: float
    expected_rms_sigma: float
    chi2: float
    dof: int
    p_value: float
    threshold: float
    valid: bool
    accepted: bool


@dataclass(frozen=True)
class Classification:
    """Result of :func:`raycam.classify.classify`.

    Attributes:
        name: the selected class (one of ``CLASS_NAMES``).
        points, points_at_infinity, lines: the entities of the selected class (see
            :class:`CandidateFit`).
        candidates: the fit of every class, in the order of ``CLASSES``.
        nearest_simpler: among the classes simpler than the selected one (earlier in the
            order (dim, n_params)), the one whose RMS residual is closest to its noise-only
            value (None for single-ray); the measured deviation from it is in
            ``candidate(nearest_simpler)``.
        sigma: the noise level used (scene units).
        scene_scale: the length used for angular residuals (scene units).
        n_rays: number of rays.
    """

    name: str
    points: NDArray[np.float64]
    points_at_infinity: NDArray[np.float64]
    lines: NDArray[np.float64]
    candidates: tuple[CandidateFit, ...]
    nearest_simpler: str | None
    sigma: float
    scene_scale: float
    n_rays: int

    def candidate(self, name: str) -> CandidateFit:
        """The fit of class ``name``."""
        for c in self.candidates:
            if c.name == name:
                return c
        raise ValueError(f"Classification.candidate: name must be one of {', '.join(map(repr, CLASS_NAMES))}, got {name!r}")

    @property
    def summary(self) -> str:
        return str(self)

    def __str__(self) -> str:
        spec = _SPEC[self.name]
        parts = [f"{self.name} ({spec.entities}; {self.n_rays} rays, sigma {self.sigma:.3g})"]
        if self.name != "noncentral":
            c = self.candidate(self.name)
            parts.append(f"RMS residual {c.rms:.3g} = {c.rms_sigma:.2f} sigma (noise alone: {c.expected_rms_sigma:.2f})")
        for e in self.points_at_infinity:
            parts.append(f"point at infinity in direction ({e[0]:.4g}, {e[1]:.4g}, {e[2]:.4g}) (rays parallel)")
        for L in self.lines:
            if not np.any(L[:3]):
                parts.append(f"line at infinity of the planes with normal ({L[3]:.4g}, {L[4]:.4g}, {L[5]:.4g})")
        if self.nearest_simpler is not None:
            s = self.candidate(self.nearest_simpler)
            parts.append(f"nearest simpler class: {s.name}, RMS distance of rays from {_WHAT[s.name]} "
                         f"{s.rms:.3g} = {s.rms_sigma:.1f} sigma (noise alone: {s.expected_rms_sigma:.2f})")
            if s.name != "central" and _SPEC[self.name].dim > _SPEC["central"].dim:
                c = self.candidate("central")
                parts.append(f"from the best centre: {c.rms:.3g} = {c.rms_sigma:.1f} sigma")
        return "; ".join(parts)


@dataclass(frozen=True)
class ClassifyOptions:
    """Options of :func:`raycam.classify.classify`.

    Attributes:
        alpha: significance of the chi-square test of each class (probability of rejecting
            the true class when sigma is right), in (0, 0.5).
        sigma_tolerance: relative uncertainty of the given sigma, >= 0: a class is accepted if
            its residuals are consistent with a noise level up to (1 + tol) sigma. It keeps a
            large ray set (where the test resolves a few per cent of sigma) from rejecting the
            true class for a slightly misjudged sigma; 0 gives the plain test.
    """

    alpha: float = 1e-3
    sigma_tolerance: float = 0.15

    def __post_init__(self) -> None:
        check_options(self)
        if not 0.0 < self.alpha < 0.5:
            raise ValueError(f"ClassifyOptions: alpha must be in (0, 0.5), got {self.alpha!r}")
        if not self.sigma_tolerance >= 0.0:
            raise ValueError(f"ClassifyOptions: sigma_tolerance must be >= 0, got {self.sigma_tolerance!r}")


def select(fr: Frame, sigma: float, options: ClassifyOptions = ClassifyOptions()) -> Classification:
    """Fit every class to the rays of ``fr`` and select the simplest accepted class."""
    n, s = fr.n, fr.scale
    widen = (1.0 + options.sigma_tolerance) ** 2
    cands = []
    for spec in CLASSES:
        if spec.fit is None:
            e2 = np.zeros(n)
            f = Fit(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 6)), e2)
        else:
            f = spec.fit(fr, sigma / s)
            e2 = f.sq_residuals * s * s
        x2 = e2 / (sigma * sigma)
        dof = spec.codim * n - spec.n_params
        rms = float(np.sqrt(e2.mean()))
        cands.append(CandidateFit(
            name=spec.name,
            points=fr.to_scene_points(f.points),
            points_at_infinity=f.points_at_infinity.copy(),
            lines=fr.to_scene_lines(f.lines),
            rms=rms,
            rms_sigma=rms / sigma,
            expected_rms_sigma=math.sqrt(spec.codim),
            chi2=float(x2.sum()),
            dof=dof,
            p_value=chi2_sf(x2.sum(), dof) if dof > 0 else float("nan"),
            threshold=(t := widen * chi2_ppf(1.0 - options.alpha, dof) if dof > 0 else float("nan")),
            valid=f.valid,
            accepted=spec.fit is None or (f.valid and dof > 0 and float(x2.sum()) <= t),
        ))

    def per_dof(c: CandidateFit) -> float:
        return c.chi2 / c.dof if c.dof > 0 else 0.0

    order = sorted(range(len(CLASSES)), key=lambda i: (CLASSES[i].dim, CLASSES[i].n_params, per_dof(cands[i])))
    best = next(cands[i] for i in order if cands[i].accepted)
    simpler = [cands[i] for i in order[:order.index(CLASS_NAMES.index(best.name))] if cands[i].valid]
    # the nearest simpler class: the smallest residual relative to the noise-only value
    nearest = min(simpler, key=lambda c: c.rms_sigma / c.expected_rms_sigma).name if simpler else None
    return Classification(
        name=best.name, points=best.points, points_at_infinity=best.points_at_infinity, lines=best.lines,
        candidates=tuple(cands), nearest_simpler=nearest, sigma=sigma, scene_scale=s, n_rays=n,
    )
