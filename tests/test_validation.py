"""Comparison of classifications with a reference."""

import numpy as np
import pandas as pd
import pytest

import ldpend as L
from ldpend import validation
from ldpend.validation import agreement_table, confusion


def test_confusion_counts_and_na():
    pred = pd.array([True, True, False, False, True, None], dtype="boolean")
    ref = pd.array([True, False, False, True, True, True], dtype="boolean")
    m = confusion(pred, ref)
    assert m.loc["chaotic", "chaotic"] == 2 and m.loc["regular", "chaotic"] == 1
    assert m.loc["chaotic", "regular"] == 1 and m.loc["regular", "regular"] == 1
    assert m.values.sum() == 5  # the NA prediction is not counted
    with pytest.raises(ValueError, match="same length"):
        confusion([True], [True, False])


def test_agreement_table():
    rng = np.random.default_rng(0)
    ref = rng.random(400) < 0.4
    flips = rng.random(400) < 0.1
    table = pd.DataFrame({f"chaotic_{x}": pd.array(ref ^ flips, dtype="boolean") for x in "DRCS"})
    out = agreement_table(table, ref)
    assert list(out.index) == list("DRCS")
    assert out.loc["D", "agreement"] == pytest.approx(1 - flips.mean())
    assert out.loc["D", "n"] == 400
    assert out.loc["D", "false_chaotic"] == int(np.sum(~ref & flips))
    assert out.loc["D", "reference_fraction"] == pytest.approx(ref.mean())
    with pytest.raises(ValueError, match="chaotic_X"):
        agreement_table(table, ref, indicators=("X",))


def test_compare_with_sali_and_sensitivity():
    import ldpend as L
    from ldpend.validation import compare_with_sali, sensitivity

    pend = L.DoublePendulum(1.0, 8.0)
    pts = L.sample_section(pend, -9.0, 8, seed=2)  # H0 = -9 at sigma = 8: regular orbits
    agree, classified, sali_table = compare_with_sali(pend, -9.0, pts[:, 0], pts[:, 1], t_final=300.0, tau=100.0)
    assert list(agree.index.get_level_values(0).unique()) == ["paper", "fast"]
    assert set(classified) == {"paper", "fast"}
    assert (agree["n"] == 8).all()
    assert not sali_table["chaotic"].any()  # SALI: all regular here
    # the counts add up and agree with the agreement column
    counts = agree[["both_chaotic", "false_chaotic", "false_regular", "both_regular"]].sum(axis=1)
    assert (counts == agree["n"]).all()
    np.testing.assert_allclose(agree["agreement"], (agree["both_chaotic"] + agree["both_regular"]) / agree["n"])

    ref = sali_table["chaotic"]
    out = sensitivity(pend, -9.0, pts[:, 0], pts[:, 1], ref,
                      [("base", {"tau": 100.0}, {}), ("coarse bins", {"tau": 100.0}, {"bins": 3}),
                       ("paper", {"tau": 100.0, "mode": "paper"}, {})])
    assert list(out.index) == ["base", "coarse bins", "paper"]
    assert out.loc["base", "seconds"] == out.loc["coarse bins", "seconds"]  # one computation shared
    for k in "DRCS":  # same points, same settings: the default mode is the fast one
        assert out.loc["base", f"agreement_{k}"] == agree.loc["fast"].loc[k, "agreement"]
        assert out.loc["paper", f"agreement_{k}"] == agree.loc["paper"].loc[k, "agreement"]
        assert 0.0 <= out.loc["paper", f"fraction_{k}"] <= 1.0


def test_single_peak_check_against_sali():
    """Regular orbits near the minimum of the potential: SALI finds none chaotic, and both
    readings of the lone peak (regular) agree with it."""
    pend = L.DoublePendulum(1.0, 1.0)
    energy = -2.9
    pts = L.sample_section(pend, energy, 6, seed=3)
    rows = [{"alpha": 1.0, "sigma": 1.0, "energy": energy, "index": i, "theta1": t, "p1": p,
             **{n: 1e-7 for n in "DRCS"}} for i, (t, p) in enumerate(pts)]
    lv = [{"alpha": 1.0, "sigma": 1.0, "energy": e, **{f"fraction_{n}": 0.0 for n in "DRCS"},
           **{f"modality_{n}": m for n in "DRCS"}, **{f"log10_threshold_{n}": th for n in "DRCS"}}
          for e, m, th in [(energy, 1, np.inf), (1.0, 2, -4.0), (2.0, 2, -4.0), (3.0, 2, -4.0)]]
    points, levels = pd.DataFrame(rows), pd.DataFrame(lv)
    out = validation.single_peak_check(points, levels, [energy], 1.0, 1.0, n=4, t_final=300.0)
    assert list(out.indicator) == list("DRCS") and (out.SALI_points == 4).all()
    assert (out.SALI_fraction == 0.0).all() and (out.fraction_pair_rule == 0.0).all()
    assert (out.modality == 1).all()
    with pytest.raises(ValueError, match="not a stored level"):
        validation.single_peak_check(points, levels, [5.5], 1.0, 1.0)
    with pytest.raises(ValueError, match="no stored levels"):
        validation.single_peak_check(points, levels, [energy], 2.0, 1.0)


def test_single_peak_rules_against_sali_labels():
    """A level 98 % chaotic by SALI whose D histogram has one peak (the few regular points make no
    second one): the whole-level reading at delta = 1e-2 calls it regular, the split at 1e-3 finds 0.98."""
    rng = np.random.default_rng(5)
    n, n_reg = 200, 4
    chaotic = np.r_[np.ones(n - n_reg, bool), np.zeros(n_reg, bool)]
    d = np.where(chaotic, 10 ** rng.normal(-2.3, 0.2, n), 10 ** rng.normal(-5.3, 0.8, n))
    pts = pd.DataFrame({"alpha": 1.0, "sigma": 4.0, "energy": 0.925, "LD": 50.0, "D": d, "R": d, "C": d * 50 / 1e-4,
                        "S": d * 50 / 1e-8, "status": 0, "chaotic_SALI": pd.array(chaotic, dtype="boolean"),
                        "SALI_status": 0})
    rules = {"whole": {"single_peak": "whole", "delta": 1e-2}, "split": {"single_peak": "split", "delta": 1e-3}}
    out = validation.single_peak_rules(pts, rules, spacing=1e-4).set_index(["rule", "indicator"])
    assert (out.modality == 1).all() and (out.SALI_fraction == (n - n_reg) / n).all()
    assert (out.loc["whole", "fraction"] == 0.0).all()
    assert (out.loc["split", "fraction"] == (n - n_reg) / n).all() and (out.loc["split", "agreement"] == 1.0).all()
    with pytest.raises(ValueError, match="SALI labels"):
        validation.single_peak_rules(pts.drop(columns="chaotic_SALI"), rules, spacing=1e-4)
    with pytest.raises(ValueError, match="rules is empty"):
        validation.single_peak_rules(pts, {}, spacing=1e-4)
