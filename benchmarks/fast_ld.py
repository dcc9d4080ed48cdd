"""Fast LD mode against the paper's mode, SciPy, heyoka's bare flow and a converged reference.

Everything in one run, on a fixed set of points (``POINTS``: regular and chaotic orbits at
alpha = 1, sigma = 1, H0 = 0, 5, 20 and alpha = 1, sigma = 8, H0 = -9, 20, 100; each labelled
by SALI in this run, t_final = 3000).  Parts (``--part``, default all):

accuracy
    LD and D, R, C, S of every point by the paper's mode and the fast mode at rtol = atol = 1e-8
    (Taylor order 12; and 5e-8, order 11, the fast mode's default until issue 3's session 11, and
    1e-10), against a converged
    reference: the fast mode at tol 1e-15 with a finer
    quadrature (panels of 1 Taylor step, 12 nodes, 16-node Jacobi rules).  How we know it
    converged: a second reference (tol 1e-14, panels of 2 steps, 8 nodes, 12-node Jacobi) and
    the paper's mode at rtol 1e-13 are printed beside it.  ``fast8_unscaled``: the fast mode at
    1e-8 without its momentum scaling (``ldpend.fast.momentum_scaling(False)``, as before issue 3's
    session 13); ``fast8_own_pilots``: every neighbour on its own pilot instead of its centre's
    (``pilot_of``, likewise).
holdout
    The same on ``HOLDOUT``: regular orbits at eight other (alpha, sigma), none of them used to
    choose the quadrature's resolution (they showed, in session 10 of issue 3, that fixed panels of
    4 mean steps are too coarse where the step size varies tenfold along an orbit).
cost
    Wall time per point (five trajectories) on one thread and integrator work: SciPy
    ``solve_ivp(DOP853)`` (one trajectory per (sigma, H0), NumPy right-hand side with the LD as
    a fifth equation, times five), the paper's mode (numba DOP853), the fast mode, and the two
    floors: the bare 4-D flow without LD by heyoka (same integrator and tolerance as the fast
    mode: the issue's floor) and by ldpend's DOP853; and the fast mode without its quadrature
    (``dense_only``: the steps, the panels and the states at the quadrature nodes), which splits
    the fast mode's time into integration, dense output and quadrature.
    The floors integrate the same variables as the fast mode (heyoka's: the momenta divided by each
    lane's momentum scale, from the fast mode's own pilot, not timed).  ``fast_unscaled``: the
    fast mode without its momentum scaling (before session 13), timed beside it; ``fast_kappa0.5``:
    the fast mode with the plain/careful switch of before session 14 (``fast.KAPPA = 0.5``), likewise;
    ``fast_careful``: without session 16's Hermite rule (``fast.KAPPA_HERMITE = fast.KAPPA``), likewise,
    and how far it moves the LDs; ``fast_numba``: without session 18's SIMD parts of the
    quadrature (``ldpend._simd``, ``fast.simd(False)``), likewise, its LDs asserted equal to the fast mode's bit for bit.
    The fast mode is also timed at tol 5e-8 (``TOL11``: Taylor order 11, its default until
    session 11, when the tolerance 1e-8 moved to order 12; beside heyoka's floor at that
    tolerance) and 1e-10, and at 1e-8 with the kernel for any resolution (``fast_generic``:
    what compiling the quadrature for the default resolution's sizes saves).
budget
    Where the careful quadrature's time goes: the cost part's trajectories cut into the fast mode's
    base panels, each component of the field on each panel sorted as the kernel sorts it (plain
    rule, Hermite rule, or careful quadrature: with a sign change among the nodes, with a zero or a
    minimum of |f| found by the scan of the margins and the nodes, or with nothing), the Hermite
    rule and each kind's careful quadrature timed (one thread), against the time the target
    fast/floor <= 1.5 leaves for all of the LD's work: half of heyoka's bare flow (timed beside the
    fast mode, as in the cost part).  Then the arithmetic alone, with everything else left out
    (``_ideal_nodes`` at every node of the base panels, on nodes of real steps; ``_ideal_signs`` for
    every sign change, on the real node data): a bound on what any kernel written as this one is
    (one node, one component at a time) spends beside the bare flow; the same vectorised by numba
    (``_ideal_nodes_simd``, ``_ideal_signs_simd``) and written by hand in LLVM IR for 4 nodes or
    components at a time (``_ir_nodes``, ``_ir_signs``); and the fields, the choice of rule and the
    plain and Hermite rules of a panel's four lanes at once by the kernel's SIMD panel rules
    (``ldpend._simd``, in LLVM IR; ``_simd_lane_values``) against the kernel's numba functions
    (``_lane_values``, what it ran before session 18), on batches of four of each point's trajectories.
rules
    The quadrature's rules on exact trajectories: POINTS' centres and HOLDOUT's integrated by heyoka
    at tolerance 1e-16 at the nodes of the fast mode's sub-panels (rtol 1e-8) and at the points of
    two composite Gauss--Legendre references (24 and 40 pieces of 10 nodes per panel); per component
    of the field without a sign change among the nodes, the plain rule, the Hermite rule and the
    careful quadrature on the same node data against the reference, summed over each regular
    trajectory's panels by band of min|f|/max|f| on the nodes: where ``fast.KAPPA_HERMITE`` comes
    from.
settings
    The quadrature's resolution (panel width in Taylor steps, Gauss--Legendre nodes, Jacobi
    nodes; ``ldpend.fast.quadrature``) against its cost per point and the LD error of the
    regular orbits' centres (against ``ldpend.fast.reference_ld``), at one tolerance per Taylor
    order 11, 12, 13, 15 (``SETTINGS_TOLS``), the error split into the integration's and the quadrature's: the
    measurements behind ``ldpend.fast.RESOLUTION``.
classification
    Ensembles of ``--n-class`` points at (alpha, sigma, H0) = (1, 1, 20) and (1, 8, 0): how often
    the fast and the paper's modes agree per indicator (each with its own histogram threshold),
    and a figure of where they disagree on the section; SALI (t_final = 2000) says which is right.
    For the orbits SALI calls regular, each mode's D, R, C, S against converged values (the fast
    mode at tol 1e-12 with a finer quadrature): the factor-2 target beyond the fixed points; the
    same on the SALI-regular orbits of four more levels (``REGULAR_LEVELS``), with the fast mode's
    plain/careful switch of before session 14 beside it (``kappa_0.5``).

scale
    The core-hours of the paper's full study and of the book's sweeps, from the stored sweeps'
    own timings (``ldpend.sweep.study_cost``): the Figure 5 slice gives the cost over (alpha,
    sigma), the full alpha = 1 sweep the cost of the full energy range.  Then three stored levels,
    at the quartiles of the study's cost, are recomputed with today's code (about half a minute on
    the two cores): the ratio of today's timings to the stored ones, and whether the points come out
    bitwise the same.

Usage:  python benchmarks/fast_ld.py [--part accuracy|holdout|cost|budget|rules|settings|classification|scale|all]
        [--n-class 500]
Results: benchmarks/results/fast_ld_<part>.txt (and fast_ld_classification.png).
No wall-clock time is asserted anywhere: this script only prints.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import platform
import time
from pathlib import Path
from unittest import mock

import numba
import numpy as np
import pandas as pd

import ldpend as L
from ldpend import _heyoka_step as _hs
from ldpend import _simd, fast
from ldpend.descriptors import integrate_ld

RESULTS = Path(__file__).resolve().parent / "results"
TAU = 700.0
#: A tolerance of Taylor order 11 (1.6e-8 to 8.9e-8; ``fast.taylor_order``): the fast mode's order at 1e-8
#: until issue 3's session 11 (heyoka's own order at 1e-8), the same trajectory and quadrature as then.
TOL11 = 5e-8
INDICATORS = ["D", "R", "C", "S"]

# (alpha, sigma, H0, theta1, p1): drawn with sample_section(pend, H0, 30, seed=7) and
# classified by SALI (t_final = 3000); none of 230 sampled points at sigma = 1, H0 = 0 is regular.
POINTS = [
    (1.0, 1.0, 0.0, 0.6767, -2.4235), (1.0, 1.0, 0.0, 1.1932, -2.4563),
    (1.0, 1.0, 0.0, 0.6287, 2.5881), (1.0, 1.0, 0.0, 0.0110, 2.2255),
    (1.0, 1.0, 5.0, 0.8007, -0.6214), (1.0, 1.0, 5.0, 0.2874, 0.4655), (1.0, 1.0, 5.0, 2.5646, -1.3639),
    (1.0, 1.0, 20.0, 0.12, 0.55), (1.0, 1.0, 20.0, 0.33, 2.55), (1.0, 1.0, 20.0, 0.8407, 7.2960),
    (1.0, 1.0, 20.0, 1.4646, 8.0027), (1.0, 1.0, 20.0, 0.0165, 6.1622),
    (1.0, 1.0, 20.0, 2.5041, -0.6151), (1.0, 1.0, 20.0, 3.1275, 5.6142),
    (1.0, 8.0, -9.0, 0.20, 0.50), (1.0, 8.0, -9.0, 0.1915, -3.4221), (1.0, 8.0, -9.0, 0.2401, 0.4539),
    (1.0, 8.0, -9.0, 0.1273, 3.2272),
    (1.0, 8.0, 20.0, 0.2874, 1.9122), (1.0, 8.0, 20.0, 1.5851, 2.4863), (1.0, 8.0, 20.0, 1.9768, 0.6561),
    (1.0, 8.0, 20.0, 3.0748, 4.1824), (1.0, 8.0, 20.0, 0.0165, 14.9293),
    (1.0, 8.0, 100.0, 1.9768, 1.2564), (1.0, 8.0, 100.0, 0.0371, -27.3745), (1.0, 8.0, 100.0, 1.5851, 4.7610),
    (1.0, 8.0, 100.0, 1.5952, 33.0471), (1.0, 8.0, 100.0, 0.0165, 28.5875),
]
#: Regular orbits at eight other (alpha, sigma), none used to choose the quadrature's resolution
#: before session 10 of issue 3 (a check that the accuracy claims carry over): per (alpha, sigma),
#: H0 = H1 + f (H4 - H1) with f in (0.3, 0.5, 0.7, 1.5, 3), points drawn with
#: sample_section(pend, H0, 24, seed=11), the first two classified regular by SALI (t_final = 3000).
HOLDOUT = [
    (0.25, 2.0, -0.7, 0.2549, -0.0009), (0.25, 2.0, -0.7, 0.2932, 0.5374),
    (0.5, 8.0, 0.0, 1.2086, -2.9629), (0.5, 8.0, 0.0, 0.0981, -4.6361),
    (2.0, 1.0, -2.0, 0.1695, -0.01), (2.0, 1.0, -2.0, 0.195, 5.9335),
    (4.0, 0.5, 2.8, 0.8327, 0.4941), (4.0, 0.5, 2.8, 1.5128, 0.5371),
    (0.0625, 4.0, 0.0, 0.4647, 0.1939), (0.0625, 4.0, 0.0, 2.9793, 0.0552),
    (16.0, 16.0, -109.2, 0.1494, -1.7245), (16.0, 16.0, -109.2, 0.1718, 1022.5963),
    (2.0, 0.25, 7.0, 1.1592, 0.2334), (2.0, 0.25, 7.0, 1.4674, -4.5672),
    (0.5, 2.0, 12.5, 0.4647, 4.0624), (0.5, 2.0, 12.5, 3.0816, -2.8033),
]
REF = dict(panel_steps=1.0, n_nodes=12, n_jacobi=16)
REF2 = dict(panel_steps=2.0, n_nodes=8, n_jacobi=12)


def header(title):
    return (f"# {title}\n# ldpend {L.__version__}, numba {numba.__version__}, heyoka {_heyoka_version()}, "
            f"{cpu()}, {numba.get_num_threads()} numba thread(s), tau = {TAU:g}\n")


def cpu():
    """The processor, as precisely as /proc/cpuinfo names it (model name, family, model, clock):
    the ratios between the modes depend on it (issue 3, session 12: on a 2.25 GHz family-23 model-49
    AMD EPYC, Zen 2, the paper's mode took 1.9 times as long as on session 11's machine, the fast
    mode 1.45 times), so every results file says which machine made it."""
    fields = {}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("model name", "cpu family", "model", "cpu MHz") and key not in fields:
                    fields[key] = value.strip()
                if not line.strip() and fields:
                    break
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    if "cpu family" in fields:
        name += f" (family {fields['cpu family']}, model {fields.get('model', '?')})"
    if "cpu MHz" in fields:
        name += f" {float(fields['cpu MHz']) / 1000:.2f} GHz"
    return name


def _heyoka_version():
    import heyoka

    return heyoka.__version__


def groups(points=POINTS):
    df = pd.DataFrame(points, columns=["alpha", "sigma", "H0", "theta1", "p1"])
    return df.groupby(["alpha", "sigma", "H0"], sort=False)


def indicators(mode, rtol, quad=None, points=POINTS, scaling=True):
    """chaos_indicators of every point, one (alpha, sigma, H0) group at a time, on one thread
    (``scaling=False``: the fast mode without its momentum scaling, ``fast.momentum_scaling``)."""
    frames = []
    for (alpha, sigma, energy), g in groups(points):
        pend = L.DoublePendulum(alpha, sigma)
        t0 = time.perf_counter()
        with fast.quadrature(**(quad or {})), fast.momentum_scaling(scaling):
            df = L.chaos_indicators(pend, energy, g.theta1.to_numpy(), g.p1.to_numpy(), mode=mode, rtol=rtol, atol=rtol)
        df["seconds_per_point"] = (time.perf_counter() - t0) / len(g)
        df.insert(0, "H0", energy)
        df.insert(0, "sigma", sigma)
        df.insert(0, "alpha", alpha)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def indicator_factors(res, conv):
    """Per indicator, ``exp|log(value / converged)|``: ``res`` and ``conv`` are ``chaos_indicators``
    tables of the same points (``conv``: the converged values)."""
    return {k: np.exp(np.abs(np.log(res[k].to_numpy() / conv[k].to_numpy()))) for k in INDICATORS}


def sali_labels(points=POINTS):
    out = []
    for (alpha, sigma, energy), g in groups(points):
        pend = L.DoublePendulum(alpha, sigma)
        s = L.sali(pend, energy, g.theta1.to_numpy(), g.p1.to_numpy(), t_final=3000.0)
        out.extend(np.where(s["chaotic"], "chaotic", "regular"))
    return np.array(out)


def _column(mode, rtol):
    """``fast8`` for (fast, 1e-8), ``fast5e-8`` for (fast, 5e-8)."""
    e = -math.log10(rtol)
    return f"{mode}{round(e)}" if abs(e - round(e)) < 1e-9 else f"{mode}{rtol:.0e}".replace("e-0", "e-")


def part_accuracy():
    numba.set_num_threads(1)
    label = sali_labels()
    ref = indicators("fast", 1e-15, REF)
    ref2 = indicators("fast", 1e-14, REF2)
    lines = [header("Accuracy: LD and indicators against a converged reference")]
    lines.append("# reference: fast mode, tol 1e-15, quadrature " + str(REF) + "; check: fast tol 1e-14, "
                 + str(REF2) + ", and the paper's mode at rtol 1e-13 (LD only)\n")
    paper13 = []
    for (alpha, sigma, energy), g in groups():
        pend = L.DoublePendulum(alpha, sigma)
        st = L.section_state(pend, energy, g.theta1.to_numpy(), g.p1.to_numpy())
        paper13.append(L.lagrangian_descriptor(pend, st, mode="paper", rtol=1e-13, atol=1e-13))
    paper13 = np.concatenate(paper13)
    runs = {("paper", 1e-8): indicators("paper", 1e-8), ("fast", 1e-8): indicators("fast", 1e-8),
            ("fast", TOL11): indicators("fast", TOL11),  # Taylor order 11
            ("paper", 1e-10): indicators("paper", 1e-10), ("fast", 1e-10): indicators("fast", 1e-10)}
    unscaled = indicators("fast", 1e-8, scaling=False)  # without the momentum scaling (before session 13)
    with mock.patch.object(fast, "_SHARED_PILOTS", False):  # every neighbour on its own pilot (before session 13)
        own = indicators("fast", 1e-8)
    rows = []
    for i in range(len(POINTS)):
        r = {"point": f"s={POINTS[i][1]:g} H0={POINTS[i][2]:g} ({POINTS[i][3]}, {POINTS[i][4]})", "SALI": label[i],
             "LD_ref": ref.LD[i], "ref2": abs(ref2.LD[i] / ref.LD[i] - 1), "paper13": abs(paper13[i] / ref.LD[i] - 1)}
        for (mode, rtol), df in runs.items():
            r[_column(mode, rtol)] = abs(df.LD[i] / ref.LD[i] - 1)
        r["fast8_unscaled"] = abs(unscaled.LD[i] / ref.LD[i] - 1)
        rows.append(r)
    t = pd.DataFrame(rows)
    pd.set_option("display.width", 250)
    lines.append("## LD: relative difference from the reference (fast8_unscaled: fast@1e-8 without the momentum "
                 "scaling, ldpend.fast.momentum_scaling(False))\n")
    lines.append(t.to_string(index=False, float_format=lambda x: f"{x:.2e}" if abs(x) < 100 else f"{x:.6f}") + "\n")
    reg = label == "regular"
    lines.append(f"\nregular orbits ({reg.sum()}): max LD error  ref2 {t.ref2[reg].max():.1e}, paper@1e-13 "
                 f"{t.paper13[reg].max():.1e}, paper@1e-8 {t.paper8[reg].max():.1e}, fast@1e-8 {t.fast8[reg].max():.1e}, "
                 f"fast@5e-8 {t['fast5e-8'][reg].max():.1e}, paper@1e-10 {t.paper10[reg].max():.1e}, "
                 f"fast@1e-10 {t.fast10[reg].max():.1e}, fast@1e-8 unscaled {t.fast8_unscaled[reg].max():.1e}\n")
    lines.append(f"regular orbits within 1e-8: fast@1e-8 {(t.fast8[reg] < 1e-8).sum()}/{reg.sum()}, fast@1e-8 unscaled "
                 f"{(t.fast8_unscaled[reg] < 1e-8).sum()}/{reg.sum()}, fast@5e-8 "
                 f"{(t['fast5e-8'][reg] < 1e-8).sum()}/{reg.sum()}, fast@1e-10 {(t.fast10[reg] < 1e-8).sum()}/{reg.sum()}\n")
    lines.append("\n## Indicators of regular orbits: value / reference value (target: within a factor 2)\n")
    rows = []
    for i in np.flatnonzero(reg):
        r = {"point": t.point[i]}
        for k in INDICATORS:
            r[f"{k}_ref"] = ref[k][i]
            r[f"{k}_ref2"] = ref2[k][i] / ref[k][i]
            for (mode, rtol), df in runs.items():
                if rtol in (1e-8, TOL11):
                    r[f"{k}_{_column(mode, rtol)}"] = df[k][i] / ref[k][i]
        rows.append(r)
    q = pd.DataFrame(rows)
    lines.append(q.to_string(index=False, float_format=lambda x: f"{x:.3g}") + "\n")
    for mode in ("paper8", "fast8", "fast5e-8", "ref2"):
        worst = {k: np.exp(np.abs(np.log(q[f"{k}_{mode}"]))).max() for k in INDICATORS}
        lines.append(f"worst factor from the reference, {mode}: " + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()) + "\n")
    for name, df in (("fast8_unscaled", unscaled), ("fast8_own_pilots", own)):
        worst = {k: f.max() for k, f in indicator_factors(df[reg], ref[reg]).items()}
        changed = {k: int((df[k][reg] != runs[("fast", 1e-8)][k][reg]).sum()) for k in INDICATORS}
        lines.append(f"worst factor from the reference, {name}: " + ", ".join(f"{k} {v:.3g}" for k, v in worst.items())
                     + f" (regular orbits whose value differs from fast8: {changed})\n")
    lines.append("\n## Chaotic orbits: LD relative difference (only the classification is meaningful)\n")
    ch = ~reg
    lines.append(f"fast@1e-8 median {np.median(t.fast8[ch]):.1e}, paper@1e-8 median {np.median(t.paper8[ch]):.1e}, "
                 f"ref2 median {np.median(t.ref2[ch]):.1e}\n")
    write("accuracy", lines)


def part_holdout():
    """The accuracy part's LD and indicator comparison on HOLDOUT: regular orbits at eight other
    (alpha, sigma), none of them used to choose the quadrature's resolution (issue 3, session 10)."""
    numba.set_num_threads(1)
    label = sali_labels(HOLDOUT)
    ref = indicators("fast", 1e-15, REF, HOLDOUT)
    ref2 = indicators("fast", 1e-14, REF2, HOLDOUT)
    runs = {(mode, rtol): indicators(mode, rtol, points=HOLDOUT)
            for mode, rtol in (("paper", 1e-8), ("fast", 1e-8), ("fast", TOL11), ("fast", 1e-10))}
    unscaled = indicators("fast", 1e-8, points=HOLDOUT, scaling=False)  # without the momentum scaling
    lines = [header("Holdout: LD and indicators of regular orbits at other (alpha, sigma) against the reference")]
    lines.append(f"# reference and check as in fast_ld_accuracy.txt; split of base panels: fast.SPLIT = {fast.SPLIT}; "
                 f"fast8_unscaled: fast@1e-8 without the momentum scaling\n")
    rows = []
    for i, (alpha, sigma, energy, theta1, p1) in enumerate(HOLDOUT):
        r = {"point": f"a={alpha:g} s={sigma:g} H0={energy:g} ({theta1}, {p1})", "SALI": label[i],
             "LD_ref": ref.LD[i], "ref2": abs(ref2.LD[i] / ref.LD[i] - 1)}
        for (mode, rtol), df in runs.items():
            r[_column(mode, rtol)] = abs(df.LD[i] / ref.LD[i] - 1)
        r["fast8_unscaled"] = abs(unscaled.LD[i] / ref.LD[i] - 1)
        for (mode, rtol), df in list(runs.items())[1:3]:
            r[f"worst_DRCS_{_column(mode, rtol)}"] = max(np.exp(abs(np.log(df[k][i] / ref[k][i]))) for k in INDICATORS)
        rows.append(r)
    t = pd.DataFrame(rows)
    pd.set_option("display.width", 250)
    lines.append(t.to_string(index=False, float_format=lambda x: f"{x:.2e}" if abs(x) < 100 else f"{x:.6f}") + "\n")
    reg = label == "regular"
    lines.append(f"\nregular orbits ({reg.sum()} of {len(HOLDOUT)}): max LD error ref2 {t.ref2[reg].max():.1e}, paper@1e-8 "
                 f"{t.paper8[reg].max():.1e}, fast@1e-8 {t.fast8[reg].max():.1e}, fast@5e-8 {t['fast5e-8'][reg].max():.1e}, "
                 f"fast@1e-10 {t.fast10[reg].max():.1e}, fast@1e-8 unscaled {t.fast8_unscaled[reg].max():.1e}; within "
                 f"1e-8: fast@1e-8 {(t.fast8[reg] < 1e-8).sum()}, fast@1e-8 unscaled {(t.fast8_unscaled[reg] < 1e-8).sum()}, "
                 f"fast@5e-8 {(t['fast5e-8'][reg] < 1e-8).sum()}, fast@1e-10 {(t.fast10[reg] < 1e-8).sum()}; worst "
                 f"indicator factor fast@1e-8 {t.worst_DRCS_fast8[reg].max():.3g}, fast@5e-8 "
                 f"{t['worst_DRCS_fast5e-8'][reg].max():.3g}\n")
    write("holdout", lines)


