"""The adaptive histogram threshold and the classification."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ldpend as L
from ldpend.threshold import single_peak_levels


def _mixture(n_reg, n_cha, rng, reg=-5.0, cha=-1.0, width=0.3):
    return np.concatenate([10 ** rng.normal(reg, width, n_reg), 10 ** rng.normal(cha, width, n_cha)])


def test_two_peaks_threshold_between_them():
    rng = np.random.default_rng(0)
    v = _mixture(7000, 3000, rng)
    th = L.histogram_threshold(v)
    assert th.modality == 2
    assert -4.0 < th.log10_threshold < -2.0
    assert th.threshold == pytest.approx(10**th.log10_threshold)
    assert th.counts.sum() == v.size and th.edges.size == th.counts.size + 1
    flags = th.classify(v)
    assert L.chaotic_fraction(flags) == pytest.approx(0.3, abs=0.005)
    # the threshold sits on the lowest column between the two peaks
    left, right = th.peaks
    k = np.argmin(np.abs(th.centers - th.log10_threshold))
    assert left < k < right and th.counts[k] == th.counts[left:right + 1].min()


@settings(max_examples=30, deadline=None)
@given(frac=st.floats(0.1, 0.9), seed=st.integers(0, 2**31), n=st.integers(500, 5000))
def test_two_peak_fraction_property(frac, seed, n):
    rng = np.random.default_rng(seed)
    n_cha = int(round(frac * n))
    v = _mixture(n - n_cha, n_cha, rng)
    th = L.histogram_threshold(v)
    assert th.modality == 2
    assert L.chaotic_fraction(th.classify(v)) == pytest.approx(n_cha / n, abs=0.01)


def test_single_peak_is_regular_or_chaotic_by_level():
    rng = np.random.default_rng(1)
    low = 10 ** rng.normal(-5, 0.3, 2000)
    high = 10 ** rng.normal(-1, 0.3, 2000)
    for values, expected in ((low, 0.0), (high, 1.0)):
        th = L.histogram_threshold(values, single_peak_level=-2.0)
        assert th.modality == 1
        assert th.single_peak == ("regular" if expected == 0.0 else "chaotic")
        assert L.chaotic_fraction(th.classify(values)) == expected
    # without a level a lone peak is regular
    th = L.histogram_threshold(high)
    assert th.single_peak == "regular" and th.threshold == math.inf


def test_special_values():
    rng = np.random.default_rng(2)
    finite = 10 ** rng.normal(-5, 0.3, 500)
    v = np.concatenate([[np.nan, 0.0, np.inf, np.nan], finite])
    th = L.histogram_threshold(v, single_peak_level=-2.0)
    assert th.n_invalid == 2 and th.n_used == 500 and th.modality == 1
    flags = th.classify(v)
    assert flags[:4].isna().tolist() == [True, False, False, True]
    assert not flags[1] and flags[2]  # zero is regular, +inf chaotic, whatever the threshold
    assert L.chaotic_fraction(flags) == pytest.approx(1 / 502)


def test_constant_empty_and_bad_input():
    th = L.histogram_threshold(np.full(100, 3e-4))
    assert th.modality == 1 and th.counts.tolist() == [100]
    th = L.histogram_threshold([np.nan, np.nan])
    assert th.modality == 0 and math.isnan(th.threshold)
    assert th.classify([1.0, 2.0]).isna().all()
    assert math.isnan(L.chaotic_fraction(th.classify([1.0])))
    th = L.histogram_threshold([])
    assert th.modality == 0
    with pytest.raises(ValueError, match="values"):
        L.histogram_threshold([-1.0, 1.0])
    with pytest.raises(ValueError, match="bins"):
        L.histogram_threshold([1.0, 2.0], bins=0)
    with pytest.raises(ValueError, match="min_prominence"):
        L.histogram_threshold([1.0, 2.0], min_prominence=1.5)


def _table(rng, n_reg=600, n_cha=400, spacing=1e-4):
    d = _mixture(n_reg, n_cha, rng)
    ld = np.full(d.size, 5000.0)
    df = pd.DataFrame({"theta1": rng.uniform(0, 3, d.size), "p1": rng.uniform(-1, 1, d.size), "LD": ld,
                       "D": d, "R": d * 0.5, "C": d * ld / spacing, "S": d * ld / spacing**2,
                       "status": np.zeros(d.size, dtype=int)})
    df.attrs["spacing"] = spacing
    return df


def test_classify_table():
    rng = np.random.default_rng(5)
    df = _table(rng)
    df.loc[0, "status"] = 1  # a failed integration stays unclassified
    res = L.classify(df)
    for name in L.INDICATORS:
        col = res.table[f"chaotic_{name}"]
        assert col.isna().sum() == 1
        assert res.fractions[name] == pytest.approx(400 / 999, abs=0.01)
        assert res.thresholds[name].modality == 2
    summary = res.summary()
    assert list(summary.index) == list(L.INDICATORS)
    assert "chaotic_D" not in df.columns  # input untouched


def test_single_peak_levels_are_scale_free():
    rng = np.random.default_rng(6)
    df = _table(rng, n_reg=0, n_cha=500)  # all chaotic, delta ~ 1e-1
    res = L.classify(df)
    assert all(res.fractions[x] == 1.0 for x in L.INDICATORS)
    df = _table(rng, n_reg=500, n_cha=0)  # all regular, delta ~ 1e-5
    res = L.classify(df)
    assert all(res.fractions[x] == 0.0 for x in L.INDICATORS)
    lv = single_peak_levels(df, delta=1e-2)
    assert lv["D"] == pytest.approx(-2.0)
    assert lv["S"] == pytest.approx(math.log10(1e-2 * 5000.0 / 1e-8))


def test_classify_bad_input():
    rng = np.random.default_rng(7)
    with pytest.raises(ValueError, match="table"):
        L.classify([1, 2, 3])
    with pytest.raises(ValueError, match="indicators"):
        L.classify(_table(rng), indicators=("X",))
    df = _table(rng)
    df.attrs.clear()
    with pytest.raises(ValueError, match="spacing"):
        L.classify(df)


def _pair_tables():
    """One pair with three two-peaked levels (thresholds 10^-4.2, 10^-4, 10^-3.8) and two
    single-peaked levels: one whose values sit at 10^-2.5 (chaotic by the pair's scale, though
    the fixed 1 % level called it regular) and one at 10^-6 (regular)."""
    rng = np.random.default_rng(0)
    pts, lv = [], []
    for k, (energy, modality, centre, th) in enumerate([(1.0, 2, None, -4.2), (2.0, 2, None, -4.0), (3.0, 2, None, -3.8),
                                                        (4.0, 1, -2.5, np.inf), (5.0, 1, -6.0, np.inf)]):
        logs = rng.normal(centre if centre is not None else -5.0, 0.2, 40)
        if centre is None:
            logs[:20] += 3.0  # a chaotic population
        for i, x in enumerate(logs):
            pts.append({"alpha": 1.0, "sigma": 2.0, "energy": energy, "index": i, **{n: 10.0 ** x for n in "DRCS"}})
        frac = float(np.mean(logs > th)) if modality == 2 else 0.0
        lv.append({"alpha": 1.0, "sigma": 2.0, "energy": energy,
                   **{f"fraction_{n}": frac for n in "DRCS"}, **{f"modality_{n}": modality for n in "DRCS"},
                   **{f"log10_threshold_{n}": th for n in "DRCS"}})
    return pd.DataFrame(pts), pd.DataFrame(lv)


def test_pair_single_peak_rule_judges_a_lone_peak_by_the_pairs_thresholds():
    from ldpend.threshold import pair_single_peak_rule

    pts, lv = _pair_tables()
    out = pair_single_peak_rule(pts, lv)
    assert np.allclose(out.reference_D, -4.0)
    by_e = out.set_index("energy")
    assert by_e.loc[4.0, "pair_fraction_S"] == 1.0 and by_e.loc[4.0, "fraction_S"] == 0.0
    assert by_e.loc[5.0, "pair_fraction_S"] == 0.0
    assert abs(by_e.loc[4.0, "peak_S"] + 2.5) < 0.1 and np.isnan(by_e.loc[1.0, "peak_S"])
    # two-peaked levels keep their fraction
    np.testing.assert_array_equal(by_e.loc[[1.0, 2.0, 3.0], "pair_fraction_D"], by_e.loc[[1.0, 2.0, 3.0], "fraction_D"])
    # too few two-peaked levels: no reference, the stored fraction stays
    few = pair_single_peak_rule(pts, lv, min_two_peaked=4)
    assert few.reference_D.isna().all() and (few.pair_fraction_D == few.fraction_D).all()


def test_pair_single_peak_rule_bad_input():
    from ldpend.threshold import pair_single_peak_rule

    pts, lv = _pair_tables()
    with pytest.raises(ValueError, match="modality_D"):
        pair_single_peak_rule(pts, lv.drop(columns="modality_D"))
    with pytest.raises(ValueError, match="'S'"):
        pair_single_peak_rule(pts.drop(columns="S"), lv)
    with pytest.raises(ValueError, match="min_two_peaked"):
        pair_single_peak_rule(pts, lv, min_two_peaked=0)


def test_bootstrap_of_a_clear_split_matches_the_binomial_error():
    from ldpend.threshold import bootstrap_classification

    t = _table(np.random.default_rng(3), n_reg=30, n_cha=70)
    b = bootstrap_classification(t, n_boot=200, seed=1)
    assert list(b.index) == list(L.INDICATORS)
    assert (b.fraction == 0.7).all() and (b.modality == 2).all() and (b.same_modality == 1.0).all()
    assert np.allclose(b.se_binomial, math.sqrt(0.7 * 0.3 / 100))
    # the threshold never moves across a population here: only the binomial spread is left
    assert np.all(np.abs(b.se_bootstrap / b.se_binomial - 1) < 0.2)
    assert (b.lo < 0.7).all() and (b.hi > 0.7).all()
    again = bootstrap_classification(t, n_boot=200, seed=1)
    pd.testing.assert_frame_equal(b, again)  # seeded


def test_bootstrap_finds_a_level_on_the_edge_between_one_peak_and_two():
    from ldpend.threshold import bootstrap_classification

    # 4 regular orbits among 100: one peak, decided whole (all chaotic), with a binomial error of 0
    t = _table(np.random.default_rng(3), n_reg=4, n_cha=96)
    b = bootstrap_classification(t, indicators=["D", "S"], n_boot=200, seed=1)
    assert (b.modality == 1).all() and (b.fraction == 1.0).all() and (b.se_binomial == 0).all()
    # resamples often show the small population as a second peak: the decision is not stable
    assert (b.same_modality < 0.9).all() and (b.se_bootstrap > 0.02).all() and (b.lo < 1.0).all()


def test_bootstrap_levels_and_bad_input():
    from ldpend.threshold import bootstrap_classification, bootstrap_levels

    rng = np.random.default_rng(4)
    a, b = _table(rng, n_reg=30, n_cha=70), _table(rng, n_reg=60, n_cha=40)
    pts = pd.concat([a.assign(alpha=1.0, sigma=8.0, energy=5.0), b.assign(alpha=1.0, sigma=8.0, energy=6.0)])
    out = bootstrap_levels(pts, indicators=["S"], n_boot=20, spacing=1e-4)
    assert list(out.energy) == [5.0, 6.0] and list(out.indicator) == ["S", "S"]
    assert list(out.fraction) == [0.7, 0.4]
    with pytest.raises(ValueError, match="n_boot"):
        bootstrap_classification(a, n_boot=0)
    with pytest.raises(ValueError, match="spacing"):
        bootstrap_levels(pts, spacing=-1)
    with pytest.raises(ValueError, match="no level"):
        bootstrap_levels(pts.iloc[:0], spacing=1e-4)


def test_split_single_peak_makes_the_level_the_threshold():
    """A lone peak straddling the level: "split" judges each point by it, "whole" by the peak's centre."""
    rng = np.random.default_rng(4)
    values = 10 ** rng.normal(-2.4, 0.3, 3000)
    above = float(np.mean(np.log10(values) > -3.0))
    whole = L.histogram_threshold(values, single_peak_level=-2.0)
    split = L.histogram_threshold(values, single_peak_level=-3.0, single_peak="split")
    assert whole.modality == split.modality == 1
    assert whole.single_peak == "regular" and L.chaotic_fraction(whole.classify(values)) == 0.0
    assert split.single_peak == "split" and split.log10_threshold == -3.0
    assert L.chaotic_fraction(split.classify(values)) == above and 0.9 < above < 1.0
    # far from the level, both rules give the whole ensemble
    assert L.chaotic_fraction(L.histogram_threshold(values, single_peak_level=-6.0, single_peak="split")
                              .classify(values)) == 1.0
    # two peaks: the rule for one peak does not matter
    two = np.concatenate([10 ** rng.normal(-6, 0.3, 1000), values])
    a = L.histogram_threshold(two, single_peak_level=-3.0, single_peak="split")
    b = L.histogram_threshold(two, single_peak_level=-3.0)
    assert a.modality == b.modality == 2 and a.log10_threshold == b.log10_threshold
    with pytest.raises(ValueError, match="single_peak must be one of"):
        L.histogram_threshold(values, single_peak="half")


