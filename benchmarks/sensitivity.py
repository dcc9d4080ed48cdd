"""How the chaotic fraction and the agreement with SALI move with tau, spacing and tolerance.

One case (default alpha = sigma = 1, H0 = 20), n seeded points, SALI (1e-8 before t_final) as the
reference; for each setting, each indicator's chaotic fraction (own histogram threshold) and its
agreement with SALI. The paper's settings are tau = 700, spacing = 1e-4, rtol = 1e-8.

Usage:  python benchmarks/sensitivity.py [--n 300] [--alpha 1 --sigma 1 --energy 20]
"""

import argparse
import time

import pandas as pd

import ldpend as L
from ldpend.validation import agreement_table

from _machine import header

SETTINGS = ([("tau", t) for t in (200.0, 700.0, 2000.0)] + [("spacing", s) for s in (1e-3, 1e-5, 1e-6)]
            + [("rtol", r) for r in (1e-10, 1e-12)])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--sigma", type=float, default=1.0)
    ap.add_argument("--energy", type=float, default=20.0)
    ap.add_argument("--t-final", type=float, default=2000.0)
    args = ap.parse_args()
    pend = L.DoublePendulum(args.alpha, args.sigma)
    pts = L.sample_section(pend, args.energy, args.n, seed=11)
    ref = L.sali(pend, args.energy, pts[:, 0], pts[:, 1], t_final=args.t_final)["chaotic"]
    print(header())
    print(f"alpha={args.alpha:g} sigma={args.sigma:g} H0={args.energy:g}, {args.n} points (seed 11); "
          f"SALI chaotic fraction {float(ref.astype(bool).mean()):.3f} (t_final={args.t_final:g})")
    rows = []
    for key, value in SETTINGS:
        kw = {"tau": 700.0, "spacing": 1e-4, "rtol": 1e-8}
        kw[key] = value
        t0 = time.perf_counter()
        table = L.chaos_indicators(pend, args.energy, pts[:, 0], pts[:, 1], tau=kw["tau"], spacing=kw["spacing"],
                                   rtol=kw["rtol"], atol=kw["rtol"], mode="paper")
        res = L.classify(table)
        agree = agreement_table(res.table, ref)
        row = {"setting": f"{key}={value:g}", "seconds": round(time.perf_counter() - t0, 1)}
        for x in L.INDICATORS:
            row[f"frac_{x}"] = round(float(agree.loc[x, "chaotic_fraction"]), 3)
            row[f"agree_{x}"] = round(float(agree.loc[x, "agreement"]), 3)
            row[f"peaks_{x}"] = res.thresholds[x].modality
        rows.append(row)
        print(pd.DataFrame([row]).to_string(index=False, header=len(rows) == 1), flush=True)


if __name__ == "__main__":
    main()
