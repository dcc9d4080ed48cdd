"""The fast LD mode: its quadrature, its derivatives, and its LD against converged references."""

import math
import warnings

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ldpend as L
from ldpend import _quadrature as Q
from ldpend import fast
from ldpend.model import rhs_kernel

from cubics import careful_cubics

DEFAULT = fast.resolution(1e-8)

# Converged LDs (tau = 700, p = 1/2) of two regular orbits: the fast mode at tol 1e-15 with the fine
# quadrature fast.REFERENCE_RESOLUTION (panels of 1 Taylor step, 12 nodes, 16-node Jacobi rules),
# stored to 11 digits.  A second reference (tol 1e-14, panels of 2 steps, 8 nodes, 12-node rules)
# and the paper's mode at rtol 1e-13 (DOP853, a different integrator and quadrature) agree with them
# (benchmarks/results/fast_ld_accuracy.txt).
REFERENCE = [
    (1.0, 8.0, -9.0, 0.2, 0.5, 2101.0800219),
    (1.0, 1.0, 20.0, 0.12, 0.55, 6785.0864913),
]


def _state(alpha, sigma, energy, th, p1):
    pend = L.DoublePendulum(alpha, sigma)
    return pend, np.atleast_2d(L.section_state(pend, energy, th, p1))


@pytest.fixture(scope="module")
def references():
    out = []
    for alpha, sigma, energy, th, p1, approx in REFERENCE:
        pend, s = _state(alpha, sigma, energy, th, p1)
        ld = fast.reference_ld(pend, s)[0]
        assert ld == pytest.approx(approx, rel=1e-9)  # the stored value: the reference did not drift
        out.append((pend, s, ld))
    return out


# ---------------------------------------------------------------- the vector field and its derivative

def test_field_matches_model():
    rng = np.random.default_rng(3)
    for _ in range(50):
        alpha, beta = rng.uniform(0.1, 4.0), rng.uniform(1.1, 9.0)
        y = np.array([rng.uniform(-7, 7), rng.uniform(-7, 7), rng.normal(0, 3), rng.normal(0, 3)])
        want = np.empty(4)
        rhs_kernel(y, alpha, beta, want)
        got = fast._node_fields(math.cos(y[0]), math.sin(y[0]), math.cos(y[1]), math.sin(y[1]), y[2], y[3], alpha,
                                beta)[:4]
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_node_derivatives_match_finite_differences_of_the_flow():
    rng = np.random.default_rng(4)
    for _ in range(30):
        alpha, beta = rng.uniform(0.2, 3.0), rng.uniform(1.2, 6.0)
        th = rng.uniform(-3, 3, 2)
        y = np.array([math.cos(th[0]), math.sin(th[0]), math.cos(th[1]), math.sin(th[1]), rng.normal(), rng.normal()])
        f = np.array(fast._node_fields(*y, alpha, beta)[:4])
        ydot = np.array([-y[1] * f[0], y[0] * f[0], -y[3] * f[1], y[2] * f[1], f[2], f[3]])
        h = 1e-4 / max(1.0, np.abs(ydot).max())

        def field(t):
            return np.array(fast._node_fields(*(y + t * ydot), alpha, beta)[:4])

        fd = (8 * (field(h) - field(-h)) - (field(2 * h) - field(-2 * h))) / (12 * h)  # 4th-order central
        d = np.array(fast._node_fields(*y, alpha, beta)[4:])
        np.testing.assert_allclose(d, fd, rtol=1e-7, atol=1e-9 * np.abs(fd).max())


# ---------------------------------------------------------------- the cusp-aware quadrature

def _reference_integral(f, roots, p):
    pts = sorted({-1.0, 1.0, *[r for r in roots if -1.0 < r < 1.0]})
    mp.mp.dps = 30
    return float(mp.quad(lambda x: abs(f(x)) ** p, pts))


