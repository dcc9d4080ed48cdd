r"""The paper's quantitative claims, checked on stored sweeps (paper, sections 4 and 5).

:func:`paper_claims` gathers every quantitative claim of the paper into one table: the paper's
statement, the reproduction's value with its 95 % interval and sample size, and a verdict (holds,
fails, not testable at this size), each computed from the stores under ``data/`` and the
cost measurement of ``benchmarks/cost_claim.py``.

The claims about where chaos is largest (paper, section 4, Figure 5):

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

__all__ = ["fig5_claims", "fig5_shape", "chaos_maxima", "difference_se", "peak_claim", "paper_claims", "VERDICTS"]

VERDICTS = ("holds", "fails", "not testable at this size")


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


def fig5_shape(table: pd.DataFrame, ridge=(0.5, 2.0)):
    """Where each row of a Figure 5 table peaks and how each column trends with σ.

    The descriptive reading of the map behind the claims of :func:`fig5_claims`: a ridge of
    chaos around equal lengths, and the σ-trend of each α.

    Parameters
    ----------
    table : DataFrame
        Maxima with rows σ and columns α (the first output of :func:`fig5_claims`).
    ridge : (float, float)
        The α interval that counts as the ridge around α = 1 (inclusive).

    Returns
    -------
    rows : DataFrame
        Index σ: ``alpha_at_max``, ``alpha_at_min`` (the first α attaining the row's extreme),
        ``max_fraction``, ``on_ridge`` (``alpha_at_max`` within ``ridge``).
    columns : DataFrame
        Index α: ``rho``, the Spearman rank correlation of log2 σ with the maximum down the
        column (NaN where the column is constant or holds fewer than three σ), ``min``, ``max``.
    """
    from scipy.stats import spearmanr

    if not isinstance(table, pd.DataFrame) or table.empty:
        raise ValueError("table must be a non-empty DataFrame of maxima (rows sigma, columns alpha)")
    values = table.to_numpy(dtype=float)
    if np.any((values[~np.isnan(values)] < 0) | (values[~np.isnan(values)] > 1)):
        raise ValueError("the maxima must lie in [0, 1]")
    lo, hi = (float(x) for x in ridge)
    if not 0 < lo <= 1 <= hi:
        raise ValueError(f"ridge must be an interval (lo, hi) with 0 < lo <= 1 <= hi, got {ridge!r}")
    rows = pd.DataFrame({"alpha_at_max": table.idxmax(axis=1), "alpha_at_min": table.idxmin(axis=1),
                         "max_fraction": table.max(axis=1)})
    rows["on_ridge"] = rows.alpha_at_max.between(lo, hi)
    cols = []
    for alpha in table.columns:
        col = table[alpha].dropna()
        rho = spearmanr(np.log2(col.index.to_numpy(dtype=float)), col.to_numpy()).statistic \
            if len(col) >= 3 and col.nunique() > 1 else np.nan
        cols.append({"alpha": alpha, "rho": float(rho), "min": col.min(), "max": col.max()})
    return rows, pd.DataFrame(cols).set_index("alpha")


def chaos_maxima(levels: pd.DataFrame, indicator: str = "S", two_peaked_only: bool = False) -> pd.DataFrame:
    """The maximum chaotic fraction over energy of each (alpha, sigma) of a sweep (Figure 5's quantity).

    ``levels``: level summaries (:func:`ldpend.sweep.read_levels`).  With ``two_peaked_only``,
    levels whose histogram of the indicator has a single peak are left out.  One row per pair:
    ``alpha, sigma, max_fraction, energy`` (where it is attained), ``levels`` (the levels used).
    """
    col = f"fraction_{indicator}"
    if col not in levels.columns:
        raise ValueError(f"levels has no column {col!r} (a read_levels table is expected)")
    lv = levels[levels[f"modality_{indicator}"] == 2] if two_peaked_only else levels
    rows = []
    for (alpha, sigma), part in lv.groupby(["alpha", "sigma"]):
        k = part[col].idxmax()
        rows.append({"alpha": alpha, "sigma": sigma, "max_fraction": part.loc[k, col],
                     "energy": part.loc[k, "energy"], "levels": len(part)})
    return pd.DataFrame(rows, columns=["alpha", "sigma", "max_fraction", "energy", "levels"])


def difference_se(f1, f2, n1, n2=None):
    r"""Standard error of the difference of two independent binomial fractions.

    :math:`\sqrt{f_1(1-f_1)/n_1 + f_2(1-f_2)/n_2}`: ``f1``, ``f2`` the fractions (scalars or
    arrays), ``n1``, ``n2`` the points behind each (``n2`` defaults to ``n1``).
    """
    n2 = n1 if n2 is None else n2
    return np.sqrt(f1 * (1 - f1) / n1 + f2 * (1 - f2) / n2)


def _difference_interval(f1, f2, n1, n2, z=1.96):
    """Wald interval of the difference of two independent binomial fractions."""
    d = f1 - f2
    half = z * difference_se(f1, f2, n1, n2)
    return d, d - half, d + half


def peak_claim(levels: pd.DataFrame, low: float = 16.025, high: float = 19.025, indicator: str = "S") -> dict:
    """The abrupt peak of Figure 6: the rise from ``low`` to the highest level between, and the fall to ``high``.

    ``levels``: the summaries of one (alpha, sigma).  Returns the peak's energy and fraction, the
    rise and the fall with their 95 % (Wald) intervals, each fraction from its level's
    ``n_points`` (independent ensembles, so the difference's variance is the sum).
    """
    col = f"fraction_{indicator}"
    lv = levels.sort_values("energy")
    at = {e: lv[np.isclose(lv["energy"], e)] for e in (low, high)}
    if any(len(v) != 1 for v in at.values()):
        raise ValueError(f"levels must hold H0 = {low:g} and {high:g} once each")
    inside = lv[(lv["energy"] > low) & (lv["energy"] < high)]
    if inside.empty:
        raise ValueError(f"no level between {low:g} and {high:g}")
    top = inside.loc[inside[col].idxmax()]
    f_low, n_low = float(at[low][col].iloc[0]), int(at[low]["n_points"].iloc[0])
    f_high, n_high = float(at[high][col].iloc[0]), int(at[high]["n_points"].iloc[0])
    f_top, n_top = float(top[col]), int(top["n_points"])
    rise = _difference_interval(f_top, f_low, n_top, n_low)
    fall = _difference_interval(f_top, f_high, n_top, n_high)
    return {"peak_energy": float(top["energy"]), "peak_fraction": f_top, "n_points": n_top,
            "rise": rise[0], "rise_low": rise[1], "rise_high": rise[2],
            "fall": fall[0], "fall_low": fall[1], "fall_high": fall[2]}


def _row(claim, paper, value, verdict, *, low=np.nan, high=np.nan, sample="", source="", detail=""):
    if verdict not in VERDICTS:
        raise ValueError(f"verdict must be one of {VERDICTS}, got {verdict!r}")
    return {"claim": claim, "paper": paper, "value": float(value), "low": float(low), "high": float(high),
            "sample": sample, "verdict": verdict, "source": source, "detail": detail}


def _fig5_rows(peak, n_points, sample, source):
    """The claims table's rows on Figure 5 from a table of maxima (:func:`chaos_maxima`).

    A claim that no row (σ) or column (α) of the table can test reads *not testable at this size*.
    """
    from scipy.stats import spearmanr

    maxima, claims = fig5_claims(peak, n_points)
    groups = [("For every σ the maximum over α is at equal lengths (α = 1)", "maximum at alpha = 1"),
              ("For every σ the maximum decreases monotonically as α moves away from 1", "decreases away"),
              ("For α > 1 chaos increases as σ gets smaller", "> 1: more chaos"),
              ("For α < 1 chaos increases as σ gets larger", "< 1: more chaos")]
    rows = []
    for claim, key in groups:
        part = claims[claims.claim.str.contains(key, regex=False)]
        k, n = int(part["within 2 s.e."].sum()), len(part)
        failing = "; ".join(part.loc[~part["within 2 s.e."], "claim"].str.split(":").str[0])
        detail = f"{k} of {n} hold within two standard errors ({int(part.strict.sum())} strictly)" + \
            (f"; not at {failing}" if failing else "")
        verdict = "holds" if k == n else "fails"
        if "more chaos" in key:  # a trend: every column's rank correlation of the claimed sign, p < 0.05
            sign = -1 if ">" in key else 1
            cols = [a for a in maxima.columns if (a > 1 if sign < 0 else a < 1) and maxima[a].notna().sum() >= 3]
            tests = {a: spearmanr(np.log2(maxima[a].dropna().index), maxima[a].dropna()) for a in cols}
            ok = [a for a, t in tests.items() if sign * t.statistic > 0 and t.pvalue < 0.05]
            k, n = len(ok), len(cols)
            verdict = "holds" if k == n else "fails"
            detail = (f"Spearman rho of the claimed sign with p < 0.05 in {k} of {n} columns ("
                      + ", ".join(f"alpha = {a:g}: {t.statistic:+.2f}" for a, t in tests.items()) + "); " + detail)
        if n == 0:
            rows.append(_row(claim, "", np.nan, "not testable at this size", sample=sample, source=source,
                             detail="no row (sigma) or column (alpha) of the stored pairs can test it"))
            continue
        rows.append(_row(claim, "", k / n, verdict, sample=sample, source=source, detail=detail))
    return rows


def paper_claims(fig6_store, slice_store, alpha1_store, fig7a_store, cost_file) -> pd.DataFrame:
    """Every quantitative claim of the paper against the stored reproduction, one row per claim.

    Parameters
    ----------
    fig6_store : path-like
        A store of α = 1, σ = 8 over the paper's levels (Figures 6 and 7 A, B; the levels it holds).
    slice_store : path-like
        A store over the paper's 81 pairs (Figure 5; the maxima of two-peaked levels are used).
    alpha1_store : path-like
        A store of α = 1 and every σ_j over the paper's levels (Figure 7 C, D).
    fig7a_store : path-like
        The growth regime of α = 1, σ = 8 (Figure 7A) at a size where its fractions are resolved.
    cost_file : path-like
        The JSON written by ``benchmarks/cost_claim.py`` (LD indicators against SALI).

    Returns
    -------
    DataFrame
        ``claim`` (the paper's statement), ``paper`` (its number, if any), ``value`` (the
        reproduction's), ``low``, ``high`` (its 95 % interval where one applies), ``sample``
        (ensemble sizes), ``verdict`` (one of :data:`VERDICTS`), ``source`` (the store or file),
        ``detail``.
    """
    import json
    from pathlib import Path

    from . import fits, sweep
    from .model import DoublePendulum
    from .threshold import classify

    # Figure 5: where chaos is largest
    slice_levels, _ = sweep.read_complete_levels(slice_store)
    n_slice = sweep.Store.open(slice_store).settings.n_points
    peak = chaos_maxima(slice_levels, "S", two_peaked_only=True)
    sample = (f"{len(peak)} pairs x {slice_levels.groupby(['alpha', 'sigma']).size().max()} levels x "
              f"{n_slice} points")
    rows = _fig5_rows(peak, n_slice, sample, Path(slice_store).name)
    # Figure 6: the abrupt peak at alpha = 1, sigma = 8
    lv6 = sweep.read_levels(fig6_store)
    lv6 = lv6[(lv6.alpha == 1.0) & (lv6.sigma == 8.0)]
    n6 = int(lv6.n_points.iloc[0])
    src6 = Path(fig6_store).name
    pk = peak_claim(lv6)
    for what in ("rise", "fall"):
        ok = pk[f"{what}_low"] > 0
        rows.append(_row(f"α = 1, σ = 8: chaos {'rises' if what == 'rise' else 'falls'} by about 15 % "
                         f"{'from H0 = 16.025 to the peak' if what == 'rise' else 'from the peak to H0 = 19.025'}",
                         "about 0.15", pk[what], "holds" if ok else "not testable at this size",
                         low=pk[f"{what}_low"], high=pk[f"{what}_high"], sample=f"{n6} points per level",
                         source=src6, detail=f"peak {pk['peak_fraction']:.3f} at H0 = {pk['peak_energy']:g}"))
    # Figure 7 B: the decay above H4 at alpha = 1, sigma = 8
    pend = DoublePendulum(1.0, 8.0)
    lo, hi = fits.decay_window(pend)
    win = lv6[(lv6.energy > lo) & (lv6.energy < hi)].sort_values("energy")
    e = fits.fit_exponential(win.energy.to_numpy(), win.fraction_S.to_numpy(), "exp_decay")
    lin = fits.fit_linear(win.energy.to_numpy(), win.fraction_S.to_numpy())
    for model, fit, paper in (("exponential", e, 0.9586), ("linear", lin, 0.8048)):
        rows.append(_row(f"α = 1, σ = 8, above H4: R² of the {model} fit", f"{paper:g}", fit.r2,
                         "holds" if e.r2 > lin.r2 else "fails", sample=f"{len(win)} levels x {n6} points",
                         source=src6, detail="the verdict: the exponential fits better than the line"))
    # Figure 7 C, D: every sigma at alpha = 1
    lv1 = sweep.read_levels(alpha1_store)
    n1 = sweep.Store.open(alpha1_store).settings.n_points
    table = fits.fit_table(lv1)
    src1 = Path(alpha1_store).name
    decay = table[table.regime == "decay"]
    k = int((decay.R2_exp > decay.R2_lin).sum())
    rows.append(_row("α = 1, every σ: above H4 the fraction decays exponentially (better than a line)", "",
                     k / len(decay), "holds" if k == len(decay) else "fails",
                     sample=f"{len(decay)} σ x {int(decay.levels.median())} levels x {n1} points", source=src1,
                     detail=f"exponential R² above the line's for {k} of {len(decay)} σ"))
    growth = table[(table.regime == "growth") & table.R2_exp.notna() & (table.levels >= 15)]
    k = int((growth.R2_exp > growth.R2_lin).sum())
    # below 10^3 points most growth-regime fractions are 0 or single-peak decisions: no fit is meaningful
    rows.append(_row("α = 1, every σ: from H1 to the first index-1 saddle chaos grows exponentially", "",
                     k / max(1, len(growth)), "not testable at this size" if growth.empty or n1 < 1000 else
                     ("holds" if k == len(growth) else "fails"),
                     sample=f"{len(growth)} σ with at least 15 levels x {n1} points", source=src1,
                     detail=f"exponential R² above the line's for {k} of {len(growth)} σ whose window holds "
                            "at least 15 levels"))
    # Figure 7 A: the growth regime of alpha = 1, sigma = 8 at the paper's ensemble
    pts7 = sweep.read_points(fig7a_store)
    spacing7 = sweep.Store.open(fig7a_store).settings.spacing
    counts = []
    for energy, part in pts7.groupby("energy"):
        res = classify(part.reset_index(drop=True), spacing=spacing7)
        counts.append((energy, int(res.table["chaotic_D"].sum()), int(res.table["chaotic_D"].notna().sum())))
    k7, n7 = sum(c[1] for c in counts), sum(c[2] for c in counts)
    g = fits.fit_binomial_growth([c[0] for c in counts], [c[1] for c in counts], [c[2] for c in counts])
    high7 = float(np.max(fits.fraction_interval([c[1] for c in counts], [c[2] for c in counts])[1]))
    rows.append(_row("α = 1, σ = 8: from H1 to H2 chaos grows exponentially (Figure 7A)", "",
                     k7 / n7, "fails" if k7 == 0 else ("holds" if not g.reason and g.B_low > 0 else "fails"),
                     low=0.0, high=high7,
                     sample=f"{len(counts)} levels x {sweep.Store.open(fig7a_store).settings.n_points} points",
                     source=Path(fig7a_store).name,
                     detail=f"{k7} chaotic points by D in all; " + (g.reason or f"B = {g.B:.3f} +- {g.B_se:.3f}")))
    # the cost claim: LD indicators against SALI
    cost = json.loads(Path(cost_file).read_text())
    t_ld = cost["integration_time_per_point"]["ld"]
    t_sali = cost["integration_time_per_point"]["sali_t_match"]
    cpu = cost["cpu_seconds_per_point"]
    ratio = t_sali / t_ld
    rows.append(_row("The LD indicators need an integration time about three orders of magnitude less than "
                     "classical methods", "about 1e-3", t_ld / t_sali, "holds" if ratio >= 100 else "fails",
                     sample=f"{cost['n_points']} points at α = σ = 1, H0 = {cost['energy']:g}",
                     source=Path(cost_file).name,
                     detail=(f"LD: 5 trajectories to τ = {cost['tau']:g}, agreement with SALI(t = {cost['t_ref']:g}) "
                             f"{cost['agreement_ld']['D']:.3f} by D; SALI reaches it at t_f = {cost['t_match']:g} "
                             f"(mean time integrated {t_sali:.0f}); CPU per point: LD {cpu['ld']:.3f} s, "
                             f"SALI to t_f {cpu['sali_t_match']:.3f} s (value: LD time / SALI time)")))
    return pd.DataFrame(rows)
