"""First use: how long a newcomer waits for ``import ldpend`` and the first default ``chaos_indicators``
call, in a fresh process, with numba's disk cache empty (cold) and then filled (warm).

Usage:  python benchmarks/first_use.py
Each measurement runs in a subprocess with ``NUMBA_CACHE_DIR`` set to a temporary directory (empty
for the cold run, the cold run's for the warm one).  Then, in the same process, the first call of
the paper's mode and of SALI (they compile kernels of their own).  (In a terminal the library says
on stderr what it compiles while a first call waits; here stderr is a pipe.)  No time is asserted: this script prints and writes
``benchmarks/results/first_use.txt`` (target: import plus the first default call <= 60 s cold,
<= 5 s warm).
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import header  # noqa: E402

CHILD = r"""
import time
t0 = time.perf_counter()
import numpy as np
import ldpend as L
t1 = time.perf_counter()
pend = L.DoublePendulum(1.0, 1.0)
L.chaos_indicators(pend, 20.0, np.array([0.12]), np.array([0.55]))
t2 = time.perf_counter()
L.chaos_indicators(pend, 20.0, np.array([0.12]), np.array([0.55]), mode="paper")
t3 = time.perf_counter()
L.sali(pend, 20.0, np.array([0.12]), np.array([0.55]), t_final=10.0)
t4 = time.perf_counter()
print(f"import {t1 - t0:.1f} s + first default (fast) chaos_indicators {t2 - t1:.1f} s = {t2 - t0:.1f} s; "
      f"then first paper-mode call {t3 - t2:.1f} s, first sali {t4 - t3:.1f} s")
"""


def main():
    text = header() + "\n# First use: a fresh process, numba's disk cache empty (cold), then filled (warm)\n"
    print(text, end="", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold (empty numba cache)", "warm (the cache just written)"):
            out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True)
            if out.returncode:
                raise RuntimeError(f"the child process failed:\n{out.stderr}")
            line = f"{label}: {out.stdout.strip()}\n"
            print(line, end="", flush=True)
            text += line
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "first_use.txt").write_text(text)


if __name__ == "__main__":
    main()