def _careful(f, df, p, hermite):
    n = 6 if hermite else 8
    xn, wn, vinv_t, hinv_t, tx, tw = Q.rules(n, 12, p)
    data = np.concatenate([f(xn), df(xn)]) if hermite else f(xn)
    return Q.careful(hinv_t if hermite else vinv_t, data, xn, tx, tw, p)


@settings(max_examples=60, deadline=None)
@given(r1=st.floats(-2.0, 2.0), gap=st.floats(1e-4, 3.0), c=st.floats(0.2, 5.0), p=st.sampled_from([0.3, 0.5, 1.0]),
       hermite=st.booleans())
def test_careful_matches_mpmath(r1, gap, c, p, hermite):
    r2 = r1 + gap

    def f(x):
        return c * (x - r1) * (x - r2) * (1.0 + 0.3 * x)

    def df(x):
        return c * ((x - r2) * (1.0 + 0.3 * x) + (x - r1) * (1.0 + 0.3 * x) + 0.3 * (x - r1) * (x - r2))

    got = _careful(f, df, p, hermite)
    want = _reference_integral(f, [r1, r2], p)
    assert got == pytest.approx(want, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(xc=st.floats(-1.5, 1.5), w=st.floats(1e-4, 1.0), c=st.floats(0.2, 5.0), p=st.sampled_from([0.3, 0.5, 1.0]))
def test_careful_near_zero_minimum_matches_mpmath(xc, w, c, p):
    """|f| dips close to zero without crossing it: f has the complex zeros xc +- i w, so |f|^p
    varies on the scale w near xc (inside the panel or just outside it)."""

    def f(x):
        return c * ((x - xc) ** 2 + w * w) * (1.0 + 0.3 * x)

    def df(x):
        return c * (2.0 * (x - xc) * (1.0 + 0.3 * x) + 0.3 * ((x - xc) ** 2 + w * w))

    want = _reference_integral(f, [xc], p)
    assert _careful(f, df, p, True) == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("roots", [(-1.0, 0.3), (0.2, 1.0), (1.0 + 1e-9, 1.5), (-1.0 - 1e-6, -1.0 + 1e-6),
                                   (0.5, 0.5 + 1e-7), (1.05, 1.1), (-1.3, -1.02)])
def test_careful_hard_cases(roots):
    """Zeros at the panel ends, just outside them, and close pairs (a near-tangency)."""
    r1, r2 = roots

    def f(x):
        return (x - r1) * (x - r2) * (2.0 - x)

    def df(x):
        return (x - r2) * (2.0 - x) + (x - r1) * (2.0 - x) - (x - r1) * (x - r2)

    want = _reference_integral(f, [r1, r2], 0.5)
    assert _careful(f, df, 0.5, True) == pytest.approx(want, rel=1e-9)


@settings(max_examples=80, deadline=None)
@given(r1=st.floats(-1.6, 1.4), g1=st.floats(0.01, 0.25), g2=st.floats(0.01, 0.25),
       lift=st.sampled_from([0.0, 1.0]), p=st.sampled_from([0.3, 0.5, 1.0]))
def test_careful_close_triples_match_mpmath(r1, g1, g2, lift, p):
    """Three zeros closer together than the nodes (an S-shaped P: a minimum and a maximum between two
    scan points, where neither P nor P' changes sign between them or P changes sign only once), or
    the same S lifted off the axis so that only one zero is left, next to a near-zero extremum."""
    r2, r3 = r1 + g1, r1 + g1 + g2
    coef = np.poly([r1, r2, r3])
    x_min = max(np.roots(np.polyder(coef)).real)  # the minimum, between r2 and r3
    lift = -1.05 * lift * np.polyval(coef, x_min)  # lift = 1: the minimum 5 % of its depth above zero

    def f(x):
        return (x - r1) * (x - r2) * (x - r3) + lift

    def df(x):
        return (x - r2) * (x - r3) + (x - r1) * (x - r3) + (x - r1) * (x - r2)

    roots = np.roots(coef + [0.0, 0.0, 0.0, lift])
    want = _reference_integral(f, [r.real for r in roots] + [x_min], p)  # mpmath needs the dip as a break point
    assert _careful(f, df, p, True) == pytest.approx(want, rel=1e-9)


def test_careful_without_zeros_is_the_gauss_rule():
    def f(x):
        return 3.0 + x + 0.1 * x * x

    want = _reference_integral(f, [], 0.5)
    assert _careful(f, lambda x: 1.0 + 0.2 * x, 0.5, True) == pytest.approx(want, rel=1e-13)


@pytest.mark.parametrize("n", [6, 8, 12])
def test_hermite_gauss_is_exact_on_polynomials(n):
    """The values at the rule's 2n points of a polynomial of degree 2n - 1 come from its node data
    exactly (to rounding), and the rule integrates it exactly (p = 1, a positive polynomial).  The
    resolutions in use have 6 and 8 nodes, the reference's 12 (``fast.REFERENCE_QUADRATURE``): the
    monomial Hermite matrix has condition number 3e8 there (7e3 at 6 nodes), but the values come out
    within 3e-16 of the polynomial's coefficients' size at all three."""
    rng = np.random.default_rng(n)
    hx_t, hw = Q.hermite_gauss(n)
    xn, _ = np.polynomial.legendre.leggauss(n)
    y, _ = np.polynomial.legendre.leggauss(2 * n)
    for _ in range(20):
        c = rng.normal(size=2 * n)
        c[0] = np.abs(c).sum() + 1.0  # positive on [-1, 1]
        P = np.polynomial.Polynomial(c)
        data = np.concatenate([P(xn), P.deriv()(xn)])
        np.testing.assert_allclose(data @ hx_t, P(y), rtol=1e-12, atol=1e-12 * c[0])
        fv = P(xn).reshape(1, n, 1)
        dfv = P.deriv()(xn).reshape(1, n, 1)
        got = fast._hermite_rule(fv, dfv, 0, 0, n, hx_t, hw, 1.0, np.empty(2 * n))
        assert got == pytest.approx(P.integ()(1.0) - P.integ()(-1.0), rel=1e-13)


@settings(max_examples=60, deadline=None)
@given(a=st.floats(0.0, 0.5), b=st.floats(0.1, 1.5), phase=st.floats(0.0, 6.3), c=st.floats(-5.0, 5.0).filter(
    lambda v: abs(v) > 0.2), p=st.sampled_from([0.3, 0.5, 1.0]))
def test_hermite_rule_matches_mpmath(a, b, phase, c, p):
    """On the components the kernel gives the Hermite rule (one sign on the panel, min |f| at least
    fast.KAPPA_HERMITE max |f|; here f = c (1 + a sin(b x + phase)), min/max on the nodes down to
    0.34), the rule is within 2e-10 of the integral of |f|^p.  (With b up to 2, a quarter period
    across the panel, the Hermite interpolant itself is off: 4e-9 here, 2e-9 for the careful
    quadrature on the same interpolant.)"""

    def f(x):
        return c * (1.0 + a * np.sin(b * x + phase))

    def df(x):
        return c * a * b * np.cos(b * x + phase)

    hx_t, hw = Q.hermite_gauss(6)
    xn, _ = np.polynomial.legendre.leggauss(6)
    got = fast._hermite_rule(f(xn).reshape(1, 6, 1), df(xn).reshape(1, 6, 1), 0, 0, 6, hx_t, hw, p, np.empty(12))
    mp.mp.dps = 30
    want = float(mp.quad(lambda x: abs(c * (1 + a * mp.sin(b * x + phase))) ** p, [-1, 1]))
    assert got == pytest.approx(want, rel=2e-10)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nc=st.integers(1, 128), p=st.sampled_from([0.3, 0.5, 1.0]))