def scipy_trajectory(pend, state, rtol=1e-8):
    """One trajectory by SciPy's solve_ivp(DOP853), the NumPy right-hand side of bench_engine.py
    with the LD as a fifth equation (checked there against DoublePendulum.vector_field)."""
    import sys

    from scipy.integrate import solve_ivp

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_engine import rhs_numpy

    fun = rhs_numpy(pend.alpha, pend.beta)
    y0 = np.append(state, 0.0)
    assert np.allclose(fun(0.0, y0)[:4], pend.vector_field(state))
    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, TAU), y0, method="DOP853", rtol=rtol, atol=rtol)
    return time.perf_counter() - t0, sol.nfev


def heyoka_floor(pend, states, tol):
    """The bare flow by heyoka, batch mode, same variables and tolerance as the fast mode at ``tol``
    (heyoka's tolerance ``fast.heyoka_tolerance(tol)``; the momenta divided by each lane's momentum
    scale, found by the fast mode's own pilot, ``fast.pilot``, before the timing)."""
    _, scales = fast.pilot(pend, states, TAU, tol)
    steps = 0
    t0 = time.perf_counter()
    for start in range(0, states.shape[0], fast.BATCH):
        block, lanes = fast._padded(states, start)
        ta, _, y0, _ = fast._lanes(pend, block, fast.heyoka_tolerance(tol))
        lane_scales = fast._padded(scales, start)[0]
        ta.pars[0] = pend.alpha
        ta.pars[1] = pend.beta
        ta.pars[2] = lane_scales
        ta.set_time(np.zeros(fast.BATCH))
        ta.state[:] = y0
        ta.state[4:] /= lane_scales
        ta.propagate_until(TAU)
        steps += sum(r[3] for r in ta.propagate_res[:lanes])
    return time.perf_counter() - t0, steps


def dop853_floor(pend, states, rtol):
    from ldpend.descriptors import angle_scale_cap
    from ldpend.integrate import solve_ensemble
    from ldpend.model import pendulum_rhs

    params = np.array([pend.alpha, pend.beta])
    t0 = time.perf_counter()
    _, stats = solve_ensemble(pendulum_rhs, states, params, TAU, rtol=rtol, atol=rtol,
                              scale_cap=angle_scale_cap("wrapped", 4))
    return time.perf_counter() - t0, int(stats[:, 1].sum())


def five_states(pend, energy, theta1, p1):
    """The centre and its (valid) neighbours, as chaos_indicators integrates them."""
    from ldpend.section import neighbours

    c = L.section_state(pend, energy, theta1, p1)
    nb_states, valid = neighbours(pend, energy, np.atleast_1d(theta1), np.atleast_1d(p1), 1e-4)
    return np.concatenate([np.atleast_2d(c), nb_states[valid]])


def cost_groups():
    """Per (alpha, sigma, H0) of ``POINTS``: the pendulum, the points' rows, the five states of each
    point (:func:`five_states`), all of them in one array, and ``pilot_of``: each neighbour on its
    centre's pilot, as ``chaos_indicators`` runs the fast mode (the cost and budget parts)."""
    for (alpha, sigma, energy), g in groups():
        pend = L.DoublePendulum(alpha, sigma)
        parts = [five_states(pend, energy, a, b) for a, b in zip(g.theta1, g.p1)]
        first = np.cumsum([0] + [len(x) for x in parts[:-1]])
        pilot_of = np.concatenate([np.full(len(x), f) for x, f in zip(parts, first)])
        yield (alpha, sigma, energy), pend, g, parts, np.concatenate(parts), pilot_of


def warm_up(modes):
    """One point's indicators in each of ``modes``, before anything is timed: numba compiles the
    kernels, or loads them from its disk cache, outside the timings (after an edit of ldpend the
    scale part, run without it, once counted the recompilation in its tasks' timings: today/stored
    4.38 instead of 0.85, issue 3, session 12)."""
    warm = L.DoublePendulum(1.0, 1.0)
    for mode in modes:
        L.chaos_indicators(warm, 20.0, np.array([0.12]), np.array([0.55]), mode=mode)


def best_of(fn, repeat=3):
    return interleaved_best([fn], repeat)[0]


def interleaved_best(fns, repeat=3):
    """Each ``fn()`` (returning ``(seconds, ...)``) run ``repeat`` times, the calls interleaved
    (a, b, a, b, ...), and the fastest result of each: a slow spell of the machine then hits the
    timings it is compared with alike instead of one of them (the paper's mode once measured 50 %
    slower than in the runs before and after, in a run where its three repeats came together)."""
    best = [None] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            out = fn()
            if best[i] is None or out[0] < best[i][0]:
                best[i] = out
    return best


def without_quadrature():
    """The fast mode without its quadrature (``fast._SKIP_QUADRATURE``, on either loop; a context
    manager).

    What is left is the Taylor integration with the dense output at the quadrature nodes and the
    code around it: the fast mode's cost minus its quadrature.
    """
    return mock.patch.object(fast, "_SKIP_QUADRATURE", True)


def generic_kernel():
    """The fast mode with the kernel for any resolution (``fast._run_batch``, numba's code) in place of
    the ones compiled for the default resolution's sizes (``fast._run_batch_simd``,
    ``fast._run_batch_6_8``; a context manager): against the second (``fast_numba``), what the
    constant sizes save (the three give the same LDs bit for bit, ``tests/test_heyoka_step.py``)."""
    return mock.patch.object(fast, "_kernel_for", lambda n_nodes, n_jacobi, with_simd=False: fast._run_batch)


def kappa(value):
    """The fast mode with its plain/careful switch ``fast.KAPPA`` at ``value`` (a context manager)."""
    return mock.patch.object(fast, "KAPPA", value)


