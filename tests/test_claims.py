"""The paper's claims on Figure 5's maxima: strict and within two standard errors."""

import pandas as pd
import pytest

from ldpend.claims import fig5_claims


def _peak(values):
    return pd.DataFrame([{"alpha": a, "sigma": s, "max_fraction": f} for (a, s), f in values.items()])


RIDGE = {(0.5, 0.5): 0.40, (0.5, 1.0): 0.50, (0.5, 2.0): 0.60,
         (1.0, 0.5): 0.80, (1.0, 1.0): 0.80, (1.0, 2.0): 0.80,
         (2.0, 0.5): 0.60, (2.0, 1.0): 0.50, (2.0, 2.0): 0.40}


def test_a_ridge_at_alpha_one_satisfies_every_claim():
    table, claims = fig5_claims(_peak(RIDGE), n_points=100)
    assert table.loc[2.0, 0.5] == 0.60 and list(table.columns) == [0.5, 1.0, 2.0]
    assert len(claims) == 3 * 2 + 2  # two per sigma row, one per alpha column other than 1
    assert claims.strict.all() and claims["within 2 s.e."].all()
    assert "argmax alpha = 1" in claims.set_index("claim").loc["sigma = 1: maximum at alpha = 1", "detail"]
    assert "rho(log sigma, max) = -1.00" in claims.set_index("claim").loc[
        "alpha = 2 > 1: more chaos for smaller sigma", "detail"]


def test_a_small_violation_fails_strictly_and_holds_within_the_sampling_error():
    values = dict(RIDGE)
    values[(2.0, 0.5)] = 0.83  # above alpha = 1 at sigma = 0.5 by 0.03
    for n, lenient in ((100, True), (100_000, False)):
        claims = fig5_claims(_peak(values), n_points=n)[1].set_index("claim")
        row = claims.loc["sigma = 0.5: maximum at alpha = 1"]
        assert not row.strict and row["within 2 s.e."] == lenient and "argmax alpha = 2" in row.detail
    assert claims.loc["sigma = 1: maximum at alpha = 1", "strict"]


def test_rows_and_columns_too_short_are_not_tested_and_bad_input():
    small = {k: v for k, v in RIDGE.items() if k[0] != 0.5}  # two alphas: no sigma row is tested
    claims = fig5_claims(_peak(small), n_points=100)[1]
    assert list(claims.claim) == ["alpha = 2 > 1: more chaos for smaller sigma"]
    with pytest.raises(ValueError, match="lacks column"):
        fig5_claims(_peak(RIDGE).drop(columns="max_fraction"), 100)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fig5_claims(_peak({**RIDGE, (1.0, 1.0): 1.5}), 100)
    with pytest.raises(ValueError, match="n_points"):
        fig5_claims(_peak(RIDGE), 0)


def test_fig5_shape_reads_the_ridge_and_the_trends():
    import numpy as np

    from ldpend.claims import fig5_shape

    values = {**RIDGE, (4.0, 0.5): 0.30, (4.0, 1.0): 0.20, (4.0, 2.0): 0.10}
    table, _ = fig5_claims(_peak(values), n_points=100)
    rows, cols = fig5_shape(table)
    assert rows.on_ridge.all() and (rows.alpha_at_min == 4.0).all()
    assert rows.loc[0.5, "alpha_at_max"] == 1.0 and rows.loc[2.0, "max_fraction"] == 0.80
    assert cols.loc[2.0, "rho"] == pytest.approx(-1.0) and cols.loc[0.5, "rho"] == pytest.approx(1.0)
    assert np.isnan(cols.loc[1.0, "rho"])  # a constant column has no rank correlation
    assert (cols.loc[4.0, "min"], cols.loc[4.0, "max"]) == (0.10, 0.30)
    rows, _ = fig5_shape(table, ridge=(1.0, 1.0))
    assert rows.on_ridge.all()
    off = table.copy()
    off.loc[1.0, 4.0] = 0.95  # the row sigma = 1 now peaks at alpha = 4, off the ridge
    assert list(fig5_shape(off)[0].on_ridge) == [True, False, True]
    with pytest.raises(ValueError, match="ridge"):
        fig5_shape(table, ridge=(2.0, 4.0))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fig5_shape(table * 2)
    with pytest.raises(ValueError, match="non-empty"):
        fig5_shape(table.iloc[:0])


