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

# Converged LDs (tau = 700, p = 1/2) of two regular orbits: the fast mode at tol 1e-15 (Taylor order
# 19 until issue 3's session 11, 20 since: within 7e-12 of these values; with session 13's
# momentum scaling within 4e-11, the digits stored; with session 14's plain/careful switch,
# fast.KAPPA, 2.7e-11 and 3.9e-11; with session 16's Hermite rule, fast.KAPPA_HERMITE, 2.2e-11 and
# 3.4e-11) with the fine
# quadrature of benchmarks/fast_ld.py (panels of 1 Taylor step, 12 nodes, 16-node Jacobi rules).
# A second reference (tol 1e-14, panels of 2 steps, 8 nodes, 12-node rules) agrees to 8e-12 and the
# paper's mode at rtol 1e-13 (DOP853, a different integrator and quadrature) to 7e-8 and 3e-8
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
        with fast.quadrature(panel_steps=1.0, n_nodes=12, n_jacobi=16):
            ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=1e-15, atol=1e-15)[0]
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
        got = fast._field(math.cos(y[0]), math.sin(y[0]), math.cos(y[1]), math.sin(y[1]), y[2], y[3], alpha, beta)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_node_derivatives_match_finite_differences_of_the_flow():
    rng = np.random.default_rng(4)
    for _ in range(30):
        alpha, beta = rng.uniform(0.2, 3.0), rng.uniform(1.2, 6.0)
        th = rng.uniform(-3, 3, 2)
        y = np.array([math.cos(th[0]), math.sin(th[0]), math.cos(th[1]), math.sin(th[1]), rng.normal(), rng.normal()])
        f = np.array(fast._field(*y, alpha, beta))
        ydot = np.array([-y[1] * f[0], y[0] * f[0], -y[3] * f[1], y[2] * f[1], f[2], f[3]])
        h = 1e-4 / max(1.0, np.abs(ydot).max())

        def field(t):
            return np.array(fast._field(*(y + t * ydot), alpha, beta))

        fd = (8 * (field(h) - field(-h)) - (field(2 * h) - field(-2 * h))) / (12 * h)  # 4th-order central
        fv = np.zeros((4, 1, 2))
        d = np.zeros((4, 1, 2))
        two_lanes = np.repeat(y.reshape(1, 6, 1), 2, axis=2)
        fast._node_fields(two_lanes, 0, 1, alpha, beta, np.array([1.0, 0.5]), fv, d)
        np.testing.assert_array_equal(fv[:, 0, 0], f)
        np.testing.assert_array_equal(fv[:, 0, 1], f)
        np.testing.assert_allclose(d[:, 0, 0], fd, rtol=1e-7, atol=1e-9 * np.abs(fd).max())
        np.testing.assert_array_equal(d[:, 0, 1], 0.5 * d[:, 0, 0])  # dt/dx = 0.5 on the second lane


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


def test_fma_rounds_once():
    """The quadrature's fma is fused: (1 + 2^-30)^2 - (1 + 2^-29) is 2^-60 exactly, which a
    multiply then an add rounds to 0."""
    import numba as nb

    @nb.njit
    def f(a, b, c):
        return Q.fma(a, b, c)

    a = 1.0 + 2.0**-30
    assert f(a, a, -(1.0 + 2.0**-29)) == 2.0**-60
    assert a * a - (1.0 + 2.0**-29) == 0.0
    assert f(3, 2.0, 1) == 7.0  # integer arguments are converted


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nc=st.integers(1, 128), p=st.sampled_from([0.3, 0.5, 1.0]))
def test_careful_batch_equals_one_at_a_time(seed, nc, p):
    """The careful quadratures of a batch (their zeros refined in lockstep) give each interpolant
    bitwise what it gets alone, whatever the other members: cubics with zeros inside the panel, in
    its margins, near-tangencies, and none.  (So the kernel may hand it the careful components of
    several panels at once, fast.CAREFUL_PANELS, without changing an LD: batches up to 128 here;
    four lanes' 16 panels hold 256 components, about 0.38 of them careful on the benchmark's points.)"""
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
    assert fast.resolution(1e-8) == (fast.PANEL_STEPS, fast.N_NODES, fast.N_JACOBI) == (4.0, 6, 8)  # order 12
    assert fast.resolution(5e-8) == (5.0, 6, 8)  # order 11
    assert fast.resolution(1e-9) == (3.5, 6, 8)  # order 13
    assert fast.resolution(1e-10) == (2.0, 8, 8)  # order 14
    assert fast.resolution(1e-12) == (2.0, 8, 8)
    with fast.quadrature(n_nodes=12):
        assert fast.resolution(1e-8) == (fast.PANEL_STEPS, 12, fast.N_JACOBI)
        with fast.quadrature(panel_steps=1.0):
            assert fast.resolution(1e-12) == (1.0, 12, 8)
        assert fast.resolution(1e-12) == (2.0, 12, 8)
    assert fast.resolution(1e-12) == (2.0, 8, 8)