def careful_only():
    """The fast mode without the Hermite rule (``fast.KAPPA_HERMITE = fast.KAPPA``: the careful
    quadrature on every component that fails the plain rule's test, as before issue 3's session 16)."""
    return mock.patch.object(fast, "KAPPA_HERMITE", fast.KAPPA)


def part_cost():
    numba.set_num_threads(1)
    rtol = 1e-8
    lines = [header("Cost per point (five trajectories), one thread, rtol = atol = 1e-8")]
    rows = []
    digits = {"paper": [], "fast": []}
    hermite_moved = 0.0  # the largest relative change of an LD by the Hermite rule
    warm_up(("fast", "paper"))
    for (alpha, sigma, energy), pend, g, parts, states, pilot_of in cost_groups():
        npts = len(g)
        def fast_variant(rtol_, dense_only=False, generic=False, scaling=True, kappa_=None, hermite=True, simd=True):
            def run():
                with without_quadrature() if dense_only else contextlib.nullcontext(), fast.simd(simd), \
                        generic_kernel() if generic else contextlib.nullcontext(), fast.momentum_scaling(scaling), \
                        kappa(kappa_) if kappa_ is not None else contextlib.nullcontext(), \
                        contextlib.nullcontext() if hermite else careful_only():
                    return _timed(integrate_ld, pend, states, "fast", rtol_, pilot_of)
            return run

        (t_paper, _, st_paper, dr_paper), (t_fast, ld_fast, st_fast, dr_fast), (t_hy, steps_hy), \
            (t_unscaled, _, st_unscaled, _), (t_kappa05, *_), (t_careful, ld_careful, *_) = interleaved_best([
                lambda: _timed(integrate_ld, pend, states, "paper", rtol), fast_variant(rtol),
                lambda: heyoka_floor(pend, states, rtol), fast_variant(rtol, scaling=False),
                fast_variant(rtol, kappa_=0.5), fast_variant(rtol, hermite=False)])
        hermite_moved = max(hermite_moved, float(np.max(np.abs(ld_fast / ld_careful - 1))))
        (t_fast10, *_), (t_dense, *_), (t_dop, nfev_dop), (t_generic, *_), (t_numba, ld_numba, *_) = \
            interleaved_best([fast_variant(1e-10), fast_variant(rtol, dense_only=True),
                              lambda: dop853_floor(pend, states, rtol), fast_variant(rtol, generic=True),
                              fast_variant(rtol, simd=False)])
        assert np.array_equal(ld_numba, ld_fast)  # the SIMD panel rules change no bit of the LDs
        # Taylor order 11 (the default until session 11), its own floor beside it
        (t_fast11, *_), (t_hy11, _) = interleaved_best([fast_variant(TOL11), lambda: heyoka_floor(pend, states, TOL11)])
        t_sp, nfev_sp = scipy_trajectory(pend, states[0], rtol)
        per = states.shape[0] / npts  # trajectories per point (5 unless a neighbour left the shell)
        for mode, dr in (("paper", dr_paper), ("fast", dr_fast)):  # significant digits of energy kept
            digits[mode].extend(-np.log10(np.maximum(np.abs(dr), 1e-300) / max(1.0, abs(energy))))
        rows.append({
            "sigma": sigma, "H0": energy, "points": npts,
            "scipy_ms": 1e3 * t_sp * per, "paper_ms": 1e3 * t_paper / npts, "fast_ms": 1e3 * t_fast / npts,
            "fast_5e-8_ms": 1e3 * t_fast11 / npts, "floor_heyoka_5e-8_ms": 1e3 * t_hy11 / npts,
            "fast_1e-10_ms": 1e3 * t_fast10 / npts, "dense_only_ms": 1e3 * t_dense / npts,
            "fast_generic_ms": 1e3 * t_generic / npts, "fast_unscaled_ms": 1e3 * t_unscaled / npts,
            "fast_kappa0.5_ms": 1e3 * t_kappa05 / npts, "fast_careful_ms": 1e3 * t_careful / npts,
            "fast_numba_ms": 1e3 * t_numba / npts,
            "floor_heyoka_ms": 1e3 * t_hy / npts, "floor_dop853_ms": 1e3 * t_dop / npts,
            "scipy/fast": t_sp * per / (t_fast / npts), "paper/fast": t_paper / t_fast, "fast/floor": t_fast / t_hy,
            "nfev_scipy": nfev_sp, "nfev_paper": st_paper[:, 1].mean(), "steps_fast": st_fast[:, 1].mean(),
            "steps_floor": steps_hy / states.shape[0], "nfev_dop853_floor": nfev_dop / states.shape[0],
            "steps_unscaled": st_unscaled[:, 1].mean(),
        })
    t = pd.DataFrame(rows)
    pd.set_option("display.width", 250)
    lines.append("(times per point; nfev/steps per trajectory; SciPy: one trajectory timed once, times the "
                 "trajectories per point)\n")
    lines.append(t.to_string(index=False, float_format=lambda x: f"{x:.3g}") + "\n")
    tot = t[["scipy_ms", "paper_ms", "fast_ms", "floor_heyoka_ms", "floor_dop853_ms", "dense_only_ms", "fast_5e-8_ms",
             "floor_heyoka_5e-8_ms", "fast_1e-10_ms", "fast_generic_ms", "fast_unscaled_ms",
             "fast_kappa0.5_ms", "fast_careful_ms", "fast_numba_ms"]].mul(t.points, axis=0).sum()
    n = t.points.sum()
    lines.append(f"\nwhere the fast mode's time goes (all points): heyoka's bare flow {tot.floor_heyoka_ms / n:.3g} ms "
                 f"per point, the panels and the states at the quadrature nodes (on the steps' Taylor polynomials) "
                 f"{(tot.dense_only_ms - tot.floor_heyoka_ms) / n:.3g} ms (dense_only = fast mode without its "
                 f"quadrature: {tot.dense_only_ms / tot.floor_heyoka_ms:.2f}x the bare flow), the quadrature "
                 f"{(tot.fast_ms - tot.dense_only_ms) / n:.3g} ms; with the kernel for any resolution "
                 f"(fast_generic: fast._run_batch, numba's code, the sizes not compile-time constants) the fast mode "
                 f"takes {tot.fast_generic_ms / n:.3g} ms, its quadrature {(tot.fast_generic_ms - tot.dense_only_ms) / n:.3g} ms "
                 f"(numba's kernel for the constant sizes, fast_numba: "
                 f"{100 * (1 - (tot.fast_numba_ms - tot.dense_only_ms) / (tot.fast_generic_ms - tot.dense_only_ms)):.0f} % "
                 f"less quadrature time)\n")
    lines.append(f"\nall {n} points: mean ms/point  scipy {tot.scipy_ms / n:.4g}, paper {tot.paper_ms / n:.4g}, "
                 f"fast {tot.fast_ms / n:.4g}, heyoka floor {tot.floor_heyoka_ms / n:.4g}, dop853 floor "
                 f"{tot.floor_dop853_ms / n:.4g}\n")
    lines.append(f"ratios of the totals: scipy/fast {tot.scipy_ms / tot.fast_ms:.1f}x, paper/fast "
                 f"{tot.paper_ms / tot.fast_ms:.2f}x, fast/heyoka floor {tot.fast_ms / tot.floor_heyoka_ms:.2f}x, "
                 f"fast/dop853 floor {tot.fast_ms / tot.floor_dop853_ms:.2f}x\n")
    lines.append(f"targets: scipy/fast >= 400 ({'met' if tot.scipy_ms / tot.fast_ms >= 400 else 'NOT met'}), "
                 f"paper/fast >= 3 ({'met' if tot.paper_ms / tot.fast_ms >= 3 else 'NOT met'}), "
                 f"fast/floor <= 1.5 ({'met' if tot.fast_ms / tot.floor_heyoka_ms <= 1.5 else 'NOT met'})\n")
    lines.append(f"the fast mode at tol 1e-8 integrates at Taylor order {fast.taylor_order(rtol)} (heyoka tolerance "
                 f"{fast.heyoka_tolerance(rtol):.3g}); at tol 5e-8 (Taylor order {fast.taylor_order(TOL11)}, its order at 1e-8 "
                 f"until session 11, where regular orbits' LDs were off by up to 1.4e-7: fast_ld_accuracy.txt): fast "
                 f"{tot['fast_5e-8_ms'] / n:.4g} ms/point ({tot['fast_5e-8_ms'] / tot.fast_ms:.2f}x tol 1e-8), paper@1e-8/fast@5e-8 "
                 f"{tot.paper_ms / tot['fast_5e-8_ms']:.2f}x, fast/heyoka floor at 5e-8 "
                 f"{tot['fast_5e-8_ms'] / tot['floor_heyoka_5e-8_ms']:.2f}x; at tol 1e-10 (order {fast.taylor_order(1e-10)}) "
                 f"{tot['fast_1e-10_ms'] / n:.4g} ms/point ({tot['fast_1e-10_ms'] / tot.fast_ms:.2f}x)\n")
    lines.append("energy kept over tau = 700, significant digits -log10(|H(tau) - H0| / max(1, |H0|)) over the "
                 f"{len(digits['fast'])} trajectories: " + ", ".join(
                     f"{m} worst {np.min(d):.2f}, median {np.median(d):.2f}" for m, d in digits.items()) + "\n")
    steps = (t.steps_fast * t.points).sum() / (t.steps_unscaled * t.points).sum()
    lines.append(f"the momentum scaling (ldpend.fast._momentum_scale; fast_unscaled: without it, as before session 13): "
                 f"fast/fast_unscaled {tot.fast_ms / tot.fast_unscaled_ms:.3f}x, Taylor steps {steps:.3f}x; paper/"
                 f"fast_unscaled {tot.paper_ms / tot.fast_unscaled_ms:.2f}x\n")
    lines.append(f"the plain/careful switch (ldpend.fast.KAPPA = {fast.KAPPA}; fast_kappa0.5: 0.5, as before session 14): "
                 f"fast/fast_kappa0.5 {tot.fast_ms / tot['fast_kappa0.5_ms']:.3f}x; paper/fast_kappa0.5 "
                 f"{tot.paper_ms / tot['fast_kappa0.5_ms']:.2f}x\n")
    lines.append(f"the Hermite rule (ldpend.fast.KAPPA_HERMITE = {fast.KAPPA_HERMITE}; fast_careful: the careful quadrature "
                 f"in its place, as before session 16): fast/fast_careful {tot.fast_ms / tot.fast_careful_ms:.3f}x; "
                 f"paper/fast_careful {tot.paper_ms / tot.fast_careful_ms:.2f}x; the {len(digits['fast'])} LDs move by "
                 f"at most {hermite_moved:.2g} (relative)\n")
    lines.append(f"the quadrature's SIMD parts (ldpend._simd, LLVM IR: the fields at the nodes, the choice of rule and "
                 f"the plain and Hermite rules of four lanes at a time; the careful quadrature's coefficients, scans "
                 f"and Gauss-Jacobi pieces four at a time; fast_numba: numba's code instead, "
                 f"fast.simd(False), as before session 18): fast/fast_numba {tot.fast_ms / tot.fast_numba_ms:.3f}x, "
                 f"the same {len(digits['fast'])} LDs bit for bit (asserted); paper/fast_numba "
                 f"{tot.paper_ms / tot.fast_numba_ms:.2f}x, fast_numba/floor "
                 f"{tot.fast_numba_ms / tot.floor_heyoka_ms:.2f}x\n")
    write("cost", lines)


#: Candidate resolutions of the settings part (panel width in Taylor steps, nodes, Jacobi nodes).
SETTINGS = [(6.0, 6, 8), (5.0, 6, 8), (4.0, 6, 8), (3.5, 6, 8), (3.0, 6, 8), (2.0, 6, 8), (2.0, 8, 8)]
#: One tolerance per Taylor order 11, 12, 13, 15 (``fast.taylor_order``; the order alone sets the trajectory).
SETTINGS_TOLS = (TOL11, 1e-8, 1e-9, 1e-11)


def part_settings():
    """Per tolerance: the integration's own error (the fast mode with the reference's fine
    quadrature, against ``reference_ld``), then per resolution the quadrature's own error (against
    that same trajectory with the fine quadrature), the total error and the cost per point.  This
    is where ``fast.RESOLUTION`` comes from."""
    numba.set_num_threads(1)
    points = [POINTS[i] for i in np.flatnonzero(sali_labels() == "regular")] + HOLDOUT
    n_bench = len(points) - len(HOLDOUT)
    cases = []
    for alpha, sigma, energy, theta1, p1 in points:
        pend = L.DoublePendulum(alpha, sigma)
        states = five_states(pend, energy, theta1, p1)
        cases.append((pend, states, fast.reference_ld(pend, states[:1])[0]))
    lines = [header("Quadrature resolution by tolerance: the integration's and the quadrature's error, cost")]
    lines.append(f"# {len(cases)} regular points (SALI): the {n_bench} of POINTS and the {len(HOLDOUT)} of HOLDOUT (the "
                 f"_holdout columns: their maximum alone); split of base panels: fast.SPLIT = {fast.SPLIT}; "
                 "errors: the centre's LD, relative. integration: fast mode with "
                 f"the fine quadrature {REF} against ldpend.fast.reference_ld; quadrature: against the same "
                 "trajectory with the fine quadrature; total: against reference_ld. ms_per_point: five trajectories, "
                 "one thread, best of 3. default: the resolution fast.RESOLUTION picks at that tolerance.\n")
    rows = []
    for tol in SETTINGS_TOLS:
        with fast.quadrature(**REF):
            fine = np.array([L.lagrangian_descriptor(pend, states[:1], mode="fast", rtol=tol, atol=tol)[0]
                             for pend, states, _ in cases])
        ref = np.array([c[2] for c in cases])
        integ = np.abs(fine / ref - 1)
        lines.append(f"tol {tol:g} (Taylor order {fast.taylor_order(tol)}): integration error max {integ.max():.2e} "
                     f"(POINTS {integ[:n_bench].max():.2e}, HOLDOUT {integ[n_bench:].max():.2e}), median "
                     f"{np.median(integ):.2e}\n")
        for panel_steps, n_nodes, n_jacobi in SETTINGS:
            with fast.quadrature(panel_steps, n_nodes, n_jacobi):
                t, ld = 0.0, []
                for pend, states, _ in cases:
                    dt, out, _, _ = best_of(lambda: _timed(integrate_ld, pend, states, "fast", tol))
                    t += dt
                    ld.append(out[0])
            ld = np.array(ld)
            quad = np.abs(ld / fine - 1)
            total = np.abs(ld / ref - 1)
            rows.append({"tol": tol, "order": fast.taylor_order(tol), "panel_steps": panel_steps, "n_nodes": n_nodes,
                         "n_jacobi": n_jacobi,
                         "default": "*" if fast.resolution(tol) == (panel_steps, n_nodes, n_jacobi) else "",
                         "ms_per_point": 1e3 * t / len(cases), "integration_max": integ.max(), "quadrature_max": quad.max(),
                         "quadrature_max_holdout": quad[n_bench:].max(), "quadrature_median": np.median(quad),
                         "total_max": total.max(), "total_max_holdout": total[n_bench:].max(),
                         "total_median": np.median(total),
                         "below_1e-8": f"{(total < 1e-8).sum()}/{len(total)}"})
    t = pd.DataFrame(rows)
    lines.append("\n" + t.to_string(index=False, float_format=lambda x: f"{x:.3g}") + "\n")
    write("settings", lines)