def test_careful_batch_equals_one_at_a_time(seed, nc, p):
    """The careful quadratures of a batch (their zeros refined in lockstep) give each interpolant
    bitwise what it gets alone, whatever the other members: cubics with zeros inside the panel, in
    its margins, near-tangencies, and none.  (So the kernel may hand it the careful components of
    several panels at once, fast.CAREFUL_GROUP, without changing an LD.)"""
    rng = np.random.default_rng(seed)
    xn, wn, vinv_t, hinv_t, tx, tw = Q.rules(6, 8, p)
    datas = careful_cubics(rng, xn, nc)
    ws = Q.workspace(128, 12, 6, 8)
    Q.careful_batch(hinv_t, datas, nc, xn, tx, tw, p, ws)
    alone = [Q.careful(hinv_t, datas[c].copy(), xn, tx, tw, p) for c in range(nc)]
    assert ws[-1][:nc].tolist() == alone
    assert all(math.isfinite(v) and v > 0.0 for v in alone)


@pytest.mark.parametrize("heyoka_tol", [1e-8, 2.1e-9, 2.0e-9, 3e-10, 2.7e-10, 1e-10, 3.7e-11, 1e-12, 1e-15])
def test_taylor_order_is_heyokas(heyoka_tol):
    """The quadrature's resolution follows the order (fast.RESOLUTION): the rule that predicts it
    must be heyoka's at the tolerance the mode gives heyoka, including next to the tolerances
    where it changes (heyoka tolerances on both sides of them, mapped back to the mode's)."""
    import heyoka as hy

    x, v = hy.make_vars("x", "v")
    tol = heyoka_tol * math.exp(2.0)
    want = hy.taylor_adaptive([(x, v), (v, -x)], [0.0, 1.0], tol=fast.heyoka_tolerance(tol)).order
    assert fast.taylor_order(tol) == want
    assert hy.taylor_adaptive([(x, v), (v, -x)], [0.0, 1.0], tol=tol).order == want - 1  # one order above heyoka's