# ---------------------------------------------------------------- the LD against converged references

def test_fast_ld_against_converged_reference(references):
    """Measured: 3.7e-11 and 5.4e-10 at tol 1e-8 (Taylor order 12), 1.8e-11 and 7.7e-10 at 2e-9 (order
    13), 3.7e-12 and 2.5e-11 at 1e-10 (order 14); the paper's mode at 1e-8 is off by 2.6e-5 and 2.5e-4
    (issue 3, session 16, with the Hermite rule, fast.KAPPA_HERMITE; 4.3e-11 and 5.4e-10 at 1e-8
    before it).  (Before the plain/careful switch of issue 3's session 14, fast.KAPPA: 2.7e-10 and
    3.6e-9 at 1e-8; before the momentum scaling of session 13: 2.9e-10 and 4.1e-9.  At order 11, the
    default before session 11: 6e-11 and 4.9e-8 then, 7.1e-10 and 7.9e-9 in session 13, 2.4e-10 and
    2.4e-8 now.)"""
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
    8 nodes) and the LD keeps converging: measured 3.3e-12 and 2.9e-12 at 1e-12, 3.3e-12 and 2.8e-12
    at 1e-15 (session 16; 1.0e-12 and 4.8e-13 at 1e-12 before its Hermite rule, about 3e-12 before
    the plain/careful switch of issue 3's session 14, 3e-11 and 4e-11 before the momentum scaling of
    session 13).  (With the resolution of tol 1e-8 at every tolerance it stalled at 2e-8 on the 16
    regular orbits of benchmarks/fast_ld.py.)"""
    for pend, s, ref in references:
        for tol in (1e-12, 1e-15):
            ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
            assert abs(ld / ref - 1) < 2e-10


def test_default_quadrature_is_converged(references):
    """The quadrature of order 12 (the default tolerance) on its own: at tol 1e-15, where the
    integration's error is negligible; measured 1.2e-11 and 4.6e-10 (session 16; 1.6e-11 and 4.7e-10
    before its Hermite rule, 1.3e-10 and 1.3e-9 before the plain/careful switch of issue 3's session
    14), below the integration's error at tol 1e-8 on the second orbit (5.4e-10)."""
    for (pend, s, ref), bound in zip(references, (1e-9, 3e-9)):
        with fast.quadrature(*fast.resolution(1e-8)):
            ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=1e-15, atol=1e-15)[0]
        assert abs(ld / ref - 1) < bound


def test_hermite_rule_moves_the_ld_little(references, monkeypatch):
    """The Hermite rule (fast.KAPPA_HERMITE) in place of the careful quadrature on the components
    that keep their sign with min |f| >= 0.3 max |f| on the nodes: the LDs of the two reference
    orbits at tol 1e-8 move by 1.2e-11 and 1.3e-11 (issue 3, session 16), far below their error
    (the second's LD is 5.7e-10 from the stored reference either way)."""
    for pend, s, ref in references:
        now = L.lagrangian_descriptor(pend, s, mode="fast")[0]
        monkeypatch.setattr(fast, "KAPPA_HERMITE", fast.KAPPA)  # every such component careful
        before = L.lagrangian_descriptor(pend, s, mode="fast")[0]
        monkeypatch.undo()
        assert now != before  # the rule is used
        assert abs(now / before - 1) < 1e-10
        assert abs(now / ref - 1) < 1e-8


