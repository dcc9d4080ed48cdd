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

Two SciPy baselines, both checked against ``DoublePendulum.vector_field`` before timing:
``scipy(math)``, a right-hand side in plain Python with the ``math`` module returning a list
(the fastest pure-Python form we know), and ``scipy(numpy)``, the usual NumPy form returning an
array.  ldpend's times are medians of five runs on one thread (the machine is a shared VM
whose speed wanders by 10-20 % between runs; SciPy, at seconds per run, is timed once).
No wall-clock time is asserted anywhere: this script only prints.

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

from _machine import header

CASES = [(1.0, 1.0, -2.0), (1.0, 1.0, 0.0), (1.0, 1.0, 5.0), (1.0, 1.0, 20.0),
         (1.0, 8.0, -9.0), (1.0, 8.0, 20.0), (1.0, 8.0, 100.0)]
TAU, RTOL = 700.0, 1e-8


def rhs_math(alpha, beta):
    """Hamilton's equations plus the LD integrand, plain Python with the math module."""
    ba = beta / alpha
    sin, cos, sqrt = math.sin, math.cos, math.sqrt

    def fun(t, y):
        th1, th2, p1, p2 = y[0], y[1], y[2], y[3]
        d = th1 - th2
        x = cos(d)
        ax = alpha * x
        inv = 1.0 / (beta - ax * ax)
        u = (p1 - ax * p2) * inv
        v = (beta * p2 - ax * p1) * inv
        k = alpha * sin(d) * u * v
        f2 = -k - ba * sin(th1)
        f3 = k - sin(th2)
        return [u, v, f2, f3, sqrt(abs(u)) + sqrt(abs(v)) + sqrt(abs(f2)) + sqrt(abs(f3))]

    return fun


def rhs_numpy(alpha, beta):
    """The same in the usual NumPy style (paper's matrix form B^-1 p)."""

    def fun(t, y):
        th, p = y[:2], y[2:4]
        d = th[0] - th[1]
        x = np.cos(d)
        binv = np.array([[1.0, -alpha * x], [-alpha * x, beta]]) / (beta - alpha**2 * x**2)
        w = binv @ p
        k = alpha * np.sin(d) * w[0] * w[1]
        pdot = np.array([-k, k]) - np.array([beta / alpha * np.sin(th[0]), np.sin(th[1])])
        f = np.concatenate([w, pdot])
        return np.append(f, np.sum(np.sqrt(np.abs(f))))

    return fun


def check_baselines(pend, state):
    ref = pend.vector_field(state)
    for make in (rhs_math, rhs_numpy):
        got = np.asarray(make(pend.alpha, pend.beta)(0.0, np.r_[state, 0.0]), dtype=float)
        np.testing.assert_allclose(got[:4], ref, rtol=1e-12, atol=1e-12)
        assert abs(got[4] - np.sqrt(np.abs(ref)).sum()) < 1e-12


def scipy_ld(pend, state, tau=TAU, rtol=RTOL, make=rhs_math):
    fun = make(pend.alpha, pend.beta)
    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, tau), np.r_[state, 0.0], method="DOP853", rtol=rtol, atol=rtol)
    return sol.y[4, -1], sol.nfev, time.perf_counter() - t0


def median_time(fn, repeat=5):
    times = []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), result


