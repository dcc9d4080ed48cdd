"""ldpend._simd: the panel rules in SIMD registers give the numba kernel's values, bit for bit."""

import ctypes

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ldpend as L
from ldpend import _quadrature as Q
from ldpend import _simd, fast

from cubics import careful_cubics


def _rules():
    """The fast mode's rules at its default tolerance (6 nodes) and p = 1/2."""
    xn, wn, hinv, tx, tw, hx, hw, _ = fast._rules(1e-8, 0.5)
    return xn, wn, hx, hw


def _smooth_states(rng, n_panels, lanes, xn):
    """Node states ``(n_panels * n_nodes, 6, lanes)`` on smooth paths (angles and momenta quadratic in
    the panel coordinate, with rates from slow to fast, so that every rule of the kernel is taken)
    and each panel's half-widths ``(n_panels, lanes)``."""
    n_nodes = xn.size
    out = np.empty((n_panels * n_nodes, 6, lanes))
    for k in range(n_panels):
        for j in range(lanes):
            scale = 10.0 ** rng.uniform(-3, 0.5)
            th = rng.uniform(-np.pi, np.pi, 2)[:, None] + scale * (rng.normal(size=(2, 1)) * xn
                                                                    + rng.normal(size=(2, 1)) * xn**2)
            pm = rng.normal(0, 3, 2)[:, None] + scale * (rng.normal(size=(2, 1)) * xn + rng.normal(size=(2, 1)) * xn**2)
            rows = slice(k * n_nodes, (k + 1) * n_nodes)
            out[rows, 0, j], out[rows, 1, j] = np.cos(th[0]), np.sin(th[0])
            out[rows, 2, j], out[rows, 3, j] = np.cos(th[1]), np.sin(th[1])
            out[rows, 4, j], out[rows, 5, j] = pm[0], pm[1]
    return out, 10.0 ** rng.uniform(-3, 0, (n_panels, lanes))


def _call(address, st_k, half_k, alpha, beta):
    """The compiled function on one panel: ``(values, kinds, fv, dfv)``."""
    lanes = st_k.shape[2]
    n_nodes = st_k.shape[0]
    values, kinds = np.full((4, lanes), np.nan), np.full((4, lanes), np.nan)
    fv, dfv = np.full((4, n_nodes, lanes), np.nan), np.full((4, n_nodes, lanes), np.nan)
    params = np.array([lanes, alpha, beta, fast.KAPPA, fast.KAPPA_HERMITE], dtype=np.float64)
    arrays = [np.ascontiguousarray(st_k), np.ascontiguousarray(half_k), values, kinds, fv, dfv, params]
    ctypes.CFUNCTYPE(None, *[ctypes.c_void_p] * 7)(address)(*[a.ctypes.data for a in arrays])
    return values, kinds, fv, dfv


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lanes=st.sampled_from([4, 8]), alpha=st.floats(0.05, 4.0),
       sigma=st.floats(0.1, 10.0))
def test_panel_rules_are_the_kernels(seed, lanes, alpha, sigma):
    """On random smooth node data: the fields and derivatives equal ``fast._node_fields``'; the
    careful flag is the kernel's test (a sign change on the nodes, or min |f| < KAPPA_HERMITE max |f|);
    the value is the plain rule where min |f| >= KAPPA max |f|, else ``fast._hermite_rule``'s; all bit
    for bit, for 4 and 8 lanes (one and two registers)."""
    rng = np.random.default_rng(seed)
    xn, wn, hx, hw = _rules()
    address = _simd.panel_rules(wn, hx, hw, 0.5)
    assert address != 0
    pend = L.DoublePendulum(alpha, sigma)
    n_nodes = xn.size
    states, halves = _smooth_states(rng, 3, lanes, xn)
    fv_ref, dfv_ref = np.empty((4, n_nodes, lanes)), np.empty((4, n_nodes, lanes))
    hv = np.empty(2 * n_nodes)
    for k in range(3):
        values, kinds, fv, dfv = _call(address, states[k * n_nodes:(k + 1) * n_nodes], halves[k], pend.alpha,
                                       pend.beta)
        fast._node_fields(states, k * n_nodes, n_nodes, pend.alpha, pend.beta, halves[k], fv_ref, dfv_ref)
        np.testing.assert_array_equal(fv, fv_ref)
        np.testing.assert_array_equal(dfv, dfv_ref)
        for j in range(lanes):
            for i in range(4):
                f = fv_ref[i, :, j]
                lo, hi = np.abs(f).min(), np.abs(f).max()
                careful = (f.max() > 0 and f.min() < 0) or lo < fast.KAPPA_HERMITE * hi
                assert kinds[i, j] == float(careful)
                if careful:
                    assert values[i, j] == 0.0
                elif lo < fast.KAPPA * hi:
                    assert values[i, j] == fast._hermite_rule(fv_ref, dfv_ref, i, j, n_nodes, hx, hw, 0.5, hv)
                else:
                    plain = 0.0
                    for m in range(n_nodes):
                        plain += wn[m] * np.sqrt(abs(f[m]))
                    assert values[i, j] == plain


