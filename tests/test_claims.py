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
