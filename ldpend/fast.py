r"""The fast LD mode: a Taylor integrator for the smooth flow, a cusp-aware quadrature for the LD.

The paper computes :math:`\mathcal L_f = \int_0^\tau \sum_i |f_i|^p\,dt` as a fifth equation
under the same error control as the flow (``mode="paper"``, :mod:`ldpend.descriptors`); the
square-root cusps of the integrand then cost steps and accuracy.  Here (``mode="fast"``):

1. **The flow alone is integrated**, by heyoka's adaptive Taylor method (Biscani & Izzo 2021,
   order chosen from the tolerance, batch mode: ``BATCH`` trajectories advanced together in
   SIMD lanes, each with its own step size), in the smooth variables
   :math:`(\cos\theta_1, \sin\theta_1, \cos\theta_2, \sin\theta_2, p_1, p_2)`, so the tolerance
   does not loosen as the angles wind (the same right-hand side as
   :func:`ldpend.model.rhs_kernel`, with :math:`\Delta\theta` from the angle-difference formulas).
   The step control sees only the flow, never the LD.
2. **The integrand is sampled exactly**: the time axis is cut into panels of ``panel_steps``
   mean Taylor steps (estimated on ``[0, 10]``), and heyoka's dense output (the Taylor
   polynomial of each step) gives the state at the ``n_nodes`` Gauss--Legendre nodes of every
   panel; the vector field is evaluated there.  The resolution follows the tolerance
   (:data:`RESOLUTION`, :func:`resolution`), so that the quadrature's error stays below the
   integration's.  The steps and the dense output are heyoka's own
   compiled functions, called from a numba loop (:mod:`ldpend._heyoka_step`: bitwise heyoka's
   ``propagate_grid``, without its per-point bookkeeping; heyoka's loop is the fallback).
3. **The cusps are integrated, not stepped over**: :mod:`ldpend._quadrature` uses Gauss--Legendre
   where :math:`|f_i|^p` is analytic on the panel and, on panels where :math:`f_i` vanishes or
   nearly does, locates its zeros (and the minima where it nearly vanishes) on the interpolating
   polynomial and integrates the pieces with Gauss--Jacobi rules that carry the
   :math:`|t - t_0|^p` cusp (any :math:`0 < p \le 1`).

heyoka's tolerance is a single number (absolute below a state norm of 1, relative above it);
this mode uses ``min(rtol, atol)``.  It sets only the Taylor order, ceil(1 - ln(tol) / 2)
(:func:`taylor_order`; the step sizes follow from the Taylor coefficients), so all tolerances
of one order give the same trajectory: order 11 from 2.1e-9 to 1.2e-8, where the LD of a
regular orbit is within 1.3e-7 of converged on the benchmark's 16, and order 12 from 2.8e-10 to
2.1e-9 (within 4.4e-9, for 8 % more time at tol 2e-9).  The integration statistics report Taylor steps in place of
right-hand-side evaluations (``nfev``: steps, ``naccept``: steps, ``nreject``: 0; a Taylor step
is never rejected).  Accuracy and cost against the paper's mode, SciPy and a converged reference:
``benchmarks/fast_ld.py``.

Reference: F. Biscani and D. Izzo, Revisiting high-order Taylor methods for astrodynamics and
celestial mechanics, MNRAS 504 (2021) 2614.
"""

from __future__ import annotations

import contextlib
import math
import threading

import numba as nb
import numpy as np

from . import _heyoka_step as _hs
from . import _quadrature as _q
from .integrate import MAX_STEPS, NOT_FINITE, SUCCESS
from .model import _energy_batch

__all__ = ["integrate_ld_fast", "quadrature", "resolution", "taylor_order", "reference_ld", "convergence_table", "BATCH", "N_NODES",
           "N_JACOBI", "PANEL_STEPS", "RESOLUTION"]

