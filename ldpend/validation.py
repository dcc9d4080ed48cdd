"""Comparing the LD indicators' classification with a reference classification (SALI).

The paper cites more than 90 % agreement of LD indicators with SALI from other systems; these
functions measure it here.  A reference is a boolean "chaotic" flag per point (NA allowed,
e.g. a failed integration); points unclassified by either side are left out of the counts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .indicators import INDICATORS

__all__ = ["confusion", "agreement_table", "compare_with_sali", "sensitivity", "single_peak_check", "single_peak_rules"]


def _flags(values, name):
    arr = pd.array(values, dtype="boolean")
    return np.asarray(arr.fillna(False), dtype=bool), np.asarray(~arr.isna(), dtype=bool)


def confusion(predicted, reference) -> pd.DataFrame:
    """2x2 confusion matrix of ``predicted`` against ``reference`` chaotic flags.

    Rows: reference (chaotic, regular); columns: predicted (chaotic, regular).  Points with NA
    on either side are not counted.
    """
    p, pk = _flags(predicted, "predicted")
    r, rk = _flags(reference, "reference")
    if p.shape != r.shape:
        raise ValueError(f"predicted and reference must have the same length, got {p.size} and {r.size}")
    k = pk & rk
    p, r = p[k], r[k]
    return pd.DataFrame([[int(np.sum(r & p)), int(np.sum(r & ~p))], [int(np.sum(~r & p)), int(np.sum(~r & ~p))]],
                        index=pd.Index(["chaotic", "regular"], name="reference"),
                        columns=pd.Index(["chaotic", "regular"], name="predicted"))


def agreement_table(classified: pd.DataFrame, reference, indicators=INDICATORS) -> pd.DataFrame:
    """Per indicator: agreement with the reference and the confusion counts.

    ``classified`` is the table of :func:`ldpend.classify` (columns ``chaotic_<X>``).  Columns of
    the result: ``n`` (points classified by both), ``agreement``, ``chaotic_fraction`` (indicator),
    ``reference_fraction``, and the counts ``both_chaotic``, ``false_chaotic`` (indicator chaotic,
    reference regular: the paper's misclassified points), ``false_regular``, ``both_regular``.
    """
    rows = []
    for name in indicators:
        col = f"chaotic_{name}"
        if col not in classified.columns:
            raise ValueError(f"classified has no column {col!r}; pass the table of ldpend.classify")
        m = confusion(classified[col], reference)
        n = int(m.values.sum())
        rows.append({"indicator": name, "n": n,
                     "agreement": (m.loc["chaotic", "chaotic"] + m.loc["regular", "regular"]) / n if n else np.nan,
                     "chaotic_fraction": m["chaotic"].sum() / n if n else np.nan,
                     "reference_fraction": m.loc["chaotic"].sum() / n if n else np.nan,
                     "both_chaotic": int(m.loc["chaotic", "chaotic"]), "false_chaotic": int(m.loc["regular", "chaotic"]),
                     "false_regular": int(m.loc["chaotic", "regular"]), "both_regular": int(m.loc["regular", "regular"])})
    return pd.DataFrame(rows).set_index("indicator")


def compare_with_sali(pend, energy, theta1, p1, *, modes=("paper", "fast"), t_final=2000.0, sali_table=None,
                      progress=False, **indicator_kw):
    """Indicators by each LD mode against SALI for the same points of Σ(H0).

    Parameters
    ----------
    pend, energy, theta1, p1
        The points (as :func:`ldpend.chaos_indicators`).
    modes : sequence of str
        LD modes to compare (:data:`ldpend.descriptors.LD_MODES`).
    t_final : float
        SALI horizon (:func:`ldpend.sali`: chaotic if SALI < 1e-8 before ``t_final``).
    sali_table : DataFrame, optional
        A SALI table of these points already computed (skips that computation).
    **indicator_kw
        Passed to :func:`ldpend.chaos_indicators` (``tau``, ``spacing``, ``rtol``, ...).

    Returns
    -------
    agreement : DataFrame
        :func:`agreement_table` rows indexed by (mode, indicator), with the histogram's
        ``modality`` and, for one peak, the ``single_peak`` decision ("chaotic"/"regular").
    classified : dict
        mode -> the :func:`ldpend.classify` table of that mode (with the indicator values).
    sali_table : DataFrame
        The SALI table (columns ``SALI, t_cross, chaotic, mlce, ...``).
    """
    from .indicators import chaos_indicators
    from .sali import sali
    from .threshold import classify

    if sali_table is None:
        sali_table = sali(pend, energy, theta1, p1, t_final=t_final, progress=progress)
    tables = []
    classified = {}
    for mode in modes:
        ind = chaos_indicators(pend, energy, theta1, p1, mode=mode, progress=progress, **indicator_kw)
        cl = classify(ind)
        classified[mode] = cl
        t = agreement_table(cl.table, sali_table["chaotic"])
        t["modality"] = [cl.thresholds[k].modality for k in t.index]
        t["single_peak"] = [cl.thresholds[k].single_peak for k in t.index]
        t.insert(0, "mode", mode)
        tables.append(t.reset_index())
    return pd.concat(tables, ignore_index=True).set_index(["mode", "indicator"]), classified, sali_table


def sensitivity(pend, energy, theta1, p1, reference, variants, progress=False):
    """Chaotic fraction and agreement with ``reference`` of each indicator under setting variants.

    Parameters
    ----------
    reference : array_like of bool
        The reference classification of the points (e.g. SALI's ``chaotic`` column).
    variants : sequence of (label, indicator_kw, classify_kw)
        ``indicator_kw`` go to :func:`ldpend.chaos_indicators` (``tau``, ``spacing``, ``rtol``,
        ``atol``, ``mode``, ...), ``classify_kw`` to :func:`ldpend.classify` (``bins``,
        ``min_prominence``, ``delta``).  Variants with the same ``indicator_kw`` share one
        computation of the indicators.

    Returns
    -------
    DataFrame
        One row per variant: ``setting``, ``seconds`` (wall time of the indicators), and per
        indicator X ``fraction_X``, ``agreement_X``, ``modality_X``.
    """
    import time

    from .indicators import chaos_indicators
    from .threshold import classify

    cache = {}
    rows = []
    for label, ind_kw, cl_kw in variants:
        key = tuple(sorted(ind_kw.items()))
        if key not in cache:
            t0 = time.perf_counter()
            table = chaos_indicators(pend, energy, theta1, p1, progress=progress, **ind_kw)
            cache[key] = (table, time.perf_counter() - t0)
        table, seconds = cache[key]
        cl = classify(table, **cl_kw)
        agree = agreement_table(cl.table, reference)
        row = {"setting": label, "seconds": seconds}
        for name in INDICATORS:
            row[f"fraction_{name}"] = cl.fractions[name]
            row[f"agreement_{name}"] = agree.loc[name, "agreement"]
            row[f"modality_{name}"] = cl.thresholds[name].modality
        rows.append(row)
    return pd.DataFrame(rows).set_index("setting")


def single_peak_check(points, levels, energies, alpha, sigma, *, n=None, t_final=2000.0, progress=False):
    """Both readings of a single peak (fixed level; the pair's own thresholds) against SALI.

    For each energy of ``energies`` (levels of the pair (alpha, sigma) stored in a sweep whose
    ``points`` and ``levels`` are given, as read by :func:`ldpend.sweep.read_points` and
    ``read_levels``), SALI (:func:`ldpend.sali`, horizon ``t_final``) classifies the first ``n``
    stored points of the level (all if None).  Returns one row per (energy, indicator): the
    modality, the stored fraction (:func:`ldpend.threshold.histogram_threshold`'s single-peak
    rule), the fraction of :func:`ldpend.threshold.pair_single_peak_rule`, and SALI's fraction on
    the ``n`` points with its binomial standard error.
    """
    from .model import DoublePendulum
    from .sali import sali
    from .threshold import pair_single_peak_rule

    pend = DoublePendulum(alpha, sigma)
    pair_pts = points[(points["alpha"] == alpha) & (points["sigma"] == sigma)]
    pair_lv = levels[(levels["alpha"] == alpha) & (levels["sigma"] == sigma)]
    if pair_lv.empty:
        raise ValueError(f"no stored levels for alpha = {alpha!r}, sigma = {sigma!r}")
    judged = pair_single_peak_rule(pair_pts, pair_lv).set_index(pair_lv["energy"].round(9).to_numpy())
    rows = []
    for energy in energies:
        e = round(float(energy), 9)
        if e not in judged.index:
            raise ValueError(f"energy {energy!r} is not a stored level of alpha = {alpha!r}, sigma = {sigma!r}")
        lv_pts = pair_pts[pair_pts["energy"].round(9) == e].sort_values("index")
        if n is not None:
            lv_pts = lv_pts.iloc[:n]
        ref = sali(pend, float(energy), lv_pts["theta1"].to_numpy(), lv_pts["p1"].to_numpy(), t_final=t_final,
                   progress=progress)
        f_sali = float(np.mean(ref["chaotic"].to_numpy(dtype=bool)))
        m = len(lv_pts)
        row = judged.loc[e]
        for name in INDICATORS:
            rows.append({"energy": float(energy), "indicator": name, "modality": int(row[f"modality_{name}"]),
                         "fraction_level_rule": float(row[f"fraction_{name}"]),
                         "fraction_pair_rule": float(row[f"pair_fraction_{name}"]),
                         "SALI_fraction": f_sali, "SALI_points": m,
                         "SALI_std_error": float(np.sqrt(f_sali * (1 - f_sali) / m))})
    return pd.DataFrame(rows)


def single_peak_rules(points, rules, *, spacing, indicators=INDICATORS):
    """Each single-peak rule's chaotic fractions against SALI's, level by level of a SALI-labelled sweep.

    ``points`` are the rows of a sweep run with SALI labels (:func:`ldpend.sweep.read_points` of a
    store with ``sali_t_final``: columns ``chaotic_SALI``, ``SALI_status``).  Each level's points
    are classified by :func:`ldpend.classify` once per rule (``rules``: name -> keyword arguments
    of ``classify``, such as ``single_peak`` and ``delta``), as a single ensemble would be by
    ``ldpend indicators`` and a sweep's level summary (both classify one level alone).

    Returns
    -------
    DataFrame
        One row per (level, rule, indicator): ``alpha, sigma, energy, rule, indicator``,
        ``modality`` (of that indicator's histogram under the rule), ``fraction``,
        ``SALI_fraction``, ``abs_diff`` and ``agreement`` (share of points whose class matches
        SALI's), over the points that both classify.
    """
    for col in ("chaotic_SALI", "SALI_status"):
        if col not in points.columns:
            raise ValueError(f"points has no column {col!r}: read a sweep run with SALI labels (sali_t_final)")
    if not rules:
        raise ValueError("rules is empty: give at least one name -> classify keyword arguments")
    from .threshold import classify

    key = ["alpha", "sigma", "energy"]
    rows = []
    for lv, part in points.groupby(key, sort=True):
        part = part.reset_index(drop=True)
        ref = part["chaotic_SALI"].astype("boolean").where(part["SALI_status"] == 0)
        for name, kw in rules.items():
            res = classify(part, indicators, spacing=spacing, **kw)
            table = agreement_table(res.table, ref, indicators)
            for x in indicators:
                t = table.loc[x]
                rows.append({**dict(zip(key, lv)), "rule": name, "indicator": x,
                             "modality": res.thresholds[x].modality, "n": int(t["n"]),
                             "fraction": float(t["chaotic_fraction"]), "SALI_fraction": float(t["reference_fraction"]),
                             "abs_diff": abs(float(t["chaotic_fraction"]) - float(t["reference_fraction"])),
                             "agreement": float(t["agreement"])})
    if not rows:
        raise ValueError("points holds no level")
    return pd.DataFrame(rows)
