r"""The fast LD mode: a Taylor integrator for the smooth flow, a cusp-aware quadrature for the LD.

The paper computes :math:`\mathcal L_f = \int_0^\tau \sum_i |f_i|^p\,dt` as a fifth equation
under the same error control as the flow (``mode="paper"``, :mod:`ldpend.descriptors`); the
square-root cusps of the integrand then cost steps and accuracy.  Here (``mode="fast"``, the
default):

1. **The flow alone is integrated**, by heyoka's adaptive Taylor method (Biscani & Izzo 2021) in
   batch mode (``BATCH`` trajectories advanced together in SIMD lanes, each with its own step
   size), through heyoka.py's documented API: ``taylor_adaptive_batch.propagate_until`` with
   continuous output (``c_output=True``).  The variables are
   :math:`(\cos\theta_1, \sin\theta_1, \cos\theta_2, \sin\theta_2, p_1/P, p_2/P)`, so the
   tolerance does not loosen as the angles wind (the same right-hand side as
   :func:`ldpend.model.rhs_kernel`, with :math:`\Delta\theta` from the angle-difference formulas).
   The step control sees only the flow, never the LD.  ``P`` is a power of two per trajectory,
   the largest not above the momenta's peak on ``[0, PILOT_TIME]`` (:func:`momentum_scale`), so
   that heyoka's error control, relative above a state norm of 1, does not loosen on
   :math:`\cos\theta_i, \sin\theta_i` where the momenta are large.
2. **The integrand is sampled exactly**: the time axis is cut into base panels of
   ``panel_steps`` mean Taylor steps (counted on ``[0, PILOT_TIME]`` by a pilot integration), and
   a base panel where the steps are shorter (the orbit's fast phases) is cut into equal
   sub-panels that hold at most :data:`SPLIT` times as many steps (:func:`_node_states`).  The
   state at the ``n_nodes`` Gauss--Legendre nodes of every panel comes from heyoka's continuous
   output (the Taylor polynomial of the step that holds the node, from its coefficients ``tcs``); the vector field and its time
   derivative are evaluated there (:func:`_node_fields`).  The resolution follows the tolerance
   (:data:`RESOLUTION`, :func:`resolution`), so that the quadrature's error stays below the
   integration's.
3. **The cusps are integrated, not stepped over** (:mod:`ldpend._quadrature`): Gauss--Legendre
   where :math:`|f_i|^p` is analytic on the panel (on the node values where :math:`|f_i|` varies
   little, :data:`KAPPA`; with twice the nodes on the Hermite interpolant of the node values and
   derivatives where it varies more without coming near zero, :data:`KAPPA_HERMITE`) and, where
   :math:`f_i` vanishes or nearly does, the zeros (and the near-zero minima) of the interpolant
   located and the pieces integrated with Gauss--Jacobi rules that carry the
   :math:`|t - t_0|^p` cusp (any :math:`0 < p \le 1`).

The integration runs in chunks of whole base panels (:data:`CHUNK_TIME`), so that the continuous
output held in memory stays small; a chunk ends on a base panel's edge, and heyoka's last step of
a chunk ends there.

The mode's tolerance is ``tol = min(rtol, atol)``, a target for the LD's relative error.
heyoka's tolerance is a single number (absolute below a state norm of 1, relative above it) that
sets its Taylor order, ceil(1 - ln(tol) / 2).  At heyoka's own order for ``tol`` the LD of a
regular orbit comes out several times less accurate than ``tol``, so this mode integrates one
order higher, at heyoka tolerance ``tol * exp(-2)`` (:func:`heyoka_tolerance`,
:func:`taylor_order`).  The integration statistics report Taylor steps in place of right-hand-side
evaluations (``nfev``: steps, ``naccept``: steps, ``nreject``: 0; a Taylor step is never
rejected).  Accuracy and cost against the paper's mode, SciPy and a converged reference:
``benchmarks/fast_ld.py``.

Reference: F. Biscani and D. Izzo, Revisiting high-order Taylor methods for astrodynamics and
celestial mechanics, MNRAS 504 (2021) 2614.
"""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass

import numba as nb
import numpy as np

from . import _quadrature as _q
from .integrate import MAX_STEPS, NOT_FINITE, SUCCESS
from .model import _energy_batch

__all__ = ["integrate_ld_fast", "Resolution", "resolution", "taylor_order", "heyoka_tolerance", "momentum_scale",
           "pilot", "reference_ld", "reference_indicators", "REFERENCE_RESOLUTION", "REFERENCE_TOL", "BATCH", "RESOLUTION"]