#: Trajectories per heyoka batch integrator (SIMD lanes; 4 doubles fill an AVX2 register).
BATCH = 4
#: Gauss--Legendre nodes per quadrature panel (at the default tolerance; see :data:`RESOLUTION`).
N_NODES = 6
#: Nodes of the Gauss--Jacobi rules on the pieces of a careful panel (likewise).
N_JACOBI = 8
#: Panel width in mean Taylor steps, estimated on the first ``PILOT_TIME`` time units (likewise).
PANEL_STEPS = 4.0
#: The quadrature's resolution by Taylor order: rows ``(max_order, panel_steps, n_nodes, n_jacobi)``;
#: the first row with ``order <= max_order`` applies, ``order`` being heyoka's for the tolerance,
#: ceil(1 - ln(tol) / 2): 11 for tol in [2.1e-9, 1.2e-8), 12 down to 2.8e-10, 13 down to 3.8e-11.
#: (heyoka's tolerance sets only the order; the step size follows from the Taylor coefficients,
#: so tolerances of the same order give the same trajectory.)  Chosen so that the quadrature's
#: own error stays below the integration's, on the 16 regular orbits of ``benchmarks/fast_ld.py``
#: (issue 3, session 9): the integration's error, measured with a fine quadrature, is at most
#: 1.3e-7 at order 11, 3.4e-9 at order 12, 1.3e-9 at 13, 5.9e-11 at 15; the quadrature's own error
#: (against the same trajectory with a fine quadrature) at most 3.5e-8 with panels of 4 steps and
#: 6 nodes (5.2e-8 at order 12), 4.3e-9 with 3.5 steps and 6 nodes at order 12, 2.9e-9 with 3
#: steps at order 13, 7e-11 with 2 steps and 8 nodes (``benchmarks/results/fast_ld_settings.txt``).
#: (With 4 steps and 6 nodes at every order, the LD stopped converging: 1.9e-8 at tol 1e-12.)
RESOLUTION = ((11, PANEL_STEPS, N_NODES, N_JACOBI), (12, 3.5, 6, 8), (13, 3.0, 6, 8), (10**9, 2.0, 8, 8))
_override = {}  # set by quadrature()
#: Panel counts are rounded up to a multiple of this (see :func:`_batch`).
PANEL_QUANTUM = 64
#: Time span of the pilot integration that sets the panel width.
PILOT_TIME = 10.0
#: A panel is integrated by the plain rule only if min |f_i| >= KAPPA max |f_i| on its nodes.
KAPPA = 0.5
#: Panels per call of the dense output (bounds the memory of one batch to a few MB).
PANELS_PER_CHUNK = 2048
#: Skip the quadrature (the LD comes out 0): only for benchmarks/fast_ld.py's split of the cost.
_SKIP_QUADRATURE = False

@contextlib.contextmanager
def quadrature(panel_steps=None, n_nodes=None, n_jacobi=None):
    """Temporarily fix the quadrature's resolution, whatever the tolerance (for convergence
    studies and references); the arguments left ``None`` still follow :data:`RESOLUTION`.

    >>> with quadrature(panel_steps=1.0, n_nodes=12, n_jacobi=16):   # a finer reference
    ...     ld = lagrangian_descriptor(pend, states, mode="fast", rtol=1e-15, atol=1e-15)
    """
    old = dict(_override)
    for key, value, kind in (("panel_steps", panel_steps, float), ("n_nodes", n_nodes, int),
                             ("n_jacobi", n_jacobi, int)):
        if value is not None:
            _override[key] = kind(value)
    try:
        yield
    finally:
        _override.clear()
        _override.update(old)


def resolution(tol):
    """``(panel_steps, n_nodes, n_jacobi)`` of the quadrature at tolerance ``tol``: the row of
    :data:`RESOLUTION` for heyoka's Taylor order at ``tol``, with the values fixed by
    :func:`quadrature` in its place."""
    order = taylor_order(tol)
    for max_order, panel_steps, n_nodes, n_jacobi in RESOLUTION:
        if order <= max_order:
            break
    return (float(_override.get("panel_steps", panel_steps)), int(_override.get("n_nodes", n_nodes)),
            int(_override.get("n_jacobi", n_jacobi)))


def taylor_order(tol):
    """heyoka's Taylor order at tolerance ``tol``: ceil(1 - ln(tol) / 2), heyoka's own rule
    (``tests/test_fast.py`` checks it against heyoka's integrators on both sides of the tolerances
    where the order changes)."""
    return math.ceil(-math.log(tol) / 2 + 1)


_local = threading.local()  # one integrator per (thread, tolerance); freed with its thread


