r"""The Smaller Alignment Index (SALI), a classical chaos indicator to check the LD indicators against.

SALI (Skokos 2001) follows two deviation vectors :math:`\mathbf w_1, \mathbf w_2` along an orbit
with the variational equations :math:`\mathbf w' = D\mathbf F(\mathbf x(t))\,\mathbf w` (the
paper's Jacobian, :mod:`ldpend.model`), renormalising both to unit length every
``renorm_interval`` time units, and

.. math::

    \mathrm{SALI}(t) = \min\big(\|\hat{\mathbf w}_1 + \hat{\mathbf w}_2\|,\;
                               \|\hat{\mathbf w}_1 - \hat{\mathbf w}_2\|\big).

On a chaotic orbit both vectors align with the most unstable direction and SALI falls
exponentially, :math:`\propto e^{-(\lambda_1 - \lambda_2)t}`; on a regular orbit (a 2-torus of this
2-degree-of-freedom system) they stay in its tangent space and SALI fluctuates around a positive
value.  **Criterion:** an orbit is chaotic when SALI falls below ``threshold`` (default
:math:`10^{-8}`) before ``t_final`` (default 5000); the time it does so is reported, and the
integration of that orbit stops there.  The same run estimates the maximal Lyapunov exponent,
:math:`\lambda_1 \approx t^{-1}\sum_k \log\|\mathbf w_1(t_k)\|` over the renormalisations.

The deviation vectors start as fixed, non-parallel unit vectors (``W1``, ``W2`` below) so that
results are reproducible.  Integration: DOP853 (:mod:`ldpend.integrate`) on the 12-dimensional
system (orbit + two vectors), the angles' error scale capped at π.

References: Ch. Skokos, "Alignment indices: a new, simple method for determining the ordered or
chaotic nature of orbits", J. Phys. A 34, 10029 (2001); Ch. Skokos, Ch. Antonopoulos,
T. C. Bountis, M. N. Vrahatis, J. Phys. A 37, 6269 (2004).
"""

from __future__ import annotations

import functools
import math

import numba as nb
import numpy as np
import pandas as pd
from numba import types
from tqdm import tqdm

from . import _validate
from .integrate import _RHS, RHS_SIGNATURE, _compiled_on_first_call, _dynamic_schedule, _integrate
from .model import DoublePendulum, apply_jacobian, jacobian_parts, rhs_kernel
from .section import section_state

__all__ = ["sali", "sali_history", "variational_rhs", "W1", "W2"]

W1 = np.array([0.5, -0.3, 0.7, 0.2]) / np.linalg.norm([0.5, -0.3, 0.7, 0.2])
W2 = np.array([-0.4, 0.6, 0.1, 0.8]) / np.linalg.norm([-0.4, 0.6, 0.1, 0.8])


def _variational_rhs(t, z, params, out):
    alpha = params[0]
    beta = params[1]
    rhs_kernel(z, alpha, beta, out)
    parts = jacobian_parts(z, alpha, beta)
    apply_jacobian(parts, z, 4, out, 4)
    apply_jacobian(parts, z, 8, out, 8)


#: The orbit and two deviation vectors: ``z = (x, w1, w2)``, 12 components, ``params = [alpha, beta]``.
@functools.cache
def _variational_rhs_cfunc():
    """:data:`variational_rhs`, compiled (or loaded from numba's disk cache) on first use, not at import."""
    return nb.cfunc(RHS_SIGNATURE, cache=True, error_model="numpy")(_variational_rhs)


def __getattr__(attr):  # PEP 562: ``variational_rhs`` is made on first access
    if attr == "variational_rhs":
        return _variational_rhs_cfunc()
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")

_CAP = np.array([math.pi, math.pi] + [np.inf] * 10)


@nb.njit(cache=True, error_model="numpy")
def _normalize(z, o):
    n = math.sqrt(z[o] ** 2 + z[o + 1] ** 2 + z[o + 2] ** 2 + z[o + 3] ** 2)
    for i in range(4):
        z[o + i] /= n
    return n


