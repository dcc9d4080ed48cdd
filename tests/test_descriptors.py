"""Lagrangian descriptors: against SciPy, golden values, energy conservation, failures, bad input."""

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ldpend as L
from ldpend.descriptors import _ld_rhs, integrate_ld
from ldpend.integrate import solve
from ldpend.model import pendulum_rhs

# Regular orbits (small D at tau = 700; see tests/test_indicators.py) and one chaotic orbit.
REGULAR = [(1.0, 8.0, -9.0, 0.2, 0.5), (1.0, 1.0, 20.0, 0.12, 0.55), (1.0, 1.0, 20.0, 0.33, 2.55)]
CHAOTIC = [(1.0, 1.0, 20.0, 1.96, 5.31)]


def _scipy_ld(pend, state, tau, rtol):
    params = np.array([pend.alpha, pend.beta, 0.5])

    def f(t, y):
        out = np.empty(5)
        _ld_rhs(t, y, params, out)
        return out

    return solve_ivp(f, (0, tau), np.r_[state, 0.0], method="DOP853", rtol=rtol, atol=rtol).y[4, -1]


@pytest.mark.parametrize("alpha,sigma,energy,theta1,p1", REGULAR)
def test_ld_matches_scipy_dop853_on_regular_orbits(alpha, sigma, energy, theta1, p1):
    """Same method and controller as SciPy; on the LD the step sequences part at the square-root
    cusps, so the two agree to the paper's-mode accuracy (1e-5 relative measured), not to round-off."""
    pend = L.DoublePendulum(alpha, sigma)
    s = L.section_state(pend, energy, theta1, p1)
    ours = L.lagrangian_descriptor(pend, s, tau=100.0, rtol=1e-8, atol=1e-8, angles="raw")[0]
    ref = _scipy_ld(pend, s, 100.0, 1e-8)
    assert ours == pytest.approx(ref, rel=1e-4)


def test_flow_matches_scipy_step_for_step():
    """On the smooth 4-D flow (no cusps) our DOP853 takes exactly SciPy's steps, and the two
    agree far better (round-off, 5e-12 at t = 5) than either agrees with the truth (2e-6)."""
    pend = L.DoublePendulum(1.0, 1.0)
    s = L.section_state(pend, 20.0, 0.12, 0.55)
    y, stats = solve(pendulum_rhs, s, pend.params, 5.0, rtol=1e-8, atol=1e-8)
    ref = solve_ivp(lambda t, y: pend.vector_field(y), (0, 5.0), s, method="DOP853", rtol=1e-8, atol=1e-8)
    assert stats["nfev"] == ref.nfev
    np.testing.assert_allclose(y, ref.y[:, -1], rtol=0, atol=1e-10)


def test_golden_regular_ld():
    """alpha=1, sigma=8, H0=-9, (theta1, p1) = (0.2, 0.5), tau=700: LD = 2101.08002 (+-2e-4).

    The paper's scheme does not converge smoothly with the tolerance (the square-root cusps of
    the integrand): measured 2101.13500 (rtol 1e-8), 2101.08036 (1e-10), 2101.08040 (1e-11),
    2101.08012 (1e-12), 2101.08018 (1e-13), 2101.08002 (1e-14); a change of the last bit of sin
    moved the 1e-13 value by 7e-8 relative.  So the golden value is good to ~1e-7 only; the
    converged reference is the fast-LD issue's business."""
    pend = L.DoublePendulum(1.0, 8.0)
    s = L.section_state(pend, -9.0, 0.2, 0.5)
    golden = 2101.08002
    for rtol in (1e-13, 1e-14):
        assert L.lagrangian_descriptor(pend, s, rtol=rtol, atol=rtol)[0] == pytest.approx(golden, rel=1e-7)
    # the paper's tolerance: good to the 1e-5 level only (design notes: 1e-5 to 8e-4)
    assert L.lagrangian_descriptor(pend, s)[0] == pytest.approx(golden, rel=1e-4)


def test_convergence_table_errors_fall_with_the_tolerance_against_the_reference():
    from ldpend.descriptors import convergence_table
    from ldpend.fast import REFERENCE_TOL, reference_ld

    pend = L.DoublePendulum(1.0, 8.0)
    states = L.section_state(pend, -9.0, np.array([0.2, 0.3]), np.array([0.5, 0.2]))
    table = convergence_table(pend, states, rtols=(1e-6, 1e-10), tau=30.0)
    assert list(table.columns) == ["state", "mode", "rtol", "LD", "rel_error"] and len(table) == 2 * 2 * 2 + 2
    ref = table[table["mode"] == "reference"]
    assert (ref.rtol == REFERENCE_TOL).all() and (ref.rel_error == 0).all()
    np.testing.assert_array_equal(ref.LD, reference_ld(pend, states, tau=30.0))
    err = table[table["mode"] != "reference"].pivot_table(index=["mode", "state"], columns="rtol", values="rel_error")
    assert (err[1e-10] < err[1e-6]).all() and (err[1e-10] < 1e-8).all()
    # at equal tolerance the fast mode is the more accurate
    assert (err.loc["fast", 1e-6] < err.loc["paper", 1e-6]).all()


