"""Where the fast mode's time goes, function by function: a sampling profile by Linux ``perf``.

    python benchmarks/profile_fast.py [--rounds 5] [--write]

``benchmarks/fast_ld.py --part cost`` splits the fast mode's time by switching parts of it off
(``dense_only``: no quadrature).  This script splits it by where the processor is, on the code as
it runs: it runs itself under ``perf record -e cpu-clock`` (the kernel's software clock, so no
hardware counters are needed and it works on virtual machines; ``kernel.perf_event_paranoid``
must be at most 2), integrates the cost part's 28 points (140 trajectories, ``tau = 700``,
``rtol = atol = 1e-8``, one thread, each neighbour on its centre's pilot) once to compile and then
``--rounds`` times, each time followed by the same states integrated by the cost part's floor
(``fast_ld.heyoka_floor``: heyoka's own ``propagate_until``, no LD), and attributes each sample
taken during those rounds to the compiled function whose code holds its address:

* numba's functions: every function defined in the library of each compiled ldpend function
  that ran (``get_pointer_to_function`` on the names of its module: the functions that were not
  inlined, e.g. the kernel :func:`ldpend.fast._run_batch_simd` with everything inlined into it,
  :func:`ldpend.fast._panels_simd`, :func:`ldpend.fast._careful_simd`);
* heyoka's compiled step (:func:`ldpend._heyoka_step.compiled_functions`) and the SLEEF library
  it calls (its step-size rule), and :mod:`ldpend._simd`'s functions;
* everything else by shared object (the Python interpreter, NumPy, the kernel's system calls).

A sample belongs to the function with the nearest start at or below its address, if it is within
256 KiB of it and in the same executable mapping (``/proc/self/maps``; JIT code has no symbol
sizes); other samples in JIT code are counted as unattributed JIT code (in the floor's run, heyoka's
own compiled step: heyoka's ``propagate_until`` calls its own copy, not the one ldpend loads).  The table ends with the two runs side by side: heyoka's step takes as many samples in both
(the same steps: a check of the attribution), and what fast/floor <= 1.5 leaves for everything
else.  (Callers are not known: numba's code keeps no frame pointers, so ``perf record -g`` gives no
usable call chains; the reference counting, ``NRT_incref``/``NRT_decref``, is one line for all.)
No test runs this (``perf`` is not a dependency); it is a measurement for the issue notes, made
in issue 3's session 20.  ``--write`` saves the table to ``benchmarks/results/fast_ld_profile.txt``.

``--lines N`` adds, for the kernel's three compiled functions (:data:`LINE_FUNCTIONS`), the ``N``
source lines that hold the most samples: the child compiles them again with ``NUMBA_DEBUGINFO=1``
(in an empty numba cache of its own, a few minutes), saves the object code numba compiled each to
(what it runs), and each sample's offset in the function is resolved by ``llvm-symbolizer`` on that
object's DWARF line table (issue 3, session 23).  ``--write`` then saves everything to
``benchmarks/results/fast_ld_profile_lines.txt`` instead (debug info changes the compiled code a
little: compare that file's fast/floor with ``fast_ld_profile.txt``'s).
"""

from __future__ import annotations

import argparse
import bisect
import collections
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SPAN = 256 * 1024

#: Groups of the table: (label, test on a symbol name).
GROUPS = [
    ("heyoka's step (the floor's work) and SLEEF's pow it calls",
     lambda n: n in ("heyoka step", "libsleef")),
    ("the kernel's own code: steps' bookkeeping, base panels, states at the nodes (fast._run_batch_simd)",
     lambda n: n.startswith("fast._run_batch")),
    ("the panels' glue: which component goes where, the sums (fast._panels_simd)",
     lambda n: n.startswith("fast._panels")),
    ("careful quadrature, numba's part: scan, Newton, events, pieces (fast._careful_simd)",
     lambda n: n.startswith("fast._careful") or n.startswith("_quadrature.")),
    ("SIMD: fields at the nodes, choice of rule, plain and Hermite rules (_simd.panel_rules)",
     lambda n: n == "simd panel_rules"),
    ("SIMD: careful start (coefficients, scans) and Gauss-Jacobi pieces",
     lambda n: n in ("simd careful_start", "simd jacobi_pieces")),
    ("numba's reference counting (NRT_incref, NRT_decref: called from all of numba's code above)",
     lambda n: n in ("NRT_incref", "NRT_decref")),
]


#: The functions ``--lines`` resolves by source line (numba's compiled functions, everything inlined into each).
LINE_FUNCTIONS = ("fast._run_batch_simd", "fast._careful_simd", "fast._panels_simd")


