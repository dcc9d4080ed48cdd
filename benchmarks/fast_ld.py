"""The fast LD mode against the paper's mode, SciPy, heyoka's bare flow and a converged reference.

Two fixed point sets: ``POINTS`` (regular and chaotic orbits at alpha = 1, sigma = 1, H0 = 0, 5, 20
and alpha = 1, sigma = 8, H0 = -9, 20, 100) and ``HOLDOUT`` (regular orbits at eight other (alpha,
sigma), none among those the fast mode's quadrature resolution was chosen on), each point labelled
by SALI (``ldpend.sali``, t_final = 3000).  Parts (``--part``, default all), each writing
``results/fast_ld_<part>.txt``:

accuracy, holdout
    Per point of ``POINTS`` (``HOLDOUT``): the LD by the paper's mode at rtol = atol = 1e-8 and the fast
    mode at 1e-8 and 1e-10 against ``ldpend.fast.reference_ld``, checked by a second reference and the
    paper's mode at 1e-13; the fast mode's error at 1e-8 split into the quadrature's and the
    integration's (``LD_COLUMNS``).  D, R, C, S of the regular orbits in both modes at 1e-8 against
    ``fast.reference_indicators`` (tol 1e-14).  Targets: fast@1e-8 LDs of all regular orbits within
    1e-8, their indicators within a factor 2.
cost
    Per (alpha, sigma, H0) of ``POINTS``, each point and its four neighbours as ``chaos_indicators``
    integrates them, one thread, best of 3 interleaved runs after a warm-up: SciPy's
    ``solve_ivp(DOP853)`` (LD as a fifth equation; one trajectory per group), the paper's mode, the fast
    mode, heyoka's bare flow (same integrator, tolerance and momentum scales, no LD: the floor), and
    the fast mode's pieces (pilot; flow in its chunks with and without continuous output; node
    states).  Targets: paper/fast >= 3, scipy/fast >= 1000.

Usage:  python benchmarks/fast_ld.py [--part accuracy|holdout|cost|all] [--quick]  (``--quick``: two
points per set, printed, no file written).  No wall-clock time is asserted: it only prints.
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time
from pathlib import Path

import heyoka
import numba
import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

import ldpend as L
from ldpend import fast
from ldpend.descriptors import integrate_ld
from ldpend.section import neighbours

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _machine import cpu  # noqa: E402
from bench_engine import rhs_numpy  # noqa: E402

RESULTS = HERE / "results"
TAU, P, TOL = 700.0, 0.5, 1e-8
INDICATORS = ["D", "R", "C", "S"]
pd.set_option("display.width", 250)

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
#: Regular orbits at eight other (alpha, sigma): per (alpha, sigma), H0 = H1 + f (H4 - H1) with f in
#: (0.3, 0.5, 0.7, 1.5, 3), points drawn with sample_section(pend, H0, 24, seed=11), the first two
#: classified regular by SALI (t_final = 3000).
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


def header(title, part):
    return (f"# {title}\n# ldpend {L.__version__}, numba {numba.__version__}, heyoka {heyoka.__version__}, {cpu()}, "
            f"{numba.get_num_threads()} numba thread(s), {datetime.date.today().isoformat()}, tau = {TAU:g}\n"
            f"# python benchmarks/fast_ld.py --part {part}\n")


def write(part, lines, quick):
    if not quick:
        (RESULTS / f"fast_ld_{part}.txt").write_text("".join(lines))
    print("".join(lines))


def groups(points):
    df = pd.DataFrame(points, columns=["alpha", "sigma", "H0", "theta1", "p1"])
    return df.groupby(["alpha", "sigma", "H0"], sort=False)


def sali_labels(points):
    out = []
    for (alpha, sigma, energy), g in groups(points):
        s = L.sali(L.DoublePendulum(alpha, sigma), energy, g.theta1.to_numpy(), g.p1.to_numpy(), t_final=3000.0)
        out.extend(np.where(s["chaotic"], "chaotic", "regular"))
    return np.array(out)


# --- accuracy, holdout -----------------------------------------------------------------------------

#: The LD columns: relative difference from the reference of each computation.
LD_COLUMNS = {"ref2": "second reference, fast tol 1e-14, Resolution(2.0, 8, 12)",
              "paper13": "paper's mode, rtol = atol = 1e-13", "paper8": "paper's mode, 1e-8",
              "fast8": "fast mode, 1e-8", "fast10": "fast mode, 1e-10",
              "quad8": "quadrature's error at 1e-8: fast tol 1e-15 with fast.resolution(1e-8)",
              "integ8": "integration's error at 1e-8: fast tol 1e-8 with fast.REFERENCE_RESOLUTION"}


def ld_errors(pend, states):
    """The reference LDs of ``states`` and each column of :data:`LD_COLUMNS`."""
    ref = fast.reference_ld(pend, states, TAU, P)
    fst = lambda tol, **kw: fast.integrate_ld_fast(pend, states, TAU, P, tol, **kw)[0]  # noqa: E731
    paper = lambda tol: integrate_ld(pend, states, tau=TAU, p=P, rtol=tol, atol=tol, mode="paper")[0]  # noqa: E731
    vals = {"ref2": fst(1e-14, quadrature=fast.Resolution(2.0, 8, 12)), "paper13": paper(1e-13), "paper8": paper(TOL),
            "fast8": fst(TOL), "fast10": fst(1e-10), "quad8": fst(1e-15, quadrature=fast.resolution(TOL)),
            "integ8": fst(TOL, quadrature=fast.REFERENCE_RESOLUTION)}
    return ref, {k: np.abs(v / ref - 1.0) for k, v in vals.items()}


def with_neighbours(pend, energy, th, p1):
    """The points and their valid neighbours in one array, as ``chaos_indicators`` integrates them;
    ``pilot_of``, each neighbour on its centre's pilot, as it has them; the neighbours' validity."""
    nb_states, valid = neighbours(pend, energy, th, p1, 1e-4)
    states = np.concatenate([L.section_state(pend, energy, th, p1), nb_states[valid]])
    return states, np.concatenate([np.arange(len(th)), np.nonzero(valid)[0]]), valid


def part_accuracy(name, points, quick):
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    label = sali_labels(points)
    lines = [header(f"{name.capitalize()}: LD and indicators against converged values, rtol = atol = 1e-8", name)]
    lines.append(f"# reference: ldpend.fast.reference_ld (fast mode, tol {fast.REFERENCE_TOL:g}, "
                 f"{fast.REFERENCE_RESOLUTION}); the fast mode at 1e-8: Taylor order {fast.taylor_order(TOL)}, "
                 f"{fast.resolution(TOL)}\n# LD columns, relative difference from the reference:\n")
    lines += [f"#   {k}: {v}\n" for k, v in LD_COLUMNS.items()]
    rows, ind_rows = [], []
    for (alpha, sigma, energy), g in groups(points):
        pend = L.DoublePendulum(alpha, sigma)
        th, p1 = g.theta1.to_numpy(), g.p1.to_numpy()
        ref, err = ld_errors(pend, L.section_state(pend, energy, th, p1))
        lab = label[g.index.to_numpy()]
        for k in range(len(g)):
            rows.append({"point": f"a={alpha:g} s={sigma:g} H0={energy:g} ({th[k]}, {p1[k]})", "SALI": lab[k],
                         "LD_ref": ref[k], **{c: err[c][k] for c in LD_COLUMNS}})
        reg = lab == "regular"
        if reg.any():
            conv = fast.reference_indicators(pend, energy, th[reg], p1[reg], TAU, 1e-4, P, tol=1e-14)
            got = {m: L.chaos_indicators(pend, energy, th[reg], p1[reg], TAU, rtol=TOL, atol=TOL, p=P, mode=m)
                   for m in ("paper", "fast")}
            for k, (a, b) in enumerate(zip(th[reg], p1[reg])):
                r = {"point": f"a={alpha:g} s={sigma:g} H0={energy:g} ({a}, {b})"}
                for ind in INDICATORS:
                    r[f"{ind}_conv"] = conv[ind][k]
                    for m in ("paper", "fast"):
                        r[f"{ind}_{m}"] = np.asarray(got[m][ind])[k] / conv[ind][k]
                ind_rows.append(r)
    t = pd.DataFrame(rows)
    lines.append("\n## LD: relative difference from the reference\n")
    lines.append(t.to_string(index=False, float_format=lambda x: f"{x:.2e}" if abs(x) < 100 else f"{x:.6f}") + "\n")
    reg = label == "regular"
    nreg = int(reg.sum())
    lines.append(f"\nregular orbits ({nreg} of {len(points)}), max LD error: "
                 + ", ".join(f"{c} {t[c][reg].max():.1e}" for c in LD_COLUMNS) + "\n")
    lines.append("regular orbits within 1e-8: "
                 + ", ".join(f"{c} {(t[c][reg] < 1e-8).sum()}/{nreg}" for c in ("paper8", "fast8", "fast10")) + "\n")
    if (~reg).any():
        lines.append(f"chaotic orbits ({int((~reg).sum())}; no converged LD at tau = 700, only the classification is "
                     "meaningful), median LD difference: "
                     + ", ".join(f"{c} {np.median(t[c][~reg]):.1e}" for c in ("ref2", "paper8", "fast8")) + "\n")
    worst = {}
    if ind_rows:
        q = pd.DataFrame(ind_rows)
        lines.append("\n## Indicators of the regular orbits: value at 1e-8 / converged "
                     "(fast.reference_indicators, tol 1e-14)\n")
        lines.append(q.to_string(index=False, float_format=lambda x: f"{x:.4g}") + "\n")
        for m in ("paper", "fast"):
            with np.errstate(divide="ignore", invalid="ignore"):  # the factor >= 1 from converged; inf for 0, NaN
                f = {k: np.exp(np.abs(np.log(np.abs(q[f"{k}_{m}"].to_numpy())))) for k in INDICATORS}
            worst[m] = {k: float(np.where(np.isfinite(v), v, np.inf).max()) for k, v in f.items()}
            lines.append(f"worst factor from converged, {m}@1e-8: "
                         + ", ".join(f"{k} {v:.3g}" for k, v in worst[m].items()) + "\n")
    within = int((t.fast8[reg] < 1e-8).sum())
    wf = max(worst["fast"].values()) if worst else float("nan")
    lines.append(f"\ntargets: fast@1e-8 LD within 1e-8 on every regular orbit: "
                 f"{'met' if within == nreg else 'NOT met'} ({within}/{nreg}); fast@1e-8 D, R, C, S within a factor 2: "
                 f"{'met' if wf <= 2 else 'NOT met'} (worst {wf:.3g})\n")
    write(name, lines, quick)


# --- cost ------------------------------------------------------------------------------------------

def cost_groups(points):
    """Per (alpha, sigma, H0): the pendulum, the number of points, each point and its valid neighbours in
    one array, and ``pilot_of``: each neighbour on its centre's pilot, as ``chaos_indicators`` has it."""
    for (alpha, sigma, energy), g in groups(points):
        pend = L.DoublePendulum(alpha, sigma)
        yield (sigma, energy), pend, len(g), *with_neighbours(pend, energy, g.theta1.to_numpy(), g.p1.to_numpy())[:2]


