"""First-use compile time: import ldpend, one ``chaos_indicators`` and ``sali`` call, then one
fast-mode call, in a fresh process, with numba's disk cache empty (cold) and then filled (warm).

Usage:  python benchmarks/first_use.py
Each measurement runs in a subprocess with ``NUMBA_CACHE_DIR`` set to a temporary directory (empty
for the cold run, the cold run's for the warm one).  No time is asserted: this script prints and
writes ``benchmarks/results/first_use.txt``, whose header names the CPU.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import fast_ld as B  # noqa: E402

CHILD = r"""
import time
t0 = time.perf_counter()
import numpy as np
import ldpend as L
pend = L.DoublePendulum(1.0, 1.0)
L.chaos_indicators(pend, 20.0, np.array([0.12]), np.array([0.55]))
L.sali(pend, 20.0, np.array([0.12]), np.array([0.55]), t_final=10.0)
t1 = time.perf_counter()
L.chaos_indicators(pend, 20.0, np.array([0.12]), np.array([0.55]), mode="fast")
t2 = time.perf_counter()
print(f"import + chaos_indicators + sali {t1 - t0:.1f} s, then a fast-mode call {t2 - t1:.1f} s (total {t2 - t0:.1f} s)")
"""


def main():
    text = B.header("First use: a fresh process, numba's disk cache empty (cold), then filled (warm)")
    print(text, end="", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold (empty numba cache)", "warm (the cache just written)"):
            out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
            line = f"{label}: {out.stdout.strip()}\n"
            print(line, end="", flush=True)
            text += line
    B.RESULTS.mkdir(exist_ok=True)
    (B.RESULTS / "first_use.txt").write_text(text)


if __name__ == "__main__":
    main()