def child(rounds, out):
    """Compile, then time ``rounds`` runs of the cost part's points, each followed by the floor; write the windows,
    the symbols, the executable mappings and (``NUMBA_DEBUGINFO=1``, ``--lines``) the object code of
    :data:`LINE_FUNCTIONS` to ``out``."""
    import numba

    sys.path.insert(0, str(HERE))
    import fast_ld as B

    from ldpend import _heyoka_step as hs
    from ldpend import fast
    from ldpend.descriptors import integrate_ld

    numba.set_num_threads(1)
    groups = [(pend, states, pilot_of) for _, pend, _, _, states, pilot_of in B.cost_groups()]

    def run():  # as the cost part times the fast mode (fast_ld._timed)
        for pend, states, pilot_of in groups:
            integrate_ld(pend, states, tau=B.TAU, mode="fast", rtol=1e-8, atol=1e-8, pilot_of=pilot_of)

    def floor():  # the cost part's floor: heyoka's propagate_until of the same states
        for pend, states, _ in groups:
            B.heyoka_floor(pend, states, 1e-8)

    run()
    floor()
    windows = {"fast": [], "floor": []}
    for _ in range(rounds):  # interleaved, so that the machine's drifts in speed reach both alike
        for name, fn in (("fast", run), ("floor", floor)):
            t0 = time.monotonic()
            fn()
            windows[name].append((t0, time.monotonic()))
    symbols = []
    modules = [m for name, m in sorted(sys.modules.items()) if name.startswith("ldpend.") and m is not None]
    for module in modules:
        short = module.__name__.split(".", 1)[1]
        for name in dir(module):
            obj = getattr(module, name)
            for cres in getattr(obj, "overloads", {}).values():
                lib = cres.library
                own = cres.fndesc.llvm_func_name
                shared = getattr(lib, "_shared_module", None) or getattr(lib, "_final_module", None)
                names = [f.name for f in shared.functions if not f.is_declaration] if shared is not None else [own]
                for f in names:
                    try:
                        address = lib.get_pointer_to_function(f)
                    except Exception:  # noqa: BLE001 - a name without code
                        continue
                    if address:
                        symbols.append((int(address), f"{short}.{name}" if f == own else _demangle(f)))
    ta = fast._integrator(fast.heyoka_tolerance(1e-8))
    symbols.append((int(hs.compiled_functions(ta)[0]), "heyoka step"))
    rules = fast._rules(1e-8, 0.5)
    for address, name in zip(fast._simd_functions(rules, 0.5, fast.BATCH),
                             ("panel_rules", "careful_start", "jacobi_pieces")):
        symbols.append((int(address), f"simd {name}"))
    maps = []  # the executable mappings: a symbol's code ends where its mapping ends
    with open("/proc/self/maps") as fh:
        for line in fh:
            fields = line.split()
            if "x" in fields[1]:
                lo, hi = (int(x, 16) for x in fields[0].split("-"))
                maps.append((lo, hi))
    objects = {}  # --lines: the object code numba compiled each of LINE_FUNCTIONS to (what it loaded and runs)
    if os.environ.get("NUMBA_DEBUGINFO") == "1":
        for name in LINE_FUNCTIONS:
            module_name, attr = name.split(".")
            for cres in getattr(sys.modules["ldpend." + module_name], attr).overloads.values():
                path = f"{out}.{name}.o"
                with open(path, "wb") as fh:
                    fh.write(cres.library._get_compiled_object())  # numba's private API (numba 0.68)
                address = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
                objects[name] = (path, cres.fndesc.llvm_func_name, int(address))
    with open(out, "w") as fh:
        json.dump({"windows": windows, "seconds": sum(b - a for a, b in windows["fast"]), "rounds": rounds,
                   "symbols": symbols, "maps": sorted(maps), "objects": objects,
                   "header": B.header("")}, fh)


def _demangle(name):
    """``fast._careful_simd`` style from numba's mangled name (its length-prefixed parts)."""
    parts = []
    rest = name[name.find("_ZN") + 3:] if "_ZN" in name else name
    while rest and rest[0].isdigit():
        m = re.match(r"(\d+)", rest)
        n = int(m.group(1))
        word = rest[len(m.group(1)):len(m.group(1)) + n]
        rest = rest[len(m.group(1)) + n:]
        parts.append(word)
    if name.startswith("cfunc.") or (parts and parts[0] == "cpython"):
        return "wrapper " + ".".join(parts[1:] if parts and parts[0] == "cpython" else parts)
    if parts and parts[0] == "ldpend":
        return ".".join(parts[1:])
    return ".".join(parts) or name[:40]


