r"""The paper's claims about where chaos is largest, checked on a table of maxima (paper, section 4, Figure 5).

The paper reads Figure 5 (the maximum chaotic fraction over energy of each (α, σ)) as:

* for every σ the maximum over α is at α = 1, and the fraction decreases away from α = 1;
* for α > 1 there is more chaos for smaller σ, for α < 1 for larger σ.

:func:`fig5_claims` tests each statement on a table of maxima (:func:`ldpend.figures.max_chaos_map`)
twice: strictly, and allowing every comparison two standard errors of the difference of two
maxima, :math:`2\sqrt{s_a^2 + s_b^2}` with :math:`s = \sqrt{f(1-f)/n}` the binomial standard
error of a fraction :math:`f` of ``n`` points.  The binomial error ignores the threshold's own
variability (:func:`ldpend.threshold.bootstrap_levels`) and the selection of a maximum, so
"within 2 s.e." is a lenient reading.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import _validate

__all__ = ["fig5_claims"]


def _tol(a, b):
    """Two standard errors of the difference of two maxima."""
    return 2.0 * np.sqrt(a**2 + b**2)


def fig5_claims(peak: pd.DataFrame, n_points: int):
    """The paper's claims on the maxima of Figure 5, strictly and within two standard errors.

    Parameters
    ----------
    peak : DataFrame
        One row per (α, σ) pair with columns ``alpha, sigma, max_fraction`` (the table of
        :func:`ldpend.figures.max_chaos_map`).
    n_points : int
        Points per level behind each fraction (for the binomial standard errors).

    Returns
    -------
    table : DataFrame
        The maxima, rows σ, columns α.
    claims : DataFrame
        One row per claim tested: ``claim`` (its statement for one σ or one α), ``strict``,
        ``within 2 s.e.`` and ``detail`` (the arg-max, the values, a Spearman correlation).
        A σ row is tested when it holds α = 1 and at least three α; an α column (α ≠ 1) when it
        holds at least three σ.
    """
    from scipy.stats import spearmanr

    n_points = _validate.positive_int("n_points", n_points)
    missing = {"alpha", "sigma", "max_fraction"} - set(peak.columns)
    if missing:
        raise ValueError(f"peak lacks column(s) {sorted(missing)} (a max_chaos_map table is expected)")
    f = peak["max_fraction"].to_numpy(dtype=float)
    if np.any((f < 0) | (f > 1)):
        raise ValueError("max_fraction must lie in [0, 1]")
    peak = peak.assign(se=np.sqrt(f * (1 - f) / n_points))
    table = peak.pivot(index="sigma", columns="alpha", values="max_fraction")
    se = peak.pivot(index="sigma", columns="alpha", values="se")
    claims = []
    for sigma, row in table.iterrows():
        row, s = row.dropna(), se.loc[sigma].dropna()
        if 1.0 not in row.index or len(row) < 3:
            continue
        best = row.idxmax()
        left, right = list(row[row.index <= 1.0].items()), list(row[row.index >= 1.0].items())
        steps_ok = all(a - b <= _tol(s[i], s[j]) for (i, a), (j, b) in zip(left[:-1], left[1:])) and \
            all(b - a <= _tol(s[i], s[j]) for (i, a), (j, b) in zip(right[:-1], right[1:]))
        claims.append({"claim": f"sigma = {sigma:g}: maximum at alpha = 1", "strict": bool(row[1.0] >= row.max()),
                       "within 2 s.e.": bool(row.max() - row[1.0] <= _tol(s[best], s[1.0])),
                       "detail": f"argmax alpha = {best:g}" + (" (tied)" if (row == row.max()).sum() > 1 else "")})
        claims.append({"claim": f"sigma = {sigma:g}: decreases away from alpha = 1",
                       "strict": bool(pd.Series([a for _, a in left]).is_monotonic_increasing
                                      and pd.Series([a for _, a in right]).is_monotonic_decreasing),
                       "within 2 s.e.": bool(steps_ok), "detail": " ".join(f"{v:.2f}" for v in row)})
    for alpha in table.columns:
        col, s = table[alpha].dropna(), se[alpha].dropna()
        if alpha == 1.0 or len(col) < 3:
            continue
        sign = -1 if alpha > 1 else 1  # alpha > 1: more chaos for smaller sigma; alpha < 1: for larger sigma
        items = list(col.items())
        steps_ok = all(sign * (b - a) >= -_tol(s[i], s[j]) for (i, a), (j, b) in zip(items[:-1], items[1:]))
        rho = spearmanr(np.log2(col.index), col.to_numpy()).statistic if col.nunique() > 1 else np.nan
        claims.append({"claim": f"alpha = {alpha:g} {'>' if alpha > 1 else '<'} 1: more chaos for "
                                f"{'smaller' if alpha > 1 else 'larger'} sigma",
                       "strict": bool(col.is_monotonic_decreasing if alpha > 1 else col.is_monotonic_increasing),
                       "within 2 s.e.": bool(steps_ok),
                       "detail": f"Spearman rho(log sigma, max) = {rho:+.2f}: " + " ".join(f"{v:.2f}" for v in col)})
    return table, pd.DataFrame(claims, columns=["claim", "strict", "within 2 s.e.", "detail"])
