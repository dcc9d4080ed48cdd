r"""Cusp-aware quadrature of :math:`\int |f(t)|^p\,dt` from values of a smooth ``f`` on panels.

Used by the fast LD mode (:mod:`ldpend.fast`).  The time axis is cut into panels of equal width;
on each panel the exact values of the four components of the vector field are known at the
``n`` Gauss--Legendre nodes (the integrator's dense output evaluated there).  For each component:

* **Plain panels** (all node values of one sign and ``min|f| >= kappa max|f|``): the
  ``n``-point Gauss--Legendre rule on :math:`|f|^p`, which is analytic there.
* **Careful panels** (a sign change among the nodes, or a node value much smaller than the
  others: a zero of ``f`` inside or just outside the panel): ``f`` is replaced by its Hermite
  interpolating polynomial ``P`` through the node values and derivatives (degree ``2n - 1``,
  so its error falls as fast as the Gauss rule's), the real zeros
  of ``P`` in ``[-1 - eta, 1 + eta]`` are bracketed on the nodes and refined by the
  safeguarded Newton, and :math:`\int |P|^p` is summed over the pieces between zeros with
  Gauss--Jacobi rules whose weight :math:`(1 \mp x)^p` carries the cusp at a zero end.  A
  zero just outside the panel (at distance ``d`` from its end) is handled by a geometric mesh
  graded towards that end (pieces ``d, 2d, 4d, ...``), so every piece sees the singularity at
  least one piece width away.
* **Near-zero minima**: where ``|P|`` dips towards zero without crossing it (a pair of complex
  zeros ``xc +- i w`` close to the real axis), :math:`|P|^p` is analytic but varies on the
  scale ``w``; the panel is cut at ``xc`` and the pieces are graded towards it in the same way.
  (Without this, a dip with ``w`` ~ 0.05 costs the Gauss rule on the whole panel a relative
  error of ~1e-3 on that panel, enough to move a regular orbit's LD by 1e-6.)

Panel coordinates are ``x`` in ``[-1, 1]``; all functions return integrals over ``x`` (the
caller multiplies by half the panel width).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

#: Width (in panel coordinates, the panel being [-1, 1]) of the margins searched for zeros
#: outside the panel, and the number of pieces each margin is scanned in.
ETA = 0.75
N_MARGIN = 2
#: A minimum of |P| that does not cross zero is a break point when the complex zeros of its
#: local quadratic lie closer than this to the real axis (panel coordinates).
W_NEAR = 2.0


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
    k = np.arange(2 * n_nodes)
    herm = np.vstack([xn[:, None] ** k, k * xn[:, None] ** np.maximum(k - 1, 0)])
    hinv_t = np.ascontiguousarray(np.linalg.inv(herm).T)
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


@nb.njit(cache=True, inline="always", error_model="numpy")
def powp(a, p):
    """``|a|**p`` with the common exponents done cheaply."""
    a = abs(a)
    if p == 0.5:
        return math.sqrt(a)
    if p == 1.0:
        return a
    return a**p


@nb.njit(cache=True, inline="always", error_model="numpy")
def horner(c, x):
    """The polynomial with monomial coefficients ``c`` (ascending) at ``x``."""
    r = 0.0
    for k in range(c.size - 1, -1, -1):
        r = r * x + c[k]
    return r


@nb.njit(cache=True, inline="always", error_model="numpy")
def horner_d(c, x):
    """The derivative of the polynomial ``c`` at ``x``."""
    r = 0.0
    for k in range(c.size - 1, 0, -1):
        r = r * x + k * c[k]
    return r


@nb.njit(cache=True, inline="always", error_model="numpy")
def horner_d2(c, x):
    """The second derivative of the polynomial ``c`` at ``x``."""
    r = 0.0
    for k in range(c.size - 1, 1, -1):
        r = r * x + k * (k - 1) * c[k]
    return r


@nb.njit(cache=True, error_model="numpy")
def _root(c, deriv, a, b, fa, fb):
    """A zero of P (or of P' if ``deriv``) in [a, b], fa and fb of opposite signs.

    Newton's method safeguarded by bisection (the bracket shrinks at every iteration); stops
    when a Newton step inside the bracket is below 1e-14, or the bracket is (panel coordinates).
    """
    x = a - fa * (b - a) / (fb - fa)
    for _ in range(60):
        if deriv:
            fx = horner_d(c, x)
            dx = horner_d2(c, x)
        else:
            fx = c[c.size - 1]
            dx = 0.0
            for k in range(c.size - 2, -1, -1):
                dx = dx * x + fx
                fx = fx * x + c[k]
        if fx == 0.0:
            return x
        if (fx > 0.0) == (fa > 0.0):
            a = x
            fa = fx
        else:
            b = x
        if dx != 0.0:
            step = fx / dx
            xn = x - step
            if a <= xn <= b:
                if abs(step) < 1e-14:
                    return xn
                x = xn
                continue
        # Newton left the bracket (or P' = 0): bisect.  (The test above is not strict: once x
        # is a bracket end, the converged Newton step may land on it.)
        xn = 0.5 * (a + b)
        if b - a < 1e-14:
            return xn
        x = xn
    return x


@nb.njit(cache=True, inline="always", error_model="numpy")  # inlined into careful (see _segment)
def _rule(coef, tx, tw, k, a, b, p, work):
    """Rule ``k`` of :func:`rules` applied to |P|^p on [a, b] (Horner run across the nodes at once)."""
    half = 0.5 * (b - a)
    nq = tx.shape[1]
    top = coef[coef.size - 1]
    for m in range(nq):
        work[0, m] = a + half * (tx[k, m] + 1.0)
        work[1, m] = top
    for d in range(coef.size - 2, -1, -1):
        c = coef[d]
        for m in range(nq):
            work[1, m] = work[1, m] * work[0, m] + c
    s = 0.0
    for m in range(nq):
        s += tw[k, m] * powp(work[1, m], p)
    return half * s


# Inlined into careful, with _rule: the fast mode went from 47.4 to 43.8 ms per point in
# `python benchmarks/fast_ld.py --part cost` (same LDs bit for bit).
@nb.njit(cache=True, inline="always", error_model="numpy")
def _segment(coef, tx, tw, a, b, ra, rb, dl, dr, p, work):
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
        total += _rule(coef, tx, tw, k, lo, lo + w, p, work)
        lo += w
    s = b + dr
    while s - hi < 0.5 * (hi - lo):
        w = s - hi
        k = 2 if (rb and hi == b) else 0
        total += _rule(coef, tx, tw, k, hi - w, hi, p, work)
        hi -= w
    k = (1 if (ra and lo == a) else 0) + (2 if (rb and hi == b) else 0)
    total += _rule(coef, tx, tw, k, lo, hi, p, work)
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


@nb.njit(cache=True, inline="always", error_model="numpy")
def _scan_point(xn, q):
    """Point q of the scan: N_MARGIN + 1 points on [-1 - ETA, -1], the nodes, N_MARGIN + 1 on [1, 1 + ETA]."""
    n = xn.size
    if q <= N_MARGIN:
        return -1.0 - ETA + q * (ETA / N_MARGIN)
    if q <= N_MARGIN + n:
        return xn[q - N_MARGIN - 1]
    return 1.0 + (q - N_MARGIN - n - 1) * (ETA / N_MARGIN)


@nb.njit(cache=True, error_model="numpy")
def _minimum(coef, xa, xb, fa, fb, da, db, ev, ne):
    """A minimum of |P| in (xa, xb), where P keeps its sign at both ends (``fa``, ``fb``; ``da``,
    ``db``: P' there): if it crosses zero, add its two zeros to the events; if it does not but
    comes close (the pair of complex zeros ``xc +- i w`` of the local quadratic has
    ``w < W_NEAR``), add a near-zero minimum at ``xc`` of width ``w``.  The caller has checked
    that P' changes sign on (xa, xb) with |P| decreasing at xa."""
    if fa == 0.0 or fb == 0.0 or (fa > 0.0) != (fb > 0.0):
        return ne
    xc = _root(coef, True, xa, xb, da, db)
    fc = horner(coef, xc)
    if fc == 0.0 or (fc > 0.0) != (fa > 0.0):
        ne = _add_event(ev, ne, _root(coef, False, xa, xc, fa, fc), 0.0)
        return _add_event(ev, ne, _root(coef, False, xc, xb, fc, fb), 0.0)
    d2 = horner_d2(coef, xc)
    if d2 == 0.0:
        return ne
    w = math.sqrt(abs(2.0 * fc / d2))
    if w < W_NEAR:
        ne = _add_event(ev, ne, xc, w)
    return ne


@nb.njit(cache=True, inline="always", error_model="numpy")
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
def careful(minv_t, data, xn, tx, tw, p, coef, ev, work):
    """Integral over [-1, 1] of |P|^p, P the interpolant with monomial coefficients ``data @ minv_t``.

    ``minv_t`` is :func:`rules`' ``vinv_t`` (``data``: the values at the nodes ``xn``, P of
    degree n - 1) or ``hinv_t`` (``data``: values then derivatives d/dx at the nodes, Hermite P
    of degree 2n - 1).  The scan points are ``N_MARGIN`` pieces of each margin of width
    ``ETA``, the panel ends and the nodes.  Events on the scan range are found as follows: a
    zero of P where P changes sign between scan points; and, between scan points where it does
    not, a minimum of |P| (a zero of P' bracketed by a sign change), which gives either two
    close zeros (it crosses zero) or a *near-zero minimum* at ``xc`` with width ``w``, the
    imaginary part of the complex pair of zeros of P's local quadratic (``w < W_NEAR``): there
    |P|^p is analytic but varies on the scale ``w``, so Gauss rules on the whole panel would
    converge slowly.  Zeros and minima are refined by safeguarded Newton.  The panel is cut at
    the events inside it; a piece whose end is a zero gets the Gauss--Jacobi weight there, and
    each piece is graded (:func:`_segment`) towards the nearest event beyond each of its ends
    (at distance ``w`` for a minimum at the end itself).  ``coef`` (size of ``data``), ``ev``
    (shape (2, m), m at least ``2 * (xn.size + 2 * N_MARGIN + 2)``) and ``work`` (shape
    (5, m), m at least ``max(n_jacobi, 2 * N_MARGIN + 2)``) are work arrays.
    """
    nd = data.size
    n = xn.size
    for k in range(nd):
        coef[k] = 0.0
    for m in range(nd):
        dm = data[m]
        for k in range(nd):
            coef[k] += minv_t[m, k] * dm
    ne = 0
    n_pts = n + 2 + 2 * N_MARGIN
    hermite = nd == 2 * n
    # P and P' at the scan points (rows 2, 3, 4 of ``work``: x, P, P'; rows indexed directly,
    # which measured faster than taking row views): at the nodes from the data
    # (Hermite), at the 2 (N_MARGIN + 1) margin points by Horner passes over all of them at once
    # (the operations of horner and horner_d in the same order, so the values are the same bits).
    nm = N_MARGIN + 1
    for q in range(nm):
        work[2, q] = _scan_point(xn, q)
        work[2, nm + q] = _scan_point(xn, N_MARGIN + n + 1 + q)
    for q in range(2 * nm):
        work[3, q] = coef[nd - 1]
        work[4, q] = (nd - 1) * coef[nd - 1]
    for k in range(nd - 2, -1, -1):
        c = coef[k]
        for q in range(2 * nm):
            work[3, q] = work[3, q] * work[2, q] + c
    for k in range(nd - 2, 0, -1):
        c = k * coef[k]
        for q in range(2 * nm):
            work[4, q] = work[4, q] * work[2, q] + c
    xa = work[2, 0]
    fa = work[3, 0]
    da = work[4, 0]
    for q in range(1, n_pts):
        if q < nm:
            xb = work[2, q]
            fb = work[3, q]
            db = work[4, q]
        elif q <= N_MARGIN + n:  # a node: P and (Hermite data) P' are given
            xb = xn[q - nm]
            fb = data[q - nm]
            db = data[n + q - nm] if hermite else horner_d(coef, xb)
        else:
            r = q - n
            xb = work[2, r]
            fb = work[3, r]
            db = work[4, r]
        if fa == 0.0:
            ne = _add_event(ev, ne, xa, 0.0)
        elif fb != 0.0 and (fa > 0.0) != (fb > 0.0):
            ne = _add_event(ev, ne, _root(coef, False, xa, xb, fa, fb), 0.0)
        elif da != 0.0 and db != 0.0 and (da > 0.0) != (db > 0.0) and (da > 0.0) != (fa > 0.0):
            # |P| has a minimum between the scan points (tested here, not in the call: the test
            # fails for most pairs, and a call costs as much as the test)
            ne = _minimum(coef, xa, xb, fa, fb, da, db, ev, ne)
        xa = xb
        fa = fb
        da = db
    if fa == 0.0:
        ne = _add_event(ev, ne, xa, 0.0)
    # Pieces between -1, the events inside the panel, and 1.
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
            total += _segment(coef, tx, tw, a, b, ra, rb, dl, dr, p, work)
        if b == 1.0:
            break
        a = b
        q += 1
    return total