def _system(hy):
    c1, s1, c2, s2, p1, p2 = hy.make_vars("c1", "s1", "c2", "s2", "p1", "p2")
    alpha, beta = hy.par[0], hy.par[1]
    x = c1 * c2 + s1 * s2  # cos(theta1 - theta2)
    s = s1 * c2 - c1 * s2  # sin(theta1 - theta2)
    ax = alpha * x
    det = beta - ax * ax
    u = (p1 - ax * p2) / det
    v = (beta * p2 - ax * p1) / det
    k = alpha * s * u * v
    return [(c1, -s1 * u), (s1, c1 * u), (c2, -s2 * v), (s2, c2 * v), (p1, -k - beta / alpha * s1), (p2, k - s2)]


def _integrator(tol):
    """This thread's heyoka batch integrator for ``tol`` (heyoka caches the compiled code per process)."""
    cache = _local.__dict__.setdefault("integrators", {})
    ta = cache.get(tol)
    if ta is None:
        try:
            import heyoka as hy
        except ImportError as exc:  # pragma: no cover - heyoka is a dependency
            raise ImportError("mode='fast' needs heyoka (pip install heyoka)") from exc
        init = np.zeros((6, BATCH))
        init[0] = init[2] = 1.0
        ta = hy.taylor_adaptive_batch(_system(hy), init, pars=np.ones((2, BATCH)) * [[1.0], [2.0]], tol=tol)
        cache[tol] = ta
    return ta


@nb.njit(cache=True, inline="always", error_model="numpy")
def _parts(c1, s1, c2, s2, p1, p2, alpha, beta):
    """The shared subexpressions of the vector field in the (cos, sin) variables:
    x = cos(dth), s = sin(dth), alpha x, 1/D, u = theta1', v = theta2', K = alpha s u v."""
    x = c1 * c2 + s1 * s2
    s = s1 * c2 - c1 * s2
    ax = alpha * x
    inv = 1.0 / (beta - ax * ax)
    u = (p1 - ax * p2) * inv
    v = (beta * p2 - ax * p1) * inv
    return x, s, ax, inv, u, v, alpha * s * u * v


@nb.njit(cache=True, inline="always", error_model="numpy")
def _field(c1, s1, c2, s2, p1, p2, alpha, beta):
    """The vector field (theta1', theta2', p1', p2') in the (cos, sin) variables."""
    _, _, _, _, u, v, k = _parts(c1, s1, c2, s2, p1, p2, alpha, beta)
    return u, v, -k - (beta / alpha) * s1, k - s2


