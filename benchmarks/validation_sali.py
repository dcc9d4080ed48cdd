"""The LD indicators' classification against SALI at several (alpha, sigma, H0).

For each case: n seeded points of Σ(H0), the indicators at the paper's settings classified with each
indicator's own histogram threshold (ldpend.classify), and SALI (threshold 1e-8 before t_final) as
the reference; prints the agreement table (ldpend.validation.agreement_table) per case.

Usage:  python benchmarks/validation_sali.py [--n 500] [--t-final 2000]
"""

import argparse
import os
import time

import pandas as pd

import ldpend as L
from ldpend.validation import agreement_table

from _machine import header

CASES = [(1.0, 1.0, 20.0), (1.0, 8.0, -5.0), (1.0, 8.0, 17.025), (1.0, 8.0, 100.0)]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=500, help="points per case")
    ap.add_argument("--t-final", type=float, default=2000.0, help="SALI horizon")
    args = ap.parse_args()
    print(header())
    pd.set_option("display.width", 160)
    for alpha, sigma, energy in CASES:
        pend = L.DoublePendulum(alpha, sigma)
        pts = L.sample_section(pend, energy, args.n, seed=7)
        t0 = time.perf_counter()
        table = L.chaos_indicators(pend, energy, pts[:, 0], pts[:, 1], mode="paper")
        res = L.classify(table)
        t1 = time.perf_counter()
        ref = L.sali(pend, energy, pts[:, 0], pts[:, 1], t_final=args.t_final)
        t2 = time.perf_counter()
        agree = agreement_table(res.table, ref["chaotic"])
        agree["modality"] = [res.thresholds[x].modality for x in agree.index]
        print(f"\nalpha={alpha:g} sigma={sigma:g} H0={energy:g}: {args.n} points (seed 7); SALI chaotic fraction "
              f"{agree['reference_fraction'].iloc[0]:.3f} (t_final={args.t_final:g}); indicators {t1 - t0:.0f} s, "
              f"SALI {t2 - t1:.0f} s on {os.cpu_count()} cores")
        print(agree[["n", "chaotic_fraction", "agreement", "false_chaotic", "false_regular", "modality"]]
              .to_string(float_format="%.3f"), flush=True)


if __name__ == "__main__":
    main()
