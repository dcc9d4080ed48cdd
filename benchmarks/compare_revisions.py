"""The fast mode of two revisions of ldpend side by side: time ratio, and whether the LDs changed.

    python benchmarks/compare_revisions.py BASE [NEW] [--rounds 5]

``BASE`` and ``NEW`` are git revisions (``NEW`` left out: the working tree, uncommitted changes
included).  Each is checked out in a temporary git worktree (the working tree is used in place)
and run in a process of its own, with a numba cache of its own (empty: each first compiles its
kernels, a few minutes, outside the timings).  Both integrate the cost part's points of
``benchmarks/fast_ld.py`` (this checkout's ``POINTS``: 28 points, 140 trajectories, ``tau = 700``,
``rtol = atol = 1e-8``, one thread, each neighbour on its centre's pilot, as ``chaos_indicators``
runs them), one (alpha, sigma, H0) group at a time, the two processes taking turns on each group
(which goes first alternates), ``--rounds`` times over all groups.  Printed: per group the
median of NEW/BASE over the rounds, then the geometric median over every group and round; and
whether the 140 LDs are the same bit for bit (else the largest relative difference).

Why turns on each group instead of whole runs: this machine's speed moves by up to 2x within
minutes (issue 3's notes, sessions 18-22), and a turn of one group lasts well under a second, so
a slow spell hits both revisions alike.  No test runs this; it is how issue 3's session 22
measured its changes to the kernel (the results are in that note).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r"""
import sys, time
code, bench = sys.argv[1], sys.argv[2]
sys.path.insert(0, code)
sys.path.insert(1, bench)
import numba
import numpy as np
numba.set_num_threads(1)
import ldpend
assert ldpend.__file__.startswith(code), (ldpend.__file__, code)
import fast_ld as B
from ldpend.descriptors import integrate_ld
groups = list(B.cost_groups())
B.warm_up(("fast",))
print(len(groups), flush=True)
for line in sys.stdin:
    key, pend, g, parts, states, pilot_of = groups[int(line)]
    t0 = time.perf_counter()
    ld = integrate_ld(pend, states, mode="fast", rtol=1e-8, atol=1e-8, pilot_of=pilot_of)[0]
    dt = time.perf_counter() - t0
    print(dt, " ".join(x.hex() for x in ld.tolist()), flush=True)
"""


def checkout(rev, tmp):
    """A directory holding revision ``rev`` (None: the working tree itself)."""
    if rev is None:
        return str(ROOT)
    path = Path(tmp) / rev.replace("/", "_")
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--force", str(path), rev], check=True,
                   capture_output=True)
    return str(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("base", help="git revision to compare against")
    ap.add_argument("new", nargs="?", default=None, help="git revision (default: the working tree)")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        dirs = [checkout(args.base, tmp), checkout(args.new, tmp)]
        try:
            procs = []
            for k, d in enumerate(dirs):
                env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / f"numba{k}"))
                procs.append(subprocess.Popen([sys.executable, "-c", CHILD, d, str(HERE)], stdin=subprocess.PIPE,
                                              stdout=subprocess.PIPE, text=True, env=env))
            print("compiling both revisions' kernels (a few minutes)...", flush=True)
            n_groups = [int(p.stdout.readline()) for p in procs][0]
            logs = [[] for _ in range(n_groups)]
            lds = [[None] * n_groups, [None] * n_groups]
            for r in range(args.rounds):
                for g in range(n_groups):
                    times = [0.0, 0.0]
                    for k in ((0, 1) if (r + g) % 2 == 0 else (1, 0)):
                        procs[k].stdin.write(f"{g}\n")
                        procs[k].stdin.flush()
                        dt, *values = procs[k].stdout.readline().split()
                        times[k] = float(dt)
                        lds[k][g] = [float.fromhex(v) for v in values]
                    logs[g].append(math.log(times[1] / times[0]))
                print(f"round {r + 1}/{args.rounds}", flush=True)
        finally:
            for p in procs:
                p.stdin.close()
                p.wait()
            for d in dirs:
                if d != str(ROOT):
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", d], capture_output=True)
    new_label = args.new or "the working tree"
    print(f"\n{new_label} / {args.base}, fast mode, time per group (median over {args.rounds} rounds):")
    for g, lg in enumerate(logs):
        print(f"  group {g}: {math.exp(statistics.median(lg)):.3f}")
    every = [x for lg in logs for x in lg]
    print(f"geometric median over all groups and rounds: {math.exp(statistics.median(every)):.3f}")
    a = [x for g in lds[0] for x in g]
    b = [x for g in lds[1] for x in g]
    if a == b:
        print(f"the {len(a)} LDs: the same bit for bit")
    else:
        worst = max(abs(y / x - 1.0) for x, y in zip(a, b))
        print(f"the {len(a)} LDs differ: largest relative difference {worst:.3e}")


if __name__ == "__main__":
    main()
