r"""Cusp-aware quadrature of :math:`\int |f(t)|^p\,dt` from values of a smooth ``f`` on panels.

Used by the fast LD mode (:mod:`ldpend.fast`).  The time axis is cut into panels; on each panel
the values and time derivatives of the four components of the vector field are known at the
``n`` Gauss--Legendre nodes (from the integrator's Taylor polynomials).  For each component:

* **Plain panels** (all node values of one sign and ``min|f| >= kappa max|f|``): the
  ``n``-point Gauss--Legendre rule on :math:`|f|^p`, which is analytic there.
* **Hermite panels** (all node values of one sign, ``lam max|f| <= min|f| < kappa max|f|``): the
  ``2n``-point Gauss--Legendre rule on :math:`|P|^p`, P the Hermite interpolant below, without
  looking for zeros (:func:`hermite_gauss`).
* **Careful panels** (a sign change among the nodes, or ``min|f| < lam max|f|``: a zero of ``f``
  inside or just outside the panel), :func:`careful_batch`: ``f`` is replaced by its Hermite
  interpolating polynomial ``P`` through the node values and derivatives (degree ``2n - 1``, so
  its error falls as fast as the Gauss rule's), the real zeros of ``P`` in ``[-1 - eta, 1 + eta]``
  are bracketed on a scan and refined by safeguarded Newton, and :math:`\int |P|^p` is summed over
  the pieces between zeros with Gauss--Jacobi rules whose weight :math:`(1 \mp x)^p` carries the
  cusp at a zero end.  A zero just outside the panel (at distance ``d`` from its end) is handled
  by a geometric mesh graded towards that end (pieces ``d, 2d, 4d, ...``), so every piece sees
  the singularity at least one piece width away.
* **Near-zero minima**: where ``|P|`` dips towards zero without crossing it (a pair of complex
  zeros ``xc +- i w`` close to the real axis), :math:`|P|^p` is analytic but varies on the scale
  ``w``; the panel is cut at ``xc`` and the pieces are graded towards it in the same way.
  (Without this, a dip with ``w`` ~ 0.05 costs the Gauss rule on the whole panel a relative error
  of ~1e-3 on that panel, enough to move a regular orbit's LD by 1e-6.)

Panel coordinates are ``x`` in ``[-1, 1]``; all functions return integrals over ``x`` (the caller
multiplies by half the panel width).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

#: Width (in panel coordinates, the panel being [-1, 1]) of the margins searched for zeros outside
#: the panel, and the number of pieces each margin is scanned in.
ETA = 0.5
N_MARGIN = 1
#: A minimum of |P| that does not cross zero is a break point when the complex zeros of its local
#: quadratic lie closer than this to the real axis (panel coordinates).
W_NEAR = 2.0

def _hermite_conditions(xn):
    """The Hermite interpolation conditions on the monomials x^k, k < 2n, at the nodes ``xn``: rows
    ``xn^k`` (values) then ``k xn^(k-1)`` (derivatives), so that ``H @ coef = [f(xn), f'(xn)]``."""
    k = np.arange(2 * xn.size)
    return np.vstack([xn[:, None] ** k, k * xn[:, None] ** np.maximum(k - 1, 0)])

def rules(n_nodes: int, n_jacobi: int, p: float):
    """Node sets: Legendre nodes and weights, and four segment rules.

    Returns ``(xn, wn, vinv_t, hinv_t, tx, tw)`` (``vinv_t``, ``hinv_t``: node data to monomial
    coefficients of the Lagrange and Hermite interpolants, ``coef = data @ minv_t``) where ``tx``, ``tw`` have shape (4, n_jacobi): rule 0 is
    Gauss--Legendre, rule 1 has the weight ``(1 + x)^p`` (zero at the left end), rule 2
    ``(1 - x)^p`` (zero at the right end), rule 3 both; weights are divided by the weight
    function at the nodes so every rule is applied as ``sum(w * |P(x)|^p)``.
    """
    from scipy.special import roots_jacobi

    xn, wn = np.polynomial.legendre.leggauss(n_nodes)
    # Monomial coefficients of the interpolant from the node values (c = vinv @ f), and of the
    # Hermite interpolant from values and derivatives (c = hinv @ [f, f']).
    vinv_t = np.ascontiguousarray(np.linalg.inv(np.vander(xn, increasing=True)).T)
    hinv_t = np.ascontiguousarray(np.linalg.inv(_hermite_conditions(xn)).T)
    tx = np.empty((4, n_jacobi))
    tw = np.empty((4, n_jacobi))
    for k, (a, b) in enumerate([(0.0, 0.0), (0.0, p), (p, 0.0), (p, p)]):
        if a == 0.0 and b == 0.0:
            x, w = np.polynomial.legendre.leggauss(n_jacobi)
        else:
            x, w = roots_jacobi(n_jacobi, a, b)  # weight (1 - x)^a (1 + x)^b
        tx[k] = x
        tw[k] = w / ((1.0 - x) ** a * (1.0 + x) ** b)
    return xn, wn, vinv_t, hinv_t, tx, tw

def hermite_gauss(n_nodes: int):
    r"""The ``2 n_nodes``-point Gauss--Legendre rule on the Hermite interpolant of node data.

    Returns ``(hx_t, hw)``: ``data @ hx_t`` are the values, at the ``2 n`` Gauss--Legendre nodes
    ``y_m``, of the Hermite interpolant P (degree ``2n - 1``) through the values and derivatives
    ``data = [f(x_1..n), f'(x_1..n)]`` at the ``n`` Gauss--Legendre nodes ``x`` (the layout of
    :func:`careful_batch`'s ``datas``), so that :math:`\int_{-1}^1 |P|^p \approx \sum_m hw_m
    |(data\,hx_t)_m|^p` without P's coefficients.  ``hx_t`` solves ``H^T hx_t = Y^T``, ``H`` the
    Hermite conditions on the monomials (:func:`_hermite_conditions`, as in :func:`rules`),
    ``Y[m, k] = y_m^k``.
    """
    xn, _ = np.polynomial.legendre.leggauss(n_nodes)
    y, hw = np.polynomial.legendre.leggauss(2 * n_nodes)
    hx_t = np.linalg.solve(_hermite_conditions(xn).T, (y[:, None] ** np.arange(2 * n_nodes)).T)
    return np.ascontiguousarray(hx_t), hw

@nb.njit(cache=True, error_model="numpy")
def powp(a, p):
    """``|a|**p`` with the common exponents done cheaply."""
    a = abs(a)
    if p == 0.5:
        return math.sqrt(a)
    if p == 1.0:
        return a
    return a**p

@nb.njit(cache=True, error_model="numpy")
def horner(c, x, nd):
    """The polynomial with the monomial coefficients ``c[:nd]`` (ascending) at ``x``."""
    r = 0.0
    for k in range(nd - 1, -1, -1):
        r = r * x + c[k]
    return r

@nb.njit(cache=True, error_model="numpy")
def horner_d(c, x, nd):
    """The derivative of the polynomial ``c[:nd]`` at ``x``."""
    r = 0.0
    for k in range(nd - 1, 0, -1):
        r = r * x + k * c[k]
    return r

@nb.njit(cache=True, error_model="numpy")
def horner_d2(c, x, nd):
    """The second derivative of the polynomial ``c[:nd]`` at ``x``."""
    r = 0.0
    for k in range(nd - 1, 1, -1):
        r = r * x + k * (k - 1) * c[k]
    return r

# Rows of the task arrays of :func:`careful_batch` (``fw``: floats, ``iw``: integers).
_TA, _TB, _TFA, _TFB, _TX, _TFX, _TDX, _TOUT, _MFA, _MFB, _MXA, _MXB, _TX0 = range(13)
_TC, _TKIND, _TACT, _MTASK = range(4)
#: Task kinds: a zero of P, a zero of P' (a minimum of |P|), an event already known (a zero at a scan point).
_ZERO, _DZERO, _KNOWN = 0, 1, 2

@nb.njit(cache=True)
def _task(fw, iw, t, c, kind, a, b, fa, fb):
    """Task ``t`` of :func:`_refine`: a zero of kind ``kind`` of interpolant ``c`` in [a, b] (its
    output is ``a`` until refined: the zero itself for a ``_KNOWN`` task, with ``a = b``); the
    first iterate is the secant point (a ``_KNOWN`` task has none), unless the caller sets
    ``fw[_TX0, t]`` to a better one."""
    iw[_TC, t] = c
    iw[_TKIND, t] = kind
    fw[_TA, t] = a
    fw[_TB, t] = b
    fw[_TFA, t] = fa
    fw[_TFB, t] = fb
    fw[_TOUT, t] = a
    if kind != _KNOWN:
        fw[_TX0, t] = a - fa * (b - a) / (fb - fa)

@nb.njit(cache=True, error_model="numpy")
def _refine(coefs, nd, fw, iw, t0, t1):
    """Refine the bracketed zeros of tasks ``t0 <= t < t1`` (kind ``_ZERO``: of P, ``_DZERO``: of P';
    ``_KNOWN`` tasks are skipped), P the polynomial of row ``iw[_TC, t]`` of ``coefs``, bracket
    ``[fw[_TA, t], fw[_TB, t]]`` with the values ``fw[_TFA, t]``, ``fw[_TFB, t]`` of opposite signs there;
    the zero goes to ``fw[_TOUT, t]``.

    Newton's method safeguarded by bisection, for each task: start at the secant point; at each
    iteration the bracket shrinks to the side of the sign change; a Newton step that stays in the
    bracket is taken, and the task stops when it is below 1e-9 (panel coordinates: Newton
    converges quadratically at a simple zero, so the point it returns is then within ~1e-16 of
    it); otherwise the bracket is bisected, and the task stops when it is below 1e-14; it also
    stops where P is exactly 0, and after 60 iterations.  The tasks run in lockstep (all Horner evaluations, then
    all updates, the updates written without branches): their iterations do not wait on each
    other's mispredicted branches.  Each task's arithmetic is its own, so its zero does not depend
    on the other tasks.
    """
    ta = fw[_TA]
    tb = fw[_TB]
    tfa = fw[_TFA]
    xs = fw[_TX]
    fxs = fw[_TFX]
    dxs = fw[_TDX]
    out = fw[_TOUT]
    tc = iw[_TC]
    kind = iw[_TKIND]
    act = iw[_TACT]
    na = 0
    for t in range(t0, t1):
        if kind[t] == _KNOWN:
            continue
        xs[t] = fw[_TX0, t]
        act[na] = t
        na += 1
    for _ in range(60):
        if na == 0:
            break
        for u in range(na):
            t = act[u]
            c = tc[t]
            x = xs[t]
            if kind[t] == _DZERO:  # P' and P'' (the operations of horner_d and horner_d2)
                r = 0.0
                for k in range(nd - 1, 0, -1):
                    r = r * x + k * coefs[c, k]
                r2 = 0.0
                for k in range(nd - 1, 1, -1):
                    r2 = r2 * x + k * (k - 1) * coefs[c, k]
                fxs[u] = r
                dxs[u] = r2
            else:  # P and P' in one pass
                fx = coefs[c, nd - 1]
                dx = 0.0
                for k in range(nd - 2, -1, -1):
                    dx = dx * x + fx
                    fx = fx * x + coefs[c, k]
                fxs[u] = fx
                dxs[u] = dx
        nn = 0
        for u in range(na):
            t = act[u]
            x = xs[t]
            fx = fxs[u]
            dx = dxs[u]
            zero = fx == 0.0
            same = (fx > 0.0) == (tfa[t] > 0.0)
            a = x if same else ta[t]
            b = tb[t] if same else x
            tfa[t] = fx if same else tfa[t]
            step = fx / dx
            xn = x - step
            # (not strict: once x is a bracket end, the converged Newton step may land on it)
            newton = (dx != 0.0) & (a <= xn) & (xn <= b)
            xn = xn if newton else 0.5 * (a + b)
            done = zero | (newton & (abs(step) < 1e-9)) | ((not newton) & (b - a < 1e-14))
            out[t] = x if zero else xn
            ta[t] = a
            tb[t] = b
            xs[t] = xn
            act[nn] = t
            nn += 0 if done else 1
        na = nn
    for u in range(na):
        out[act[u]] = xs[act[u]]

@nb.njit(cache=True, error_model="numpy")
def _rule(coef, tx, tw, k, a, b, p, work, nd, nq):
    """Rule ``k`` of :func:`rules` (``nq`` nodes) applied to |P|^p on [a, b], P the polynomial
    ``coef[:nd]`` (Horner run across the nodes at once)."""
    half = 0.5 * (b - a)
    top = coef[nd - 1]
    for m in range(nq):
        work[0, m] = a + half * (tx[k, m] + 1.0)
        work[1, m] = top
    for d in range(nd - 2, -1, -1):
        c = coef[d]
        for m in range(nq):
            work[1, m] = work[1, m] * work[0, m] + c
    s = 0.0
    for m in range(nq):
        s = tw[k, m] * powp(work[1, m], p) + s
    return half * s

@nb.njit(cache=True, error_model="numpy")
def _segment(coef, tx, tw, a, b, ra, rb, dl, dr, p, work, nd, nq):
    """Integral of |P|^p on [a, b].

    ``ra``/``rb``: a zero of P sits at that end (its cusp goes into a Gauss--Jacobi weight);
    ``dl``/``dr``: distance from that end to the next zero beyond it (inf if none).  A zero
    beyond an end closer than half the segment gets a mesh graded towards that end: pieces
    whose width equals their distance to the zero (``d, 2d, 4d, ...``).
    """
    total = 0.0
    lo = a
    hi = b
    s = a - dl
    while lo - s < 0.5 * (hi - lo):
        w = lo - s
        k = 1 if (ra and lo == a) else 0
        total += _rule(coef, tx, tw, k, lo, lo + w, p, work, nd, nq)
        lo += w
    s = b + dr
    while s - hi < 0.5 * (hi - lo):
        w = s - hi
        k = 2 if (rb and hi == b) else 0
        total += _rule(coef, tx, tw, k, hi - w, hi, p, work, nd, nq)
        hi -= w
    k = (1 if (ra and lo == a) else 0) + (2 if (rb and hi == b) else 0)
    total += _rule(coef, tx, tw, k, lo, hi, p, work, nd, nq)
    return total

@nb.njit(cache=True, error_model="numpy")
def _add_event(ev, ne, x, w):
    """Append a zero (``w = 0``) or a near-zero minimum (``w > 0``) at ``x`` to the sorted events.

    ``ev[0, :]`` holds positions, ``ev[1, :]`` widths.  Zeros within 1e-12 of a panel end snap to it.
    """
    if w == 0.0:
        if abs(x + 1.0) < 1e-12:
            x = -1.0
        elif abs(x - 1.0) < 1e-12:
            x = 1.0
    q = ne
    while q > 0 and ev[0, q - 1] > x:
        q -= 1
    if w == 0.0 and q > 0 and ev[0, q - 1] == x and ev[1, q - 1] == 0.0:
        return ne  # the same zero found twice (at a scan point)
    for t in range(ne - 1, q - 1, -1):
        ev[0, t + 1] = ev[0, t]
        ev[1, t + 1] = ev[1, t]
    ev[0, q] = x
    ev[1, q] = w
    return ne + 1

@nb.njit(cache=True, error_model="numpy")
def _scan_point(xn, q):
    """Point q of the scan: N_MARGIN + 1 points on [-1 - ETA, -1], the nodes, N_MARGIN + 1 on [1, 1 + ETA]."""
    n = xn.size
    if q <= N_MARGIN:
        return -1.0 - ETA + q * (ETA / N_MARGIN)
    if q <= N_MARGIN + n:
        return xn[q - N_MARGIN - 1]
    return 1.0 + (q - N_MARGIN - n - 1) * (ETA / N_MARGIN)

@nb.njit(cache=True, error_model="numpy")
def _reach(ev, ne, x, left, skip_zero_at_x):
    """Distance from ``x`` to the nearest event on its left (``left``) or right: |x - x_e| for a
    zero, the distance to the complex zero, hypot(x - x_e, w_e), for a near-zero minimum."""
    d = np.inf
    for e in range(ne):
        xe = ev[0, e]
        we = ev[1, e]
        if (left and xe > x) or (not left and xe < x):
            continue
        if skip_zero_at_x and xe == x and we == 0.0:
            continue
        dx = x - xe
        d = min(d, abs(dx) if we == 0.0 else math.sqrt(dx * dx + we * we))
    return d

@nb.njit(cache=True, error_model="numpy")
def _ch(fa, da, fb, db, h):
    """``c h``, ``c`` the coefficient of s (1 - s) in the derivative of the cubic Hermite
    interpolant of (fa, da, fb, db) on an interval of width ``h`` (:func:`_hidden_pair`)."""
    return 6.0 * (fb - fa) - 3.0 * (da + db) * h

@nb.njit(cache=True, error_model="numpy")
def _s_shape_possible(fa, da, fb, db, h):
    """:func:`_hidden_pair`'s first test on a scan interval of width ``h`` (no division: it runs
    on every interval): P' keeps its sign at both ends, but the cubic's derivative may not."""
    ch = _ch(fa, da, fb, db, h)
    return (da * db > 0.0) & (ch * da < 0.0) & (abs(db - da) * h < abs(ch))

@nb.njit(cache=True, error_model="numpy")
def _hidden_pair(xa, fa, da, xb, fb, db):
    """Where to split the scan interval [xa, xb] when P' may vanish twice inside it (NaN if not).

    P' has the same sign at both ends, but the derivative of the cubic Hermite interpolant of
    (fa, da, fb, db) on [xa, xb], the quadratic q(s) = da (1 - s) + db s + c s (1 - s) with
    c = 6 (fb - fa) / (xb - xa) - 3 (da + db), reaches the other sign at its vertex s* in (0, 1):
    P probably has a minimum and a maximum between the scan points (an S-shape: up to three
    zeros, or a near-zero extremum, that no sign change of P or P' at the scan points reveals).
    Split at xa + s* (xb - xa), the cubic's inflection point, each half then has one of them.
    """
    h = xb - xa
    # one branch, rarely taken, and no division before it (the test runs on every scan interval)
    if not _s_shape_possible(fa, da, fb, db, h):
        return np.nan
    c = _ch(fa, da, fb, db, h) / h
    s = 0.5 + 0.5 * (db - da) / c
    qs = da + (db - da) * s + c * s * (1.0 - s)
    if (qs > 0.0) == (da > 0.0):
        return np.nan
    return xa + s * (xb - xa)

@nb.njit(cache=True, error_model="numpy")
def _cubic_zero(xa, fa, da, xb, fb, db, x_secant):
    """A first iterate for the zero of P in [xa, xb] (P(xa), P(xb) of opposite signs): two Newton
    steps, from the secant point, on the cubic Hermite interpolant of (fa, da, fb, db), which
    is P to O(h^4) there (the secant point is only O(h^2)); the secant point if they leave the
    bracket.  :func:`_refine` then needs fewer iterations on P itself."""
    h = xb - xa
    ha = da * h
    hb = db * h
    s = (x_secant - xa) / h
    for _ in range(2):
        s2 = s * s
        val = fa * (2.0 * s2 * s - 3.0 * s2 + 1.0) + ha * (s2 * s - 2.0 * s2 + s) + fb * (3.0 * s2 - 2.0 * s2 * s) \
            + hb * (s2 * s - s2)
        der = (fa - fb) * (6.0 * s2 - 6.0 * s) + ha * (3.0 * s2 - 4.0 * s + 1.0) + hb * (3.0 * s2 - 2.0 * s)
        s = s - val / der if der != 0.0 else -1.0
    return xa + s * h if 0.0 < s < 1.0 else x_secant

@nb.njit(cache=True, error_model="numpy")
def _quadratic_zero(xa, fa, da, xb, fb, db, x_secant):
    """A first iterate for the zero of P' in [xa, xb] (P'(xa), P'(xb) of opposite signs): the zero
    in (0, 1) of the derivative of the cubic Hermite interpolant of (fa, da, fb, db), the quadratic
    q(s) = da (1 - s) + db s + c s (1 - s) of :func:`_hidden_pair`, by two Newton steps from the
    secant point; the secant point if they leave the interval."""
    h = xb - xa
    c = 6.0 * (fb - fa) / h - 3.0 * (da + db)
    s = (x_secant - xa) / h
    for _ in range(2):
        val = da + (db - da) * s + c * s * (1.0 - s)
        der = db - da + c * (1.0 - 2.0 * s)
        s = s - val / der if der != 0.0 else -1.0
    return xa + s * h if 0.0 < s < 1.0 else x_secant

@nb.njit(cache=True, error_model="numpy")
def _scan_item_possible(fa, da, fb, db):
    """True exactly where :func:`_scan_step` records an item on an interval with these end values
    (its three cases, written without branches): elsewhere it does nothing."""
    pa = fa > 0.0
    qa = da > 0.0
    return (fa == 0.0) | ((fb != 0.0) & (pa != (fb > 0.0))) | (
        (fb != 0.0) & (da != 0.0) & (db != 0.0) & (qa != (db > 0.0)) & (qa != pa))

@nb.njit(cache=True, error_model="numpy")
def _scan_step(fw, iw, items, c, ni, nt, n_min, xa, fa, da, xb, fb, db):
    """One interval [xa, xb] of :func:`careful_batch`'s scan of interpolant ``c``: record at most
    one item (a zero at xa, a bracketed zero of P, or a minimum of |P|) and its task; returns the
    new counts ``(ni, nt, n_min)`` of items of ``c``, tasks, and minima."""
    if fa == 0.0:
        _task(fw, iw, nt, c, _KNOWN, xa, xa, 0.0, 0.0)
        items[c, ni] = nt
        return ni + 1, nt + 1, n_min
    if fb != 0.0 and (fa > 0.0) != (fb > 0.0):
        _task(fw, iw, nt, c, _ZERO, xa, xb, fa, fb)
        fw[_TX0, nt] = _cubic_zero(xa, fa, da, xb, fb, db, fw[_TX0, nt])
        items[c, ni] = nt
        return ni + 1, nt + 1, n_min
    if fb != 0.0 and da != 0.0 and db != 0.0 and (da > 0.0) != (db > 0.0) and (da > 0.0) != (fa > 0.0):
        # |P| decreases at xa and P' changes sign before xb, P keeping its sign: a minimum
        _task(fw, iw, nt, c, _DZERO, xa, xb, da, db)
        fw[_TX0, nt] = _quadratic_zero(xa, fa, da, xb, fb, db, fw[_TX0, nt])
        iw[_MTASK, n_min] = nt
        fw[_MXA, n_min] = xa
        fw[_MXB, n_min] = xb
        fw[_MFA, n_min] = fa
        fw[_MFB, n_min] = fb
        items[c, ni] = -1 - n_min
        return ni + 1, nt + 1, n_min + 1
    return ni, nt, n_min

@nb.njit(cache=True)
def workspace(n_calls, n_data, n_nodes, n_jacobi):
    """Work arrays for :func:`careful_batch` with up to ``n_calls`` interpolants of ``n_data``
    coefficients on ``n_nodes`` nodes (rules of ``n_jacobi`` nodes): ``(coefs, scan, ev, items,
    n_items, fw, iw, rule_work, sx, out)``; the results are in ``out[:nc]``.  ``scan[:, c]``:
    interpolant c's scan (:func:`_start`: P at the scan points ``sx``, then P' there, then the mask
    of the scan intervals that may hold an item)."""
    n_pts = n_nodes + 2 + 2 * N_MARGIN
    # a scan interval gives two items at most (split by _hidden_pair), each item one task and
    # two more for a minimum that crosses zero, and two events
    n_tasks = n_calls * 6 * n_pts
    return (np.empty((n_calls, n_data)), np.zeros((2 * n_pts + 1, n_calls)), np.empty((2, 4 * n_pts)),
            np.empty((n_calls, 2 * n_pts), dtype=np.int64), np.empty(n_calls, dtype=np.int64),
            np.empty((13, n_tasks)), np.empty((4, n_tasks), dtype=np.int64), np.empty((2, n_jacobi)),
            np.empty(n_pts), np.empty(n_calls))

@nb.njit(cache=True, error_model="numpy")
def _start(minv_t, datas, nc, coefs, scan, sx, n, nd):
    """:func:`careful_batch`'s first stages: the monomial coefficients ``coefs[c] = datas[c] @
    minv_t`` and each interpolant's scan, ``scan[:, c]`` (``n_pts`` scan points ``sx``): P at the
    scan points (rows ``q < n_pts``: by Horner at the margins' points, the data at the nodes), P'
    there (rows ``n_pts + q``: by Horner at the margins, at the nodes the data (Hermite) or
    Horner), and in row ``2 n_pts`` the mask of the scan intervals that may hold an item (bit q
    for [sx[q - 1], sx[q]]: :func:`_scan_item_possible` or :func:`_s_shape_possible`, both
    without branches, true on few intervals; on the others :func:`careful_batch` has nothing to
    do), as an exact double."""
    n_pts = n + 2 + 2 * N_MARGIN
    nm = N_MARGIN + 1
    hermite = nd == 2 * n
    for c in range(nc):
        for k in range(nd):
            coefs[c, k] = 0.0
        for m in range(nd):
            dm = datas[c, m]
            for k in range(nd):
                coefs[c, k] = minv_t[m, k] * dm + coefs[c, k]
    for c in range(nc):
        for q in range(n_pts):
            if q < nm or q > N_MARGIN + n:  # a margin's point
                x = sx[q]
                f = coefs[c, nd - 1]
                d = (nd - 1) * coefs[c, nd - 1]
                for k in range(nd - 2, -1, -1):
                    f = f * x + coefs[c, k]
                for k in range(nd - 2, 0, -1):
                    d = d * x + k * coefs[c, k]
            else:  # a node: P and (Hermite data) P' are given
                f = datas[c, q - nm]
                d = datas[c, n + q - nm] if hermite else horner_d(coefs[c], sx[q], nd)
            scan[q, c] = f
            scan[n_pts + q, c] = d
        mask = 0
        for q in range(1, n_pts):
            fa = scan[q - 1, c]
            da = scan[n_pts + q - 1, c]
            fb = scan[q, c]
            db = scan[n_pts + q, c]
            flag = _scan_item_possible(fa, da, fb, db) | _s_shape_possible(fa, da, fb, db, sx[q] - sx[q - 1])
            mask += np.int64(flag) << q
        scan[2 * n_pts, c] = mask


@nb.njit(cache=True, error_model="numpy")
def careful_batch(minv_t, datas, nc, xn, tx, tw, p, ws):
    """Integrals over [-1, 1] of |P_c|^p for ``c < nc``, P_c the interpolant with monomial
    coefficients ``datas[c] @ minv_t``; the results go to ``ws[-1][:nc]`` (``ws``: :func:`workspace`).

    ``minv_t`` is :func:`rules`' ``vinv_t`` (``datas[c]``: the values at the nodes ``xn``, P of
    degree n - 1) or ``hinv_t`` (``datas[c]``: values then derivatives d/dx at the nodes, Hermite P
    of degree 2n - 1).  The scan points are ``N_MARGIN`` pieces of each margin of width
    ``ETA``, the panel ends and the nodes.  Events on the scan range are found as follows: a
    zero of P where P changes sign between scan points; and, between scan points where it does
    not, a minimum of |P| (a zero of P' bracketed by a sign change), which gives either two
    close zeros (it crosses zero) or a *near-zero minimum* at ``xc`` with width ``w``, the
    imaginary part of the complex pair of zeros of P's local quadratic (``w < W_NEAR``): there
    |P|^p is analytic but varies on the scale ``w``, so Gauss rules on the whole panel would
    converge slowly.  Zeros and minima are refined by safeguarded Newton (:func:`_refine`, all
    the zeros of the batch in lockstep: first those of P and P' bracketed by the scan, then the
    two zeros of each minimum that crosses zero).  The panel is cut at the events inside it; a
    piece whose end is a zero gets the Gauss--Jacobi weight there, and each piece is graded
    (:func:`_segment`) towards the nearest event beyond each of its ends (at distance ``w`` for
    a minimum at the end itself).  Each result depends on its own ``datas[c]`` only.
    """
    coefs, scan, ev, items, n_items, fw, iw, rule_work, sx, out = ws
    n = xn.size
    nd = datas.shape[1]
    nq = tx.shape[1]
    n_pts = n + 2 + 2 * N_MARGIN
    for q in range(n_pts):
        sx[q] = _scan_point(xn, q)
    # the coefficients and the scans: P and P' at the scan points, and which intervals between them
    # may hold an item
    _start(minv_t, datas, nc, coefs, scan, sx, n, nd)
    # The scan: each interval between scan points (split in two where _hidden_pair finds an
    # S-shape) gives at most one item, in order: a zero at its left end (a _KNOWN task), a
    # bracketed zero of P (a _ZERO task), or a minimum of |P| (a _DZERO task, listed as item
    # -1 - m, m its number; fw's _M* rows keep its ends): see _scan_step.  Only the intervals of
    # the scan's mask run (on the others both _hidden_pair and _scan_step do nothing), in order.
    nt = 0
    n_min = 0
    for c in range(nc):
        ni = 0
        mask = np.int64(scan[2 * n_pts, c])
        for q in range(1, n_pts):
            if not (mask >> q) & 1:
                continue
            xa = sx[q - 1]
            fa = scan[q - 1, c]
            da = scan[n_pts + q - 1, c]
            xb = sx[q]
            fb = scan[q, c]
            db = scan[n_pts + q, c]
            xm = _hidden_pair(xa, fa, da, xb, fb, db)
            if xm == xm:  # (not NaN) an S-shape between the scan points: first [xa, xm]
                fm = horner(coefs[c], xm, nd)
                dm = horner_d(coefs[c], xm, nd)
                ni, nt, n_min = _scan_step(fw, iw, items, c, ni, nt, n_min, xa, fa, da, xm, fm, dm)
                xa = xm
                fa = fm
                da = dm
            ni, nt, n_min = _scan_step(fw, iw, items, c, ni, nt, n_min, xa, fa, da, xb, fb, db)
        xa = sx[n_pts - 1]
        fa = scan[n_pts - 1, c]
        da = scan[2 * n_pts - 1, c]
        if fa == 0.0:  # a zero at the last scan point (_scan_step's first case)
            ni, nt, n_min = _scan_step(fw, iw, items, c, ni, nt, n_min, xa, fa, da, xa, fa, da)
        n_items[c] = ni
    _refine(coefs, nd, fw, iw, 0, nt)
    # The minima: P at the zero xc of P'.  If it has crossed zero, its two zeros (on each side of
    # xc) are new tasks (_MTASK becomes -1 - the first of them); if not, the width w of the
    # near-zero minimum goes to _MFA (inf: not near enough to zero).
    nt2 = nt
    for m in range(n_min):
        t = iw[_MTASK, m]
        c = iw[_TC, t]
        xc = fw[_TOUT, t]
        fc = horner(coefs[c], xc, nd)
        fa = fw[_MFA, m]
        if fc == 0.0 or (fc > 0.0) != (fa > 0.0):
            _task(fw, iw, nt2, c, _ZERO, fw[_MXA, m], xc, fa, fc)
            _task(fw, iw, nt2 + 1, c, _ZERO, xc, fw[_MXB, m], fc, fw[_MFB, m])
            iw[_MTASK, m] = -1 - nt2
            nt2 += 2
        else:
            d2 = horner_d2(coefs[c], xc, nd)
            w = math.sqrt(abs(2.0 * fc / d2)) if d2 != 0.0 else np.inf
            fw[_MFA, m] = w if w < W_NEAR else np.inf
    if nt2 > nt:
        _refine(coefs, nd, fw, iw, nt, nt2)
    # Per interpolant: the events, sorted, then the pieces between -1, the events inside the
    # panel, and 1.
    for c in range(nc):
        ne = 0
        for s in range(n_items[c]):
            it = items[c, s]
            if it >= 0:
                ne = _add_event(ev, ne, fw[_TOUT, it], 0.0)
                continue
            m = -1 - it
            t = iw[_MTASK, m]
            if t < 0:
                ne = _add_event(ev, ne, fw[_TOUT, -1 - t], 0.0)
                ne = _add_event(ev, ne, fw[_TOUT, -t], 0.0)
            elif fw[_MFA, m] < np.inf:
                ne = _add_event(ev, ne, fw[_TOUT, t], fw[_MFA, m])
        total = 0.0
        a = -1.0
        q = 0
        while q < ne and ev[0, q] <= -1.0:
            q += 1
        while True:
            b = ev[0, q] if q < ne and ev[0, q] < 1.0 else 1.0
            if b > a:
                ra = _reach(ev, ne, a, False, False) == 0.0
                rb = _reach(ev, ne, b, True, False) == 0.0
                dl = _reach(ev, ne, a, True, True)
                dr = _reach(ev, ne, b, False, True)
                total += _segment(coefs[c], tx, tw, a, b, ra, rb, dl, dr, p, rule_work, nd, nq)
            if b == 1.0:
                break
            a = b
            q += 1
        out[c] = total

@nb.njit(cache=True, error_model="numpy")
def careful(minv_t, data, xn, tx, tw, p):
    """:func:`careful_batch` for one interpolant (``data``: its node data): the integral over
    [-1, 1] of |P|^p."""
    ws = workspace(1, data.size, xn.size, tx.shape[1])
    careful_batch(minv_t, data.reshape((1, data.size)), 1, xn, tx, tw, p, ws)
    return ws[-1][0]