def test_panels_follow_the_step_size(monkeypatch):
    """An orbit whose Taylor step varies 14-fold along it (alpha = 2, sigma = 1/4; one of
    benchmarks/fast_ld.py's HOLDOUT): with base panels of 4 *mean* steps alone, the LD misses the
    converged one by 3.9e-7 at tol 1e-8 and 2.2e-7 at 2e-9 (panels of 15 steps in the fast phases;
    measured in session 16); with the base panels cut where the steps are short (fast.SPLIT) it is
    within 5e-9 (measured 1.4e-9 and 6.7e-10, with or without session 16's Hermite rule; 1.5e-9 and
    1.6e-10 before the plain/careful switch of issue 3's session 14, 2.4e-9 and 2.7e-10 before the
    momentum scaling of session 13)."""
    pend, s = _state(2.0, 0.25, 7.0, 1.4674, -4.5672)
    ref = fast.reference_ld(pend, s)[0]
    for tol in (1e-8, 2e-9):
        ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
        assert abs(ld / ref - 1) < 5e-9
    monkeypatch.setattr(fast, "SPLIT", 1e9)  # no cut: the old panels
    coarse = L.lagrangian_descriptor(pend, s, mode="fast", rtol=1e-8, atol=1e-8)[0]
    assert abs(coarse / ref - 1) > 1e-7


def test_ring_grow_keeps_the_open_steps():
    """fast._ring_grow doubles the ring of recent Taylor steps and keeps steps ``first <= q < s`` (the
    oldest open base panel's on), each at slot ``q % slots`` of the new ring."""
    rng = np.random.default_rng(7)
    order, lanes = 3, 4
    tcb, sth, stl, ste = fast._ring_new(8, order, lanes)
    for a in (tcb, sth, stl, ste):
        a[...] = rng.standard_normal(a.shape)
    first, s = 13, 21  # the ring full: s - first == 8 slots
    new = fast._ring_grow(tcb, sth, stl, ste, first, s)
    assert [a.shape[0] for a in new] == [16] * 4
    assert new[0].shape[1:] == (6, order + 1, lanes)
    for old, grown in zip((tcb, sth, stl, ste), new):
        for q in range(first, s):
            np.testing.assert_array_equal(grown[q % 16], old[q % 8])


def test_long_base_panels_grow_the_ring(references, monkeypatch):
    """Base panels of ~400 Taylor steps (fast.PANEL_QUANTUM 1, panel_steps 400) hold more steps than
    the kernel's ring has slots at first (256), so the ring grows (fast._ring_grow) while they are
    open; cut into sub-panels of ~6 steps (fast.SPLIT; at most fast.M_MAX = 64 per base panel, so
    longer ones where the steps are short), the LDs still agree with the converged references:
    measured 4.2e-9 and 6.1e-7 (issue 3, session 23; 3.7e-11 and 5.4e-10 with the default panels).
    Node states read from the wrong slots after the ring grew would miss by far more."""
    monkeypatch.setattr(fast, "PANEL_QUANTUM", 1)
    monkeypatch.setattr(fast, "SPLIT", 6.0 / 400.0)
    for pend, s, ref in references:
        steps, _ = fast.pilot(pend, s, 700.0, 1e-8)
        n_panels, _ = fast._panel_grid(steps, 700.0, fast.PILOT_TIME, 400.0, 1)
        assert 700.0 * steps[0] / fast.PILOT_TIME / n_panels[0] > 300  # mean steps per base panel: above 256 slots
        with fast.quadrature(panel_steps=400.0):
            ld = L.lagrangian_descriptor(pend, s, mode="fast")[0]
        assert abs(ld / ref - 1) < 3e-6


