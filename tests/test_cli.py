"""The command line: help, errors that name the parameter, output, and resume after a kill."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import ldpend as L
from ldpend.cli import main

EXE = [sys.executable, "-m", "ldpend.cli"]
COMMON = ["--alpha", "1", "--sigma", "1", "--energy", "20"]


def test_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "indicators" in out and "arXiv:2403.07000" in out
    for cmd in ("indicators", "info", "poincare"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = capsys.readouterr().out
        assert "--alpha" in out and "--sigma" in out
    with pytest.raises(SystemExit):
        main(["plot", "--help"])
    assert "Figure 5" in capsys.readouterr().out
    assert main([]) == 0


def test_info(capsys):
    assert main(["info", "--alpha", "1", "--sigma", "1"]) == 0
    out = capsys.readouterr().out
    assert "saddle×saddle" in out and "H = -3" in out


@pytest.mark.parametrize("argv,needle", [
    (["info", "--alpha", "-1", "--sigma", "1"], "alpha must be > 0"),
    (["info", "--alpha", "1", "--sigma", "0"], "sigma must be > 0"),
    (["indicators", "--alpha", "1", "--sigma", "1", "--energy", "-4", "--n", "5", "--seed", "1", "--out", "x.csv"],
     "not above the minimum of the potential H1"),
    (["indicators", *COMMON, "--n", "5", "--out", "x.csv"], "--seed is required"),
    (["indicators", *COMMON, "--n", "0", "--seed", "1", "--out", "x.csv"], "n must be an integer >= 1"),
    (["indicators", *COMMON, "--n", "5", "--seed", "1", "--tau", "-1", "--out", "x.csv"], "tau must be > 0"),
    (["indicators", *COMMON, "--points", "missing.csv", "--out", "x.csv"], "no such file"),
    (["indicators", *COMMON, "--n", "5", "--seed", "1", "--delta=-1e-3", "--out", "x.csv"], "delta must be > 0"),
    (["sali", *COMMON, "--n", "3", "--seed", "1", "--threshold", "5", "--out", "x.csv"], "threshold must be < 1"),
    (["sali", *COMMON, "--n", "3", "--seed", "1", "--t-final", "0", "--out", "x.csv"], "t_final must be > 0"),
])
def test_bad_input_is_a_clear_error(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.glob("x.csv*"))  # nothing written


def test_points_file_errors(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("theta,p\n0.1,0.2\n")
    assert main(["indicators", *COMMON, "--points", str(bad), "--out", str(tmp_path / "o.csv")]) == 2
    assert "lacks column" in capsys.readouterr().err
    off = tmp_path / "off.csv"
    off.write_text("theta1,p1\n0.1,0.2\n0.1,100\n")
    assert main(["indicators", *COMMON, "--points", str(off), "--out", str(tmp_path / "o.csv")]) == 2
    assert "off the section" in capsys.readouterr().err


def _run_args(out, extra=()):
    return ["indicators", *COMMON, "--n", "12", "--seed", "3", "--tau", "60", "--chunk", "2", "--no-progress",
            "--out", str(out), *extra]


def test_indicators_output_and_resume_after_sigkill(tmp_path):
    ref = tmp_path / "ref.csv"
    assert main(_run_args(ref)) == 0
    table = pd.read_csv(ref)
    assert list(table.columns[:11]) == ["theta1", "p1", "LD", "D", "R", "C", "S",
                                        "chaotic_D", "chaotic_R", "chaotic_C", "chaotic_S"]
    assert len(table) == 12 and (table["status"] == 0).all()

    out = tmp_path / "run.csv"
    partial = tmp_path / "run.csv.partial.csv"
    proc = subprocess.Popen(EXE + _run_args(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        if partial.exists() and len(partial.read_text().splitlines()) >= 3:  # header + 2 rows
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert partial.exists() and not out.exists()
    with open(partial, "a") as fh:  # a row torn mid-write by the crash
        fh.write("0.123,4.5,67")
    assert main(_run_args(out)) == 0
    assert not partial.exists()
    pd.testing.assert_frame_equal(pd.read_csv(out), table)


def test_resume_refuses_other_settings(tmp_path, capsys):
    out = tmp_path / "run.csv"
    partial = tmp_path / "run.csv.partial.csv"
    meta = tmp_path / "run.csv.partial.json"
    partial.write_text("theta1\n")
    meta.write_text('{"alpha": 2.0}')
    assert main(_run_args(out)) == 2
    assert "other settings" in capsys.readouterr().err
    assert partial.read_text() == "theta1\n"  # nothing lost or overwritten


def test_poincare_command(tmp_path):
    pts = tmp_path / "pts.csv"
    pts.write_text("theta1,p1\n0.12,0.55\n")
    out = tmp_path / "ps.csv"
    assert main(["poincare", *COMMON, "--points", str(pts), "--t-max", "50", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert len(df) > 10 and df["energy_error"].abs().max() < 1e-7


def test_sali_command_and_resume(tmp_path):
    out = tmp_path / "sali.csv"
    args = ["sali", *COMMON, "--n", "4", "--seed", "2", "--t-final", "300", "--chunk", "2", "--no-progress",
            "--out", str(out)]
    assert main(args) == 0
    table = pd.read_csv(out)
    assert list(table.columns) == ["theta1", "p1", "SALI", "SALI_last", "t_cross", "chaotic", "mlce", "status", "nfev"]
    assert len(table) == 4 and (table["status"] == 0).all()
    # a partial file with its first chunk done is picked up and completed identically
    partial = tmp_path / "sali.csv.partial.csv"
    first = table.iloc[:2].assign(complete=1)
    first.to_csv(partial, index=False, float_format="%.17g")
    import json

    from ldpend import __version__
    settings = {"command": "sali", "alpha": 1.0, "sigma": 1.0, "energy": 20.0, "t_final": 300.0, "threshold": 1e-8,
                "renorm_interval": 1.0, "rtol": 1e-9, "atol": 1e-9, "n_points": 4, "ldpend": __version__}
    (tmp_path / "sali.csv.partial.json").write_text(json.dumps(settings))
    out.unlink()
    assert main(args) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out), table)


def test_indicators_single_peak_options_reach_the_classification(tmp_path, capsys):
    """--delta and --single-peak change only how a lone peak is judged: the values are the same."""
    base, other = tmp_path / "base.csv", tmp_path / "other.csv"
    assert main(_run_args(base)) == 0
    assert main(_run_args(other, ["--delta", "1e6", "--single-peak", "split"])) == 0
    a, b = pd.read_csv(base), pd.read_csv(other)
    pd.testing.assert_frame_equal(a[["theta1", "p1", "LD", "D", "R", "C", "S"]], b[["theta1", "p1", "LD", "D", "R", "C", "S"]])
    table = a.assign(status=0)
    for x in L.INDICATORS:  # each as classify(table, delta=..., single_peak=...) says
        for frame, kw in ((a, {}), (b, {"delta": 1e6, "single_peak": "split"})):
            expected = L.classify(table, spacing=1e-4, **kw).table[f"chaotic_{x}"].astype(bool).to_numpy()
            assert (frame[f"chaotic_{x}"].astype(bool).to_numpy() == expected).all()


def test_indicators_fast_mode_is_the_default(tmp_path):
    fast_out, paper_out, default_out = tmp_path / "fast.csv", tmp_path / "paper.csv", tmp_path / "default.csv"
    assert main(_run_args(fast_out, ["--mode", "fast"])) == 0
    assert main(_run_args(paper_out, ["--mode", "paper"])) == 0
    assert main(_run_args(default_out)) == 0
    pd.testing.assert_frame_equal(pd.read_csv(default_out), pd.read_csv(fast_out))
    f, p = pd.read_csv(fast_out), pd.read_csv(paper_out)
    assert (f["status"] == 0).all() and len(f) == len(p) == 12
    rel = np.abs(f["LD"] / p["LD"] - 1)
    assert np.median(rel) < 1e-3 and rel.max() < 0.05  # same orbits; chaotic ones drift apart by ~1 %
    assert not np.array_equal(f["LD"], p["LD"])  # but computed another way


def test_plot_draws_figures_from_a_store(tmp_path, capsys):
    from ldpend import sweep as S

    store = tmp_path / "store"
    settings = S.SweepSettings(tau=60.0, n_points=12, chunk_size=6, profile="test")
    S.run_sweep(store, S.make_grid([1.0], [1.0, 8.0], [5.0, 20.0]), settings, executor="serial", progress=False,
                log=lambda m: None)
    with S.Store.open(store, write=True) as writer:
        writer.record_grid(S.make_grid([2.0], [1.0], [5.0]))  # requested, never computed
    levels = S.read_levels(store)
    out = tmp_path / "fig" / "map.png"
    argv = ["plot", "map", "--store", str(store), "--out", str(out), "--table", str(tmp_path / "map.csv")]
    assert main([*argv, "--all-levels"]) == 0
    assert "2 of 3 pairs" in capsys.readouterr().out and out.stat().st_size > 1000
    table = pd.read_csv(tmp_path / "map.csv")
    assert set(table.alpha) == {1.0}  # the incomplete pair is left out
    np.testing.assert_allclose(table.set_index("sigma").max_fraction, levels.groupby("sigma").fraction_S.max())
    # by default only two-peaked levels count (or a clear error if there is none)
    two = levels[levels.modality_S == 2]
    if two.empty:
        assert main(argv) == 2 and "--all-levels" in capsys.readouterr().err
    else:
        assert main(argv) == 0
        table = pd.read_csv(tmp_path / "map.csv")
        np.testing.assert_allclose(table.set_index("sigma").max_fraction, two.groupby("sigma").fraction_S.max())
    # two indicators: one panel each, one table with an indicator column
    both = tmp_path / "DS.png"
    assert main(["plot", "map", "--store", str(store), "--out", str(both), "--indicator", "D", "S", "--all-levels",
                 "--table", str(tmp_path / "DS.csv")]) == 0
    table = pd.read_csv(tmp_path / "DS.csv")
    assert sorted(table.indicator.unique()) == ["D", "S"] and both.stat().st_size > 1000
    np.testing.assert_allclose(table[table.indicator == "D"].set_index("sigma").max_fraction,
                               levels.groupby("sigma").fraction_D.max())
    capsys.readouterr()
    assert main(["plot", "curves", "--store", str(store), "--out", str(tmp_path / "c.png"), "--indicator", "D",
                 "S"]) == 2
    assert "curves draws one indicator" in capsys.readouterr().err
    svg = tmp_path / "curves.svg"
    assert main(["plot", "curves", "--store", str(store), "--out", str(svg), "--indicator", "D"]) == 0
    assert "<svg" in svg.read_text()
    # bad input: a clear error and nothing written
    bad = tmp_path / "x.png"
    assert main(["plot", "curves", "--store", str(store), "--alpha", "2", "--out", str(bad)]) == 2
    assert "no complete pair with alpha = 2" in capsys.readouterr().err
    assert main(["plot", "map", "--store", str(tmp_path / "none"), "--out", str(bad)]) == 2
    assert "no sweep store" in capsys.readouterr().err
    assert main(["plot", "map", "--store", str(store), "--out", str(tmp_path / "x.jpg")]) == 2
    assert ".png, .pdf or .svg" in capsys.readouterr().err
    assert not bad.exists() and not (tmp_path / "x.jpg").exists()


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


def test_points_files_that_are_empty_or_not_numbers(tmp_path, capsys):
    out = str(tmp_path / "o.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert main(["indicators", *COMMON, "--points", str(empty), "--out", out]) == 2
    _one_line_error(capsys, f"{str(empty)!r} is empty")
    header = tmp_path / "header.csv"
    header.write_text("theta1,p1\n")
    assert main(["indicators", *COMMON, "--points", str(header), "--out", out]) == 2
    _one_line_error(capsys, "holds no rows")
    words = tmp_path / "words.csv"
    words.write_text("theta1,p1\n0.1,0.2\n0.3,abc\n")
    assert main(["sali", *COMMON, "--points", str(words), "--out", out]) == 2
    _one_line_error(capsys, "column p1: row 2 is 'abc', not a number")
    assert main(["poincare", *COMMON, "--points", str(words), "--out", out]) == 2
    _one_line_error(capsys, str(words))
    assert not list(tmp_path.glob("o.csv*"))


def test_out_paths_are_checked_before_any_computation(tmp_path, capsys):
    pts = tmp_path / "pts.csv"
    pts.write_text("theta1,p1\n0.12,0.55\n")
    folder = tmp_path / "folder"
    folder.mkdir()
    cases = [
        (["poincare", *COMMON, "--points", str(pts), "--out", str(folder)], "is a directory"),
        (["poincare", *COMMON, "--points", str(pts), "--out", str(tmp_path / "no" / "ps.csv")], "does not exist"),
        (_run_args(folder), "is a directory"),
        (["sali", *COMMON, "--n", "2", "--seed", "1", "--out", str(tmp_path / "no" / "s.csv")], "does not exist"),
        (["plot", "map", "--store", str(tmp_path), "--out", str(folder / "x.png"), "--table", str(folder)],
         "--table"),
    ]
    for argv, needle in cases:
        t0 = time.time()
        assert main(argv) == 2
        _one_line_error(capsys, needle)
        assert time.time() - t0 < 5  # refused before computing
    assert not list(folder.iterdir()) and not (tmp_path / "no").exists()


def test_an_existing_out_is_replaced_only_with_force(tmp_path, capsys):
    pts = tmp_path / "pts.csv"
    pts.write_text("theta1,p1\n0.12,0.55\n")
    out = tmp_path / "ps.csv"
    out.write_text("precious\n")
    argv = ["poincare", *COMMON, "--points", str(pts), "--t-max", "20", "--out", str(out)]
    assert main(argv) == 2
    _one_line_error(capsys, "exists; pass --force")
    assert out.read_text() == "precious\n"
    assert main([*argv, "--force"]) == 0 and len(pd.read_csv(out)) > 3
    ind = tmp_path / "ind.csv"
    ind.write_text("precious\n")
    assert main(_run_args(ind)) == 2
    assert ind.read_text() == "precious\n"


def test_spacing_is_bounded(tmp_path, capsys):
    assert main(_run_args(tmp_path / "o.csv", ["--spacing", "100"])) == 2
    _one_line_error(capsys, "spacing must be <= 0.01")
    argv = ["sweep", "--store", str(tmp_path / "s"), "--alpha", "1", "--sigma", "1", "--spacing", "0.5"]
    assert main(argv) == 2
    _one_line_error(capsys, "spacing must be <= 0.01")
    assert not (tmp_path / "s").exists()


def test_a_store_that_is_a_file_or_unwritable(tmp_path, capsys):
    f = tmp_path / "store"
    f.write_text("not a store")
    argv = ["sweep", "--store", str(f), "--alpha", "1", "--sigma", "1", "--energies", "5", "--serial"]
    assert main(argv) == 2
    _one_line_error(capsys, "is a file, not a store directory")
    assert main(["sweep", "--store", str(f), "--status"]) == 2
    _one_line_error(capsys, "is a file")


def test_disk_full_during_a_sweep_is_one_line_and_the_store_resumes(tmp_path, capsys, monkeypatch):
    """ENOSPC at the third file written: one line, exit 1; after space is back the same command completes."""
    import errno

    from ldpend import sweep as S

    real = S.Store._write
    calls = []

    def full(self, df, path, stamp, extra=None):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(self, df, path, stamp, extra)

    store = tmp_path / "store"
    argv = ["sweep", "--store", str(store), "--alpha", "1", "--sigma", "1", "--energies", "5", "--tau", "60",
            "--n-points", "12", "--chunk-size", "2", "--profile", "test", "--serial", "--no-progress"]
    monkeypatch.setattr(S.Store, "_write", full)
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "".join(err) and err[0].startswith("sweep ")  # the run's own first line
    assert "No space left on device" in err[1] and "rerun the same command to resume" in err[1] and len(err) == 2
    assert not list(store.rglob("*.tmp"))
    monkeypatch.setattr(S.Store, "_write", real)
    assert main(argv) == 0
    assert "4 points already stored" in capsys.readouterr().err  # the two tasks written before the fault
    assert len(S.read_points(store)) == 12 and S.sweep_status(store).chunks_done.sum() == 6


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through read-only permissions")
def test_a_read_only_store_is_refused_before_computing(tmp_path, capsys):
    store = tmp_path / "store"
    store.mkdir()
    store.chmod(0o555)
    try:
        argv = ["sweep", "--store", str(store), "--alpha", "1", "--sigma", "1", "--energies", "5", "--serial"]
        assert main(argv) == 2
        _one_line_error(capsys, "not writable")
    finally:
        store.chmod(0o755)
