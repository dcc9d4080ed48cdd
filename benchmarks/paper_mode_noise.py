"""How much of D, R, C, S is integration noise in the paper's scheme?

The paper computes the LD as a fifth equation under DOP853's error control at rtol = 1e-8.
On regular orbits the LD is then good to 1e-5..1e-4 relative only, while the true LD
difference between neighbours 1e-4 apart is of the same order: the indicators built from
those differences (above all S, a second difference divided by 1e-8) can be noise.

This script computes D, R, C, S for fixed regular and chaotic points at rtol = atol = 1e-8
(the paper), 1e-10, 1e-12 and 1e-13, and prints each indicator's ratio to its 1e-13 value.
A ratio far from 1 at 1e-8 means the paper-mode value is dominated by integration error.
(1e-13 is not a converged reference either: see tests/test_descriptors.py::test_golden_regular_ld;
``benchmarks/fast_ld.py --part accuracy`` measures against one.)

Usage:  python benchmarks/paper_mode_noise.py
"""

from __future__ import annotations

import pandas as pd

import ldpend as L

from _machine import header

# (alpha, sigma, H0, theta1, p1, what): regular points have D ~ 1e-5 at tau = 700, chaotic D ~ 1e-2
POINTS = [
    (1.0, 1.0, 20.0, 0.12, 0.55, "regular"),
    (1.0, 1.0, 20.0, 0.33, 2.55, "regular"),
    (1.0, 8.0, -9.0, 0.20, 0.50, "regular"),
    (1.0, 8.0, 100.0, 1.00, 3.00, "?"),
    (1.0, 1.0, 20.0, 1.96, 5.31, "chaotic"),
    (1.0, 1.0, 20.0, 2.60, 7.40, "chaotic"),
]
RTOLS = [1e-8, 1e-10, 1e-12, 1e-13]


def main():
    print(header())
    rows = []
    for alpha, sigma, energy, th, p1, what in POINTS:
        pend = L.DoublePendulum(alpha, sigma)
        for rtol in RTOLS:
            df = L.chaos_indicators(pend, energy, [th], [p1], rtol=rtol, atol=rtol, mode="paper")
            r = df.iloc[0]
            rows.append({"alpha": alpha, "sigma": sigma, "H0": energy, "theta1": th, "p1": p1, "kind": what,
                         "rtol": rtol, "LD": r["LD"], "D": r["D"], "R": r["R"], "C": r["C"], "S": r["S"]})
    table = pd.DataFrame(rows)
    ref = table[table["rtol"] == RTOLS[-1]].set_index(["alpha", "sigma", "H0", "theta1", "p1"])
    pd.set_option("display.width", 200)
    out = []
    for _, r in table.iterrows():
        key = (r["alpha"], r["sigma"], r["H0"], r["theta1"], r["p1"])
        rr = ref.loc[key]
        out.append({"point": f"a={r['alpha']:g} s={r['sigma']:g} H0={r['H0']:g} ({r['theta1']}, {r['p1']})",
                    "kind": r["kind"], "rtol": f"{r['rtol']:.0e}",
                    "D": f"{r['D']:.3e}", "R": f"{r['R']:.3e}", "C": f"{r['C']:.3e}", "S": f"{r['S']:.3e}",
                    "D/D13": f"{r['D'] / rr['D']:.2f}", "R/R13": f"{r['R'] / rr['R']:.2f}",
                    "C/C13": f"{r['C'] / rr['C']:.2f}", "S/S13": f"{r['S'] / rr['S']:.2f}"})
    print(pd.DataFrame(out).to_string(index=False))


if __name__ == "__main__":
    main()