@pytest.mark.parametrize("alpha,sigma,energy,theta1,p1", REGULAR + CHAOTIC + [(1.0, 8.0, 100.0, 1.0, 3.0)])
def test_energy_conservation(alpha, sigma, energy, theta1, p1):
    """|ΔH|/max(1, |H0|) over tau = 700: < 1e-5 (5 significant digits) at the paper's rtol = 1e-8,
    < 1e-6 at 1e-9.  (The paper claims 4 digits at 1e-8; with raw angles we measure 3.4 at worst.)"""
    pend = L.DoublePendulum(alpha, sigma)
    s = L.section_state(pend, energy, theta1, p1)
    scale = max(1.0, abs(energy))
    _, _, stats, drift = integrate_ld(pend, s, rtol=1e-8, atol=1e-8)
    assert stats[0, 0] == 0
    assert abs(drift[0]) / scale < 1e-5
    _, _, _, drift9 = integrate_ld(pend, s, rtol=1e-9, atol=1e-9)
    assert abs(drift9[0]) / scale < 1e-6


def test_ld_is_positive_additive_and_shape_checked():
    pend = L.DoublePendulum(1.0, 1.0)
    s = L.section_state(pend, 20.0, [0.12, 0.33], [0.55, 2.55])
    ld = L.lagrangian_descriptor(pend, s, tau=50.0)
    assert ld.shape == (2,) and np.all(ld > 0)
    # p = 1: the integrand is the 1-norm of the vector field
    ld1 = L.lagrangian_descriptor(pend, s[:1], tau=1e-6, p=1.0, rtol=1e-12, atol=1e-12)[0]
    assert ld1 == pytest.approx(1e-6 * np.abs(pend.vector_field(s[0])).sum(), rel=1e-3)
    ld_general = L.lagrangian_descriptor(pend, s[:1], tau=1e-6, p=0.3, rtol=1e-12, atol=1e-12)[0]
    assert ld_general == pytest.approx(1e-6 * (np.abs(pend.vector_field(s[0])) ** 0.3).sum(), rel=1e-3)


def test_failures_raise_or_give_flagged_nan():
    pend = L.DoublePendulum(1.0, 1.0)
    s = L.section_state(pend, 20.0, [0.12, 0.33], [0.55, 2.55])
    with pytest.raises(L.IntegrationError, match="maximum number of steps"):
        L.lagrangian_descriptor(pend, s, max_steps=50)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ld = L.lagrangian_descriptor(pend, s, max_steps=50, on_failure="nan")
    assert np.all(np.isnan(ld))
    assert any("NaN" in str(x.message) for x in w)


@pytest.mark.parametrize("kwargs,name", [
    ({"tau": 0.0}, "tau"), ({"tau": -700.0}, "tau"), ({"tau": math.nan}, "tau"),
    ({"p": 0.0}, "p"), ({"p": 1.5}, "p"), ({"rtol": 0.0}, "rtol"), ({"atol": 2.0}, "atol"),
    ({"mode": "taylor"}, "mode"), ({"angles": "degrees"}, "angles"), ({"on_failure": "ignore"}, "on_failure"),
    ({"max_steps": 0}, "max_steps"),
])
def test_bad_input(kwargs, name):
    pend = L.DoublePendulum(1.0, 1.0)
    s = L.section_state(pend, 20.0, 0.12, 0.55)
    with pytest.raises(ValueError, match=name):
        L.lagrangian_descriptor(pend, s, **kwargs)


def test_bad_states_and_model():
    pend = L.DoublePendulum(1.0, 1.0)
    with pytest.raises(ValueError, match="states"):
        L.lagrangian_descriptor(pend, [[0.0, 0.0, math.nan, 1.0]])
    with pytest.raises(ValueError, match="states"):
        L.lagrangian_descriptor(pend, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="states"):
        L.lagrangian_descriptor(pend, np.zeros((0, 4)))
    with pytest.raises(ValueError, match="pend"):
        L.lagrangian_descriptor(None, np.zeros(4))