def test_the_default_tolerance_integrates_at_order_12():
    assert fast.heyoka_tolerance(1e-8) == pytest.approx(1e-8 * math.exp(-2.0), rel=1e-15)
    assert [fast.taylor_order(t) for t in (5e-8, 1e-8, 1e-9, 1e-10)] == [11, 12, 13, 14]


def test_resolution_follows_the_order():
    assert fast.resolution(1e-8) == fast.Resolution(4.0, 6, 8)  # order 12
    assert fast.resolution(5e-8) == fast.Resolution(5.0, 6, 8)  # order 11
    assert fast.resolution(1e-9) == fast.Resolution(3.5, 6, 8)  # order 13
    assert fast.resolution(1e-10) == fast.Resolution(2.0, 8, 8)  # order 14
    assert fast.resolution(1e-12) == fast.Resolution(2.0, 8, 8)


@pytest.mark.parametrize("kwargs", [dict(panel_steps=0.0), dict(panel_steps=float("nan")), dict(n_nodes=1),
                                    dict(n_jacobi=2.5), dict(n_nodes=40)])
def test_bad_resolution_is_refused(kwargs):
    args = dict(panel_steps=4.0, n_nodes=6, n_jacobi=8) | kwargs
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        fast.Resolution(**args)
    pend, s = _state(1.0, 8.0, -9.0, 0.2, 0.5)
    with pytest.raises(ValueError, match="quadrature"):
        fast.integrate_ld_fast(pend, s, 10.0, 0.5, 1e-8, quadrature=(4.0, 6, 8))


# ---------------------------------------------------------------- the LD against converged references

def test_fast_ld_against_converged_reference(references):
    """The fast mode at tol 1e-8 (Taylor order 12), 2e-9 and 1e-10 against the converged LDs, and the
    paper's mode at 1e-8 far off them (its cusps)."""
    for (pend, s, ref), bound8, bound_tight in zip(references, (1e-9, 1e-8), (1e-9, 1e-8)):
        ld8 = L.lagrangian_descriptor(pend, s, mode="fast")[0]
        assert abs(ld8 / ref - 1) < bound8
        for tol in (2e-9, 1e-10):
            ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
            assert abs(ld / ref - 1) < bound_tight
        paper = L.lagrangian_descriptor(pend, s, mode="paper")[0]
        assert abs(paper / ref - 1) > 10 * abs(ld8 / ref - 1)  # the cusps cost the paper's mode accuracy


