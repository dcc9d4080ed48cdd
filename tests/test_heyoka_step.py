"""ldpend._heyoka_step: heyoka's compiled step driven from numba gives heyoka's own results, bit for bit."""

import math

import numpy as np
import pytest

import ldpend as L
from ldpend import _heyoka_step as hs
from ldpend import fast


def _integrator():
    """heyoka's integrator of the fast mode at its default tolerance, 1e-8."""
    return fast._integrator(fast.heyoka_tolerance(1e-8))


def _batch_state(pend, energy, seed):
    pts = L.sample_section(pend, energy, fast.BATCH, seed=seed)
    s = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    return np.array([np.cos(s[:, 0]), np.sin(s[:, 0]), np.cos(s[:, 1]), np.sin(s[:, 1]), s[:, 2], s[:, 3]])


def test_the_compiled_functions_load_here():
    """On a supported heyoka (the pinned one) the compiled step is found and passes its self-check,
    so the fast mode does not silently fall back to heyoka's loop."""
    assert hs.compiled_functions(_integrator()) is not None


def test_the_switch_turns_them_off(monkeypatch):
    monkeypatch.setenv("LDPEND_HEYOKA_LOOP", "1")
    assert hs.compiled_functions(_integrator()) is None


def _kernel(pend, y0, tau=50.0, max_steps=10**6, with_quadrature=True, kernel=None):
    """The fast mode's kernel for the default resolution at tol 1e-8 (``fast._kernel_for``; or
    ``kernel``) on one batch, called as the fast mode calls it (``fast._kernel_run``)."""
    ta = _integrator()
    pars = np.array([[pend.alpha] * fast.BATCH, [pend.beta] * fast.BATCH, [1.0] * fast.BATCH])
    return fast._kernel_run(hs.compiled_functions(ta)[0], ta.order, y0, pars, pend, tau, 0.5, max_steps,
                            fast._rules(1e-8, 0.5), with_quadrature, fast.BATCH, kernel)


def _pilot_peak(pend, y0):
    """Each lane's largest |p1|, |p2| at the start and at the step ends of heyoka's own steps on
    [0, fast.PILOT_TIME] (momenta unscaled), as the kernel's pilot should find them."""
    ta = _integrator()
    ta.pars[0], ta.pars[1], ta.pars[2] = pend.alpha, pend.beta, 1.0
    ta.set_time(np.zeros(fast.BATCH))
    ta.state[:] = y0
    peak = np.abs(y0[4:]).max(axis=0)
    while True:
        left = fast.PILOT_TIME - np.array(ta.time)
        if np.all(left <= 0.0):
            return peak
        ta.step(max_delta_t=np.maximum(left, 0.0))
        peak = np.maximum(peak, np.abs(np.array(ta.state)[4:]).max(axis=0))


@pytest.mark.parametrize("sigma,energy,seed", [(1.0, 20.0, 1), (8.0, -9.0, 2), (8.0, 100.0, 3)])
def test_the_fast_kernel_takes_heyokas_steps(sigma, energy, seed):
    """The fast mode's kernel (heyoka's compiled step driven by numba, the panels walked as it goes)
    against heyoka's own propagate_until(tau) in the same variables (the momenta divided by the
    lane's scale, which the kernel's pilot chose): the same final state bit for bit and the same
    number of steps, whatever the quadrature does; with the scaling off, every scale is 1."""
    pend = L.DoublePendulum(1.0, sigma)
    y0 = _batch_state(pend, energy, seed)
    for scaled in (True, False):
        with fast.momentum_scaling(scaled):
            runs = [_kernel(pend, y0, 200.0, with_quadrature=q) for q in (True, False)]
        scales = runs[0][4]
        np.testing.assert_array_equal(runs[1][4], scales)
        want_scales = [fast._momentum_scale(x) for x in _pilot_peak(pend, y0)] if scaled else [1.0] * fast.BATCH
        assert list(scales) == want_scales
        ta = _integrator()
        ta.pars[0], ta.pars[1], ta.pars[2] = pend.alpha, pend.beta, scales
        ta.set_time(np.zeros(fast.BATCH))
        ta.state[:] = y0
        ta.state[4:] /= scales
        ta.propagate_until(200.0)
        want = np.array(ta.state)
        want[4:] *= scales
        want_steps = [r[3] for r in ta.propagate_res]
        for with_quadrature, (ld, final, status, steps, _) in zip((True, False), runs):
            np.testing.assert_array_equal(final, want)
            assert list(steps) == want_steps and list(status) == [hs.OK] * fast.BATCH
            assert np.all(ld > 0) if with_quadrature else np.all(ld == 0)
    if energy == 100.0:  # momenta beyond 2: the scaling is exercised
        assert max(fast._momentum_scale(x) for x in _pilot_peak(pend, y0)) > 1.0