#: (alpha, sigma) at the quartiles of the study's cost (cumulative share of the cost-weighted pairs
#: of ``sweep.study_cost``: 0.25, 0.51, 0.76).
SCALE_SAMPLE = [(1.0, 0.25), (0.125, 0.5), (0.125, 0.25)]


def todays_cost_factor(coarse):
    """Today's cost / the stored cost, on the median-cost level of each pair of ``SCALE_SAMPLE``.

    The levels are recomputed together in a temporary store with the stored sweep's settings (same
    seeds, so the same points) on a local Dask cluster with one worker per core, as the stored
    sweeps ran (a task's timing depends on whether the other core is busy), and their points are
    compared with the stored ones.
    """
    import json
    import tempfile

    from ldpend import sweep

    settings = sweep.SweepSettings(**json.loads((Path(coarse) / "manifest.json").read_text())["settings"])
    stored_levels = sweep.read_levels(coarse)
    stored_points = sweep.read_points(coarse)
    levels = []
    for alpha, sigma in SCALE_SAMPLE:
        lv = stored_levels[(stored_levels.alpha == alpha) & (stored_levels.sigma == sigma)].sort_values("seconds")
        levels.append(sweep.Level(alpha, sigma, float(lv.iloc[len(lv) // 2].energy)))
    warm_up((settings.mode,))  # the workers then load the kernels from numba's disk cache
    with tempfile.TemporaryDirectory() as tmp:
        sweep.run_sweep(Path(tmp) / "s", levels, settings, progress=False, log=lambda m: None)
        now = sweep.read_levels(Path(tmp) / "s")
        points = sweep.read_points(Path(tmp) / "s")
    rows = []
    key = ["chunk", "index"]
    cols = ["theta1", "p1", "LD", "D", "R", "C", "S", "nfev"]
    for level in levels:
        def pick(df):
            return df[(df.alpha == level.alpha) & (df.sigma == level.sigma) & (df.energy == level.energy)]

        a = pick(points).sort_values(key).reset_index(drop=True)
        b = pick(stored_points).sort_values(key).reset_index(drop=True)
        same_points = len(a) == len(b) and all(np.array_equal(a[c].to_numpy(), b[c].to_numpy()) for c in ("theta1", "p1"))
        bitwise = same_points and all(np.array_equal(a[c].to_numpy(), b[c].to_numpy(), equal_nan=True) for c in cols)
        stored_s = float(pick(stored_levels).seconds.iloc[0])
        today_s = float(pick(now).seconds.iloc[0])
        row = {"alpha": level.alpha, "sigma": level.sigma, "energy": level.energy, "points": len(a),
               "stored_s": stored_s, "today_s": today_s, "today/stored": today_s / stored_s, "bitwise": bitwise}
        if same_points:  # how far today's values are from the stored ones (relative), and the level's decisions
            for c in ("LD", "D", "S"):
                row[f"max_rel_{c}"] = float(np.nanmax(np.abs(a[c].to_numpy() / b[c].to_numpy() - 1.0)))
            sl, nl = pick(stored_levels).iloc[0], pick(now).iloc[0]
            row["same_fractions"] = all(sl[f"fraction_{k}"] == nl[f"fraction_{k}"] for k in ("D", "R", "C", "S"))
            row["max_dfraction"] = max(abs(sl[f"fraction_{k}"] - nl[f"fraction_{k}"]) for k in ("D", "R", "C", "S"))
            # the fractions that moved by more than 0.02 (stored -> today, and the histogram's peaks), and SALI's
            row["moved"] = "; ".join(
                f"{k} {sl[f'fraction_{k}']:.2f}->{nl[f'fraction_{k}']:.2f} ({int(nl[f'modality_{k}'])} peak(s))"
                for k in ("D", "R", "C", "S") if abs(sl[f"fraction_{k}"] - nl[f"fraction_{k}"]) > 0.02 + 1e-9) or "-"
            pend = L.DoublePendulum(level.alpha, level.sigma)
            sali = L.sali(pend, level.energy, a.theta1.to_numpy(), a.p1.to_numpy(), t_final=2000.0)
            row["SALI_fraction"] = float(np.mean(sali["chaotic"]))
        rows.append(row)
    sample = pd.DataFrame(rows)
    return sample.today_s.sum() / sample.stored_s.sum(), sample


def part_scale():
    """Core-hours of the paper's study and of the book's sweeps, from the stored sweeps' own timings,
    and the factor by which today's code changes them (:func:`todays_cost_factor`)."""
    from ldpend import sweep

    data = Path(__file__).resolve().parent.parent / "data"
    lines = [header("Scale: core-hours from the stored sweeps' task timings (one core each); the today/stored "
                    "column measured on the machine below")]
    hours, pairs = sweep.study_cost(data / "alpha1_fast_n100", data / "fig5_slice_n100")
    lines.append(f"fast mode: {len(pairs)} pairs of the Figure 5 slice (16 energies each), scaled to the full "
                 f"energy range by the alpha = 1 sweep's ratio at the same sigma: "
                 f"{pairs.full_range_ms.min():.0f} to {pairs.full_range_ms.max():.0f} ms per point, mean "
                 f"{pairs.full_range_ms.mean():.0f}\n")
    # the paper's mode against the fast mode on the same pair, all 170 levels (alpha = 1, sigma = 8)
    paper = sweep.read_levels(data / "alpha1_sigma8_n200")
    fastlv = sweep.read_levels(data / "alpha1_fast_n100")
    fastlv = fastlv[(fastlv.alpha == 1.0) & (fastlv.sigma == 8.0)]
    paper_ms = 1e3 * paper.seconds.sum() / paper.n_points.sum()
    fast_ms = 1e3 * fastlv.seconds.sum() / fastlv.n_points.sum()
    lines.append(f"paper/fast at alpha = 1, sigma = 8 over its 170 levels: {paper_ms:.0f} / {fast_ms:.0f} ms per "
                 f"point = {paper_ms / fast_ms:.2f}x (timings of runs that shared the 2 cores are upper bounds)\n")
    lines.append(f"paper's full study (81 pairs x 170 levels x 1e4 points): fast mode {hours:,.0f}, paper mode about "
                 f"{hours * paper_ms / fast_ms:,.0f} core-hours\n")
    factor, sample = todays_cost_factor(data / "fig5_slice_n100")
    lines.append("\nthe stored timings against today's code: one level (the pair's median-cost level) of three pairs "
                 "of the Figure 5 slice, at the quartiles of the study's cost (weighted by it), recomputed "
                 "now with the store's settings (ldpend.sweep.run_sweep, a local cluster of one worker per core; "
                 "timings are the tasks' own, one core each):\n")
    lines.append(sample.to_string(index=False, float_format=lambda x: f"{x:.4g}") + "\n")
    lines.append(f"today / stored: {factor:.2f}, so the fast-mode study is about {hours * factor:,.0f} core-hours with "
                 f"today's code (the points recomputed are bitwise the stored ones: "
                 f"{'yes' if sample.bitwise.all() else 'no; max_rel_*: the largest relative difference from the stored values, same_fractions: the level chaotic fractions of all four indicators unchanged, max_dfraction: the largest change of one, moved: the fractions that changed by more than 0.02 and the number of peaks of the histogram today; SALI_fraction: the chaotic fraction of the level by SALI, t_final 2000'})\n")
    for name in ("alpha1_fast_n100", "alpha1_sigma8_n200", "fig5_slice_n100"):
        st = sweep.sweep_status(data / name)
        lines.append(f"book sweep data/{name}: {st.core_hours.sum():.2f} core-hours "
                     f"({int(st.levels_done.sum())} of {int(st.levels.sum())} levels)\n")
    write("scale", lines)


def _timed(fn, pend, states, mode, rtol, pilot_of=None):
    t0 = time.perf_counter()
    ld, final, stats, drift = fn(pend, states, mode=mode, rtol=rtol, atol=rtol, pilot_of=pilot_of)
    return time.perf_counter() - t0, ld, stats, drift


#: Levels where the classification part counts how often a point's own pilot and its neighbours'
#: would give different quadrature panels or momentum scales (``pilot_mismatch``).
PILOT_LEVELS = [(1.0, 1.0, 20.0), (1.0, 8.0, 0.0), (1.0, 8.0, 20.0), (1.0, 8.0, 100.0), (0.0625, 0.0625, 1.0)]


def pilot_mismatch(alpha, sigma, energy, n, seed=1):
    """Of ``n`` points of the level, how many have a valid neighbour (spacing 1e-4) whose own pilot
    (``fast.pilot``) gives another panel count, and another momentum scale, than the point's: what
    ``chaos_indicators``'s ``pilot_of`` (each neighbour on its centre's pilot) removes."""
    from ldpend.section import neighbours

    pend = L.DoublePendulum(alpha, sigma)
    pts = L.sample_section(pend, energy, n, seed=seed)
    centre = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    nb_states, valid = neighbours(pend, energy, pts[:, 0], pts[:, 1], 1e-4)
    panel_steps = fast.resolution(1e-8)[0]
    counts = []
    for st in (centre, nb_states.reshape(-1, 4)):
        steps, scales = fast.pilot(pend, st, TAU, 1e-8)
        counts.append((fast._panel_grid(steps, TAU, fast.PILOT_TIME, panel_steps, fast.PANEL_QUANTUM)[0], scales))
    (n_c, p_c), (n_nb, p_nb) = counts
    n_nb, p_nb = n_nb.reshape(n, 4), p_nb.reshape(n, 4)
    other_panels = (valid & (n_nb != n_c[:, None])).any(axis=1)
    other_scale = (valid & (p_nb != p_c[:, None])).any(axis=1)
    return int(other_panels.sum()), int(other_scale.sum())


#: Levels where the classification part compares the indicators of SALI-regular orbits (100 points per
#: level, seed 21; SALI t_final 5000: a sticky orbit at (1, 8, -5) that SALI calls regular at 2000
#: crosses its threshold at 2556) with converged ones, for each mode and for the fast mode with the
#: plain/careful switch of before session 14 (``kappa_0.5``: ``fast.KAPPA = 0.5``).
REGULAR_LEVELS = [(1.0, 8.0, 20.0), (1.0, 1.0, 20.0), (1.0, 8.0, 100.0), (1.0, 8.0, -5.0)]


def regular_orbits(n=100, seed=21, t_final=5000.0):
    """Lines: per level of ``REGULAR_LEVELS``, each mode's worst factor per indicator on the SALI-regular
    orbits, how many orbits have an indicator beyond a factor 2, and which."""
    lines = [f"\n## Regular orbits at {len(REGULAR_LEVELS)} more levels: {n} points per level "
             f"(sample_section, seed {seed}), those SALI (t_final {t_final:g}) calls regular; D, R, C, S / converged "
             f"(fast mode, tol 1e-12, quadrature {REF2}), rtol 1e-8; kappa_0.5: the fast mode with fast.KAPPA = 0.5 "
             f"(before session 14; now {fast.KAPPA})\n"]
    variants = {"paper": dict(mode="paper"), "fast": dict(mode="fast"), "kappa_0.5": dict(mode="fast")}
    total = {m: 0 for m in variants}
    n_reg = 0
    for alpha, sigma, energy in REGULAR_LEVELS:
        pend = L.DoublePendulum(alpha, sigma)
        pts = L.sample_section(pend, energy, n, seed=seed)
        chaotic = L.sali(pend, energy, pts[:, 0], pts[:, 1], t_final=t_final)["chaotic"].to_numpy(dtype=bool)
        reg = pts[~chaotic]
        n_reg += len(reg)
        with fast.quadrature(**REF2):
            conv = L.chaos_indicators(pend, energy, reg[:, 0], reg[:, 1], mode="fast", rtol=1e-12, atol=1e-12)
        parts = []
        for m, kw in variants.items():
            with kappa(0.5) if m == "kappa_0.5" else contextlib.nullcontext():
                f = indicator_factors(L.chaos_indicators(pend, energy, reg[:, 0], reg[:, 1], **kw), conv)
            worst = np.maximum.reduce([f[k] for k in INDICATORS])
            beyond = np.flatnonzero(worst > 2)
            total[m] += beyond.size
            text = f"{m}: " + ", ".join(f"{k} {f[k].max():.3g}" for k in INDICATORS) + f"; {beyond.size} beyond 2"
            if m != "paper" and beyond.size:
                text += " (" + ", ".join(f"({reg[i, 0]:.4f}, {reg[i, 1]:.4f}): "
                                         + "/".join(f"{f[k][i]:.2f}" for k in INDICATORS) for i in beyond) + ")"
            parts.append(text)
        lines.append(f"alpha = {alpha:g}, sigma = {sigma:g}, H0 = {energy:g}: {len(reg)} regular; worst factor "
                     + "; ".join(parts) + "\n")
    lines.append(f"all levels: {n_reg} regular orbits; with an indicator beyond a factor 2: "
                 + ", ".join(f"{m} {c}" for m, c in total.items()) + "\n")
    return lines


def part_classification(n_class):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [header(f"Classification: fast vs paper mode on {n_class}-point ensembles, rtol = 1e-8")]
    cases = [(1.0, 1.0, 20.0), (1.0, 8.0, 0.0)]
    fig, axes = plt.subplots(len(cases), 4, figsize=(16, 4 * len(cases)), squeeze=False)
    for row, (alpha, sigma, energy) in enumerate(cases):
        pend = L.DoublePendulum(alpha, sigma)
        pts = L.sample_section(pend, energy, n_class, seed=1)
        res = {}
        secs = {}
        for mode in ("paper", "fast"):
            t0 = time.perf_counter()
            res[mode] = L.chaos_indicators(pend, energy, pts[:, 0], pts[:, 1], mode=mode)
            secs[mode] = time.perf_counter() - t0
        lines.append(f"\n## alpha = {alpha:g}, sigma = {sigma:g}, H0 = {energy:g}: {n_class} points; wall time "
                     f"({numba.get_num_threads()} threads) paper {secs['paper']:.1f} s, fast {secs['fast']:.1f} s\n")
        classified = {m: L.classify(res[m]).table for m in res}
        truth = L.sali(pend, energy, pts[:, 0], pts[:, 1], t_final=2000.0)["chaotic"].to_numpy(dtype=bool)
        # the indicators of the regular orbits (by SALI) against converged ones (tol 1e-12, quadrature REF2)
        reg = ~truth
        with fast.quadrature(**REF2):
            conv = L.chaos_indicators(pend, energy, pts[reg, 0], pts[reg, 1], mode="fast", rtol=1e-12, atol=1e-12)
        parts = []
        for m in res:
            factor = indicator_factors(res[m][reg], conv)
            parts.append(f"{m}: " + ", ".join(f"{k} worst {f.max():.3g}, {int((f > 2).sum())} beyond 2" for k, f in factor.items()))
        lines.append(f"indicators of the {int(reg.sum())} regular orbits (SALI) / converged (fast mode, tol 1e-12, "
                     f"quadrature {REF2}): " + "; ".join(parts) + "\n")
        for j, k in enumerate(INDICATORS):
            cl = {m: classified[m][f"chaotic_{k}"].to_numpy(dtype=bool, na_value=False) for m in res}
            agree = np.mean(cl["paper"] == cl["fast"])
            frac = {m: np.mean(cl[m]) for m in cl}
            dis = cl["paper"] != cl["fast"]
            lines.append(f"{k}: agreement {agree:.3f}; chaotic fraction paper {frac['paper']:.3f}, fast "
                         f"{frac['fast']:.3f}; disagreements {int(dis.sum())} (SALI, t_final 2000, sides with fast "
                         f"on {int((cl['fast'] == truth)[dis].sum())}, with paper on {int((cl['paper'] == truth)[dis].sum())}); "
                         f"agreement with SALI: paper {np.mean(cl['paper'] == truth):.3f}, fast {np.mean(cl['fast'] == truth):.3f}\n")
            ax = axes[row, j]
            same = cl["paper"] == cl["fast"]
            ax.scatter(pts[same, 0], pts[same, 1], s=4, c=np.where(cl["fast"][same], "tab:red", "tab:blue"), alpha=0.4)
            ax.scatter(pts[~same, 0], pts[~same, 1], s=30, facecolors="none", edgecolors="k",
                       label="modes disagree")
            ax.set_title(f"{k}: α={alpha:g} σ={sigma:g} H0={energy:g}, agree {agree:.3f}")
            ax.set_xlabel("θ1")
            ax.set_ylabel("p1")
            if j == 0:
                ax.legend(loc="upper right", fontsize=8)
    lines.append(f"\n## Neighbours on their own pilots ({n_class} points per level, tol 1e-8): points with a "
                 "neighbour whose own panel count / momentum scale differs from the point's\n")
    for alpha, sigma, energy in PILOT_LEVELS:
        panels, scale = pilot_mismatch(alpha, sigma, energy, n_class)
        lines.append(f"alpha = {alpha:g}, sigma = {sigma:g}, H0 = {energy:g}: panel count {panels} "
                     f"({panels / n_class:.1%}), momentum scale {scale} ({scale / n_class:.1%})\n")
    lines += regular_orbits()
    fig.suptitle("Fast vs paper mode: red/blue = chaotic/regular (both agree), black circles = disagreement")
    fig.tight_layout()
    RESULTS.mkdir(exist_ok=True)
    fig.savefig(RESULTS / "fast_ld_classification.png", dpi=80)
    write("classification", lines)


@numba.njit(error_model="numpy")
def _panel_components(st, n_panels, n_nodes, alpha, beta, half, kappa, lam):
    """The field's components on each panel of one trajectory (``st``: the states at the nodes,
    (n_panels * n_nodes, 6, 1)), as the kernel's ``fast._panels_sized`` sorts them (its test:
    ``fast._rule_kind``): the number that take the plain rule; the
    node values and derivatives d/dx of those that take the Hermite rule (``fast._hermite_rule``),
    as arrays (1, n_nodes, count) in that function's layout; the Hermite data (values, then
    derivatives) of the others, for the careful quadrature, with a flag for a sign change among
    the nodes; and the sign changes of each component along all the nodes in time order (its
    zeros on the trajectory, as far as the nodes resolve them)."""
    fv = np.empty((4, n_nodes, 1))
    dfv = np.empty((4, n_nodes, 1))
    datas = np.empty((4 * n_panels, 2 * n_nodes))
    sign = np.zeros(4 * n_panels, dtype=np.bool_)
    hf = np.empty((1, n_nodes, 4 * n_panels))
    hd = np.empty((1, n_nodes, 4 * n_panels))
    nh = 0
    nc = 0
    plain = 0
    zeros = 0
    last = np.zeros(4)
    for k in range(n_panels):
        fast._node_fields(st, k * n_nodes, n_nodes, alpha, beta, np.array([half]), fv, dfv)
        for i in range(4):
            pos = False
            neg = False
            for m in range(n_nodes):
                a = fv[i, m, 0]
                zeros += a * last[i] < 0.0
                last[i] = a if a != 0.0 else last[i]
                pos = pos or a > 0.0
                neg = neg or a < 0.0
            kind = fast._rule_kind(fv, i, 0, n_nodes, kappa, lam)
            if kind == 2:
                for m in range(n_nodes):
                    datas[nc, m] = fv[i, m, 0]
                    datas[nc, n_nodes + m] = dfv[i, m, 0]
                sign[nc] = pos and neg
                nc += 1
            elif kind == 1:
                for m in range(n_nodes):
                    hf[0, m, nh] = fv[i, m, 0]
                    hd[0, m, nh] = dfv[i, m, 0]
                nh += 1
            else:
                plain += 1
    return plain, hf[:, :, :nh], hd[:, :, :nh], datas[:nc], sign[:nc], zeros


@numba.njit(error_model="numpy")
def _hermite_seconds(hf, hd, n_nodes, hx, hw, p, hv, block):
    """The time ``fast._hermite_rule`` takes on the components of ``hf``, ``hd``
    (:func:`_panel_components`), each ``block`` of them timed on its second run, and the sum of
    its results (so that the work is not optimised away)."""
    seconds = 0.0
    total = 0.0
    n = hf.shape[2]
    for b0 in range(0, n, block):
        b1 = min(n, b0 + block)
        for rep in range(2):
            with numba.objmode(t0="f8"):
                t0 = time.perf_counter()
            for j in range(b0, b1):
                total += fast._hermite_rule(hf, hd, 0, j, n_nodes, hx, hw, p, hv)
            with numba.objmode(t1="f8"):
                t1 = time.perf_counter()
        seconds += t1 - t0
    return seconds, total


@numba.njit(error_model="numpy")
def _careful_all(minv_t, datas, xn, tx, tw, p, ws, chunk, items, values, simd_f, datas_t):
    """``ldpend._quadrature.careful_batch`` on ``datas`` in batches of ``chunk`` (compiled for
    constant sizes at 6 nodes and 8-node Jacobi rules, as the kernel ``fast._panels_6_8``); each
    interpolant's item count (the workspace's ``n_items``: the zeros and minima of |P| its scan
    found) goes to ``items``, its integral to ``values``.  With ``simd_f`` = the kernel's
    ``fast._simd_functions(...)`` (not 0), as the SIMD kernel does it: ``fast._careful_simd`` (the
    first stages by ``ldpend._simd.careful_start`` on the data transposed into ``datas_t``, (12,
    chunk), the rest by ``careful_given`` with the pieces by ``ldpend._simd.jacobi_pieces``)."""
    constant = xn.size == 6 and datas.shape[1] == 12 and tx.shape[1] == 8
    params = np.zeros(3)
    for c0 in range(0, datas.shape[0], chunk):
        nc = min(chunk, datas.shape[0] - c0)
        if simd_f[1] != 0:
            fast._careful_simd(minv_t, datas[c0:c0 + nc], nc, xn, tx, tw, p, ws, 6, 8, datas_t, params, simd_f)
        elif constant:
            fast._q.careful_sized(minv_t, datas[c0:c0 + nc], nc, xn, tx, tw, p, ws, 6, 12, 8)
        else:
            fast._q.careful_batch(minv_t, datas[c0:c0 + nc], nc, xn, tx, tw, p, ws)
        items[c0:c0 + nc] = ws[4][:nc]
        values[c0:c0 + nc] = ws[-1][:nc]


@numba.njit(error_model="numpy")
def _careful_seconds(minv_t, datas, xn, tx, tw, p, ws, chunk, items, block, simd_f, datas_t):
    """The time :func:`_careful_all` takes on ``datas``, each ``block`` of them (a few hundred:
    within the caches, as the kernel's, which it has just computed) timed on its second run."""
    seconds = 0.0
    values = np.empty(datas.shape[0])
    for b0 in range(0, datas.shape[0], block):
        d = datas[b0:b0 + block]
        it = items[b0:b0 + block]
        v = values[b0:b0 + block]
        _careful_all(minv_t, d, xn, tx, tw, p, ws, chunk, it, v, simd_f, datas_t)
        with numba.objmode(t0="f8"):
            t0 = time.perf_counter()
        _careful_all(minv_t, d, xn, tx, tw, p, ws, chunk, it, v, simd_f, datas_t)
        with numba.objmode(t1="f8"):
            t1 = time.perf_counter()
        seconds += t1 - t0
    return seconds


def _node_samples(ta, grid, count, scale):
    """Up to ``count`` of the quadrature nodes ``grid`` (times, increasing) with the Taylor
    coefficients of the step of heyoka's integrator ``ta`` (scalar, at time 0, momenta divided by
    ``scale``) that holds each: ``(tc, d)``, ``tc[g, o, v]`` coefficient ``o`` of variable ``v``
    (the momenta's multiplied back by ``scale``; padded with zeros to 8 variables) and ``d[g]`` the
    node's offset from its step's start, for :func:`_ideal_nodes`."""
    tc = np.zeros((count, ta.order + 1, 8))
    d = np.empty(count)
    g = 0
    while g < count and g < grid.size:
        t0 = ta.time
        ta.step(write_tc=True)
        while g < count and g < grid.size and grid[g] <= ta.time:
            tc[g, :, :6] = ta.tc.T
            tc[g, :, 4:6] *= scale
            d[g] = grid[g] - t0
            g += 1
    return tc[:g], d[:g]


@numba.njit(error_model="numpy")
def _ideal_nodes(tc, d, wn, alpha, beta):
    """The arithmetic the quadrature needs at each node, alone: the state from the step's Taylor
    polynomials (the kernel's Horner recurrences, the six variables side by side), the field
    (``fast._field``), |f_i|^p of its four components (p = 1/2) and their weighted sum (the plain
    rule's); no walk over the steps, no derivatives, no test of which rule applies.  ``tc``, ``d``:
    :func:`_node_samples`; returns the sum (so that the work is not optimised away)."""
    order = tc.shape[1] - 1
    n_nodes = wn.size
    total = 0.0
    st = np.empty(8)
    for g in range(d.size):
        x = d[g]
        for v in range(8):
            st[v] = tc[g, order, v]
        for o in range(order - 1, -1, -1):
            for v in range(8):
                st[v] = fast._q.fma(st[v], x, tc[g, o, v])
        f0, f1, f2, f3 = fast._field(st[0], st[1], st[2], st[3], st[4], st[5], alpha, beta)
        total += wn[g % n_nodes] * (math.sqrt(abs(f0)) + math.sqrt(abs(f1)) + math.sqrt(abs(f2)) + math.sqrt(abs(f3)))
    return total


@numba.njit(error_model="numpy")
def _ideal_signs(minv_t, datas, xn, tx, tw, out):
    """The arithmetic of a component with a sign change among the nodes, alone: the Hermite
    interpolant's coefficients (``datas[c] @ minv_t``, as the careful quadrature), three Newton steps
    on it from the secant point of the first pair of nodes with a sign change, and the two 8-node
    Gauss--Jacobi rules (p = 1/2) on the pieces on either side of that zero; no scan of the margins
    and nodes for other zeros and near-zero minima, no events, no graded pieces: what the careful
    quadrature of ``ldpend._quadrature`` does beyond this is there for accuracy.  Each result goes
    to ``out[c]``."""
    nd = datas.shape[1]
    nq = tx.shape[1]
    n = xn.size
    coef = np.empty(nd)
    xs = np.empty(2 * nq)
    fs = np.empty(2 * nq)
    for c in range(datas.shape[0]):
        for k in range(nd):
            coef[k] = 0.0
        for m in range(nd):
            dm = datas[c, m]
            for k in range(nd):
                coef[k] = fast._q.fma(minv_t[m, k], dm, coef[k])
        a, b, fa, fb = -1.0, 1.0, -1.0, 1.0
        for m in range(n - 1):
            if (datas[c, m] > 0.0) != (datas[c, m + 1] > 0.0):
                a, b, fa, fb = xn[m], xn[m + 1], datas[c, m], datas[c, m + 1]
                break
        r = a - fa * (b - a) / (fb - fa)
        for _ in range(3):
            fx = coef[nd - 1]
            dx = 0.0
            for k in range(nd - 2, -1, -1):
                dx = fast._q.fma(dx, r, fx)
                fx = fast._q.fma(fx, r, coef[k])
            r = min(max(r - fx / dx, a), b)
        h1 = 0.5 * (r + 1.0)
        h2 = 0.5 * (1.0 - r)
        for m in range(nq):
            xs[m] = -1.0 + h1 * (tx[2, m] + 1.0)  # rule 2: the zero at the right end
            xs[nq + m] = r + h2 * (tx[1, m] + 1.0)  # rule 1: at the left end
        for m in range(2 * nq):
            fs[m] = coef[nd - 1]
        for k in range(nd - 2, -1, -1):
            ck = coef[k]
            for m in range(2 * nq):
                fs[m] = fast._q.fma(fs[m], xs[m], ck)
        s1 = 0.0
        s2 = 0.0
        for m in range(nq):
            s1 = fast._q.fma(tw[2, m], math.sqrt(abs(fs[m])), s1)
            s2 = fast._q.fma(tw[1, m], math.sqrt(abs(fs[nq + m])), s2)
        out[c] = h1 * s1 + h2 * s2


@numba.njit(error_model="numpy")
def _ideal_nodes_simd(tct, d, wn, alpha, beta, block):
    """:func:`_ideal_nodes` vectorised across nodes: ``block`` nodes at a time, every operation a loop
    over them (numba's loop vectoriser; the block a run-time value, so that LLVM does not unroll the
    loops instead; a 1-D view per variable: indexed as one 2-D array in the loops, ``st[v, g]``,
    they ran twice as slow);
    ``tct``: :func:`_node_samples`' coefficients as ``[variable, order, node]``."""
    order = tct.shape[1] - 1
    n = d.size
    n_nodes = wn.size
    work = np.empty((7, block))
    c1, s1, c2, s2, p1, p2, f = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    total = 0.0
    for g0 in range(0, n, block):
        nb_ = min(block, n - g0)
        for g in range(nb_):
            c1[g] = tct[0, order, g0 + g]
            s1[g] = tct[1, order, g0 + g]
            c2[g] = tct[2, order, g0 + g]
            s2[g] = tct[3, order, g0 + g]
            p1[g] = tct[4, order, g0 + g]
            p2[g] = tct[5, order, g0 + g]
        for o in range(order - 1, -1, -1):
            for g in range(nb_):
                x = d[g0 + g]
                c1[g] = fast._q.fma(c1[g], x, tct[0, o, g0 + g])
                s1[g] = fast._q.fma(s1[g], x, tct[1, o, g0 + g])
                c2[g] = fast._q.fma(c2[g], x, tct[2, o, g0 + g])
                s2[g] = fast._q.fma(s2[g], x, tct[3, o, g0 + g])
                p1[g] = fast._q.fma(p1[g], x, tct[4, o, g0 + g])
                p2[g] = fast._q.fma(p2[g], x, tct[5, o, g0 + g])
        for g in range(nb_):
            f0, f1, f2, f3 = fast._field(c1[g], s1[g], c2[g], s2[g], p1[g], p2[g], alpha, beta)
            f[g] = math.sqrt(abs(f0)) + math.sqrt(abs(f1)) + math.sqrt(abs(f2)) + math.sqrt(abs(f3))
        for g in range(nb_):
            total += wn[(g0 + g) % n_nodes] * f[g]
    return total


@numba.njit(error_model="numpy")
def _ideal_signs_simd(minv_t, datas, xn, tx, tw, out, block):
    """:func:`_ideal_signs` vectorised across components: ``block`` of them at a time (as the kernel
    batches the components of a panel), every operation a loop over them (numba's loop vectoriser;
    the block a run-time value).  The same operations on each component, so the same results."""
    nd = datas.shape[1]
    nq = tx.shape[1]
    n = xn.size
    dt = np.empty((nd, block))
    coef = np.empty((nd, block))
    xs = np.empty((2 * nq, block))
    fs = np.empty((2 * nq, block))
    # one array per quantity: as row views of one 2-D array they took 135 ns per component instead
    # of 117 (cause not found)
    a, b, fa, fb, r = np.empty(block), np.empty(block), np.empty(block), np.empty(block), np.empty(block)
    fx, dx, s1, s2 = np.empty(block), np.empty(block), np.empty(block), np.empty(block)
    for c0 in range(0, datas.shape[0], block):
        nb_ = min(block, datas.shape[0] - c0)
        for m in range(nd):
            for c in range(nb_):
                dt[m, c] = datas[c0 + c, m]
                coef[m, c] = 0.0
        for m in range(nd):
            for k in range(nd):
                w = minv_t[m, k]
                for c in range(nb_):
                    coef[k, c] = fast._q.fma(w, dt[m, c], coef[k, c])
        for c in range(nb_):
            a[c], b[c], fa[c], fb[c] = -1.0, 1.0, -1.0, 1.0
        for m in range(n - 2, -1, -1):  # downwards: the first pair of nodes with a sign change wins
            for c in range(nb_):
                change = (dt[m, c] > 0.0) != (dt[m + 1, c] > 0.0)
                a[c] = xn[m] if change else a[c]
                b[c] = xn[m + 1] if change else b[c]
                fa[c] = dt[m, c] if change else fa[c]
                fb[c] = dt[m + 1, c] if change else fb[c]
        for c in range(nb_):
            r[c] = a[c] - fa[c] * (b[c] - a[c]) / (fb[c] - fa[c])
        for _ in range(3):
            for c in range(nb_):
                fx[c] = coef[nd - 1, c]
                dx[c] = 0.0
            for k in range(nd - 2, -1, -1):
                for c in range(nb_):
                    dx[c] = fast._q.fma(dx[c], r[c], fx[c])
                    fx[c] = fast._q.fma(fx[c], r[c], coef[k, c])
            for c in range(nb_):
                r[c] = min(max(r[c] - fx[c] / dx[c], a[c]), b[c])
        for m in range(nq):
            for c in range(nb_):
                xs[m, c] = -1.0 + 0.5 * (r[c] + 1.0) * (tx[2, m] + 1.0)
                xs[nq + m, c] = r[c] + 0.5 * (1.0 - r[c]) * (tx[1, m] + 1.0)
                fs[m, c] = coef[nd - 1, c]
                fs[nq + m, c] = coef[nd - 1, c]
        for k in range(nd - 2, -1, -1):
            for m in range(2 * nq):
                for c in range(nb_):
                    fs[m, c] = fast._q.fma(fs[m, c], xs[m, c], coef[k, c])
        for c in range(nb_):
            s1[c] = 0.0
            s2[c] = 0.0
        for m in range(nq):
            for c in range(nb_):
                s1[c] = fast._q.fma(tw[2, m], math.sqrt(abs(fs[m, c])), s1[c])
                s2[c] = fast._q.fma(tw[1, m], math.sqrt(abs(fs[nq + m, c])), s2[c])
        for c in range(nb_):
            out[c0 + c] = 0.5 * (r[c] + 1.0) * s1[c] + 0.5 * (1.0 - r[c]) * s2[c]


def _ir_kernel(name, n_pointers, n_doubles, body):
    """``ldpend._simd.compile_loop(name, n_pointers, n_doubles, body)`` (see there: a loop over 4 nodes
    or components at a time, the body emitting IR on ``<4 x double>``): ``(call, engine)``,
    ``call(*addresses, params)`` with ``params`` the address of ``[count, *doubles]``; the engine must
    outlive the calls.  (For :func:`_ir_nodes` and :func:`_ir_signs`: the arithmetic written for SIMD
    by hand.)"""
    _, engine, call = _simd.compile_loop(name, n_pointers, n_doubles, body)
    return call, engine


def _ir_nodes(order):
    """:func:`_ideal_nodes`' arithmetic written in LLVM IR on vectors of 4 doubles (4 nodes at a time,
    one ``<4 x double>`` per variable: what numba's loop vectoriser was meant to make of
    :func:`_ideal_nodes_simd`; :func:`_ir_kernel`): ``f(tct, d, out, params)`` (``params``:
    ``[n, alpha, beta]``) writes ``sum_i |f_i|^(1/2)`` of node ``g`` to ``out[g]`` (``tct``:
    ``[variable, order, node]``), the same operations in the same order as :func:`_ideal_nodes` (so
    the same values)."""

    def body(b, g, pointers, doubles, t):
        tct, dptr, out = pointers
        alpha, beta = doubles
        if g is None:
            t.setup.update(va=t.splat(alpha), vb=t.splat(beta), vba=t.splat(b.fdiv(beta, alpha)))
            return
        va, vb, vba = t.setup["va"], t.setup["vb"], t.setup["vba"]

        def coefficient(v, o):
            return b.load(t.vec(tct, b.add(b.mul(t.i64(v * (order + 1) + o), t.n), g)), align=8)

        d = b.load(t.vec(dptr, g), align=8)
        st = [coefficient(v, order) for v in range(6)]
        for o in range(order - 1, -1, -1):
            st = [b.call(t.fma, [st[v], d, coefficient(v, o)]) for v in range(6)]
        c1, s1, c2, s2, p1, p2 = st
        *_, u, w, _, q1, q2 = _simd.field(b, t, va, vb, vba, c1, s1, c2, s2, p1, p2)
        roots = [b.call(t.sqrt, [b.call(t.fabs, [f])]) for f in (u, w, q1, q2)]
        b.store(b.fadd(b.fadd(b.fadd(roots[0], roots[1]), roots[2]), roots[3]), t.vec(out, g), align=8)

    return _ir_kernel("ideal_nodes", 3, 2, body)


def _ir_signs(minv_t, xn, tx, tw):
    """:func:`_ideal_signs`' arithmetic written in LLVM IR on vectors of 4 doubles (4 components at a
    time; :func:`_ir_kernel`), the rules and the interpolation matrix as constants:
    ``f(dt, out, params)`` (``params``: ``[n]``), ``dt`` the node data as ``[datum, component]``; the
    same operations in the same order as :func:`_ideal_signs` (so the same results, bit for bit)."""
    nd, nq, n_nodes = minv_t.shape[0], tx.shape[1], xn.size

    def body(b, g, pointers, doubles, t):
        if g is None:
            return
        dt, out = pointers
        c = t.const
        dm = [b.load(t.vec(dt, b.add(b.mul(t.i64(m), t.n), g)), align=8) for m in range(nd)]
        coef = [c(0.0)] * nd
        for m in range(nd):
            coef = [b.call(t.fma, [c(minv_t[m, k]), dm[m], coef[k]]) for k in range(nd)]
        a, bb, fa, fb = c(-1.0), c(1.0), c(-1.0), c(1.0)
        for m in range(n_nodes - 2, -1, -1):  # downwards: the first pair with a sign change wins
            change = b.xor(b.fcmp_ordered(">", dm[m], c(0.0)), b.fcmp_ordered(">", dm[m + 1], c(0.0)))
            a, bb = b.select(change, c(xn[m]), a), b.select(change, c(xn[m + 1]), bb)
            fa, fb = b.select(change, dm[m], fa), b.select(change, dm[m + 1], fb)
        r = b.fsub(a, b.fdiv(b.fmul(fa, b.fsub(bb, a)), b.fsub(fb, fa)))
        for _ in range(3):
            fx, dx = coef[nd - 1], c(0.0)
            for k in range(nd - 2, -1, -1):
                dx = b.call(t.fma, [dx, r, fx])
                fx = b.call(t.fma, [fx, r, coef[k]])
            x = b.fsub(r, b.fdiv(fx, dx))
            x = b.select(b.fcmp_ordered(">", a, x), a, x)  # Python's max(x, a), then min(., b)
            r = b.select(b.fcmp_ordered("<", bb, x), bb, x)
        h1 = b.fmul(c(0.5), b.fadd(r, c(1.0)))
        h2 = b.fmul(c(0.5), b.fsub(c(1.0), r))
        xs = [b.fadd(c(-1.0), b.fmul(h1, c(tx[2, m] + 1.0))) for m in range(nq)]
        xs += [b.fadd(r, b.fmul(h2, c(tx[1, m] + 1.0))) for m in range(nq)]
        fs = [coef[nd - 1]] * (2 * nq)
        for k in range(nd - 2, -1, -1):
            fs = [b.call(t.fma, [fs[m], xs[m], coef[k]]) for m in range(2 * nq)]
        s1 = s2 = c(0.0)
        for m in range(nq):
            s1 = b.call(t.fma, [c(tw[2, m]), b.call(t.sqrt, [b.call(t.fabs, [fs[m]])]), s1])
            s2 = b.call(t.fma, [c(tw[1, m]), b.call(t.sqrt, [b.call(t.fabs, [fs[nq + m]])]), s2])
        b.store(b.fadd(b.fmul(h1, s1), b.fmul(h2, s2)), t.vec(out, g), align=8)

    return _ir_kernel("ideal_signs", 2, 0, body)


@numba.njit(error_model="numpy")
def _lane_values(st, n_panels, half, n_nodes, alpha, beta, kappa, lam, wn, hx, hw, out):
    """Per panel and lane of a batch (``st``: node states, (n_panels * n_nodes, 6, lanes)), the sum over
    the components that do not take the careful quadrature of half the panel width times their
    integral, as the kernel ``fast._panels_sized`` computes them (``fast._node_fields``, its routing
    test ``fast._rule_kind``, the plain rule, ``fast._hermite_rule``; a careful
    component adds ``half * 0``), to ``out[k, j]``: the reference of :func:`_simd_lane_values`."""
    lanes = st.shape[2]
    fv = np.empty((4, n_nodes, lanes))
    dfv = np.empty((4, n_nodes, lanes))
    hv = np.empty(2 * n_nodes)
    halves = np.full(lanes, half)
    for k in range(n_panels):
        fast._node_fields(st, k * n_nodes, n_nodes, alpha, beta, halves, fv, dfv)
        for j in range(lanes):
            a_j = 0.0
            for i in range(4):
                kind = fast._rule_kind(fv, i, j, n_nodes, kappa, lam)
                if kind == 2:
                    value = 0.0
                elif kind == 1:
                    value = fast._hermite_rule(fv, dfv, i, j, n_nodes, hx, hw, 0.5, hv)
                else:
                    value = 0.0
                    for m in range(n_nodes):
                        value += wn[m] * math.sqrt(abs(fv[i, m, j]))
                a_j += half * value
            out[k, j] = a_j


@numba.njit(error_model="numpy")
def _simd_lane_values(address, st, halves, n_nodes, params, out, values, kinds, fv, dfv):
    """:func:`_lane_values` by the kernel's SIMD panel rules (``ldpend._simd.panel_rules``' function at
    ``address``; ``params``: its parameter block, 4 lanes), called per panel as the kernel calls it,
    then the same sum per lane (``halves``: (n_panels, lanes); a careful component's value is 0)."""
    lanes = st.shape[2]
    for k in range(out.shape[0]):
        _hs._call7(address, st.ctypes.data + 8 * 6 * lanes * n_nodes * k, halves.ctypes.data + 8 * lanes * k,
                   values.ctypes.data, kinds.ctypes.data, fv.ctypes.data, dfv.ctypes.data, params.ctypes.data)
        for j in range(lanes):
            a_j = 0.0
            for i in range(4):
                a_j += halves[k, j] * values[i, j]
            out[k, j] = a_j


def _best_seconds(fn, repeat=5):
    """The fastest of ``repeat`` calls of ``fn()`` (after one untimed call)."""
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def part_budget():
    """Where the quadrature's time goes, by kind of panel component, against what the target
    fast/floor <= 1.5 leaves for all of the LD's work (half the bare flow's time)."""
    import heyoka as hy

    from ldpend import _quadrature as Q

    numba.set_num_threads(1)
    rtol = 1e-8
    lines = [header("The careful quadrature's cost by kind of component, one thread, rtol = atol = 1e-8")]
    panel_steps, n_nodes, n_jacobi = fast.resolution(rtol)
    xn, wn, _, hinv, tx, tw = Q.rules(n_nodes, n_jacobi, 0.5)
    hx, hw = Q.hermite_gauss(n_nodes)
    hv = np.empty(2 * n_nodes)
    chunk = 4 * fast.BATCH  # the kernel's careful batches: the components of one panel of every lane
    ws = Q.workspace(chunk, 2 * n_nodes, n_nodes, n_jacobi)
    no_simd = np.zeros(3, dtype=np.int64)
    with_simd = fast._simd_functions(fast._rules(rtol, 0.5), 0.5, fast.BATCH)
    assert np.all(with_simd != 0)
    datas_t = np.zeros((2 * n_nodes, chunk))
    datas, values, signs, items, hfs, hds, samples, lane_batches = [], [], [], [], [], [], [], []
    plain = total = zeros = 0
    floor_s = fast_s = 0.0
    warm_up(("fast",))
    n_points = n_traj = 0
    for _, pend, _, parts, states, pilot_of in cost_groups():
        # the bare flow and the fast mode as the cost part times them, side by side
        floor_g, fast_g = interleaved_best([lambda: heyoka_floor(pend, states, rtol),
                                            lambda: _timed(integrate_ld, pend, states, "fast", rtol, pilot_of)])
        floor_s += floor_g[0]
        fast_s += fast_g[0]
        for five in parts:
            n_points += 1
            n_traj += len(five)
            steps, scales = fast.pilot(pend, five[:1], TAU, rtol)  # the centre's pilot, as chaos_indicators
            n_panels, widths = fast._panel_grid(steps, TAU, min(TAU, fast.PILOT_TIME), panel_steps, fast.PANEL_QUANTUM)
            n_pan, width, scale = int(n_panels[0]), float(widths[0]), float(scales[0])
            grid = (np.arange(n_pan)[:, None] * width + 0.5 * width * (xn[None, :] + 1.0)).ravel()
            lanes4 = []  # the point's first four trajectories, on its centre's panels: one batch of lanes
            for s in five:
                y0 = [math.cos(s[0]), math.sin(s[0]), math.cos(s[1]), math.sin(s[1]), s[2] / scale, s[3] / scale]
                ta = hy.taylor_adaptive(fast._system(hy), y0, pars=[pend.alpha, pend.beta, scale],
                                        tol=fast.heyoka_tolerance(rtol))
                if len(samples) < n_points:  # one trajectory per point: nodes with their steps' coefficients
                    tc, d = _node_samples(hy.taylor_adaptive(fast._system(hy), y0, pars=[pend.alpha, pend.beta, scale],
                                                             tol=fast.heyoka_tolerance(rtol)), grid, 1000, scale)
                    samples.append((pend, tc, d))
                out = ta.propagate_grid(np.concatenate([[0.0], grid]))[-1][1:]
                st = np.empty((grid.size, 6, 1))
                st[:, :, 0] = out
                st[:, 4:, 0] *= scale
                if len(lanes4) < 4:
                    lanes4.append(st[:, :, 0])
                n_plain, hf, hd, d, sg, n_zeros = _panel_components(st, n_pan, n_nodes, pend.alpha, pend.beta,
                                                                    0.5 * width, fast.KAPPA, fast.KAPPA_HERMITE)
                it = np.empty(len(d), dtype=np.int64)
                val = np.empty(len(d))
                _careful_all(hinv, d, xn, tx, tw, 0.5, ws, chunk, it, val, no_simd, datas_t)
                plain += n_plain
                zeros += n_zeros
                total += 4 * n_pan
                datas.append(d)
                values.append(val)
                signs.append(sg)
                hfs.append(hf)
                hds.append(hd)
                items.append(it)
            if len(lanes4) == 4:
                lane_batches.append((pend, np.ascontiguousarray(np.stack(lanes4, axis=2)), n_pan, 0.5 * width))
    datas, values, signs, items = (np.concatenate(datas), np.concatenate(values), np.concatenate(signs),
                                   np.concatenate(items))
    hf, hd = np.concatenate(hfs, axis=2), np.concatenate(hds, axis=2)
    floor_ms = 1e3 * floor_s / n_points
    fast_ms = 1e3 * fast_s / n_points
    kinds = [("a sign change among the nodes", signs),
             ("no sign change, a zero or minimum in the scan", ~signs & (items > 0)),
             ("no sign change, nothing in the scan (rule 0)", ~signs & (items == 0))]
    lines.append(f"{n_points} points, {n_traj} trajectories (the cost part's), base panels of {panel_steps:g} mean "
                 f"Taylor steps (the pilot's; the kernel's sub-panels, fast.SPLIT, left out), {n_nodes} nodes, "
                 f"{n_jacobi}-node Jacobi rules; states at the nodes by heyoka's propagate_grid\n")
    n_herm = hf.shape[2]
    herm_s = min(_hermite_seconds(hf, hd, n_nodes, hx, hw, 0.5, hv, 512)[0] for _ in range(3))
    herm_ms = 1e3 * herm_s / n_points
    lines.append(f"components of the field on panels: {total}; plain rule (min|f| >= {fast.KAPPA} max|f| on the "
                 f"nodes) {plain} ({100 * plain / total:.1f} %); the Hermite rule (no sign change, min|f| >= "
                 f"{fast.KAPPA_HERMITE} max|f|; fast._hermite_rule) {n_herm} ({100 * n_herm / total:.1f} %), "
                 f"{1e9 * herm_s / max(1, n_herm):.0f} ns each, {herm_ms:.2f} ms per point; "
                 f"careful quadrature {len(datas)} ({100 * len(datas) / total:.1f} %)\n")
    lines.append(f"{'careful component':48s} {'count':>8s} {'share':>7s} {'ns each':>8s} {'ms/point':>9s} "
                 f"{'numba ns':>9s} {'numba ms':>9s}\n")
    careful_ms = sign_ms = sign_ns = careful_numba_ms = 0.0
    for name, sel in kinds:
        d = np.ascontiguousarray(datas[sel])
        it = np.empty(len(d), dtype=np.int64)
        best, best_numba = (min(_careful_seconds(hinv, d, xn, tx, tw, 0.5, ws, chunk, it, 512, f, datas_t)
                                for _ in range(3)) for f in (with_simd, no_simd))
        ms, ms_numba = 1e3 * best / n_points, 1e3 * best_numba / n_points
        careful_ms += ms
        careful_numba_ms += ms_numba
        if sel is signs:
            sign_ms = ms
            sign_ns = 1e9 * best / max(1, len(d))
        lines.append(f"{name:48s} {len(d):8d} {100 * len(d) / total:6.1f}% {1e9 * best / max(1, len(d)):8.0f} "
                     f"{ms:9.2f} {1e9 * best_numba / max(1, len(d)):9.0f} {ms_numba:9.2f}\n")
    simd_values = np.empty(len(datas))
    _careful_all(hinv, datas, xn, tx, tw, 0.5, ws, chunk, np.empty(len(datas), dtype=np.int64), simd_values,
                 with_simd, datas_t)
    assert np.array_equal(simd_values, values)
    lines.append(f"(ns each, ms/point: as the kernel does it, its first stages and its pieces by ldpend._simd; "
                 f"numba: by numba's code alone, fast.simd(False); the same integrals bit for bit, asserted)\n")
    # the arithmetic alone, at every node and for every sign change (everything else left out)
    node_s = sum(_best_seconds(lambda: _ideal_nodes(tc, d, wn, pend.alpha, pend.beta)) for pend, tc, d in samples)
    node_ns = 1e9 * node_s / sum(len(d) for _, _, d in samples)
    ds = np.ascontiguousarray(datas[signs])
    ideal = np.empty(len(ds))
    ideal_ns = 1e9 * _best_seconds(lambda: _ideal_signs(hinv, ds, xn, tx, tw, ideal), 3) / max(1, len(ds))
    moved = np.abs(ideal / values[signs] - 1)
    off = moved >= 1e-10
    more = 100 * np.mean(items[signs][off] > 1) if off.any() else 0.0
    nodes_pt = total // 4 * n_nodes / n_points
    ideal_ms = 1e-6 * (nodes_pt * node_ns + signs.sum() / n_points * ideal_ns)
    # the same, vectorised (64 nodes, or 16 components as the kernel batches a panel's, at a time)
    simd_s = 0.0
    for pend, tc, d in samples:
        tct = np.ascontiguousarray(tc[:, :, :6].transpose(2, 1, 0))
        same = _ideal_nodes_simd(tct, d, wn, pend.alpha, pend.beta, 64) / _ideal_nodes(tc, d, wn, pend.alpha, pend.beta)
        assert abs(same - 1) < 1e-12, same
        simd_s += _best_seconds(lambda: _ideal_nodes_simd(tct, d, wn, pend.alpha, pend.beta, 64))
    node_simd_ns = 1e9 * simd_s / sum(len(d) for _, _, d in samples)
    ideal_simd = np.empty(len(ds))
    sign_simd_ns = 1e9 * _best_seconds(lambda: _ideal_signs_simd(hinv, ds, xn, tx, tw, ideal_simd, 16), 3) / max(1, len(ds))
    assert np.array_equal(ideal_simd, ideal)
    simd_ms = 1e-6 * (nodes_pt * node_simd_ns + signs.sum() / n_points * sign_simd_ns)
    # the same arithmetic written for SIMD by hand (LLVM IR), 4 nodes or components at a time
    ir_f, _engine = _ir_nodes(samples[0][1].shape[1] - 1)
    ir_s = 0.0
    ir_count = 0
    for pend, tc, d in samples:
        n4 = len(d) // 4 * 4
        tct = np.ascontiguousarray(tc[:n4, :, :6].transpose(2, 1, 0))
        dd = np.ascontiguousarray(d[:n4])
        roots = np.empty(n4)
        params = np.array([n4, pend.alpha, pend.beta], dtype=np.float64)

        def ir_call():
            ir_f(tct.ctypes.data, dd.ctypes.data, roots.ctypes.data, params.ctypes.data)

        ir_s += _best_seconds(ir_call)
        ir_count += n4
        want = _ideal_nodes(tc[:n4], dd, wn, pend.alpha, pend.beta)
        assert abs(np.sum(wn[np.arange(n4) % n_nodes] * roots) / want - 1) < 1e-12
    node_ir_ns = 1e9 * ir_s / ir_count
    ir_g, _engine2 = _ir_signs(hinv, xn, tx, tw)
    n4 = len(ds) // 4 * 4
    dst = np.ascontiguousarray(ds[:n4].T)  # [datum, component]: the layout a generated kernel would write
    ideal_ir = np.empty(n4)
    count = np.array([n4], dtype=np.float64)
    sign_ir_ns = 1e9 * _best_seconds(lambda: ir_g(dst.ctypes.data, ideal_ir.ctypes.data, count.ctypes.data),
                                     3) / max(1, n4)
    assert np.array_equal(ideal_ir, ideal[:n4])
    ir_ms = 1e-6 * (nodes_pt * node_ir_ns + signs.sum() / n_points * sign_ir_ns)
    # the fields, routing, plain and Hermite rules of a panel's four lanes at once, by the kernel's SIMD
    # panel rules (ldpend._simd), against the kernel's numba functions on the same batches
    rules_address = _simd.panel_rules(wn, hx, hw, 0.5)
    assert rules_address != 0
    lane_work = (np.empty((4, 4)), np.empty((4, 4)), np.empty((4, n_nodes, 4)), np.empty((4, n_nodes, 4)))
    lane_s = lane_ref_s = 0.0
    lane_panels = 0
    for pend, st4, n_pan, half in lane_batches:
        halves = np.full((n_pan, 4), half)
        got = np.empty((n_pan, 4))
        want = np.empty((n_pan, 4))
        params = np.array([4, pend.alpha, pend.beta, fast.KAPPA, fast.KAPPA_HERMITE], dtype=np.float64)

        def lanes_ir():
            _simd_lane_values(rules_address, st4, halves, n_nodes, params, got, *lane_work)

        lane_s += _best_seconds(lanes_ir, 3)
        lane_ref_s += _best_seconds(lambda: _lane_values(st4, n_pan, half, n_nodes, pend.alpha, pend.beta, fast.KAPPA,
                                                         fast.KAPPA_HERMITE, wn, hx, hw, want), 3)
        assert np.array_equal(got, want)
        lane_panels += 4 * n_pan
    lane_ns, lane_ref_ns = 1e9 * lane_s / lane_panels, 1e9 * lane_ref_s / lane_panels
    lanes_pt = total / 4 / n_points
    lines.append(f"the arithmetic alone (everything else left out: the walk over the steps, the derivatives at the nodes, "
                 f"which rule applies, the Hermite rule, the careful quadrature without a sign change, and the sign "
                 f"changes' search for more zeros and near-zero minima): at each of the {nodes_pt:.0f} nodes per point "
                 f"(base panels) the state from its step's Taylor polynomials, the field, |f_i|^(1/2) and the plain rule's "
                 f"sum ({node_ns:.1f} ns, _ideal_nodes, on {sum(len(d) for _, _, d in samples)} nodes of real steps), and "
                 f"for each sign change the interpolant's coefficients, three Newton steps and two 8-node Jacobi rules "
                 f"({ideal_ns:.0f} ns, _ideal_signs; it gives the careful quadrature's integral within 1e-10 on "
                 f"{100 * np.mean(~off):.1f} % of them, and misses it by up to {moved.max():.1e}; on {more:.0f} % of "
                 f"the others the careful quadrature's scan found more than one zero or minimum, margins included): "
                 f"{ideal_ms:.2f} ms per point, "
                 f"{ideal_ms / (0.5 * floor_ms):.2f} of what the target leaves for all of the LD's work; vectorised "
                 f"by numba's loop vectoriser, 64 nodes or 16 components at a time (_ideal_nodes_simd, _ideal_signs_simd: "
                 f"the same results, bit for bit for the sign changes, to 1e-12 for the nodes' sum, added in "
                 f"another order), {node_simd_ns:.1f} and {sign_simd_ns:.0f} ns, {simd_ms:.2f} ms per point, "
                 f"{simd_ms / (0.5 * floor_ms):.2f} of it; written by hand in LLVM IR for 4 nodes or components at "
                 f"a time (_ir_nodes, _ir_signs: <4 x double>, the same results, bit for bit for the sign changes, to "
                 f"1e-12 for the nodes' sum; a call per {len(samples[0][2])} nodes "
                 f"or per all the sign changes, their data laid out by component), {node_ir_ns:.1f} and "
                 f"{sign_ir_ns:.0f} ns, {ir_ms:.2f} ms per point, {ir_ms / (0.5 * floor_ms):.2f} of it\n")
    lines.append(f"the fields and their derivatives at the nodes, the choice of rule and the plain and Hermite rules "
                 f"(the careful components left out), per panel and lane of {len(lane_batches)} batches of 4 "
                 f"trajectories on their centre's panels: with the numba functions the kernel ran until session 18 "
                 f"(_lane_values: fast._node_fields, the routing test, fast._hermite_rule; fast.simd(False)) "
                 f"{lane_ref_ns:.0f} ns, {1e-6 * lanes_pt * lane_ref_ns:.2f} ms per point; by the kernel's SIMD "
                 f"panel rules, written in LLVM IR with the four lanes in one AVX2 register (ldpend._simd.panel_rules, "
                 f"called per panel as the kernel calls it, _simd_lane_values: both rules computed, the chosen one "
                 f"kept; the same values bit for bit on every panel) {lane_ns:.0f} ns, "
                 f"{1e-6 * lanes_pt * lane_ns:.2f} ms per point ({lanes_pt:.0f} panels per point and lane, base "
                 f"panels)\n")
    lines.append(f"careful quadrature in all: {careful_ms:.2f} ms per point (by numba's code alone "
                 f"{careful_numba_ms:.2f}); heyoka's bare flow (the floor) "
                 f"{floor_ms:.2f} ms per point, so fast/floor <= 1.5 leaves {0.5 * floor_ms:.2f} ms per point for "
                 f"all of the LD's work (panels, node states, fields, plain and careful quadrature); the panels with "
                 f"a sign change alone take {sign_ms:.2f} ({sign_ms / (0.5 * floor_ms):.2f} of it)\n")
    lines.append(f"the fast mode takes {fast_ms:.2f} ms per point (fast/floor {fast_ms / floor_ms:.2f}): the LD's work "
                 f"beside the bare flow is {fast_ms - floor_ms:.2f} ms, of which {fast_ms - floor_ms - sign_ms:.2f} besides "
                 f"the sign changes' careful quadrature; with that quadrature twice as fast, the rest would have to fit in "
                 f"{0.5 * floor_ms - 0.5 * sign_ms:.2f} ms for the target\n")
    lines.append(f"the fast mode's time less the rules' times above (each timed alone, so an estimate of what the "
                 f"kernel would take if that work cost nothing): without the careful quadrature of the sign changes "
                 f"fast/floor {(fast_ms - sign_ms) / floor_ms:.2f}, without all of the careful quadrature "
                 f"{(fast_ms - careful_ms) / floor_ms:.2f}, without it and the Hermite rule "
                 f"{(fast_ms - careful_ms - herm_ms) / floor_ms:.2f} (the target: 1.5; the Hermite rule timed by "
                 f"numba's code, not as the kernel computes it, within its SIMD panel rules)\n")
    per_zero = 1e6 * floor_s / signs.sum()  # the bare flow's time per sign-change component
    lines.append(f"per trajectory {signs.sum() / n_traj:.0f} panel components with a sign change, and "
                 f"{zeros / n_traj:.0f} sign changes of the components along all the nodes in time order (their "
                 f"zeros); per such panel component the bare flow takes {per_zero:.2f} us, "
                 f"the target leaves {0.5 * per_zero:.2f} us for all of the LD's work, and the careful "
                 f"quadrature of a component with a sign change alone takes {1e-3 * sign_ns:.2f} us\n")
    write("budget", lines)


#: The thresholds of the rules part: min|f|/max|f| on the nodes below which a component that keeps
#: its sign goes to the careful quadrature instead of the Hermite rule (fast.KAPPA_HERMITE is one).
RULES_LAMBDAS = (0.15, 0.2, 0.25, 0.3, 0.4)


def _sub_panels(ta, width, n_panels, panel_steps):
    """The starts and half-widths of the fast mode's sub-panels of one trajectory (``ta``: heyoka's
    integrator at the fast mode's tolerance, at t = 0): its Taylor steps counted in each base panel
    (fractionally) and each base panel cut into ``ceil(steps / (fast.SPLIT * panel_steps))`` equal
    pieces, at most ``fast.M_MAX``, as the kernel cuts them."""
    lo = np.arange(n_panels) * width
    count = np.zeros(n_panels)
    t0 = 0.0
    while ta.time < TAU:
        ta.step(max_delta_t=TAU - ta.time)
        t1 = ta.time
        for k in range(int(t0 // width), min(n_panels - 1, int(t1 // width)) + 1):
            overlap = min(t1, lo[k] + width) - max(t0, lo[k])
            count[k] += overlap / (t1 - t0) if overlap > 0.0 else 0.0
        t0 = t1
    m = np.minimum(fast.M_MAX, np.maximum(1, np.ceil(count / (fast.SPLIT * panel_steps)))).astype(int)
    starts = np.concatenate([lo[k] + np.arange(m[k]) * width / m[k] for k in range(n_panels)])
    return starts, np.repeat(0.5 * width / m, m)


@numba.njit(error_model="numpy")
def _fields_at(st, alpha, beta):
    """The vector field (4, n) at the states ``st`` (n, 6), by ``fast._field``."""
    out = np.empty((4, st.shape[0]))
    for r in range(st.shape[0]):
        out[0, r], out[1, r], out[2, r], out[3, r] = fast._field(st[r, 0], st[r, 1], st[r, 2], st[r, 3], st[r, 4],
                                                                 st[r, 5], alpha, beta)
    return out


def part_rules():
    """The quadrature's rules against references on exact trajectories, panel component by panel
    component: where ``fast.KAPPA_HERMITE`` comes from, and how each rule fares above ``fast.KAPPA``."""
    import heyoka as hy

    from ldpend import _quadrature as Q

    rtol = 1e-8
    panel_steps, n_nodes, n_jacobi = fast.resolution(rtol)
    xn, wn, _, hinv, tx, tw = Q.rules(n_nodes, n_jacobi, 0.5)
    hx, hw = Q.hermite_gauss(n_nodes)
    g, w = np.polynomial.legendre.leggauss(10)
    refs = []
    for n_sub in (24, 40):  # two composite Gauss-Legendre rules of 10 nodes, n_sub pieces per panel
        a = -1.0 + 2.0 * np.arange(n_sub) / n_sub
        refs.append(((a[:, None] + (g[None, :] + 1.0) / n_sub).ravel(), np.tile(w / n_sub, n_sub)))
    label = sali_labels()
    points = list(zip(POINTS, label)) + [(h, "regular") for h in HOLDOUT]
    rows = []
    for (alpha, sigma, energy, theta1, p1), lab in points:
        pend = L.DoublePendulum(alpha, sigma)
        s = L.section_state(pend, energy, theta1, p1)
        steps, scales = fast.pilot(pend, s[None, :], TAU, rtol)
        n_panels, widths = fast._panel_grid(steps, TAU, min(TAU, fast.PILOT_TIME), panel_steps, fast.PANEL_QUANTUM)
        y0 = [math.cos(s[0]), math.sin(s[0]), math.cos(s[1]), math.sin(s[1])]
        ta = hy.taylor_adaptive(fast._system(hy), y0 + [s[2] / scales[0], s[3] / scales[0]],
                                pars=[pend.alpha, pend.beta, scales[0]], tol=fast.heyoka_tolerance(rtol))
        starts, halves = _sub_panels(ta, float(widths[0]), int(n_panels[0]), panel_steps)
        x_all = np.concatenate([xn, refs[0][0], refs[1][0]])
        t = (starts[:, None] + halves[:, None] * (x_all[None, :] + 1.0)).ravel()
        order = np.argsort(t, kind="stable")
        exact = hy.taylor_adaptive(fast._system(hy), y0 + [s[2], s[3]], pars=[pend.alpha, pend.beta, 1.0], tol=1e-16)
        st = np.empty((t.size, 6))
        st[order] = exact.propagate_grid(np.concatenate([[0.0], t[order]]))[-1][1:]
        f = _fields_at(st, pend.alpha, pend.beta).reshape(4, starts.size, x_all.size)
        ref = [(np.sqrt(np.abs(f[:, :, n_nodes + o:n_nodes + o + r[0].size])) * r[1]).sum(-1)
               for o, r in ((0, refs[0]), (refs[0][0].size, refs[1]))]
        node_st = st.reshape(starts.size, x_all.size, 6)[:, :n_nodes].reshape(-1, 6, 1)
        fv = np.empty((4, n_nodes, 1))
        dfv = np.empty((4, n_nodes, 1))
        data = np.empty((starts.size, 4, 2 * n_nodes))
        for k in range(starts.size):
            fast._node_fields(node_st, k * n_nodes, n_nodes, pend.alpha, pend.beta, halves[k:k + 1], fv, dfv)
            data[k, :, :n_nodes] = fv[:, :, 0]
            data[k, :, n_nodes:] = dfv[:, :, 0]
        data = data.reshape(-1, 2 * n_nodes)
        ws = Q.workspace(16, 2 * n_nodes, n_nodes, n_jacobi)
        careful = np.empty(len(data))
        for c0 in range(0, len(data), 16):
            d = np.ascontiguousarray(data[c0:c0 + 16])
            Q.careful_batch(hinv, d, len(d), xn, tx, tw, 0.5, ws)
            careful[c0:c0 + len(d)] = ws[-1][:len(d)]
        hv = np.empty(2 * n_nodes)
        fh = data[:, :n_nodes].T.reshape(1, n_nodes, -1).copy()
        dh = data[:, n_nodes:].T.reshape(1, n_nodes, -1).copy()
        hermite = np.array([fast._hermite_rule(fh, dh, 0, j, n_nodes, hx, hw, 0.5, hv) for j in range(len(data))])
        vals = data[:, :n_nodes]
        rows.append(dict(SALI=lab, half=np.repeat(halves, 4), ref=ref[1].T.ravel(), converged=np.abs(ref[0] - ref[1]).T.ravel()
                         <= 1e-13 * np.abs(ref[1]).T.ravel(), plain=(wn * np.sqrt(np.abs(vals))).sum(1),
                         hermite=hermite, careful=careful,
                         sign=(vals > 0).any(1) & (vals < 0).any(1),
                         ratio=np.abs(vals).min(1) / np.abs(vals).max(1)))
    for r in rows:  # the trajectory's LD: the reference where it converged, the careful quadrature elsewhere
        r["ld"] = (r["half"] * np.where(r["sign"] | ~r["converged"], r["careful"], r["ref"])).sum()
    regular = [r for r in rows if r["SALI"] == "regular"]
    lines = [header("The quadrature's rules on exact trajectories, panel by panel, rtol = atol = 1e-8")]
    lines.append(f"# {len(rows)} trajectories (POINTS' centres and HOLDOUT's; {len(regular)} regular by SALI), each "
                 f"integrated by heyoka at tolerance 1e-16 (exact node data) and cut into the fast mode's sub-panels "
                 f"at rtol 1e-8 ({n_nodes} nodes; base panels of {panel_steps:g} mean steps, cut by fast.SPLIT); per "
                 f"component of the field on each panel: the plain {n_nodes}-node rule, the Hermite rule "
                 f"(fast._hermite_rule, {2 * n_nodes} points) and the careful quadrature, all on the same node data, "
                 f"against a reference (composite Gauss-Legendre, 40 pieces of 10 nodes; 'converged': within 1e-13 "
                 f"of 24 pieces). Components with a sign change among the nodes (careful in every scheme) have no "
                 f"converged reference and are left out of the errors.\n")
    allc = {k: np.concatenate([r[k] for r in rows]) for k in ("sign", "ratio", "converged")}
    lines.append(f"components: {allc['sign'].size}; with a sign change {allc['sign'].mean():.3f}; without one, "
                 f"min|f|/max|f| >= {fast.KAPPA} (plain rule) {np.mean(~allc['sign'] & (allc['ratio'] >= fast.KAPPA)):.3f}, "
                 f"in [{fast.KAPPA_HERMITE}, {fast.KAPPA}) (Hermite rule) "
                 f"{np.mean(~allc['sign'] & (allc['ratio'] >= fast.KAPPA_HERMITE) & (allc['ratio'] < fast.KAPPA)):.3f}, "
                 f"below {fast.KAPPA_HERMITE} (careful) {np.mean(~allc['sign'] & (allc['ratio'] < fast.KAPPA_HERMITE)):.3f}; "
                 f"references converged on {allc['converged'][~allc['sign']].mean():.3f} of those without\n")

    def moved(r, rule, lo, hi, against):
        """|sum over the components in the band of (rule - against) * half| / the trajectory's LD."""
        sel = ~r["sign"] & (r["ratio"] >= lo) & (r["ratio"] < hi) & r["converged"]
        return abs(((r[rule] - r[against]) * r["half"])[sel].sum()) / r["ld"]

    lines.append("\nthe LDs of the regular trajectories: the largest relative change when the components without a "
                 "sign change and min|f|/max|f| in [lambda, KAPPA) take a rule instead of the careful quadrature "
                 "(vs_careful), and that band's error against the reference with each rule (vs_ref)\n")
    table = []
    for lam in RULES_LAMBDAS:
        row = {"lambda": lam}
        for rule in ("plain", "hermite", "careful"):
            if rule != "careful":
                row[f"{rule}_vs_careful"] = max(moved(r, rule, lam, fast.KAPPA, "careful") for r in regular)
            row[f"{rule}_vs_ref"] = max(moved(r, rule, lam, fast.KAPPA, "ref") for r in regular)
        table.append(row)
    lines.append(pd.DataFrame(table).to_string(index=False, float_format=lambda v: f"{v:.2g}") + "\n")
    lines.append("\nthe plain rule's components (min|f|/max|f| >= KAPPA): their error against the reference, the "
                 f"largest over the regular trajectories: plain rule {max(moved(r, 'plain', fast.KAPPA, 2.0, 'ref') for r in regular):.2g}, "
                 f"Hermite rule {max(moved(r, 'hermite', fast.KAPPA, 2.0, 'ref') for r in regular):.2g}, "
                 f"careful {max(moved(r, 'careful', fast.KAPPA, 2.0, 'ref') for r in regular):.2g}\n")
    write("rules", lines)


def write(part, lines):
    RESULTS.mkdir(exist_ok=True)
    text = "".join(lines)
    (RESULTS / f"fast_ld_{part}.txt").write_text(text)
    print(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=["accuracy", "holdout", "cost", "budget", "rules", "settings", "classification",
                                       "scale", "all"],
                    default="all")
    ap.add_argument("--n-class", type=int, default=500, help="points per ensemble of the classification part")
    args = ap.parse_args()
    if args.part in ("accuracy", "all"):
        part_accuracy()
    if args.part in ("holdout", "all"):
        part_holdout()
    if args.part in ("cost", "all"):
        part_cost()
    if args.part in ("budget", "all"):
        part_budget()
    if args.part in ("rules", "all"):
        part_rules()
    if args.part in ("settings", "all"):
        part_settings()
    if args.part in ("classification", "all"):
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        part_classification(args.n_class)
    if args.part in ("scale", "all"):
        part_scale()


if __name__ == "__main__":
    main()
