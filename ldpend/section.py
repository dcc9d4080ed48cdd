r"""The Poincaré section :math:`\Sigma(\mathcal H_0)` (paper, eq. ``psec``).

.. math::

    \Sigma(\mathcal H_0) = \{(\theta_1, \theta_2, p_1, p_2) :
        \mathcal H = \mathcal H_0,\ \theta_2 = 0,\ \beta p_2 - \alpha p_1 \cos\Delta\theta > 0\},

the last condition being :math:`\theta_2' > 0`.  With :math:`c = \cos\theta_1`,
:math:`V = -(\beta/\alpha)c - 1` and :math:`D = \beta - \alpha^2 c^2`, a point
:math:`(\theta_1, p_1)` lies on the section iff :math:`p_1^2 < 2\beta(\mathcal H_0 - V)`,
and then

.. math::

    p_2 = \frac{\alpha c\, p_1 + \sqrt{D\,(2\beta(\mathcal H_0 - V) - p_1^2)}}{\beta}.

The coordinates :math:`(\theta_1, p_1)` on the section are canonical, so the return map
preserves the area :math:`d\theta_1\, dp_1`; sampling uniformly in those coordinates
(:func:`sample_section`) samples the section with its invariant (Liouville) measure, and
a chaotic fraction is a fraction of that area.  The paper restricts to
:math:`\theta_1 \in [0, \pi]`: the map :math:`(\theta_1, p_1) \mapsto (-\theta_1, p_1)`
is the section's time-reversal symmetry (the flow's reflection
:math:`(\boldsymbol\theta, \mathbf p) \to (-\boldsymbol\theta, -\mathbf p)` composed with
time reversal :math:`\mathbf p \to -\mathbf p`, :math:`t \to -t`), so the other half carries
the same dynamics run backwards.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import _validate
from .integrate import crossings
from .model import DoublePendulum, _pendulum_rhs_cfunc

__all__ = [
    "section_state",
    "section_p1_max",
    "section_theta1_max",
    "sample_section",
    "neighbours",
    "poincare_section",
    "on_section",
]

#: Rejection-sampling batch: fixed, so that the points for a seed do not depend on n
#: (the first k points of ``sample_section(..., n, seed)`` are the same for every n >= k).
_SAMPLE_BATCH = 4096


def _check_pend(pend):
    if not isinstance(pend, DoublePendulum):
        raise ValueError(f"pend must be a DoublePendulum, got {type(pend).__name__}")


def _p1_bound_sq(pend, energy, theta1):
    c = np.cos(theta1)
    v = -(pend.beta / pend.alpha) * c - 1.0
    return 2.0 * pend.beta * (energy - v)


def section_p1_max(pend, energy, theta1):
    r"""Half-width :math:`\sqrt{2\beta(\mathcal H_0 - V(\theta_1))}` of the allowed p1 interval (NaN where empty)."""
    _check_pend(pend)
    energy = pend.check_energy(energy)
    theta1 = _validate.finite_array("theta1", theta1)
    b = _p1_bound_sq(pend, energy, theta1)
    with np.errstate(invalid="ignore"):
        return np.where(b > 0.0, np.sqrt(np.maximum(b, 0.0)), np.nan)


def section_theta1_max(pend, energy) -> float:
    r"""Largest :math:`\theta_1 \in [0, \pi]` reachable on :math:`\Sigma(\mathcal H_0)`.

    :math:`\pi` when :math:`\mathcal H_0 \ge \mathcal H_3 = \beta/\alpha - 1`, otherwise
    :math:`\arccos(-\alpha(\mathcal H_0 + 1)/\beta)`.
    """
    _check_pend(pend)
    energy = pend.check_energy(energy)
    arg = -pend.alpha * (energy + 1.0) / pend.beta
    return math.pi if arg <= -1.0 else math.acos(min(1.0, arg))


def on_section(pend, energy, theta1, p1) -> np.ndarray:
    """Boolean mask: is (theta1, p1) strictly inside the allowed region of Σ(H0)?"""
    _check_pend(pend)
    energy = pend.check_energy(energy)
    theta1 = np.asarray(theta1, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    return np.isfinite(theta1) & np.isfinite(p1) & (p1 * p1 < _p1_bound_sq(pend, energy, theta1))


def section_state(pend, energy, theta1, p1) -> np.ndarray:
    r"""The state(s) :math:`(\theta_1, 0, p_1, p_2)` of :math:`\Sigma(\mathcal H_0)` above (theta1, p1).

    Parameters
    ----------
    pend : DoublePendulum
    energy : float
        :math:`\mathcal H_0 > \mathcal H_1`.
    theta1, p1 : float or array_like
        Coordinates on the section (broadcast together).  Any real theta1 is accepted
        (the paper samples [0, π]); (theta1, p1) must satisfy
        :math:`p_1^2 < 2\beta(\mathcal H_0 - V(\theta_1))`.

    Returns
    -------
    ndarray, shape (..., 4)
        States with :math:`\theta_2 = 0`, :math:`\theta_2' > 0` and energy :math:`\mathcal H_0`.

    Raises
    ------
    ValueError
        If a point is off the section (outside the energy-accessible region), naming it.
    """
    _check_pend(pend)
    energy = pend.check_energy(energy)
    theta1 = _validate.finite_array("theta1", theta1)
    p1 = _validate.finite_array("p1", p1)
    theta1, p1 = np.broadcast_arrays(theta1, p1)
    disc = _p1_bound_sq(pend, energy, theta1) - p1 * p1
    bad = ~(disc > 0.0)
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        t_bad = float(theta1[tuple(idx)])
        p_bad = float(p1[tuple(idx)])
        raise ValueError(
            f"(theta1, p1) = ({t_bad!r}, {p_bad!r}) is off the section for energy={energy!r}: "
            f"p1**2 must be < 2*beta*(energy - V(theta1)) = {disc[tuple(idx)] + p_bad**2!r} "
            f"({int(bad.sum())} point(s) off the section)"
        )
    return _state_from(pend, theta1, p1, disc)


def _state_from(pend, theta1, p1, disc):
    c = np.cos(theta1)
    d = pend.beta - (pend.alpha * c) ** 2
    p2 = (pend.alpha * c * p1 + np.sqrt(d * disc)) / pend.beta
    return np.stack([theta1, np.zeros_like(theta1), p1, p2], axis=-1)


def sample_section(pend, energy, n, seed) -> np.ndarray:
    r"""``n`` points (theta1, p1) drawn uniformly over the allowed region of Σ(H0), θ1 ∈ [0, π].

    Rejection sampling from the bounding box :math:`[0, \theta_{1,\max}] \times
    [-p_{\max}, p_{\max}]` with :math:`p_{\max} = \sqrt{2\beta(\mathcal H_0 - V(0))}`, using
    NumPy's PCG64 generator seeded with ``seed`` in fixed batches of 4096 candidates: the
    same seed gives the same points on any machine and NumPy version that keeps PCG64's
    stream, and the first k points do not depend on n.

    Returns
    -------
    ndarray, shape (n, 2)
        Columns theta1, p1.
    """
    _check_pend(pend)
    energy = pend.check_energy(energy)
    n = _validate.positive_int("n", n)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.Generator(np.random.PCG64(int(seed)))
    t_max = section_theta1_max(pend, energy)
    p_max = math.sqrt(_p1_bound_sq(pend, energy, 0.0))
    out = np.empty((n, 2))
    k = 0
    while k < n:
        cand = rng.random((_SAMPLE_BATCH, 2))
        th = cand[:, 0] * t_max
        p1 = (2.0 * cand[:, 1] - 1.0) * p_max
        keep = p1 * p1 < _p1_bound_sq(pend, energy, th)
        th, p1 = th[keep], p1[keep]
        m = min(n - k, th.size)
        out[k : k + m, 0] = th[:m]
        out[k : k + m, 1] = p1[:m]
        k += m
    return out


def neighbours(pend, energy, theta1, p1, spacing=1e-4):
    r"""The four neighbours :math:`\mathbf y_i^\pm` of each point on the section (paper, section 3).

    Order along the last-but-one axis: :math:`(\theta_1 + s, p_1)`, :math:`(\theta_1 - s, p_1)`,
    :math:`(\theta_1, p_1 + s)`, :math:`(\theta_1, p_1 - s)`, each put back on the energy
    shell by :func:`section_state`.

    A neighbour that falls outside the energy-accessible region (only possible within
    ``spacing`` of the boundary :math:`p_1^2 = 2\beta(\mathcal H_0 - V)`) has no state: its row
    is NaN and ``valid`` is False there; the indicators then use the remaining directions
    (:func:`ldpend.indicators.indicators_from_ld`).

    Returns
    -------
    states : ndarray, shape (n, 4, 4)
    valid : ndarray of bool, shape (n, 4)
    """
    _check_pend(pend)
    energy = pend.check_energy(energy)
    spacing = _validate.positive_scalar("spacing", spacing)
    theta1 = np.atleast_1d(_validate.finite_array("theta1", theta1)).ravel()
    p1 = np.atleast_1d(_validate.finite_array("p1", p1)).ravel()
    if theta1.shape != p1.shape:
        raise ValueError(f"theta1 and p1 must have the same shape, got {theta1.shape} and {p1.shape}")
    d_th = np.array([spacing, -spacing, 0.0, 0.0])
    d_p = np.array([0.0, 0.0, spacing, -spacing])
    th = theta1[:, None] + d_th
    pp = p1[:, None] + d_p
    disc = _p1_bound_sq(pend, energy, th) - pp * pp
    valid = disc > 0.0
    states = np.full(th.shape + (4,), np.nan)
    states[valid] = _state_from(pend, th[valid], pp[valid], disc[valid])
    return states, valid


def poincare_section(pend, energy, theta1, p1, t_max, *, max_crossings=5000, rtol=1e-10, atol=1e-10):
    r"""Poincaré section crossings of the orbits started at (theta1, p1) on Σ(H0).

    Integrates each orbit for :math:`0 < t \le t_{\max}` with DOP853 and records every
    crossing of :math:`\theta_2 \equiv 0 \pmod{2\pi}` with :math:`\theta_2' > 0`, located by
    Newton's method on the step length (:func:`ldpend.integrate.crossings`), so that each
    point is as accurate as the integration.  The initial point itself is not included.
    The error scale of the angles is capped at π (``angles="wrapped"`` of
    :mod:`ldpend.descriptors`).

    Returns
    -------
    pandas.DataFrame
        Columns ``orbit`` (index of the initial point), ``t``, ``theta1`` (wrapped to
        (-π, π]), ``p1``, ``p2``, ``energy_error`` (H - H0 at the crossing).  ``attrs``
        holds the integration status per orbit.
    """
    states = np.atleast_2d(section_state(pend, energy, theta1, p1)).reshape(-1, 4)
    t_max = _validate.positive_scalar("t_max", t_max)
    events, stats = crossings(_pendulum_rhs_cfunc(), states, pend.params, t_max, index=1, period=2.0 * math.pi,
                              max_crossings=max_crossings, rtol=rtol, atol=atol,
                              scale_cap=np.array([math.pi, math.pi, np.inf, np.inf]))
    frames = []
    for i, ev in enumerate(events):
        th1 = np.mod(ev[:, 1] + math.pi, 2.0 * math.pi) - math.pi
        frames.append(pd.DataFrame({
            "orbit": np.full(len(ev), i, dtype=np.int64),
            "t": ev[:, 0],
            "theta1": th1,
            "p1": ev[:, 3],
            "p2": ev[:, 4],
            "energy_error": pend.energy(ev[:, 1:5]) - pend.check_energy(energy) if len(ev) else np.empty(0),
        }))
    df = pd.concat(frames, ignore_index=True)
    df.attrs["status"] = stats[:, 0].tolist()
    return df