def test_the_momentum_scale_is_the_power_of_two_below_the_peak():
    got = [fast._momentum_scale(x) for x in (0.0, 0.5, 1.0, 1.5, 2.0, 3.999, 4.0, 163.0, 1022.6, 1024.0)]
    assert got == [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 4.0, 128.0, 512.0, 1024.0]
    assert [fast._momentum_scale(x) for x in (np.nan, np.inf, -3.0)] == [1.0, 1.0, 1.0]
    rng = np.random.default_rng(0)
    for x in 10.0 ** rng.uniform(0.0, 6.0, 200):
        p = fast._momentum_scale(x)
        assert p <= x < 2 * p and math.frexp(p)[0] == 0.5


@pytest.mark.parametrize("sigma,energy,seed", [(1.0, 20.0, 4), (8.0, -9.0, 5), (2.0, 3.0, 6)])
def test_the_kernel_for_constant_sizes_is_the_general_one(sigma, energy, seed):
    """The kernel compiled for 6 nodes and 8-node Jacobi rules as constants (the default
    resolution) against the one for any resolution: the same LDs, final states and steps, bit for
    bit (the quadrature's careful panels included: tau = 300 crosses thousands of zeros); and the
    default kernel, the first with the SIMD parts (:mod:`ldpend._simd`), against both."""
    assert fast.resolution(1e-8)[1:] == (6, 8)
    assert fast._kernel_for(6, 8, True) is fast._run_batch_simd
    assert fast._kernel_for(6, 8) is fast._run_batch_6_8 and fast._kernel_for(8, 8, True) is fast._run_batch
    pend = L.DoublePendulum(1.0, sigma)
    y0 = _batch_state(pend, energy, seed)
    a = _kernel(pend, y0, 300.0)
    b = _kernel(pend, y0, 300.0, kernel=fast._run_batch_6_8)
    c = _kernel(pend, y0, 300.0, kernel=fast._run_batch)
    assert np.all(a[0] > 0)
    for x, y, z in zip(a, b, c):
        np.testing.assert_array_equal(y, z)
        np.testing.assert_array_equal(x, y)


def test_the_simd_kernel_needs_its_functions():
    """The SIMD kernel asked for where ldpend._simd has no functions: a clear error, not a call to
    address 0."""
    pend = L.DoublePendulum(1.0, 1.0)
    with fast.simd(False), pytest.raises(ValueError, match="SIMD kernel"):
        _kernel(pend, _batch_state(pend, 20.0, 1), 1.0, kernel=fast._run_batch_simd)


def test_fast_mode_is_the_same_with_either_loop(monkeypatch):
    """LDs, final states and step counts of the fast mode, numba loop against heyoka's loop."""
    runs = []
    for switch in ("0", "1"):
        monkeypatch.setenv("LDPEND_HEYOKA_LOOP", switch)
        got = []
        for sigma, energy in ((1.0, 20.0), (8.0, 0.0)):
            pend = L.DoublePendulum(1.0, sigma)
            pts = L.sample_section(pend, energy, 6, seed=11)
            states = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
            ld, final, stats, _ = fast.integrate_ld_fast(pend, states, 300.0, 0.5, 1e-8, workers=1)
            got.append((ld, final, stats))
        runs.append(got)
    for a, b in zip(*runs):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_a_failing_lane_stops_alone():
    """A lane whose state is not finite is flagged NOT_FINITE, its final state is NaN, and the other
    lanes are those of a clean run, LD included (heyoka's loop would stop the whole batch)."""
    pend = L.DoublePendulum(1.0, 1.0)
    y0 = _batch_state(pend, 5.0, 4)
    ld_clean, clean, st_clean, _, _ = _kernel(pend, y0)
    bad = y0.copy()
    bad[4, 2] = np.nan
    ld, out, st, _, _ = _kernel(pend, bad)
    assert list(st_clean) == [hs.OK] * 4
    assert list(st) == [hs.OK, hs.OK, hs.NOT_FINITE, hs.OK]
    assert np.all(np.isnan(out[:, 2]))
    np.testing.assert_array_equal(np.delete(out, 2, axis=1), np.delete(clean, 2, axis=1))
    np.testing.assert_array_equal(np.delete(ld, 2), np.delete(ld_clean, 2))


def test_step_limit_is_flagged():
    pend = L.DoublePendulum(1.0, 1.0)
    _, final, status, steps, _ = _kernel(pend, _batch_state(pend, 20.0, 5), max_steps=20)
    assert list(status) == [hs.STEP_LIMIT] * 4 and list(steps) == [20] * 4
    assert np.all(np.isnan(final))


def test_an_unresolvable_symbol_means_no_compiled_step(monkeypatch):
    """If a function that heyoka's code calls (SLEEF's pow) cannot be found, nothing is linked (LLVM
    would abort the process) and the fast mode falls back to heyoka's loop."""
    import llvmlite.binding as llvm

    monkeypatch.setattr(llvm, "address_of_symbol", lambda name: None)
    assert hs._load(_integrator()) is None