def test_large_momenta_are_integrated_scaled():
    """The regular orbit of benchmarks/fast_ld.py's HOLDOUT with the largest error at tol 1e-8 until
    issue 3's session 13 (alpha = sigma = 16, |p1| up to 163): integrated in the momenta
    themselves (heyoka's error control relative, so loose on cos, sin), the LD misses the converged
    one by 2.0e-8; in q = p / P (fast._momentum_scale: P = 128 here) it is within 1e-8 (measured
    5.2e-10 at tol 1e-8, 6.0e-10 at 2e-9 with session 16's Hermite rule; 4.9e-10 and 5.9e-10 before
    it, 3.3e-10 and 2.3e-9 before the plain/careful switch of session 14).  The converged reference
    does not depend on the scaling (measured 5e-15)."""
    pend, s = _state(16.0, 16.0, -109.2, 0.1494, -1.7245)
    ref = fast.reference_ld(pend, s)[0]
    with fast.momentum_scaling(False):
        assert fast.reference_ld(pend, s)[0] == pytest.approx(ref, rel=1e-12)
        unscaled = L.lagrangian_descriptor(pend, s, mode="fast")[0]
    assert abs(unscaled / ref - 1) > 1e-8
    for tol in (1e-8, 2e-9):
        ld = L.lagrangian_descriptor(pend, s, mode="fast", rtol=tol, atol=tol)[0]
        assert abs(ld / ref - 1) < 5e-9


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
        got = L.chaos_indicators(pend, energy, [th], [p1], mode="fast")
        with fast.quadrature(panel_steps=2.0, n_nodes=8, n_jacobi=12):
            ref = L.chaos_indicators(pend, energy, [th], [p1], mode="fast", rtol=1e-14, atol=1e-14)
        assert got.attrs["mode"] == "fast"
        for k in ("D", "R", "C", "S"):
            ratio = got[k].iloc[0] / ref[k].iloc[0]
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
    """Issue 2's target: energy kept to 6 significant digits over tau = 700 at 1e-8 (the paper
    claims 4).  Measured over the 140 trajectories of benchmarks/fast_ld.py's cost part: worst 8.46
    digits (median 9.28; session 13; 6.5 and 7.4 at Taylor order 11, before session 11)."""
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
    neighbour's round to different panel counts (82 % of the points of the level: benchmarks/
    fast_ld.py --part classification): there the neighbour's LD changes, by the quadrature's error
    only (the same trajectory)."""
    from ldpend.section import neighbours

    pend, energy = L.DoublePendulum(0.0625, 0.0625), 1.0
    pts = L.sample_section(pend, energy, 8, seed=5)
    centre = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    nb_states, valid = neighbours(pend, energy, pts[:, 0], pts[:, 1], 1e-4)
    def n_panels(st):
        steps = fast.pilot(pend, st, 700.0, 1e-8)[0]
        return fast._panel_grid(steps, 700.0, fast.PILOT_TIME, fast.PANEL_STEPS, fast.PANEL_QUANTUM)[0]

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
    """A regular orbit (alpha = 1, sigma = 8, H0 = 100; one of the SALI-regular orbits of
    benchmarks/fast_ld.py's REGULAR_LEVELS, rounded to 4 decimals) whose R and S came out beyond a
    factor 2 of converged until issue 3's session 14: on some panels the point and its neighbours
    fell on different sides of the switch between the plain Gauss rule and the careful quadrature
    (fast.KAPPA = 0.5), and the plain rule's error did not cancel in the differences.  Measured: R
    and S 3.22 times converged with KAPPA = 0.5, 1.013 with the default 0.7 (session 16, with the
    Hermite rule, fast.KAPPA_HERMITE; 1.001 before it); D and C within 1.001 either way.  Converged: the fast mode at tol 1e-12 with benchmarks/fast_ld.py's REF2 quadrature."""
    pend, energy, th, p1 = L.DoublePendulum(1.0, 8.0), 100.0, 2.1425, -23.7154
    with fast.quadrature(panel_steps=2.0, n_nodes=8, n_jacobi=12):
        conv = L.chaos_indicators(pend, energy, [th], [p1], mode="fast", rtol=1e-12, atol=1e-12)

    def factors():
        got = L.chaos_indicators(pend, energy, [th], [p1], mode="fast")
        return {k: float(np.exp(abs(np.log(got[k][0] / conv[k][0])))) for k in ("D", "R", "C", "S")}

    assert fast.KAPPA == 0.7
    now = factors()
    assert max(now.values()) < 1.1
    monkeypatch.setattr(fast, "KAPPA", 0.5)
    before = factors()
    assert before["R"] > 2 and before["S"] > 2
    assert before["D"] < 1.1 and before["C"] < 1.1