@nb.njit(cache=True, error_model="numpy")
def _node_fields(st, g0, n_nodes, alpha, beta, scales, fv, dfv):
    """The vector field and its derivative along the flow at the nodes of one panel, for the
    first ``fv.shape[2]`` lanes.

    ``fv[i, m, j]``: f_i at node m of lane j (:func:`_field`); ``dfv[i, m, j]``: d f_i / dx there,
    x the panel coordinate (dt/dx = ``scales[j]``), from the chain rule on the form of
    :func:`_field`: with D = beta - (alpha x)^2, x = cos(dth), s = sin(dth),
    dth' = u - v, x' = -s dth', s' = x dth', D' = -2 alpha^2 x x',
    u' = (p1' - alpha (x' p2 + x p2') - u D') / D,  v' = (beta p2' - alpha (x' p1 + x p1') - v D') / D,
    k' = alpha (s' u v + s u' v + s u v'),  p1'' = -k' - (beta/alpha) cos(th1) u,  p2'' = k' - cos(th2) v.
    (Checked against finite differences of the flow in the tests.)  The lanes are the inner loop,
    the same arithmetic for each (so the same values as lane by lane).
    """
    ba = beta / alpha
    for m in range(n_nodes):
        g = g0 + m
        for j in range(fv.shape[2]):
            c1 = st[g, 0, j]
            s1 = st[g, 1, j]
            c2 = st[g, 2, j]
            s2 = st[g, 3, j]
            p1 = st[g, 4, j]
            p2 = st[g, 5, j]
            x, s, ax, inv, u, v, k = _parts(c1, s1, c2, s2, p1, p2, alpha, beta)
            q1 = -k - ba * s1
            q2 = k - s2
            fv[0, m, j] = u
            fv[1, m, j] = v
            fv[2, m, j] = q1
            fv[3, m, j] = q2
            w = u - v
            xd = -s * w
            sd = x * w
            dd = -2.0 * alpha * ax * xd
            ud = (q1 - alpha * (xd * p2 + x * q2) - u * dd) * inv
            vd = (beta * q2 - alpha * (xd * p1 + x * q1) - v * dd) * inv
            kd = alpha * (sd * u * v + s * ud * v + s * u * vd)
            scale = scales[j]
            dfv[0, m, j] = ud * scale
            dfv[1, m, j] = vd * scale
            dfv[2, m, j] = (-kd - ba * c1 * u) * scale
            dfv[3, m, j] = (kd - c2 * v) * scale


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _panels(st, k0, k1, n_panels, halves, n_nodes, xn, wn, hinv, tx, tw, p, alpha, beta, kappa, ld):
    """Add to ``ld[j]`` the LD of panels ``k0 <= k < min(k1, n_panels[j])`` of lane ``j``.

    ``st`` has shape ((k1 - k0) * n_nodes, 6, B): the states at the nodes of those panels.  Per
    panel: the field at the nodes for all lanes at once; the plain rule on each component that
    passes the test; the careful quadrature (:func:`ldpend._quadrature.careful_batch`) on all the
    others of the panel together.  Each lane's sum runs over its panels in order, then over the
    components, so its result does not depend on the other lanes.
    """
    lanes = ld.size
    fv = np.empty((4, n_nodes, lanes))
    dfv = np.empty((4, n_nodes, lanes))
    datas = np.empty((4 * lanes, 2 * n_nodes))
    ws = _q.workspace(4 * lanes, 2 * n_nodes, n_nodes, tx.shape[1])
    results = ws[-1]
    plain = np.empty((4, lanes))
    which = np.empty((4, lanes), dtype=np.int64)  # the careful call of (i, j), -1 for the plain rule
    acc = np.zeros(lanes)
    for k in range(k0, k1):
        g0 = (k - k0) * n_nodes
        _node_fields(st, g0, n_nodes, alpha, beta, halves, fv, dfv)
        nc = 0
        for j in range(lanes):
            if k >= n_panels[j]:
                continue
            for i in range(4):
                lo = np.inf
                hi = 0.0
                pos = False
                neg = False
                for m in range(n_nodes):
                    a = fv[i, m, j]
                    if a > 0.0:
                        pos = True
                    elif a < 0.0:
                        neg = True
                    a = abs(a)
                    lo = min(lo, a)
                    hi = max(hi, a)
                if (pos and neg) or lo < kappa * hi:
                    for m in range(n_nodes):
                        datas[nc, m] = fv[i, m, j]
                        datas[nc, n_nodes + m] = dfv[i, m, j]
                    which[i, j] = nc
                    nc += 1
                else:
                    sacc = 0.0
                    for m in range(n_nodes):
                        sacc += wn[m] * _q.powp(fv[i, m, j], p)
                    plain[i, j] = sacc
                    which[i, j] = -1
        if nc > 0:
            _q.careful_batch(hinv, datas, nc, xn, tx, tw, p, ws)
        for j in range(lanes):
            if k >= n_panels[j]:
                continue
            half = halves[j]
            a_j = acc[j]
            for i in range(4):
                c = which[i, j]
                a_j += half * (results[c] if c >= 0 else plain[i, j])
            acc[j] = a_j
    for j in range(lanes):
        ld[j] += acc[j]


@nb.njit(cache=True)
def _panel_grid(pilot_steps, tau, t_pilot, panel_steps, quantum):
    """Each lane's panel count (``panel_steps`` mean Taylor steps of its pilot per panel, rounded up
    to a multiple of ``quantum``), panel width and half-width."""
    n_panels = np.empty(pilot_steps.size, dtype=np.int64)
    for j in range(pilot_steps.size):
        n = math.ceil(tau * max(1.0, float(pilot_steps[j])) / (panel_steps * t_pilot) / quantum)
        n_panels[j] = max(n, 1) * quantum
    widths = tau / n_panels
    return n_panels, widths, 0.5 * widths


@nb.njit(cache=True, nogil=True)
def _grid_rows(rows, r_first, n_panels, widths, halves, xn, tau):
    """Rows ``r_first, r_first + 1, ...`` of the lanes' time grids (see :func:`_batch`) into ``rows``.

    Row 0 is 0; row R of lane j is node R - 1 of its panel grid while R < 1 + n_j * n_nodes, then
    tau, then the nodes past tau (node q of lane j: panel q // n_nodes, node q % n_nodes, at
    ``k w_j + (w_j / 2) (x_m + 1)``).
    """
    nn = xn.size
    for r in range(rows.shape[0]):
        big_r = r_first + r
        for j in range(rows.shape[1]):
            tau_row = 1 + n_panels[j] * nn
            if big_r == 0:
                rows[r, j] = 0.0
                continue
            if big_r == tau_row:
                rows[r, j] = tau
                continue
            q = big_r - 1 if big_r < tau_row else big_r - 2
            k = q // nn
            rows[r, j] = k * widths[j] + halves[j] * (xn[q - k * nn] + 1.0)


