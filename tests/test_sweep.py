"""Sweeps: grids, deterministic tasks, Dask execution, the resumable store."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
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


def test_read_complete_levels_leaves_out_a_pair_with_a_level_still_to_compute(reference, tmp_path):
    import shutil

    path = tmp_path / "store"
    shutil.copytree(reference, path)
    with S.Store.open(path, write=True) as store:  # a later request adds an energy to sigma = 8, not yet computed
        store.record_grid(LEVELS + [S.Level(1.0, 8.0, 6.0)])
    levels, status = S.read_complete_levels(path)
    assert sorted(set(zip(levels.alpha, levels.sigma))) == [(1.0, 1.0)]
    pd.testing.assert_frame_equal(levels.reset_index(drop=True),
                                  S.read_levels(path).query("sigma == 1.0").reset_index(drop=True))
    s = status.set_index("sigma")
    assert (s.loc[1.0, "levels"], s.loc[1.0, "levels_done"]) == (1, 1)
    assert (s.loc[8.0, "levels"], s.loc[8.0, "levels_done"]) == (2, 1)
    # computing the missing level completes the pair
    S.run_sweep(path, [S.Level(1.0, 8.0, 6.0)], SETTINGS, executor="serial", progress=False, log=lambda m: None)
    levels, _ = S.read_complete_levels(path)
    assert sorted(set(zip(levels.alpha, levels.sigma))) == [(1.0, 1.0), (1.0, 8.0)] and len(levels) == 3


def test_compare_stores_finds_what_changed(reference, tmp_path):
    import shutil

    same, same_levels = S.compare_stores(reference, reference)
    for x in S.INDICATORS:  # every point shared: the shared fractions are the level fractions
        np.testing.assert_allclose(same_levels[f"shared_fraction_{x}_a"], same_levels[f"fraction_{x}_a"])
        np.testing.assert_allclose(same_levels[f"shared_fraction_{x}_b"], same_levels[f"fraction_{x}_b"])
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


# -- faults: levels, writers, foreign and corrupted files, code versions, clusters ------------

def test_levels_are_normalised_to_floats(reference, tmp_path):
    """Level(1, 8, 5) is Level(1.0, 8.0, 5.0): one level, one path, computed once."""
    assert S.Level(1, 8, 5) == S.Level(1.0, 8.0, 5.0) and S.Level(1, 8, 5).name == S.Level(1.0, 8.0, 5.0).name
    assert S.Level(np.float64(1), np.int64(8), 5).name == "alpha_1.0/sigma_8.0/energy_5.0"
    for bad in (True, float("nan"), "1", None, float("inf")):
        with pytest.raises(ValueError, match="finite number"):
            S.Level(bad, 1.0, 5.0)
    path = tmp_path / "store"
    as_ints = [S.Level(1, 1, 5), S.Level(1, 8, 5)]
    S.run_sweep(path, as_ints, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    messages = []
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=messages.append)
    assert "0 to compute in 0 tasks" in messages[0]
    _assert_same_store(reference, path)
    status = S.sweep_status(path)
    assert len(status) == 2 and (status.levels == 1).all()


def test_a_second_writer_is_refused_at_once_naming_the_holder(reference, tmp_path):
    import shutil

    path = tmp_path / "store"
    shutil.copytree(reference, path)
    with S.Store.open(path, SETTINGS, write=True):
        t0 = time.time()
        with pytest.raises(S.StoreError, match=f"being written by pid {os.getpid()} on"):
            S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None)
        rc = subprocess.run([sys.executable, "-m", "ldpend.cli", "sweep", "--store", str(path), "--alpha", "1",
                             "--sigma", "1", "--energies", "5", "--tau", "60", "--n-points", "12", "--chunk-size", "2",
                             "--profile", "test", "--serial"], capture_output=True, text=True, timeout=120)
        assert rc.returncode == 2 and f"pid {os.getpid()}" in rc.stderr and "Traceback" not in rc.stderr
        assert time.time() - t0 < 60  # refused at once, not after computing
        assert S.read_points(path).equals(S.read_points(reference))  # readers need no lock
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None)  # free again


def test_a_killed_writers_lock_and_torn_files_are_taken_over(reference, tmp_path):
    """flock dies with its holder: the next writer takes the store and removes the dead writer's *.tmp."""
    import shutil

    path = tmp_path / "store"
    shutil.copytree(reference, path)
    torn = path / "points" / "alpha_1.0" / "sigma_1.0" / "energy_5.0.parquet.999-dead.tmp"
    torn.write_bytes(b"PAR1 half a file")
    code = (f"import sys, time; from ldpend import sweep as S; "
            f"s = S.Store.open({str(path)!r}, write=True); print('locked', flush=True); time.sleep(600)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(S.StoreError, match=f"pid {holder.pid}"):
        S.Store.open(path, SETTINGS, write=True)
    holder.kill()
    holder.wait()
    with S.Store.open(path, SETTINGS, write=True) as store:
        assert store.codes() and not torn.exists()
    _assert_same_store(reference, path)


@pytest.mark.parametrize("seeds", [(0, 0), (0, 1)], ids=["same-settings", "other-seeds"])
def test_two_sweeps_racing_on_one_store(reference, tmp_path, seeds):
    """Two CLI sweeps started together: one writes, the other is refused or finds the work done;
    the store holds one set of settings and every file belongs to it."""
    path = tmp_path / "race"
    cmds = [[sys.executable, "-m", "ldpend.cli", "sweep", "--store", str(path), "--alpha", "1", "--sigma", "1", "8",
             "--energies", "5", "--tau", "60", "--n-points", "12", "--chunk-size", "2", "--profile", "test",
             "--serial", "--no-progress", "--seed", str(seed)] for seed in seeds]
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in cmds]
    outs = [p.communicate(timeout=300) for p in procs]
    rcs = [p.returncode for p in procs]
    assert 0 in rcs and set(rcs) <= {0, 2}, outs
    for rc, (_, err) in zip(rcs, outs):
        if rc == 2:
            assert "being written by" in err or "other settings" in err
            assert "Traceback" not in err
    store = S.Store.open(path)
    winner = store.settings.seed
    assert winner in seeds
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no file of the store fails its checks
        pts = S.read_points(path)
    assert len(pts) == 24 and (S.sweep_status(path).chunks_done == 6).all()
    if winner == 0:
        pd.testing.assert_frame_equal(pts, S.read_points(reference))
    meta = [pq.read_schema(f).metadata[b"ldpend_settings"] for f in path.rglob("*.parquet")]
    assert {json.loads(m)["seed"] for m in meta} == {winner}


