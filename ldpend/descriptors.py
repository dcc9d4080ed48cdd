r"""Lagrangian descriptors (paper, section 3).

The forward LD of an initial condition :math:`\mathbf x_0` is

.. math::

    \mathcal L_f(\mathbf x_0, \tau) = \int_0^{\tau} \sum_{i=1}^{4} |f_i(\mathbf x(t; \mathbf x_0))|^p \, dt,
    \qquad 0 < p \le 1,

with :math:`\mathbf f` Hamilton's vector field (:mod:`ldpend.model`), :math:`p = 1/2`
and :math:`\tau = 700` in the paper.

``mode="fast"`` (the default, :mod:`ldpend.fast`) integrates the smooth flow alone with a Taylor
method and does the quadrature across the cusps: 1e-8-level LD at the paper's tolerance.
``mode="paper"`` computes it as the paper does: the integral is a fifth equation
:math:`\mathcal L' = \sum_i |f_i|^p` integrated with the flow by DOP853 under the same
adaptive error control (the LD is part of the error norm), the angles are integrated
raw (unwrapped), and every trajectory is integrated on its own.  Its accuracy is
limited by the square-root cusps of the integrand where a component of
:math:`\mathbf f` vanishes: the LD of a regular orbit is good to only 1e-5--1e-3 relative at
rtol 1e-8.

The paper does not say how its relative error control treated the angles, which wind to
thousands of radians by τ = 700 at high energy.  With ``angles="raw"`` the error scale of
θ2 is ``rtol·|θ2|`` and loosens by that factor: energy is then kept only to 3–4 digits on
some orbits (α = σ = 1, H0 = 20: worst relative drift 4e-4 over 100 orbits).  The default
``angles="wrapped"`` caps |θ_i| at π in the error scale, i.e. controls the error of the
angle modulo 2π, which is what the dynamics depends on; everything else is as the paper.
"""

from __future__ import annotations

import functools
import math

import numba as nb
import numpy as np

from . import _validate
from .integrate import RHS_SIGNATURE, STATUS_MESSAGES, IntegrationError, solve_ensemble
from .model import DoublePendulum, _energy_batch, rhs_kernel

__all__ = ["lagrangian_descriptor", "ld_rhs", "LD_MODES", "ANGLE_MODES", "angle_scale_cap", "integrate_ld",
           "convergence_table"]

#: How the LD integral is computed: "fast" (:mod:`ldpend.fast`: Taylor integration of the flow
#: alone, cusp-aware quadrature) or "paper" (a fifth equation under DOP853's error control).
LD_MODES = ("fast", "paper")
#: How the error control treats the angles: "wrapped" caps |theta_i| at pi in the error scale
#: (the tolerance of the angle mod 2*pi), "raw" uses the unwrapped angle as SciPy would.
ANGLE_MODES = ("wrapped", "raw")


def angle_scale_cap(angles, dim):
    """The ``scale_cap`` array for :func:`ldpend.integrate.solve_ensemble` (first two components are angles)."""
    if angles not in ANGLE_MODES:
        raise ValueError(f"angles must be one of {ANGLE_MODES}, got {angles!r}")
    cap = np.full(dim, np.inf)
    if angles == "wrapped":
        cap[:2] = math.pi
    return cap


def _ld_rhs(t, y, params, out):
    rhs_kernel(y, params[0], params[1], out)
    p = params[2]
    if p == 0.5:
        out[4] = math.sqrt(abs(out[0])) + math.sqrt(abs(out[1])) + math.sqrt(abs(out[2])) + math.sqrt(abs(out[3]))
    elif p == 1.0:
        out[4] = abs(out[0]) + abs(out[1]) + abs(out[2]) + abs(out[3])
    else:
        out[4] = abs(out[0]) ** p + abs(out[1]) ** p + abs(out[2]) ** p + abs(out[3]) ** p


#: The flow augmented with the LD integrand: ``y = (theta1, theta2, p1, p2, L)``,
#: ``params = [alpha, beta, p]``.
@functools.cache
def _ld_rhs_cfunc():
    """:data:`ld_rhs`, compiled (or loaded from numba's disk cache) on first use, not at import."""
    return nb.cfunc(RHS_SIGNATURE, cache=True, error_model="numpy")(_ld_rhs)


def __getattr__(attr):  # PEP 562: ``ld_rhs`` is made on first access
    if attr == "ld_rhs":
        return _ld_rhs_cfunc()
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


def _check_common(pend, tau, p, rtol, atol, mode):
    if not isinstance(pend, DoublePendulum):
        raise ValueError(f"pend must be a DoublePendulum, got {type(pend).__name__}")
    tau = _validate.positive_scalar("tau", tau)
    p = _validate.ld_exponent(p)
    rtol = _validate.tolerance("rtol", rtol)
    atol = _validate.tolerance("atol", atol)
    if mode not in LD_MODES:
        raise ValueError(f"mode must be one of {LD_MODES}, got {mode!r}")
    return tau, p, rtol, atol