def test_every_rule_is_exercised():
    """The random data of the test above reach the three kinds of component (so that it checks each)."""
    rng = np.random.default_rng(1)
    xn, wn, hx, hw = _rules()
    address = _simd.panel_rules(wn, hx, hw, 0.5)
    states, halves = _smooth_states(rng, 40, 4, xn)
    n = xn.size
    kinds, values = [], []
    for k in range(40):
        v, kd, fv, _ = _call(address, states[k * n:(k + 1) * n], halves[k], 1.0, 2.0)
        ratio = np.abs(fv).min(axis=1) / np.abs(fv).max(axis=1)
        kinds.append(np.where(kd == 1.0, 2, np.where(ratio < fast.KAPPA, 1, 0)).ravel())
    counts = np.bincount(np.concatenate(kinds), minlength=3)
    assert np.all(counts >= 20), counts


def test_only_the_default_rules_are_built():
    """p = 1/2 and 6 nodes only (the square root and the sizes are compiled in); other rules: 0, and
    the kernel keeps its numba code."""
    xn, wn, hx, hw = _rules()
    assert _simd.panel_rules(wn, hx, hw, 0.5) == _simd.panel_rules(wn.copy(), hx.copy(), hw.copy(), 0.5) != 0
    assert _simd.panel_rules(wn, hx, hw, 0.75) == 0
    hx8, hw8 = fast._q.hermite_gauss(8)
    assert _simd.panel_rules(np.polynomial.legendre.leggauss(8)[1], hx8, hw8, 0.5) == 0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nc=st.integers(1, 16), p=st.sampled_from([0.3, 0.5, 1.0]))
def test_careful_start_is_the_careful_quadratures(seed, nc, p):
    """``_simd.careful_start``'s coefficients and scans (P and P' at the scan points, the masks of
    the intervals that may hold an item) equal those that ``_quadrature.careful_sized`` computes
    for itself, bit for bit, and ``careful_given`` on them gives its integrals with
    ``_simd.jacobi_pieces`` (cubics with zeros inside the panel, in its margins, near-tangencies,
    and none, as in tests/test_fast.py; every batch size up to a workspace's 16)."""
    rng = np.random.default_rng(seed)
    xn, wn, vinv_t, hinv_t, tx, tw = Q.rules(6, 8, p)
    datas = careful_cubics(rng, xn, nc)
    datas[:, :] += rng.normal(0.0, 1e-3, datas.shape) * rng.integers(0, 2, (nc, 1))  # degree 11 at times
    ws = Q.workspace(16, 12, 6, 8)
    Q.careful_sized(hinv_t, datas, nc, xn, tx, tw, p, ws, 6, 12, 8)
    address = _simd.careful_start(hinv_t, xn)
    assert address != 0
    ws2 = Q.workspace(16, 12, 6, 8)
    datas_t = np.zeros((12, 16))
    datas_t[:, :nc] = datas.T
    params = np.array([nc, 16.0, ws2[1].shape[1]])
    ctypes.CFUNCTYPE(None, *[ctypes.c_void_p] * 4)(address)(datas_t.ctypes.data, ws2[0].ctypes.data,
                                                          ws2[1].ctypes.data, params.ctypes.data)
    np.testing.assert_array_equal(ws2[0][:nc], ws[0][:nc])
    # the scans: P and P' at the scan points, and the masks of the intervals that may hold an item
    np.testing.assert_array_equal(ws2[1][:, :nc], ws[1][:, :nc])
    # careful_given on them, with the pieces integrated by _simd.jacobi_pieces (p = 1/2 only, as the
    # kernel takes them), in one call or cut into several (a record of 7 columns more than a segment
    # can need: folded every few pieces)
    rule_f = _simd.jacobi_pieces(tx, tw, p, 12)
    assert (rule_f != 0) == (p == 0.5)
    if rule_f:
        for n_rows in (ws2[9].shape[1], Q._SEGMENT_PIECES + 7):
            ws3 = list(ws2)
            ws3[9:12] = [np.zeros((4, n_rows)), np.zeros(n_rows, dtype=np.int64), np.empty(n_rows)]
            ws3[-1] = np.full(16, np.nan)
            Q.careful_given(hinv_t, datas, nc, xn, tx, tw, p, tuple(ws3), 6, 12, 8, rule_f)
            np.testing.assert_array_equal(ws3[-1][:nc], ws[-1][:nc])


def test_careful_start_only_for_six_nodes():
    """The Hermite interpolant on 6 nodes only (12 coefficients, three registers); others: 0."""
    xn, wn, vinv_t, hinv_t, tx, tw = Q.rules(6, 8, 0.5)
    assert _simd.careful_start(vinv_t, xn) == 0
    xn8, _, _, hinv8, _, _ = Q.rules(8, 8, 0.5)
    assert _simd.careful_start(hinv8, xn8) == 0


@pytest.mark.parametrize("sigma,energy,seed", [(1.0, 20.0, 4), (8.0, -9.0, 5), (1.0, 5.0, 6), (8.0, 100.0, 7)])
def test_the_fast_mode_is_the_same_with_and_without_simd(sigma, energy, seed):
    """The fast mode's LDs, SIMD functions on and off (``fast.simd``): bit for bit, on regular and
    chaotic orbits (tau = 300: thousands of panels of each kind, sign changes included), 6 states (a
    full batch and a padded one)."""
    pend = L.DoublePendulum(1.0, sigma)
    pts = L.sample_section(pend, energy, 6, seed=seed)
    states = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    on = L.lagrangian_descriptor(pend, states, tau=300.0, mode="fast")
    with fast.simd(False):
        off = L.lagrangian_descriptor(pend, states, tau=300.0, mode="fast")
    assert np.all(on > 0)
    np.testing.assert_array_equal(on, off)