@nb.njit(cache=True, nogil=True)
def _run_batch(step_f, d_out_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, panels_per_chunk,
               max_steps, xn, wn, hinv, tx, tw, p, alpha, beta, kappa, with_quadrature, n_active):
    """:func:`_batch` for heyoka's compiled step (:mod:`ldpend._heyoka_step`): pilot, grids, steps,
    dense output and quadrature in one kernel, with the same arithmetic in the same order as the
    Python path around heyoka's own loop (so bitwise the same LD, state, status and steps).
    ``with_quadrature=False`` skips the quadrature (for the benchmark's split of the cost).  Only
    the first ``n_active`` lanes get a quadrature (the others pad the batch: their LD stays 0)."""
    dim, lanes = y0.shape
    nn = xn.size
    state = y0.copy()
    thi = np.zeros(lanes)
    tlo = np.zeros(lanes)
    last_h = np.zeros(lanes)
    tc = np.zeros((dim, order + 1, lanes))
    status = np.zeros(lanes, dtype=np.int64)
    pilot = np.zeros(lanes, dtype=np.int64)
    _hs.propagate_until(step_f, np.full(lanes, t_pilot), state, pars, thi, tlo, last_h, tc, max_steps,
                        status, pilot)
    n_panels, widths, halves = _panel_grid(pilot, tau, t_pilot, panel_steps, quantum)
    n_max = n_panels.max()
    n_rows = 1 + n_max * nn + 1
    state[:] = y0
    thi[:] = 0.0
    tlo[:] = 0.0
    last_h[:] = 0.0
    status[:] = _hs.OK
    steps = np.zeros(lanes, dtype=np.int64)
    ld = np.zeros(lanes)
    final = np.full((dim, lanes), np.nan)
    size = min(n_rows, panels_per_chunk * nn + 2)
    grid = np.empty((size, lanes))
    out = np.empty((size, dim, lanes))
    for k0 in range(0, n_max, panels_per_chunk):
        k1 = min(n_max, k0 + panels_per_chunk)
        r0 = 1 + k0 * nn
        r1 = 1 + k1 * nn if k1 < n_max else n_rows
        g = grid[:r1 - r0 + 1]
        _grid_rows(g, r0 - 1, n_panels, widths, halves, xn, tau)
        _hs.propagate_grid(step_f, d_out_f, g, state, pars, thi, tlo, last_h, tc, out, max_steps, status, steps)
        failed = 0
        for j in range(lanes):
            failed += status[j] != _hs.OK
        if failed == lanes:
            break
        if with_quadrature:
            _panels(out[1:r1 - r0 + 1], k0, k1, n_panels, halves, nn, xn, wn, hinv, tx, tw, p, alpha, beta, kappa,
                    ld[:n_active])
        for j in range(lanes):
            tau_row = 1 + n_panels[j] * nn
            if r0 <= tau_row < r1:
                for v in range(dim):
                    final[v, j] = out[tau_row - r0 + 1, v, j]
    return ld, final, status, steps


#: ldpend._heyoka_step's lane status codes as ldpend.integrate's.
_HS_STATUS = np.array([SUCCESS, MAX_STEPS, NOT_FINITE], dtype=np.int64)


def _outcome_status(hy, res):
    out = np.empty(len(res), dtype=np.int64)
    for j, r in enumerate(res):
        o = r[0]
        if o == hy.taylor_outcome.time_limit or o == hy.taylor_outcome.success:
            out[j] = SUCCESS
        elif o == hy.taylor_outcome.step_limit:
            out[j] = MAX_STEPS
        else:
            out[j] = NOT_FINITE
    return out


