"""The paper's cost claim: LD indicators against SALI at the shortest horizon that classifies as well.

The paper says the LD indicators "only require an integration time of about three orders of
magnitude less than the classical methods". On Figure 4's level (alpha = sigma = 1, H0 = 20) this
takes the first ``--n`` points of the stored ensemble ``data/fig4_n10000`` (their LD classes are
the store's, by each indicator's threshold over all 10^4 points), and:

1. SALI to t = ``--t-ref`` (2000) on them, the reference classes; SALI's crossing times give its
   classes at every shorter horizon t_f (chaotic iff SALI fell below 1e-8 by t_f);
2. the agreement with the reference of each LD indicator and of SALI at each t_f of a grid; the
   shortest t_f whose agreement reaches D's;
3. the cost per point, in CPU seconds (all threads, ``time.process_time``), of the LD indicators
   (fast mode, tau = 700, five trajectories per point: ``chaos_indicators``), of SALI to that t_f and
   of SALI to t_ref, each timed on the same points after a warm-up.

Writes ``benchmarks/results/cost_claim.json`` (read by ``ldpend.claims.paper_claims``).  Timings need
a quiet machine: nothing else running.

Usage:  python benchmarks/cost_claim.py [--n 200] [--t-ref 2000]
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

import ldpend as L
from ldpend import sweep

from _machine import header

ROOT = Path(__file__).resolve().parent.parent
STORE = ROOT / "data" / "fig4_n10000"
GRID = (10.0, 20.0, 50.0, 100.0, 200.0, 300.0, 500.0, 700.0, 1000.0, 1500.0, 2000.0)


def _timed(fn):
    t0 = time.process_time()
    out = fn()
    return out, time.process_time() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200, help="points (the first of the stored ensemble)")
    ap.add_argument("--t-ref", type=float, default=2000.0, help="SALI horizon of the reference classes")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cost_claim.json")
    args = ap.parse_args()
    head = header()
    print(head)
    settings = sweep.Store.open(STORE).settings
    points = sweep.read_points(STORE).sort_values(["chunk", "index"]).reset_index(drop=True)
    labels = L.classify(points, spacing=settings.spacing).table.iloc[: args.n]
    pend = L.DoublePendulum(1.0, 1.0)
    energy = float(points.energy.iloc[0])
    theta1, p1 = labels.theta1.to_numpy(), labels.p1.to_numpy()

    # warm-up (compilation) on two points, then the timed runs
    L.chaos_indicators(pend, energy, theta1[:2], p1[:2], tau=settings.tau, mode=settings.mode)
    L.sali(pend, energy, theta1[:2], p1[:2], t_final=10.0)
    ref, t_sali_ref = _timed(lambda: L.sali(pend, energy, theta1, p1, t_final=args.t_ref))
    truth = ref.chaotic.to_numpy(dtype=bool)
    agreement = {x: float(np.mean(labels[f"chaotic_{x}"].to_numpy(dtype=bool) == truth)) for x in L.INDICATORS}
    crossed = ref.t_cross.to_numpy()
    by_horizon = {t: float(np.mean((np.nan_to_num(crossed, nan=np.inf) <= t) == truth)) for t in GRID
                  if t <= args.t_ref}
    t_match = min(t for t, a in by_horizon.items() if a >= agreement["D"])
    _, t_ld = _timed(lambda: L.chaos_indicators(pend, energy, theta1, p1, tau=settings.tau, rtol=settings.rtol,
                                                atol=settings.atol, spacing=settings.spacing, mode=settings.mode))
    _, t_sali = _timed(lambda: L.sali(pend, energy, theta1, p1, t_final=t_match))
    n = len(theta1)
    result = {
        "machine": head.lstrip("# "), "store": STORE.name, "alpha": 1.0, "sigma": 1.0, "energy": energy,
        "n_points": n, "tau": settings.tau, "ld_mode": settings.mode, "t_ref": args.t_ref,
        "sali_chaotic_fraction": float(truth.mean()), "agreement_ld": agreement,
        "agreement_sali_by_horizon": {f"{t:g}": a for t, a in by_horizon.items()},
        "t_match": t_match,
        "cpu_seconds_per_point": {"ld": t_ld / n, "sali_t_match": t_sali / n, "sali_t_ref": t_sali_ref / n},
        # time integrated per point: five trajectories to tau; SALI one orbit and two deviation vectors,
        # each orbit until SALI crosses the threshold or the horizon
        "integration_time_per_point": {
            "ld": 5 * settings.tau,
            "sali_t_match": float(np.mean(np.minimum(np.nan_to_num(crossed, nan=np.inf), t_match))),
            "sali_t_ref": float(np.mean(np.minimum(np.nan_to_num(crossed, nan=np.inf), args.t_ref)))},
    }
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
