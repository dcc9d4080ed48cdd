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
   The step control sees only the flow, never the LD.  The momenta are integrated divided by a
   power of two per trajectory, the largest not above their peak on ``[0, 10]``
   (:func:`_momentum_scale`), so that heyoka's error control, relative above a state norm of 1,
   does not loosen on :math:`\cos\theta_i, \sin\theta_i` where the momenta are large
   (:func:`momentum_scaling` turns it off).
2. **The integrand is sampled exactly**: the time axis is cut into base panels of ``panel_steps``
   mean Taylor steps (estimated on ``[0, 10]``), and a base panel where the steps are shorter
   (the orbit's fast phases) is cut into equal sub-panels that hold at most :data:`SPLIT` times
   as many steps (counted once the integration has passed the base panel: the Taylor
   coefficients of the steps of a lane's open base panel are kept).  The state at the
   ``n_nodes`` Gauss--Legendre nodes of every panel comes from the Taylor polynomial of the step
   that holds the node; the vector field is evaluated there.  The resolution follows the
   tolerance (:data:`RESOLUTION`, :func:`resolution`), so that the quadrature's error stays below
   the integration's.  The steps are heyoka's own compiled function, called from the numba
   kernel (:mod:`ldpend._heyoka_step`, :func:`_run_batch`: bitwise heyoka's steps; heyoka's own
   ``step`` behind a C callback is the fallback).
3. **The cusps are integrated, not stepped over**: :mod:`ldpend._quadrature` uses Gauss--Legendre
   where :math:`|f_i|^p` is analytic on the panel (on the node values where :math:`|f_i|` varies
   little, :data:`KAPPA`; with twice the nodes on the Hermite interpolant of the node values and
   derivatives where it varies more without coming near zero, :data:`KAPPA_HERMITE`) and, on
   panels where :math:`f_i` vanishes or nearly does, locates its zeros (and the minima where it
   nearly vanishes) on the interpolating polynomial and integrates the pieces with Gauss--Jacobi
   rules that carry the :math:`|t - t_0|^p` cusp (any :math:`0 < p \le 1`).
4. **Four at a time**: at the default resolution the fields at the nodes, the choice of rule, the
   plain and Hermite rules (four lanes per register) and the careful quadrature's coefficients,
   scans and Gauss--Jacobi pieces (four components or pieces per register) run as LLVM IR
   written for SIMD (:mod:`ldpend._simd`, issue 3's session 18), the same values bit for bit as
   numba's code, which :func:`simd` switches back to.  Each path is a kernel of its own
   (:func:`_kernel_for`: :func:`_run_batch_simd`, :func:`_run_batch_6_8`, :func:`_run_batch`),
   compiled on its first use: with one kernel holding both, a first fast-mode call compiled for
   197 s instead of 67 (``benchmarks/first_use.py``, issue 3, sessions 18 and 19).

The mode's tolerance is ``tol = min(rtol, atol)``, a target for the LD's relative error.
heyoka's tolerance is a single number (absolute below a state norm of 1, relative above it)
that sets only its Taylor order, ceil(1 - ln(tol) / 2) (the step sizes follow from the Taylor
coefficients, so all tolerances of one order give the same trajectory).  At heyoka's own order
for ``tol`` the LD of a regular orbit comes out several times less accurate than ``tol`` (order
11 at 1e-8: within 1.4e-7 of converged on the benchmark's 16 regular orbits until issue 3's
session 13, 3.1e-8 with its momentum scaling), so this mode integrates one order higher: at heyoka
tolerance ``tol * exp(-2)`` (:func:`heyoka_tolerance`, :func:`taylor_order`; order 12 at 1e-8,
where those 16 LDs come within 5.3e-9, 4.9e-9 with the scaling, 2.4e-9 with session 14's
:data:`KAPPA`; issue 3, session 11).  The integration statistics report Taylor steps in place of
right-hand-side evaluations (``nfev``: steps, ``naccept``: steps, ``nreject``: 0; a Taylor step
is never rejected).  Accuracy and cost against the paper's mode, SciPy and a converged reference:
``benchmarks/fast_ld.py``.

Reference: F. Biscani and D. Izzo, Revisiting high-order Taylor methods for astrodynamics and
celestial mechanics, MNRAS 504 (2021) 2614.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import threading

import numba as nb
import numpy as np

from . import _heyoka_step as _hs
from . import _quadrature as _q
from . import _simd
from .integrate import MAX_STEPS, NOT_FINITE, SUCCESS
from .model import _energy_batch

__all__ = ["integrate_ld_fast", "quadrature", "momentum_scaling", "simd", "resolution", "taylor_order",
           "heyoka_tolerance", "reference_ld", "convergence_table", "BATCH", "N_NODES", "N_JACOBI", "PANEL_STEPS",
           "RESOLUTION"]

#: Trajectories per heyoka batch integrator (SIMD lanes; 4 doubles fill an AVX2 register).
BATCH = 4
#: Gauss--Legendre nodes per quadrature panel (at the default tolerance; see :data:`RESOLUTION`).
N_NODES = 6
#: Nodes of the Gauss--Jacobi rules on the pieces of a careful panel (likewise).
N_JACOBI = 8
#: Base panel width in mean Taylor steps, estimated on the first ``PILOT_TIME`` time units
#: (likewise; a base panel with more steps than ``SPLIT * PANEL_STEPS`` is cut up, see :data:`SPLIT`).
PANEL_STEPS = 4.0
#: The quadrature's resolution by Taylor order: rows ``(max_order, panel_steps, n_nodes, n_jacobi)``;
#: the first row with ``order <= max_order`` applies, ``order`` being the mode's at the tolerance
#: (:func:`taylor_order`): 11 for tol in [1.6e-8, 8.9e-8), 12 (the default, 1e-8) down to 2.1e-9,
#: 13 down to 2.8e-10.  Chosen, as the cheapest rows that keep the quadrature's own error below
#: the integration's, on the 32 regular orbits of ``benchmarks/fast_ld.py`` (its POINTS and
#: HOLDOUT; base panels cut by :data:`SPLIT`): ``benchmarks/results/fast_ld_settings.txt``.
#: (Session 9 chose 4 steps at order 11 on POINTS alone, without the cut; HOLDOUT then showed
#: quadrature errors of 8e-7.  Order 12 had panels of 3.5 steps until session 11, when it became
#: the default: 4 steps met the rule there too, and cost 5 % less.)  Issue 3's session 13
#: scaled the momenta (:func:`_momentum_scale`), which cut the integration's own error at order
#: 12 from 2.1e-8 to 1.8e-9 on those orbits; session 14's plain/careful switch (:data:`KAPPA`)
#: cut the quadrature's with 4 steps from 8.6e-9 to 2.5e-9: at 1e-8 the quadrature's error is
#: still a little the larger and the total within 2.9e-9 on all 32, where 3.5 steps (quadrature
#: 6.8e-10) would cost 4 % more.  Order 13 had panels of 3 steps until session 14; since then 3.5
#: steps keep its quadrature's error (6.0e-10) below the integration's (1.5e-9) for 5 % less time.
RESOLUTION = ((11, 5.0, 6, 8), (12, PANEL_STEPS, N_NODES, N_JACOBI), (13, 3.5, 6, 8), (10**9, 2.0, 8, 8))
_override = {}  # set by quadrature()
_scaling = {"enabled": True}  # set by momentum_scaling()
_simd_switch = {"enabled": True}  # set by simd()
#: Panel counts are rounded up to a multiple of this (see :func:`_batch`).
PANEL_QUANTUM = 64
#: Time span of the pilot integration that sets the panel width.
PILOT_TIME = 10.0
#: A panel is integrated by the plain rule only if min |f_i| >= KAPPA max |f_i| on its nodes
#: (otherwise by the Hermite rule, :data:`KAPPA_HERMITE`, or the careful quadrature,
#: :func:`ldpend._quadrature.careful_batch`).  0.5 until
#: issue 3's session 14: the plain rule's error on a panel near the threshold does not cancel
#: between a point and its neighbours 1e-4 away, which fall on different sides of it, and R and S
#: (differences between neighbours' LDs) of some regular orbits came out beyond a factor 2 of
#: converged (2 of the 196 SALI-regular orbits of ``benchmarks/fast_ld.py --part classification``'s
#: four ``REGULAR_LEVELS``, its ``kappa_0.5`` column: R 2.34 and 3.43).  With 0.7 all 196 come
#: within 1.17, the LD of the benchmark's 32 regular orbits within 2.9e-9 of converged instead of
#: 8.1e-9 (``--part settings``), for 6.2-6.9 % more time (``--part cost``, its ``fast_kappa0.5``
#: column; since session 16 most components below 0.7 take the Hermite rule, and 0.5 would save
#: only 2 %, with R still beyond 2 on those two orbits; all 196 within 1.2 with 0.7).
KAPPA = 0.7
#: A component that fails the plain rule's test but keeps its sign on the nodes with
#: min |f_i| >= KAPPA_HERMITE max |f_i| is integrated by the Gauss--Legendre rule of 2 ``n_nodes``
#: points on its Hermite interpolant (:func:`_hermite_rule`, :func:`ldpend._quadrature.hermite_gauss`:
#: no search for zeros or near-zero minima); below it, by the careful quadrature, as all of them
#: were until issue 3's session 16.  Chosen on exact trajectories (``benchmarks/fast_ld.py --part
#: rules``: 44 trajectories integrated by heyoka at tolerance 1e-16, cut into the fast mode's panels
#: at rtol 1e-8, each component's integral by each rule against a composite Gauss--Legendre
#: reference): on the 32 regular ones, the Hermite rule on the components with a ratio in
#: [0.3, KAPPA) moves the LDs by at most 5.1e-11 from the careful quadrature's (the band's own error
#: against the reference: 1.5e-9 with either), where the plain rule would move them by up to
#: 7.8e-8; with 0.2, 9.1e-10.  They are a quarter of all components, and the fast mode takes
#: 5 % less time (``--part cost``, its ``fast_careful`` column: 0.945; ``--part budget``: 97 ns each by
#: numba's code, where the careful quadrature takes 231-493 ns per component by numba's code and
#: 94-256 as the SIMD kernel does it, by kind of component).
KAPPA_HERMITE = 0.3
#: Skip the quadrature (the LD comes out 0): only for benchmarks/fast_ld.py's split of the cost.
_SKIP_QUADRATURE = False
#: False: ignore ``pilot_of`` (every state on its own pilot): only for benchmarks/fast_ld.py's comparison.
_SHARED_PILOTS = True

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


@contextlib.contextmanager
def simd(enabled):
    """Temporarily turn the quadrature's SIMD functions (:mod:`ldpend._simd`) on or off (on by
    default, where they exist: 6 nodes, 8-node Jacobi rules and ``p = 1/2``; the kernel is then
    :func:`_run_batch_simd`).  Off, the kernel (:func:`_run_batch_6_8`) computes the fields at the
    nodes, the plain and Hermite rules, and the careful quadrature's coefficients and pieces one
    lane, component or piece at a time in numba, as it did until issue 3's session 18; the LDs are
    the same bit for bit either way
    (``tests/test_simd.py``), only the time differs (for the benchmark's comparison).

    >>> with simd(False):
    ...     ld = lagrangian_descriptor(pend, states, mode="fast")
    """
    old = _simd_switch["enabled"]
    _simd_switch["enabled"] = bool(enabled)
    try:
        yield
    finally:
        _simd_switch["enabled"] = old


@contextlib.contextmanager
def momentum_scaling(enabled):
    """Temporarily turn the momentum scaling (:func:`_momentum_scale`) on or off (it is on by
    default); off, every lane integrates the momenta themselves (``P = 1``), as the fast mode did
    until issue 3's session 13 (for the benchmark's comparison of the two).

    >>> with momentum_scaling(False):
    ...     ld = lagrangian_descriptor(pend, states, mode="fast")
    """
    old = _scaling["enabled"]
    _scaling["enabled"] = bool(enabled)
    try:
        yield
    finally:
        _scaling["enabled"] = old


def resolution(tol):
    """``(panel_steps, n_nodes, n_jacobi)`` of the quadrature at tolerance ``tol``: the row of
    :data:`RESOLUTION` for the Taylor order at ``tol`` (:func:`taylor_order`), with the values fixed by
    :func:`quadrature` in its place."""
    order = taylor_order(tol)
    for max_order, panel_steps, n_nodes, n_jacobi in RESOLUTION:
        if order <= max_order:
            break
    return (float(_override.get("panel_steps", panel_steps)), int(_override.get("n_nodes", n_nodes)),
            int(_override.get("n_jacobi", n_jacobi)))


def heyoka_tolerance(tol):
    """heyoka's tolerance in the fast mode at tolerance ``tol = min(rtol, atol)``: ``tol * exp(-2)``,
    so that heyoka's order is one more than its own rule gives at ``tol`` (see the module docstring)."""
    return tol * math.exp(-2.0)


def taylor_order(tol):
    """The fast mode's Taylor order at tolerance ``tol``: heyoka's own rule, ceil(1 - ln(t) / 2),
    at its tolerance ``t = heyoka_tolerance(tol)``; one more than heyoka's order at ``tol`` itself
    (``tests/test_fast.py`` checks it against heyoka's integrators on both sides of the
    tolerances where the order changes)."""
    return math.ceil(-math.log(heyoka_tolerance(tol)) / 2 + 1)


_local = threading.local()  # one integrator per (thread, tolerance); freed with its thread


def _system(hy):
    """The flow in heyoka's variables ``(cos θ1, sin θ1, cos θ2, sin θ2, q1, q2)``, ``q = p / P``:
    parameters ``(alpha, beta, P)``, ``P`` the lane's momentum scale (:func:`_momentum_scale`)."""
    c1, s1, c2, s2, q1, q2 = hy.make_vars("c1", "s1", "c2", "s2", "p1", "p2")
    alpha, beta, scale = hy.par[0], hy.par[1], hy.par[2]
    x = c1 * c2 + s1 * s2  # cos(theta1 - theta2)
    s = s1 * c2 - c1 * s2  # sin(theta1 - theta2)
    ax = alpha * x
    det = beta - ax * ax
    u = scale * (q1 - ax * q2) / det  # dtheta1/dt
    v = scale * (beta * q2 - ax * q1) / det  # dtheta2/dt
    k = alpha * s * u * v
    return [(c1, -s1 * u), (s1, c1 * u), (c2, -s2 * v), (s2, c2 * v), (q1, (-k - beta / alpha * s1) / scale),
            (q2, (k - s2) / scale)]


def _integrator(tol):
    """This thread's heyoka batch integrator at heyoka tolerance ``tol`` (heyoka caches the compiled
    code per process)."""
    cache = _local.__dict__.setdefault("integrators", {})
    ta = cache.get(tol)
    if ta is None:
        try:
            import heyoka as hy
        except ImportError as exc:  # pragma: no cover - heyoka is a dependency
            raise ImportError("mode='fast' needs heyoka (pip install heyoka)") from exc
        init = np.zeros((6, BATCH))
        init[0] = init[2] = 1.0
        ta = hy.taylor_adaptive_batch(_system(hy), init, pars=np.ones((3, BATCH)) * [[1.0], [2.0], [1.0]],
                                     tol=tol)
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


@nb.njit(cache=True, inline="always", error_model="numpy")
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


@nb.njit(cache=True, inline="always", error_model="numpy")
def _hermite_rule(fv, dfv, i, j, n_nodes, hx, hw, p, hv):
    """The integral over [-1, 1] of |P|^p, P the Hermite interpolant of component ``i`` of lane ``j``
    (values ``fv[i, :, j]``, derivatives ``dfv[i, :, j]``, :func:`_node_fields`), by the Gauss rule of
    :func:`ldpend._quadrature.hermite_gauss` ``(hx, hw)``: ``sum_m hw[m] |sum_q data[q] hx[q, m]|^p``,
    P's values at its ``2 n_nodes`` points gathered in ``hv``."""
    nh = 2 * n_nodes
    for m in range(nh):
        hv[m] = 0.0
    for q in range(n_nodes):
        a = fv[i, q, j]
        b = dfv[i, q, j]
        for m in range(nh):
            hv[m] = _q.fma(hx[q, m], a, hv[m])
        for m in range(nh):
            hv[m] = _q.fma(hx[n_nodes + q, m], b, hv[m])
    total = 0.0
    for m in range(nh):
        total = _q.fma(hw[m], _q.powp(hv[m], p), total)
    return total


@nb.njit(cache=True)
def _panel_grid(pilot_steps, tau, t_pilot, panel_steps, quantum):
    """Each lane's base panel count (``panel_steps`` mean Taylor steps of its pilot per panel,
    rounded up to a multiple of ``quantum``) and width."""
    n_panels = np.empty(pilot_steps.size, dtype=np.int64)
    for j in range(pilot_steps.size):
        n = math.ceil(tau * max(1.0, float(pilot_steps[j])) / (panel_steps * t_pilot) / quantum)
        n_panels[j] = max(n, 1) * quantum
    return n_panels, tau / n_panels


# --- adaptive panels: the steps of each base panel decide how finely it is cut -------------------

#: A base panel is cut into ``m`` equal sub-panels, ``m`` the smallest integer for which each holds
#: at most ``SPLIT * panel_steps`` of the lane's Taylor steps (counted over the base panel,
#: fractionally: a step half inside counts one half), and at most ``M_MAX``.  Without it, an orbit
#: whose Taylor step varies 14-fold along it (alpha = 2, sigma = 1/4) misses its converged LD by more
#: than 1e-7 at tol 1e-8 and 2e-9, panels of a few *mean* steps holding many more in its fast phases
#: (``tests/test_fast.py::test_panels_follow_the_step_size``; ``benchmarks/fast_ld.py --part holdout``).
SPLIT = 1.5
M_MAX = 64
#: Sub-panels queued per lane before the quadrature runs (rows of one :func:`_panels` call).
_QROWS = 64
#: Panels whose careful components go to one call of the careful quadrature (:func:`_panels_sized`):
#: its results do not depend on which components it is given together, so the LDs do not depend on
#: this.  Fewer, fuller calls: with the ring's slots found by a mask, 0.93 of the fast mode's time
#: with one call per panel, the same LDs bit for bit (issue 3, session 22,
#: ``benchmarks/compare_revisions.py``; 4, 16 and 64 panels: 0.96, 0.93, 0.97 of session 21's time
#: in one noisier run of whole rounds, before the mask).
CAREFUL_PANELS = 16


@nb.njit(cache=True, error_model="numpy")
def _panels(st, k0, k1, n_panels, halves, n_nodes, n_jacobi, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam,
            ld, work, simd_f):
    """:func:`_panels_sized` for any resolution (``n_nodes = xn.size``, ``n_jacobi = tx.shape[1]``), in
    numba's code (``simd_f`` not read)."""
    _panels_sized(st, k0, k1, n_panels, halves, n_nodes, n_jacobi, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa,
                  lam, ld, work, simd_f, _rules_numba, _careful_numba)


@nb.njit(cache=True, error_model="numpy")
def _panels_6_8(st, k0, k1, n_panels, halves, n_nodes, n_jacobi, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa,
                lam, ld, work, simd_f):
    """:func:`_panels_sized` for 6 nodes and 8-node Jacobi rules (the default resolution up to Taylor
    order 13), compiled with the sizes as constants: the quadrature takes 13 % less time than in
    :func:`_panels` on the benchmark's points on session 11's machine, 9 % on session 12's
    (``benchmarks/fast_ld.py --part cost``, its ``fast_generic`` column), bit for bit the same
    (issue 3, session 11;
    ``tests/test_heyoka_step.py`` checks the equality); its compilation is dearer (a first
    fast-mode call compiles in 71 s instead of 53).  ``n_nodes`` and ``n_jacobi`` must be 6 and 8.  In
    numba's code (``simd_f`` not read; :func:`_panels_simd` has the SIMD parts)."""
    _panels_sized(st, k0, k1, n_panels, halves, 6, 8, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, ld,
                  work, simd_f, _rules_numba, _careful_numba)


@nb.njit(cache=True, error_model="numpy")
def _panels_simd(st, k0, k1, n_panels, halves, n_nodes, n_jacobi, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa,
                 lam, ld, work, simd_f):
    """:func:`_panels_6_8` with the SIMD parts of :mod:`ldpend._simd` (``simd_f``: all three addresses,
    none 0, :func:`_simd_functions`): the same values bit for bit.  A function of its own, so that
    each compiled kernel holds one path: with one kernel holding both (session 18, branches on the
    addresses) a first fast-mode call compiled for 197 s, with this one 67 s
    (``benchmarks/first_use.py`` on issue 3's session 18 and 19 machine)."""
    _panels_sized(st, k0, k1, n_panels, halves, 6, 8, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, ld,
                  work, simd_f, _rules_simd, _careful_simd)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _rules_numba(st, k, k0, n_panels, halves, n_nodes, wn, hx, hw, p, alpha, beta, kappa, lam, fv, dfv, plain, kinds,
                 hv, params, simd_f, g):
    """Panel ``k`` of :func:`_panels_sized` in numba's code: the fields and derivatives at its nodes
    (:func:`_node_fields`), and for each component of each lane with ``k < n_panels[j]`` its kind
    (``kinds[g, i, j]``: 1 for the careful quadrature, 0 otherwise) and, for the others, the plain or
    the Hermite rule's integral (``plain[g, i, j]``; ``g``: the panel's slot in its group of
    ``CAREFUL_PANELS``).  (``params``, ``simd_f``: not read.)"""
    _node_fields(st, (k - k0) * n_nodes, n_nodes, alpha, beta, halves[k - k0], fv, dfv)
    for j in range(fv.shape[2]):
        if k >= n_panels[j]:
            continue
        for i in range(4):
            rule = _rule_kind(fv, i, j, n_nodes, kappa, lam)
            kinds[g, i, j] = 1.0 if rule == 2 else 0.0
            if rule == 1:
                plain[g, i, j] = _hermite_rule(fv, dfv, i, j, n_nodes, hx, hw, p, hv)
            elif rule == 0:
                sacc = 0.0
                for m in range(n_nodes):
                    sacc += wn[m] * _q.powp(fv[i, m, j], p)
                plain[g, i, j] = sacc


@nb.njit(cache=True, inline="always", error_model="numpy")
def _rule_kind(fv, i, j, n_nodes, kappa, lam):
    """The rule of component ``i`` of lane ``j`` on a panel (``fv``: the field at its nodes,
    :func:`_node_fields`): 2 the careful quadrature (a sign change among the nodes, or min|f| <
    ``lam`` max|f|), else 1 the Hermite rule if min|f| < ``kappa`` max|f|, else 0 the plain rule
    (:func:`_rules_numba`; ``ldpend._simd.panel_rules`` makes the same choice)."""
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
    if (pos and neg) or lo < lam * hi:
        return 2
    return 1 if lo < kappa * hi else 0


@nb.njit(cache=True, inline="always", error_model="numpy")
def _rules_simd(st, k, k0, n_panels, halves, n_nodes, wn, hx, hw, p, alpha, beta, kappa, lam, fv, dfv, plain, kinds,
                hv, params, simd_f, g):
    """:func:`_rules_numba` by :func:`ldpend._simd.panel_rules`' function ``simd_f[0]``, all lanes at
    once (``params``: its parameter block, set by :func:`_panels_sized`), the same values bit for
    bit (the careful components' kinds nonzero, not 1)."""
    lanes = fv.shape[2]
    row = 6 * lanes * n_nodes  # elements per panel of st
    slot = 8 * 4 * lanes * g  # bytes to slot g of plain and kinds
    _hs._call7(simd_f[0], st.ctypes.data + 8 * row * (k - k0), halves.ctypes.data + 8 * lanes * (k - k0),
               plain.ctypes.data + slot, kinds.ctypes.data + slot, fv.ctypes.data, dfv.ctypes.data, params.ctypes.data)


@nb.njit(cache=True, error_model="numpy")
def _careful_numba(hinv, datas, nc, xn, tx, tw, p, ws, n_nodes, n_jacobi, datas_t, params_c, simd_f):
    """The careful quadrature of ``datas[:nc]`` (:func:`ldpend._quadrature.careful_sized`), results in
    ``ws[-1][:nc]``.  (``datas_t``, ``params_c``, ``simd_f``: not read.)  Not inlined, as
    :func:`_careful_simd`; compiled for literal sizes where the caller passes them (:func:`_panels_6_8`)."""
    _q.careful_sized(hinv, datas, nc, xn, tx, tw, p, ws, n_nodes, 2 * n_nodes, n_jacobi)


@nb.njit(cache=True, error_model="numpy")
def _careful_simd(hinv, datas, nc, xn, tx, tw, p, ws, n_nodes, n_jacobi, datas_t, params_c, simd_f):
    """:func:`_careful_numba` for 6 nodes and 8-node Jacobi rules (constants here; ``n_nodes``,
    ``n_jacobi`` not read) with its first stages by :func:`ldpend._simd.careful_start`'s function
    ``simd_f[1]`` (on ``datas`` transposed into ``datas_t``; ``params_c``: its parameter block) and
    its pieces by :func:`ldpend._simd.jacobi_pieces`' ``simd_f[2]``
    (:func:`ldpend._quadrature.careful_given`): the same values bit for bit.

    Not inlined: inlined into :func:`_panels_simd`, the first fast-mode call compiled for 142 s
    instead of 64, most of it numba's inlining pass (issue 3, session 19, numba's pipeline timings,
    a one-off measurement); a call per group of :data:`CAREFUL_PANELS` panels instead (:func:`_panels_sized`
    passes ``nc`` as an int64, not the literal 0 it starts from, or numba compiles it twice)."""
    for c in range(nc):
        for m in range(12):
            datas_t[m, c] = datas[c, m]
    params_c[0] = nc
    params_c[1] = datas_t.shape[1]
    params_c[2] = ws[1].shape[1]
    _hs._call4(simd_f[1], datas_t.ctypes.data, ws[0].ctypes.data, ws[1].ctypes.data, params_c.ctypes.data)
    _q.careful_given(hinv, datas, nc, xn, tx, tw, p, ws, 6, 12, 8, simd_f[2])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _panels_sized(st, k0, k1, n_panels, halves, n_nodes, n_jacobi, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa,
                  lam, ld, work, simd_f, rules_f, careful_f):
    """Add to ``ld[j]`` the LD of panels ``k0 <= k < min(k1, n_panels[j])`` of column ``j`` (``work``:
    :func:`_panel_work`; ``n_nodes``, ``n_jacobi``: the sizes of ``xn`` and of the rules ``tx``).

    ``st`` has shape ((k1 - k0) * n_nodes, 6, columns): the states at the nodes of those panels
    (``halves[k - k0, j]``: the half-width of panel k of column j).  Per panel: the field at the
    nodes for all columns at once; on each component that keeps its sign on the nodes, the plain
    rule if min |f_i| >= ``kappa`` max |f_i| there, else the Gauss rule of ``hw`` (``2 n_nodes``
    points) on its Hermite interpolant (values at those points ``data @ hx``,
    :func:`ldpend._quadrature.hermite_gauss`) if min |f_i| >= ``lam`` max |f_i|; the careful
    quadrature (:func:`ldpend._quadrature.careful_batch`) on all the others of
    :data:`CAREFUL_PANELS` panels together (one call: each integral depends on its own component
    only).  Each column's panels are added to ``ld[j]`` one at a time, in order, each as the sum
    over its components, so its result depends neither on the other columns nor on how its panels
    are split between calls or grouped for the careful quadrature.

    ``rules_f``, ``careful_f``: how, functions passed at compile time (a function argument of this
    inlined body is resolved where it is compiled, so each kernel holds one path; numba's dead
    branch pruning does not see through an inlined function's constant arguments, and with flags
    each kernel held both): :func:`_rules_numba` (inlined) and :func:`_careful_numba` (called),
    numba's code (``simd_f`` not read), or :func:`_rules_simd` and :func:`_careful_simd`, with
    ``simd_f`` three addresses (:func:`_simd_functions`, none 0):
    ``simd_f[0]``, :func:`ldpend._simd.panel_rules`' function for these rules (``lanes`` a multiple
    of 4), which computes the fields at the nodes, the routing test and the plain and Hermite rules
    of four lanes at a time in SIMD registers; ``simd_f[1]``, :func:`ldpend._simd.careful_start`'s,
    which computes the careful quadrature's coefficients and scans (P and P' at the scan points,
    which intervals may hold an item) of four components at a time
    (:func:`ldpend._quadrature.careful_given` does the rest, with ``simd_f[2]``,
    :func:`ldpend._simd.jacobi_pieces`' function, integrating its pieces four at a time).  The same
    values bit for bit either way; the data copies, the rest of the careful quadrature and the sums
    stay here.
    """
    fv, dfv, datas, ws, plain, which, hv, kinds, params, datas_t, params_c = work
    lanes = ld.size
    results = ws[-1]
    group = plain.shape[0]  # panels per call of careful_f (CAREFUL_PANELS)
    params[0] = lanes  # the parameter block of _rules_simd
    params[1] = alpha
    params[2] = beta
    params[3] = kappa
    params[4] = lam
    for g0 in range(k0, k1, group):
        g1 = min(k1, g0 + group)
        nc = np.int64(0)  # (not the literal 0: careful_f, a call, would be compiled for it too)
        for k in range(g0, g1):
            g = k - g0
            rules_f(st, k, k0, n_panels, halves, n_nodes, wn, hx, hw, p, alpha, beta, kappa, lam, fv, dfv, plain, kinds,
                    hv, params, simd_f, g)
            for j in range(lanes):
                if k >= n_panels[j]:
                    continue
                for i in range(4):
                    if kinds[g, i, j] != 0.0:
                        for m in range(n_nodes):
                            datas[nc, m] = fv[i, m, j]
                            datas[nc, n_nodes + m] = dfv[i, m, j]
                        which[g, i, j] = nc
                        nc += 1
                    else:
                        which[g, i, j] = -1
        if nc > 0:
            careful_f(hinv, datas, nc, xn, tx, tw, p, ws, n_nodes, n_jacobi, datas_t, params_c, simd_f)
        for k in range(g0, g1):
            g = k - g0
            for j in range(lanes):
                if k >= n_panels[j]:
                    continue
                half = halves[k - k0, j]
                a_j = 0.0
                for i in range(4):
                    c = which[g, i, j]
                    a_j += half * (results[c] if c >= 0 else plain[g, i, j])
                ld[j] += a_j


@nb.njit(cache=True)
def _panel_work(lanes, n_nodes, n_jacobi):
    """Work arrays of :func:`_panels` for ``lanes`` columns (the rules' results, kinds and careful
    components of ``CAREFUL_PANELS`` panels at a time)."""
    g = CAREFUL_PANELS
    return (np.empty((4, n_nodes, lanes)), np.empty((4, n_nodes, lanes)), np.empty((4 * lanes * g, 2 * n_nodes)),
            _q.workspace(4 * lanes * g, 2 * n_nodes, n_nodes, n_jacobi), np.empty((g, 4, lanes)),
            np.empty((g, 4, lanes), dtype=np.int64), np.empty(2 * n_nodes), np.empty((g, 4, lanes)),
            np.empty(_simd.PARAMS), np.zeros((2 * n_nodes, 4 * lanes * g)), np.zeros(3))


@nb.njit(cache=True)
def _ring_new(slots, order, lanes):
    """Storage for the last ``slots`` steps of a batch: Taylor coefficients (each slot laid out as the
    compiled step writes them, ``[variable, order, lane]``), start time (double length), end time."""
    return (np.zeros((slots, 6, order + 1, lanes)), np.empty((slots, lanes)), np.empty((slots, lanes)),
            np.empty((slots, lanes)))


@nb.njit(cache=True)
def _ring_grow(tcb, sth, stl, ste, first, s):
    """The ring with twice the slots, steps ``first <= q < s`` kept (at their new positions)."""
    old = tcb.shape[0]
    new = _ring_new(2 * old, tcb.shape[2] - 1, tcb.shape[3])
    for q in range(first, s):
        new[0][q % (2 * old)] = tcb[q % old]
        new[1][q % (2 * old)] = sth[q % old]
        new[2][q % (2 * old)] = stl[q % old]
        new[3][q % (2 * old)] = ste[q % old]
    return new


@nb.njit(cache=True)
def _queue_new(lanes, n_nodes, n_jacobi, n_active):
    """Per lane: current base panel, its step count so far, the index of its first step, finished
    (padding lanes from the start), LD, reached tau in this step; the queue of sub-panels waiting
    for the quadrature (per lane, up to ``_QROWS``: node states, half-widths, count), and the work
    arrays of :func:`_panels`."""
    fin = np.zeros(lanes, dtype=np.bool_)
    fin[n_active:] = True
    return (np.zeros(lanes, dtype=np.int64), np.zeros(lanes), np.zeros(lanes, dtype=np.int64), fin, np.zeros(lanes),
            np.zeros(lanes, dtype=np.bool_), np.empty((_QROWS * n_nodes, 6, lanes)), np.empty((_QROWS, lanes)),
            np.zeros(lanes, dtype=np.int64), _panel_work(lanes, n_nodes, n_jacobi))


@nb.njit(cache=True, nogil=True)
def _momentum_scale(peak):
    """A lane's momentum scale ``P``: the largest power of two not above ``max(1, peak)`` (1 for a
    ``peak`` that is not finite), ``peak`` the largest ``|p1|``, ``|p2|`` of its pilot.

    heyoka's error control is absolute below a state norm (the largest ``|y_k|``) of 1 and
    relative above it; with ``|p|`` in the hundreds the relative control loosens the absolute
    accuracy of ``cos θ``, ``sin θ`` (which stay within 1) by as much: the one regular orbit of
    ``benchmarks/fast_ld.py``'s HOLDOUT whose LD missed 1e-8 at rtol 1e-8 (2.1e-8; α = σ = 16,
    |p1| up to 163) comes within 3.3e-10 (4.9e-10 with session 14's :data:`KAPPA`) when the
    momenta are integrated as ``q = p / P`` (``P = 128``; all 32 regular orbits of POINTS and
    HOLDOUT within 8.1e-9, 2.9e-9 with session 14's :data:`KAPPA`, for 3.3 % more Taylor steps).
    A scale above the momenta loosens the control of ``p`` itself (``P`` times ``tol`` on ``p``)
    and costs accuracy on orbits with small momenta, hence a power of two *below* the peak (exact
    in binary: ``p = P q`` adds no rounding).  Issue 3, session 13.
    """
    if not (peak >= 1.0 and math.isfinite(peak)):
        return 1.0
    return math.ldexp(1.0, math.frexp(peak)[1] - 1)


@nb.njit(cache=True, nogil=True)
def _pilot(step_f, y0, pars, order, t_pilot, max_steps, scale_momenta):
    """The pilot: every lane from ``y0`` (momenta unscaled, ``P = 1``) on ``[0, t_pilot]`` by heyoka's
    step at ``step_f``.  Returns ``(steps, scales)``: each lane's Taylor steps (they set its panels,
    :func:`_panel_grid`) and its momentum scale (:func:`_momentum_scale` of its largest ``|p1|``,
    ``|p2|`` at the pilot's step ends; 1 for every lane if not ``scale_momenta``)."""
    dim, lanes = y0.shape
    state = y0.copy()
    unscaled = pars.copy()
    unscaled[2, :] = 1.0
    status = np.zeros(lanes, dtype=np.int64)
    steps = np.zeros(lanes, dtype=np.int64)
    peak = np.zeros(lanes)
    _hs.propagate_until(step_f, np.full(lanes, t_pilot), state, unscaled, np.zeros(lanes), np.zeros(lanes),
                        np.zeros(lanes), np.zeros((dim, order + 1, lanes)), max_steps, status, steps, peak, 4)
    scales = np.ones(lanes)
    if scale_momenta:
        for i in range(lanes):
            scales[i] = _momentum_scale(peak[i])
    return steps, scales


@nb.njit(cache=True, nogil=True)
def _run_batch(step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps, max_steps, xn, wn, hinv,
               tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature, n_active, scale_momenta, given_pilot,
               given_scales, simd_f):
    """:func:`_run_batch_with` the quadrature of any resolution (:func:`_panels`)."""
    return _run_batch_with(_panels, step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps,
                           max_steps, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature,
                           n_active, scale_momenta, given_pilot, given_scales, simd_f)


@nb.njit(cache=True, nogil=True)
def _run_batch_6_8(step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps, max_steps, xn, wn, hinv,
                   tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature, n_active, scale_momenta, given_pilot,
                   given_scales, simd_f):
    """:func:`_run_batch_with` the quadrature for 6 nodes and 8-node Jacobi rules (:func:`_panels_6_8`)."""
    return _run_batch_with(_panels_6_8, step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps,
                           max_steps, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature,
                           n_active, scale_momenta, given_pilot, given_scales, simd_f)


@nb.njit(cache=True, nogil=True)
def _run_batch_simd(step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps, max_steps, xn, wn, hinv,
                    tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature, n_active, scale_momenta, given_pilot,
                    given_scales, simd_f):
    """:func:`_run_batch_with` the quadrature for 6 nodes and 8-node Jacobi rules with the SIMD parts
    (:func:`_panels_simd`; ``simd_f``: all three addresses, none 0)."""
    return _run_batch_with(_panels_simd, step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps,
                           max_steps, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature,
                           n_active, scale_momenta, given_pilot, given_scales, simd_f)


def _kernel_for(n_nodes, n_jacobi, with_simd=False):
    """The kernel for a resolution: for 6 nodes and 8-node Jacobi rules :func:`_run_batch_simd` if
    ``with_simd`` (:func:`_simd_functions` found all three functions), else :func:`_run_batch_6_8`;
    :func:`_run_batch` otherwise (each compiled on its first use)."""
    if (n_nodes, n_jacobi) == (6, 8):
        return _run_batch_simd if with_simd else _run_batch_6_8
    return _run_batch


@nb.njit(cache=True, inline="always", nogil=True)
def _run_batch_with(panels_f, step_f, y0, pars, order, tau, t_pilot, panel_steps, quantum, split_steps, max_steps,
                    xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, with_quadrature, n_active, scale_momenta,
                    given_pilot, given_scales, simd_f):
    """The LD, final state, status, step count and momentum scale of each lane of one batch, by
    heyoka's step at address ``step_f`` (:mod:`ldpend._heyoka_step`).

    ``y0`` (6, lanes): the initial states in the variables ``(cos θ1, sin θ1, cos θ2, sin θ2, p1,
    p2)``; ``pars`` (3, lanes): ``alpha``, ``beta`` and a third row the kernel sets: the pilot
    (``t_pilot``, :func:`_pilot`) sets each lane's base panels (:func:`_panel_grid`) and its momentum
    scale ``P`` (:func:`_momentum_scale`; 1 if not ``scale_momenta``), and the lane is integrated in
    ``q = p / P`` (its node states and final state multiplied back); a lane with
    ``given_pilot[i] >= 0`` takes its pilot's step count and scale from ``given_pilot[i]``,
    ``given_scales[i]`` instead (another trajectory's pilot, :func:`pilot`; the kernel's own pilot
    runs only if some lane has none).  Then one step of
    all lanes at a time: each lane's step is recorded in a ring of the last steps (Taylor
    coefficients, start and end times); every base panel it completes is cut into ``m = ceil(steps /
    split_steps)`` equal sub-panels (``steps``: the lane's Taylor steps inside the base panel,
    counted fractionally, a step half inside counting one half; at most ``M_MAX``), and these go to
    the lane's quadrature queue with the states at their nodes, evaluated on the Taylor polynomial of
    the step that holds each node; when a lane's queue is full, every lane's queue goes to the
    quadrature (:func:`_panels`: each lane's sub-panels added to its LD one at a time, in order,
    so that its LD does not depend on the other lanes).  (No inlined helpers in the loop over the
    steps: numba counts references to every array an inlined helper takes, at every call; a
    stack-sampling profile in issue 3, session 10, put a third of the kernel's time there.  This
    body itself is inlined once into each kernel.)
    ``panels_f``: :func:`_panels`, :func:`_panels_6_8` or :func:`_panels_simd` (the kernels
    :func:`_run_batch`, :func:`_run_batch_6_8` and :func:`_run_batch_simd` pass it; a function passed to an inlined body is resolved at compile
    time, so both kernels are cached).
    ``simd_f``: the addresses of :mod:`ldpend._simd`'s functions (:func:`_simd_functions`; passed on
    to ``panels_f``: parts of the quadrature in SIMD registers, the same LDs bit for bit).
    ``with_quadrature=False`` skips the quadrature (for the benchmark's split of the cost).  Only
    the first ``n_active`` lanes get panels and a quadrature (the others pad the batch: their LD
    stays 0)."""
    dim, lanes = y0.shape
    pilot = given_pilot.copy()
    scales = given_scales.copy()
    if np.any(pilot < 0):
        own_pilot, own_scales = _pilot(step_f, y0, pars, order, t_pilot, max_steps, scale_momenta)
        for i in range(lanes):
            if pilot[i] < 0:
                pilot[i] = own_pilot[i]
                scales[i] = own_scales[i]
    n_panels, widths = _panel_grid(pilot, tau, t_pilot, panel_steps, quantum)
    state = y0.copy()
    pars = pars.copy()
    for i in range(lanes):
        pars[2, i] = scales[i]
        state[4, i] /= scales[i]  # exact: a power of two
        state[5, i] /= scales[i]
    thi = np.zeros(lanes)
    tlo = np.zeros(lanes)
    last_h = np.zeros(lanes)
    status = np.zeros(lanes, dtype=np.int64)
    steps = np.zeros(lanes, dtype=np.int64)
    final = np.full((dim, lanes), np.nan)
    k, nu, pslot, fin, ld, last, qst, qhalf, qn, work = _queue_new(lanes, xn.size, tx.shape[1], n_active)
    tcb, sth, stl, ste = _ring_new(256, order, lanes)
    h = np.empty(2 * lanes)
    limit = np.empty(lanes)
    t0h = np.empty(lanes)
    t0l = np.empty(lanes)
    rem = np.full(lanes, tau)
    reached = np.zeros(lanes, dtype=np.bool_)
    ok = np.ones(lanes, dtype=np.bool_)
    nn = xn.size
    nj = tx.shape[1]
    # The step writes its Taylor coefficients into the ring, which must keep every step of the
    # oldest open base panel.  The steps run in the inner loop until the ring is full; the outer
    # loop grows it (_ring_grow) and goes on.  (Grown inside the loop over the steps, the ring's
    # arrays were rebound there, and numba counted their references at every step.)
    s = 0
    first = 0
    grow = False
    while s < max_steps:
        if grow:
            tcb, sth, stl, ste = _ring_grow(tcb, sth, stl, ste, first, s)
            grow = False
        slots = tcb.shape[0]
        # slots is a power of two (_ring_new's 256, doubled by _ring_grow), so q & mask is q % slots
        mask = slots - 1
        while s < max_steps:
            first = s
            for j in range(lanes):
                if not fin[j]:
                    first = min(first, pslot[j])
            if s - first >= slots:
                grow = True
                break
            for i in range(lanes):
                limit[i] = rem[i] if (ok[i] and not reached[i]) else 0.0
                t0h[i] = thi[i]
                t0l[i] = tlo[i]
            r = s & mask
            _hs._step(step_f, state, pars, thi, tlo, last_h, tcb[r], h, limit, ok)
            # steps, which lanes reached tau in this step (their final state), the time left
            done = 0
            for i in range(lanes):
                last[i] = False
                if ok[i] and not reached[i]:
                    steps[i] += h[i] != 0.0
                    if h[i] == rem[i]:
                        last[i] = True
                        reached[i] = True
                        for v in range(dim):
                            final[v, i] = state[v, i] * (scales[i] if v >= 4 else 1.0)
                    else:
                        rem[i] = _hs._dadd(tau, 0.0, -thi[i], -tlo[i])[0]
                done += reached[i] or not ok[i]
            for j in range(lanes):
                sth[r, j] = t0h[j]
                stl[r, j] = t0l[j]
                ste[r, j] = t0h[j] + h[j]
            # the base panels this step completes
            for j in range(lanes):
                if fin[j]:
                    continue
                if not ok[j]:
                    fin[j] = True  # a failed lane: its LD is discarded
                    continue
                a = t0h[j]
                b = ste[r, j]
                hj = h[j]
                w = widths[j]
                while True:
                    kk = k[j]
                    lo = kk * w
                    hi = (kk + 1) * w
                    if hj > 0.0:
                        ov = min(b, hi) - max(a, lo)
                        if ov > 0.0:
                            nu[j] += ov / hj
                    if not (b >= hi or last[j]):
                        break
                    m = min(M_MAX, max(1, math.ceil(nu[j] / split_steps)))
                    sub = w / m
                    half = 0.5 * sub
                    q_step = pslot[j]
                    for q in range(m):
                        if qn[j] == _QROWS:  # lane j's queue is full: the quadrature of every lane's queue
                            if with_quadrature:
                                panels_f(qst, 0, _QROWS, qn, qhalf, nn, nj, xn, wn, hinv, tx, tw, hx, hw, p, alpha,
                                         beta, kappa, lam, ld, work, simd_f)
                            qn[:] = 0
                        c = qn[j]
                        for g in range(nn):
                            t = lo + q * sub + half * (xn[g] + 1.0)
                            while q_step < s and t > ste[q_step & mask, j]:
                                q_step += 1
                            rq = q_step & mask
                            d = _hs._dadd(t, 0.0, -sth[rq, j], -stl[rq, j])[0]
                            # the step's Taylor polynomials at d (six Horner recurrences side by side)
                            x0 = tcb[rq, 0, order, j]
                            x1 = tcb[rq, 1, order, j]
                            x2 = tcb[rq, 2, order, j]
                            x3 = tcb[rq, 3, order, j]
                            x4 = tcb[rq, 4, order, j]
                            x5 = tcb[rq, 5, order, j]
                            for o in range(order - 1, -1, -1):
                                x0 = _q.fma(x0, d, tcb[rq, 0, o, j])
                                x1 = _q.fma(x1, d, tcb[rq, 1, o, j])
                                x2 = _q.fma(x2, d, tcb[rq, 2, o, j])
                                x3 = _q.fma(x3, d, tcb[rq, 3, o, j])
                                x4 = _q.fma(x4, d, tcb[rq, 4, o, j])
                                x5 = _q.fma(x5, d, tcb[rq, 5, o, j])
                            row = c * nn + g
                            qst[row, 0, j] = x0
                            qst[row, 1, j] = x1
                            qst[row, 2, j] = x2
                            qst[row, 3, j] = x3
                            qst[row, 4, j] = x4 * scales[j]
                            qst[row, 5, j] = x5 * scales[j]
                        qhalf[c, j] = half
                        qn[j] = c + 1
                    k[j] = kk + 1
                    nu[j] = 0.0
                    pslot[j] = s
                    if k[j] == n_panels[j]:
                        fin[j] = True
                        break
            s += 1
            if done == lanes:
                break
        if not grow:
            break
    for i in range(lanes):
        if not ok[i]:
            status[i] = _hs.NOT_FINITE
        elif not reached[i]:
            status[i] = _hs.STEP_LIMIT
    if with_quadrature:
        panels_f(qst, 0, _QROWS, qn, qhalf, nn, nj, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta, kappa, lam, ld, work,
                 simd_f)
    return ld, final, status, steps, scales


#: ldpend._heyoka_step's lane status codes as ldpend.integrate's.
_HS_STATUS = np.array([SUCCESS, MAX_STEPS, NOT_FINITE], dtype=np.int64)


def _lanes(pend, block, tol):
    """heyoka's integrator at heyoka tolerance ``tol`` for this thread, the address of its step
    (heyoka's compiled step driven by numba, :mod:`ldpend._heyoka_step`; if it cannot be loaded,
    heyoka's own ``ta.step`` behind the same C signature: slow, Python at every step, the same
    results), and one batch's initial states ``y0`` (6, ``BATCH``) and parameters (alpha, beta and
    the momentum scale the kernel sets) from ``block`` (``BATCH``, 4)."""
    ta = _integrator(tol)
    y0 = np.empty((6, BATCH))
    y0[0] = np.cos(block[:, 0])
    y0[1] = np.sin(block[:, 0])
    y0[2] = np.cos(block[:, 1])
    y0[3] = np.sin(block[:, 1])
    y0[4] = block[:, 2]
    y0[5] = block[:, 3]
    pars = np.ones((3, BATCH))
    pars[0] = pend.alpha
    pars[1] = pend.beta
    compiled = _hs.compiled_functions(ta)
    step_f = compiled[0] if compiled is not None else _python_step(ta)[1]
    return ta, step_f, y0, pars


def _batch(pend, block, tau, p, tol, max_steps, rules, n_active=BATCH, given=None):
    """LD, final state, status and steps of one batch of ``BATCH`` states at heyoka tolerance ``tol``
    (runs in a worker thread), with the quadrature's ``rules`` (:func:`_rules`);
    the lanes from ``n_active`` on only pad the batch (no quadrature: their LD comes out 0).

    Each lane has its own base panels, ``n_j`` of width ``tau / n_j``, ``n_j`` set by its pilot
    (``panel_steps`` mean Taylor steps per panel, rounded up to a multiple of ``PANEL_QUANTUM``);
    a base panel where the steps are shorter than that mean is cut into equal sub-panels
    (:data:`SPLIT`, :func:`_run_batch`).  The pilot is the lane's own, or, lane by lane,
    ``given = (pilot_steps, scales)`` (``BATCH`` each; a negative step count: the lane's own): so
    that a point and its neighbours share the panel grid and the momentum scale, and their
    quadrature errors cancel in the indicators (:func:`integrate_ld_fast`'s ``pilot_of``).  A
    lane's result never depends on the other lanes.
    """
    ta, step_f, y0, pars = _lanes(pend, block, tol)
    ld, final, lane_status, steps, _ = _kernel_run(step_f, ta.order, y0, pars, pend, tau, p, max_steps, rules,
                                                   not _SKIP_QUADRATURE, n_active, given=given)
    return ld, final, _HS_STATUS[lane_status], steps


def _padded(a, start):
    """``(rows, lanes)``: rows ``start`` to ``start + BATCH`` of ``a`` as one batch, the last row
    repeated past the end of ``a`` (the padding lanes), and how many rows are ``a``'s."""
    lanes = min(BATCH, a.shape[0] - start)
    out = np.empty((BATCH,) + a.shape[1:], dtype=a.dtype)
    out[:lanes] = a[start:start + lanes]
    out[lanes:] = a[start + lanes - 1]
    return out, lanes


def pilot(pend, states, tau, tol, max_steps=1_000_000):
    """The fast mode's pilot of each state (shape (n, 4)) at the mode's tolerance ``tol``: its Taylor
    steps on ``[0, min(tau, PILOT_TIME)]`` (they set its panel grid) and its momentum scale
    (:func:`_momentum_scale`; 1 under ``momentum_scaling(False)``), as the kernel's own pilot finds
    them.  Returns ``(steps, scales)``."""
    n = states.shape[0]
    steps = np.empty(n, dtype=np.int64)
    scales = np.empty(n)
    for start in range(0, n, BATCH):
        block, lanes = _padded(states, start)
        ta, step_f, y0, pars = _lanes(pend, block, heyoka_tolerance(tol))
        st, sc = _pilot(step_f, y0, pars, ta.order, min(float(tau), PILOT_TIME), max_steps, _scaling["enabled"])
        steps[start:start + lanes] = st[:lanes]
        scales[start:start + lanes] = sc[:lanes]
    return steps, scales


def _rules(tol, p):
    """The quadrature's rules at the mode's tolerance ``tol`` and exponent ``p`` (:func:`resolution`):
    ``(xn, wn, hinv, tx, tw, hx, hw, panel_steps)``, as :func:`_batch` and :func:`_kernel_run` take them."""
    panel_steps, n_nodes, n_jacobi = resolution(tol)
    xn, wn, _, hinv, tx, tw = _q.rules(n_nodes, n_jacobi, p)
    hx, hw = _q.hermite_gauss(n_nodes)
    return xn, wn, hinv, tx, tw, hx, hw, panel_steps


def _simd_functions(rules, p, lanes):
    """The addresses ``[panel rules, careful start, Jacobi pieces]`` of :mod:`ldpend._simd`'s
    functions for these ``rules`` (:func:`_rules`) and ``p``, as the SIMD kernel takes them
    (``simd_f``, :func:`_run_batch_simd`): all three, or all 0 where one of them does not exist for
    them (another resolution than 6 nodes and 8-node Jacobi rules, p other than 1/2, no llvmlite
    for this CPU), under ``simd(False)`` or if ``lanes`` is not a multiple of 4; the kernel is then
    numba's (:func:`_kernel_for`).  (Until issue 3's session 19 a kernel took the careful start
    alone for other p: one kernel held both paths.)"""
    xn, wn, hinv, tx, tw, hx, hw, _ = rules
    out = np.zeros(3, dtype=np.int64)
    if not (_simd_switch["enabled"] and lanes % 4 == 0):
        return out
    for i, build in enumerate((lambda: _simd.panel_rules(wn, hx, hw, p), lambda: _simd.careful_start(hinv, xn),
                               lambda: _simd.jacobi_pieces(tx, tw, p, hinv.shape[0]))):
        out[i] = build()
        if out[i] == 0:
            return np.zeros(3, dtype=np.int64)
    return out


def _kernel_run(step_f, order, y0, pars, pend, tau, p, max_steps, rules, with_quadrature=True, n_active=BATCH,
                kernel=None, given=None):
    """``(ld, final, status, steps, scales)`` of one batch by the kernel for the resolution of ``rules``
    (:func:`_rules`; the kernel :func:`_kernel_for` picks, or ``kernel``), with heyoka's compiled step
    at ``step_f`` of Taylor order ``order``; the rest of the kernel's arguments are this module's
    constants (:data:`PILOT_TIME`, :data:`PANEL_QUANTUM`, :data:`SPLIT`, :data:`KAPPA`,
    :data:`KAPPA_HERMITE`), the
    momentum scaling's switch (:func:`momentum_scaling`) and the SIMD panel rules
    (:mod:`ldpend._simd`, where they exist for these rules; :func:`simd`).  The status codes are
    :mod:`ldpend._heyoka_step`'s; ``scales``: each lane's momentum scale.  ``given``: ``(pilot_steps,
    scales)`` per lane, as :func:`_batch` takes it (default: every lane's own pilot)."""
    xn, wn, hinv, tx, tw, hx, hw, panel_steps = rules
    lanes = y0.shape[1]
    if given is None:
        given = (np.full(lanes, -1, dtype=np.int64), np.ones(lanes))
    simd_f = _simd_functions(rules, p, lanes)
    kernel = kernel or _kernel_for(xn.size, tx.shape[1], simd_f[0] != 0)
    if kernel is _run_batch_simd and not np.all(simd_f != 0):
        raise ValueError("the SIMD kernel needs ldpend._simd's three functions for these rules "
                         "(6 nodes, 8-node Jacobi rules, p = 1/2, lanes a multiple of 4, fast.simd(True))")
    return kernel(step_f, y0, pars, order, float(tau), min(tau, PILOT_TIME), panel_steps, PANEL_QUANTUM,
                  SPLIT * panel_steps, max_steps, xn, wn, hinv, tx, tw, hx, hw, p, pend.alpha, pend.beta, KAPPA,
                  KAPPA_HERMITE, with_quadrature, n_active, _scaling["enabled"], np.asarray(given[0], dtype=np.int64),
                  np.asarray(given[1], dtype=np.float64), simd_f)


_STEP_T = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
_python_steps = threading.local()  # the callbacks must outlive their calls


def _python_step(ta):
    """``(callback, address)``: heyoka's ``ta.step(max_delta_t, write_tc=True)`` as a C function of the
    compiled step's signature ``step(state, pars, time, h, tc)`` (state, pars, tc in and out as the
    compiled step has them; ``h[:batch]``: the step-size caps in, the steps taken out; a lane that
    heyoka reports non-finite gets a NaN state), for :func:`_run_batch` where the compiled step
    cannot be loaded.  The time is ignored (the system is autonomous)."""
    import heyoka as hy

    cache = _python_steps.__dict__.setdefault("steps", {})
    if id(ta) in cache:
        return cache[id(ta)][1:]
    b, dim, order = ta.batch_size, ta.dim, ta.order

    def view(address, *shape):
        return np.ctypeslib.as_array((ctypes.c_double * math.prod(shape)).from_address(address)).reshape(shape)

    def step(state_p, pars_p, time_p, h_p, tc_p):
        state, pars = view(state_p, dim, b), view(pars_p, ta.pars.shape[0], b)
        h, tc = view(h_p, b), view(tc_p, dim, order + 1, b)
        ta.state[:] = state
        ta.pars[:] = pars
        ta.step(max_delta_t=h.copy(), write_tc=True)
        state[:] = ta.state
        tc[:] = ta.tc
        for i, (outcome, taken) in enumerate(ta.step_res):
            h[i] = taken
            if outcome == hy.taylor_outcome.err_nf_state:
                state[:, i] = np.nan

    callback = _STEP_T(step)
    cache[id(ta)] = (ta, callback, ctypes.cast(callback, ctypes.c_void_p).value)
    return cache[id(ta)][1:]


def integrate_ld_fast(pend, states, tau, p, tol, max_steps=1_000_000, workers=None, pilot_of=None):
    """Fast-mode LD of each state (already validated, shape (n, 4)).

    ``tol``: the mode's tolerance, ``min(rtol, atol)`` (heyoka integrates at
    :func:`heyoka_tolerance` of it).  Batches of ``BATCH`` states run in ``workers`` threads
    (default: numba's thread count; heyoka and the quadrature kernel release the GIL).
    ``pilot_of`` (n ints, optional): state ``i`` takes the panel grid and momentum scale of the
    pilot of state ``pilot_of[i]`` (:func:`pilot`) instead of its own, e.g. a neighbour its centre's,
    so that the quadrature errors of a point and its neighbours cancel in the indicators (a
    point's own pilot and one of a neighbour 1e-4 away round to different panel counts for 1.6--7.2 %
    of the points of four levels at alpha = 1, for 82 % at alpha = sigma = 1/16, H0 = 1:
    ``benchmarks/fast_ld.py --part classification``).
    Returns ``(ld, final, stats, energy_drift)`` as :func:`ldpend.descriptors.integrate_ld`.
    """
    from concurrent.futures import ThreadPoolExecutor

    n = states.shape[0]
    rules = _rules(tol, p)
    heyoka_tol = heyoka_tolerance(tol)
    given_steps = np.full(n, -1, dtype=np.int64)
    given_scales = np.ones(n)
    if pilot_of is not None and _SHARED_PILOTS:
        pilot_of = np.asarray(pilot_of)
        if pilot_of.shape != (n,) or pilot_of.dtype.kind not in "iu" or np.any((pilot_of < 0) | (pilot_of >= n)):
            raise ValueError(f"pilot_of must be {n} indices into states")
        leaders, where = np.unique(pilot_of, return_inverse=True)
        steps_l, scales_l = pilot(pend, states[leaders], tau, tol, max_steps)
        given_steps, given_scales = steps_l[where], scales_l[where]
    blocks = []
    for start in range(0, n, BATCH):
        block, lanes = _padded(states, start)  # padding lanes repeat the last state
        blocks.append((block, lanes, (_padded(given_steps, start)[0], _padded(given_scales, start)[0])))
    if workers is None:
        workers = nb.get_num_threads()
    workers = max(1, min(int(workers), len(blocks)))
    if workers == 1:
        results = [_batch(pend, b, tau, p, heyoka_tol, max_steps, rules, m, g) for b, m, g in blocks]
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(lambda bmg: _batch(pend, bmg[0], tau, p, heyoka_tol, max_steps, rules, bmg[1],
                                                       bmg[2]), blocks))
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
#: Its tolerance (Taylor order 20; 19 before issue 3's session 11, the LDs within 7e-12 of each other).
REFERENCE_TOL = 1e-15


def reference_ld(pend, states, tau=700.0, p=0.5):
    """Converged LDs: the fast mode at tol 1e-15 with a fine quadrature (:data:`REFERENCE_QUADRATURE`).

    How we know it converged: a second reference (tol 1e-14, panels of two steps, 8 nodes) agrees
    with it to 4.9e-12 or better on the 16 regular orbits of ``benchmarks/fast_ld.py`` (4.2e-12 on
    its 16 HOLDOUT orbits; 1.3e-11 and 9.0e-12 from issue 3's session 14, which moved :data:`KAPPA`,
    to session 16's :data:`KAPPA_HERMITE`, 4.8e-12 and 3.8e-12 before, 5.6e-11 on session 11's
    machine), and the paper's mode at rtol 1e-13
    (another integrator, another quadrature) to 1e-7 (``benchmarks/results/fast_ld_accuracy.txt``);
    without the momentum scaling (before issue 3's session 13) the α = σ = 16 orbit of HOLDOUT, the
    one the scaling is for, comes out within 5e-15 of it.  Chaotic orbits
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
