r"""Exponential and linear fits of the chaotic fraction against energy (paper, section 4, Figure 7).

The paper fits the growth of the chaotic fraction :math:`\mathcal C` from the minimum of the
potential to the first index-1 saddle with :math:`\mathcal A e^{\mathcal B x}`, and its decay above
the maximum :math:`\mathcal H_4` with :math:`\mathcal A e^{-\mathcal B x}`, against a linear model
:math:`Mx + N`, with :math:`x = \mathcal H_0` and the coefficient of determination

.. math::

    R^2 = 1 - \frac{\sum_k (y_k - \hat y_k)^2}{\sum_k (y_k - \bar y)^2}

(computed on the fraction itself, not its logarithm).  The exponential is fitted by nonlinear
least squares (SciPy's ``curve_fit``), started from the log-linear fit of the positive values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import curve_fit

from . import _validate
from .model import DoublePendulum

__all__ = ["Fit", "r_squared", "fit_exponential", "fit_linear", "growth_window", "decay_window", "fit_table",
           "fraction_interval", "BinomialGrowth", "fit_binomial_growth"]


@dataclass(frozen=True)
class Fit:
    """A fitted model: ``kind`` ("exp_growth", "exp_decay" or "linear"), parameters, R², points used.

    ``B_se`` (exponentials only): the standard error of the rate ``B`` from the least-squares
    covariance, with the residual variance as the noise level (NaN where it cannot be estimated).
    """

    kind: str
    A: float
    B: float
    r2: float
    n: int
    B_se: float = float("nan")

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        if self.kind == "exp_growth":
            return self.A * np.exp(self.B * x)
        if self.kind == "exp_decay":
            return self.A * np.exp(-self.B * x)
        return self.A * x + self.B

    def formula(self) -> str:
        if self.kind == "exp_growth":
            return f"{self.A:.4g} exp({self.B:.4g} x)"
        if self.kind == "exp_decay":
            return f"{self.A:.4g} exp(-{self.B:.4g} x)"
        return f"{self.A:.4g} x + {self.B:.4g}"


def r_squared(y, y_hat) -> float:
    """Coefficient of determination of predictions ``y_hat`` for data ``y``."""
    y = np.asarray(y, dtype=float)
    y_hat = np.asarray(y_hat, dtype=float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum((y - y_hat) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")  # undefined for constant data


def _xy(x, y):
    x = np.asarray(_validate.finite_array("x", x), dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.size} and {y.size}")
    keep = np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 3:
        raise ValueError(f"need at least 3 finite points to fit, got {x.size}")
    return x, y


def fit_linear(x, y) -> Fit:
    """Least-squares line ``M x + N`` (returned as A = M, B = N)."""
    x, y = _xy(x, y)
    m, n = np.polyfit(x, y, 1)
    return Fit("linear", float(m), float(n), r_squared(y, m * x + n), int(x.size))


def fit_exponential(x, y, kind="exp_decay") -> Fit:
    """Nonlinear least squares ``A exp(B x)`` (``exp_growth``) or ``A exp(-B x)`` (``exp_decay``).

    With fewer than two positive values (e.g. a regime where every sampled orbit is regular) there is
    no exponential to fit: the result has NaN parameters and R².
    """
    if kind not in ("exp_growth", "exp_decay"):
        raise ValueError(f"kind must be 'exp_growth' or 'exp_decay', got {kind!r}")
    x, y = _xy(x, y)
    sign = 1.0 if kind == "exp_growth" else -1.0
    pos = y > 0
    if pos.sum() < 2:
        return Fit(kind, float("nan"), float("nan"), float("nan"), int(x.size))
    slope, icpt = np.polyfit(x[pos], np.log(y[pos]), 1)
    # fit in a shifted variable for conditioning, then shift back: A e^{sB(x - x0)} = (A e^{-sB x0}) e^{sBx}
    x0 = float(np.mean(x))

    def model(xx, a, b):
        return a * np.exp(sign * b * (xx - x0))

    p0 = (float(np.exp(icpt + slope * x0)), float(sign * slope))
    import warnings

    from scipy.optimize import OptimizeWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        try:
            (a, b), cov = curve_fit(model, x, y, p0=p0, maxfev=20000)
            b_se = float(np.sqrt(cov[1, 1])) if np.isfinite(cov[1, 1]) and cov[1, 1] >= 0 else float("nan")
        except RuntimeError:  # no convergence: keep the log-linear estimate
            (a, b), b_se = p0, float("nan")
    big_a = float(a * np.exp(-sign * b * x0))
    fit = Fit(kind, big_a, float(b), 0.0, int(x.size))
    return Fit(kind, big_a, float(b), r_squared(y, fit(x)), int(x.size), b_se)


def growth_window(pend: DoublePendulum):
    """Energies of the growth regime: from H1 to the first index-1 saddle, min(H2, H3)."""
    h1, h2, h3, _ = pend.critical_energies()
    return h1, min(h2, h3)


def decay_window(pend: DoublePendulum):
    """Energies of the decay regime: above the maximum H4 (upper end open)."""
    return pend.critical_energies()[3], np.inf


def fit_table(levels, alpha=1.0, indicator="S", regimes=("growth", "decay"), min_levels=4):
    """The paper's tables of Figure 7: exponential and linear fits for every sigma of a sweep.

    Parameters
    ----------
    levels : DataFrame
        Level summaries (:func:`ldpend.sweep.read_levels`).
    alpha : float
        The length ratio; every sigma stored for it is fitted.
    indicator : str
        Whose chaotic fraction (``fraction_<indicator>``).
    regimes : sequence of {"growth", "decay"}
        :func:`growth_window` and :func:`decay_window`.
    min_levels : int
        Regimes with fewer stored levels are left out (a sweep still running).

    Returns
    -------
    DataFrame
        One row per (sigma, regime): ``A, B, B_se, R2_exp`` of :math:`A e^{\\pm B x}` (``B_se``:
        the standard error of ``B``, :class:`Fit`), ``M, N, R2_lin`` of :math:`M x + N`, and the
        number of levels used.
    """
    rows = []
    lv = levels[levels["alpha"] == alpha]
    col = f"fraction_{indicator}"
    for sigma, part in lv.groupby("sigma"):
        pend = DoublePendulum(alpha, float(sigma))
        for regime in regimes:
            lo, hi = growth_window(pend) if regime == "growth" else decay_window(pend)
            win = part[(part["energy"] > lo) & (part["energy"] < hi)].sort_values("energy")
            if len(win) < min_levels:
                continue
            x, y = win["energy"].to_numpy(), win[col].to_numpy()
            e = fit_exponential(x, y, "exp_growth" if regime == "growth" else "exp_decay")
            lin = fit_linear(x, y)
            rows.append({"sigma": float(sigma), "regime": regime, "levels": len(win), "A": e.A, "B": e.B,
                         "B_se": e.B_se, "R2_exp": e.r2, "M": lin.A, "N": lin.B, "R2_lin": lin.r2})
    return pd.DataFrame(rows)


def fraction_interval(k, n, confidence=0.95):
    """Exact (Clopper–Pearson) interval of a chaotic fraction: ``k`` chaotic of ``n`` classified points.

    Returns ``(low, high)`` arrays (SciPy's ``binomtest(...).proportion_ci(method="exact")``); with
    ``k = 0`` the upper end is :math:`1 - (\\tfrac{1 - c}{2})^{1/n}` (about 3.7/n at 95 %).
    """
    from scipy.stats import binomtest

    k = np.atleast_1d(np.asarray(k))
    n = np.atleast_1d(np.asarray(n))
    if k.shape != n.shape or np.any(n < 1) or np.any(k < 0) or np.any(k > n) or \
            np.any(k != np.round(k)) or np.any(n != np.round(n)):
        raise ValueError("k and n must be integer arrays of one shape with 0 <= k <= n and n >= 1")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    ci = [binomtest(int(a), int(b)).proportion_ci(confidence_level=confidence, method="exact") for a, b in zip(k, n)]
    return np.array([c.low for c in ci]), np.array([c.high for c in ci])


@dataclass(frozen=True)
class BinomialGrowth:
    """Maximum-likelihood fit of :math:`P(\\text{chaotic}) = A e^{B x}` to counts (:func:`fit_binomial_growth`).

    ``A``, ``B`` and ``B_se`` (from the observed information); ``B_low``, ``B_high`` its 95 %
    Wald interval; ``n_levels``, ``n_points``, ``n_chaotic``; ``reason`` says why there is no fit
    (NaN parameters) when the counts cannot determine one.
    """

    A: float
    B: float
    B_se: float
    B_low: float
    B_high: float
    n_levels: int
    n_points: int
    n_chaotic: int
    reason: str = ""

    def __call__(self, x):
        return self.A * np.exp(self.B * np.asarray(x, dtype=float))


def fit_binomial_growth(x, k, n) -> BinomialGrowth:
    r"""Fit the growth of the chaotic fraction with energy to the counts themselves (paper, Figure 7A).

    Each level ``i`` at energy :math:`x_i` has :math:`k_i` chaotic of :math:`n_i` classified
    points, a binomial draw with probability :math:`p_i = A e^{B x_i}` (a log-link binomial
    model); :math:`A, B` maximise
    :math:`\sum_i k_i \log p_i + (n_i - k_i) \log(1 - p_i)`.  Unlike a least-squares fit of the
    fractions, this weighs each level by its sample size and gives a standard error of
    :math:`B` from the observed information
    :math:`\sum_i w_i\,(1, x_i)^T (1, x_i)`, :math:`w_i = (n_i - k_i)\,p_i / (1 - p_i)^2`.

    With fewer than two levels holding chaotic points the rate is not determined (every level
    empty: the counts only bound each fraction, :func:`fraction_interval`); the result then has
    NaN parameters and a ``reason``.
    """
    from scipy.optimize import minimize

    x = np.asarray(_validate.finite_array("x", x), dtype=float).ravel()
    k = np.asarray(k, dtype=float).ravel()
    n = np.asarray(n, dtype=float).ravel()
    if not (x.shape == k.shape == n.shape) or x.size < 2:
        raise ValueError("x, k and n must have one length >= 2")
    fraction_interval(k, n)  # validates the counts
    base = dict(n_levels=int(x.size), n_points=int(n.sum()), n_chaotic=int(k.sum()))
    nan = float("nan")
    if int((k > 0).sum()) < 2:
        return BinomialGrowth(nan, nan, nan, nan, nan, **base,
                              reason=f"{int((k > 0).sum())} of {x.size} levels hold a chaotic point: the rate is not "
                                     "determined")
    x0 = float(np.mean(x))
    xs = x - x0

    def nll(theta):
        eta = theta[0] + theta[1] * xs
        if np.any(eta >= 0):
            return 1e300
        return -float(np.sum(k * eta + (n - k) * np.log1p(-np.exp(eta))))

    f = (k + 0.5) / (n + 1.0)
    slope, icpt = np.polyfit(xs, np.log(f), 1)
    res = minimize(nll, np.array([min(icpt, -1e-3), slope]), method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-10, "maxiter": 20000})
    a, b = res.x
    p = np.exp(a + b * xs)
    w = (n - k) * p / (1 - p) ** 2
    info = np.array([[np.sum(w), np.sum(w * xs)], [np.sum(w * xs), np.sum(w * xs**2)]])
    try:
        b_se = float(np.sqrt(np.linalg.inv(info)[1, 1]))
    except np.linalg.LinAlgError:
        b_se = nan
    return BinomialGrowth(float(np.exp(a - b * x0)), float(b), b_se, float(b - 1.96 * b_se), float(b + 1.96 * b_se),
                          **base)