def _batch(pend, block, tau, p, tol, max_steps, rules, n_active=BATCH):
    """LD, final state, status and steps of one batch of ``BATCH`` states (runs in a worker thread);
    the lanes from ``n_active`` on only pad the batch (no quadrature: their LD comes out 0).

    Each lane has its own panel width, ``tau / n_j`` with ``n_j`` panels set by its own pilot
    (rounded up to a multiple of ``PANEL_QUANTUM``, so that nearby initial conditions, such as a
    point and its neighbours, share the panel grid and their quadrature errors cancel in the
    indicators).  A lane's result never depends on the other lanes: the rows of lanes with
    fewer panels continue past tau (that work is discarded).
    """
    import heyoka as hy

    xn, wn, hinv, tx, tw, panel_steps = rules
    nn = xn.size
    ta = _integrator(tol)
    y0 = np.empty((6, BATCH))
    y0[0] = np.cos(block[:, 0])
    y0[1] = np.sin(block[:, 0])
    y0[2] = np.cos(block[:, 1])
    y0[3] = np.sin(block[:, 1])
    y0[4] = block[:, 2]
    y0[5] = block[:, 3]
    compiled = _hs.compiled_functions(ta)
    if compiled is not None:
        # heyoka's compiled step and dense output driven by numba (ldpend._heyoka_step), the whole
        # batch in one kernel: bitwise the same as the loop below around ta.propagate_grid.
        pars = np.empty((2, BATCH))
        pars[0] = pend.alpha
        pars[1] = pend.beta
        ld, final, lane_status, steps = _run_batch(
            compiled[0], compiled[1], y0, pars, ta.order, float(tau), min(tau, PILOT_TIME), panel_steps,
            PANEL_QUANTUM, PANELS_PER_CHUNK, max_steps, xn, wn, hinv, tx, tw, p, pend.alpha, pend.beta, KAPPA,
            not _SKIP_QUADRATURE, n_active)
        return ld, final, _HS_STATUS[lane_status], steps
    ta.pars[0] = pend.alpha
    ta.pars[1] = pend.beta
    # Pilot: each lane's mean step length on [0, PILOT_TIME] sets its panel width.
    t_pilot = min(tau, PILOT_TIME)
    ta.set_time(np.zeros(BATCH))
    ta.state[:] = y0
    ta.propagate_until(t_pilot, max_steps=max_steps)
    pilot_steps = np.array([r[3] for r in ta.propagate_res], dtype=np.int64)
    n_panels, widths, halves = _panel_grid(pilot_steps, float(tau), float(t_pilot), panel_steps, PANEL_QUANTUM)
    n_max = int(n_panels.max())
    # Row layout of lane j: [0], the nodes of panels 0..n_j-1, tau, then nodes past tau up to n_max.
    rows = np.empty((1 + n_max * nn + 1, BATCH))
    _grid_rows(rows, 0, n_panels, widths, halves, xn, float(tau))
    tau_row = 1 + n_panels * nn
    ta.set_time(np.zeros(BATCH))
    ta.state[:] = y0
    status = np.zeros(BATCH, dtype=np.int64)
    steps = np.zeros(BATCH, dtype=np.int64)
    ld = np.zeros(BATCH)
    final = np.full((6, BATCH), np.nan)
    for k0 in range(0, n_max, PANELS_PER_CHUNK):
        k1 = min(n_max, k0 + PANELS_PER_CHUNK)
        r0 = 1 + k0 * nn
        r1 = 1 + k1 * nn if k1 < n_max else rows.shape[0]
        # heyoka's grid starts at the current time of each lane (that row is dropped).
        grid = np.ascontiguousarray(rows[r0 - 1:r1])
        _, out = ta.propagate_grid(grid, max_steps=max_steps)
        res = ta.propagate_res
        steps += [r[3] for r in res]
        status = np.where(status == SUCCESS, _outcome_status(hy, res), status)
        if np.all(status != SUCCESS):
            break
        out = np.ascontiguousarray(out[1:])
        if not _SKIP_QUADRATURE:
            _panels(out, k0, k1, n_panels, halves, nn, xn, wn, hinv, tx, tw, p, pend.alpha, pend.beta, KAPPA,
                    ld[:n_active])
        for lane in range(BATCH):
            if r0 <= tau_row[lane] < r1:
                final[:, lane] = out[tau_row[lane] - r0, :, lane]
    return ld, final, status, steps


