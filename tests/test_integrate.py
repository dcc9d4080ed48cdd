"""The DOP853 integrator, independent of the model."""

import math

import numba as nb
import numpy as np
import pytest
import scipy.integrate._ivp.dop853_coefficients as scipy_coef
from scipy.integrate import solve_ivp

from ldpend import _dop853_coefficients as coef
from ldpend import integrate
from ldpend.integrate import RHS_SIGNATURE, crossings, solve, solve_ensemble


@nb.cfunc(RHS_SIGNATURE, cache=True)
def oscillator(t, y, params, out):
    out[0] = y[1]
    out[1] = -params[0] * params[0] * y[0]


@nb.cfunc(RHS_SIGNATURE, cache=True)
def blowup(t, y, params, out):  # y' = y^2, y(0) = 1: y = 1/(1 - t), singular at t = 1
    out[0] = y[0] * y[0]


@nb.cfunc(RHS_SIGNATURE, cache=True)
def rotor(t, y, params, out):  # y0' = w + eps sin t: crossings of 2πk known by quadrature
    out[0] = params[0] + params[1] * math.sin(t)
    out[1] = 1.0


def _oscillator_py(t, y, w=3.0):
    return [y[1], -w * w * y[0]]


def test_coefficients_are_scipy_s():
    for name in ("A", "B", "C", "E3", "E5", "D"):
        np.testing.assert_array_equal(getattr(coef, name), getattr(scipy_coef, name))


@nb.cfunc(RHS_SIGNATURE, cache=True)
def nonlinear(t, y, params, out):
    out[0] = math.sin(y[1]) + t
    out[1] = y[0] * y[2] - params[0]
    out[2] = math.cos(y[0] + y[1])