def test_a_copied_in_file_is_reported_never_served(reference, tmp_path):
    import shutil

    path = tmp_path / "store"
    shutil.copytree(reference, path)
    store = S.Store.open(path)
    a, b = LEVELS
    shutil.copy(store.compact_path(a), store.compact_path(b))  # level a's valid file in level b's place
    with pytest.warns(UserWarning, match="stamped for another level"):
        pts = S.read_points(path)
    assert set(pts.sigma) == {a.sigma} and len(pts) == SETTINGS.n_points  # a once, b not at all
    assert store.done_chunks(b) == set()
    messages = []
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=messages.append)
    assert "12 to compute in 6 tasks" in messages[0]  # b recomputed
    _assert_same_store(reference, path)


def test_bit_flips_are_detected_or_harmless(reference, tmp_path):
    """Single-bit flips at offsets across a points file: each is refused (and recomputed) or changes nothing."""
    import shutil

    path = tmp_path / "store"
    shutil.copytree(reference, path)
    store = S.Store.open(path)
    f = store.compact_path(LEVELS[0])
    good = f.read_bytes()
    want = store.read_compacted(LEVELS[0])
    offsets = np.unique(np.linspace(0, len(good) - 1, 160).astype(int))
    outcomes = {"detected": 0, "harmless": 0}
    for off in offsets:
        bad = bytearray(good)
        bad[off] ^= 1 << int(off % 8)
        f.write_bytes(bytes(bad))
        got = store.read_compacted(LEVELS[0])
        if got is None:
            outcomes["detected"] += 1
        else:
            pd.testing.assert_frame_equal(got, want)  # never a changed value
            outcomes["harmless"] += 1
    assert outcomes["detected"] > 0.5 * len(offsets), outcomes
    f.write_bytes(bad)  # the last flip stays: the level is recomputed by the next run
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    _assert_same_store(reference, path)