def integrate_ld_fast(pend, states, tau, p, tol, max_steps=1_000_000, workers=None):
    """Fast-mode LD of each state (already validated, shape (n, 4)).

    Batches of ``BATCH`` states run in ``workers`` threads (default: numba's thread count; heyoka
    and the quadrature kernel release the GIL).  Returns ``(ld, final, stats, energy_drift)`` as
    :func:`ldpend.descriptors.integrate_ld`.
    """
    from concurrent.futures import ThreadPoolExecutor

    n = states.shape[0]
    panel_steps, n_nodes, n_jacobi = resolution(tol)
    xn, wn, _, hinv, tx, tw = _q.rules(n_nodes, n_jacobi, p)
    rules = (xn, wn, hinv, tx, tw, panel_steps)
    blocks = []
    for start in range(0, n, BATCH):
        lanes = min(BATCH, n - start)
        block = np.empty((BATCH, 4))
        block[:lanes] = states[start:start + lanes]
        block[lanes:] = states[start + lanes - 1]  # padding lanes repeat the last state
        blocks.append((block, lanes))
    if workers is None:
        workers = nb.get_num_threads()
    workers = max(1, min(int(workers), len(blocks)))
    if workers == 1:
        results = [_batch(pend, b, tau, p, tol, max_steps, rules, m) for b, m in blocks]
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(lambda bm: _batch(pend, bm[0], tau, p, tol, max_steps, rules, bm[1]), blocks))
    ld = np.concatenate([r[0] for r in results])[:n]
    yf = np.concatenate([r[1] for r in results], axis=1)[:, :n]
    status = np.concatenate([r[2] for r in results])[:n]
    steps = np.concatenate([r[3] for r in results])[:n]
    final = np.empty((n, 4))
    final[:, 0] = np.arctan2(yf[1], yf[0])
    final[:, 1] = np.arctan2(yf[3], yf[2])
    final[:, 2] = yf[4]
    final[:, 3] = yf[5]
    stats = np.zeros((n, 4), dtype=np.int64)
    stats[:, 0] = status
    stats[:, 1] = steps
    stats[:, 2] = steps
    drift = _energy_batch(np.ascontiguousarray(final), pend.alpha, pend.beta) - _energy_batch(
        np.ascontiguousarray(states), pend.alpha, pend.beta)
    bad = status != SUCCESS
    ld[bad] = np.nan
    final[bad] = np.nan
    drift[bad] = np.nan
    return ld, final, stats, drift


#: The resolution of the converged reference (:func:`reference_ld`).
REFERENCE_QUADRATURE = dict(panel_steps=1.0, n_nodes=12, n_jacobi=16)
#: Its tolerance.
REFERENCE_TOL = 1e-15


def reference_ld(pend, states, tau=700.0, p=0.5):
    """Converged LDs: the fast mode at tol 1e-15 with a fine quadrature (:data:`REFERENCE_QUADRATURE`).

    How we know it converged: a second reference (tol 1e-14, panels of two steps, 8 nodes) agrees
    with it to 5.4e-11 or better on the 16 regular orbits of ``benchmarks/fast_ld.py``, and the
    paper's mode at rtol 1e-13 (another integrator, another quadrature) to 1e-7
    (``benchmarks/results/fast_ld_accuracy.txt``).  Chaotic orbits
    have no converged LD at tau = 700 (their LD changes by ~1 % with any change of method).
    """
    from .descriptors import lagrangian_descriptor

    with quadrature(**REFERENCE_QUADRATURE):
        return lagrangian_descriptor(pend, states, tau=tau, p=p, mode="fast", rtol=REFERENCE_TOL, atol=REFERENCE_TOL)


def convergence_table(pend, states, rtols=(1e-8, 1e-10, 1e-12), tau=700.0, p=0.5):
    """LD of each state by both modes at each tolerance, and its relative error from :func:`reference_ld`.

    Returns a DataFrame with columns ``state, mode, rtol, LD, rel_error``.
    """
    import pandas as pd

    from .descriptors import lagrangian_descriptor

    states = np.atleast_2d(np.asarray(states, dtype=float))
    ref = reference_ld(pend, states, tau=tau, p=p)
    rows = []
    for mode in ("paper", "fast"):
        for rtol in rtols:
            ld = lagrangian_descriptor(pend, states, tau=tau, p=p, mode=mode, rtol=rtol, atol=rtol)
            for i in range(states.shape[0]):
                rows.append({"state": i, "mode": mode, "rtol": rtol, "LD": ld[i], "rel_error": abs(ld[i] / ref[i] - 1)})
    for i in range(states.shape[0]):
        rows.append({"state": i, "mode": "reference", "rtol": REFERENCE_TOL, "LD": ref[i], "rel_error": 0.0})
    return pd.DataFrame(rows)
