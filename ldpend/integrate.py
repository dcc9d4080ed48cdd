r"""An adaptive Dormand--Prince 8(5,3) integrator (DOP853) compiled with numba.

The integrator knows nothing about the model.  It integrates any system given as a
compiled callback with the one right-hand-side signature of ldpend,

.. code-block:: python

    rhs(t, y, params, out) -> None      # writes dy/dt into out

where ``t`` is a float, ``y``, ``params`` and ``out`` are contiguous float64 arrays and
``params`` is flat (``numba.cfunc(RHS_SIGNATURE)`` turns a Python function of that
form into such a callback; see :data:`ldpend.model.pendulum_rhs`).  Passing the
callback as a first-class function keeps the compiled integrator cacheable on disk.

The method is Hairer's DOP853 (order 8, fifth- and third-order error estimates
combined as in ``dop853.f``) with the step-size controller of SciPy's
``solve_ivp(method="DOP853")``: the mixed error norm
:math:`\mathrm{err} = |h|\,\|e_5\|^2/\sqrt{(\|e_5\|^2 + 0.01\|e_3\|^2)\,n}` with
componentwise scale ``atol + rtol * max(|y_n|, |y_{n+1}|)`` (optionally capped per component,
see ``scale_cap``), the step factor
``min(10, max(0.2, 0.9 err^{-1/8}))``, no growth right after a rejection, and the
same initial-step heuristic.  So for the same problem and tolerances it takes the
same steps as SciPy, many times faster (``benchmarks/bench_engine.py``,
``benchmarks/results/engine.txt``).

Every integration returns a status code, never a silent NaN:

============  =====  ===========================================================
name          code   meaning
============  =====  ===========================================================
SUCCESS       0      reached the final time
MAX_STEPS     1      the cap on step attempts (``max_steps``) was reached
STEP_TOO_SMALL 2     the step size fell below 10 ulp of t (stiff or singular)
NOT_FINITE    3      the solution or its derivative became NaN or inf
============  =====  ===========================================================

Reference: E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential
Equations I*, 2nd ed., Springer (1993), section II.10.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import types

from . import _dop853_coefficients as _coef

__all__ = [
    "RHS_SIGNATURE",
    "SUCCESS",
    "MAX_STEPS",
    "STEP_TOO_SMALL",
    "NOT_FINITE",
    "STATUS_MESSAGES",
    "IntegrationError",
    "solve",
    "solve_ensemble",
    "crossings",
]

#: numba signature of a right-hand side: ``rhs(t, y, params, out)``.
RHS_SIGNATURE = types.void(types.float64, types.float64[::1], types.float64[::1], types.float64[::1])
_RHS = types.FunctionType(RHS_SIGNATURE)

SUCCESS, MAX_STEPS, STEP_TOO_SMALL, NOT_FINITE = 0, 1, 2, 3
STATUS_MESSAGES = {
    SUCCESS: "success",
    MAX_STEPS: "maximum number of steps reached",
    STEP_TOO_SMALL: "step size became too small",
    NOT_FINITE: "solution became NaN or infinite",
}

#: Columns of the statistics array returned with every integration.
STATS_FIELDS = ("status", "nfev", "naccept", "nreject")

_NS = _coef.N_STAGES  # 12
_A = np.ascontiguousarray(_coef.A[:_NS, :_NS])
_B = np.ascontiguousarray(_coef.B)
_C = np.ascontiguousarray(_coef.C[:_NS])
_E3 = np.ascontiguousarray(_coef.E3)
_E5 = np.ascontiguousarray(_coef.E5)

#: Default number of interleaved trajectories per thread in :func:`solve_ensemble`: the fastest of
#: 1, 2, 4 and 8 lanes in ``python benchmarks/bench_engine.py --lanes`` (40 LD trajectories, one
#: thread), faster than calling :func:`solve` one by one (``benchmarks/results/lanes.txt``).
DEFAULT_LANES = 4

_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / 8.0


class IntegrationError(RuntimeError):
    """Raised when integrations failed and the caller asked for failures to raise."""


@nb.njit(cache=True, error_model="numpy")
def _step(rhs, t, y, h, params, k, ynew, tmp):
    """One DOP853 step of size h from (t, y), the stage sums written out from the coefficient tables.

    ``k`` is a tuple of 13 arrays: on entry k[0] = f(t, y); on return k[1..11] hold the stages and
    k[12] = f(t + h, ynew) (the FSAL stage); ynew holds the new state.  Separate arrays rather than
    rows of one 2-D array: a row view costs a reference-count update on every right-hand-side call.
    ``tests/test_integrate.py`` checks the step against SciPy's ``rk_step``."""
    n = y.shape[0]
    for i in range(n):
        tmp[i] = y[i] + h * (0.05260015195876773 * k[0][i])
    rhs(t + 0.05260015195876773 * h, tmp, params, k[1])
    for i in range(n):
        tmp[i] = y[i] + h * (0.0197250569845379 * k[0][i] + 0.0591751709536137 * k[1][i])
    rhs(t + 0.0789002279381516 * h, tmp, params, k[2])
    for i in range(n):
        tmp[i] = y[i] + h * (0.02958758547680685 * k[0][i] + 0.08876275643042054 * k[2][i])
    rhs(t + 0.1183503419072274 * h, tmp, params, k[3])
    for i in range(n):
        tmp[i] = y[i] + h * (0.2413651341592667 * k[0][i] + -0.8845494793282861 * k[2][i] + 0.924834003261792 * k[3][i])
    rhs(t + 0.2816496580927726 * h, tmp, params, k[4])
    for i in range(n):
        tmp[i] = y[i] + h * (0.037037037037037035 * k[0][i] + 0.17082860872947386 * k[3][i] + 0.12546768756682242 * k[4][i])
    rhs(t + 0.3333333333333333 * h, tmp, params, k[5])
    for i in range(n):
        tmp[i] = y[i] + h * (0.037109375 * k[0][i] + 0.17025221101954405 * k[3][i] + 0.06021653898045596 * k[4][i] + -0.017578125 * k[5][i])
    rhs(t + 0.25 * h, tmp, params, k[6])
    for i in range(n):
        tmp[i] = y[i] + h * (0.03709200011850479 * k[0][i] + 0.17038392571223998 * k[3][i] + 0.10726203044637328 * k[4][i] + -0.015319437748624402 * k[5][i] + 0.008273789163814023 * k[6][i])
    rhs(t + 0.3076923076923077 * h, tmp, params, k[7])
    for i in range(n):
        tmp[i] = y[i] + h * (0.6241109587160757 * k[0][i] + -3.3608926294469414 * k[3][i] + -0.868219346841726 * k[4][i] + 27.59209969944671 * k[5][i] + 20.154067550477894 * k[6][i] + -43.48988418106996 * k[7][i])
    rhs(t + 0.6512820512820513 * h, tmp, params, k[8])
    for i in range(n):
        tmp[i] = y[i] + h * (0.47766253643826434 * k[0][i] + -2.4881146199716677 * k[3][i] + -0.590290826836843 * k[4][i] + 21.230051448181193 * k[5][i] + 15.279233632882423 * k[6][i] + -33.28821096898486 * k[7][i] + -0.020331201708508627 * k[8][i])
    rhs(t + 0.6 * h, tmp, params, k[9])
    for i in range(n):
        tmp[i] = y[i] + h * (-0.9371424300859873 * k[0][i] + 5.186372428844064 * k[3][i] + 1.0914373489967295 * k[4][i] + -8.149787010746927 * k[5][i] + -18.52006565999696 * k[6][i] + 22.739487099350505 * k[7][i] + 2.4936055526796523 * k[8][i] + -3.0467644718982196 * k[9][i])
    rhs(t + 0.8571428571428571 * h, tmp, params, k[10])
    for i in range(n):
        tmp[i] = y[i] + h * (2.273310147516538 * k[0][i] + -10.53449546673725 * k[3][i] + -2.0008720582248625 * k[4][i] + -17.9589318631188 * k[5][i] + 27.94888452941996 * k[6][i] + -2.8589982771350235 * k[7][i] + -8.87285693353063 * k[8][i] + 12.360567175794303 * k[9][i] + 0.6433927460157636 * k[10][i])
    rhs(t + 1.0 * h, tmp, params, k[11])
    for i in range(n):
        ynew[i] = y[i] + h * (0.054293734116568765 * k[0][i] + 4.450312892752409 * k[5][i] + 1.8915178993145003 * k[6][i] + -5.801203960010585 * k[7][i] + 0.3111643669578199 * k[8][i] + -0.1521609496625161 * k[9][i] + 0.20136540080403034 * k[10][i] + 0.04471061572777259 * k[11][i])
    rhs(t + h, ynew, params, k[12])