def test_one_step_equals_scipy_rk_step():
    """The unrolled stages and the error estimate against SciPy's own DOP853 step."""
    from scipy.integrate._ivp.rk import DOP853, rk_step

    params = np.array([0.7])

    def fun(t, y):  # nonlinear, in plain Python
        return np.array([math.sin(y[1]) + t, y[0] * y[2] - params[0], math.cos(y[0] + y[1])])

    y = np.array([0.3, -1.2, 0.8])
    t, h = 0.4, 0.37
    f0 = fun(t, y)
    K_ref = np.empty((DOP853.n_stages + 1, 3))
    y_ref, f_ref = rk_step(fun, t, y, f0, h, DOP853.A, DOP853.B, DOP853.C, K_ref)
    k = integrate._stages(f0.copy(), 3)
    ynew = np.empty(3)
    tmp = np.empty(3)
    integrate._step(nonlinear, t, y, h, params, k, ynew, tmp)
    K = np.array(k)
    np.testing.assert_allclose(ynew, y_ref, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(K, K_ref, rtol=1e-13, atol=1e-14)
    scale = 1e-6 + np.maximum(np.abs(y), np.abs(ynew)) * 1e-6
    solver = DOP853(fun, t, y, t + 1.0, rtol=1e-6, atol=1e-6)
    ref_err = solver._estimate_error_norm(K_ref, h, scale)
    err = integrate._error_norm(k, h, y, ynew, 1e-6, 1e-6, np.full(3, np.inf))
    assert err == pytest.approx(ref_err, rel=1e-12)


def test_same_steps_as_scipy_on_a_smooth_problem():
    """Same method and controller as solve_ivp(DOP853): same number of steps, the same answer but for
    rounding.  SciPy sums the stages with NumPy dot products, whose order of summation follows
    OpenBLAS's kernel for the CPU, so the rounding differs by machine: after these 144 steps the two
    agree to 1.6e-12 on a 2.25 GHz Zen 2 EPYC with OpenBLAS's Zen or Haswell kernels and to 4e-15
    there with its SandyBridge or Prescott kernels (``OPENBLAS_CORETYPE``), hence rtol 1e-11 below;
    a wrong coefficient or controller shows as other step counts and errors of the order of the
    tolerance, 1e-9."""
    y, stats = solve(oscillator, [1.0, 0.0], [3.0], 20.0, rtol=1e-9, atol=1e-12)
    ref = solve_ivp(_oscillator_py, (0, 20.0), [1.0, 0.0], method="DOP853", rtol=1e-9, atol=1e-12)
    assert stats["status"] == 0
    assert stats["naccept"] == ref.t.size - 1 == 144
    assert stats["nfev"] == ref.nfev
    np.testing.assert_allclose(y, ref.y[:, -1], rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("rtol", [1e-6, 1e-9, 1e-12])
def test_accuracy_on_the_harmonic_oscillator(rtol):
    y, stats = solve(oscillator, [1.0, 0.0], [2.0], 50.0, rtol=rtol, atol=rtol)
    exact = [math.cos(100.0), -2.0 * math.sin(100.0)]
    assert stats["status"] == integrate.SUCCESS
    assert np.max(np.abs(y - exact)) < 500 * rtol


def test_backward_integration_returns_to_the_start():
    y1, _ = solve(oscillator, [0.3, -0.2], [1.3], 10.0, rtol=1e-12, atol=1e-12)
    y0, stats = solve(oscillator, y1, [1.3], -10.0, t0=0.0, rtol=1e-12, atol=1e-12)
    assert stats["status"] == 0
    np.testing.assert_allclose(y0, [0.3, -0.2], atol=1e-10)


@pytest.mark.parametrize("lanes,group", [(1, 1), (2, 3), (4, 8), (8, 2)])
def test_ensemble_equals_single_runs_bitwise(lanes, group):
    """Interleaved lanes change the order of work only: every row is bitwise what solve() gives,
    including trajectories that fail (max_steps) or start with t1 = t0."""
    rng = np.random.default_rng(4)
    y0s = rng.normal(size=(11, 2))
    params = [2.0]
    out, stats = solve_ensemble(oscillator, y0s, params, 7.0, rtol=1e-10, atol=1e-10, lanes=lanes, group=group)
    for y0, y, s in zip(y0s, out, stats):
        y_single, st = solve(oscillator, y0, params, 7.0, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(y, y_single)
        assert s.tolist() == [st[k] for k in integrate.STATS_FIELDS]
    out, stats = solve_ensemble(oscillator, y0s, params, 700.0, max_steps=40, lanes=lanes, group=group)
    assert (stats[:, 0] == integrate.MAX_STEPS).all()
    for y0, y in zip(y0s, out):
        np.testing.assert_array_equal(y, solve(oscillator, y0, params, 700.0, max_steps=40)[0])
    out, stats = solve_ensemble(oscillator, y0s, params, 0.0, lanes=lanes, group=group)
    np.testing.assert_array_equal(out, y0s)
    assert (stats[:, 0] == 0).all()


def test_failures_are_flagged_not_silent():
    y, stats = solve(blowup, [1.0], [], 2.0)
    assert stats["status"] in (integrate.STEP_TOO_SMALL, integrate.NOT_FINITE)
    y, stats = solve(oscillator, [1.0, 0.0], [3.0], 1000.0, max_steps=10)
    assert stats["status"] == integrate.MAX_STEPS
    assert stats["naccept"] + stats["nreject"] == 10


def test_crossings_are_located_accurately():
    """y0(t) = w t + eps (1 - cos t): upward crossings of 2πk solved independently."""
    w, eps = 1.0, 0.3
    events, stats = crossings(rotor, [[0.0, 0.0]], [w, eps], 60.0, index=0, period=2 * math.pi, rtol=1e-9, atol=1e-9)
    ev = events[0]
    assert stats[0, 0] == 0
    from scipy.optimize import brentq

    g = lambda t, k: w * t + eps * (1 - math.cos(t)) - 2 * math.pi * k
    k_max = int((w * 60.0 + 2 * eps) // (2 * math.pi))
    expected = [brentq(g, 0, 60.0, args=(k,)) for k in range(1, k_max + 1)]
    assert len(ev) == len(expected)
    np.testing.assert_allclose(ev[:, 0], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ev[:, 1], 2 * math.pi * np.arange(1, k_max + 1), atol=1e-12)


def test_bad_input():
    with pytest.raises(ValueError, match="rtol"):
        solve(oscillator, [1.0, 0.0], [1.0], 1.0, rtol=0.0)
    with pytest.raises(ValueError, match="atol"):
        solve(oscillator, [1.0, 0.0], [1.0], 1.0, atol=-1.0)
    with pytest.raises(ValueError, match="max_steps"):
        solve(oscillator, [1.0, 0.0], [1.0], 1.0, max_steps=0)
    with pytest.raises(ValueError, match="y0"):
        solve(oscillator, [1.0, math.nan], [1.0], 1.0)
    with pytest.raises(ValueError, match="t1"):
        solve(oscillator, [1.0, 0.0], [1.0], math.inf)
    with pytest.raises(ValueError, match="rhs"):
        solve(lambda t, y, p, o: None, [1.0, 0.0], [1.0], 1.0)
    with pytest.raises(ValueError, match="scale_cap"):
        solve(oscillator, [1.0, 0.0], [1.0], 1.0, scale_cap=[1.0])
