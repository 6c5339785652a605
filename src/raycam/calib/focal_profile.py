"""Is the focal length determined? A profile-likelihood test of a parametric corner fit.

Boards shifted between the images but never tilted (one orientation in every view) do not
determine a pinhole's focal length: every view's homography shares ``K r1`` and ``K r2``, so a
family of cameras (f and the board distances together) fits them equally well, and the
adjustment may stop anywhere along it (issue 10 measured f = 5500-49500 px for 500, status OK).
At such a far minimum the noise-fitted board planes look several degrees apart and the local
covariance of f is small, so neither tells; the profile does.

:func:`focal_profile` refits the model with its focal lengths held at :data:`PROFILE_SCALES`
times the fitted ones (the other intrinsics and every pose free, warm-started from the views
re-posed with the scaled camera) and measures each rise of the sum of squared pixel errors in
units of the fit's noise variance (residual sum of squares over its degrees of freedom). Under
the hypothesis "the true focal length is s times the fitted one" the rise is chi-square with
one degree of freedom; when it stays below :data:`PROFILE_QUANTILE`'s quantile at either scale,
the data cannot tell f from s f: :data:`FOCAL_UNDETERMINED`. A rise that rejects both scales
but only mildly gives the profile's standard deviation of log f (its quadratic through the
fit and the lower rise, ``ln s / sqrt(rise)``); above :data:`WEAK_RELATIVE_SD` that is the
warning :data:`FOCAL_WEAKLY_DETERMINED`.

The unified model's focal length near its axis is ``fx / (1 + xi)`` (the parameter ``fx``
alone trades against ``xi``), so that quotient is what is held there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .corner_bundle import CornerTable, adjust

__all__ = ["FOCAL_UNDETERMINED", "FOCAL_WEAKLY_DETERMINED", "PROFILE_SCALES", "PROFILE_QUANTILE",
           "WEAK_RELATIVE_SD", "PROFILE_ITERATIONS", "FocalProfile", "focal_profile"]

#: the failed status when the focal length is not determined
FOCAL_UNDETERMINED = "FOCAL_UNDETERMINED"
#: the warning when it is determined only weakly
FOCAL_WEAKLY_DETERMINED = "FOCAL_WEAKLY_DETERMINED"
#: the focal lengths held at these multiples of the fitted ones
PROFILE_SCALES = (0.5, 2.0)
#: chi-square (1 degree of freedom) quantile a rise must exceed at every scale
PROFILE_QUANTILE = 0.99
#: the profile's standard deviation of ln f above which the focal length is weakly determined
WEAK_RELATIVE_SD = 0.1
#: Levenberg-Marquardt iterations of each held fit (along a degenerate valley the fit crawls:
#: measured at 30, rises of 5-8 noise variances that 100 iterations bring to 2-4)
PROFILE_ITERATIONS = 100
#: relative cost decrease that ends a held fit
PROFILE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class FocalProfile:
    """The outcome of :func:`focal_profile`.

    Attributes:
        scales: the multiples of the fitted focal lengths that were held.
        rises: the rise of the sum of squared pixel errors at each scale, in noise variances
            (negative when the held fit found a lower cost than the fit).
        noise_px: the fit's noise standard deviation (sqrt of the residual sum of squares over
            its degrees of freedom).
        threshold: the chi-square quantile each rise must exceed.
    """

    scales: tuple[float, ...]
    rises: tuple[float, ...]
    noise_px: float
    threshold: float

    @property
    def determined(self) -> bool:
        """Every held scale is rejected (its rise above ``threshold``)."""
        return all(r > self.threshold for r in self.rises)

    @property
    def relative_sd(self) -> float:
        """The profile's standard deviation of ln f, ``ln s / sqrt(rise)`` at the scale of the
        lowest rise (inf when that rise is not positive)."""
        k = int(np.argmin(self.rises))
        r = self.rises[k]
        return abs(math.log(self.scales[k])) / math.sqrt(r) if r > 0 else float("inf")

    @property
    def weak(self) -> bool:
        return self.relative_sd > WEAK_RELATIVE_SD

    def sentence(self) -> str:
        parts = ", ".join(f"{s:g}x: {r:.3g}" for s, r in zip(self.scales, self.rises))
        return (f"refitted with the focal length held at {parts} noise variances of cost rise "
                f"(chi-square quantile {self.threshold:.3g}; noise {self.noise_px:.3g} px)")


class _FocalHeld:
    """A parametric model with its focal lengths held (``fx``, ``fy``; for a model with ``xi``,
    ``fx / (1 + xi)`` and ``fy / (1 + xi)``): its ``params`` are the others, the interface
    :func:`~raycam.calib.corner_bundle.adjust` fits."""

    def __init__(self, model, scale: float):
        names = list(model.param_names)
        self._fx, self._fy = names.index("fx"), names.index("fy")
        self._xi = names.index("xi") if "xi" in names else None
        self._free = [i for i in range(len(names)) if i not in (self._fx, self._fy)]
        p = np.array(model.params, float)
        g = 1.0 + (p[self._xi] if self._xi is not None else 0.0)
        self._held = (scale * p[self._fx] / g, scale * p[self._fy] / g)
        self._p = p
        self.model = model.with_params(self._full(p[self._free]))
        self.width, self.height = model.width, model.height

    def _full(self, free):
        p = self._p.copy()
        p[self._free] = free
        g = 1.0 + (p[self._xi] if self._xi is not None else 0.0)
        p[self._fx], p[self._fy] = self._held[0] * g, self._held[1] * g
        return p

    @property
    def params(self):
        return self.model.params[self._free]

    def with_params(self, params):
        out = object.__new__(_FocalHeld)
        out.__dict__.update(self.__dict__)
        out.model = self.model.with_params(self._full(np.asarray(params, float)))
        return out

    def project(self, points, *, return_jacobian: bool = False):
        out = self.model.project(points, return_jacobian=return_jacobian)
        if not return_jacobian:
            return out
        J = out[3]
        Jf = J[:, :, self._free]
        if self._xi is not None:  # fx, fy move with xi
            k = self._free.index(self._xi)
            Jf[:, :, k] += J[:, :, self._fx] * self._held[0] + J[:, :, self._fy] * self._held[1]
        return (*out[:3], Jf)

    def unproject(self, pixels):
        return self.model.unproject(pixels)


def focal_profile(fit, table: CornerTable, *, scales=PROFILE_SCALES) -> FocalProfile | None:
    """The profile test of the module docstring on a parametric adjustment ``fit`` (``model``
    with ``param_names`` holding ``fx`` and ``fy``, poses ``R``, ``t``, ``errors_px``) of the
    corners ``table``. None when it does not apply (no focal length among the parameters,
    unprojectable corners, no degrees of freedom left)."""
    from scipy.stats import chi2

    from .corners import _pose_views

    model = fit.model
    names = getattr(model, "param_names", ())
    e = fit.errors_px
    dof = 2 * len(e) - len(model.params) - 6 * table.n_views
    if "fx" not in names or "fy" not in names or dof <= 0 or not np.all(np.isfinite(e)):
        return None
    rss = float(np.sum(e * e))
    var = max(rss / dof, 1e-300)
    rises = []
    for s in scales:
        held = _FocalHeld(model, s)
        R, t, _ = _pose_views(held.model, table, fit.R, fit.t, iterations=10)
        ok = np.isfinite(R[:, 0, 0])
        if not ok.all():  # a view the held camera cannot pose: its corners are lost at this scale
            rises.append(float("inf"))
            continue
        res = adjust(held, table, R, t, loss="squared", max_iterations=PROFILE_ITERATIONS,
                     tolerance=PROFILE_TOLERANCE)
        rises.append((float(np.sum(res.errors_px ** 2)) - rss) / var)
    return FocalProfile(tuple(float(s) for s in scales), tuple(rises), math.sqrt(var),
                        float(chi2.ppf(PROFILE_QUANTILE, 1)))
