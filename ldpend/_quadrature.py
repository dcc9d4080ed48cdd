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


@nb.njit(cache=True, error_model="numpy")
def _root(c, deriv, a, b, fa, fb):
    """A zero of P (or of P' if ``deriv``) in [a, b], fa and fb of opposite signs.

    Newton's method safeguarded by bisection (the bracket shrinks at every iteration); stops
    when the step is below 1e-14 (panel coordinates).
    """
    x = a - fa * (b - a) / (fb - fa)
    for _ in range(60):
        if deriv:
            fx = horner_d(c, x)
            dx = 0.0
            for k in range(c.size - 1, 1, -1):
                dx = dx * x + k * (k - 1) * c[k]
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
        xn = x - fx / dx if dx != 0.0 else 0.5 * (a + b)
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) < 1e-14:
            return xn
        x = xn
    return x


@nb.njit(cache=True, error_model="numpy")
def _rule(coef, tx, tw, k, a, b, p, work):
    """Rule ``k`` of :func:`rules` applied to |P|^p on [a, b] (Horner run across the nodes at once)."""
    half = 0.5 * (b - a)
    nq = tx.shape[1]
    xs = work[0]
    vals = work[1]
    top = coef[coef.size - 1]
    for m in range(nq):
        xs[m] = a + half * (tx[k, m] + 1.0)
        vals[m] = top
    for d in range(coef.size - 2, -1, -1):
        c = coef[d]
        for m in range(nq):
            vals[m] = vals[m] * xs[m] + c
    s = 0.0
    for m in range(nq):
        s += tw[k, m] * powp(vals[m], p)
    return half * s


@nb.njit(cache=True, error_model="numpy")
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
def _add_root(roots, nr, r):
    if abs(r + 1.0) < 1e-12:
        r = -1.0
    elif abs(r - 1.0) < 1e-12:
        r = 1.0
    if nr == 0 or r > roots[nr - 1]:
        roots[nr] = r
        nr += 1
    return nr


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
def _dip(coef, xa, xb, fa, fb, roots, nr):
    """If |P| has a minimum in (xa, xb) where P changes sign, add its two zeros to ``roots``
    (``fa``, ``fb``: P at xa, xb)."""
    if fa == 0.0 or fb == 0.0 or (fa > 0.0) != (fb > 0.0):
        return nr
    da = horner_d(coef, xa)
    db = horner_d(coef, xb)
    if da == 0.0 or db == 0.0 or (da > 0.0) == (db > 0.0) or (da > 0.0) == (fa > 0.0):
        return nr
    xc = _root(coef, True, xa, xb, da, db)
    fc = horner(coef, xc)
    if fc == 0.0 or (fc > 0.0) == (fa > 0.0):
        return nr
    r1 = _root(coef, False, xa, xc, fa, fc)
    r2 = _root(coef, False, xc, xb, fc, fb)
    q = nr
    while q > 0 and roots[q - 1] > r1:
        q -= 1
    for t in range(nr - 1, q - 1, -1):
        roots[t + 2] = roots[t]
    roots[q] = r1
    roots[q + 1] = r2
    return nr + 2


@nb.njit(cache=True, error_model="numpy")
def careful(minv_t, data, xn, tx, tw, p, coef, roots, work):
    """Integral over [-1, 1] of |P|^p, P the interpolant with monomial coefficients ``data @ minv_t``.

    ``minv_t`` is :func:`rules`' ``vinv_t`` (``data``: the values at the nodes ``xn``, P of
    degree n - 1) or ``hinv_t`` (``data``: values then derivatives d/dx at the nodes, Hermite P
    of degree 2n - 1).  Zeros are bracketed by a sign change of P on the scan points
    (``N_MARGIN`` pieces of each margin of width ``ETA``, and the nodes), or by a minimum of |P|
    that crosses zero (two close zeros) in a margin piece or, when P keeps its sign on the panel,
    next to the smallest node value; they are refined by safeguarded Newton.  ``coef`` (size of ``data``), ``roots`` (at
    least ``2 * (xn.size + 2 * N_MARGIN + 2)`` floats) and ``work`` (shape (2, n_jacobi)) are work arrays.
    """
    nd = data.size
    n = xn.size
    for k in range(nd):
        coef[k] = 0.0
    for m in range(nd):
        dm = data[m]
        for k in range(nd):
            coef[k] += minv_t[m, k] * dm
    # Zeros of P on [-1 - ETA, 1 + ETA], ascending; zeros within 1e-12 of a panel end snap to it.
    nr = 0
    n_inside = 0
    n_pts = n + 2 + 2 * N_MARGIN
    xa = -1.0 - ETA
    fa = horner(coef, xa)
    for q in range(1, n_pts):
        xb = _scan_point(xn, q)
        fb = data[q - N_MARGIN - 1] if N_MARGIN < q <= N_MARGIN + n else horner(coef, xb)
        if fa == 0.0:
            nr = _add_root(roots, nr, xa)
        elif fb != 0.0 and (fa > 0.0) != (fb > 0.0):
            nr = _add_root(roots, nr, _root(coef, False, xa, xb, fa, fb))
            if N_MARGIN < q <= N_MARGIN + n + 1:
                n_inside += 1
        elif q <= N_MARGIN or q > N_MARGIN + n + 1:
            # Two close zeros between two margin points leave no sign change: look for a minimum
            # of |P| there that crosses zero.
            nr = _dip(coef, xa, xb, fa, fb, roots, nr)
        xa = xb
        fa = fb
    if fa == 0.0:
        nr = _add_root(roots, nr, xa)
    # The same inside the panel, when P keeps its sign there: next to the smallest node value.
    if n_inside == 0:
        m0 = 0
        for m in range(1, n):
            if abs(data[m]) < abs(data[m0]):
                m0 = m
        xl = -1.0 if m0 == 0 else xn[m0 - 1]
        xr = 1.0 if m0 == n - 1 else xn[m0 + 1]
        fl = horner(coef, xl) if m0 == 0 else data[m0 - 1]
        fr = horner(coef, xr) if m0 == n - 1 else data[m0 + 1]
        nr = _dip(coef, xl, xn[m0], fl, data[m0], roots, nr)
        nr = _dip(coef, xn[m0], xr, data[m0], fr, roots, nr)
    # Breakpoints: -1, the zeros inside, 1.
    total = 0.0
    a = -1.0
    ra = False
    prev = -np.inf  # the zero before a (excluding a)
    q = 0
    while q < nr and roots[q] < -1.0:
        prev = roots[q]
        q += 1
    if q < nr and roots[q] == -1.0:
        ra = True
        q += 1
    while True:
        if q < nr and roots[q] < 1.0:
            b = roots[q]
            rb = True
        else:
            b = 1.0
            rb = q < nr and roots[q] == 1.0
        if rb:
            nxt = roots[q + 1] if q + 1 < nr else np.inf
        else:
            nxt = roots[q] if q < nr else np.inf
        if b > a:
            total += _segment(coef, tx, tw, a, b, ra, rb, a - prev, nxt - b, p, work)
        if b == 1.0:
            break
        prev = roots[q - 1] if q >= 1 else -np.inf  # the last zero below the new left end
        a = b
        ra = True
        q += 1
    return total