#: Trajectories per heyoka batch integrator (SIMD lanes; 4 doubles fill an AVX2 register).
BATCH = 4
#: Time span of the pilot integration that sets the panel width and the momentum scale.
PILOT_TIME = 10.0
#: Length of the chunks the integration runs in (time units, rounded to whole base panels).
CHUNK_TIME = 100.0
#: A component is integrated by the plain rule only if min |f_i| >= KAPPA max |f_i| on the panel's
#: nodes (otherwise by the Hermite rule, :data:`KAPPA_HERMITE`, or the careful quadrature).  Below
#: 0.7 the plain rule's error on panels near the threshold does not cancel between a point and its
#: neighbours 1e-4 away, which fall on different sides of it, and R and S of regular orbits move
#: away from converged (1.4 times converged at 0.5, 1.01 at 0.7, on the orbit of
#: ``tests/test_fast.py::test_neighbours_fall_on_one_side_of_the_plain_careful_switch``).
KAPPA = 0.7
#: A component that fails the plain rule's test but keeps its sign on the nodes with
#: min |f_i| >= KAPPA_HERMITE max |f_i| is integrated by the Gauss--Legendre rule of 2 ``n_nodes``
#: points on its Hermite interpolant (no search for zeros); below it, by the careful quadrature.
KAPPA_HERMITE = 0.3
#: A base panel is cut into ``m`` equal sub-panels, ``m`` the smallest integer for which each holds
#: at most ``SPLIT * panel_steps`` of the trajectory's Taylor steps (counted fractionally: a step
#: half inside counts one half), and at most ``M_MAX``.  Without it, an orbit whose Taylor step
#: varies 14-fold along it (alpha = 2, sigma = 1/4) misses its converged LD by more than 1e-7 at
#: tol 1e-8, panels of a few *mean* steps holding many more in its fast phases.
SPLIT = 1.5
M_MAX = 64


@dataclass(frozen=True)
class Resolution:
    """The quadrature's resolution: base panels of ``panel_steps`` mean Taylor steps, ``n_nodes``
    Gauss--Legendre nodes per panel, ``n_jacobi``-node rules on the careful panels' pieces."""

    panel_steps: float
    n_nodes: int
    n_jacobi: int

    def __post_init__(self):
        if not (self.panel_steps > 0 and math.isfinite(self.panel_steps)):
            raise ValueError(f"panel_steps must be a positive number, got {self.panel_steps!r}")
        for name in ("n_nodes", "n_jacobi"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and 2 <= value <= 32):
                raise ValueError(f"{name} must be an integer in [2, 32], got {value!r}")


#: The quadrature's resolution by Taylor order: rows ``(max_order, Resolution)``; the first row
#: with ``order <= max_order`` applies, ``order`` being the mode's at the tolerance
#: (:func:`taylor_order`): 11 for tol in [1.6e-8, 8.9e-8), 12 (the default, 1e-8) down to 2.1e-9,
#: 13 down to 2.8e-10.  At the default row the quadrature's own error stays below the
#: integration's on the regular orbits of ``benchmarks/fast_ld.py`` (its accuracy and holdout parts
#: print both shares); the finer rows keep the LD converging as the tolerance tightens
#: (``tests/test_fast.py::test_the_ld_converges_with_the_tolerance``).
RESOLUTION = ((11, Resolution(5.0, 6, 8)), (12, Resolution(4.0, 6, 8)), (13, Resolution(3.5, 6, 8)),
              (10**9, Resolution(2.0, 8, 8)))
#: The resolution and tolerance of the converged reference (:func:`reference_ld`).
REFERENCE_RESOLUTION = Resolution(1.0, 12, 16)
REFERENCE_TOL = 1e-15


def heyoka_tolerance(tol):
    """heyoka's tolerance in the fast mode at tolerance ``tol = min(rtol, atol)``: ``tol * exp(-2)``,
    so that heyoka's order is one more than its own rule gives at ``tol`` (see the module docstring)."""
    return tol * math.exp(-2.0)


def taylor_order(tol):
    """The fast mode's Taylor order at tolerance ``tol``: heyoka's rule, ceil(1 - ln(t) / 2), at its
    tolerance ``t = heyoka_tolerance(tol)``."""
    return math.ceil(-math.log(heyoka_tolerance(tol)) / 2 + 1)


def resolution(tol):
    """The :class:`Resolution` of the quadrature at tolerance ``tol``: the row of :data:`RESOLUTION`
    for the Taylor order at ``tol`` (:func:`taylor_order`)."""
    order = taylor_order(tol)
    for max_order, res in RESOLUTION:
        if order <= max_order:
            return res
    raise AssertionError("RESOLUTION's last row covers every order")  # pragma: no cover