@nb.njit(cache=True, error_model="numpy")
def _error_norm(k, h, y, ynew, rtol, atol, cap):
    """Hairer's combined 5th/3rd-order error estimate, as SciPy's DOP853 ``_estimate_error_norm``."""
    n = y.shape[0]
    e5 = 0.0
    e3 = 0.0
    for i in range(n):
        sc = atol + rtol * min(max(abs(y[i]), abs(ynew[i])), cap[i])
        a5 = (0.01312004499419488 * k[0][i] + -1.2251564463762044 * k[5][i] + -0.4957589496572502 * k[6][i] + 1.6643771824549864 * k[7][i] + -0.35032884874997366 * k[8][i] + 0.3341791187130175 * k[9][i] + 0.08192320648511571 * k[10][i] + -0.022355307863886294 * k[11][i]) / sc
        a3 = (-0.18980075407240762 * k[0][i] + 4.450312892752409 * k[5][i] + 1.8915178993145003 * k[6][i] + -5.801203960010585 * k[7][i] + -0.4226823213237919 * k[8][i] + -0.1521609496625161 * k[9][i] + 0.20136540080403034 * k[10][i] + 0.02265179219836082 * k[11][i]) / sc
        e5 += a5 * a5
        e3 += a3 * a3
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)


@nb.njit(cache=True, error_model="numpy")
def _stages(f, n):
    """The 13 stage arrays of a step, the first being f itself."""
    return (f, np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
            np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n))


