"""Engine benchmark: ldpend's numba DOP853 against SciPy's solve_ivp(DOP853), in the same run.

For each (alpha, sigma, H0) it takes one point of the section (the first of sample_section with
seed 0) and times, at tau = 700 and rtol = atol = 1e-8 (the paper's settings, LD as a fifth
equation under the error control, angles="raw" so that both integrators solve exactly the same
problem with the same controller):

* one trajectory (the point itself): SciPy vs ldpend on one thread, and the ratio;
* one full point (the five trajectories of the indicators): SciPy (five solves) vs
  ldpend.chaos_indicators on one thread;
* right-hand-side evaluations per trajectory for both.

Then the parallel speed-up of ldpend.chaos_indicators on an ensemble: all cores vs one thread.

SciPy's right-hand side is ldpend's own kernel run as plain Python (``rhs_kernel.py_func``),
the fastest way a SciPy user would write it with the math module; no wall-clock time is
asserted anywhere, this script only prints.

Usage:  python benchmarks/bench_engine.py [--quick] [--json results.json]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time

import numba
import numpy as np
from scipy.integrate import solve_ivp

import ldpend as L
from ldpend.descriptors import integrate_ld
from ldpend.model import rhs_kernel

CASES = [(1.0, 1.0, -2.0), (1.0, 1.0, 0.0), (1.0, 1.0, 5.0), (1.0, 1.0, 20.0),
         (1.0, 8.0, -9.0), (1.0, 8.0, 20.0), (1.0, 8.0, 100.0)]
TAU, RTOL = 700.0, 1e-8


def scipy_ld(pend, state, tau=TAU, rtol=RTOL):
    kernel = rhs_kernel.py_func
    alpha, beta = pend.alpha, pend.beta
    out = np.empty(4)

    def fun(t, y):
        kernel(y, alpha, beta, out)
        return [out[0], out[1], out[2], out[3],
                math.sqrt(abs(out[0])) + math.sqrt(abs(out[1])) + math.sqrt(abs(out[2])) + math.sqrt(abs(out[3]))]

    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, tau), np.r_[state, 0.0], method="DOP853", rtol=rtol, atol=rtol)
    return sol.y[4, -1], sol.nfev, time.perf_counter() - t0


def best_of(fn, repeat=3):
    best = math.inf
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="three cases only, a smaller ensemble")
    ap.add_argument("--json", help="also write the results to this JSON file")
    args = ap.parse_args()
    cases = CASES[::3] if args.quick else CASES
    n_threads = numba.get_num_threads()
    # compile (or load from the on-disk cache) before timing
    warm = L.DoublePendulum(1.0, 1.0)
    L.chaos_indicators(warm, 20.0, [0.12], [0.55], tau=1.0)
    rows = []
    print(f"ldpend {L.__version__}, numba {numba.__version__}, numpy {np.__version__}, "
          f"{platform.processor() or platform.machine()}, {n_threads} threads; tau={TAU}, rtol=atol={RTOL}")
    header = ("alpha sigma    H0 | scipy traj s  nfev   | ldpend traj ms  nfev   | ratio | "
              "scipy point s | ldpend point ms | ratio")
    print(header)
    print("-" * len(header))
    for alpha, sigma, energy in cases:
        pend = L.DoublePendulum(alpha, sigma)
        th, p1 = L.sample_section(pend, energy, 1, seed=0)[0]
        center = L.section_state(pend, energy, th, p1)
        nb_states, valid = L.neighbours(pend, energy, [th], [p1])
        five = np.vstack([center[None], nb_states[0][valid[0]]])
        numba.set_num_threads(1)
        t_traj, (ld, _, stats, _) = best_of(lambda: integrate_ld(pend, center, angles="raw"))
        t_point, _ = best_of(lambda: L.chaos_indicators(pend, energy, [th], [p1], angles="raw"))
        numba.set_num_threads(n_threads)
        scipy_times, scipy_nfev = [], []
        for s in five:
            _, nfev, dt = scipy_ld(pend, s)
            scipy_times.append(dt)
            scipy_nfev.append(nfev)
        row = {
            "alpha": alpha, "sigma": sigma, "energy": energy, "theta1": float(th), "p1": float(p1),
            "scipy_traj_s": scipy_times[0], "scipy_traj_nfev": scipy_nfev[0],
            "ldpend_traj_s": t_traj, "ldpend_traj_nfev": int(stats[0, 1]),
            "traj_ratio": scipy_times[0] / t_traj,
            "scipy_point_s": float(np.sum(scipy_times)), "ldpend_point_s": t_point,
            "point_ratio": float(np.sum(scipy_times)) / t_point,
        }
        rows.append(row)
        print(f"{alpha:5g} {sigma:5g} {energy:5g} | {row['scipy_traj_s']:12.3f} {row['scipy_traj_nfev']:7d} | "
              f"{1e3 * t_traj:14.2f} {row['ldpend_traj_nfev']:7d} | {row['traj_ratio']:5.0f} | "
              f"{row['scipy_point_s']:13.2f} | {1e3 * t_point:15.1f} | {row['point_ratio']:5.0f}", flush=True)
    ratios = [r["traj_ratio"] for r in rows]
    print(f"per-trajectory speed-up over SciPy: min {min(ratios):.0f}x, median {np.median(ratios):.0f}x, "
          f"max {max(ratios):.0f}x (target >= 100x)")
    ns_per_eval = [r["ldpend_traj_s"] / r["ldpend_traj_nfev"] * 1e9 for r in rows]
    print(f"ldpend cost per right-hand-side evaluation (incl. the integrator): median {np.median(ns_per_eval):.0f} ns")

    # parallel speed-up on an ensemble
    pend = L.DoublePendulum(1.0, 1.0)
    n = 16 if args.quick else 48
    pts = L.sample_section(pend, 20.0, n, seed=1)
    numba.set_num_threads(1)
    t1, _ = best_of(lambda: L.chaos_indicators(pend, 20.0, pts[:, 0], pts[:, 1], chunk_size=n), repeat=1)
    numba.set_num_threads(n_threads)
    tn, _ = best_of(lambda: L.chaos_indicators(pend, 20.0, pts[:, 0], pts[:, 1], chunk_size=n), repeat=1)
    print(f"ensemble of {n} points (alpha=sigma=1, H0=20, 5 trajectories each): 1 thread {t1:.2f} s, "
          f"{n_threads} threads {tn:.2f} s, speed-up {t1 / tn:.2f}x (target >= 1.8x on 2 cores); "
          f"{tn / n * 1e3:.1f} ms per point on {n_threads} threads")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "parallel": {"n": n, "t1": t1, "tn": tn, "threads": n_threads}}, fh, indent=1)


if __name__ == "__main__":
    main()