def attribute(perf_data, info):
    """Samples per symbol (or shared object) in each kind of timed window, ``{"fast": Counter, "floor":
    Counter}``, and the addresses of the fast mode's samples (for :func:`by_line`); one pass over
    ``perf script``."""
    spans = sorted((a, b, kind) for kind, windows in info["windows"].items() for a, b in windows)
    symbols = sorted((a, n) for a, n in info["symbols"])
    starts = [a for a, _ in symbols]
    maps = info["maps"]
    map_starts = [lo for lo, _ in maps]
    script = subprocess.run(["perf", "script", "-i", perf_data, "-F", "time,ip,dso"], capture_output=True,
                            text=True, check=True).stdout
    counts = {kind: collections.Counter() for kind in info["windows"]}
    fast_ips = []
    for line in script.splitlines():
        parts = line.split()
        if len(parts) < 3:
            continue
        try:
            t = float(parts[0].rstrip(":"))
            ip = int(parts[1], 16)
        except ValueError:
            continue
        k = bisect.bisect_right(spans, (t, float("inf"))) - 1
        if k < 0 or t > spans[k][1]:
            continue
        kind = counts[spans[k][2]]
        if spans[k][2] == "fast":
            fast_ips.append(ip)
        dso = line[line.rfind("(") + 1:line.rfind(")")]
        i = bisect.bisect_right(starts, ip) - 1
        m = bisect.bisect_right(map_starts, ip) - 1
        in_map = m >= 0 and ip < maps[m][1] and i >= 0 and starts[i] >= maps[m][0]
        if in_map and ip - starts[i] < SPAN:
            kind[symbols[i][1]] += 1
        elif "perf-" in dso or "JIT" in dso or dso == "[unknown]":
            kind["unattributed JIT code"] += 1
        else:
            base = os.path.basename(dso)
            kind["libsleef" if base.startswith("libsleef") else base] += 1
    return counts, fast_ips


def by_line(ips, info, top):
    """``--lines``: the fast mode's samples (``ips``, their addresses, :func:`attribute`) in each of
    :data:`LINE_FUNCTIONS`, by source line (the innermost, that is the inlined function's own line,
    and the line of the function it was inlined into, outermost), from the DWARF line tables of the
    object code numba compiled with debug info; the ``top`` lines of each, as text."""
    total = len(ips)
    starts = sorted(a for a, _ in info["symbols"])
    out = []
    for name, (path, symbol, address) in info["objects"].items():
        i = bisect.bisect_right(starts, address)  # the next function starts where this one ends
        end = min(starts[i] if i < len(starts) else math.inf, address + SPAN)
        offsets = collections.Counter(ip - address for ip in ips if address <= ip < end)
        # the function's address in the object (numba's code is in one section, .ltext), then each
        # sampled address's inlining chain (one file:line:column per level, innermost first, a blank
        # line after each address) from the object's DWARF line table
        nm = subprocess.run(["nm", path], capture_output=True, text=True, check=True).stdout
        base = next(int(x.split()[0], 16) for x in nm.splitlines() if len(x.split()) == 3 and x.split()[2] == symbol)
        resolved = subprocess.run([_symbolizer(), f"--obj={path}", "-i", "--functions=none"], input="".join(
            f"{base + off:#x}\n" for off in offsets), capture_output=True, text=True, check=True).stdout
        chains = [block.split("\n") for block in resolved.strip("\n").split("\n\n")]
        lines = collections.Counter()
        for off, chain in zip(offsets, chains):
            inner = _short(chain[0])
            outer = _short(chain[-1])
            lines[(inner, outer)] += offsets[off]
        n = sum(offsets.values())
        out.append(f"\n{name}: {n} samples, {100 * n / total:.1f} % of the fast mode's; by source line "
                   f"(innermost; outermost, where LLVM inlined it; line 0: code without a source line)")
        for (inner, outer), v in lines.most_common(top):
            out.append(f"  {100 * v / total:5.1f}%  {inner}" + (f"   (in {outer})" if outer != inner else ""))
    return ("\nby source line (--lines; the kernels compiled with NUMBA_DEBUGINFO=1): numba's debug info names the "
            "file of the compiled function for the lines of the functions numba inlined into it too, so a line "
            "number may be another module's (ldpend._quadrature's, ldpend._heyoka_step's)\n" + "\n".join(out) + "\n")


def _symbolizer():
    """LLVM's ``llvm-symbolizer`` (GNU ``addr2line`` does not read the line tables of numba's ``.ltext``)."""
    for name in ["llvm-symbolizer"] + [f"llvm-symbolizer-{v}" for v in range(20, 10, -1)]:
        if shutil.which(name):
            return name
    sys.exit("profile_fast.py --lines needs llvm-symbolizer (the llvm package) on the PATH")