@nb.njit(cache=True, error_model="numpy")
def _sali_value(z):
    sp = 0.0
    sm = 0.0
    for i in range(4):
        sp += (z[4 + i] + z[8 + i]) ** 2
        sm += (z[4 + i] - z[8 + i]) ** 2
    return math.sqrt(min(sp, sm))


@nb.njit(cache=True, error_model="numpy")
def _sali_orbit(rhs, z0, params, t_final, dt, threshold, rtol, atol, cap, max_steps, history, result):
    """One orbit; result = (sali_min, t_cross, mlce, status, nfev, sali_last); history[k] = SALI(t_k)."""
    z = z0.copy()
    events = np.empty((0, 13))
    st = np.zeros(5, dtype=np.int64)
    n_int = int(math.ceil(t_final / dt - 1e-12))
    t = 0.0
    log_sum = 0.0
    sali_min = np.inf
    sali_last = np.nan
    t_cross = np.nan
    status = 0
    nfev = 0
    for k in range(n_int):
        t_next = min(t_final, (k + 1) * dt)
        z = _integrate(rhs, t, t_next, z, params, rtol, atol, cap, max_steps, -1, 1.0, events, st)
        nfev += st[1]
        if st[0] != 0:
            status = st[0]
            break
        log_sum += math.log(_normalize(z, 4))
        _normalize(z, 8)
        s = _sali_value(z)
        sali_last = s
        if history.shape[0] > k:
            history[k] = s
        if s < sali_min:
            sali_min = s
        t = t_next
        if s < threshold:
            t_cross = t
            break
    result[0] = sali_min
    result[1] = t_cross
    result[2] = log_sum / t if t > 0 else np.nan
    result[3] = status
    result[4] = nfev
    result[5] = sali_last


@_compiled_on_first_call(
    types.float64[:, ::1](_RHS, types.float64[:, ::1], types.float64[::1], types.float64, types.float64,
                          types.float64, types.float64, types.float64, types.float64[::1], types.int64),
    parallel=True,
)
def _sali_many(rhs, z0s, params, t_final, dt, threshold, rtol, atol, cap, max_steps):
    n = z0s.shape[0]
    out = np.empty((n, 6))
    for i in nb.prange(n):
        hist = np.empty(0)
        _sali_orbit(rhs, z0s[i], params, t_final, dt, threshold, rtol, atol, cap, max_steps, hist, out[i])
    return out


def _check(t_final, threshold, renorm_interval, rtol, atol, max_steps):
    t_final = _validate.positive_scalar("t_final", t_final)
    threshold = _validate.positive_scalar("threshold", threshold)
    if threshold >= 1.0:
        raise ValueError(f"threshold must be < 1 (SALI lies in [0, sqrt(2)]), got {threshold!r}")
    dt = _validate.positive_scalar("renorm_interval", renorm_interval)
    if dt > t_final:
        raise ValueError(f"renorm_interval must not exceed t_final, got {dt!r} > {t_final!r}")
    return t_final, threshold, dt, _validate.tolerance("rtol", rtol), _validate.tolerance("atol", atol), \
        _validate.positive_int("max_steps", max_steps)


def _initial(states):
    z0 = np.empty((states.shape[0], 12))
    z0[:, :4] = states
    z0[:, 4:8] = W1
    z0[:, 8:12] = W2
    return z0