def test_reading_a_missing_store_raises(tmp_path):
    for read in (S.read_points, S.read_levels, S.sweep_status):
        with pytest.raises(S.StoreError, match="no sweep store"):
            read(tmp_path / "nowhere")
    (tmp_path / "file").write_text("x")
    with pytest.raises(S.StoreError, match="is a file"):
        S.read_points(tmp_path / "file")


def test_code_version_ignores_comments_and_mixing_is_refused(reference, tmp_path, monkeypatch):
    assert S._code_digest("def f(x):\n    '''Doc.'''\n    return x + 1  # one more\n") == \
        S._code_digest("def f(x):\n\n    return x+1\n")
    assert S._code_digest("def f(x):\n    return x + 1\n") != S._code_digest("def f(x):\n    return x + 2\n")
    mine = S.code_version(SETTINGS.mode)
    assert mine.startswith(f"ldpend {L.__version__} code ") and "heyoka" in mine
    assert S.Store.open(reference).codes() == [mine]
    path = tmp_path / "store"
    with S.Store.open(path, SETTINGS, write=True) as store:  # one task by this code
        store.admit_code(mine)
        store.write_chunk(LEVELS[0], 0, S.run_task(SETTINGS, LEVELS[0], 0))
    monkeypatch.setattr(S, "code_version", lambda mode, sali=False: "ldpend 9.9 code 000000000000")  # an upgrade
    before = {p: p.stat().st_mtime_ns for p in path.rglob("*") if p.name != ".lock"}
    with pytest.raises(S.StoreError, match="mix two code versions"):
        S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None)
    assert {p: p.stat().st_mtime_ns for p in path.rglob("*") if p.name != ".lock"} == before
    S.run_sweep(path, LEVELS, SETTINGS, executor="serial", progress=False, log=lambda m: None, mix_code=True)
    assert S.Store.open(path).codes() == [mine, "ldpend 9.9 code 000000000000"]
    meta = json.loads(pq.read_schema(S.Store.open(path).compact_path(LEVELS[0])).metadata[b"ldpend_code"])
    assert meta == sorted([mine, "ldpend 9.9 code 000000000000"])  # the level says which codes made its rows
    from ldpend.cli import main

    out = subprocess.run([sys.executable, "-m", "ldpend.cli", "sweep", "--store", str(path), "--status"],
                         capture_output=True, text=True, timeout=120).stdout
    assert f"rows computed by: {mine}; ldpend 9.9" in out
    assert main  # the CLI module imports


def test_a_legacy_store_is_read_but_not_extended(reference, tmp_path):
    import shutil

    path = tmp_path / "old"
    shutil.copytree(reference, path)
    meta = json.loads((path / "manifest.json").read_text())
    del meta["format"], meta["codes"]
    (path / "manifest.json").write_text(json.dumps(meta))
    assert len(S.read_points(path)) == 24
    more = S.make_grid([1.0], [1.0], [6.0])
    with pytest.raises(S.StoreError, match="older format"):
        S.run_sweep(path, more, SETTINGS, executor="serial", progress=False, log=lambda m: None)


