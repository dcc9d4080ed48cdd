"""The Poincaré section Σ(H0): states, sampling, neighbours, crossings, time-reversal symmetry."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ldpend as L
from ldpend.integrate import solve
from ldpend.model import pendulum_rhs
from ldpend.section import neighbours, section_p1_max


@settings(max_examples=60, deadline=None)
@given(i=st.floats(-4, 4), j=st.floats(-4, 4), e=st.floats(0.01, 1.5), u=st.floats(0, 1), w=st.floats(-0.999, 0.999))
def test_section_state_is_on_the_energy_shell(i, j, e, u, w):
    pend = L.DoublePendulum(2.0**i, 2.0**j)
    h1, _, _, h4 = pend.critical_energies()
    energy = h1 + e * (h4 - h1)
    theta1 = u * L.section_theta1_max(pend, energy)
    pmax = float(section_p1_max(pend, energy, theta1))
    if not np.isfinite(pmax) or pmax == 0:
        return
    p1 = w * pmax
    s = L.section_state(pend, energy, theta1, p1)
    assert s.shape == (4,)
    assert s[1] == 0.0
    assert pend.energy(s) == pytest.approx(energy, abs=1e-9 * max(1.0, abs(energy)))
    assert pend.vector_field(s)[1] > 0.0  # theta2' > 0


def test_section_state_broadcasts_and_rejects_points_off_the_section():
    pend = L.DoublePendulum(1.0, 1.0)
    s = L.section_state(pend, 20.0, np.array([0.1, 0.2, 3.0]), 1.0)
    assert s.shape == (3, 4)
    with pytest.raises(ValueError, match="off the section"):
        L.section_state(pend, 20.0, 0.1, 100.0)
    with pytest.raises(ValueError, match="energy"):
        L.section_state(pend, -3.5, 0.1, 0.0)  # below H1 = -3
    with pytest.raises(ValueError, match="theta1"):
        L.section_state(pend, 20.0, math.nan, 0.0)
    with pytest.raises(ValueError, match="pend"):
        L.section_state("pendulum", 20.0, 0.1, 0.0)


def test_sample_section_is_reproducible_uniform_and_inside():
    pend = L.DoublePendulum(1.0, 8.0)
    energy = -5.0  # below H3 = 8: theta1 is bounded
    a = L.sample_section(pend, energy, 3000, seed=11)
    b = L.sample_section(pend, energy, 3000, seed=11)
    c = L.sample_section(pend, energy, 100, seed=11)
    d = L.sample_section(pend, energy, 3000, seed=12)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[:100], c)  # prefix property
    assert not np.array_equal(a, d)
    assert a.shape == (3000, 2)
    assert np.all(L.on_section(pend, energy, a[:, 0], a[:, 1]))
    assert a[:, 0].min() >= 0 and a[:, 0].max() <= L.section_theta1_max(pend, energy)
    # uniform in area: the fraction with theta1 < t equals the area fraction (binomial 5 sigma)
    t = 0.5 * L.section_theta1_max(pend, energy)
    grid = np.linspace(0, L.section_theta1_max(pend, energy), 20001)
    width = 2 * np.nan_to_num(section_p1_max(pend, energy, grid))
    area_frac = np.trapezoid(width[grid < t], grid[grid < t]) / np.trapezoid(width, grid)
    frac = np.mean(a[:, 0] < t)
    assert abs(frac - area_frac) < 5 * math.sqrt(area_frac * (1 - area_frac) / 3000)


def test_sample_section_golden_values():
    """The first points for a seed are fixed forever (PCG64 stream): changing them breaks stored data."""
    pts = L.sample_section(L.DoublePendulum(1.0, 1.0), 20.0, 3, seed=0)
    np.testing.assert_allclose(pts, [[2.0010742, -4.4162565], [0.1287221, -9.274608], [2.5549638, 7.9180248]], atol=1e-6)


def test_sample_section_bad_input():
    pend = L.DoublePendulum(1.0, 1.0)
    with pytest.raises(ValueError, match="n"):
        L.sample_section(pend, 20.0, 0, 1)
    with pytest.raises(ValueError, match="seed"):
        L.sample_section(pend, 20.0, 10, -1)
    with pytest.raises(ValueError, match="energy"):
        L.sample_section(pend, -4.0, 10, 1)


def test_neighbours_on_shell_and_flagged_off_it():
    pend = L.DoublePendulum(1.0, 1.0)
    pmax = float(section_p1_max(pend, 20.0, 0.5))
    states, valid = neighbours(pend, 20.0, [0.5, 0.5], [0.0, pmax - 5e-5], 1e-4)
    assert valid[0].all()
    assert valid[1].tolist() == [True, True, False, True]  # p1 + s is off the section
    np.testing.assert_allclose(pend.energy(states[valid]), 20.0, atol=1e-11)
    np.testing.assert_allclose(states[0, :, 0], [0.5 + 1e-4, 0.5 - 1e-4, 0.5, 0.5])
    np.testing.assert_allclose(states[0, :, 2], [0.0, 0.0, 1e-4, -1e-4])


def _mirror(state):
    """The time-reversal symmetry of the section: (θ, p) -> (-θ, p), t -> -t."""
    return np.array([-state[0], -state[1], state[2], state[3]])


@pytest.mark.parametrize("theta1,p1", [(0.12, 0.55), (1.96, 5.31)])
def test_time_reversal_symmetry(theta1, p1):
    """The orbit of (-θ1, p1) forward is the mirror image of the orbit of (θ1, p1) backward."""
    pend = L.DoublePendulum(1.0, 1.0)
    s = L.section_state(pend, 20.0, theta1, p1)
    s_mirror = L.section_state(pend, 20.0, -theta1, p1)
    np.testing.assert_allclose(s_mirror, _mirror(s), atol=1e-15)
    fwd, st1 = solve(pendulum_rhs, s_mirror, pend.params, 5.0, rtol=1e-12, atol=1e-12)
    bwd, st2 = solve(pendulum_rhs, s, pend.params, -5.0, rtol=1e-12, atol=1e-12)
    assert st1["status"] == st2["status"] == 0
    np.testing.assert_allclose(fwd, _mirror(bwd), atol=1e-9)
    # LD_f(-θ1, p1) = LD_b(θ1, p1): the integrand sum |f_i|^p is invariant under the symmetry
    from ldpend.descriptors import ld_rhs
    ldf = L.lagrangian_descriptor(pend, s_mirror, tau=5.0, rtol=1e-12, atol=1e-12)[0]
    yb, _ = solve(ld_rhs, np.r_[s, 0.0], [pend.alpha, pend.beta, 0.5], -5.0, rtol=1e-12, atol=1e-12)
    assert ldf == pytest.approx(-yb[4], rel=1e-7)  # LD quadrature error at rtol 1e-12 is ~1e-8


def test_poincare_crossings_lie_on_the_section():
    pend = L.DoublePendulum(1.0, 1.0)
    df = L.poincare_section(pend, 20.0, [0.12, 1.96], [0.55, 5.31], 150.0)
    assert set(df["orbit"]) == {0, 1}
    assert df.attrs["status"] == [0, 0]
    assert (df["t"] > 0).all() and (df["t"] <= 150.0).all()
    assert df["theta1"].between(-math.pi, math.pi).all()
    assert df["energy_error"].abs().max() < 1e-7
    # theta2 = 0 mod 2π to round-off at the located crossing, and theta2' > 0 there
    for orbit, g in df.groupby("orbit"):
        s = L.section_state(pend, 20.0, [0.12, 1.96][orbit], [0.55, 5.31][orbit])
        events, _ = L.integrate.crossings(pendulum_rhs, s[None], pend.params, 150.0, index=1, period=2 * math.pi,
                                          rtol=1e-10, atol=1e-10, scale_cap=[math.pi, math.pi, np.inf, np.inf])
        th2 = events[0][:, 2]
        k = np.round(th2 / (2 * math.pi))
        assert np.all(k >= 1)
        np.testing.assert_allclose(th2, 2 * math.pi * k, atol=1e-11)
        assert np.all(pend.vector_field(events[0][:, 1:5])[:, 1] > 0)
        assert len(events[0]) == len(g)