def sali(pend, energy, theta1, p1, t_final=5000.0, threshold=1e-8, *, renorm_interval=1.0, rtol=1e-9,
         atol=1e-9, max_steps=50_000_000, progress=False, chunk_size=None) -> pd.DataFrame:
    r"""SALI classification of points (theta1, p1) of Σ(H0) (criterion in the module docstring).

    Parameters
    ----------
    pend : DoublePendulum
    energy : float
        :math:`\mathcal H_0 > \mathcal H_1`.
    theta1, p1 : array_like, shape (n,)
        Points of the section.
    t_final : float
        Longest integration time (the criterion's horizon; at least 10³ is advisable).
    threshold : float
        SALI below this value means chaotic.
    renorm_interval : float
        Time between renormalisations of the deviation vectors (and SALI samples).
    rtol, atol : float
        DOP853 tolerances of the 12-dimensional variational system.
    progress : bool
        Progress bar on stderr.

    Returns
    -------
    pandas.DataFrame
        ``theta1, p1, SALI`` (its smallest sampled value), ``SALI_last``, ``t_cross`` (time SALI fell
        below ``threshold``; NaN if it never did), ``chaotic``, ``mlce`` (maximal Lyapunov exponent
        estimate over the integrated time), ``status``, ``nfev``.  ``attrs`` records the settings.
    """
    if not isinstance(pend, DoublePendulum):
        raise ValueError(f"pend must be a DoublePendulum, got {type(pend).__name__}")
    t_final, threshold, dt, rtol, atol, max_steps = _check(t_final, threshold, renorm_interval, rtol, atol,
                                                           max_steps)
    theta1, p1 = _validate.section_points(theta1, p1)
    z0 = _initial(np.atleast_2d(section_state(pend, energy, theta1, p1)))
    if chunk_size is None:
        chunk_size = max(4, 8 * nb.get_num_threads())
    chunk_size = _validate.positive_int("chunk_size", chunk_size)
    res = np.empty((z0.shape[0], 6))
    bar = tqdm(total=z0.shape[0], desc=f"SALI H0={energy:g}", unit="orbit", disable=not progress, leave=False)
    with _dynamic_schedule():
        for start in range(0, z0.shape[0], chunk_size):
            sl = slice(start, start + chunk_size)
            res[sl] = _sali_many(_variational_rhs_cfunc(), np.ascontiguousarray(z0[sl]), pend.params, t_final, dt,
                                 threshold, rtol, atol, _CAP, max_steps)
            bar.update(res[sl].shape[0])
    bar.close()
    status = res[:, 3].astype(np.int64)
    chaotic = pd.array(~np.isnan(res[:, 1]), dtype="boolean")
    chaotic[status != 0] = pd.NA
    df = pd.DataFrame({"theta1": theta1, "p1": p1, "SALI": res[:, 0], "SALI_last": res[:, 5], "t_cross": res[:, 1],
                       "chaotic": chaotic, "mlce": res[:, 2], "status": status, "nfev": res[:, 4].astype(np.int64)})
    df.attrs.update({"alpha": pend.alpha, "sigma": pend.sigma, "energy": float(energy), "t_final": t_final,
                     "threshold": threshold, "renorm_interval": dt, "rtol": rtol, "atol": atol})
    return df


@nb.njit(cache=True, error_model="numpy")
def _history_one(rhs, z0, params, t_final, dt, rtol, atol, cap, max_steps, history, result):
    _sali_orbit(rhs, z0, params, t_final, dt, -1.0, rtol, atol, cap, max_steps, history, result)


def sali_history(pend, state, t_final=2000.0, *, renorm_interval=1.0, rtol=1e-9, atol=1e-9,
                 max_steps=50_000_000):
    """SALI(t) of one orbit at every renormalisation time up to ``t_final`` (no early stop).

    Returns
    -------
    t, sali : ndarray
        Sample times ``renorm_interval, 2 renorm_interval, ...`` and SALI there.
    mlce : float
        Maximal Lyapunov exponent estimate at ``t_final``.
    """
    if not isinstance(pend, DoublePendulum):
        raise ValueError(f"pend must be a DoublePendulum, got {type(pend).__name__}")
    t_final, _, dt, rtol, atol, max_steps = _check(t_final, 0.5, renorm_interval, rtol, atol, max_steps)
    state = _validate.finite_array("state", state, last_dim=4).reshape(4)
    n_int = int(math.ceil(t_final / dt - 1e-12))
    hist = np.full(n_int, np.nan)
    result = np.empty(6)
    _history_one(_variational_rhs_cfunc(), _initial(state[None])[0], pend.params, t_final, dt, rtol, atol, _CAP, max_steps,
                 hist, result)
    if result[3] != 0:
        from .integrate import STATUS_MESSAGES, IntegrationError

        raise IntegrationError(f"SALI integration failed: {STATUS_MESSAGES[int(result[3])]}")
    t = np.minimum(np.arange(1, n_int + 1) * dt, t_final)
    return t, hist, float(result[2])