def momentum_scale(peak):
    """A trajectory's momentum scale ``P``: the largest power of two not above ``max(1, peak)``
    (1 for a ``peak`` that is not finite), ``peak`` the largest ``|p1|``, ``|p2|`` of its pilot.

    heyoka's error control is absolute below a state norm (the largest ``|y_k|``) of 1 and relative
    above it; with ``|p|`` in the hundreds the relative control loosens the absolute accuracy of
    ``cos θ``, ``sin θ`` (which stay within 1) by as much.  Integrating ``q = p / P`` keeps it.
    A scale above the momenta loosens the control of ``p`` itself and costs accuracy on orbits with
    small momenta, hence a power of two *below* the peak (exact in binary: ``p = P q`` adds no
    rounding).
    """
    if not (peak >= 1.0 and math.isfinite(peak)):
        return 1.0
    return math.ldexp(1.0, math.frexp(peak)[1] - 1)


# --- heyoka's integrator --------------------------------------------------------------------------

_local = threading.local()  # one integrator per (thread, tolerance)


def _system(hy):
    """The flow in heyoka's variables ``(cos θ1, sin θ1, cos θ2, sin θ2, q1, q2)``, ``q = p / P``:
    parameters ``(alpha, beta, P)``, ``P`` the trajectory's momentum scale (:func:`momentum_scale`)."""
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
    """This thread's heyoka batch integrator at heyoka tolerance ``tol`` (heyoka compiles it on first
    use; :func:`_announce` says so when that takes a while)."""
    cache = _local.__dict__.setdefault("integrators", {})
    ta = cache.get(tol)
    if ta is None:
        try:
            import heyoka as hy
        except ImportError as exc:  # pragma: no cover - heyoka is a dependency
            raise ImportError("mode='fast' needs heyoka (pip install heyoka); mode='paper' does not") from exc
        init = np.zeros((6, BATCH))
        init[0] = init[2] = 1.0
        with _announce("compiling heyoka's Taylor integrator for the fast LD mode (once per process)"):
            ta = hy.taylor_adaptive_batch(_system(hy), init, pars=np.ones((3, BATCH)) * [[1.0], [2.0], [1.0]], tol=tol)
        cache[tol] = ta
    return ta


class _announce:
    """A context manager that prints ``what`` to stderr if its body takes more than ``after`` seconds
    (a first call that compiles code), and how long it took; silent otherwise, and silent where
    stderr is not a terminal (``always=False``: a notebook, a log file, the book's build)."""

    def __init__(self, what, after=3.0, always=False):
        import sys

        self.what, self.after = what, after
        if not (always or sys.stderr.isatty()):
            self.after = None

    def _say(self):
        import sys

        print(f"ldpend: {self.what} ...", file=sys.stderr, flush=True)
        self.said = True

    def __enter__(self):
        import time

        self.said = False
        self.start = time.perf_counter()
        self.timer = threading.Timer(self.after if self.after is not None else 0.0, self._say)
        self.timer.daemon = True
        if self.after is not None:
            self.timer.start()
        return self

    def __exit__(self, *exc):
        import sys
        import time

        self.timer.cancel()
        if self.said:
            print(f"ldpend: done in {time.perf_counter() - self.start:.0f} s", file=sys.stderr, flush=True)
        return False


_compiled = threading.Event()  # set once the kernels have run in this process


def _kernels_ready():
    """A context manager: :func:`_announce` around the first use of the numba kernels in a process."""
    if _compiled.is_set():
        return contextlib.nullcontext()
    return _announce("compiling the fast LD mode's quadrature kernels (once per machine; cached after)")


def _set_lanes(ta, block, pars):
    """Load one batch: ``block`` (``BATCH``, 4) initial states ``(θ1, θ2, p1, p2)`` with the momenta
    divided by ``pars[2]`` (the momentum scales), time 0."""
    ta.state[0] = np.cos(block[:, 0])
    ta.state[1] = np.sin(block[:, 0])
    ta.state[2] = np.cos(block[:, 1])
    ta.state[3] = np.sin(block[:, 1])
    ta.state[4] = block[:, 2] / pars[2]
    ta.state[5] = block[:, 3] / pars[2]
    ta.pars[:] = pars
    ta.set_time(np.zeros(BATCH))


def _outcomes_ok(ta):
    """Per lane: did heyoka's last ``propagate_until`` reach its final time."""
    import heyoka as hy

    return np.array([r[0] == hy.taylor_outcome.time_limit for r in ta.propagate_res])