def interleaved_best(fns, repeat=3):
    """Each ``fn()`` timed ``repeat`` times, the calls interleaved (a, b, a, b, ...): per ``fn`` the
    fastest ``(seconds, *fn())``; a slow spell of the machine hits the timings compared alike."""
    best = [None] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            out = fn()
            t = time.perf_counter() - t0
            if best[i] is None or t < best[i][0]:
                best[i] = (t,) + tuple(out)
    return best


def scipy_trajectory(pend, state):
    """One trajectory by SciPy's solve_ivp(DOP853), the NumPy right-hand side of bench_engine.py with
    the LD as a fifth equation (checked against DoublePendulum.vector_field): its nfev."""
    fun = rhs_numpy(pend.alpha, pend.beta)
    y0 = np.append(state, 0.0)
    assert np.allclose(fun(0.0, y0)[:4], pend.vector_field(state))
    return (solve_ivp(fun, (0.0, TAU), y0, method="DOP853", rtol=TOL, atol=TOL).nfev,)


def flow_batches(pend, states, pilot_of, tol):
    """The fast mode's batches of ``states`` for heyoka's flow alone: per batch the lanes' states, their
    parameters (the momentum scales of the fast mode's pilots, ``fast.pilot``, each neighbour its
    centre's), the ends of the mode's chunks, the real lanes, base panels per chunk and panel widths."""
    leaders, where = np.unique(pilot_of, return_inverse=True)
    steps, scales = (x[where] for x in fast.pilot(pend, states[leaders], TAU, tol))
    n_chunks = max(1, math.ceil(TAU / fast.CHUNK_TIME))
    out = []
    for start in range(0, states.shape[0], fast.BATCH):
        block, lanes = fast._padded(states, start)
        n_panels = fast._panel_grid(fast._padded(steps, start)[0], TAU, min(TAU, fast.PILOT_TIME),
                                    fast.resolution(tol).panel_steps, n_chunks)
        per_chunk, widths = n_panels // n_chunks, TAU / n_panels
        ends = [per_chunk * (c + 1) * widths for c in range(n_chunks - 1)] + [np.full(fast.BATCH, TAU)]
        pars = np.array([[pend.alpha] * fast.BATCH, [pend.beta] * fast.BATCH, fast._padded(scales, start)[0]])
        out.append((block, pars, ends, lanes, per_chunk, widths))
    return out