def test_the_ld_converges_with_the_tolerance(references):
    """At tol 1e-12 and 1e-15 the quadrature follows the order (fast.RESOLUTION: panels of 2 steps,
    8 nodes) and the LD keeps converging (with the resolution of tol 1e-8 at every tolerance it
    would stall at the quadrature's own error)."""
    for pend, s, ref in references:
        for tol in (1e-12, 1e-15):
            ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
            assert abs(ld / ref - 1) < 2e-10


def test_default_quadrature_is_converged(references):
    """The quadrature of order 12 (the default tolerance) on its own: at tol 1e-15, where the
    integration's error is negligible."""
    for (pend, s, ref), bound in zip(references, (1e-9, 3e-9)):
        ld = fast.integrate_ld_fast(pend, s, 700.0, 0.5, 1e-15, quadrature=DEFAULT)[0][0]
        assert abs(ld / ref - 1) < bound


def test_hermite_rule_moves_the_ld_little(references, monkeypatch):
    """The Hermite rule (fast.KAPPA_HERMITE) in place of the careful quadrature on the components
    that keep their sign with min |f| >= 0.3 max |f| on the nodes moves the LDs of the two reference
    orbits at tol 1e-8 far less than their error."""
    for pend, s, ref in references:
        now = L.lagrangian_descriptor(pend, s, mode="fast")[0]
        monkeypatch.setattr(fast, "KAPPA_HERMITE", fast.KAPPA)  # every such component careful
        before = L.lagrangian_descriptor(pend, s, mode="fast")[0]
        monkeypatch.undo()
        assert now != before  # the rule is used
        assert abs(now / before - 1) < 1e-10
        assert abs(now / ref - 1) < 1e-8


def _taylor_steps(pend, state, tau, tol):
    """The sizes of heyoka's Taylor steps along one fast-mode trajectory to ``tau`` (the last,
    shortened to end at ``tau``, left out), read by a step callback."""
    _, scales = fast.pilot(pend, state, tau, tol)
    ta = fast._integrator(fast.heyoka_tolerance(tol))
    pars = np.array([[pend.alpha] * fast.BATCH, [pend.beta] * fast.BATCH, [scales[0]] * fast.BATCH])
    fast._set_lanes(ta, np.repeat(state[:1], fast.BATCH, axis=0), pars)
    times = [0.0]

    def record(_):
        times.append(float(ta.time[0]))
        return True

    ta.propagate_until(np.full(fast.BATCH, tau), callback=record)
    return np.diff(times)[:-1]


def test_panels_follow_the_step_size(monkeypatch):
    """An orbit whose Taylor step varies more than ten-fold along it (alpha = 2, sigma = 1/4; one
    of benchmarks/fast_ld.py's HOLDOUT; largest / smallest step at tol 1e-8, the last step left
    out): with base panels of 4 *mean* steps alone, the LD misses the converged one by more than
    1e-7 (panels of 15 steps in the fast phases); with the base panels cut where the steps are
    short (fast.SPLIT) it is within 5e-9."""
    pend, s = _state(2.0, 0.25, 7.0, 1.4674, -4.5672)
    h = _taylor_steps(pend, s, 700.0, 1e-8)
    assert h.max() / h.min() > 10
    ref = fast.reference_ld(pend, s)[0]
    for tol in (1e-8, 2e-9):
        ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
        assert abs(ld / ref - 1) < 5e-9
    monkeypatch.setattr(fast, "SPLIT", 1e9)  # no cut: base panels only
    coarse = L.lagrangian_descriptor(pend, s, mode="fast", rtol=1e-8, atol=1e-8)[0]
    assert abs(coarse / ref - 1) > 1e-7


