"""Fits of the chaotic fraction: recovered parameters, R², windows, bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ldpend as L
from ldpend.fits import decay_window, fit_exponential, fit_linear, growth_window, r_squared


@settings(max_examples=30, deadline=None)
@given(a=st.floats(0.05, 2.0), b=st.floats(0.005, 0.2), x0=st.floats(-20, 20))
def test_exact_exponential_decay_is_recovered(a, b, x0):
    x = np.linspace(x0, x0 + 100, 60)
    fit = fit_exponential(x, a * np.exp(-b * x), "exp_decay")
    assert fit.A == pytest.approx(a, rel=1e-5) and fit.B == pytest.approx(b, rel=1e-5)
    assert fit.r2 == pytest.approx(1.0, abs=1e-9)


def test_growth_and_linear_and_noise():
    rng = np.random.default_rng(1)
    x = np.linspace(-10, -8, 40)
    y = 0.9 * np.exp(0.8 * (x + 8)) * (1 + 0.01 * rng.normal(size=x.size))
    fit = fit_exponential(x, y, "exp_growth")
    assert fit.B == pytest.approx(0.8, rel=0.05) and fit.r2 > 0.99
    line = fit_linear(x, 3 * x + 2)
    assert (line.A, line.B) == (pytest.approx(3), pytest.approx(2)) and line.r2 == pytest.approx(1)
    # an exponential decay is fitted better by the exponential than by a line
    xd = np.linspace(10, 140, 131)
    yd = 0.4 * np.exp(-0.03 * xd) + 0.005 * rng.normal(size=xd.size)
    assert fit_exponential(xd, yd).r2 > fit_linear(xd, yd).r2
    assert r_squared([1, 2, 3], [1, 2, 3]) == 1.0
    assert "exp(-" in fit_exponential(xd, yd).formula()


def test_windows():
    pend = L.DoublePendulum(1.0, 8.0)
    assert growth_window(pend) == (-10.0, -8.0)
    assert decay_window(pend)[0] == 10.0
    small = L.DoublePendulum(0.25, 1.0)  # alpha (1 + sigma) < 1: H3 < H2
    assert growth_window(small)[1] == small.critical_energies()[2]


def test_degenerate_data_give_nan_not_a_fake_fit():
    fit = fit_exponential([1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 0.0], "exp_growth")
    assert np.isnan(fit.A) and np.isnan(fit.r2)
    assert np.isnan(fit_linear([1.0, 2.0, 3.0], [0.5, 0.5, 0.5]).r2)  # R² is undefined for constant data


def test_bad_input():
    with pytest.raises(ValueError, match="kind"):
        fit_exponential([1, 2, 3], [1, 2, 3], "power")
    with pytest.raises(ValueError, match="at least 3"):
        fit_linear([1, 2], [1, 2])
    with pytest.raises(ValueError, match="same length"):
        fit_linear([1, 2, 3], [1, 2])


def test_fit_table_recovers_synthetic_decay_and_growth():
    import pandas as pd

    from ldpend.fits import fit_table

    rows = []
    for sigma in (1.0, 8.0):
        pend = L.DoublePendulum(1.0, sigma)
        h1, h2, h3, h4 = pend.critical_energies()
        for e in np.linspace(h1 + 0.01, min(h2, h3) - 0.01, 8):
            rows.append({"alpha": 1.0, "sigma": sigma, "energy": e, "fraction_S": 0.01 * np.exp(0.9 * (e - h1))})
        for e in h4 + 0.025 + np.arange(40.0):
            rows.append({"alpha": 1.0, "sigma": sigma, "energy": e, "fraction_S": 0.8 * np.exp(-0.03 * e)})
    table = fit_table(pd.DataFrame(rows))
    assert list(table["sigma"]) == [1.0, 1.0, 8.0, 8.0] and list(table["regime"]) == ["growth", "decay"] * 2
    np.testing.assert_allclose(table["R2_exp"], 1.0, atol=1e-9)
    np.testing.assert_allclose(table["B"], [0.9, 0.03, 0.9, 0.03], rtol=1e-6)
    assert (table["R2_lin"] < 1.0).all()
    assert fit_table(pd.DataFrame(rows), min_levels=100).empty


def test_rate_standard_error_covers_the_true_rate():
    """B_se is the rate's sampling error: on binomial fractions (100 points per level, as the
    book's sweeps) the interval B +- 2 B_se holds the true rate in about 90 % of fits (a B_se
    half as large would give ~68 %, twice as large ~100 %)."""
    rng = np.random.default_rng(0)
    x = 10.0 + np.arange(130.0)
    c = 0.6 * np.exp(-0.03 * (x - 10.0))
    fits = [fit_exponential(x, rng.binomial(100, c) / 100) for _ in range(200)]
    assert all(np.isfinite(f.B_se) and f.B_se > 0 for f in fits)
    cover = np.mean([abs(f.B - 0.03) < 2 * f.B_se for f in fits])
    assert 0.8 <= cover <= 0.99, cover
    assert np.isnan(fit_linear(x, c).B_se)


def test_fraction_interval_is_exact():
    from ldpend.fits import fraction_interval

    lo, hi = fraction_interval([0, 5000, 10_000], [10_000, 10_000, 10_000])
    assert lo[0] == 0.0 and hi[0] == pytest.approx(1 - 0.025 ** (1 / 10_000))
    assert lo[1] < 0.5 < hi[1] and hi[1] - lo[1] == pytest.approx(2 * 1.96 * 0.005, rel=0.02)
    assert hi[2] == 1.0
    with pytest.raises(ValueError, match="0 <= k <= n"):
        fraction_interval([3], [2])
    with pytest.raises(ValueError, match="confidence"):
        fraction_interval([1], [2], confidence=1.5)


def test_binomial_growth_recovers_a_known_rate():
    from ldpend.fits import fit_binomial_growth

    rng = np.random.default_rng(7)
    x = np.array([-9.975, -9.475, -8.975, -8.475])
    n = np.full(4, 10_000)
    A, B = 0.02 * np.exp(1.5 * 8.475), 1.5  # 2 % chaotic at the last level, 4.7x per unit of energy
    hits = 0
    for _ in range(20):
        k = rng.binomial(n, A * np.exp(B * x))
        fit = fit_binomial_growth(x, k, n)
        assert fit.n_points == 40_000 and fit.n_chaotic == k.sum() and not fit.reason
        hits += fit.B_low <= B <= fit.B_high
    assert hits >= 17  # the 95 % interval covers the true rate in most draws
    assert fit(x[-1]) == pytest.approx(0.02, rel=0.2)


def test_binomial_growth_without_chaotic_points_is_undetermined():
    from ldpend.fits import fit_binomial_growth

    fit = fit_binomial_growth([1.0, 2.0, 3.0], [0, 0, 4], [100, 100, 100])
    assert np.isnan(fit.B) and "1 of 3 levels" in fit.reason
    with pytest.raises(ValueError, match="one length"):
        fit_binomial_growth([1.0], [0], [10])
