"""Sweeps: grids, deterministic tasks, Dask execution, the resumable store."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import ldpend as L
from ldpend import sweep as S

SETTINGS = S.SweepSettings(tau=60.0, n_points=12, chunk_size=2, profile="test")
LEVELS = S.make_grid([1.0], [1.0, 8.0], [5.0])


def _contents(path):
    """Everything a store holds, as data (file names, rows and summaries)."""
    files = sorted(str(p.relative_to(path)) for p in path.rglob("*.parquet"))
    return files, S.read_points(path), S.read_levels(path).drop(columns=["seconds"])


def _rewrite(store_path, file, df):
    """Replace a store file's rows by ``df``, as a valid file of the store (its stamp kept, its hash redone)."""
    import pyarrow.parquet as pq

    stamp = pq.read_schema(file).metadata[b"ldpend_task"]
    with S.Store.open(store_path, write=True) as store:
        store._write(df, file, stamp)


def _assert_same_store(a, b):
    fa, pa, la = _contents(a)
    fb, pb, lb = _contents(b)
    assert fa == fb
    pd.testing.assert_frame_equal(pa, pb)
    pd.testing.assert_frame_equal(la, lb)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "store"
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    return path


def test_paper_energies_and_grid():
    pend = L.DoublePendulum(1.0, 8.0)
    e = S.paper_energies(pend)
    h1, _, _, h4 = pend.critical_energies()
    assert e.size == 170 and np.all(np.diff(e) > 0)
    assert e[0] == pytest.approx(h1 + 0.025) and e[39] < h4 < e[40]
    assert np.sum(e < h4) == 40 and np.allclose(np.diff(e[40:]), 1.0)
    assert 16.025 in e and 19.025 in e  # the energies the paper quotes for figure 6
    assert not np.any(np.isin(e, pend.critical_energies()))
    grid = S.paper_grid()
    assert len(grid) == 81 * 170
    assert {lv.alpha for lv in grid} == set(S.PAPER_ALPHAS)


def test_bad_grids_and_settings():
    with pytest.raises(ValueError, match="empty"):
        S.make_grid([], [1.0])
    with pytest.raises(ValueError, match="alpha"):
        S.make_grid([-1.0], [1.0])
    with pytest.raises(ValueError, match="energy .*alpha=1.0, sigma=8.0"):
        S.make_grid([1.0], [8.0], [-20.0])
    with pytest.raises(ValueError, match="empty"):
        S.make_grid([1.0], [8.0], [])
    with pytest.raises(ValueError, match="tau"):
        S.SweepSettings(tau=0.0)
    with pytest.raises(ValueError, match="n_points"):
        S.SweepSettings(n_points=0)
    with pytest.raises(ValueError, match="seed"):
        S.SweepSettings(seed=-1)
    with pytest.raises(ValueError, match="profile"):
        S.SweepSettings.from_profile("huge")


def test_tasks_are_deterministic_and_distinct():
    lv = LEVELS[0]
    a = S.task_points(SETTINGS, lv, 3)
    np.testing.assert_array_equal(a, S.task_points(SETTINGS, lv, 3))
    assert not np.array_equal(a, S.task_points(SETTINGS, lv, 4))
    assert S.task_seed(0, lv, 0) != S.task_seed(1, lv, 0)
    assert S.task_seed(0, lv, 0) != S.task_seed(0, S.Level(lv.alpha, lv.sigma, lv.energy + 1e-12), 0)
    assert SETTINGS.n_chunks == 6 and SETTINGS.chunk_length(5) == 2
    odd = S.SweepSettings(n_points=7, chunk_size=3)
    assert odd.n_chunks == 3 and odd.chunk_length(2) == 1


