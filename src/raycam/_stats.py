"""Closed forms of the few statistical quantiles raycam needs, without importing scipy.stats.

``import scipy.stats`` costs about 1 s on a warm disk and 9 s on a cold one (measured: the
first robust relative pose of a process); the quantiles below are the same numbers, from
NumPy (the binomial tail) or scipy.special (the chi-square, as scipy.stats computes it).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["binomial_isf", "chi2_ppf", "chi2_sf"]


def binomial_isf(alpha: float, m: int, p: float) -> int:
    """The smallest k in [0, m] with ``P(X > k) <= alpha`` for X ~ Binomial(m, p), 0 < alpha < 1.

    The same number as ``scipy.stats.binom.isf(alpha, m, p)`` (but at exact ties of the tail
    with ``alpha``), summed in closed form from the probability mass function (log-binomial
    coefficients by a running sum, the upper tail added from its smallest terms).
    """
    m = int(m)
    if p <= 0.0 or m == 0:
        return 0
    if p >= 1.0:
        return m
    j = np.arange(m, dtype=np.float64)
    log_c = np.concatenate(([0.0], np.cumsum(np.log((m - j) / (j + 1.0)))))  # log C(m, j), j = 0..m
    jj = np.arange(m + 1, dtype=np.float64)
    log_pmf = log_c + jj * math.log(p) + (m - jj) * math.log1p(-p)
    w = np.exp(log_pmf - log_pmf.max())
    tail = np.cumsum(w[::-1])[::-1] / w.sum()  # tail[j] = P(X >= j)
    sf = np.append(tail[1:], 0.0)  # sf[k] = P(X > k)
    return int(np.argmax(sf <= alpha))


def chi2_ppf(q: float, dof: float) -> float:
    """``scipy.stats.chi2.ppf(q, dof)`` for 0 <= q <= 1, as scipy computes it (bit for bit)."""
    from scipy.special import gammaincinv

    return float(2.0 * gammaincinv(dof / 2.0, q))


def chi2_sf(x: float, dof: float) -> float:
    """``scipy.stats.chi2.sf(x, dof)`` for x >= 0, as scipy computes it (bit for bit)."""
    from scipy.special import chdtrc

    return float(chdtrc(dof, x))