class _LoopbackCluster:
    """A real ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, killed at the end."""

    def __init__(self, tmp_path, n_workers=2):
        self.file = tmp_path / "scheduler.json"
        self.n_workers = n_workers
        self.procs = []
        self.scheduler = self._start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(self.file)])
        deadline = time.time() + 60
        while not self.file.exists() or not self.file.read_text().strip():
            assert time.time() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        self.address = json.loads(self.file.read_text())["address"]
        self.workers = self.start_workers()

    def _start(self, args):
        dask = os.path.join(os.path.dirname(sys.executable), "dask")
        proc = subprocess.Popen([dask, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        self.procs.append(proc)
        return proc

    def start_workers(self):
        return self._start(["worker", self.address, "--nworkers", str(self.n_workers), "--nthreads", "1",
                            "--no-dashboard"])

    @staticmethod
    def kill(proc):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()

    def close(self):
        for proc in self.procs:
            self.kill(proc)


@pytest.fixture
def loopback(tmp_path):
    cluster = _LoopbackCluster(tmp_path)
    yield cluster
    cluster.close()


def _cli_sweep(path, *extra):
    return [sys.executable, "-m", "ldpend.cli", "sweep", "--store", str(path), "--alpha", "1", "--sigma", "1", "8",
            "--energies", "5", "--tau", "60", "--n-points", "12", "--chunk-size", "2", "--profile", "test",
            "--no-progress", *extra]


def _start_and_wait_for_chunks(cmd, path, n=2, timeout=180):
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if path.exists() and len(list(path.rglob("chunk_*.parquet"))) >= n:
            return proc
        time.sleep(0.02)
    raise AssertionError(f"the sweep did not reach {n} chunks: {proc.communicate()}")


def test_loopback_cluster_driver_killed_then_resumed(reference, tmp_path, loopback):
    path = tmp_path / "store"
    cmd = _cli_sweep(path, "--scheduler", loopback.address)
    proc = _start_and_wait_for_chunks(cmd, path)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    rc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rc.returncode == 0, rc.stderr
    _assert_same_store(reference, path)


def test_loopback_cluster_losing_every_worker_ends_the_run(reference, tmp_path, loopback):
    path = tmp_path / "store"
    cmd = _cli_sweep(path, "--scheduler", loopback.address, "--worker-timeout", "3")
    proc = _start_and_wait_for_chunks(cmd, path)
    loopback.kill(loopback.workers)
    t0 = time.time()
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and time.time() - t0 < 60
    assert "no worker for 3 s" in err and "rerun the same command to resume" in err and "Traceback" not in err
    loopback.workers = loopback.start_workers()
    rc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rc.returncode == 0, rc.stderr
    _assert_same_store(reference, path)


def test_loopback_cluster_losing_the_scheduler_ends_the_run(reference, tmp_path, loopback):
    path = tmp_path / "store"
    cmd = _cli_sweep(path, "--scheduler", loopback.address)
    proc = _start_and_wait_for_chunks(cmd, path)
    loopback.kill(loopback.scheduler)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert "lost the Dask scheduler" in err and "Traceback" not in err
    rc = subprocess.run(_cli_sweep(path, "--serial"), capture_output=True, text=True, timeout=300)  # resumes
    assert rc.returncode == 0, rc.stderr
    _assert_same_store(reference, path)


def test_an_unreachable_scheduler_is_refused_before_the_store_is_made(tmp_path):
    import socket

    with socket.socket() as s:  # a port where nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = tmp_path / "store"
    t0 = time.time()
    rc = subprocess.run(_cli_sweep(path, "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "2"),
                        capture_output=True, text=True, timeout=120)
    assert rc.returncode == 2 and "--scheduler" in rc.stderr and "Traceback" not in rc.stderr
    assert len(rc.stderr.strip().splitlines()) == 1
    assert time.time() - t0 < 60 and not path.exists()


def test_a_sweep_with_sali_labels(reference, tmp_path):
    """sali_t_final adds SALI's verdict per point and its fraction per level; without it the settings are unchanged."""
    assert "sali_t_final" not in SETTINGS.as_dict()
    assert S.Store.open(reference).manifest["digest"] == SETTINGS.digest
    with pytest.raises(ValueError, match="sali_t_final must be > 0"):
        S.SweepSettings(sali_t_final=-1.0)
    settings = S.SweepSettings(tau=60.0, n_points=4, chunk_size=2, profile="test", sali_t_final=300.0)
    assert settings.digest != S.SweepSettings(tau=60.0, n_points=4, chunk_size=2, profile="test").digest
    path = tmp_path / "sali"
    levels = S.run_sweep(path, LEVELS, settings, executor="serial", progress=False, log=lambda m: None)
    pts = S.read_points(path)
    assert set(S.SALI_COLUMNS) <= set(pts.columns) and (pts.SALI_status == 0).all()
    ref = L.sali(L.DoublePendulum(1.0, 8.0), 5.0, pts.theta1[pts.sigma == 8.0], pts.p1[pts.sigma == 8.0],
                 t_final=300.0)
    np.testing.assert_array_equal(pts.SALI[pts.sigma == 8.0].to_numpy(), ref.SALI.to_numpy())
    for _, row in levels.iterrows():
        lv = pts[pts.sigma == row.sigma]
        assert row.n_SALI == 4 and row.fraction_SALI == lv.chaotic_SALI.astype(bool).mean()
    assert S.Store.open(path).codes() == [S.code_version("fast", True)] != [S.code_version("fast")]


def test_summaries_name_their_rule_and_are_reclassified_from_the_points(reference, tmp_path, capsys):
    import shutil

    from ldpend.cli import main

    levels = S.read_levels(reference)
    assert (levels["rule_single_peak"] == "whole").all() and (levels["rule_delta"] == 1e-3).all()
    path = tmp_path / "store"
    shutil.copytree(reference, path)
    # summaries of another rule (here: written as by a critical value of 1e-2, without the rule columns)
    with S.Store.open(path, None, write=True) as store:
        for pair in {(lv.alpha, lv.sigma) for lv in LEVELS}:
            first = next(lv for lv in LEVELS if (lv.alpha, lv.sigma) == pair)
            old = store.read_pair(first).drop(columns=["rule_single_peak", "rule_delta"])
            old["fraction_S"] = 0.5
            store._write(old, store.pair_path(first), store._pair_stamp(*pair))
    with pytest.warns(UserWarning, match=r"another single-peak rule.*--reclassify"):
        stale = S.read_levels(path)
    assert (stale["fraction_S"] == 0.5).all()
    points_before = S.read_points(path)
    assert main(["sweep", "--store", str(path), "--reclassify", "--no-progress"]) == 0
    assert f"reclassified {len(LEVELS)} levels" in capsys.readouterr().out
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fresh = S.read_levels(path)
    pd.testing.assert_frame_equal(fresh, levels)  # the sweep's own summaries, seconds included
    pd.testing.assert_frame_equal(S.read_points(path), points_before)
    # a legacy store's summaries can be reclassified too (its points are never written)
    meta = json.loads((path / "manifest.json").read_text())
    del meta["format"], meta["codes"]
    (path / "manifest.json").write_text(json.dumps(meta))
    with S.Store.open(path, None, write=True) as store:
        assert store.reclassify() == len(LEVELS)
    # a reader cannot reclassify
    with pytest.raises(S.StoreError, match="opened for reading"):
        S.Store.open(path, None).reclassify()


def test_compare_stores_of_two_sizes_pairs_the_shared_points(reference, tmp_path):
    small = tmp_path / "small"
    S.run_sweep(small, LEVELS, S.SweepSettings(tau=60.0, n_points=6, chunk_size=2, profile="test"),
                executor="serial", progress=False, log=lambda m: None)
    diff, levels = S.compare_stores(reference, small)
    assert (diff["points"] == 6 * len(LEVELS)).all()
    assert (diff["median_abs_dlog10"] == 0).all() and (diff["max_rel_LD"] == 0).all()  # the same rows, bit for bit
    assert len(levels) == len(LEVELS)
    # the small store's points are all shared; the reference's thresholds classify the same 6 points
    ref_pts = S.read_points(reference).merge(S.read_levels(reference), on=["alpha", "sigma", "energy"])
    ref_pts = ref_pts[ref_pts["index"] < 6]
    key = ["alpha", "sigma", "energy"]
    for x in S.INDICATORS:
        np.testing.assert_allclose(levels[f"shared_fraction_{x}_b"], levels[f"fraction_{x}_b"])
        share = (np.log10(ref_pts[x]) > ref_pts[f"log10_threshold_{x}"]).groupby([ref_pts[k] for k in key]).mean()
        np.testing.assert_allclose(levels.set_index(key)[f"shared_fraction_{x}_a"], share.reindex(levels.set_index(key).index))