@nb.njit(cache=True, error_model="numpy")
def _rms_scaled(a, y, rtol, atol, cap):
    acc = 0.0
    for i in range(a.shape[0]):
        q = a[i] / (atol + min(abs(y[i]), cap[i]) * rtol)
        acc += q * q
    return math.sqrt(acc / a.shape[0])


@nb.njit(cache=True, error_model="numpy")
def _initial_step(rhs, t0, y0, f0, params, direction, span, rtol, atol, cap, tmp, f1):
    """SciPy's ``select_initial_step`` (Hairer's heuristic) for an order-7 error estimate."""
    d0 = _rms_scaled(y0, y0, rtol, atol, cap)
    d1 = _rms_scaled(f0, y0, rtol, atol, cap)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, span)
    for i in range(y0.shape[0]):
        tmp[i] = y0[i] + h0 * direction * f0[i]
    rhs(t0 + h0 * direction, tmp, params, f1)
    for i in range(y0.shape[0]):
        tmp[i] = f1[i] - f0[i]
    d2 = _rms_scaled(tmp, y0, rtol, atol, cap) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, span)


@nb.njit(cache=True, error_model="numpy")
def _all_finite(a):
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


@nb.njit(cache=True, error_model="numpy")
def _integrate(rhs, t0, t1, y0, params, rtol, atol, cap, max_steps, event_index, event_period, events, stats):
    """Core loop.  Returns the final state; fills stats = (status, nfev, naccept, nreject).

    If ``event_index >= 0``, every upward crossing of ``y[event_index]`` through an integer
    multiple of ``event_period`` is located by Newton's method on the length of a fresh
    DOP853 step from the start of the step that contains it, and stored as a row
    ``(t, y...)`` of ``events`` (at most ``events.shape[0]``; stats[4] counts them).
    """
    n = y0.shape[0]
    y = y0.copy()
    ynew = np.empty(n)
    f = np.empty(n)
    tmp = np.empty(n)
    f1 = np.empty(n)
    ks = _stages(f, n)
    ks2 = _stages(f, n)  # for locating events: the same first stage f(t, y)
    yev = np.empty(n)
    nfev = 0
    naccept = 0
    nreject = 0
    nevents = 0
    status = SUCCESS
    direction = 1.0 if t1 >= t0 else -1.0
    span = abs(t1 - t0)
    t = t0
    if span == 0.0:
        stats[0] = SUCCESS
        stats[1] = 0
        stats[2] = 0
        stats[3] = 0
        stats[4] = 0
        return y
    rhs(t, y, params, f)
    nfev += 1
    if not _all_finite(f):
        stats[0] = NOT_FINITE
        stats[1] = nfev
        stats[2] = 0
        stats[3] = 0
        stats[4] = 0
        return y
    h_abs = _initial_step(rhs, t0, y, f, params, direction, span, rtol, atol, cap, tmp, f1)
    nfev += 1
    while direction * (t - t1) < 0.0:
        if naccept + nreject >= max_steps:
            status = MAX_STEPS
            break
        min_step = 10.0 * abs(np.nextafter(t, direction * np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        while not accepted:
            if h_abs < min_step:
                status = STEP_TOO_SMALL
                break
            if naccept + nreject >= max_steps:
                status = MAX_STEPS
                break
            t_new = t + direction * h_abs
            if direction * (t_new - t1) > 0.0:
                t_new = t1
            h = t_new - t
            h_abs = abs(h)
            _step(rhs, t, y, h, params, ks, ynew, tmp)
            nfev += _NS
            err = _error_norm(ks, h, y, ynew, rtol, atol, cap)
            if not math.isfinite(err):
                h_abs *= _MIN_FACTOR
                rejected = True
                nreject += 1
            elif err < 1.0:
                if err == 0.0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
                naccept += 1
            else:
                h_abs *= max(_MIN_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
                rejected = True
                nreject += 1
        if not accepted:
            break
        if event_index >= 0 and direction > 0.0:
            k_old = math.floor(y[event_index] / event_period)
            k_new = math.floor(ynew[event_index] / event_period)
            k = k_old + 1.0
            while k <= k_new and nevents < events.shape[0]:
                level = k * event_period
                h_star, used = _locate(rhs, t, y, h, ynew[event_index], params, event_index, level, ks2, yev, tmp)
                nfev += used
                if ks2[_NS][event_index] > 0.0:
                    events[nevents, 0] = t + h_star
                    for i in range(n):
                        events[nevents, 1 + i] = yev[i]
                    nevents += 1
                k += 1.0
        t = t_new
        for i in range(n):
            y[i] = ynew[i]
            f[i] = ks[_NS][i]  # FSAL: f is k[0], the first stage of the next step
        if not _all_finite(y) or not _all_finite(f):
            status = NOT_FINITE
            break
    stats[0] = status
    stats[1] = nfev
    stats[2] = naccept
    stats[3] = nreject
    stats[4] = nevents
    return y


@nb.njit(cache=True, error_model="numpy")
def _step_lanes(rhs, t, y, h, active, params, k, ynew, tmp):
    """One DOP853 step in every active lane; lanes are independent trajectories, each with its own
    t, h and state (rows of y).  Interleaving the lanes stage by stage lets the processor overlap
    their right-hand sides, hiding the latency of one trajectory's dependency chain.  ``k`` has
    shape (13, lanes, dim), k[0] = f(t, y) on entry; the arithmetic per lane is exactly that of
    :func:`_step`."""
    n = y.shape[1]
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.05260015195876773 * k[0, j_, i])
            rhs(t[j_] + 0.05260015195876773 * hj, tmp[j_], params, k[1, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.0197250569845379 * k[0, j_, i] + 0.0591751709536137 * k[1, j_, i])
            rhs(t[j_] + 0.0789002279381516 * hj, tmp[j_], params, k[2, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.02958758547680685 * k[0, j_, i] + 0.08876275643042054 * k[2, j_, i])
            rhs(t[j_] + 0.1183503419072274 * hj, tmp[j_], params, k[3, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.2413651341592667 * k[0, j_, i] + -0.8845494793282861 * k[2, j_, i] + 0.924834003261792 * k[3, j_, i])
            rhs(t[j_] + 0.2816496580927726 * hj, tmp[j_], params, k[4, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.037037037037037035 * k[0, j_, i] + 0.17082860872947386 * k[3, j_, i] + 0.12546768756682242 * k[4, j_, i])
            rhs(t[j_] + 0.3333333333333333 * hj, tmp[j_], params, k[5, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.037109375 * k[0, j_, i] + 0.17025221101954405 * k[3, j_, i] + 0.06021653898045596 * k[4, j_, i] + -0.017578125 * k[5, j_, i])
            rhs(t[j_] + 0.25 * hj, tmp[j_], params, k[6, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.03709200011850479 * k[0, j_, i] + 0.17038392571223998 * k[3, j_, i] + 0.10726203044637328 * k[4, j_, i] + -0.015319437748624402 * k[5, j_, i] + 0.008273789163814023 * k[6, j_, i])
            rhs(t[j_] + 0.3076923076923077 * hj, tmp[j_], params, k[7, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.6241109587160757 * k[0, j_, i] + -3.3608926294469414 * k[3, j_, i] + -0.868219346841726 * k[4, j_, i] + 27.59209969944671 * k[5, j_, i] + 20.154067550477894 * k[6, j_, i] + -43.48988418106996 * k[7, j_, i])
            rhs(t[j_] + 0.6512820512820513 * hj, tmp[j_], params, k[8, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (0.47766253643826434 * k[0, j_, i] + -2.4881146199716677 * k[3, j_, i] + -0.590290826836843 * k[4, j_, i] + 21.230051448181193 * k[5, j_, i] + 15.279233632882423 * k[6, j_, i] + -33.28821096898486 * k[7, j_, i] + -0.020331201708508627 * k[8, j_, i])
            rhs(t[j_] + 0.6 * hj, tmp[j_], params, k[9, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (-0.9371424300859873 * k[0, j_, i] + 5.186372428844064 * k[3, j_, i] + 1.0914373489967295 * k[4, j_, i] + -8.149787010746927 * k[5, j_, i] + -18.52006565999696 * k[6, j_, i] + 22.739487099350505 * k[7, j_, i] + 2.4936055526796523 * k[8, j_, i] + -3.0467644718982196 * k[9, j_, i])
            rhs(t[j_] + 0.8571428571428571 * hj, tmp[j_], params, k[10, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                tmp[j_, i] = y[j_, i] + hj * (2.273310147516538 * k[0, j_, i] + -10.53449546673725 * k[3, j_, i] + -2.0008720582248625 * k[4, j_, i] + -17.9589318631188 * k[5, j_, i] + 27.94888452941996 * k[6, j_, i] + -2.8589982771350235 * k[7, j_, i] + -8.87285693353063 * k[8, j_, i] + 12.360567175794303 * k[9, j_, i] + 0.6433927460157636 * k[10, j_, i])
            rhs(t[j_] + 1.0 * hj, tmp[j_], params, k[11, j_])
    for j_ in range(y.shape[0]):
        if active[j_]:
            hj = h[j_]
            for i in range(n):
                ynew[j_, i] = y[j_, i] + hj * (0.054293734116568765 * k[0, j_, i] + 4.450312892752409 * k[5, j_, i] + 1.8915178993145003 * k[6, j_, i] + -5.801203960010585 * k[7, j_, i] + 0.3111643669578199 * k[8, j_, i] + -0.1521609496625161 * k[9, j_, i] + 0.20136540080403034 * k[10, j_, i] + 0.04471061572777259 * k[11, j_, i])
            rhs(t[j_] + hj, ynew[j_], params, k[12, j_])


@nb.njit(cache=True, error_model="numpy")
def _error_norm_lane(k, j_, h, y, ynew, rtol, atol, cap):
    """:func:`_error_norm` for lane ``j_`` of :func:`_step_lanes` (same arithmetic, same order)."""
    n = y.shape[1]
    e5 = 0.0
    e3 = 0.0
    for i in range(n):
        sc = atol + rtol * min(max(abs(y[j_, i]), abs(ynew[j_, i])), cap[i])
        a5 = (0.01312004499419488 * k[0, j_, i] + -1.2251564463762044 * k[5, j_, i] + -0.4957589496572502 * k[6, j_, i] + 1.6643771824549864 * k[7, j_, i] + -0.35032884874997366 * k[8, j_, i] + 0.3341791187130175 * k[9, j_, i] + 0.08192320648511571 * k[10, j_, i] + -0.022355307863886294 * k[11, j_, i]) / sc
        a3 = (-0.18980075407240762 * k[0, j_, i] + 4.450312892752409 * k[5, j_, i] + 1.8915178993145003 * k[6, j_, i] + -5.801203960010585 * k[7, j_, i] + -0.4226823213237919 * k[8, j_, i] + -0.1521609496625161 * k[9, j_, i] + 0.20136540080403034 * k[10, j_, i] + 0.02265179219836082 * k[11, j_, i]) / sc
        e5 += a5 * a5
        e3 += a3 * a3
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)


@nb.njit(cache=True, error_model="numpy")
def _finite_row(a, j_):
    for i in range(a.shape[1]):
        if not math.isfinite(a[j_, i]):
            return False
    return True


@nb.njit(cache=True, error_model="numpy")
def _lanes(rhs, t0, t1, y0s, first, last, params, rtol, atol, cap, max_steps, n_lanes, out, stats):
    """Integrate trajectories ``first .. last-1`` of ``y0s`` in ``n_lanes`` interleaved lanes.

    Each lane runs the step-size controller of :func:`_integrate` (without events) on its own
    trajectory; a lane that finishes takes the next waiting trajectory.  Results are bitwise
    those of :func:`_integrate`, only the order of work differs.
    """
    n = y0s.shape[1]
    nl = max(1, min(n_lanes, last - first))
    y = np.empty((nl, n))
    ynew = np.empty((nl, n))
    tmp = np.empty((nl, n))
    k = np.empty((_NS + 1, nl, n))
    tmp1 = np.empty(n)
    f1 = np.empty(n)
    t = np.empty(nl)
    t_new = np.empty(nl)
    h = np.empty(nl)
    h_abs = np.empty(nl)
    rejected = np.zeros(nl, dtype=np.bool_)
    active = np.zeros(nl, dtype=np.bool_)
    traj = np.full(nl, -1, dtype=np.int64)
    nfev = np.zeros(nl, dtype=np.int64)
    nacc = np.zeros(nl, dtype=np.int64)
    nrej = np.zeros(nl, dtype=np.int64)
    direction = 1.0 if t1 >= t0 else -1.0
    span = abs(t1 - t0)
    nxt = first
    for j_ in range(nl):
        nxt = _lane_load(rhs, j_, nxt, last, t0, y0s, params, rtol, atol, cap, direction, span, y, k, t, h_abs,
                         rejected, active, traj, nfev, nacc, nrej, tmp1, f1, out, stats)
    while True:
        any_active = False
        for j_ in range(nl):
            while active[j_]:
                tl = t[j_]
                min_step = 10.0 * abs(np.nextafter(tl, direction * np.inf) - tl)
                status = -1
                if not rejected[j_]:
                    if nacc[j_] + nrej[j_] >= max_steps:
                        status = MAX_STEPS
                    elif h_abs[j_] < min_step:
                        h_abs[j_] = min_step
                elif h_abs[j_] < min_step:
                    status = STEP_TOO_SMALL
                elif nacc[j_] + nrej[j_] >= max_steps:
                    status = MAX_STEPS
                if status >= 0:
                    _lane_finish(j_, status, y, traj, nfev, nacc, nrej, out, stats)
                    nxt = _lane_load(rhs, j_, nxt, last, t0, y0s, params, rtol, atol, cap, direction, span, y, k,
                                     t, h_abs, rejected, active, traj, nfev, nacc, nrej, tmp1, f1, out, stats)
                    continue
                tn = tl + direction * h_abs[j_]
                if direction * (tn - t1) > 0.0:
                    tn = t1
                t_new[j_] = tn
                h[j_] = tn - tl
                h_abs[j_] = abs(h[j_])
                any_active = True
                break
        if not any_active:
            break
        _step_lanes(rhs, t, y, h, active, params, k, ynew, tmp)
        for j_ in range(nl):
            if not active[j_]:
                continue
            nfev[j_] += _NS
            err = _error_norm_lane(k, j_, h[j_], y, ynew, rtol, atol, cap)
            if not math.isfinite(err):
                h_abs[j_] *= _MIN_FACTOR
                rejected[j_] = True
                nrej[j_] += 1
            elif err < 1.0:
                if err == 0.0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
                if rejected[j_]:
                    factor = min(1.0, factor)
                h_abs[j_] *= factor
                rejected[j_] = False
                nacc[j_] += 1
                t[j_] = t_new[j_]
                for i in range(n):
                    y[j_, i] = ynew[j_, i]
                    k[0, j_, i] = k[_NS, j_, i]
                status = -1
                if not _finite_row(y, j_) or not _finite_row(k[0], j_):
                    status = NOT_FINITE
                elif direction * (t[j_] - t1) >= 0.0:
                    status = SUCCESS
                if status >= 0:
                    _lane_finish(j_, status, y, traj, nfev, nacc, nrej, out, stats)
                    nxt = _lane_load(rhs, j_, nxt, last, t0, y0s, params, rtol, atol, cap, direction, span, y, k,
                                     t, h_abs, rejected, active, traj, nfev, nacc, nrej, tmp1, f1, out, stats)
            else:
                h_abs[j_] *= max(_MIN_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
                rejected[j_] = True
                nrej[j_] += 1


@nb.njit(cache=True, error_model="numpy")
def _lane_finish(j_, status, y, traj, nfev, nacc, nrej, out, stats):
    m = traj[j_]
    for i in range(y.shape[1]):
        out[m, i] = y[j_, i]
    stats[m, 0] = status
    stats[m, 1] = nfev[j_]
    stats[m, 2] = nacc[j_]
    stats[m, 3] = nrej[j_]
    stats[m, 4] = 0


@nb.njit(cache=True, error_model="numpy")
def _lane_load(rhs, j_, nxt, last, t0, y0s, params, rtol, atol, cap, direction, span, y, k, t, h_abs, rejected,
               active, traj, nfev, nacc, nrej, tmp1, f1, out, stats):
    """Put the next waiting trajectory into lane j_ (or deactivate it); returns the new queue position.

    The start is that of :func:`_integrate`: one evaluation of f, then the initial-step heuristic.
    """
    active[j_] = False
    while nxt < last:
        m = nxt
        nxt += 1
        n = y.shape[1]
        for i in range(n):
            y[j_, i] = y0s[m, i]
        traj[j_] = m
        nfev[j_] = 0
        nacc[j_] = 0
        nrej[j_] = 0
        rejected[j_] = False
        t[j_] = t0
        if span == 0.0:
            _lane_finish(j_, SUCCESS, y, traj, nfev, nacc, nrej, out, stats)
            continue
        rhs(t0, y[j_], params, k[0, j_])
        nfev[j_] = 1
        if not _finite_row(k[0], j_):
            _lane_finish(j_, NOT_FINITE, y, traj, nfev, nacc, nrej, out, stats)
            continue
        h_abs[j_] = _initial_step(rhs, t0, y[j_], k[0, j_], params, direction, span, rtol, atol, cap, tmp1, f1)
        nfev[j_] = 2
        active[j_] = True
        break
    return nxt


@nb.njit(cache=True, error_model="numpy")
def _locate(rhs, t, y, h, y_end_index, params, index, level, k2, yev, tmp):
    """Find h* in (0, h] with y(t + h*)[index] = level, y(t + h*) from one fresh DOP853 step.

    Newton's method on the step length, d y[index] / d h* = f_index at the stepped point
    (the FSAL stage of that step), safeguarded by bisection on the bracket [0, h].  The
    located point is as accurate as a full DOP853 step from (t, y), not the nearest step.
    Returns (h*, number of right-hand-side evaluations); yev holds the state, k2[12] its
    derivative (k2[0] must hold f(t, y)).
    """
    lo = 0.0
    hi = h
    g_lo = y[index] - level
    g_hi = y_end_index - level
    # linear interpolation as the first guess
    hs = h * g_lo / (g_lo - g_hi) if g_lo != g_hi else 0.5 * h
    used = 0
    tol = 4e-16 * max(1.0, abs(level))
    for _ in range(30):
        _step(rhs, t, y, hs, params, k2, yev, tmp)
        used += _NS
        g = yev[index] - level
        if abs(g) <= tol:
            break
        if g < 0.0:
            lo = hs
        else:
            hi = hs
        dg = k2[_NS][index]
        hn = hs - g / dg if dg != 0.0 else 0.5 * (lo + hi)
        if not (lo < hn < hi):
            hn = 0.5 * (lo + hi)
        if abs(hn - hs) <= 1e-15 * abs(h):
            hs = hn
            _step(rhs, t, y, hs, params, k2, yev, tmp)
            used += _NS
            break
        hs = hn
    return hs, used


class _compiled_on_first_call:
    """``numba.njit(signature, **options)(func)``, compiled (or loaded from numba's disk cache) on
    its first call instead of at import: the entry points below have explicit signatures (one
    compiled version for every right-hand side of :data:`RHS_SIGNATURE`), which numba otherwise
    compiles when the module is imported."""

    def __init__(self, signature, **options):
        self.signature, self.options = signature, options
        self.dispatcher = None

    def __call__(self, func):
        import functools
        import threading

        lock = threading.Lock()

        @functools.wraps(func)
        def call(*args):
            if self.dispatcher is None:
                with lock:
                    if self.dispatcher is None:
                        self.dispatcher = nb.njit(self.signature, cache=True, error_model="numpy",
                                                  **self.options)(func)
            return self.dispatcher(*args)

        call.compiled = lambda: self.dispatcher
        return call


_SIG_SOLVE = types.float64[::1](
    _RHS, types.float64, types.float64, types.float64[::1], types.float64[::1],
    types.float64, types.float64, types.float64[::1], types.int64, types.int64[::1],
)


@_compiled_on_first_call(_SIG_SOLVE)
def _solve_one(rhs, t0, t1, y0, params, rtol, atol, cap, max_steps, stats):
    events = np.empty((0, y0.shape[0] + 1))
    return _integrate(rhs, t0, t1, y0, params, rtol, atol, cap, max_steps, -1, 1.0, events, stats)


@_compiled_on_first_call(
    types.float64[:, ::1](
        _RHS, types.float64, types.float64, types.float64[:, ::1], types.float64[::1],
        types.float64, types.float64, types.float64[::1], types.int64, types.int64, types.int64,
        types.int64[:, ::1],
    ),
    parallel=True,
)
def _solve_many(rhs, t0, t1, y0s, params, rtol, atol, cap, max_steps, n_lanes, group, stats):
    n = y0s.shape[0]
    out = np.empty_like(y0s)
    n_groups = (n + group - 1) // group
    for g in nb.prange(n_groups):
        first = g * group
        last = min(n, first + group)
        _lanes(rhs, t0, t1, y0s, first, last, params, rtol, atol, cap, max_steps, n_lanes, out, stats)
    return out


@_compiled_on_first_call(
    types.float64[:, :, ::1](
        _RHS, types.float64, types.float64, types.float64[:, ::1], types.float64[::1],
        types.float64, types.float64, types.float64[::1], types.int64, types.int64, types.float64,
        types.int64, types.int64[:, ::1],
    ),
    parallel=True,
)
def _crossings_many(rhs, t0, t1, y0s, params, rtol, atol, cap, max_steps, index, period, max_events, stats):
    n = y0s.shape[0]
    out = np.full((n, max_events, y0s.shape[1] + 1), np.nan)
    for i in nb.prange(n):
        _integrate(rhs, t0, t1, y0s[i], params, rtol, atol, cap, max_steps, index, period, out[i], stats[i])
    return out


class _dynamic_schedule:
    """Hand prange iterations out one at a time: trajectories differ in cost by 10x or more,
    and numba's default static split leaves threads idle (1.3x instead of ~2x on 2 cores)."""

    def __enter__(self):
        self._old = nb.set_parallel_chunksize(1)

    def __exit__(self, *exc):
        nb.set_parallel_chunksize(self._old)


def _check_rhs(rhs):
    if not hasattr(rhs, "address") or not hasattr(rhs, "_sig"):
        raise ValueError("rhs must be a numba.cfunc compiled with ldpend.integrate.RHS_SIGNATURE")
    if rhs._sig != RHS_SIGNATURE:
        raise ValueError(f"rhs has signature {rhs._sig}, expected {RHS_SIGNATURE}")


def _prepare(rhs, y0s, params, t0, t1, rtol, atol, max_steps, scale_cap):
    from . import _validate as v

    _check_rhs(rhs)
    t0 = v.finite_scalar("t0", t0)
    t1 = v.finite_scalar("t1", t1)
    rtol = v.tolerance("rtol", rtol)
    atol = v.tolerance("atol", atol)
    max_steps = v.positive_int("max_steps", max_steps)
    params = np.ascontiguousarray(v.finite_array("params", params).ravel())
    y0s = v.finite_array("y0", y0s)
    if y0s.ndim == 1:
        y0s = y0s[None, :]
    if y0s.ndim != 2 or y0s.shape[0] < 1 or y0s.shape[1] < 1:
        raise ValueError(f"y0 must have shape (n, dim) with n >= 1, got {y0s.shape}")
    if scale_cap is None:
        cap = np.full(y0s.shape[1], np.inf)
    else:
        cap = np.asarray(scale_cap, dtype=np.float64).ravel()
        if cap.shape != (y0s.shape[1],) or np.any(np.isnan(cap)) or np.any(cap <= 0):
            raise ValueError(f"scale_cap must hold {y0s.shape[1]} positive numbers (inf for no cap)")
    return rhs, np.ascontiguousarray(y0s), params, t0, t1, rtol, atol, max_steps, np.ascontiguousarray(cap)


def solve(rhs, y0, params, t1, *, t0=0.0, rtol=1e-8, atol=1e-8, max_steps=1_000_000, scale_cap=None):
    """Integrate one initial condition from ``t0`` to ``t1`` (either direction).

    Parameters
    ----------
    rhs : numba cfunc
        Right-hand side with :data:`RHS_SIGNATURE`.
    y0 : array_like, shape (dim,)
        Initial state.
    params : array_like
        Flat parameter array passed to ``rhs``.
    t1, t0 : float
        Final and initial times; ``t1 < t0`` integrates backwards.
    rtol, atol : float
        Relative and absolute tolerances of the error control (0 < tol < 1).
    max_steps : int
        Cap on step attempts (accepted + rejected).
    scale_cap : array_like, shape (dim,), optional
        Cap on |y_i| in the error scale ``atol + rtol * min(max(|y_n|, |y_{n+1}|), cap_i)``.
        Default: no cap (SciPy's scale).  A cap of π on an angle keeps its tolerance from
        loosening as the angle winds (the tolerance of the wrapped angle).

    Returns
    -------
    y : ndarray, shape (dim,)
        The state at ``t1`` (at the failure time when ``stats["status"] != 0``).
    stats : dict
        ``status`` (see module docstring), ``nfev``, ``naccept``, ``nreject``.
    """
    rhs, y0s, params, t0, t1, rtol, atol, max_steps, cap = _prepare(rhs, y0, params, t0, t1, rtol, atol,
                                                                     max_steps, scale_cap)
    if y0s.shape[0] != 1:
        raise ValueError("y0 must be a single state; use solve_ensemble for many")
    stats = np.zeros(5, dtype=np.int64)
    y = _solve_one(rhs, t0, t1, y0s[0], params, rtol, atol, cap, max_steps, stats)
    return y, dict(zip(STATS_FIELDS, (int(s) for s in stats[:4])))


def solve_ensemble(rhs, y0s, params, t1, *, t0=0.0, rtol=1e-8, atol=1e-8, max_steps=1_000_000, scale_cap=None,
                   lanes=DEFAULT_LANES, group=None):
    """Integrate many initial conditions in parallel (numba threads, one trajectory each).

    Same parameters as :func:`solve` with ``y0s`` of shape (n, dim), plus

    lanes : int
        Trajectories advanced together, interleaved stage by stage, by each thread (each with
        its own step size).  One trajectory's stages form a chain of dependent right-hand-side
        evaluations; interleaving independent trajectories lets the processor overlap some of
        that work (measured gain in :data:`DEFAULT_LANES`).  The results do not depend on it.
    group : int, optional
        Trajectories per parallel task (default: ``2 * lanes``), handed to threads one task at a time.

    Returns the final states, shape (n, dim), and an int64 array of shape (n, 4) whose columns
    are :data:`STATS_FIELDS` (status, nfev, naccept, nreject).  Each row is bitwise what
    :func:`solve` returns for that initial condition.
    """
    from . import _validate as v

    lanes = v.positive_int("lanes", lanes)
    group = 2 * lanes if group is None else v.positive_int("group", group)
    rhs, y0s, params, t0, t1, rtol, atol, max_steps, cap = _prepare(rhs, y0s, params, t0, t1, rtol, atol,
                                                                     max_steps, scale_cap)
    stats = np.zeros((y0s.shape[0], 5), dtype=np.int64)
    with _dynamic_schedule():
        out = _solve_many(rhs, t0, t1, y0s, params, rtol, atol, cap, max_steps, lanes, group, stats)
    return out, stats[:, :4].copy()


def crossings(rhs, y0s, params, t1, *, index, period, max_crossings=10_000, rtol=1e-8, atol=1e-8,
              max_steps=10_000_000, scale_cap=None):
    """Upward crossings of ``y[index]`` through integer multiples of ``period`` for t in (0, t1].

    Each crossing is located by Newton's method on the length of a DOP853 step taken from
    the start of the step that contains it, so it is as accurate as the integration itself.

    Returns
    -------
    events : list of ndarray
        For each initial condition, an array of shape (k, 1 + dim): rows ``(t, y...)``.
    stats : ndarray, shape (n, 4)
        status, nfev, naccept, nreject per initial condition.
    """
    from . import _validate as v

    rhs, y0s, params, t0, t1, rtol, atol, max_steps, cap = _prepare(rhs, y0s, params, 0.0, t1, rtol, atol,
                                                                     max_steps, scale_cap)
    if t1 <= 0.0:
        raise ValueError(f"t1 must be > 0 for crossings, got {t1!r}")
    index = int(index)
    if not 0 <= index < y0s.shape[1]:
        raise ValueError(f"index must be in [0, {y0s.shape[1]}), got {index}")
    period = v.positive_scalar("period", period)
    max_crossings = v.positive_int("max_crossings", max_crossings)
    stats = np.zeros((y0s.shape[0], 5), dtype=np.int64)
    with _dynamic_schedule():
        out = _crossings_many(rhs, t0, t1, y0s, params, rtol, atol, cap, max_steps, index, period, max_crossings,
                          stats)
    events = [out[i, : stats[i, 4]].copy() for i in range(y0s.shape[0])]
    return events, stats[:, :4].copy()