def test_large_momenta_are_integrated_scaled(monkeypatch):
    """The regular orbit of benchmarks/fast_ld.py's HOLDOUT with |p1| up to 163 (alpha = sigma = 16):
    integrated in the momenta themselves (heyoka's error control then relative, so loose on cos,
    sin), the LD misses the converged one by more than 1e-8; in q = p / P (fast.momentum_scale:
    P = 128 here) it is within 5e-9.  The converged reference does not depend on the scaling."""
    pend, s = _state(16.0, 16.0, -109.2, 0.1494, -1.7245)
    assert fast.pilot(pend, s, 700.0, 1e-8)[1][0] == 128.0
    ref = fast.reference_ld(pend, s)[0]
    for tol in (1e-8, 2e-9):
        ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
        assert abs(ld / ref - 1) < 5e-9
    monkeypatch.setattr(fast, "momentum_scale", lambda peak: 1.0)
    assert fast.reference_ld(pend, s)[0] == pytest.approx(ref, rel=1e-12)
    unscaled = L.lagrangian_descriptor(pend, s, mode="fast")[0]
    assert abs(unscaled / ref - 1) > 1e-8


@pytest.mark.parametrize("peak,scale", [(0.3, 1.0), (1.0, 1.0), (1.99, 1.0), (2.0, 2.0), (163.0, 128.0),
                                        (float("nan"), 1.0), (float("inf"), 1.0)])
def test_momentum_scale_is_a_power_of_two_below_the_peak(peak, scale):
    assert fast.momentum_scale(peak) == scale


def test_paper_mode_at_tight_tolerance_agrees_with_the_reference(references):
    pend, s, ref = references[0]
    ld = L.lagrangian_descriptor(pend, s, mode="paper", rtol=1e-13, atol=1e-13)[0]
    assert abs(ld / ref - 1) < 2e-7


@pytest.mark.parametrize("p", [0.3, 1.0])
def test_general_exponent_agrees_with_paper_mode(p):
    """Other exponents p of the p-norm: fast mode at 1e-12 vs the paper's mode at 1e-12."""
    pend, s = _state(1.0, 8.0, -9.0, 0.2, 0.5)
    a = L.lagrangian_descriptor(pend, s, p=p, mode="fast", rtol=1e-12, atol=1e-12)[0]
    b = L.lagrangian_descriptor(pend, s, p=p, mode="paper", rtol=1e-12, atol=1e-12)[0]
    assert a == pytest.approx(b, rel=1e-6)


def test_lanes_and_threads_are_independent():
    """A trajectory's LD does not depend on the states batched with it nor on the thread count."""
    pend = L.DoublePendulum(1.0, 1.0)
    pts = L.sample_section(pend, 20.0, 9, seed=5)
    states = L.section_state(pend, 20.0, pts[:, 0], pts[:, 1])
    alone = np.array([L.lagrangian_descriptor(pend, s, mode="fast")[0] for s in states[:3]])
    ld1, _, _, _ = fast.integrate_ld_fast(pend, states, 700.0, 0.5, 1e-8, workers=1)
    ld2, _, _, _ = fast.integrate_ld_fast(pend, states[::-1].copy(), 700.0, 0.5, 1e-8, workers=2)
    np.testing.assert_array_equal(ld1[:3], alone)
    np.testing.assert_array_equal(ld1, ld2[::-1])


def test_fast_indicators_of_regular_orbits_near_converged():
    """D, R, C, S of regular orbits at tol 1e-8 within a factor 1.5 of the converged values
    (the paper's mode misses R and S there by 10-10^4; benchmarks/results/fast_ld_accuracy.txt)."""
    for alpha, sigma, energy, th, p1, _ in REFERENCE:
        pend = L.DoublePendulum(alpha, sigma)
        got = L.chaos_indicators(pend, energy, [th], [p1])
        ref = fast.reference_indicators(pend, energy, [th], [p1], tol=1e-14)
        assert got.attrs["mode"] == "fast"  # the default
        for k in ("D", "R", "C", "S"):
            ratio = got[k].iloc[0] / ref[k][0]
            assert 1 / 1.5 < ratio < 1.5, (k, ratio)