def flow(batches, tol, chunked=False, c_output=False, nodes=False):
    """heyoka's flow of ``batches`` (:func:`flow_batches`) on the fast mode's integrator, no LD, in one
    ``propagate_until(TAU)`` per batch (the floor) or the mode's chunks, with or without continuous output
    and the states at the quadrature's nodes (``fast._node_states``): the real lanes' Taylor steps."""
    ta, res = fast._integrator(fast.heyoka_tolerance(tol)), fast.resolution(tol)
    xn, split = fast._rules(res, P)[0], fast.SPLIT * res.panel_steps
    steps = 0
    for block, pars, ends, lanes, per_chunk, widths in batches:
        fast._set_lanes(ta, block, pars)
        for c, t_end in enumerate(ends if chunked else [TAU]):
            c_out = ta.propagate_until(t_end, c_output=c_output)[0]
            steps += sum(r[3] for r in ta.propagate_res[:lanes])
            if nodes:
                fast._node_states(c_out.times, c_out.tcs, per_chunk * c, per_chunk * (c + 1), widths, split, xn)
    return (steps,)


def part_cost(points, quick):
    numba.set_num_threads(1)
    # before anything is timed, numba compiles (or loads from its disk cache) and heyoka compiles
    _, warm, _, states, pilot_of = next(cost_groups(POINTS[7:8]))
    L.chaos_indicators(warm, 20.0, [0.12], [0.55])
    integrate_ld(warm, states, mode="paper")
    flow(flow_batches(warm, states, pilot_of, TOL), TOL, True, True, True)
    names = ["scipy", "paper", "fast", "floor", "chunks", "chunks_cout", "nodes", "pilot"]
    rows, digits = [], {"paper": [], "fast": []}
    for (sigma, energy), pend, npts, states, pilot_of in cost_groups(points):
        batches = flow_batches(pend, states, pilot_of, TOL)
        leaders = states[np.unique(pilot_of)]
        best = dict(zip(names, interleaved_best([
            lambda: scipy_trajectory(pend, states[0]),
            lambda: integrate_ld(pend, states, tau=TAU, p=P, rtol=TOL, atol=TOL, mode="paper"),
            lambda: fast.integrate_ld_fast(pend, states, TAU, P, TOL, workers=1, pilot_of=pilot_of),
            lambda: flow(batches, TOL),
            lambda: flow(batches, TOL, chunked=True),
            lambda: flow(batches, TOL, chunked=True, c_output=True),
            lambda: flow(batches, TOL, chunked=True, c_output=True, nodes=True),
            lambda: fast.pilot(pend, leaders, TAU, TOL),
        ])))
        n = states.shape[0]  # 5 trajectories per point unless a neighbour left the energy shell
        for mode in ("paper", "fast"):  # significant digits of energy kept
            digits[mode].extend(-np.log10(np.maximum(np.abs(best[mode][4]), 1e-300) / max(1.0, abs(energy))))
        ms = {k: 1e3 * best[k][0] * (n if k == "scipy" else 1) / npts for k in names}
        rows.append({"sigma": sigma, "H0": energy, "points": npts, **{f"{k}_ms": v for k, v in ms.items()},
                     "scipy/fast": ms["scipy"] / ms["fast"], "paper/fast": ms["paper"] / ms["fast"],
                     "fast/floor": ms["fast"] / ms["floor"], "nfev_scipy": best["scipy"][1],
                     "nfev_paper": best["paper"][3][:, 1].mean(), "steps_fast": best["fast"][3][:, 1].mean(),
                     "steps_floor": best["floor"][1] / n, "steps_chunks": best["chunks"][1] / n})
    t = pd.DataFrame(rows)
    lines = [header("Cost per point (five trajectories), one thread, rtol = atol = 1e-8", "cost"),
             f"# fast mode: Taylor order {fast.taylor_order(TOL)} (heyoka tolerance {fast.heyoka_tolerance(TOL):.3g}), "
             f"{fast.resolution(TOL)}, chunks of {fast.CHUNK_TIME:g} time units; best of 3 interleaved runs\n",
             "# ms per point of: floor, heyoka's bare flow in one propagate_until; chunks (chunks_cout), heyoka's flow "
             "in the fast mode's chunks without (with) continuous output; nodes, chunks_cout and the states at the "
             "quadrature's nodes (fast._node_states); pilot, the fast mode's pilots; SciPy: one trajectory, times the "
             "trajectories per point.  nfev, steps: per trajectory\n",
             t.to_string(index=False, float_format=lambda x: f"{x:.3g}") + "\n"]
    tot = t[[f"{k}_ms" for k in names]].mul(t.points, axis=0).sum() / t.points.sum()
    lines.append(f"\nall {t.points.sum()} points, mean ms per point: "
                 + ", ".join(f"{k} {tot[f'{k}_ms']:.4g}" for k in names) + "\n")
    sf, pf, ff = tot.scipy_ms / tot.fast_ms, tot.paper_ms / tot.fast_ms, tot.fast_ms / tot.floor_ms
    lines.append(f"ratios of the totals: scipy/fast {sf:.0f}x, paper/fast {pf:.2f}x, fast/floor {ff:.2f}x\n")
    lines.append(f"the fast mode's time: pilot {tot.pilot_ms:.3g} ms/point, heyoka's flow in its chunks with "
                 f"continuous output {tot.chunks_cout_ms:.3g}, node states {tot.nodes_ms - tot.chunks_cout_ms:.3g}, "
                 f"the rest (quadrature, glue) {tot.fast_ms - tot.pilot_ms - tot.nodes_ms:.3g}\n")
    chunk_steps = t.steps_chunks.mul(t.points).sum() / t.steps_floor.mul(t.points).sum()
    lines.append(f"continuous output costs {tot.chunks_cout_ms - tot.floor_ms:.3g} ms/point beyond the bare flow "
                 f"(of which chunking alone {tot.chunks_ms - tot.floor_ms:.3g}; Taylor steps chunked/bare "
                 f"{chunk_steps:.4f})\n")
    lines.append(f"energy kept over tau = {TAU:g}, significant digits -log10(|H(tau) - H0| / max(1, |H0|)) over the "
                 f"{len(digits['fast'])} trajectories: " + ", ".join(
                     f"{m} worst {np.min(d):.2f}, median {np.median(d):.2f}" for m, d in digits.items()) + "\n")
    lines.append(f"targets: paper/fast >= 3 ({'met' if pf >= 3 else 'NOT met'}), scipy/fast >= 1000 "
                 f"({'met' if sf >= 1000 else 'NOT met'}); fast/floor {ff:.2f} (not a target)\n")
    write("cost", lines, quick)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=["accuracy", "holdout", "cost", "all"], default="all")
    ap.add_argument("--quick", action="store_true", help="two points per set; print only, no file")
    args = ap.parse_args()
    points = POINTS[4:6] if args.quick else POINTS  # quick: a regular and a chaotic point of one group
    if args.part in ("accuracy", "all"):
        part_accuracy("accuracy", points, args.quick)
    if args.part in ("holdout", "all"):
        part_accuracy("holdout", HOLDOUT[:2] if args.quick else HOLDOUT, args.quick)
    if args.part in ("cost", "all"):
        part_cost(points, args.quick)


if __name__ == "__main__":
    main()
