"""The ``ldpend`` command line.

``ldpend indicators``  LD and D, R, C, S for an ensemble of points of Σ(H0), classified by the
                       ensemble's own histogram thresholds, written to CSV as it goes (resumable).
``ldpend info``        critical energies and equilibria of a pendulum.
``ldpend poincare``    Poincaré section crossings of orbits started at given points.
``ldpend sweep``       chaotic fractions over a grid of (α, σ, H0), on Dask, into a resumable store.
``ldpend sali``        SALI classification of points of Σ(H0) (the classical check of the LD indicators).
``ldpend plot``        Figure 5 (the maximum chaotic fraction over (α, σ)) or the fraction against energy
                       per σ, drawn from a sweep store.

Run ``ldpend COMMAND --help`` for the options of each.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from . import _validate
from .threshold import SINGLE_PEAK_DELTA, SINGLE_PEAK_RULES

__all__ = ["main"]

_RESULT_COLUMNS = ["theta1", "p1", "LD", "D", "R", "C", "S", "n_dirs", "energy_drift", "status", "nfev"]



class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Show defaults, except where there is none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default not in (None, False, argparse.SUPPRESS) and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


def _float(name):
    def parse(text):
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
    return parse


def _add_model(p):
    p.add_argument("--alpha", type=_float("alpha"), required=True, help="length ratio α = l1/l2 > 0")
    p.add_argument("--sigma", type=_float("sigma"), required=True, help="mass ratio σ = m1/m2 > 0")


def _add_points(p):
    """--energy and the points of the section: --n with --seed, or --points FILE."""
    p.add_argument("--energy", type=_float("energy"), required=True, help="energy H0 of the section (> H1)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--n", type=int, help="number of random points, uniform over Σ(H0) with θ1 in [0, π]")
    src.add_argument("--points", type=Path, help="CSV file with columns theta1, p1")
    p.add_argument("--seed", type=int, default=None, help="seed of the random points (required with --n)")


def _parser():
    parser = argparse.ArgumentParser(
        prog="ldpend",
        description="Chaos and regularity in the double pendulum with Lagrangian descriptors "
                    "(Jiménez López & García-Garrido, arXiv:2403.07000).",
        epilog="Example: ldpend indicators --alpha 1 --sigma 1 --energy 20 --n 200 --seed 1 --out h20.csv",
        formatter_class=_Formatter,
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"ldpend {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    ind = sub.add_parser(
        "indicators", formatter_class=_Formatter,
        help="LD and chaos indicators D, R, C, S for points of the Poincaré section",
        description="Compute the forward LD and the indicators D, R, C, S (paper, eq. chaos_inds) for "
                    "points of the section Σ(H0) (θ2 = 0, θ2' > 0), classify each point by each "
                    "indicator with the ensemble's own histogram threshold, and write one CSV row per "
                    "point: theta1, p1, LD, D, R, C, S, chaotic_D, chaotic_R, chaotic_C, chaotic_S, "
                    "n_dirs, energy_drift, status, nfev. Rows are appended to OUT.partial.csv as they are "
                    "computed; rerunning the same command resumes from there. A summary of the chaotic "
                    "fraction per indicator is printed at the end.",
    )
    _add_model(ind)
    _add_points(ind)
    ind.add_argument("--tau", type=_float("tau"), default=700.0, help="integration time τ")
    ind.add_argument("--rtol", type=_float("rtol"), default=1e-8,
                     help="relative tolerance of DOP853 (paper mode); in the fast mode min(rtol, atol) is "
                          "the target for the LD's relative error")
    ind.add_argument("--atol", type=_float("atol"), default=None, help="absolute tolerance (default: = rtol)")
    ind.add_argument("--spacing", type=_float("spacing"), default=1e-4, help="neighbour distance σ_i, at most 1e-2 (neighbours near the point)")
    ind.add_argument("--p", type=_float("p"), default=0.5, help="exponent of the LD p-norm, 0 < p <= 1")
    ind.add_argument("--mode", choices=["fast", "paper"], default="fast",
                     help="LD computation: fast (Taylor integration of the flow, cusp-aware quadrature; "
                          "ldpend.fast) or paper (LD as a 5th equation under DOP853's error control)")
    ind.add_argument("--angles", choices=["wrapped", "raw"], default="wrapped",
                     help="error scale of the angles in paper mode (wrapped: |θ| capped at π; raw: as SciPy)")
    ind.add_argument("--single-peak", choices=list(SINGLE_PEAK_RULES), default="whole",
                     help="how a one-peaked histogram is judged: whole (the level is all chaotic or all regular "
                          "by the peak's centre) or split (each point by its own value)")
    ind.add_argument("--delta", type=_float("delta"), default=SINGLE_PEAK_DELTA,
                     help="critical relative LD difference between neighbours of a one-peaked histogram "
                          "(ldpend.threshold)")
    ind.add_argument("--chunk", type=int, default=None, help="points per batch written to the partial file")
    ind.add_argument("--out", type=Path, required=True, help="output CSV file")
    ind.add_argument("--force", action="store_true", help="replace --out if it exists")
    ind.add_argument("--no-progress", action="store_true", help="do not show the progress bar")

    info = sub.add_parser("info", formatter_class=_Formatter, help="critical energies and equilibria",
                          description="Print β, μ, the critical energies H1..H4 and the equilibria with "
                                      "their Jacobian eigenvalues and stability types (paper, section 2).")
    _add_model(info)

    ps = sub.add_parser("poincare", formatter_class=_Formatter, help="Poincaré section crossings of orbits",
                        description="Integrate orbits started at points of Σ(H0) and write every crossing of "
                                    "θ2 = 0 mod 2π with θ2' > 0 (located accurately) as CSV rows "
                                    "orbit, t, theta1, p1, p2, energy_error.")
    _add_model(ps)
    ps.add_argument("--energy", type=_float("energy"), required=True, help="energy H0 (> H1)")
    ps.add_argument("--points", type=Path, required=True, help="CSV file with columns theta1, p1")
    ps.add_argument("--t-max", type=_float("t-max"), default=1000.0, help="integration time per orbit")
    ps.add_argument("--rtol", type=_float("rtol"), default=1e-10, help="relative (= absolute) tolerance")
    ps.add_argument("--out", type=Path, required=True, help="output CSV file")
    ps.add_argument("--force", action="store_true", help="replace --out if it exists")

    sa = sub.add_parser(
        "sali", formatter_class=_Formatter, help="SALI classification of points of the Poincaré section",
        description="Integrate each orbit with two deviation vectors (variational equations, the paper's "
                    "Jacobian) and classify it as chaotic when SALI falls below --threshold before --t-final "
                    "(ldpend.sali). Writes one CSV row per point: theta1, p1, SALI (smallest value), SALI_last, "
                    "t_cross, chaotic, mlce (maximal Lyapunov exponent estimate), status, nfev; rows are "
                    "appended to OUT.partial.csv as they are computed, and a rerun resumes from there.",
    )
    _add_model(sa)
    _add_points(sa)
    sa.add_argument("--t-final", type=_float("t-final"), default=5000.0, help="longest integration time")
    sa.add_argument("--threshold", type=_float("threshold"), default=1e-8, help="SALI below this is chaotic")
    sa.add_argument("--renorm-interval", type=_float("renorm-interval"), default=1.0,
                    help="time between renormalisations of the deviation vectors")
    sa.add_argument("--rtol", type=_float("rtol"), default=1e-9, help="relative tolerance")
    sa.add_argument("--atol", type=_float("atol"), default=None, help="absolute tolerance (default: = rtol)")
    sa.add_argument("--chunk", type=int, default=None, help="points per batch written to the partial file")
    sa.add_argument("--out", type=Path, required=True, help="output CSV file")
    sa.add_argument("--force", action="store_true", help="replace --out if it exists")
    sa.add_argument("--no-progress", action="store_true", help="do not show the progress bar")

    sw = sub.add_parser(
        "sweep", formatter_class=_Formatter, help="chaotic fractions over a grid of (α, σ, H0)",
        description="Compute LD indicators for n points per energy level over a grid of (α, σ, H0) and, per "
                    "level, each indicator's histogram threshold, modality and chaotic fraction. Tasks (a chunk "
                    "of points of one level) run on Dask: a local cluster with one worker per core, or the "
                    "cluster at --scheduler. Every finished task is written atomically to the store; rerunning "
                    "the same command computes only what is missing. One sweep writes a store at a time (a "
                    "second is refused, naming the first); files that fail their checks are recomputed. Energies default to the paper's 170 levels "
                    "per pair (40 in [H1, H4), 130 above H4; see ldpend.sweep).",
        epilog="Examples:\n  ldpend sweep --store data/demo --alpha 1 --sigma 1 8 --profile test\n"
               "  ldpend sweep --store data/full --preset paper --profile full --scheduler tcp://head:8786\n"
               "  ldpend sweep --store data/demo --status\n"
               "  ldpend sweep --store data/demo --reclassify",
    )
    sw.add_argument("--store", type=Path, required=True, help="the store directory")
    sw.add_argument("--status", action="store_true", help="report what is done and what remains, then exit")
    sw.add_argument("--reclassify", action="store_true",
                    help="rewrite every finished level's summary from its stored points with this ldpend's "
                         "threshold rule (the points are not touched), then exit")
    sw.add_argument("--preset", choices=["paper"], default=None,
                    help="the paper's grid: α, σ in 2^-4..2^4 (81 pairs) with its energies")
    sw.add_argument("--alpha", type=_float("alpha"), nargs="+", default=None, help="length ratios α")
    sw.add_argument("--sigma", type=_float("sigma"), nargs="+", default=None, help="mass ratios σ")
    sw.add_argument("--energies", type=_float("energies"), nargs="+", default=None,
                    help="energy levels for every pair (default: the paper's levels of each pair)")
    sw.add_argument("--n-below", type=int, default=40, help="paper levels in [H1, H4)")
    sw.add_argument("--n-above", type=int, default=130, help="paper levels above H4, unit steps")
    sw.add_argument("--profile", choices=["test", "book", "full"], default=None,
                    help="ensemble sizes (default: $LDPEND_PROFILE or book)")
    sw.add_argument("--n-points", type=int, default=None, help="points per level (default: the profile's)")
    sw.add_argument("--chunk-size", type=int, default=None, help="points per task (default: the profile's)")
    sw.add_argument("--seed", type=int, default=0, help="sweep seed (task seeds derive from it)")
    sw.add_argument("--tau", type=_float("tau"), default=700.0, help="integration time τ")
    sw.add_argument("--rtol", type=_float("rtol"), default=1e-8,
                    help="relative tolerance (of DOP853; in the fast mode, with atol, the LD's error target)")
    sw.add_argument("--atol", type=_float("atol"), default=None, help="absolute tolerance (default: = rtol)")
    sw.add_argument("--spacing", type=_float("spacing"), default=1e-4, help="neighbour distance σ_i, at most 1e-2")
    sw.add_argument("--p", type=_float("p"), default=0.5, help="LD exponent")
    sw.add_argument("--mode", choices=["fast", "paper"], default="fast",
                    help="LD computation mode (fast: Taylor flow and cusp-aware quadrature; paper: the paper's DOP853)")
    sw.add_argument("--angles", choices=["wrapped", "raw"], default="wrapped", help="error scale of the angles")
    sw.add_argument("--sali-t-final", type=_float("sali-t-final"), default=None,
                    help="also classify every point by SALI to this time (ldpend.sali; columns SALI, chaotic_SALI "
                         "and the level's fraction_SALI), the classical reference for the LD indicators")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:port)")
    sw.add_argument("--connect-timeout", type=_float("connect-timeout"), default=10.0,
                    help="seconds to wait for --scheduler to answer, before the store is touched")
    sw.add_argument("--worker-timeout", type=_float("worker-timeout"), default=120.0,
                    help="seconds without any worker after which the run stops (the store resumes)")
    sw.add_argument("--mix-code", action="store_true",
                    help="add rows computed by this ldpend code to a store holding rows of another code version")
    sw.add_argument("--workers", type=int, default=None, help="workers of the local cluster (default: cores)")
    sw.add_argument("--serial", action="store_true", help="run the tasks in this process, without Dask")
    sw.add_argument("--no-progress", action="store_true", help="do not show the progress bar")

    pl = sub.add_parser(
        "plot", formatter_class=_Formatter, help="draw Figure 5 or the fraction-energy curves from a sweep store",
        description="Draw a figure from the level summaries of a sweep store (ldpend sweep), using the "
                    "(α, σ) pairs whose levels are all stored. 'map': the paper's Figure 5, the maximum "
                    "chaotic fraction over the stored energies of each pair (by default over the levels whose "
                    "histogram of the indicator has two peaks: a single-peaked level is decided whole by the "
                    "single-peak rule). 'curves': the chaotic fraction against energy for one α and every "
                    "stored σ (energy axis split at H4). The figure's table is printed, and written with --table.",
        epilog="Examples:\n  ldpend plot map --store data/fig5_n100 --out fig5.png --table fig5.csv\n"
               "  ldpend plot map --store data/fig5_n100 --indicator D S --out fig5_DS.png\n"
               "  ldpend plot curves --store data/alpha1_n100 --alpha 1 --out curves.png",
    )
    pl.add_argument("figure", choices=["map", "curves"], help="which figure")
    pl.add_argument("--store", type=Path, required=True, help="the store directory")
    pl.add_argument("--out", type=Path, required=True, help="image file (PNG, PDF or SVG, by its suffix)")
    pl.add_argument("--indicator", choices=["D", "R", "C", "S"], nargs="+", default=["S"],
                    help="chaos indicator; map: several draw one panel each, side by side (e.g. D S)")
    pl.add_argument("--alpha", type=_float("alpha"), default=1.0, help="length ratio of the curves")
    pl.add_argument("--all-levels", action="store_true",
                    help="map: take the maximum over every level, single-peaked ones included")
    pl.add_argument("--table", type=Path, default=None, help="also write the figure's table to this CSV file")
    pl.add_argument("--dpi", type=int, default=150, help="resolution of raster images")
    return parser


def _read_points(path: Path):
    if not path.is_file():
        raise ValueError(f"--points: no such file {str(path)!r}")
    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise ValueError(f"--points: {str(path)!r} is empty (needs a header theta1,p1 and one row per point)") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"--points: {str(path)!r} is not a CSV file ({exc})") from None
    missing = {"theta1", "p1"} - set(df.columns)
    if missing:
        raise ValueError(f"--points: {str(path)!r} lacks column(s) {sorted(missing)} (needs theta1, p1)")
    if len(df) == 0:
        raise ValueError(f"--points: {str(path)!r} holds no rows")
    out = []
    for col in ("theta1", "p1"):
        values = pd.to_numeric(df[col], errors="coerce")
        bad = np.flatnonzero(values.isna().to_numpy())
        if bad.size:
            raise ValueError(f"--points: {str(path)!r}, column {col}: row {bad[0] + 1} is {df[col].iloc[bad[0]]!r}, "
                             "not a number")
        out.append(values.to_numpy(float))
    return out[0], out[1]


def _check_out(path: Path, force: bool, resumable: Path | None = None, name: str = "--out"):
    """Refuse, before any computation, an output path that cannot or should not be written.

    An existing file is replaced only with ``--force``, or when ``resumable`` (the run's partial
    file) exists: then the command resumes the same run.
    """
    if path.is_dir():
        raise ValueError(f"{name} {str(path)!r} is a directory; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{name}: directory {str(parent)!r} does not exist; create it or give another path")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ValueError(f"{name} {str(path)!r} is not writable; give a writable path")
    if path.exists() and not force and not (resumable is not None and resumable.exists()):
        raise ValueError(f"{name} {str(path)!r} exists; pass --force to replace it, or give another path")


def _atomic_write_csv(df: pd.DataFrame, path: Path):
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        df.to_csv(tmp, index=False)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _section_points(args, pend, energy):
    """The points of --n/--seed or --points, all checked to lie on the section before any work."""
    import ldpend as L

    if args.n is not None:
        if args.seed is None:
            raise ValueError("--seed is required with --n (so that the points can be reproduced)")
        pts = L.sample_section(pend, energy, args.n, args.seed)
        return pts[:, 0], pts[:, 1]
    theta1, p1 = _read_points(args.points)
    L.section_state(pend, energy, theta1, p1)
    return theta1, p1


def _run_resumable(out: Path, settings: dict, theta1, p1, columns, int_columns, compute, chunk, progress, desc):
    """Compute rows chunk by chunk, appending each to OUT.partial.csv; resume from it; return all rows.

    ``compute(theta1, p1)`` returns a DataFrame with ``columns``.  The partial file carries a marker
    column so that a row torn by a crash is dropped; its settings live in OUT.partial.json, and a
    partial file written with other settings or for other points is refused, never mixed in.
    """
    from tqdm import tqdm

    partial = out.with_name(out.name + ".partial.csv")
    meta = out.with_name(out.name + ".partial.json")
    all_columns = list(columns) + ["complete"]

    def typed(df):
        df = df.copy()
        for col in list(int_columns) + ["complete"]:
            df[col] = df[col].astype(np.int64)
        return df

    done = pd.DataFrame(columns=all_columns)
    if partial.exists():
        old = json.loads(meta.read_text()) if meta.exists() else None
        if old != settings:
            raise ValueError(f"{str(partial)!r} was written with other settings ({old}); remove it or use another --out")
        try:
            done = pd.read_csv(partial)
        except (pd.errors.EmptyDataError, pd.errors.ParserError):
            done = pd.DataFrame(columns=all_columns)
        if list(done.columns) != all_columns:
            raise ValueError(f"{str(partial)!r} is not an ldpend partial file; remove it or use another --out")
        done = typed(done[done["complete"] == 1])
        k = len(done)
        if k > theta1.size or not (np.allclose(done["theta1"], theta1[:k], rtol=0, atol=1e-12)
                                   and np.allclose(done["p1"], p1[:k], rtol=0, atol=1e-12)):
            raise ValueError(f"{str(partial)!r} does not match the requested points; remove it or use another --out")
        _atomic_write_csv(done, partial)
        if k:
            print(f"resuming: {k} of {theta1.size} points already in {partial}", file=sys.stderr)
    else:
        meta.write_text(json.dumps(settings))
        _atomic_write_csv(done, partial)
    start = len(done)
    bar = tqdm(total=theta1.size, initial=start, desc=desc, unit="pt", disable=not progress, file=sys.stderr)
    for i in range(start, theta1.size, chunk):
        sl = slice(i, min(theta1.size, i + chunk))
        df = compute(theta1[sl], p1[sl])[list(columns)].assign(complete=1)
        with open(partial, "a") as fh:
            df.to_csv(fh, header=False, index=False, float_format="%.17g")
            fh.flush()
            os.fsync(fh.fileno())
        bar.update(len(df))
    bar.close()
    table = typed(pd.read_csv(partial))[list(columns)]
    return table, (partial, meta)


def _default_chunk(args, per_thread):
    import numba

    if args.chunk is not None:
        return _validate.positive_int("chunk", args.chunk)
    return max(8, per_thread * numba.get_num_threads())


def _cmd_indicators(args):
    import ldpend as L

    pend = L.DoublePendulum(args.alpha, args.sigma)
    energy = pend.check_energy(args.energy)
    atol = args.rtol if args.atol is None else args.atol
    # check every setting before anything is computed or written
    _validate.positive_scalar("tau", args.tau)
    _validate.positive_scalar("delta", args.delta)
    _validate.tolerance("rtol", args.rtol)
    _validate.tolerance("atol", atol)
    _validate.spacing(args.spacing)
    _validate.ld_exponent(args.p)
    chunk = _default_chunk(args, 16)
    _check_out(args.out, args.force, args.out.with_name(args.out.name + ".partial.csv"))
    theta1, p1 = _section_points(args, pend, energy)
    settings = {"command": "indicators", "alpha": pend.alpha, "sigma": pend.sigma, "energy": energy,
                "tau": args.tau, "rtol": args.rtol, "atol": atol, "spacing": args.spacing, "p": args.p,
                "angles": args.angles, "mode": args.mode, "n_points": int(theta1.size), "ldpend": L.__version__}

    def compute(t, p):
        return L.chaos_indicators(pend, energy, t, p, tau=args.tau, spacing=args.spacing, rtol=args.rtol,
                                  atol=atol, p=args.p, angles=args.angles, mode=args.mode)

    table, partial_files = _run_resumable(args.out, settings, theta1, p1, _RESULT_COLUMNS,
                                          ["n_dirs", "status", "nfev"], compute, chunk, not args.no_progress,
                                          f"H0={energy:g}")
    table.attrs.update(settings)
    res = L.classify(table, spacing=args.spacing, delta=args.delta, single_peak=args.single_peak)
    cols = ["theta1", "p1", "LD", "D", "R", "C", "S"] + [f"chaotic_{x}" for x in L.INDICATORS] + \
           ["n_dirs", "energy_drift", "status", "nfev"]
    _atomic_write_csv(res.table[cols], args.out)
    for f in partial_files:
        f.unlink()
    n_failed = int((table["status"] != 0).sum())
    print(f"wrote {len(table)} points to {args.out}"
          + (f" ({n_failed} failed integrations, unclassified)" if n_failed else ""))
    summary = res.summary()
    print(f"chaotic fraction at alpha={pend.alpha:g}, sigma={pend.sigma:g}, H0={energy:g} "
          f"(tau={args.tau:g}, rtol={args.rtol:g}, spacing={args.spacing:g}):")
    for name, row in summary.iterrows():
        how = {2: "two peaks", 1: f"one peak, {row['single_peak']}", 0: "nothing to classify"}[int(row["modality"])]
        print(f"  {name}: {row['chaotic_fraction']:.4f}   threshold log10 = {row['log10_threshold']:.3f} ({how})")
    return 0


_SALI_COLUMNS = ["theta1", "p1", "SALI", "SALI_last", "t_cross", "chaotic", "mlce", "status", "nfev"]


def _cmd_sali(args):
    import ldpend as L
    from ldpend.sali import _check, sali

    pend = L.DoublePendulum(args.alpha, args.sigma)
    energy = pend.check_energy(args.energy)
    atol = args.rtol if args.atol is None else args.atol
    _check(args.t_final, args.threshold, args.renorm_interval, args.rtol, atol, 1)  # before anything is written
    chunk = _default_chunk(args, 4)
    _check_out(args.out, args.force, args.out.with_name(args.out.name + ".partial.csv"))
    theta1, p1 = _section_points(args, pend, energy)
    settings = {"command": "sali", "alpha": pend.alpha, "sigma": pend.sigma, "energy": energy,
                "t_final": args.t_final, "threshold": args.threshold, "renorm_interval": args.renorm_interval,
                "rtol": args.rtol, "atol": atol, "n_points": int(theta1.size), "ldpend": L.__version__}

    def compute(t, p):
        df = sali(pend, energy, t, p, t_final=args.t_final, threshold=args.threshold,
                  renorm_interval=args.renorm_interval, rtol=args.rtol, atol=atol)
        df["chaotic"] = df["chaotic"].astype(object).where(df["chaotic"].notna(), "")
        return df

    table, partial_files = _run_resumable(args.out, settings, theta1, p1, _SALI_COLUMNS, ["status", "nfev"],
                                          compute, chunk, not args.no_progress, f"SALI H0={energy:g}")
    _atomic_write_csv(table, args.out)
    for f in partial_files:
        f.unlink()
    known = table["status"] == 0
    frac = float(table.loc[known, "chaotic"].astype(str).eq("True").mean()) if known.any() else math.nan
    print(f"wrote {len(table)} orbits to {args.out}; chaotic fraction by SALI < {args.threshold:g} before "
          f"t = {args.t_final:g}: {frac:.4f}" + ("" if known.all() else f" ({int((~known).sum())} failed)"))
    return 0


def _cmd_info(args):
    import ldpend as L

    pend = L.DoublePendulum(args.alpha, args.sigma)
    print(f"alpha = {pend.alpha:g}, sigma = {pend.sigma:g}, beta = {pend.beta:g}, mu = {pend.mu:g}")
    for eq in pend.equilibria():
        eig = ", ".join(f"{z.real:+.4g}{z.imag:+.4g}j" for z in eq.eigenvalues)
        print(f"  {eq.name}  (theta1, theta2) = ({eq.state[0]:.4f}, {eq.state[1]:.4f})  "
              f"H = {eq.energy:+.6g}  {eq.stability}  eigenvalues {eig}")
    order = "H1 < H2 < H3 < H4" if pend.alpha * (1 + pend.sigma) > 1 else (
        "H1 < H3 < H2 < H4" if pend.alpha * (1 + pend.sigma) < 1 else "H1 < H2 = H3 < H4")
    print(f"  alpha (1 + sigma) = {pend.alpha * (1 + pend.sigma):g}: {order}")
    return 0


def _cmd_poincare(args):
    import ldpend as L

    pend = L.DoublePendulum(args.alpha, args.sigma)
    _check_out(args.out, args.force)
    theta1, p1 = _read_points(args.points)
    df = L.poincare_section(pend, args.energy, theta1, p1, args.t_max, rtol=args.rtol, atol=args.rtol)
    _atomic_write_csv(df, args.out)
    print(f"wrote {len(df)} crossings of {theta1.size} orbits to {args.out}")
    return 0


def _cmd_plot(args):
    import matplotlib

    matplotlib.use("Agg")
    from ldpend import figures
    from ldpend import sweep as S

    _validate.positive_int("dpi", args.dpi)
    if args.out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ValueError(f"--out must end in .png, .pdf or .svg, got {str(args.out)!r}")
    if args.out.is_dir():
        raise ValueError(f"--out {str(args.out)!r} is a directory; give a file name")
    if args.table is not None and args.table.is_dir():
        raise ValueError(f"--table {str(args.table)!r} is a directory; give a file name")
    levels, status = S.read_complete_levels(args.store)
    done = levels[["alpha", "sigma"]].drop_duplicates()
    if done.empty:
        raise ValueError(f"no (alpha, sigma) pair of {str(args.store)!r} has all its levels stored yet "
                         f"(see ldpend sweep --store {args.store} --status)")
    print(f"{len(done)} of {len(status)} pairs of {args.store} complete ({len(levels)} levels); "
          f"incomplete pairs are left out")
    indicators = list(dict.fromkeys(args.indicator))
    if args.figure == "map":
        two_peaked_only = not args.all_levels
        if len(indicators) == 1:
            fig, table = figures.max_chaos_map(levels, indicator=indicators[0], two_peaked_only=two_peaked_only)
        else:
            fig, table = figures.max_chaos_maps(levels, indicators, two_peaked_only=two_peaked_only)
        for x in indicators:
            if table.empty or ("indicator" in table and not (table["indicator"] == x).any()):
                raise ValueError(f"no level of the complete pairs has a two-peaked {x} histogram; use --all-levels")
    else:
        if len(indicators) != 1:
            raise ValueError(f"curves draws one indicator; got --indicator {' '.join(indicators)}")
        _validate.positive_scalar("alpha", args.alpha)
        if not np.any(levels["alpha"] == args.alpha):
            raise ValueError(f"no complete pair with alpha = {args.alpha:g} in {str(args.store)!r} "
                             f"(complete: alpha in {sorted(done.alpha.unique().tolist())})")
        fig, table = figures.fraction_curves_by_sigma(levels, alpha=args.alpha, indicator=indicators[0])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=args.dpi, bbox_inches="tight")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    if args.table is not None:
        _atomic_write_csv(table, args.table)
        print(f"wrote {args.table}")
    print(f"wrote {args.out}")
    return 0


def _cmd_sweep(args):
    from ldpend import sweep as S

    if args.status:
        status = S.sweep_status(args.store)
        store = S.Store.open(args.store, None, create=False)
        print(f"store {args.store}: settings {store.settings.as_dict()}")
        codes = store.codes()
        print("rows computed by: " + ("; ".join(codes) if codes else
                                      "(not recorded: a store of an older format)" if store.format < 2 else "(none yet)"))
        if status.empty:
            print("no levels requested yet")
        else:
            print(status.to_string(index=False))
            done, total = int(status["chunks_done"].sum()), int(status["chunks"].sum())
            print(f"{done} of {total} tasks done, {int(status['levels_done'].sum())} of "
                  f"{int(status['levels'].sum())} levels summarised")
        return 0
    if args.reclassify:
        with S.Store.open(args.store, None, create=False, write=True) as store:
            n = store.reclassify(progress=not args.no_progress)
        print(f"reclassified {n} levels of {args.store} (single peaks: {S.SINGLE_PEAK}, "
              f"delta = {S.SINGLE_PEAK_DELTA:g})")
        return 0
    if args.preset == "paper":
        alphas = args.alpha or list(S.PAPER_ALPHAS)
        sigmas = args.sigma or list(S.PAPER_SIGMAS)
    else:
        if not args.alpha or not args.sigma:
            raise ValueError("give --alpha and --sigma (one or more values each), or --preset paper")
        alphas, sigmas = args.alpha, args.sigma
    if args.workers is not None:
        _validate.positive_int("workers", args.workers)
    settings = S.SweepSettings.from_profile(
        args.profile, tau=args.tau, rtol=args.rtol, atol=args.rtol if args.atol is None else args.atol,
        spacing=args.spacing, p=args.p, angles=args.angles, mode=args.mode, n_points=args.n_points, chunk_size=args.chunk_size,
        seed=args.seed, sali_t_final=args.sali_t_final)
    levels = S.make_grid(alphas, sigmas, args.energies, n_below=args.n_below, n_above=args.n_above)
    if args.scheduler is not None:  # a lost scheduler is reported in one line below, not by Dask's reconnect log
        import logging

        import distributed  # noqa: F401  (configures its loggers on import; quieted after)

        for name in ("distributed", "distributed.client", "asyncio"):  # asyncio: futures Dask abandons
            logging.getLogger(name).setLevel(logging.CRITICAL)
    summary = S.run_sweep(args.store, levels, settings, executor="serial" if args.serial else "dask",
                          scheduler=args.scheduler, n_workers=args.workers, progress=not args.no_progress,
                          mix_code=args.mix_code, connect_timeout=args.connect_timeout,
                          worker_timeout=args.worker_timeout)
    mine = summary.merge(pd.DataFrame([{"alpha": lv.alpha, "sigma": lv.sigma, "energy": lv.energy} for lv in levels]))
    print(f"{len(mine)} levels in {args.store} ({settings.n_points} points each, tau={settings.tau:g}, "
          f"rtol={settings.rtol:g}, mode={settings.mode})")
    per_pair = mine.groupby(["alpha", "sigma"]).agg(levels=("energy", "size"), max_fraction_S=("fraction_S", "max"),
                                                    mean_fraction_S=("fraction_S", "mean"),
                                                    core_seconds=("seconds", "sum"))
    print(per_pair.to_string())
    secs = mine["seconds"].sum()
    print(f"cost: {secs:.1f} core-seconds, {secs / max(1, len(mine)):.2f} per level, "
          f"{secs / max(1, len(mine) * settings.n_points) * 1e3:.1f} ms per point")
    return 0


def main(argv=None) -> int:
    """Entry point of the ``ldpend`` command."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    handler = {"indicators": _cmd_indicators, "info": _cmd_info, "poincare": _cmd_poincare,
               "sweep": _cmd_sweep, "sali": _cmd_sali, "plot": _cmd_plot}[args.command]
    from .sweep import ClusterError

    try:
        return handler(args)
    except ValueError as exc:
        print(f"ldpend {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"ldpend {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # disk full, read-only file system, permissions, during a run
        where = f" {exc.filename!r}" if exc.filename else ""
        again = ("; every finished task is in the store: fix it and rerun the same command to resume"
                 if args.command == "sweep" else
                 "; the rows computed so far are in the partial file: fix it and rerun to resume"
                 if args.command in ("indicators", "sali") else "")
        print(f"ldpend {args.command}: error: cannot write{where}: {exc.strerror or exc}{again}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