def test_the_peak_claim_and_its_intervals():
    import numpy as np

    from ldpend.claims import peak_claim

    levels = pd.DataFrame({"energy": [15.025, 16.025, 17.025, 18.025, 19.025, 20.025],
                           "fraction_S": [0.5, 0.45, 0.65, 0.6, 0.5, 0.4], "n_points": 1000})
    pk = peak_claim(levels)
    assert pk["peak_energy"] == 17.025 and pk["peak_fraction"] == 0.65
    assert pk["rise"] == pytest.approx(0.20) and pk["fall"] == pytest.approx(0.15)
    half = 1.96 * np.sqrt(0.65 * 0.35 / 1000 + 0.45 * 0.55 / 1000)
    assert pk["rise_low"] == pytest.approx(0.20 - half) and pk["rise_high"] == pytest.approx(0.20 + half)
    with pytest.raises(ValueError, match="16.025"):
        peak_claim(levels[levels.energy != 16.025])
    with pytest.raises(ValueError, match="no level between"):
        peak_claim(levels[~levels.energy.between(16.5, 18.5)])


def test_difference_se_is_the_binomial_error_of_a_difference():
    import numpy as np

    from ldpend.claims import difference_se

    assert difference_se(0.5, 0.5, 100) == pytest.approx(np.sqrt(0.005))
    assert difference_se(0.9, 0.2, 100, 400) == pytest.approx(np.sqrt(0.09 / 100 + 0.16 / 400))
    assert difference_se(0.0, 1.0, 50) == 0.0  # no spread at the ends
    f = np.array([0.1, 0.5, 0.7])
    assert np.allclose(difference_se(f, f[::-1], 200), difference_se(f[::-1], f, 200))  # symmetric, elementwise


def test_chaos_maxima_leaves_single_peaked_levels_out_on_request():
    from ldpend.claims import chaos_maxima

    levels = pd.DataFrame({"alpha": 1.0, "sigma": 1.0, "energy": [1.0, 2.0, 3.0],
                           "fraction_S": [0.2, 1.0, 0.6], "modality_S": [2, 1, 2]})
    assert chaos_maxima(levels).iloc[0][["max_fraction", "energy"]].tolist() == [1.0, 2.0]
    two = chaos_maxima(levels, two_peaked_only=True).iloc[0]
    assert (two.max_fraction, two.energy, two.levels) == (0.6, 3.0, 2)
    with pytest.raises(ValueError, match="fraction_D"):
        chaos_maxima(levels, "D")


def test_figure_5_claims_a_partial_grid_cannot_test_read_not_testable():
    """A grid without alpha < 1 (a slice stored so far) tests the other three claims and says so for the fourth."""
    from ldpend.claims import _fig5_rows

    right = {(a, s): f for (a, s), f in RIDGE.items() if a >= 1.0}
    right.update({(4.0, 0.5): 0.45, (4.0, 1.0): 0.40, (4.0, 2.0): 0.30})
    rows = pd.DataFrame(_fig5_rows(_peak(right), 100, "9 pairs", "store")).set_index("claim")
    assert len(rows) == 4
    less = rows.loc["For α < 1 chaos increases as σ gets larger"]
    assert less.verdict == "not testable at this size" and pd.isna(less.value)
    assert rows.loc["For every σ the maximum over α is at equal lengths (α = 1)"].verdict == "holds"
    assert rows.loc["For every σ the maximum over α is at equal lengths (α = 1)"].value == 1.0
    more = rows.loc["For α > 1 chaos increases as σ gets smaller"]
    assert more.verdict == "holds" and more.value == 1.0  # both columns fall as sigma grows


def test_the_paper_claims_on_the_stored_sweeps():
    """Golden verdicts of the stores under data/ (the results chapter's claims table)."""
    from pathlib import Path

    from ldpend.claims import VERDICTS, paper_claims

    root = Path(__file__).resolve().parent.parent
    data = root / "data"
    table = paper_claims(data / "alpha1_sigma8_n1000", data / "fig5_n100", data / "alpha1_n100",
                         data / "fig7a_n10000", root / "benchmarks" / "results" / "cost_claim.json")
    assert table.verdict.isin(VERDICTS).all() and table.value.notna().all()
    assert table.claim.is_unique and len(table) == 12
    v = table.set_index("claim").verdict
    assert v.filter(like="R² of the").eq("holds").all()  # the exponential beats the line above H4
    assert v.filter(like="For α > 1").eq("holds").all()
    assert v.filter(like="from H1 to H2").eq("fails").all()  # no chaos at 10^4 points per level
    growth = table[table.claim.str.contains("H1 to H2")].iloc[0]
    assert growth.value == 0 and 0 < growth.high < 1e-3