def test_energy_is_conserved():
    pend, s = _state(1.0, 1.0, 20.0, 0.12, 0.55)
    _, final, stats, drift = fast.integrate_ld_fast(pend, s, 700.0, 0.5, 1e-12)
    assert stats[0, 0] == L.integrate.SUCCESS and stats[0, 1] > 1000
    assert abs(drift[0]) < 1e-8 * 20.0
    assert abs(pend.energy(final[0]) - 20.0) < 1e-8 * 20.0


def test_failures_are_flagged():
    pend, s = _state(1.0, 1.0, 20.0, 0.12, 0.55)
    with pytest.raises(L.IntegrationError, match="maximum number of steps"):
        L.lagrangian_descriptor(pend, s, mode="fast", max_steps=50)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        ld = L.lagrangian_descriptor(pend, s, mode="fast", max_steps=50, on_failure="nan")
    assert np.isnan(ld[0])


def test_short_tau_and_tiny_ensembles():
    pend, s = _state(1.0, 8.0, -9.0, 0.2, 0.5)
    # tau shorter than the pilot; compare with the paper's mode at a tight tolerance
    a = L.lagrangian_descriptor(pend, s, tau=3.0, mode="fast", rtol=1e-12, atol=1e-12)[0]
    b = L.lagrangian_descriptor(pend, s, tau=3.0, mode="paper", rtol=1e-12, atol=1e-12)[0]
    assert a == pytest.approx(b, rel=1e-9)


@pytest.mark.parametrize("alpha,sigma,energy", [(1.0, 1.0, 5.0), (1.0, 1.0, 20.0), (1.0, 8.0, 100.0), (2.0, 0.5, 3.0)])
def test_energy_six_digits_at_the_papers_tolerance(alpha, sigma, energy):
    """Energy kept to 6 significant digits over tau = 700 at 1e-8 (the paper claims 4)."""
    pend = L.DoublePendulum(alpha, sigma)
    pts = L.sample_section(pend, energy, 6, seed=9)
    states = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    _, _, stats, drift = fast.integrate_ld_fast(pend, states, 700.0, 0.5, 1e-8)
    assert (stats[:, 0] == 0).all()
    assert np.all(np.abs(drift) < 1e-6 * max(abs(energy), 1.0))