def test_relative_differences_undo_each_indicators_scale():
    from ldpend.threshold import relative_differences

    table = pd.DataFrame({"LD": [10.0, 20.0, 30.0], "D": [1e-3, 2e-3, 3e-3], "R": [1e-4, 0.0, 1e-2],
                          "C": [20.0, 40.0, 60.0], "S": [2e5, 4e5, 6e5]})
    rel = relative_differences(table, spacing=1e-4)
    np.testing.assert_allclose(rel.D, table.D)
    np.testing.assert_allclose(rel.R, table.R)
    np.testing.assert_allclose(rel.C, table.C * 1e-4 / 20.0)  # the median LD is 20
    np.testing.assert_allclose(rel.S, table.S * 1e-8 / 20.0)


def test_a_lone_peak_between_the_two_scales_is_chaotic_by_default():
    """A single peak at delta ~ 10^-2.3 (chaotic orbits after tau = 700, measured against SALI) is
    chaotic at the default critical value 1e-3 and regular at 1e-2; one at 10^-4.5 is regular."""
    from ldpend.threshold import SINGLE_PEAK_DELTA

    assert SINGLE_PEAK_DELTA == 1e-3
    rng = np.random.default_rng(11)
    n, spacing, ld = 400, 1e-4, 100.0
    for log_delta, default, at_1e2 in ((-2.3, 1.0, 0.0), (-4.5, 0.0, 0.0)):
        d = 10.0 ** rng.normal(log_delta, 0.15, n)
        df = pd.DataFrame({"LD": np.full(n, ld), "D": d, "R": d, "C": d * ld / spacing,
                           "S": d * ld / spacing**2, "status": np.zeros(n, int)})
        res = L.classify(df, spacing=spacing)
        assert all(res.thresholds[x].modality == 1 for x in L.INDICATORS)
        assert all(res.fractions[x] == default for x in L.INDICATORS)
        old = L.classify(df, spacing=spacing, delta=1e-2)
        assert all(old.fractions[x] == at_1e2 for x in L.INDICATORS)