def test_store_contents_and_readers(reference):
    pts = S.read_points(reference)
    assert len(pts) == len(LEVELS) * SETTINGS.n_points
    assert list(pts.columns) == S.POINT_COLUMNS
    assert (pts["status"] == 0).all()
    levels = S.read_levels(reference)
    assert len(levels) == len(LEVELS)
    for name in L.INDICATORS:
        assert levels[f"fraction_{name}"].between(0, 1).all()
        assert set(levels[f"modality_{name}"]) <= {0, 1, 2}
    # the level summary is the classification of the stored points
    lv = LEVELS[0]
    table = pts[(pts.alpha == lv.alpha) & (pts.sigma == lv.sigma) & (pts.energy == lv.energy)]
    res = L.classify(table.reset_index(drop=True), spacing=SETTINGS.spacing)
    assert levels.iloc[0]["fraction_S"] == res.fractions["S"]
    # readable by pyarrow and Dask as well as pandas
    import dask.dataframe as dd
    import pyarrow.dataset as ds

    assert ds.dataset(reference / "points", format="parquet").to_table().num_rows == len(pts)
    assert len(dd.read_parquet(str(reference / "points" / "**" / "*.parquet")).compute()) == len(pts)
    manifest = S.Store.open(reference).manifest
    assert manifest["settings"] == SETTINGS.as_dict()
    assert {"ldpend", "git_commit", "numba"} <= set(manifest["provenance"])
    status = S.sweep_status(reference)
    assert status["chunks_done"].sum() == status["chunks"].sum() == 12
    # the measured cost, from the finished levels' own timings
    assert (status["core_hours"] > 0).all() and (status["ms_per_point"] > 0).all()
    lv = S.read_levels(reference)
    np.testing.assert_allclose(status["core_hours"].sum(), lv["seconds"].sum() / 3600.0)


def test_dask_cluster_gives_the_same_store(reference, tmp_path):
    path = tmp_path / "dask"
    messages = []
    S.run_sweep(path, LEVELS, SETTINGS, executor="dask", n_workers=2, progress=False, log=messages.append)
    _assert_same_store(reference, path)
    assert any("12 tasks" in m for m in messages)