def test_neighbours_share_the_centres_pilot():
    """integrate_ld_fast's pilot_of: a state on another's pilot takes that pilot's panel grid (and
    momentum scale); every state on its own pilot is the default, bit for bit; in chaos_indicators
    the central LD is the point's own.  At alpha = sigma = 1/16, H0 = 1 a point's own pilot and its
    neighbour's often round to different panel counts: there the neighbour's LD changes, by the
    quadrature's error only (the same trajectory)."""
    from ldpend.section import neighbours

    pend, energy = L.DoublePendulum(0.0625, 0.0625), 1.0
    pts = L.sample_section(pend, energy, 8, seed=5)
    centre = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    nb_states, valid = neighbours(pend, energy, pts[:, 0], pts[:, 1], 1e-4)
    def n_panels(st):
        steps = fast.pilot(pend, st, 700.0, 1e-8)[0]
        return fast._panel_grid(steps, 700.0, fast.PILOT_TIME, DEFAULT.panel_steps, 7)

    own_c = n_panels(centre)
    found = [(i, j) for i in range(8) for j in range(4)
             if valid[i, j] and n_panels(nb_states[i, j:j + 1])[0] != own_c[i]]
    assert found  # the case this test is about
    i, j = found[0]
    states = np.array([centre[i], nb_states[i, j]])
    ld_own, fin_own, st_own, _ = fast.integrate_ld_fast(pend, states, 700.0, 0.5, 1e-8)
    ld_id, fin_id, st_id, _ = fast.integrate_ld_fast(pend, states, 700.0, 0.5, 1e-8, pilot_of=np.array([0, 1]))
    for x, y in zip((ld_own, fin_own, st_own), (ld_id, fin_id, st_id)):
        np.testing.assert_array_equal(x, y)
    ld_sh, fin_sh, st_sh, _ = fast.integrate_ld_fast(pend, states, 700.0, 0.5, 1e-8, pilot_of=np.array([0, 0]))
    assert ld_sh[0] == ld_own[0] and ld_sh[1] != ld_own[1]
    assert abs(ld_sh[1] / ld_own[1] - 1) < 1e-7
    np.testing.assert_array_equal(fin_sh, fin_own)  # the same steps: only the panels moved
    np.testing.assert_array_equal(st_sh, st_own)
    df = L.chaos_indicators(pend, energy, pts[:, 0], pts[:, 1], mode="fast")
    np.testing.assert_array_equal(df.LD.to_numpy(), L.lagrangian_descriptor(pend, centre, mode="fast"))
    for bad in (np.array([0]), np.array([0, 2]), np.array([0.0, 1.0]), np.array([-1, 0])):
        with pytest.raises(ValueError, match="pilot_of"):
            fast.integrate_ld_fast(pend, states, 700.0, 0.5, 1e-8, pilot_of=bad)


def test_neighbours_fall_on_one_side_of_the_plain_careful_switch(monkeypatch):
    """A regular orbit (alpha = 1, sigma = 8, H0 = 100; a SALI-regular orbit, rounded to 4 decimals)
    whose R and S come out 1.4 times converged with the plain/careful switch at fast.KAPPA = 0.5: on
    some panels the point and its neighbours fall on different sides of the switch between the plain
    Gauss rule and the other rules, and the plain rule's error does not cancel in the differences
    (other orbits reach beyond a factor 2 this way).  With the default 0.7 all four are within 1.1."""
    pend, energy, th, p1 = L.DoublePendulum(1.0, 8.0), 100.0, 2.1425, -23.7154
    conv = fast.reference_indicators(pend, energy, [th], [p1])

    def factors():
        got = L.chaos_indicators(pend, energy, [th], [p1])
        return {k: float(np.exp(abs(np.log(got[k][0] / conv[k][0])))) for k in ("D", "R", "C", "S")}

    assert fast.KAPPA == 0.7
    now = factors()
    assert max(now.values()) < 1.1
    monkeypatch.setattr(fast, "KAPPA", 0.5)
    before = factors()
    assert before["R"] > 1.3 and before["S"] > 1.3  # measured 1.42 and 1.42 (1.011, 1.011 at 0.7)
    assert before["D"] < 1.1 and before["C"] < 1.1


def test_fast_is_the_default_mode_and_paper_stays():
    pend, s = _state(1.0, 8.0, -9.0, 0.2, 0.5)
    default = L.lagrangian_descriptor(pend, s, tau=20.0)
    np.testing.assert_array_equal(default, L.lagrangian_descriptor(pend, s, tau=20.0, mode="fast"))
    paper = L.lagrangian_descriptor(pend, s, tau=20.0, mode="paper")
    assert paper[0] != default[0] and paper[0] == pytest.approx(default[0], rel=1e-5)


def test_a_slow_first_call_says_what_it_does(capsys):
    import time

    with fast._announce("compiling something", after=0.01, always=True):
        time.sleep(0.2)
    err = capsys.readouterr().err
    assert "ldpend: compiling something ..." in err and "ldpend: done in" in err
    with fast._announce("quick", after=5.0, always=True):
        pass
    with fast._announce("not a terminal", after=0.01):  # pytest's stderr is not a terminal
        time.sleep(0.2)
    assert capsys.readouterr().err == ""