def _batch_pilot(ta, block, alpha, beta, t_pilot, max_steps):
    """The pilot of one batch: each lane unscaled (``P = 1``) on ``[0, t_pilot]``.  Returns its Taylor
    steps and its momentum scale (:func:`momentum_scale` of the largest ``|p1|``, ``|p2|`` at the
    steps' ends, read by a step callback)."""
    pars = np.array([[alpha] * BATCH, [beta] * BATCH, [1.0] * BATCH])
    _set_lanes(ta, block, pars)
    state = ta.state  # a view of the integrator's state
    peak = np.max(np.abs(state[4:6]), axis=0)

    def raise_peak(_):
        np.maximum(peak, np.max(np.abs(state[4:6]), axis=0), out=peak)
        return True

    ta.propagate_until(np.full(BATCH, t_pilot), max_steps=max_steps, callback=raise_peak)
    steps = np.array([r[3] for r in ta.propagate_res], dtype=np.int64)
    return steps, np.array([momentum_scale(x) for x in peak])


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
    steps on ``[0, min(tau, PILOT_TIME)]`` (they set its panel width) and its momentum scale
    (:func:`momentum_scale`).  Returns ``(steps, scales)``."""
    n = states.shape[0]
    steps = np.empty(n, dtype=np.int64)
    scales = np.empty(n)
    ta = _integrator(heyoka_tolerance(tol))
    for start in range(0, n, BATCH):
        block, lanes = _padded(states, start)
        st, sc = _batch_pilot(ta, block, pend.alpha, pend.beta, min(float(tau), PILOT_TIME), max_steps)
        steps[start:start + lanes] = st[:lanes]
        scales[start:start + lanes] = sc[:lanes]
    return steps, scales


def _panel_grid(pilot_steps, tau, t_pilot, panel_steps, n_chunks):
    """Each lane's base panel count (``panel_steps`` mean Taylor steps of its pilot per panel,
    rounded up to a multiple of ``n_chunks``)."""
    n = np.ceil(tau * np.maximum(1.0, pilot_steps) / (panel_steps * t_pilot) / n_chunks)
    return np.maximum(n, 1).astype(np.int64) * n_chunks


# --- the kernels: node times from the steps, the quadrature on the node states --------------------

@nb.njit(cache=True, nogil=True, error_model="numpy")
def _node_states(times, tcs, k0, k1, widths, split_steps, xn):
    """The states at the nodes of the sub-panels of base panels ``k0[j] <= k < k1[j]`` of each lane ``j``
    (width ``widths[j]``), from the steps of heyoka's continuous output of the chunk that holds them
    (``times`` (steps + 1, lanes): the steps' ends; ``tcs`` (steps, 6, order + 1, lanes): their
    Taylor coefficients).

    A base panel holding ``nu`` Taylor steps (fractionally: a step half inside counts one half) is
    cut into ``m = ceil(nu / split_steps)`` equal sub-panels (at least 1, at most ``M_MAX``).  The
    state at a node is the Taylor polynomial of the step that holds it.  Returns ``(st, halves,
    counts)``: ``st[r * n + g, :, j]`` the state at node ``g`` of lane ``j``'s sub-panel ``r`` (``n =
    xn.size``), ``halves[r, j]`` its half-width, ``counts[j]`` its number of sub-panels (rows past a
    lane's count pad the arrays)."""
    n_steps, lanes = times.shape[0] - 1, times.shape[1]
    order = tcs.shape[2] - 1
    nn = xn.size
    subs = np.zeros((np.max(k1 - k0), lanes), dtype=np.int64)
    counts = np.zeros(lanes, dtype=np.int64)
    for j in range(lanes):
        w = widths[j]
        s = 0
        for k in range(k0[j], k1[j]):
            lo = k * w
            hi = (k + 1) * w
            nu = 0.0
            while s < n_steps and times[s + 1, j] <= lo:
                s += 1
            q = s
            while q < n_steps and times[q, j] < hi:
                a = times[q, j]
                b = times[q + 1, j]
                if b > a:
                    nu += (min(b, hi) - max(a, lo)) / (b - a)
                q += 1
            m = min(M_MAX, max(1, math.ceil(nu / split_steps)))
            subs[k - k0[j], j] = m
            counts[j] += m
    rows = np.max(counts)
    t = np.full((rows * nn, lanes), np.inf)  # node times; inf pads a lane's rows past its count
    halves = np.zeros((rows, lanes))
    for j in range(lanes):
        w = widths[j]
        r = 0
        for k in range(k0[j], k1[j]):
            m = subs[k - k0[j], j]
            sub = w / m
            half = 0.5 * sub
            for q in range(m):
                lo = k * w + q * sub
                for g in range(nn):
                    t[r * nn + g, j] = lo + half * (xn[g] + 1.0)
                halves[r, j] = half
                r += 1
    # The states at the nodes, step by step: the batch's steps are taken together, so step s of every
    # lane is tcs[s] (one pass over the chunk's coefficients for all lanes).  A node goes to the first
    # step whose end is not before it (the last step for a node past the chunk's end).
    st = np.zeros((rows * nn, 6, lanes))
    nxt = np.zeros(lanes, dtype=np.int64)
    end = counts * nn
    for s in range(n_steps):
        for j in range(lanes):
            te = times[s + 1, j] if s < n_steps - 1 else np.inf
            while nxt[j] < end[j] and t[nxt[j], j] <= te:
                row = nxt[j]
                d = t[row, j] - times[s, j]
                # the step's six Taylor polynomials at d, side by side (independent chains)
                x0 = tcs[s, 0, order, j]
                x1 = tcs[s, 1, order, j]
                x2 = tcs[s, 2, order, j]
                x3 = tcs[s, 3, order, j]
                x4 = tcs[s, 4, order, j]
                x5 = tcs[s, 5, order, j]
                for o in range(order - 1, -1, -1):
                    x0 = x0 * d + tcs[s, 0, o, j]
                    x1 = x1 * d + tcs[s, 1, o, j]
                    x2 = x2 * d + tcs[s, 2, o, j]
                    x3 = x3 * d + tcs[s, 3, o, j]
                    x4 = x4 * d + tcs[s, 4, o, j]
                    x5 = x5 * d + tcs[s, 5, o, j]
                st[row, 0, j] = x0
                st[row, 1, j] = x1
                st[row, 2, j] = x2
                st[row, 3, j] = x3
                st[row, 4, j] = x4
                st[row, 5, j] = x5
                nxt[j] = row + 1
    return st, halves, counts


@nb.njit(cache=True, error_model="numpy")
def _node_fields(c1, s1, c2, s2, p1, p2, alpha, beta):
    """The vector field ``(theta1', theta2', p1', p2')`` in the (cos, sin) variables, and its time
    derivative along the flow, from the chain rule: with D = beta - (alpha x)^2, x = cos(dth),
    s = sin(dth), u = theta1', v = theta2', k = alpha s u v: dth' = u - v, x' = -s dth',
    s' = x dth', D' = -2 alpha^2 x x', u' = (p1' - alpha (x' p2 + x p2') - u D') / D,
    v' = (beta p2' - alpha (x' p1 + x p1') - v D') / D, k' = alpha (s' u v + s u' v + s u v'),
    p1'' = -k' - (beta/alpha) cos(th1) u, p2'' = k' - cos(th2) v (checked against finite
    differences of the flow in the tests)."""
    ba = beta / alpha
    x = c1 * c2 + s1 * s2
    s = s1 * c2 - c1 * s2
    ax = alpha * x
    inv = 1.0 / (beta - ax * ax)
    u = (p1 - ax * p2) * inv
    v = (beta * p2 - ax * p1) * inv
    k = alpha * s * u * v
    q1 = -k - ba * s1
    q2 = k - s2
    w = u - v
    xd = -s * w
    sd = x * w
    dd = -2.0 * alpha * ax * xd
    ud = (q1 - alpha * (xd * p2 + x * q2) - u * dd) * inv
    vd = (beta * q2 - alpha * (xd * p1 + x * q1) - v * dd) * inv
    kd = alpha * (sd * u * v + s * ud * v + s * u * vd)
    return u, v, q1, q2, ud, vd, -kd - ba * c1 * u, kd - c2 * v


@nb.njit(cache=True, error_model="numpy")
def _rule_kind(fv, i, j, n_nodes, kappa, lam):
    """The rule of component ``i`` of lane ``j`` on a panel (``fv[i, :, j]``: its values at the nodes): 2 the careful
    quadrature (a sign change among the nodes, or min|f| < ``lam`` max|f|), else 1 the Hermite rule
    if min|f| < ``kappa`` max|f|, else 0 the plain rule."""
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


@nb.njit(cache=True, error_model="numpy")
def _hermite_rule(fv, dfv, i, j, n_nodes, hx, hw, p, hv):
    """The integral over [-1, 1] of |P|^p, P the Hermite interpolant of component ``i`` of lane ``j``
    (values ``fv[i, :, j]``, derivatives d/dx ``dfv[i, :, j]``), by the Gauss rule of
    :func:`ldpend._quadrature.hermite_gauss` ``(hx, hw)``: ``sum_m hw[m] |sum_q data[q] hx[q, m]|^p``,
    P's values at its ``2 n_nodes`` points gathered in ``hv``."""
    nh = 2 * n_nodes
    for m in range(nh):
        acc = 0.0
        for q in range(n_nodes):
            acc += hx[q, m] * fv[i, q, j] + hx[n_nodes + q, m] * dfv[i, q, j]
        hv[m] = acc
    total = 0.0
    for m in range(nh):
        total += hw[m] * _q.powp(hv[m], p)
    return total


#: Careful components integrated per call of :func:`ldpend._quadrature.careful_batch` (its results do
#: not depend on which components it is given together).
CAREFUL_GROUP = 64


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _quadrature(st, halves, counts, scales, alpha, beta, p, rules, kappa, lam, ld):
    """Add to ``ld[j]`` the LD of lane ``j``'s sub-panels ``r < counts[j]``.

    ``st`` (rows * n, 6, lanes): heyoka's state at the nodes (:func:`_node_states`; momenta divided
    by ``scales[j]``); ``halves[r, j]``: the half-widths.  Per panel and component: the plain rule
    if it keeps its sign on the nodes with min |f_i| >= ``kappa`` max |f_i|, else the Gauss rule of
    ``2 n`` points on its Hermite interpolant (:func:`ldpend._quadrature.hermite_gauss`) if
    min |f_i| >= ``lam`` max |f_i|, else the careful quadrature
    (:func:`ldpend._quadrature.careful_batch`, :data:`CAREFUL_GROUP` components per call).  Each
    lane's panels are added to ``ld[j]`` one at a time, in order, each as the sum over its
    components, so its result does not depend on the other lanes.  ``rules``: ``(xn, wn, hinv, tx,
    tw, hx, hw)`` (:func:`_rules`)."""
    xn, wn, hinv, tx, tw, hx, hw = rules
    nn = xn.size
    nh = 2 * nn
    lanes = ld.size
    rows = halves.shape[0]
    value = np.zeros((rows, 4, lanes))
    slot = np.empty((CAREFUL_GROUP, 3), dtype=np.int64)  # (r, i, j) of each queued careful component
    datas = np.empty((CAREFUL_GROUP, nh))
    ws = _q.workspace(CAREFUL_GROUP, nh, nn, tx.shape[1])
    results = ws[-1]
    fv = np.empty((4, nn, lanes))
    dfv = np.empty((4, nn, lanes))
    hv = np.empty(nh)
    nc = 0
    for r in range(rows):
        # the field and its derivative at the panel's nodes, all lanes at once (the lanes the inner loop)
        for m in range(nn):
            g = r * nn + m
            for j in range(lanes):
                sc = scales[j]
                half = halves[r, j]
                u, v, q1, q2, ud, vd, q1d, q2d = _node_fields(st[g, 0, j], st[g, 1, j], st[g, 2, j], st[g, 3, j],
                                                              st[g, 4, j] * sc, st[g, 5, j] * sc, alpha, beta)
                fv[0, m, j] = u
                fv[1, m, j] = v
                fv[2, m, j] = q1
                fv[3, m, j] = q2
                dfv[0, m, j] = ud * half
                dfv[1, m, j] = vd * half
                dfv[2, m, j] = q1d * half
                dfv[3, m, j] = q2d * half
        for j in range(lanes):
            if r >= counts[j]:
                continue
            for i in range(4):
                kind = _rule_kind(fv, i, j, nn, kappa, lam)
                if kind == 0:
                    acc = 0.0
                    for m in range(nn):
                        acc += wn[m] * _q.powp(fv[i, m, j], p)
                    value[r, i, j] = acc
                elif kind == 1:
                    value[r, i, j] = _hermite_rule(fv, dfv, i, j, nn, hx, hw, p, hv)
                else:
                    for m in range(nn):
                        datas[nc, m] = fv[i, m, j]
                        datas[nc, nn + m] = dfv[i, m, j]
                    slot[nc, 0] = r
                    slot[nc, 1] = i
                    slot[nc, 2] = j
                    nc += 1
                    if nc == CAREFUL_GROUP:
                        _q.careful_batch(hinv, datas, nc, xn, tx, tw, p, ws)
                        for c in range(nc):
                            value[slot[c, 0], slot[c, 1], slot[c, 2]] = results[c]
                        nc = 0
    if nc > 0:
        _q.careful_batch(hinv, datas, nc, xn, tx, tw, p, ws)
        for c in range(nc):
            value[slot[c, 0], slot[c, 1], slot[c, 2]] = results[c]
    for j in range(lanes):
        for r in range(counts[j]):
            ld[j] += halves[r, j] * (value[r, 0, j] + value[r, 1, j] + value[r, 2, j] + value[r, 3, j])


def _rules(res, p):
    """The quadrature's node sets for resolution ``res`` and exponent ``p``: ``(xn, wn, hinv, tx, tw,
    hx, hw)`` (:func:`ldpend._quadrature.rules`, :func:`ldpend._quadrature.hermite_gauss`)."""
    xn, wn, _, hinv, tx, tw = _q.rules(res.n_nodes, res.n_jacobi, p)
    hx, hw = _q.hermite_gauss(res.n_nodes)
    return xn, wn, hinv, tx, tw, hx, hw


def _batch(pend, block, tau, p, tol, max_steps, res, given):
    """LD, final state (heyoka's variables, momenta unscaled), status and Taylor steps of one batch of
    ``BATCH`` states at the mode's tolerance ``tol`` (runs in a worker thread).

    ``given = (pilot_steps, scales)`` (``BATCH`` each): each lane's pilot (:func:`pilot`), so that a
    point and its neighbours share the panel grid and the momentum scale, and their quadrature
    errors cancel in the indicators.  A lane's result never depends on the other lanes."""
    ta = _integrator(heyoka_tolerance(tol))
    rules = _rules(res, p)
    pilot_steps, scales = given
    n_chunks = max(1, math.ceil(tau / CHUNK_TIME))
    n_panels = _panel_grid(pilot_steps, tau, min(tau, PILOT_TIME), res.panel_steps, n_chunks)
    widths = tau / n_panels
    per_chunk = n_panels // n_chunks
    _set_lanes(ta, block, np.array([[pend.alpha] * BATCH, [pend.beta] * BATCH, scales]))
    ld = np.zeros(BATCH)
    ok = np.ones(BATCH, dtype=bool)
    steps = np.zeros(BATCH, dtype=np.int64)
    split = SPLIT * res.panel_steps
    for c in range(n_chunks):
        k0 = per_chunk * c
        k1 = per_chunk * (c + 1)
        t_end = np.where(ok, tau if c == n_chunks - 1 else k1 * widths, ta.time)
        left = max_steps - int(steps.max())
        if left <= 0:
            ok &= np.asarray(ta.time) >= t_end
            break
        c_out = ta.propagate_until(t_end, max_steps=left, c_output=True)[0]
        steps += np.array([r[3] for r in ta.propagate_res], dtype=np.int64)
        ok &= _outcomes_ok(ta) & np.all(np.isfinite(ta.state), axis=0)
        if not ok.any() or c_out is None:
            break
        st, halves, counts = _node_states(c_out.times, c_out.tcs, k0, k1, widths, split, rules[0])
        counts[~ok] = 0
        _quadrature(st, halves, counts, scales, pend.alpha, pend.beta, p, rules, KAPPA, KAPPA_HERMITE, ld)
    final = np.array(ta.state)
    final[4:] *= scales
    status = np.where(ok, SUCCESS, np.where(steps >= max_steps, MAX_STEPS, NOT_FINITE))
    return ld, final, status, steps


def integrate_ld_fast(pend, states, tau, p, tol, *, max_steps=1_000_000, workers=None, pilot_of=None,
                      quadrature=None):
    """Fast-mode LD of each state (already validated, shape (n, 4)).

    Parameters
    ----------
    pend : DoublePendulum
    states : ndarray, shape (n, 4)
    tau, p : float
        Integration time and exponent of the LD (:func:`ldpend.lagrangian_descriptor`).
    tol : float
        The mode's tolerance, ``min(rtol, atol)`` (heyoka integrates at :func:`heyoka_tolerance` of it).
    max_steps : int
        Cap on Taylor steps per trajectory.
    workers : int, optional
        Threads the batches of ``BATCH`` states run in (default: numba's thread count; heyoka and the
        kernels release the GIL).
    pilot_of : array of n ints, optional
        State ``i`` takes the panel grid and momentum scale of the pilot of state ``pilot_of[i]``
        (:func:`pilot`) instead of its own, e.g. a neighbour its centre's, so that the quadrature
        errors of a point and its neighbours cancel in the indicators.
    quadrature : Resolution, optional
        The quadrature's resolution (default: :func:`resolution` of ``tol``).

    Returns
    -------
    ``(ld, final, stats, energy_drift)`` as :func:`ldpend.descriptors.integrate_ld`.
    """
    from concurrent.futures import ThreadPoolExecutor

    n = states.shape[0]
    res = resolution(tol) if quadrature is None else quadrature
    if not isinstance(res, Resolution):
        raise ValueError(f"quadrature must be a ldpend.fast.Resolution, got {type(res).__name__}")
    if pilot_of is None:
        pilot_of = np.arange(n)
    pilot_of = np.asarray(pilot_of)
    if pilot_of.shape != (n,) or pilot_of.dtype.kind not in "iu" or np.any((pilot_of < 0) | (pilot_of >= n)):
        raise ValueError(f"pilot_of must be {n} indices into states")
    leaders, where = np.unique(pilot_of, return_inverse=True)
    steps_l, scales_l = pilot(pend, states[leaders], tau, tol, max_steps)
    given_steps, given_scales = steps_l[where], scales_l[where]
    blocks = []
    for start in range(0, n, BATCH):
        block, _ = _padded(states, start)  # padding lanes repeat the last state
        blocks.append((block, (_padded(given_steps, start)[0], _padded(given_scales, start)[0])))
    workers = nb.get_num_threads() if workers is None else int(workers)
    workers = max(1, min(workers, len(blocks)))

    def run(bg):
        return _batch(pend, bg[0], float(tau), p, tol, max_steps, res, bg[1])

    with _kernels_ready():
        if workers == 1 or len(blocks) == 1:
            results = [run(blocks[0])]
            _compiled.set()
            results += [run(bg) for bg in blocks[1:]]
        else:
            results = [run(blocks[0])]  # compiles once, before the threads start
            _compiled.set()
            with ThreadPoolExecutor(max_workers=workers) as pool:
                results += list(pool.map(run, blocks[1:]))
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


def reference_ld(pend, states, tau=700.0, p=0.5):
    """Converged LDs: the fast mode at tol :data:`REFERENCE_TOL` with the fine quadrature
    :data:`REFERENCE_RESOLUTION`.

    How we know it converged: ``benchmarks/fast_ld.py --part accuracy`` compares it with a second
    reference (tol 1e-14, panels of two steps, 8 nodes) and with the paper's mode at rtol 1e-13
    (another integrator, another quadrature) on its regular orbits.  Chaotic orbits have no
    converged LD at tau = 700 (their LD changes by ~1 % with any change of method).  Raises
    :class:`ldpend.IntegrationError` if a trajectory fails.
    """
    from . import _validate
    from .integrate import IntegrationError

    states = _validate.states_2d("states", states)
    ld, _, stats, _ = integrate_ld_fast(pend, states, _validate.positive_scalar("tau", tau),
                                        _validate.ld_exponent(p), REFERENCE_TOL, quadrature=REFERENCE_RESOLUTION)
    if np.any(stats[:, 0] != SUCCESS):
        raise IntegrationError(f"reference_ld: rows {np.flatnonzero(stats[:, 0] != SUCCESS).tolist()} failed")
    return ld


def reference_indicators(pend, energy, theta1, p1, tau=700.0, spacing=1e-4, p=0.5, tol=1e-12,
                         quadrature=Resolution(2.0, 8, 12)):
    """Converged D, R, C, S (:func:`ldpend.indicators_from_ld`) of points of Σ(``energy``): the fast
    mode at tolerance ``tol`` with the quadrature ``quadrature``, each neighbour on its centre's
    pilot as :func:`ldpend.chaos_indicators` has it.  Meaningful for regular orbits only (see
    :func:`reference_ld`).  Returns the dict of :func:`ldpend.indicators_from_ld`."""
    from . import _validate
    from .indicators import indicators_from_ld
    from .section import neighbours, section_state

    energy = pend.check_energy(energy)
    theta1, p1 = _validate.section_points(theta1, p1)
    centre = section_state(pend, energy, theta1, p1)
    nb_states, valid = neighbours(pend, energy, theta1, p1, spacing)
    n = theta1.size
    states = np.concatenate([centre, nb_states[valid]])
    pilot_of = np.concatenate([np.arange(n), np.nonzero(valid)[0]])
    ld, _, stats, _ = integrate_ld_fast(pend, states, float(tau), p, tol, pilot_of=pilot_of, quadrature=quadrature)
    ld_nb = np.full(valid.shape, np.nan)
    ld_nb[valid] = ld[n:]
    return indicators_from_ld(ld[:n], ld_nb, spacing, valid)