def test_existing_cluster_by_address(reference, tmp_path):
    """--scheduler ADDRESS: the same tasks on a cluster the sweep did not start (it is left running)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        path = tmp_path / "remote"
        S.run_sweep(path, LEVELS, SETTINGS, scheduler=cluster.scheduler_address, progress=False, log=lambda m: None)
        assert len(cluster.workers) == 2  # not shut down by the sweep
    _assert_same_store(reference, path)


def test_rerun_computes_only_what_is_missing_and_repairs_corrupt_files(reference, tmp_path):
    path = tmp_path / "store"
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    messages = []
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=messages.append)
    assert "0 to compute in 0 tasks" in messages[0]
    store = S.Store.open(path, SETTINGS)  # for reading
    assert not list(path.rglob("chunk_*.parquet"))  # finished levels are compacted
    merged = store.compact_path(LEVELS[1])
    data = merged.read_bytes()
    merged.write_bytes(data[: len(data) // 2])  # a torn file: the whole level is recomputed
    store.pair_path(LEVELS[1]).write_bytes(b"not parquet")  # its summaries too: rebuilt
    messages = []
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=messages.append)
    assert "12 to compute in 6 tasks" in messages[0]
    _assert_same_store(reference, path)
    # a crash during compaction leaves the merged file and some chunk files: read once, not twice
    lv = LEVELS[0]
    with S.Store.open(path, SETTINGS, write=True) as writer:
        writer.write_chunk(lv, 0, writer.read_chunk(lv, 0))
    pd.testing.assert_frame_equal(S.read_points(path), S.read_points(reference))
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=messages.append)
    assert "0 to compute in 0 tasks" in messages[-1]


def test_chunk_files_of_an_unfinished_level_are_kept_and_used(tmp_path):
    path = tmp_path / "partial"
    store = S.Store.open(path, SETTINGS, write=True)
    lv = LEVELS[0]
    store.write_chunk(lv, 0, S.run_task(SETTINGS, lv, 0))
    store.close()
    assert store.done_chunks(lv) == {0}
    assert store.read_compacted(lv) is None and len(S.read_points(path)) == 2


def test_other_settings_are_refused_and_nothing_is_touched(reference, tmp_path):
    def data():  # what the store holds (the writer's lock file aside)
        return {p: p.stat().st_mtime_ns for p in reference.rglob("*") if p.name != ".lock"}

    before = data()
    other = S.SweepSettings(tau=61.0, n_points=12, chunk_size=2, profile="test")
    with pytest.raises(ValueError, match="other settings"):
        S.run_sweep(reference, LEVELS, other, executor="serial", progress=False)
    assert data() == before
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not a sweep store"):
        S.run_sweep(junk, LEVELS, SETTINGS, executor="serial", progress=False)


def test_sigkill_then_resume_gives_the_uninterrupted_store(reference, tmp_path):
    """Kill a Dask sweep (driver and workers) with SIGKILL part-way; rerunning it completes the store."""
    path = tmp_path / "killed"
    cmd = [sys.executable, "-m", "ldpend.cli", "sweep", "--store", str(path), "--alpha", "1", "--sigma", "1", "8",
           "--energies", "5", "--tau", "60", "--n-points", "12", "--chunk-size", "2", "--profile", "test",
           "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    n_done = 0
    while time.time() < deadline and proc.poll() is None:
        n_done = len(list(path.rglob("chunk_*.parquet"))) if path.exists() else 0
        if n_done >= 2:
            break
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 2 <= n_done < 12, f"the sweep was not caught part-way ({n_done} of 12 chunks)"
    rc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rc.returncode == 0, rc.stderr
    _assert_same_store(reference, path)  # a torn *.tmp left by the kill is never read as data


def test_cli_status_and_errors(reference, capsys):
    from ldpend.cli import main

    assert main(["sweep", "--store", str(reference), "--status"]) == 0
    out = capsys.readouterr().out
    assert "12 of 12 tasks done" in out
    assert main(["sweep", "--store", str(reference), "--alpha", "1"]) == 2
    assert "--sigma" in capsys.readouterr().err
    assert main(["sweep", "--store", str(reference) + "-none", "--status"]) == 2
    assert "no sweep store" in capsys.readouterr().err


def test_level_summaries_are_merged_per_pair(tmp_path):
    """A finished run leaves one summary file per (alpha, sigma); resuming and extending keep it right."""
    path = tmp_path / "store"
    first = S.make_grid([1.0], [8.0], energies=[-9.0, 20.0])
    levels = S.run_sweep(path, first, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    pair = path / "levels" / "alpha_1.0" / "sigma_8.0.parquet"
    assert pair.exists() and not (path / "levels" / "alpha_1.0" / "sigma_8.0").exists()
    store = S.Store.open(path, SETTINGS)
    assert all(store.level_done(lv) for lv in first)
    calls = []
    again = S.run_sweep(path, first, SETTINGS, executor="serial", progress=False, log=calls.append)
    assert "0 to compute" in calls[0]
    pd.testing.assert_frame_equal(again, levels)
    # a new energy for the same pair is computed alone and merged in
    more = S.make_grid([1.0], [8.0], energies=[-9.0, 20.0, 50.0])
    out = S.run_sweep(path, more, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    assert list(out["energy"]) == [-9.0, 20.0, 50.0]
    pd.testing.assert_frame_equal(out[out.energy != 50.0].reset_index(drop=True), levels)
    assert sorted(p.name for p in (path / "levels" / "alpha_1.0").iterdir()) == ["sigma_8.0.parquet"]
    # a corrupt merged file: the summaries are rebuilt from the stored points, nothing recomputed
    pair.write_bytes(b"broken")
    calls = []
    rebuilt = S.run_sweep(path, more, SETTINGS, executor="serial", progress=False, log=calls.append)
    assert "0 to compute" in calls[0]
    pd.testing.assert_frame_equal(rebuilt.drop(columns="seconds"), out.drop(columns="seconds"))


def test_compare_stores_finds_what_changed(reference, tmp_path):
    import shutil

    same, _ = S.compare_stores(reference, reference)
    assert (same[["modality_flips", "class_diff", "class_diff_common", "levels_diff_gt_0.05"]] == 0).all().all()
    assert (same["fraction_max_abs_diff"] == 0).all() and (same["median_abs_dlog10"] == 0).all()
    assert (same["max_abs_dlog10"] == 0).all() and (same["max_rel_LD"] == 0).all()
    assert (same["points"] == len(LEVELS) * SETTINGS.n_points).all()
    # a copy in which one level's S values of all points grew 1000x and its summary was redone
    other = tmp_path / "other"
    shutil.copytree(reference, other)
    lv = LEVELS[1]
    pts_file = other / "points" / lv.name
    pts_file = pts_file.with_name(pts_file.name + ".parquet")
    pts = pd.read_parquet(pts_file)
    pts["S"] *= 1e3
    pts.loc[pts.index[0], "LD"] *= 1.0 + 1e-6
    _rewrite(other, pts_file, pts)
    summ_file = S.Store.open(other).pair_path(lv)
    row = pd.read_parquet(summ_file)
    row["fraction_S"] = 1.0 - row["fraction_S"]
    row["modality_S"] = 3 - row["modality_S"]
    _rewrite(other, summ_file, row)
    diff, levels = S.compare_stores(reference, other)
    d = diff.set_index("indicator")
    assert d.loc["S", "modality_flips"] == 1 and d.loc["D", "modality_flips"] == 0
    assert d.loc["S", "fraction_max_abs_diff"] == pytest.approx(abs(1 - 2 * levels.fraction_S_a.iloc[1]))
    assert d.loc["S", "median_abs_dlog10"] == pytest.approx(1.5)  # half the points moved by 3 decades
    assert d.loc["S", "max_abs_dlog10"] == pytest.approx(3.0) and d.loc["D", "max_abs_dlog10"] == 0
    assert d["max_rel_LD"].to_numpy() == pytest.approx(1e-6, rel=1e-5)  # the one LD changed, on every row
    assert d.loc["D", "class_diff"] == d.loc["D", "class_diff_common"] == 0
    per = S.compare_stores(reference, other, indicators=["S"], by=["sigma"])[0].set_index("sigma")
    assert per.loc[lv.sigma, "modality_flips"] == 1 and per.loc[lv.sigma, "median_abs_dlog10"] == pytest.approx(3.0)
    assert per.drop(index=lv.sigma)[["modality_flips", "median_abs_dlog10"]].eq(0).all().all()
    with pytest.raises(ValueError, match="indicator"):
        S.compare_stores(reference, other, indicators=["X"])
    with pytest.raises(ValueError, match="by must"):
        S.compare_stores(reference, other, by=["seed"])
    # other points at the same levels, or no common level, are refused
    moved = tmp_path / "moved"
    shutil.copytree(reference, moved)
    for f in (moved / "points").rglob("*.parquet"):
        df = pd.read_parquet(f)
        df["theta1"] += 1e-3
        _rewrite(moved, f, df)
    with pytest.raises(ValueError, match="same points"):
        S.compare_stores(reference, moved)
    empty = tmp_path / "empty"
    S.Store.open(empty, SETTINGS, write=True).close()
    with pytest.raises(ValueError, match="no level in common"):
        S.compare_stores(reference, empty)


def test_study_cost_scales_the_coarse_store_by_the_full_one(reference, tmp_path):
    import shutil

    def with_seconds(name, seconds):
        """A copy of the reference store whose level timings are ``seconds[sigma]``."""
        path = tmp_path / name
        shutil.copytree(reference, path)
        shutil.rmtree(path / "levels")
        with S.Store.open(path, write=True) as store:
            for lv in LEVELS:
                store.summarize_level(lv, seconds=seconds[lv.sigma])
        return path

    n = SETTINGS.n_points
    full = with_seconds("full", {1.0: 12.0, 8.0: 6.0})     # 1000 and 500 ms per point
    coarse = with_seconds("coarse", {1.0: 3.0, 8.0: 1.2})  # 250 and 100 ms per point
    hours, pairs = S.study_cost(full, coarse, n_pairs=81, n_levels=170, n_points=10_000)
    p = pairs.set_index("sigma")
    np.testing.assert_allclose(p.ms_per_point, [1e3 * 3.0 / n, 1e3 * 1.2 / n])
    np.testing.assert_allclose(p.energy_factor, [4.0, 5.0])
    np.testing.assert_allclose(p.full_range_ms, [1e3 * 12.0 / n, 1e3 * 6.0 / n])
    assert hours == pytest.approx(p.full_range_ms.mean() * 81 * 170 * 10_000 / 1e3 / 3600)
    # the cost is linear in the study's size
    assert S.study_cost(full, coarse, n_pairs=1, n_levels=1, n_points=1)[0] == pytest.approx(hours / (81 * 170 * 1e4))
    with pytest.raises(ValueError, match="no complete pair"):
        S.study_cost(full, coarse, reference_alpha=2.0)


def test_reading_a_store_while_a_sweep_merges_its_files(reference, tmp_path):
    """A file that vanishes between listing and reading (a running sweep merged it) is re-listed."""
    real = sorted((reference / "points").rglob("*.parquet"))
    calls = []

    def listing():
        calls.append(1)
        return [tmp_path / "gone.parquet", *real] if len(calls) == 1 else real

    df = S._read_files(listing)
    assert len(calls) == 2 and len(df) == len(S.read_points(reference))
    with pytest.raises(FileNotFoundError):
        S._read_files(lambda: [tmp_path / "gone.parquet"], attempts=2)
