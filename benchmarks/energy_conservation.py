"""Energy conservation of the paper's scheme over tau = 700, by angle treatment and tolerance.

For random points of Σ(H0) (seeded) at several (alpha, sigma, H0), integrates the LD system
(DOP853, LD under the error control) and reports the significant digits of energy kept,
-log10(|H(tau) - H0| / max(1, |H0|)): worst case and 5th percentile over the ensemble.
The paper claims at least 4 digits at tolerance 1e-8; the last column counts the orbits that keep 6.

Usage:  python benchmarks/energy_conservation.py [--n 200]
"""

import argparse

import numpy as np

import ldpend as L
from ldpend.descriptors import integrate_ld

from _machine import header

CASES = [(1.0, 1.0, 0.0), (1.0, 1.0, 5.0), (1.0, 1.0, 20.0), (1.0, 8.0, -9.0), (1.0, 8.0, 20.0),
         (1.0, 8.0, 100.0), (0.0625, 16.0, 5.0), (16.0, 0.0625, 30.0)]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200, help="orbits per case")
    args = ap.parse_args()
    print(header())
    print(f"{args.n} orbits per case (sample_section seed 0), tau = 700; digits = -log10(|dH| / max(1, |H0|))")
    print(f"{'alpha':>6} {'sigma':>6} {'H0':>6} | {'angles':>7} {'rtol':>6} | {'worst':>6} {'5th pct':>8} {'median':>7}"
          f" | {'>= 6 digits':>11}")
    for alpha, sigma, energy in CASES:
        pend = L.DoublePendulum(alpha, sigma)
        pts = L.sample_section(pend, energy, args.n, seed=0)
        states = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
        for angles, rtol in (("raw", 1e-8), ("wrapped", 1e-8), ("wrapped", 1e-9)):
            _, _, stats, drift = integrate_ld(pend, states, rtol=rtol, atol=rtol, mode="paper", angles=angles)
            assert (stats[:, 0] == 0).all()
            digits = -np.log10(np.maximum(np.abs(drift), 1e-300) / max(1.0, abs(energy)))
            print(f"{alpha:6g} {sigma:6g} {energy:6g} | {angles:>7} {rtol:6.0e} | {digits.min():6.2f} "
                  f"{np.percentile(digits, 5):8.2f} {np.median(digits):7.2f} | {np.mean(digits >= 6):11.1%}",
                  flush=True)


if __name__ == "__main__":
    main()