def _short(location):
    """``ldpend/_quadrature.py:250`` from llvm-symbolizer's ``/abs/path/ldpend/_quadrature.py:250:1``."""
    loc = location.rsplit(":", 1)[0] if location.count(":") >= 2 else location
    i = loc.find("ldpend/")
    return loc[i:] if i >= 0 else loc


def table(counts, floor, info):
    total = sum(counts.values())
    lines = [info["header"].replace("# \n", ""),
             f"# Where the fast mode's time goes: perf record -e cpu-clock, {info['rounds']} rounds of the cost "
             f"part's 28 points (140 trajectories, tau = 700, rtol 1e-8, one thread) after a first run that compiles; "
             f"{info['seconds'] / info['rounds']:.3f} s per round, {total} samples in the timed rounds\n"]
    lines.append(f"{'share':>7}  {'samples':>8}  part")
    seen = set()
    for label, test in GROUPS:
        names = [n for n in counts if test(n)]
        seen.update(names)
        n = sum(counts[k] for k in names)
        lines.append(f"{100 * n / total:6.1f}%  {n:8d}  {label}")
        for k in sorted(names, key=lambda k: -counts[k]):
            if len(names) > 1:
                lines.append(f"{'':19}  {100 * counts[k] / total:5.1f}% {k}")
    rest = collections.Counter({k: v for k, v in counts.items() if k not in seen})
    n = sum(rest.values())
    lines.append(f"{100 * n / total:6.1f}%  {n:8d}  everything else (the largest below)")
    for k, v in rest.most_common(8):
        lines.append(f"{'':19}  {100 * v / total:5.1f}% {k}")
    step = GROUPS[0][1]
    fast_step = sum(v for k, v in counts.items() if step(k))
    floor_total = sum(floor.values())
    # heyoka's propagate_until runs heyoka's own compiled copy of the step, in heyoka's JIT (no
    # symbols here: the unattributed JIT code), the C++ loop around it in libheyoka
    floor_step = sum(v for k, v in floor.items() if step(k) or k == "unattributed JIT code")
    room = 1.5 * floor_total - fast_step
    lines.append(f"\nthe floor (the cost part's heyoka_floor: heyoka's propagate_until of the same 140 states, as many "
                 f"rounds, its pilot included): {floor_total} samples, {100 * floor_step / floor_total:.1f} % of them in "
                 f"heyoka's step (its own copy, in heyoka's JIT code) and SLEEF; heyoka's step in the fast mode against in the floor {fast_step / floor_step:.3f} "
                 f"(the same steps); fast mode / floor by samples {total / floor_total:.2f}")
    lines.append("the floor's samples: " + ", ".join(f"{100 * v / floor_total:.1f} % {k}" for k, v in floor.most_common(6)))
    lines.append(f"fast/floor <= 1.5 leaves {room:.0f} samples for everything beside heyoka's step, which takes "
                 f"{total - fast_step} now: {room / (total - fast_step):.2f} of it")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5, help="timed runs of the 28 points (default 5)")
    parser.add_argument("--write", action="store_true", help="save the table to benchmarks/results/fast_ld_profile.txt")
    parser.add_argument("--lines", type=int, default=0, metavar="N",
                        help="also the N hottest source lines of each of the kernel's compiled functions (compiles "
                             "them with NUMBA_DEBUGINFO=1 in an empty numba cache, a few minutes; needs nm, "
                             "llvm-symbolizer)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.rounds, args.child)
        return
    if shutil.which("perf") is None:
        sys.exit("profile_fast.py needs Linux perf (the linux-tools package) on the PATH")
    with tempfile.TemporaryDirectory() as tmp:
        data, info_file = os.path.join(tmp, "perf.data"), os.path.join(tmp, "info.json")
        env = dict(os.environ)
        if args.lines:  # debug info (line tables) in a cache of its own: the kernels compile again
            env.update(NUMBA_DEBUGINFO="1", NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "2000", "-k", "CLOCK_MONOTONIC", "-o", data,
                        "--", sys.executable, __file__, "--rounds", str(args.rounds), "--child", info_file],
                       check=True, env=env)
        with open(info_file) as fh:
            info = json.load(fh)
        counts, fast_ips = attribute(data, info)
        text = table(counts["fast"], counts["floor"], info)
        if args.lines:
            text += by_line(fast_ips, info, args.lines)
    print(text, end="")
    if args.write:  # (with --lines, a file of its own: the kernels compiled with debug info run slower)
        (RESULTS / ("fast_ld_profile_lines.txt" if args.lines else "fast_ld_profile.txt")).write_text(text)


if __name__ == "__main__":
    main()