def compare_lanes(n=40, repeat=3):
    """Time solve_ensemble on the LD system for n points at alpha = sigma = 1, H0 = 20 on one thread."""
    from ldpend.descriptors import angle_scale_cap, ld_rhs
    from ldpend.integrate import solve, solve_ensemble

    pend = L.DoublePendulum(1.0, 1.0)
    pts = L.sample_section(pend, 20.0, n, seed=0)
    y0 = np.zeros((n, 5))
    y0[:, :4] = L.section_state(pend, 20.0, pts[:, 0], pts[:, 1])
    params = np.array([pend.alpha, pend.beta, 0.5])
    cap = angle_scale_cap("wrapped", 5)
    numba.set_num_threads(1)
    base = None
    print(header())
    print(f"solve_ensemble, {n} trajectories (tau=700, rtol=1e-8, LD system), one thread, median of {repeat}:")
    for lanes in (1, 2, 4, 8):
        solve_ensemble(ld_rhs, y0[:2], params, TAU, lanes=lanes, scale_cap=cap)
        t, (_, stats) = median_time(lambda: solve_ensemble(ld_rhs, y0, params, TAU, lanes=lanes, scale_cap=cap),
                                    repeat)
        base = base or t
        print(f"  lanes={lanes}: {t:.3f} s, {t / stats[:, 1].sum() * 1e9:.1f} ns per RHS evaluation, "
              f"speed-up over lanes=1: {base / t:.2f}x", flush=True)
    t, runs = median_time(lambda: [solve(ld_rhs, y, params, TAU, scale_cap=cap) for y in y0], repeat)
    nfev = sum(st["nfev"] for _, st in runs)
    print(f"  solve() one by one (no lanes): {t:.3f} s, {t / nfev * 1e9:.1f} ns per RHS evaluation")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="three cases only, a smaller ensemble")
    ap.add_argument("--json", help="also write the results to this JSON file")
    ap.add_argument("--lanes", action="store_true",
                    help="only compare the interleaved lanes of solve_ensemble (1, 2, 4, 8) on one thread")
    args = ap.parse_args()
    if args.lanes:
        return compare_lanes()
    cases = CASES[::3] if args.quick else CASES
    n_threads = numba.get_num_threads()
    # compile (or load from the on-disk cache) before timing
    warm = L.DoublePendulum(1.0, 1.0)
    L.chaos_indicators(warm, 20.0, [0.12], [0.55], tau=1.0, mode="paper")
    rows = []
    print(header())
    print(f"ldpend {L.__version__}, numba {numba.__version__}, numpy {np.__version__}, "
          f"{platform.processor() or platform.machine()}, {n_threads} threads; tau={TAU}, rtol=atol={RTOL}")
    header = ("alpha sigma    H0 | scipy(math) s  nfev   | scipy(numpy) s | ldpend ms  nfev   | ratio math  numpy |"
              " point: scipy(math) s  ldpend ms  ratio")
    print(header)
    print("-" * len(header))
    for alpha, sigma, energy in cases:
        pend = L.DoublePendulum(alpha, sigma)
        th, p1 = L.sample_section(pend, energy, 1, seed=0)[0]
        center = L.section_state(pend, energy, th, p1)
        check_baselines(pend, center)
        nb_states, valid = L.neighbours(pend, energy, [th], [p1])
        five = np.vstack([center[None], nb_states[0][valid[0]]])
        numba.set_num_threads(1)
        t_traj, (ld, _, stats, _) = median_time(lambda: integrate_ld(pend, center, mode="paper", angles="raw"))
        t_point, _ = median_time(lambda: L.chaos_indicators(pend, energy, [th], [p1], mode="paper", angles="raw"))
        numba.set_num_threads(n_threads)
        scipy_times, scipy_nfev = [], []
        for s_ in five:
            _, nfev, dt = scipy_ld(pend, s_)
            scipy_times.append(dt)
            scipy_nfev.append(nfev)
        _, _, t_numpy = scipy_ld(pend, center, make=rhs_numpy)
        row = {
            "alpha": alpha, "sigma": sigma, "energy": energy, "theta1": float(th), "p1": float(p1),
            "scipy_math_traj_s": scipy_times[0], "scipy_traj_nfev": scipy_nfev[0], "scipy_numpy_traj_s": t_numpy,
            "ldpend_traj_s": t_traj, "ldpend_traj_nfev": int(stats[0, 1]),
            "traj_ratio_math": scipy_times[0] / t_traj, "traj_ratio_numpy": t_numpy / t_traj,
            "scipy_math_point_s": float(np.sum(scipy_times)), "ldpend_point_s": t_point,
            "point_ratio_math": float(np.sum(scipy_times)) / t_point,
        }
        rows.append(row)
        print(f"{alpha:5g} {sigma:5g} {energy:5g} | {scipy_times[0]:13.3f} {scipy_nfev[0]:7d} | {t_numpy:14.3f} | "
              f"{1e3 * t_traj:9.2f} {row['ldpend_traj_nfev']:7d} | {row['traj_ratio_math']:10.0f} "
              f"{row['traj_ratio_numpy']:6.0f} | {row['scipy_math_point_s']:20.2f} {1e3 * t_point:10.1f} "
              f"{row['point_ratio_math']:6.0f}", flush=True)
    for key, what in (("traj_ratio_math", "one trajectory, vs scipy(math)"),
                      ("traj_ratio_numpy", "one trajectory, vs scipy(numpy)"),
                      ("point_ratio_math", "one point (5 trajectories, interleaved), vs scipy(math)")):
        r = [row[key] for row in rows]
        print(f"speed-up {what}: min {min(r):.0f}x, median {np.median(r):.0f}x, max {max(r):.0f}x (target >= 100x)")
    ns_per_eval = [r["ldpend_traj_s"] / r["ldpend_traj_nfev"] * 1e9 for r in rows]
    print(f"ldpend cost per right-hand-side evaluation (incl. the integrator): median {np.median(ns_per_eval):.0f} ns")

    # parallel speed-up on an ensemble
    pend = L.DoublePendulum(1.0, 1.0)
    n = 16 if args.quick else 48
    pts = L.sample_section(pend, 20.0, n, seed=1)
    numba.set_num_threads(1)
    t1, _ = median_time(lambda: L.chaos_indicators(pend, 20.0, pts[:, 0], pts[:, 1], mode="paper", chunk_size=n),
                        repeat=3)
    numba.set_num_threads(n_threads)
    tn, _ = median_time(lambda: L.chaos_indicators(pend, 20.0, pts[:, 0], pts[:, 1], mode="paper", chunk_size=n),
                        repeat=3)
    print(f"ensemble of {n} points (alpha=sigma=1, H0=20, 5 trajectories each): 1 thread {t1:.2f} s, "
          f"{n_threads} threads {tn:.2f} s, speed-up {t1 / tn:.2f}x (target >= 1.8x on 2 cores); "
          f"{tn / n * 1e3:.1f} ms per point on {n_threads} threads")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "parallel": {"n": n, "t1": t1, "tn": tn, "threads": n_threads}}, fh, indent=1)


if __name__ == "__main__":
    main()
