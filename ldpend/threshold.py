r"""The adaptive histogram threshold and the chaotic fraction (paper, section 3).

The paper classifies a point as chaotic when the logarithm of its indicator lies above a
threshold read off the histogram of the ensemble's log-indicator values:

* two peaks (regular on the left, chaotic on the right): the threshold is the lowest
  column between them;
* one peak: the whole ensemble is regular or the whole ensemble is chaotic.

The paper does not say how peaks are found, how many bins are used, or how a single peak
is judged.  The rules implemented here, all parameters of :func:`histogram_threshold`:

* **Values.** :math:`\log_{10}` of the indicator.  NaN is *invalid* (not classified, not in
  the histogram, counted in ``n_invalid``).  Zero (:math:`\log = -\infty`) is regular and
  :math:`+\infty` chaotic; neither enters the histogram.  Negative values are an error.
* **Bins.** ``bins`` equal-width bins over the finite log-values; by default the Rice rule
  :math:`\lceil 2 N^{1/3}\rceil` clipped to [10, 100] (22 bins for N = 1000, 44 for 10⁴).
  Constant input gives one bin of width 1 around the value.
* **Peaks.** Local maxima of the counts smoothed by a 3-bin moving average whose
  topographic prominence is at least ``min_prominence`` (default 5 %) of the highest
  smoothed count.  With two or more, the two most prominent are the regular and chaotic
  peaks; the threshold is the centre of the lowest *raw* column between them (ties: the one
  nearest the midpoint), and a point is chaotic iff :math:`\log_{10}` (value) exceeds it.
* **One peak.** The ensemble is all chaotic if the peak's centre lies above
  ``single_peak_level`` (in :math:`\log_{10}` units), else all regular; with no level given
  it is all regular.  :func:`classify` supplies a level per indicator from one scale-free
  criterion, the mean relative LD difference between neighbours
  :math:`\delta` (:math:`\delta = D` for D and R, :math:`C\sigma/\mathcal L` for C,
  :math:`S\sigma^2/\mathcal L` for S, with :math:`\mathcal L` the ensemble's median LD):
  a single peak at :math:`\delta > 10^{-3}` (``SINGLE_PEAK_DELTA``: neighbours' LDs differ by
  more than 0.1 %) is chaotic.  Regular orbits have an LD that is smooth in the initial
  condition, so :math:`\delta \sim \sigma\,|\nabla\log\mathcal L|` stays near
  :math:`10^{-5}`–:math:`10^{-4}` for :math:`\sigma = 10^{-4}`; chaotic orbits decorrelate within
  :math:`\tau = 700` and give :math:`\delta \approx 10^{-2.3}` (measured against SALI on
  single-peaked levels: the book's *Adaptive threshold* chapter, ``data/single_peak_sali_n200``,
  :func:`ldpend.validation.single_peak_rules`).  The critical value sits between the two, a decade
  from each; at :math:`10^{-2}` most chaotic single peaks would be called regular.  The whole level
  is judged by the peak's centre: the paper's reading (``single_peak="whole"``, the default).
  With ``single_peak="split"`` the level becomes the threshold and each point is judged by its
  own value, so a lone peak that straddles it is split.
* **No finite value**: modality 0, threshold NaN, every point unclassified (NA).

How stable the rule's decision is for one ensemble (:func:`bootstrap_classification`, and
:func:`bootstrap_levels` for every level of a sweep): the whole rule rerun on ensembles resampled
with replacement.  The spread of the resampled fractions includes the threshold's own
variability, which the binomial standard error :math:`\sqrt{f(1-f)/n}` leaves out, and the
share of resamples that keep the level's modality says whether a level sits on the edge between
one peak and two (its fraction then jumps between "all or nothing" and a two-peak split).

A second reading of single-peaked levels, for a sweep (:func:`pair_single_peak_rule`): judge
the lone peak against the thresholds the rule itself found at the two-peaked levels of the same
(alpha, sigma), instead of a fixed level.  It is not the default; the book's *Validation*
chapter measures both readings against SALI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import _validate
from .indicators import INDICATORS

__all__ = ["SINGLE_PEAK_RULES", "SINGLE_PEAK_DELTA", "ThresholdResult", "histogram_threshold", "classify", "Classification", "chaotic_fraction",
           "single_peak_levels", "relative_differences", "pair_single_peak_rule", "bootstrap_classification", "bootstrap_levels"]


#: How a lone histogram peak is judged (:func:`histogram_threshold`).
SINGLE_PEAK_RULES = ("whole", "split")
SINGLE_PEAK_DELTA = 1e-3  # the critical relative LD difference of a lone peak (module docstring)


@dataclass
class ThresholdResult:
    """Result of :func:`histogram_threshold`.

    Attributes
    ----------
    threshold : float
        Indicator value above which a point is chaotic (``10**log10_threshold``); ``+inf``
        when the ensemble is all regular, ``0.0`` (log ``-inf``) when all chaotic, NaN when
        nothing could be classified.
    log10_threshold : float
    modality : int
        0 (no finite value), 1 (one peak) or 2 (two peaks or more; the two most prominent used).
    counts, edges : ndarray
        The histogram of log10 values used (raw counts and bin edges).
    peaks : tuple of int
        Bin indices of the peak(s) used.
    single_peak : str or None
        For modality 1: ``"regular"`` or ``"chaotic"`` (the whole ensemble, rule ``"whole"``),
        or ``"split"`` (each point by the level); else None.
    n_used, n_invalid : int
        Values in the histogram; NaN values (unclassified).
    """

    threshold: float
    log10_threshold: float
    modality: int
    counts: np.ndarray
    edges: np.ndarray
    peaks: tuple = ()
    single_peak: str | None = None
    n_used: int = 0
    n_invalid: int = 0

    @property
    def centers(self) -> np.ndarray:
        """Centres of the histogram bins (log10 units)."""
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    def classify(self, values) -> pd.arrays.BooleanArray:
        """True (chaotic), False (regular) or NA (NaN value or no threshold) for each value."""
        v = np.asarray(values, dtype=float)
        out = pd.array(np.zeros(v.shape, dtype=bool), dtype="boolean")
        if math.isnan(self.log10_threshold):
            out[:] = pd.NA
            return out
        with np.errstate(divide="ignore"):
            lv = np.log10(v)
        chaotic = (lv > self.log10_threshold) | (v == np.inf)
        out[:] = chaotic
        out[np.isnan(v)] = pd.NA
        return out


def _rice_bins(n: int) -> int:
    return int(min(100, max(10, math.ceil(2.0 * n ** (1.0 / 3.0)))))


def histogram_threshold(values, *, bins=None, single_peak_level=None, min_prominence=0.05,
                        single_peak="whole") -> ThresholdResult:
    """The paper's adaptive threshold on the histogram of log10(values) (rules in the module docstring).

    Parameters
    ----------
    values : array_like
        Indicator values (>= 0; NaN allowed and ignored; 0 and +inf allowed).
    bins : int, optional
        Number of histogram bins (default: Rice rule clipped to [10, 100]).
    single_peak_level : float, optional
        log10 level that judges a lone peak (default: a lone peak is regular).
    min_prominence : float
        Minimum prominence of a peak, as a fraction of the highest smoothed count (0 < f < 1).
    single_peak : {"whole", "split"}
        How a lone peak is judged against ``single_peak_level``: ``"whole"`` (the paper's
        reading) calls every point chaotic if the peak's centre lies above the level, else
        regular; ``"split"`` makes the level the threshold, so each point is judged by its own
        value and a peak that straddles the level is split.

    Returns
    -------
    ThresholdResult
    """
    v = np.asarray(values, dtype=float).ravel()
    if np.any(v < 0):
        raise ValueError("values must be >= 0 (indicators are non-negative) or NaN")
    if bins is not None:
        bins = _validate.positive_int("bins", bins)
    if single_peak_level is not None:
        single_peak_level = _validate.finite_scalar("single_peak_level", single_peak_level)
    if single_peak not in SINGLE_PEAK_RULES:
        raise ValueError(f"single_peak must be one of {SINGLE_PEAK_RULES}, got {single_peak!r}")
    min_prominence = _validate.positive_scalar("min_prominence", min_prominence)
    if min_prominence >= 1.0:
        raise ValueError(f"min_prominence must be < 1, got {min_prominence!r}")
    n_invalid = int(np.isnan(v).sum())
    with np.errstate(divide="ignore"):
        lv = np.log10(v[~np.isnan(v)])
    finite = lv[np.isfinite(lv)]
    if finite.size == 0:
        return ThresholdResult(math.nan, math.nan, 0, np.zeros(0, dtype=np.int64), np.zeros(1), (), None, 0, n_invalid)
    nb = bins if bins is not None else _rice_bins(finite.size)
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo <= 1e-12 * max(1.0, abs(lo)):
        counts, edges = np.histogram(finite, bins=1, range=(lo - 0.5, hi + 0.5))
    else:
        counts, edges = np.histogram(finite, bins=nb, range=(lo, hi))
    centers = 0.5 * (edges[1:] + edges[:-1])
    peaks = _peaks(counts, min_prominence)
    if len(peaks) >= 2:
        left, right = sorted(peaks[:2])
        seg = counts[left : right + 1]
        cand = np.flatnonzero(seg == seg.min()) + left
        mid = 0.5 * (left + right)
        k = int(cand[np.argmin(np.abs(cand - mid))])
        lt = float(centers[k])
        return ThresholdResult(10.0**lt, lt, 2, counts, edges, (left, right), None, int(finite.size), n_invalid)
    peak = peaks[0]
    if single_peak == "split" and single_peak_level is not None:
        lt = float(single_peak_level)
        return ThresholdResult(10.0**lt, lt, 1, counts, edges, (peak,), "split", int(finite.size), n_invalid)
    chaotic = single_peak_level is not None and centers[peak] > single_peak_level
    lt = -math.inf if chaotic else math.inf
    return ThresholdResult(10.0**lt, lt, 1, counts, edges, (peak,), "chaotic" if chaotic else "regular",
                           int(finite.size), n_invalid)


def _peaks(counts, min_prominence):
    """Bin indices of the prominent peaks of the 3-bin smoothed histogram, most prominent first."""
    from scipy.signal import find_peaks  # imported here: scipy.signal costs 0.5 s at import time
    c = counts.astype(float)
    if c.size < 3:
        return [int(np.argmax(c))]
    padded = np.concatenate([[c[0]], c, [c[-1]]])
    smooth = (padded[:-2] + padded[1:-1] + padded[2:]) / 3.0
    # zero padding on both sides lets a peak sit in the first or last bin
    ext = np.concatenate([[0.0], smooth, [0.0]])
    idx, props = find_peaks(ext, prominence=min_prominence * smooth.max())
    if idx.size == 0:
        return [int(np.argmax(smooth))]
    order = np.argsort(-props["prominences"], kind="stable")
    # map back to raw bins: the highest raw column within one bin of each smoothed peak
    out = []
    for j in idx[order] - 1:
        lo, hi = max(0, j - 1), min(c.size, j + 2)
        out.append(int(lo + np.argmax(c[lo:hi])))
    return out


def single_peak_levels(table, spacing=None, delta=None) -> dict:
    r"""log10 levels per indicator that judge a lone histogram peak (module docstring).

    ``delta`` is the critical mean relative LD difference between neighbours (default
    :data:`SINGLE_PEAK_DELTA`).
    """
    delta = _validate.positive_scalar("delta", SINGLE_PEAK_DELTA if delta is None else delta)
    if spacing is None:
        spacing = table.attrs.get("spacing")
    spacing = _validate.positive_scalar("spacing", spacing)
    ld = np.asarray(table["LD"], dtype=float)
    ld = ld[np.isfinite(ld) & (ld > 0)]
    med = float(np.median(ld)) if ld.size else math.nan
    return {
        "D": math.log10(delta),
        "R": math.log10(delta),
        "C": math.log10(delta * med / spacing) if ld.size else math.nan,
        "S": math.log10(delta * med / spacing**2) if ld.size else math.nan,
    }


def relative_differences(table, spacing=None) -> pd.DataFrame:
    r"""Each point's indicators in units of the single-peak scale: the relative LD difference δ they measure.

    ``X / 10**level_X`` with ``level_X`` the :func:`single_peak_levels` of the table at
    :math:`\delta = 1`: :math:`D` and :math:`R` themselves, :math:`C\sigma/\mathcal L` and
    :math:`S\sigma^2/\mathcal L` with :math:`\mathcal L` the ensemble's median LD.  A single-peak
    rule with critical value :math:`\delta` calls a point chaotic where this exceeds it.
    """
    levels = single_peak_levels(table, spacing, delta=1.0)
    return pd.DataFrame({x: np.asarray(table[x], dtype=float) / 10.0 ** levels[x] for x in INDICATORS},
                        index=table.index)


@dataclass
class Classification:
    """Result of :func:`classify`: the table with ``chaotic_<X>`` columns, thresholds and fractions."""

    table: pd.DataFrame
    thresholds: dict = field(default_factory=dict)
    fractions: dict = field(default_factory=dict)

    def summary(self) -> pd.DataFrame:
        """One row per indicator: chaotic fraction, threshold, modality."""
        rows = []
        for name, th in self.thresholds.items():
            rows.append({"indicator": name, "chaotic_fraction": self.fractions[name], "threshold": th.threshold,
                         "log10_threshold": th.log10_threshold, "modality": th.modality,
                         "single_peak": th.single_peak, "n_classified": th.n_used})
        return pd.DataFrame(rows).set_index("indicator")


def chaotic_fraction(flags) -> float:
    """Fraction of chaotic points among the classified ones (NA ignored); NaN if none."""
    arr = pd.array(flags, dtype="boolean")
    known = ~arr.isna()
    n = int(known.sum())
    return float(arr[known].sum()) / n if n else math.nan


def classify(table, indicators=INDICATORS, *, spacing=None, delta=None, bins=None, min_prominence=0.05,
             single_peak="whole"):
    """Classify each point of a :func:`~ldpend.chaos_indicators` table by each indicator.

    Each indicator gets its own :func:`histogram_threshold` from the ensemble itself, with
    the single-peak level of :func:`single_peak_levels` (``delta``, default
    :data:`SINGLE_PEAK_DELTA`) judged by the rule
    ``single_peak`` (``"whole"`` or ``"split"``, :func:`histogram_threshold`).  Rows with a failed
    integration (``status != 0``) are left unclassified (NA).

    Returns
    -------
    Classification
        ``table`` (a copy with boolean columns ``chaotic_D`` ...), ``thresholds`` and
        ``fractions`` keyed by indicator name.
    """
    if not isinstance(table, pd.DataFrame):
        raise ValueError("table must be a pandas DataFrame from chaos_indicators")
    unknown = [x for x in indicators if x not in INDICATORS or x not in table.columns]
    if unknown or not indicators:
        raise ValueError(f"indicators must be a non-empty subset of {INDICATORS} present in table, got {indicators!r}")
    levels = single_peak_levels(table, spacing, delta)
    out = table.copy()
    failed = np.asarray(table["status"] != 0) if "status" in table.columns else np.zeros(len(table), bool)
    thresholds, fractions = {}, {}
    for name in indicators:
        vals = np.asarray(table[name], dtype=float).copy()
        vals[failed] = np.nan
        lvl = levels[name]
        th = histogram_threshold(vals, bins=bins, min_prominence=min_prominence,
                                 single_peak_level=None if math.isnan(lvl) else lvl, single_peak=single_peak)
        flags = th.classify(vals)
        out[f"chaotic_{name}"] = flags
        thresholds[name] = th
        fractions[name] = chaotic_fraction(flags)
    return Classification(out, thresholds, fractions)


def pair_single_peak_rule(points, levels, indicators=INDICATORS, min_two_peaked=3):
    r"""Re-decide the single-peaked levels of a sweep against the pair's own two-peak thresholds.

    The single-peak rule of :func:`histogram_threshold` decides a level whose histogram has one
    peak by a fixed level (:func:`single_peak_levels`, :math:`\delta` = ``SINGLE_PEAK_DELTA``).
    This reading instead compares the lone
    peak's position, the median of :math:`\log_{10}` of the level's values, with the median
    :math:`\log_{10}` threshold of the same (alpha, sigma)'s two-peaked levels: the scale at
    which the adaptive rule itself separated regular from chaotic orbits where both were present.
    A single-peaked level is then all chaotic if its peak lies above that scale, else all regular;
    two-peaked levels keep their fraction.

    Parameters
    ----------
    points : DataFrame
        Per-point rows of a sweep (:func:`ldpend.sweep.read_points`): ``alpha, sigma, energy``
        and the indicator columns.
    levels : DataFrame
        Its level summaries (:func:`ldpend.sweep.read_levels`): ``fraction_<X>``,
        ``modality_<X>``, ``log10_threshold_<X>``.
    indicators : sequence of str
    min_two_peaked : int
        Fewest two-peaked levels a pair needs for its reference scale (else NaN: the
        single-peaked levels of that pair keep their fraction).

    Returns
    -------
    DataFrame
        ``levels`` with, per indicator, ``reference_<X>`` (the pair's median two-peak
        log10 threshold), ``peak_<X>`` (the lone peak's median log10 value; NaN at two-peaked
        levels) and ``pair_fraction_<X>``.
    """
    min_two_peaked = _validate.positive_int("min_two_peaked", min_two_peaked)
    out = levels.copy()
    key = ["alpha", "sigma", "energy"]
    for name in indicators:
        for col in (f"fraction_{name}", f"modality_{name}", f"log10_threshold_{name}"):
            if col not in levels.columns:
                raise ValueError(f"levels has no column {col!r} (a read_levels table is expected)")
        if name not in points.columns:
            raise ValueError(f"points has no column {name!r} (a read_points table is expected)")
        two = levels[levels[f"modality_{name}"] == 2]
        ref = two.groupby(["alpha", "sigma"])[f"log10_threshold_{name}"].agg(["median", "size"])
        ref = ref["median"].where(ref["size"] >= min_two_peaked)
        with np.errstate(divide="ignore"):
            logv = np.log10(points[name].to_numpy(dtype=float))
        peak = pd.Series(logv, index=pd.MultiIndex.from_frame(points[key].round(9))).groupby(level=[0, 1, 2]).median()
        idx = pd.MultiIndex.from_frame(out[key].round(9))
        pair_ref = np.array([ref.get((a, s), np.nan) for a, s in zip(out["alpha"], out["sigma"])], dtype=float)
        single = out[f"modality_{name}"].to_numpy() == 1
        lone = np.where(single, peak.reindex(idx).to_numpy(dtype=float), np.nan)
        frac = out[f"fraction_{name}"].to_numpy(dtype=float).copy()
        decide = single & np.isfinite(pair_ref) & ~np.isnan(lone)
        frac[decide] = (lone[decide] > pair_ref[decide]).astype(float)
        out[f"reference_{name}"] = pair_ref
        out[f"peak_{name}"] = lone
        out[f"pair_fraction_{name}"] = frac
    return out


def bootstrap_classification(table, indicators=INDICATORS, *, n_boot=100, seed=0, spacing=None, **classify_kw):
    r"""The chaotic fraction's sampling spread with the threshold re-read: :func:`classify` on resamples.

    ``n_boot`` ensembles of ``len(table)`` rows are drawn from ``table`` with replacement
    (``numpy.random.default_rng(seed)``) and classified with the same rule (thresholds,
    modality and single-peak levels recomputed from each resample).

    Parameters
    ----------
    table : DataFrame
        A :func:`~ldpend.chaos_indicators` table (or one level's rows of a sweep's points).
    indicators : sequence of str
    n_boot : int
        Number of resamples.
    seed : int
    spacing : float, optional
        Neighbour spacing (default: ``table.attrs["spacing"]``), for :func:`single_peak_levels`.
    **classify_kw
        Passed to :func:`classify` (``delta``, ``bins``, ``min_prominence``).

    Returns
    -------
    DataFrame
        One row per indicator: ``fraction`` and ``modality`` of the ensemble itself,
        ``se_binomial`` :math:`\sqrt{f(1-f)/n}`, ``se_bootstrap`` (standard deviation of the
        resampled fractions), ``lo``, ``hi`` (their 5 % and 95 % quantiles) and
        ``same_modality`` (share of resamples with the ensemble's modality).
    """
    n_boot = _validate.positive_int("n_boot", n_boot)
    if spacing is None:
        spacing = table.attrs.get("spacing") if isinstance(table, pd.DataFrame) else None
    base = classify(table, indicators, spacing=spacing, **classify_kw)
    rng = np.random.default_rng(seed)
    n = len(table)
    fr = {x: np.empty(n_boot) for x in indicators}
    mod = {x: np.empty(n_boot, dtype=int) for x in indicators}
    for b in range(n_boot):
        res = classify(table.iloc[rng.integers(0, n, n)].reset_index(drop=True), indicators, spacing=spacing,
                       **classify_kw)
        for x in indicators:
            fr[x][b] = res.fractions[x]
            mod[x][b] = res.thresholds[x].modality
    rows = []
    for x in indicators:
        f = base.fractions[x]
        k = int(base.table[f"chaotic_{x}"].notna().sum())  # the classified points
        rows.append({"indicator": x, "fraction": f, "modality": base.thresholds[x].modality,
                     "se_binomial": math.sqrt(f * (1 - f) / k) if k else math.nan,
                     "se_bootstrap": float(np.nanstd(fr[x], ddof=1)) if n_boot > 1 else math.nan,
                     "lo": float(np.nanquantile(fr[x], 0.05)), "hi": float(np.nanquantile(fr[x], 0.95)),
                     "same_modality": float(np.mean(mod[x] == base.thresholds[x].modality))})
    return pd.DataFrame(rows).set_index("indicator")


def bootstrap_levels(points, indicators=INDICATORS, *, n_boot=100, seed=0, spacing, progress=False, **classify_kw):
    """:func:`bootstrap_classification` for every level of a sweep's points (one seed per level).

    ``points``: :func:`ldpend.sweep.read_points` rows (``alpha, sigma, energy`` and the indicator
    columns); ``spacing``: the sweep's neighbour spacing.  Returns one row per (level, indicator)
    with ``alpha, sigma, energy, indicator`` and the columns of :func:`bootstrap_classification`.
    """
    spacing = _validate.positive_scalar("spacing", spacing)
    key = ["alpha", "sigma", "energy"]
    groups = list(points.groupby(key, sort=True))
    if progress:
        from tqdm.auto import tqdm

        groups = tqdm(groups, desc="bootstrap", unit="level")
    out = []
    for i, (lv, part) in enumerate(groups):
        res = bootstrap_classification(part.reset_index(drop=True), indicators, n_boot=n_boot, seed=[seed, i],
                                       spacing=spacing, **classify_kw).reset_index()
        out.append(res.assign(alpha=lv[0], sigma=lv[1], energy=lv[2]))
    if not out:
        raise ValueError("points holds no level")
    res = pd.concat(out, ignore_index=True)
    return res[[*key, *[c for c in res.columns if c not in key]]]
