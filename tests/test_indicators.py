"""The chaos indicators D, R, C, S (paper, eq. chaos_inds)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ldpend as L
from ldpend.indicators import indicators_from_ld


def test_indicator_formulas_by_hand():
    # neighbours (θ1+s, θ1-s, p1+s, p1-s), s = 0.1
    ind = indicators_from_ld([10.0, 10.0], [[11.0, 9.0, 10.5, 9.5], [12.0, 9.0, 10.0, 10.0]], 0.1)
    np.testing.assert_allclose(ind["D"], [3.0 / 40, 3.0 / 40])
    np.testing.assert_allclose(ind["R"], [0.0, 1.0 / 40], atol=1e-15)
    np.testing.assert_allclose(ind["C"], [7.5, 7.5])
    np.testing.assert_allclose(ind["S"], [0.0, 50.0], atol=1e-9)
    assert ind["n_dirs"].tolist() == [2, 2]


@settings(max_examples=50, deadline=None)
@given(l0=st.floats(1.0, 1e4), gx=st.floats(-1e3, 1e3), gy=st.floats(-1e3, 1e3), s=st.floats(1e-6, 1e-2))
def test_linear_ld_field_has_no_curvature(l0, gx, gy, s):
    """For an LD field linear in (θ1, p1): S = 0, R = 0, C = (|gx| + |gy|)/2, D = C s / L0."""
    ld = np.array([[l0 + gx * s, l0 - gx * s, l0 + gy * s, l0 - gy * s]])
    ind = indicators_from_ld([l0], ld, s)
    scale = l0 * 1e-12
    assert ind["S"][0] * s**2 <= 8 * scale
    assert ind["R"][0] <= 1e-12
    assert ind["C"][0] == pytest.approx((abs(gx) + abs(gy)) / 2, abs=4 * scale / s)
    assert ind["D"][0] == pytest.approx(ind["C"][0] * s / l0, rel=1e-9, abs=1e-15)


def test_missing_neighbours_drop_their_direction():
    ld = [[11.0, 9.0, 99.0, 9.5]]
    ind = indicators_from_ld([10.0], ld, 0.1, valid=[[True, True, False, True]])
    assert ind["n_dirs"][0] == 1
    assert ind["D"][0] == pytest.approx(2.0 / 20)
    assert ind["C"][0] == pytest.approx(10.0)
    none = indicators_from_ld([10.0], [[np.nan, 9.0, np.nan, 9.5]], 0.1)
    assert none["n_dirs"][0] == 0 and math.isnan(none["D"][0]) and math.isnan(none["S"][0])


@pytest.mark.parametrize("mode,min_work", [("paper", 100_000), ("fast", 10_000)])
def test_regular_and_chaotic_points_of_figure_3(mode, min_work):
    """α = σ = 1, H0 = 20 (paper's figure 3): a regular and a chaotic point, paper's settings, both
    LD modes (``nfev``: right-hand-side evaluations in the paper's mode, Taylor steps in the fast one)."""
    pend = L.DoublePendulum(1.0, 1.0)
    df = L.chaos_indicators(pend, 20.0, [0.12, 1.96], [0.55, 5.31], mode=mode)
    assert list(df.columns[:7]) == ["theta1", "p1", "LD", "D", "R", "C", "S"]
    assert (df["status"] == 0).all() and (df["n_dirs"] == 2).all()
    reg, cha = df.iloc[0], df.iloc[1]
    for name in ("D", "C", "S"):
        assert cha[name] > 100 * reg[name], name
    assert reg["D"] < 1e-4 < 1e-3 < cha["D"]
    assert df["energy_drift"].abs().max() < 20 * 1e-5
    assert df.attrs["spacing"] == 1e-4 and df.attrs["tau"] == 700.0
    assert (df["nfev"] > 5 * min_work).all() and df.attrs["mode"] == mode


def test_neighbour_outside_the_section_is_handled():
    pend = L.DoublePendulum(1.0, 1.0)
    from ldpend.section import section_p1_max

    pmax = float(section_p1_max(pend, 20.0, 0.5))
    df = L.chaos_indicators(pend, 20.0, [0.5], [pmax - 5e-5], tau=20.0)
    assert df["n_dirs"].iloc[0] == 1 and np.isfinite(df["D"].iloc[0])


@pytest.mark.parametrize("args,kwargs,name", [
    ((20.0, [0.1], [100.0]), {}, "off the section"),
    ((-5.0, [0.1], [0.0]), {}, "energy"),
    ((20.0, [0.1, 0.2], [0.0]), {}, "theta1 and p1"),
    ((20.0, [], []), {}, "at least one"),
    ((20.0, [0.1], [0.0]), {"spacing": 0.0}, "spacing"),
    ((20.0, [0.1], [0.0]), {"tau": -1.0}, "tau"),
    ((20.0, [math.nan], [0.0]), {}, "theta1"),
])
def test_bad_input(args, kwargs, name):
    with pytest.raises(ValueError, match=name):
        L.chaos_indicators(L.DoublePendulum(1.0, 1.0), *args, **kwargs)