def integrate_ld(pend, states, *, tau=700.0, p=0.5, rtol=1e-8, atol=1e-8, mode="fast", angles="wrapped",
                 max_steps=1_000_000, pilot_of=None):
    """Integrate the LD of each state and return everything the callers need.

    ``pilot_of`` (fast mode only; the paper's mode integrates every state on its own): state ``i``
    takes its quadrature panels and momentum scale from the pilot of state ``pilot_of[i]``
    (:func:`ldpend.fast.integrate_ld_fast`), as :func:`ldpend.chaos_indicators` has each neighbour
    take its centre's.

    Returns
    -------
    ld : ndarray, shape (n,)
        Forward LD values (NaN where the integration failed; see ``status``).
    final : ndarray, shape (n, 4)
        The states at t = tau.
    stats : ndarray, shape (n, 4)
        status, nfev, naccept, nreject (:data:`ldpend.integrate.STATS_FIELDS`).
    energy_drift : ndarray, shape (n,)
        H(final) - H(initial).
    """
    tau, p, rtol, atol = _check_common(pend, tau, p, rtol, atol, mode)
    if angles not in ANGLE_MODES:
        raise ValueError(f"angles must be one of {ANGLE_MODES}, got {angles!r}")
    states = _validate.states_2d("states", states)
    max_steps = _validate.positive_int("max_steps", max_steps)
    if mode == "fast":
        from .fast import integrate_ld_fast

        return integrate_ld_fast(pend, states, tau, p, min(rtol, atol), max_steps=max_steps, pilot_of=pilot_of)
    y0 = np.zeros((states.shape[0], 5))
    y0[:, :4] = states
    params = np.array([pend.alpha, pend.beta, p])
    final, stats = solve_ensemble(_ld_rhs_cfunc(), y0, params, tau, rtol=rtol, atol=atol, max_steps=max_steps,
                                  scale_cap=angle_scale_cap(angles, 5))
    ld = final[:, 4].copy()
    ld[stats[:, 0] != 0] = np.nan
    fin4 = np.ascontiguousarray(final[:, :4])
    drift = _energy_batch(fin4, pend.alpha, pend.beta) - _energy_batch(states, pend.alpha, pend.beta)
    return ld, fin4, stats, drift


def lagrangian_descriptor(pend, states, tau=700.0, p=0.5, rtol=1e-8, atol=1e-8, *, mode="fast",
                          angles="wrapped", max_steps=1_000_000, on_failure="raise"):
    r"""Forward Lagrangian descriptor :math:`\mathcal L_f` of each state (paper, section 3).

    Parameters
    ----------
    pend : DoublePendulum
        The model.
    states : array_like, shape (n, 4) or (4,)
        Initial conditions :math:`(\theta_1, \theta_2, p_1, p_2)`.
    tau : float
        Integration time :math:`\tau > 0` (paper: 700).
    p : float
        Exponent of the p-norm integrand, :math:`0 < p \le 1` (paper: 1/2).
    rtol, atol : float
        Tolerances: of the DOP853 error control in the paper's mode (paper: 1e-8); in the fast
        mode ``min(rtol, atol)`` is a target for the LD's relative error, and its Taylor
        integrator runs one order above heyoka's own choice for it
        (:func:`ldpend.fast.heyoka_tolerance`).
    mode : {"fast", "paper"}
        How the integral is computed (see the module docstring): ``"fast"`` (the default) or the
        paper's procedure, ``"paper"``.
    angles : {"wrapped", "raw"}
        Error scale of the angles in the paper's mode (see the module docstring); the fast mode
        integrates (cos θ, sin θ) and has no winding angles.
    max_steps : int
        Cap on step attempts per trajectory.
    on_failure : {"raise", "nan"}
        What to do when a trajectory fails: raise :class:`~ldpend.integrate.IntegrationError`
        naming the failed rows, or return NaN there (with a :class:`RuntimeWarning`).

    Returns
    -------
    ndarray, shape (n,)
        :math:`\mathcal L_f(\mathbf x_0, \tau)` for each state.
    """
    if on_failure not in ("raise", "nan"):
        raise ValueError(f"on_failure must be 'raise' or 'nan', got {on_failure!r}")
    ld, _, stats, _ = integrate_ld(pend, states, tau=tau, p=p, rtol=rtol, atol=atol, mode=mode, angles=angles,
                                   max_steps=max_steps)
    failed = np.flatnonzero(stats[:, 0] != 0)
    if failed.size:
        codes = sorted({STATUS_MESSAGES[int(c)] for c in stats[failed, 0]})
        msg = f"{failed.size} of {len(ld)} trajectories failed ({'; '.join(codes)}); rows {failed[:10].tolist()}"
        if on_failure == "raise":
            raise IntegrationError(msg)
        import warnings

        warnings.warn(msg + "; their LD is NaN", RuntimeWarning, stacklevel=2)
    return ld


def convergence_table(pend, states, rtols=(1e-8, 1e-10, 1e-12), tau=700.0, p=0.5):
    """LD of each state by both modes at each tolerance, and its relative error from the converged
    reference :func:`ldpend.fast.reference_ld`.

    Returns a DataFrame with columns ``state, mode, rtol, LD, rel_error``.
    """
    import pandas as pd

    from .fast import REFERENCE_TOL, reference_ld

    states = _validate.states_2d("states", states)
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
