r"""The four LD chaos indicators D, R, C, S (paper, eq. ``chaos_inds``).

For a point :math:`\mathbf x_0` of the section with LD :math:`\mathcal L_0` and neighbours
:math:`\mathbf y_i^\pm = \mathbf x_0 \pm \sigma_i\mathbf e_i` (:math:`n = 2` directions,
:math:`\sigma_i` = ``spacing`` = 1e-4 in the paper) with LDs :math:`\mathcal L_i^\pm`:

.. math::

    D &= \frac{1}{2n\mathcal L_0}\sum_{i=1}^n |\mathcal L_0 - \mathcal L_i^+| + |\mathcal L_0 - \mathcal L_i^-|, \\
    R &= \Big|1 - \frac{1}{2n\mathcal L_0}\sum_{i=1}^n \mathcal L_i^+ + \mathcal L_i^-\Big|, \\
    C &= \frac{1}{2n}\sum_{i=1}^n \frac{|\mathcal L_i^+ - \mathcal L_i^-|}{\sigma_i}, \\
    S &= \frac{1}{n}\sum_{i=1}^n \frac{|\mathcal L_i^+ - 2\mathcal L_0 + \mathcal L_i^-|}{\sigma_i^2}.

A direction whose neighbour falls outside the energy-accessible part of the section (or
whose integration failed) is dropped, and :math:`n` becomes the number of directions left
(column ``n_dirs``); with no direction left the indicators are NaN and the point is reported,
never silently.  Indicators never define dynamics: this module only combines LD values.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from tqdm import tqdm

from . import _validate
from .descriptors import integrate_ld
from .section import neighbours, section_state

__all__ = ["INDICATORS", "indicators_from_ld", "chaos_indicators"]

#: The indicator names, in the paper's order.
INDICATORS = ("D", "R", "C", "S")


def indicators_from_ld(ld0, ld_nb, spacing, valid=None):
    r"""D, R, C, S from the central LD and the LDs of the four neighbours.

    Parameters
    ----------
    ld0 : array_like, shape (n,)
        :math:`\mathcal L_f(\mathbf x_0)`.
    ld_nb : array_like, shape (n, 4)
        LDs of :math:`(\mathbf y_1^+, \mathbf y_1^-, \mathbf y_2^+, \mathbf y_2^-)`, i.e.
        (θ1 + s, θ1 − s, p1 + s, p1 − s).
    spacing : float
        :math:`\sigma_i`, the same in both directions.
    valid : array_like of bool, shape (n, 4), optional
        False for a neighbour that does not exist or whose LD is unknown; a direction is
        used only if both its neighbours are valid.  Defaults to ``isfinite(ld_nb)``.

    Returns
    -------
    dict of ndarray
        ``D``, ``R``, ``C``, ``S`` and ``n_dirs`` (directions used, 0..2).
    """
    ld0 = np.asarray(ld0, dtype=float)
    ld_nb = np.asarray(ld_nb, dtype=float)
    spacing = _validate.positive_scalar("spacing", spacing)
    if ld_nb.shape != ld0.shape + (4,):
        raise ValueError(f"ld_nb must have shape {ld0.shape + (4,)}, got {ld_nb.shape}")
    ok = np.isfinite(ld_nb) if valid is None else (np.asarray(valid, dtype=bool) & np.isfinite(ld_nb))
    plus = ld_nb[..., 0::2]
    minus = ld_nb[..., 1::2]
    use = ok[..., 0::2] & ok[..., 1::2] & np.isfinite(ld0)[..., None]
    n_dirs = use.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(use, 1.0, 0.0)
        p = np.where(use, plus, 0.0)
        m = np.where(use, minus, 0.0)
        l0 = ld0[..., None]
        nd = np.where(n_dirs > 0, n_dirs, np.nan)
        d = (w * (np.abs(l0 - p) + np.abs(l0 - m))).sum(axis=-1) / (2.0 * nd * ld0)
        r = np.abs(1.0 - (w * (p + m)).sum(axis=-1) / (2.0 * nd * ld0))
        c = (w * np.abs(p - m)).sum(axis=-1) / (2.0 * nd * spacing)
        s = (w * np.abs(p - 2.0 * l0 + m)).sum(axis=-1) / (nd * spacing**2)
    return {"D": d, "R": r, "C": c, "S": s, "n_dirs": n_dirs}


def chaos_indicators(pend, energy, theta1, p1, tau=700.0, spacing=1e-4, rtol=1e-8, atol=1e-8, *,
                     p=0.5, mode="fast", angles="wrapped", max_steps=1_000_000, progress=False,
                     chunk_size=None):
    r"""LD and the chaos indicators D, R, C, S for points (theta1, p1) of Σ(H0).

    Each point costs five trajectories: the point and its four neighbours (θ1 ± s, p1),
    (θ1, p1 ± s), each neighbour put back on the energy shell (:func:`ldpend.section.neighbours`),
    integrated independently for ``tau`` (:func:`ldpend.descriptors.integrate_ld`; in the fast
    mode on the centre's quadrature panels and momentum scale, its ``pilot_of``: the central LD is
    the point's own, ``lagrangian_descriptor``'s, bit for bit).

    Parameters
    ----------
    pend : DoublePendulum
    energy : float
        :math:`\mathcal H_0 > \mathcal H_1`.
    theta1, p1 : array_like, shape (n,)
        Points of the section (every point must be on it; a neighbour off it is handled as
        described in the module docstring).
    tau : float
        Integration time (paper: 700).
    spacing : float
        Neighbour distance :math:`\sigma_i` (paper: 1e-4), at most 1e-2.
    rtol, atol : float
        Tolerances (paper: 1e-8; :func:`ldpend.lagrangian_descriptor`).
    p : float
        LD exponent (paper: 1/2).
    mode : {"fast", "paper"}
        LD computation mode (:func:`ldpend.lagrangian_descriptor`; ``"fast"`` the default, ``"paper"``
        the paper's procedure).  With ``"fast"`` the column ``nfev`` counts Taylor steps instead of
        right-hand-side evaluations.
    angles : {"wrapped", "raw"}
        Error scale of the angles (:mod:`ldpend.descriptors`).
    progress : bool
        Show a progress bar on stderr.
    chunk_size : int, optional
        Points per parallel batch (default: enough to keep every core busy and the bar moving).

    Returns
    -------
    pandas.DataFrame
        One row per point: ``theta1, p1, LD, D, R, C, S``, ``n_dirs`` (directions used),
        ``energy_drift`` (H(τ) − H0 of the central trajectory), ``status`` (0 when all five
        integrations succeeded, else the largest status code among them), ``nfev`` (right-hand-side
        evaluations of the five trajectories).  ``attrs`` records the settings.
    """
    energy = pend.check_energy(energy)
    theta1, p1 = _validate.section_points(theta1, p1)
    tau = _validate.positive_scalar("tau", tau)
    spacing = _validate.spacing(spacing)
    center = section_state(pend, energy, theta1, p1)  # raises if a point is off the section
    nb_states, valid = neighbours(pend, energy, theta1, p1, spacing)
    n = theta1.size
    if chunk_size is None:
        import numba

        chunk_size = max(8, 16 * numba.get_num_threads())
    chunk_size = _validate.positive_int("chunk_size", chunk_size)
    ld0 = np.empty(n)
    ld_nb = np.full((n, 4), np.nan)
    drift = np.empty(n)
    status = np.zeros(n, dtype=np.int64)
    nfev = np.zeros(n, dtype=np.int64)
    bar = tqdm(total=n, desc=f"indicators H0={energy:g}", unit="pt", disable=not progress, leave=False)
    for start in range(0, n, chunk_size):
        sl = slice(start, min(n, start + chunk_size))
        c = center[sl]
        v = valid[sl]
        batch = np.concatenate([c, nb_states[sl][v]])
        m = c.shape[0]
        # the fast mode: each neighbour on its centre's quadrature panels and momentum scale
        pilot_of = np.concatenate([np.arange(m), np.nonzero(v)[0]])
        ld, _, stats, dr = integrate_ld(pend, batch, tau=tau, p=p, rtol=rtol, atol=atol, mode=mode,
                                        angles=angles, max_steps=max_steps, pilot_of=pilot_of)
        ld0[sl] = ld[:m]
        drift[sl] = dr[:m]
        block = np.full(v.shape, np.nan)
        block[v] = ld[m:]
        ld_nb[sl] = block
        st_nb = np.zeros(v.shape, dtype=np.int64)
        st_nb[v] = stats[m:, 0]
        ev_nb = np.zeros(v.shape, dtype=np.int64)
        ev_nb[v] = stats[m:, 1]
        st_all = np.concatenate([stats[:m, 0:1], st_nb], axis=1)
        first_bad = np.where(st_all != 0, st_all, 0).max(axis=1)
        status[sl] = first_bad
        nfev[sl] = stats[:m, 1] + ev_nb.sum(axis=1)
        bar.update(m)
    bar.close()
    ind = indicators_from_ld(ld0, ld_nb, spacing, valid)
    df = pd.DataFrame({
        "theta1": theta1,
        "p1": p1,
        "LD": ld0,
        "D": ind["D"],
        "R": ind["R"],
        "C": ind["C"],
        "S": ind["S"],
        "n_dirs": ind["n_dirs"].astype(np.int64),
        "energy_drift": drift,
        "status": status,
        "nfev": nfev,
    })
    df.attrs.update({
        "alpha": pend.alpha, "sigma": pend.sigma, "energy": energy, "tau": tau, "spacing": spacing,
        "rtol": rtol, "atol": atol, "p": p, "mode": mode, "angles": angles,
    })
    return df
