r"""Sweeps over (α, σ, H0): tasks on Dask, a resumable Parquet store, provenance.

A sweep computes, for every energy level of a grid, the LD and indicators of ``n_points``
random points of Σ(H0) and then, per level, each indicator's histogram threshold, modality and
chaotic fraction (paper, sections 3–4).

**Tasks.** A task is one chunk of ``chunk_size`` points of one level.  Its points come from
:func:`ldpend.sample_section` with a seed derived from (sweep seed, α, σ, H0, chunk index) by
NumPy's ``SeedSequence``, so any rerun of a task, on any worker, gives the same rows.

**Execution.** On ``dask.distributed``: by default a local cluster with one single-threaded
worker process per core; ``scheduler="tcp://host:port"`` runs the same tasks on an existing
cluster unchanged.  ``executor="serial"`` runs them in this process (notebooks, debugging).
Workers only compute; the driver writes every result, so workers need no shared filesystem.

**Store** (a directory, e.g. ``data/book-alpha1``)::

    manifest.json                               settings, provenance, the grids requested
    points/alpha_1.0/sigma_8.0/energy_16.025/chunk_00000.parquet   one file per finished task ...
    points/alpha_1.0/sigma_8.0/energy_16.025.parquet               ... merged into one per finished level
    levels/alpha_1.0/sigma_8.0/energy_16.025.parquet               one row per finished level,
    levels/alpha_1.0/sigma_8.0.parquet                             merged per (α, σ) at the end of a run

Every file is written to a temporary name unique to its writer and renamed, so it is whole or
absent.  Each carries in its Parquet metadata a stamp (its level, its chunk, the settings'
digest), the SHA-256 of its columns and metadata, and the code version that computed its rows
(:func:`code_version`).  A file that cannot be read, has the wrong number of rows, carries
another task's or another setting's stamp, or fails its hash is treated as missing and
recomputed, never read as data; :func:`read_points` / :func:`read_levels` report such a file by
a warning and leave it out, and raise on a path that is not a store.  Rerunning the same sweep
computes only what is missing.

**One writer.** A sweep holds an exclusive lock (``flock`` on ``<store>/.lock``) from before it
reads the manifest to its end; a second writer is refused at once with the holder's host, pid
and start time.  The kernel drops the lock when its holder dies, so a killed sweep's store is
taken over by the next run, which removes the dead writer's temporary files.  (``flock`` needs a
local file system or NFSv4; readers take no lock.)  A store written with other settings, or
whose rows were computed by another code version, is refused before anything is computed
(``mix_code=True``, ``--mix-code``, adds this code's rows; ``--status`` lists the versions).
Read a store with :func:`read_points` / :func:`read_levels`, or directly with
``pandas.read_parquet``, ``pyarrow.dataset`` or ``dask.dataframe.read_parquet`` on
``points/`` or ``levels/`` (unchecked): every column (α, σ, H0 included) is inside the files.

**Cluster faults.** A scheduler given by address must answer within ``connect_timeout`` before
the store is touched; losing it during a run, or having no worker for ``worker_timeout``
seconds, ends the run with :class:`ClusterError`; the store keeps every finished task.

**The paper's grid** (:func:`paper_grid`): α_i = 2^i, σ_j = 2^j, i, j ∈ {−4..4}, and per pair 170
energies: 40 spread uniformly over [H1, H4) and 130 above H4 in unit steps.  The paper does not
give them exactly; the energies it quotes for α = 1, σ = 8 (16.025 and 19.025) fit
``H1 + 0.025 + k (H4 − H1)/40`` (k = 0..39) and ``H4 + 0.025 + k`` (k = 0..129), which we take.
The offset keeps H1 itself out (its section is a single point) and every level off the critical
energies H1..H4.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import json
import math
import os
import platform
import secrets
import socket
import subprocess
import sys
import time
import warnings
from functools import cache
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import _validate
from .config import get_profile
from .indicators import INDICATORS, chaos_indicators
from .model import DoublePendulum
from .section import sample_section
from .threshold import SINGLE_PEAK_DELTA, classify

__all__ = [
    "Level", "SweepSettings", "paper_energies", "paper_grid", "make_grid", "task_seed", "task_points",
    "run_task", "Store", "run_sweep", "sweep_status", "read_complete_levels", "study_cost", "read_points", "read_levels", "compare_stores",
    "PAPER_ALPHAS", "PAPER_SIGMAS", "ENERGY_OFFSET", "SALI_COLUMNS", "code_version", "StoreError", "ClusterError",
]

PAPER_ALPHAS = tuple(2.0**i for i in range(-4, 5))
PAPER_SIGMAS = tuple(2.0**j for j in range(-4, 5))
ENERGY_OFFSET = 0.025
_SEED_VERSION = 1  # a word of every task seed: changing it changes every point
_FORMAT = 2  # stores of format 2 carry a content hash in every file and the code that wrote them
POINT_COLUMNS = ["alpha", "sigma", "energy", "chunk", "index", "theta1", "p1", "LD", "D", "R", "C", "S",
                 "n_dirs", "energy_drift", "status", "nfev"]
SALI_COLUMNS = ["SALI", "chaotic_SALI", "SALI_status", "SALI_nfev"]  # with SweepSettings.sali_t_final
SINGLE_PEAK = "whole"  # the single-peak rule of every level summary (ldpend.threshold), with SINGLE_PEAK_DELTA


@dataclass(frozen=True, order=True)
class Level:
    """One energy level of one pendulum."""

    alpha: float
    sigma: float
    energy: float

    def __post_init__(self):
        # one level, one path: Level(1, 8, 3) is Level(1.0, 8.0, 3.0), with the same name
        for field in ("alpha", "sigma", "energy"):
            value = getattr(self, field)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value):
                raise ValueError(f"Level {field} must be a finite number, got {value!r}")
            object.__setattr__(self, field, float(value))

    @property
    def name(self) -> str:
        return f"alpha_{self.alpha!r}/sigma_{self.sigma!r}/energy_{self.energy!r}"


@dataclass(frozen=True)
class SweepSettings:
    """Everything that determines a sweep's numbers; a store holds one set of settings."""

    tau: float = 700.0
    rtol: float = 1e-8
    atol: float = 1e-8
    spacing: float = 1e-4
    p: float = 0.5
    mode: str = "fast"
    angles: str = "wrapped"
    n_points: int = 400
    chunk_size: int = 50
    seed: int = 0
    profile: str = "book"
    sali_t_final: float | None = None

    def __post_init__(self):
        _validate.positive_scalar("tau", self.tau)
        _validate.tolerance("rtol", self.rtol)
        _validate.tolerance("atol", self.atol)
        _validate.spacing(self.spacing)
        _validate.ld_exponent(self.p)
        from .descriptors import ANGLE_MODES, LD_MODES

        if self.mode not in LD_MODES:
            raise ValueError(f"mode must be one of {LD_MODES}, got {self.mode!r}")
        if self.angles not in ANGLE_MODES:
            raise ValueError(f"angles must be one of {ANGLE_MODES}, got {self.angles!r}")
        _validate.positive_int("n_points", self.n_points)
        _validate.positive_int("chunk_size", self.chunk_size)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.sali_t_final is not None:
            _validate.positive_scalar("sali_t_final", self.sali_t_final)

    @classmethod
    def from_profile(cls, profile=None, **overrides) -> "SweepSettings":
        """Settings with the ensemble sizes of a profile (:mod:`ldpend.config`), overridable."""
        prof = get_profile(profile)
        base = {"n_points": prof.n_points, "chunk_size": prof.chunk_size, "profile": prof.name}
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)

    def as_dict(self) -> dict:
        d = asdict(self)
        if d["sali_t_final"] is None:  # a sweep of the LD indicators alone: its settings name no SALI
            del d["sali_t_final"]
        return d

    @property
    def digest(self) -> str:
        """Short hash of the settings, stamped on every file of the store."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def n_chunks(self) -> int:
        return (self.n_points + self.chunk_size - 1) // self.chunk_size

    def chunk_length(self, chunk: int) -> int:
        return min(self.chunk_size, self.n_points - chunk * self.chunk_size)


def paper_energies(pend: DoublePendulum, n_below: int = 40, n_above: int = 130,
                   offset: float = ENERGY_OFFSET) -> np.ndarray:
    """The paper's energy levels for one pendulum (module docstring): ``n_below`` in [H1, H4), ``n_above`` above."""
    n_below = _validate.positive_int("n_below", n_below)
    if isinstance(n_above, bool) or not isinstance(n_above, (int, np.integer)) or n_above < 0:
        raise ValueError(f"n_above must be an integer >= 0, got {n_above!r}")
    offset = _validate.positive_scalar("offset", offset)
    h1, _, _, h4 = pend.critical_energies()
    below = h1 + offset + np.arange(n_below) * (h4 - h1) / n_below
    above = h4 + offset + np.arange(n_above, dtype=float)
    return np.round(np.concatenate([below, above]), 12)


def make_grid(alphas, sigmas, energies=None, *, n_below=40, n_above=130) -> list[Level]:
    """All levels of a grid: every (α, σ) pair, with the paper's energies or the ones given.

    ``energies``: None for :func:`paper_energies` of each pair, or a sequence used for every pair
    (each must be above that pair's H1).
    """
    alphas = [float(_validate.positive_scalar("alpha", a)) for a in np.atleast_1d(alphas)]
    sigmas = [float(_validate.positive_scalar("sigma", s)) for s in np.atleast_1d(sigmas)]
    if not alphas or not sigmas:
        raise ValueError("the grid is empty: give at least one alpha and one sigma")
    levels = []
    for a in alphas:
        for s in sigmas:
            pend = DoublePendulum(a, s)
            if energies is None:
                es = paper_energies(pend, n_below, n_above)
            else:
                es = np.atleast_1d(np.asarray(energies, dtype=float))
                if es.size == 0:
                    raise ValueError("the grid is empty: energies holds no value")
                for e in es:
                    pend.check_energy(float(e), name=f"energy (for alpha={a}, sigma={s})")
            levels.extend(Level(a, s, float(e)) for e in es)
    return sorted(set(levels))


def paper_grid(n_below=40, n_above=130) -> list[Level]:
    """The paper's full grid: 81 (α, σ) pairs × 170 energies = 13,770 levels."""
    return make_grid(PAPER_ALPHAS, PAPER_SIGMAS, None, n_below=n_below, n_above=n_above)


def task_seed(seed: int, level: Level, chunk: int) -> int:
    """The seed of one task's points, derived from (seed, α, σ, H0, chunk) by ``SeedSequence``."""
    bits = np.array([level.alpha, level.sigma, level.energy], dtype=np.float64).view(np.uint64)
    words = [int(seed), *(int(b) for b in bits), int(chunk), _SEED_VERSION]
    state = np.random.SeedSequence(words).generate_state(2, dtype=np.uint32)
    return int(state[0]) << 32 | int(state[1])


def task_points(settings: SweepSettings, level: Level, chunk: int) -> np.ndarray:
    """The (theta1, p1) points of one task, shape (m, 2)."""
    pend = DoublePendulum(level.alpha, level.sigma)
    return sample_section(pend, level.energy, settings.chunk_length(chunk), task_seed(settings.seed, level, chunk))


def run_task(settings: SweepSettings, level: Level, chunk: int) -> pd.DataFrame:
    """Compute one task (on a worker): the indicators of its points, one row per point."""
    import numba

    numba.set_num_threads(1)  # one task per worker process and core
    t0 = time.perf_counter()
    pend = DoublePendulum(level.alpha, level.sigma)
    pts = task_points(settings, level, chunk)
    df = chaos_indicators(pend, level.energy, pts[:, 0], pts[:, 1], tau=settings.tau, spacing=settings.spacing,
                          rtol=settings.rtol, atol=settings.atol, p=settings.p, mode=settings.mode,
                          angles=settings.angles)
    df.insert(0, "index", np.arange(len(df), dtype=np.int64) + chunk * settings.chunk_size)
    df.insert(0, "chunk", np.int64(chunk))
    df.insert(0, "energy", level.energy)
    df.insert(0, "sigma", level.sigma)
    df.insert(0, "alpha", level.alpha)
    df = df[POINT_COLUMNS].reset_index(drop=True)
    if settings.sali_t_final is not None:  # the classical reference for the same points
        from .sali import sali

        ref = sali(pend, level.energy, pts[:, 0], pts[:, 1], t_final=settings.sali_t_final)
        df["SALI"] = ref["SALI"].to_numpy()
        df["chaotic_SALI"] = ref["chaotic"].array
        df["SALI_status"] = ref["status"].to_numpy()
        df["SALI_nfev"] = ref["nfev"].to_numpy()
    df.attrs = {"seconds": time.perf_counter() - t0}
    return df


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _provenance() -> dict:
    import numba

    from . import __version__

    return {"ldpend": __version__, "git_commit": _git_commit(), "python": platform.python_version(),
            "numba": numba.__version__, "numpy": np.__version__, "machine": platform.machine(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


# The modules whose code decides a task's rows (its points, their LDs and indicators).
_ROW_MODULES = ("model", "section", "_trig", "integrate", "_dop853_coefficients", "fast", "_quadrature",
                "descriptors", "indicators")


def _code_digest(source: str) -> str:
    """Hash of Python source without its comments, docstrings and layout (its AST)."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree).encode()).hexdigest()


@cache
def code_version(mode: str = "fast", sali: bool = False) -> str:
    """The code that computes a sweep's rows in ``mode``: ldpend's version, a source hash, heyoka's version.

    The hash covers the modules that compute a task's rows (model, sampling, integrators, LD,
    indicators) and the task functions of this module, as syntax trees: editing a comment or a
    docstring keeps it, any change of code changes it.  The fast mode adds heyoka's version
    (its Taylor integrator computes the flow); ``sali=True`` (a sweep with SALI labels) adds the
    SALI module.  A store records the versions that wrote it and
    refuses to mix in rows of another one unless asked (:func:`run_sweep`, ``mix_code``).
    """
    import importlib

    from . import __version__

    h = hashlib.sha256()
    for name in _ROW_MODULES + (("sali",) if sali else ()):
        h.update(_code_digest(inspect.getsource(importlib.import_module(f"ldpend.{name}"))).encode())
    for fn in (task_seed, task_points, run_task):
        h.update(_code_digest(inspect.getsource(fn)).encode())
    text = f"ldpend {__version__} code {h.hexdigest()[:12]}"
    if mode == "fast":
        try:
            from importlib.metadata import version

            text += f" heyoka {version('heyoka')}"
        except Exception:  # heyoka missing: the fast mode raises its own clear error when run
            text += " heyoka missing"
    return text


class StoreError(ValueError):
    """A store cannot be used as asked (held by another writer, other settings, other code, not a store)."""


def _content_hash(table, metadata: dict) -> str:
    """SHA-256 of a table's column names and values and its metadata (independent of the Parquet encoding).

    ``metadata`` is the schema's key-value metadata; the hash's own key is left out.
    """
    h = hashlib.sha256()
    for key in sorted(k for k in metadata if k not in (b"ldpend_sha256", b"ARROW:schema")):
        h.update(key + b"\0" + metadata[key] + b"\0")
    for name, column in zip(table.column_names, table.columns):
        values = column.to_numpy()
        h.update(name.encode())
        if values.dtype.kind in "biuf":
            values = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("<"))
            h.update(values.dtype.str.encode())
            h.update(values.tobytes())
        else:
            h.update(json.dumps([None if v is None else str(v) for v in values.tolist()]).encode())
    return h.hexdigest()


def _parse_name(rel: Path):
    """(Level, chunk) of a data file from its path below ``points/`` or ``levels/`` (None if not a data name).

    ``alpha_A/sigma_S/energy_E.parquet`` -> (level, "all"); ``.../energy_E/chunk_00003.parquet`` -> (level, 3);
    ``alpha_A/sigma_S.parquet`` -> ((A, S), None).
    """
    parts = rel.parts
    try:
        if len(parts) == 2 and parts[0].startswith("alpha_") and parts[1].startswith("sigma_"):
            return (float(parts[0][6:]), float(parts[1][6:-len(".parquet")])), None
        if len(parts) == 3:
            a, s, e = parts
            return Level(float(a[6:]), float(s[6:]), float(e[7:-len(".parquet")])), "all"
        if len(parts) == 4 and parts[3].startswith("chunk_"):
            a, s, e, c = parts
            return Level(float(a[6:]), float(s[6:]), float(e[7:])), int(c[6:-len(".parquet")])
    except ValueError:
        return None
    return None


class _Lock:
    """An exclusive ``flock`` on ``<store>/.lock``; the kernel releases it when its holder dies."""

    def __init__(self, store_path: Path):
        self.path = store_path / ".lock"
        self.fd = None

    def acquire(self):
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 4096).decode(errors="replace").strip()
            os.close(fd)
            try:
                who = json.loads(holder)
                who = f"pid {who['pid']} on {who['host']}, started {who['started']}"
            except (ValueError, KeyError, TypeError):
                who = "another process"
            raise StoreError(f"the store {str(self.path.parent)!r} is being written by {who}; wait for it to "
                             "finish (or stop it) and rerun: one writer per store") from None
        os.ftruncate(fd, 0)  # a lock left by a killed writer is free again: take it over
        os.write(fd, json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                 "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode())
        os.fsync(fd)
        self.fd = fd

    def release(self):
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the flock
            self.fd = None


class Store:
    """A sweep's results on disk (layout in the module docstring).

    Every data file carries in its Parquet metadata a stamp naming its level, chunk and the
    settings' digest, the SHA-256 of its contents and the code version that computed it; a file
    whose stamp, row count or hash does not match what its path promises is never read as data.
    """

    def __init__(self, path, settings: SweepSettings, *, format: int = _FORMAT):
        self.path = Path(path)
        self.settings = settings
        self.format = format
        self._lock = None

    # -- opening ------------------------------------------------------------------
    @classmethod
    def open(cls, path, settings: SweepSettings | None = None, *, create: bool = True,
             write: bool = False) -> "Store":
        """Open a store; create it for ``settings`` if absent; refuse other settings.

        ``write=True`` takes the store's lock first (refused at once, naming the holder, while
        another process writes it) and holds it until :meth:`close`; leftover temporary files of
        a killed writer are removed.  Without ``write`` the store is only read.
        """
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise StoreError(f"--store {str(path)!r} is a file, not a store directory; give a directory")
        manifest = path / "manifest.json"
        if not manifest.exists():
            if settings is None or not create:
                raise StoreError(f"no sweep store at {str(path)!r} (no manifest.json)")
            if path.exists() and any(p.name != ".lock" for p in path.iterdir()):
                raise StoreError(f"{str(path)!r} exists, is not empty and is not a sweep store; use another path")
        if write:
            try:
                path.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StoreError(f"cannot create the store {str(path)!r}: {exc.strerror}") from None
            if not os.access(path, os.W_OK):
                raise StoreError(f"the store {str(path)!r} is not writable; give a writable --store")
            lock = _Lock(path)
            lock.acquire()
            try:
                store = cls._open_locked(path, settings, create)
            except BaseException:
                lock.release()
                raise
            store._lock = lock
            for tmp in path.rglob("*.tmp"):  # torn writes of a killed writer: this process alone writes now
                tmp.unlink(missing_ok=True)
            return store
        return cls._open_locked(path, settings, create)

    @classmethod
    def _open_locked(cls, path, settings, create):
        manifest = path / "manifest.json"
        if manifest.exists():
            try:
                meta = json.loads(manifest.read_text())
                stored = SweepSettings(**meta["settings"])
            except (ValueError, KeyError, TypeError) as exc:
                raise StoreError(f"{str(manifest)!r} is not a valid ldpend sweep manifest: {exc}") from None
            if settings is not None and stored != settings:
                diff = {k: (v, getattr(settings, k)) for k, v in stored.as_dict().items()
                        if getattr(settings, k) != v}
                raise StoreError(f"the store {str(path)!r} was written with other settings "
                                 f"(stored, requested): {diff}; use another store")
            return cls(path, stored, format=int(meta.get("format", 1)))
        if settings is None or not create:
            raise StoreError(f"no sweep store at {str(path)!r} (no manifest.json)")
        store = cls(path, settings)
        store._write_manifest({"format": _FORMAT, "settings": settings.as_dict(), "digest": settings.digest,
                               "provenance": _provenance(), "codes": [], "grids": []})
        return store

    def close(self):
        """Release the writer's lock (if this store holds it)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _require_writer(self, summaries: bool = False):
        if self._lock is None:
            raise StoreError(f"the store {str(self.path)!r} was opened for reading; open it with write=True")
        if self.format < _FORMAT and not summaries:
            raise StoreError(f"the store {str(self.path)!r} has an older format ({self.format}: no content "
                             "hashes, no code versions); it can be read, not extended: use a new store")

    def _tmp_name(self, path: Path) -> Path:
        return path.with_name(f"{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")

    def _write_manifest(self, meta: dict):
        tmp = self._tmp_name(self.path / "manifest.json")
        tmp.write_text(json.dumps(meta, indent=1))
        os.replace(tmp, self.path / "manifest.json")

    @property
    def manifest(self) -> dict:
        return json.loads((self.path / "manifest.json").read_text())

    def codes(self) -> list[str]:
        """The code versions (:func:`code_version`) that have written rows to the store."""
        return list(self.manifest.get("codes", []))

    def admit_code(self, code: str, mix: bool = False):
        """Record ``code`` as a writer of rows; refuse a second code version unless ``mix``."""
        self._require_writer()
        meta = self.manifest
        codes = meta.setdefault("codes", [])
        if code in codes:
            return
        if codes and not mix:
            raise StoreError(f"the store {str(self.path)!r} holds rows computed by {'; '.join(codes)}; this is "
                             f"{code}: its rows would mix two code versions. Use a new store, or allow the "
                             "mix (--mix-code, run_sweep(mix_code=True))")
        codes.append(code)
        self._write_manifest(meta)

    def record_grid(self, levels: list[Level]):
        """Remember the levels requested (for ``--status``), with this run's provenance."""
        self._require_writer()
        meta = self.manifest
        entry = sorted([lv.alpha, lv.sigma, lv.energy] for lv in levels)
        if entry not in [g["levels"] for g in meta["grids"]]:
            meta["grids"].append({"levels": entry, "provenance": _provenance()})
            self._write_manifest(meta)

    def requested_levels(self) -> list[Level]:
        return sorted({Level(*x) for g in self.manifest["grids"] for x in g["levels"]})

    # -- files --------------------------------------------------------------------
    def chunk_path(self, level: Level, chunk: int) -> Path:
        return self.path / "points" / level.name / f"chunk_{chunk:05d}.parquet"

    def level_path(self, level: Level) -> Path:
        return self.path / "levels" / f"{level.name}.parquet"

    def pair_path(self, level: Level) -> Path:
        """The summaries of all finished levels of the level's (alpha, sigma) in one file
        (written by :meth:`compact_summaries`)."""
        return self.path / "levels" / f"{Path(level.name).parent}.parquet"

    def _pair_stamp(self, alpha: float, sigma: float) -> bytes:
        return json.dumps({"alpha": alpha, "sigma": sigma, "summaries": True,
                           "digest": self.settings.digest}, sort_keys=True).encode()

    def read_pair(self, level: Level) -> pd.DataFrame | None:
        """The merged summaries of the level's (alpha, sigma), or None if absent or invalid."""
        path = self.pair_path(level)
        key = (path, path.stat().st_mtime_ns if path.exists() else None)
        cache = self.__dict__.setdefault("_pair_cache", {})
        if key not in cache:
            cache.clear()
            cache[key] = self._read_valid(path, self._pair_stamp(level.alpha, level.sigma), None)
        return cache[key]

    def compact_summaries(self, level: Level):
        """Merge the one-row summary files of the level's (alpha, sigma) into one file.

        The merged file (old merged rows plus every valid single-level file) is written
        atomically before any single-level file is removed; readers drop duplicate rows, so a
        crash in between loses nothing and counts nothing twice.  Invalid single-level files
        (torn, foreign) are removed with the others.
        """
        self._require_writer()
        folder = self.path / "levels" / Path(level.name).parent
        merged = self.read_pair(level)
        parts = [] if merged is None else [merged]
        files = []
        for f in sorted(folder.glob("energy_*.parquet")) if folder.exists() else []:
            lv = Level(level.alpha, level.sigma, float(f.stem[len("energy_"):]))
            df = self._read_valid(f, self._stamp(lv, None), 1)
            if df is not None:
                parts.append(df)
            files.append(f)  # an invalid one is garbage: its level is in the merged file or recomputed
        if not files:
            return
        table = pd.concat(parts, ignore_index=True).drop_duplicates(["alpha", "sigma", "energy"])
        table = table.sort_values("energy", kind="stable").reset_index(drop=True)
        self._write(table, self.pair_path(level), self._pair_stamp(level.alpha, level.sigma))
        for f in files:
            f.unlink()
        try:
            folder.rmdir()
        except OSError:
            pass

    def compact_path(self, level: Level) -> Path:
        """All points of a finished level in one file (written by :meth:`compact_level`)."""
        return self.path / "points" / f"{level.name}.parquet"

    def _stamp(self, level: Level, chunk: int | str | None) -> bytes:
        return json.dumps({"alpha": level.alpha, "sigma": level.sigma, "energy": level.energy, "chunk": chunk,
                           "digest": self.settings.digest}, sort_keys=True).encode()

    def _write(self, df: pd.DataFrame, path: Path, stamp: bytes, extra: dict | None = None,
               summaries: bool = False):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._require_writer(summaries)
        table = pa.Table.from_pandas(df, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[b"ldpend_task"] = stamp
        meta[b"ldpend_settings"] = json.dumps(self.settings.as_dict(), sort_keys=True).encode()
        for k, v in (extra or {}).items():
            meta[k.encode()] = json.dumps(v).encode()
        meta[b"ldpend_sha256"] = _content_hash(table, meta).encode()
        table = table.replace_schema_metadata(meta)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self._tmp_name(path)
        try:
            pq.write_table(table, tmp, compression="zstd")
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def _check(self, path: Path, stamp: bytes, n_rows: int | None):
        """``(DataFrame, None)`` if the file at ``path`` is what ``stamp`` says, else ``(None, reason)``."""
        import pyarrow.parquet as pq

        if not path.exists():
            return None, "missing"
        try:
            table = pq.read_table(path)
        except Exception as exc:  # truncated, corrupt, not parquet: recompute
            return None, f"unreadable ({type(exc).__name__})"
        meta = table.schema.metadata or {}
        if meta.get(b"ldpend_task") != stamp:
            return None, "stamped for another level, chunk or settings"
        if n_rows is not None and table.num_rows != n_rows:
            return None, f"{table.num_rows} rows where {n_rows} belong"
        if self.format >= 2:
            try:
                ok = meta.get(b"ldpend_sha256") == _content_hash(table, meta).encode()
            except Exception:
                ok = False
            if not ok:
                return None, "content does not match its SHA-256 (corrupted)"
        try:
            return table.to_pandas(), None
        except Exception as exc:  # a legacy file's pandas metadata torn
            return None, f"unreadable ({type(exc).__name__})"

    def _read_valid(self, path: Path, stamp: bytes, n_rows: int | None) -> pd.DataFrame | None:
        return self._check(path, stamp, n_rows)[0]

    def read_compacted(self, level: Level) -> pd.DataFrame | None:
        """All rows of a compacted level, or None if absent or invalid."""
        return self._read_valid(self.compact_path(level), self._stamp(level, "all"), self.settings.n_points)

    def read_chunk(self, level: Level, chunk: int) -> pd.DataFrame | None:
        """The rows of a finished task (from its own file or the compacted level), or None."""
        df = self._read_valid(self.chunk_path(level, chunk), self._stamp(level, chunk),
                              self.settings.chunk_length(chunk))
        if df is not None:
            return df
        whole = self.read_compacted(level)
        if whole is None:
            return None
        return whole[whole["chunk"] == chunk].reset_index(drop=True)

    def done_chunks(self, level: Level) -> set[int]:
        """The chunks of a level whose rows are stored and valid."""
        if self.read_compacted(level) is not None:
            return set(range(self.settings.n_chunks))
        return {c for c in range(self.settings.n_chunks)
                if self._read_valid(self.chunk_path(level, c), self._stamp(level, c),
                                    self.settings.chunk_length(c)) is not None}

    def compact_level(self, level: Level, seconds: float = math.nan):
        """Replace a finished level's chunk files by one file (Parquet's per-file overhead is ~15 kB).

        The compacted file is written atomically before any chunk file is removed, so a crash in
        between leaves both, and readers prefer the compacted file.
        """
        import shutil

        parts = [self.read_chunk(level, c) for c in range(self.settings.n_chunks)]
        if any(p is None for p in parts):
            raise ValueError(f"level {level} is not finished")
        codes = sorted({self._file_code(self.chunk_path(level, c)) for c in range(self.settings.n_chunks)} - {None})
        self._write(pd.concat(parts, ignore_index=True), self.compact_path(level), self._stamp(level, "all"),
                    {"ldpend_provenance": _provenance(), "ldpend_seconds": seconds, "ldpend_code": codes})
        shutil.rmtree(self.path / "points" / level.name, ignore_errors=True)

    def write_chunk(self, level: Level, chunk: int, df: pd.DataFrame, seconds: float = math.nan,
                    code: str | None = None):
        self._write(df, self.chunk_path(level, chunk), self._stamp(level, chunk),
                    {"ldpend_provenance": _provenance(), "ldpend_seconds": seconds,
                     "ldpend_code": [code or code_version(self.settings.mode, self.settings.sali_t_final is not None)]})

    @staticmethod
    def _file_code(path: Path):
        import pyarrow.parquet as pq

        try:
            meta = pq.read_schema(path).metadata or {}
            codes = json.loads(meta.get(b"ldpend_code", b"null"))
        except Exception:
            return None
        return None if not codes else "; ".join(codes)

    def level_done(self, level: Level) -> bool:
        if self._read_valid(self.level_path(level), self._stamp(level, None), 1) is not None:
            return True
        pair = self.read_pair(level)
        return pair is not None and bool(np.any(pair["energy"].to_numpy() == level.energy))

    def level_points(self, level: Level) -> pd.DataFrame:
        """All stored rows of a finished level (raises ``ValueError`` if a chunk is missing)."""
        parts = [self.read_chunk(level, c) for c in range(self.settings.n_chunks)]
        if any(p is None for p in parts):
            raise ValueError(f"level {level} is not finished")
        return pd.concat(parts, ignore_index=True)

    def summary_row(self, level: Level, table: pd.DataFrame, seconds: float = math.nan) -> dict:
        """A finished level's summary: each indicator's threshold, modality and chaotic fraction.

        Every indicator gets its own histogram threshold (:func:`ldpend.threshold.classify`, single
        peaks by the ``whole`` rule at :data:`ldpend.threshold.SINGLE_PEAK_DELTA`); the row names
        the rule in ``rule_single_peak`` and ``rule_delta``, so summaries of another rule are known.
        """
        table = table.copy()
        table.attrs["spacing"] = self.settings.spacing
        res = classify(table, spacing=self.settings.spacing, delta=SINGLE_PEAK_DELTA, single_peak=SINGLE_PEAK)
        row = {"alpha": level.alpha, "sigma": level.sigma, "energy": level.energy, "n_points": len(table),
               "n_failed": int((table["status"] != 0).sum()), "nfev": int(table["nfev"].sum()),
               "seconds": seconds}
        if "chaotic_SALI" in table.columns:
            ok = table["SALI_status"].to_numpy() == 0
            row["n_SALI"] = int(ok.sum())
            row["fraction_SALI"] = float(np.mean(table["chaotic_SALI"].to_numpy(dtype=bool, na_value=False)[ok])) \
                if ok.any() else math.nan
        for name in INDICATORS:
            th = res.thresholds[name]
            row[f"fraction_{name}"] = res.fractions[name]
            row[f"threshold_{name}"] = th.threshold
            row[f"log10_threshold_{name}"] = th.log10_threshold
            row[f"modality_{name}"] = th.modality
        row["rule_single_peak"] = SINGLE_PEAK
        row["rule_delta"] = SINGLE_PEAK_DELTA
        return row

    def summarize_level(self, level: Level, seconds: float = math.nan) -> pd.DataFrame:
        """Classify a finished level (:meth:`summary_row`) and write its summary row."""
        df = pd.DataFrame([self.summary_row(level, self.level_points(level), seconds)])
        self._write(df, self.level_path(level), self._stamp(level, None))
        return df

    def reclassify(self, progress: bool = False) -> int:
        """Rewrite the summaries of every finished level from its stored points with today's rule.

        The points are not touched; each (alpha, sigma) gets one new file of summaries, written
        atomically before the single-level files are removed, and each level keeps its recorded
        ``seconds``.  Allowed on stores of the older format too (only summaries are written).
        Returns the number of levels reclassified.
        """
        self._require_writer(summaries=True)
        old = read_levels(self.path, check_rule=False)
        seconds = {(r.alpha, r.sigma, r.energy): r.seconds for r in old.itertuples()} if len(old) else {}
        pairs = {}
        for lv in self.requested_levels():
            pairs.setdefault((lv.alpha, lv.sigma), []).append(lv)
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(map(len, pairs.values())), unit="level", desc="reclassify", disable=not progress,
                   file=sys.stderr)
        n = 0
        for (alpha, sigma), levels in pairs.items():
            rows = []
            for lv in levels:
                bar.update(1)
                try:
                    table = self.level_points(lv)
                except ValueError:  # not finished: the sweep summarises it when it is
                    continue
                sec = seconds.get((lv.alpha, lv.sigma, lv.energy), math.nan)
                rows.append(self.summary_row(lv, table, self.chunk_seconds(lv) if math.isnan(sec) else sec))
            if not rows:
                continue
            first = levels[0]
            self._write(pd.DataFrame(rows), self.pair_path(first), self._pair_stamp(alpha, sigma),
                        summaries=True)
            folder = self.path / "levels" / Path(first.name).parent
            for f in sorted(folder.glob("energy_*.parquet")) if folder.exists() else []:
                f.unlink()
            try:
                folder.rmdir()
            except OSError:
                pass
            n += len(rows)
        bar.close()
        return n

    def chunk_seconds(self, level: Level) -> float:
        import pyarrow.parquet as pq

        if self.read_compacted(level) is not None:
            meta = pq.read_schema(self.compact_path(level)).metadata or {}
            return float(json.loads(meta.get(b"ldpend_seconds", b"NaN")))
        total = 0.0
        for c in range(self.settings.n_chunks):
            meta = pq.read_schema(self.chunk_path(level, c)).metadata or {}
            total += float(json.loads(meta.get(b"ldpend_seconds", b"NaN")))
        return total

    # -- reading a whole store ------------------------------------------------------
    def read_folder(self, kind: str) -> pd.DataFrame | None:
        """Every valid file of ``points/`` or ``levels/``, concatenated (None if there is none).

        Each file is checked against what its path promises (level, chunk, settings, row count,
        content hash); a file that fails is reported by a warning and left out, never served.
        A level's compacted file is preferred to its chunk files when both exist (a crash
        during compaction), so no point is read twice.
        """
        folder = self.path / kind

        def listing():
            files = sorted(folder.rglob("*.parquet")) if folder.exists() else []
            return [f for f in files
                    if not (f.name.startswith("chunk_") and (f.parent.parent / f"{f.parent.name}.parquet").exists())]

        def read(f):
            what = _parse_name(f.relative_to(folder))
            if what is None:
                return None, "not a file name of the store's layout"
            key, chunk = what
            if kind == "levels":
                if chunk is None:
                    return self._check(f, self._pair_stamp(*key), None)
                if chunk != "all":
                    return None, "not a file name of the store's layout"
                return self._check(f, self._stamp(key, None), 1)
            if chunk is None:
                return None, "not a file name of the store's layout"
            n = self.settings.n_points if chunk == "all" else self.settings.chunk_length(chunk)
            if chunk != "all" and not 0 <= chunk < self.settings.n_chunks:
                return None, "a chunk beyond the store's settings"
            return self._check(f, self._stamp(key, chunk), n)

        return _read_files(listing, read)


class ClusterError(RuntimeError):
    """The Dask cluster of a sweep cannot be reached or was lost; the store keeps every finished task."""


def _client(scheduler, n_workers, connect_timeout):
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=connect_timeout), None
        except (OSError, TimeoutError) as exc:  # a wrong address: the user's mistake, told before any work
            raise ValueError(f"--scheduler {scheduler}: no Dask scheduler answered within {connect_timeout:g} s "
                             f"({type(exc).__name__}); check the address and that the scheduler runs") from None
    n = n_workers or os.cpu_count() or 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=40)
    return Client(cluster), cluster


def _gather(client, futures, on_result, *, scheduler, worker_timeout, poll=1.0):
    """Hand each finished task to ``on_result`` as it completes; stop on a lost cluster.

    Raises :class:`ClusterError` when the scheduler is lost, or when no worker has been
    connected for ``worker_timeout`` seconds while tasks remain.
    """
    from concurrent.futures import CancelledError

    where = f"the Dask scheduler at {scheduler}" if scheduler else "the local Dask cluster"
    resume = "every finished task is in the store: rerun the same command to resume"
    pending = set(futures)
    alone_since = None
    while pending:
        progressed = False
        try:
            if client.status != "running":
                raise CancelledError("the client is not connected")
            for fut in [f for f in pending if f.done()]:  # polled: no wait left pending on Dask's loop
                try:  # the result lives on a worker that may have died since: then it is recomputed
                    result = fut.result(timeout=poll)
                except TimeoutError:
                    continue
                pending.discard(fut)
                on_result(futures.pop(fut), result)  # the future is dropped: its worker frees the result
                progressed = True
        except (CancelledError, OSError) as exc:  # the scheduler went away and took the tasks with it
            if isinstance(exc, CancelledError) or type(exc).__module__.startswith("distributed"):
                raise ClusterError(f"lost {where}; {resume} once the scheduler is back") from None
            raise
        if progressed:
            alone_since = None
            continue
        try:
            n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
        except Exception:
            raise ClusterError(f"lost {where}; {resume}") from None
        if n_workers:
            alone_since = None
        elif alone_since is None:
            alone_since = time.monotonic()
        elif time.monotonic() - alone_since > worker_timeout:
            raise ClusterError(f"{where} has had no worker for {worker_timeout:g} s with {len(pending)} tasks "
                               f"left; {resume} once workers are back")
        time.sleep(poll)


def run_sweep(path, levels, settings: SweepSettings, *, executor="dask", scheduler=None, n_workers=None,
              progress=True, log=None, mix_code=False, connect_timeout=10.0, worker_timeout=120.0) -> pd.DataFrame:
    """Run (or resume) a sweep over ``levels`` into the store at ``path``; return the level summaries.

    Parameters
    ----------
    path : str or Path
        The store directory (created if absent; refused if written with other settings, or while
        another process writes it).
    levels : list of Level
        From :func:`make_grid` or :func:`paper_grid`.
    settings : SweepSettings
    executor : {"dask", "serial"}
        Dask (a local cluster unless ``scheduler`` is given) or this process.
    scheduler : str, optional
        Address of a running Dask scheduler; it must answer within ``connect_timeout`` seconds,
        before the store is touched.
    n_workers : int, optional
        Workers of the local cluster (default: one per core).
    progress : bool
        Progress bar (points done, time left) on stderr.
    log : callable, optional
        Receives one-line messages (default: print to stderr).
    mix_code : bool
        Add rows computed by this code (:func:`code_version`) to a store that holds rows of
        another code version (refused by default).
    connect_timeout, worker_timeout : float
        Seconds to wait for the scheduler, and for a worker while none is connected; past them
        the run stops with :class:`ClusterError`, the store resumable.
    """
    from tqdm import tqdm

    say = log or (lambda msg: print(msg, file=sys.stderr))
    if executor not in ("dask", "serial"):
        raise ValueError(f"executor must be 'dask' or 'serial', got {executor!r}")
    connect_timeout = _validate.positive_scalar("connect_timeout", connect_timeout)
    worker_timeout = _validate.positive_scalar("worker_timeout", worker_timeout)
    levels = sorted(set(levels))
    if not levels:
        raise ValueError("the grid is empty: nothing to sweep")
    for lv in levels:
        DoublePendulum(lv.alpha, lv.sigma).check_energy(lv.energy)
    client = cluster = None
    if executor == "dask" and scheduler is not None:  # an unreachable scheduler is refused before the store is made
        client, cluster = _client(scheduler, n_workers, connect_timeout)
    try:
        with Store.open(path, settings, write=True) as store:
            return _run(store, levels, settings, executor, client, scheduler, n_workers, connect_timeout,
                        worker_timeout, progress, say, mix_code, tqdm)
    finally:
        if client is not None:
            client.close()


def _run(store, levels, settings, executor, client, scheduler, n_workers, connect_timeout, worker_timeout,
         progress, say, mix_code, tqdm):
    done_before = {lv: store.done_chunks(lv) for lv in levels}
    todo = [(lv, c) for lv in levels for c in range(settings.n_chunks) if c not in done_before[lv]]
    code = code_version(settings.mode, settings.sali_t_final is not None)
    if todo:
        store.admit_code(code, mix_code)
    store.record_grid(levels)
    remaining = {lv: sum(1 for l2, _ in todo if l2 == lv) for lv in levels}
    n_total = len(levels) * settings.n_points
    n_todo = sum(settings.chunk_length(c) for _, c in todo)
    say(f"sweep {store.path}: {len(levels)} levels x {settings.n_points} points; "
        f"{n_total - n_todo} points already stored, {n_todo} to compute in {len(todo)} tasks")

    def finish_level(lv):
        seconds = store.chunk_seconds(lv)
        if not store.level_done(lv):
            store.summarize_level(lv, seconds)
        if store.read_compacted(lv) is None:
            store.compact_level(lv, seconds)
        elif (store.path / "points" / lv.name).exists():  # a crash after compaction, before the cleanup
            import shutil

            shutil.rmtree(store.path / "points" / lv.name, ignore_errors=True)

    bar = tqdm(total=n_total, initial=n_total - n_todo, unit="pt", desc="sweep", disable=not progress,
               file=sys.stderr, smoothing=0.05)

    def done(task, df):
        lv, c = task
        store.write_chunk(lv, c, df, df.attrs.get("seconds", math.nan), code)
        remaining[lv] -= 1
        bar.update(len(df))
        if remaining[lv] == 0:
            finish_level(lv)

    own = None
    try:
        if todo and executor == "serial":
            for lv, c in todo:
                done((lv, c), run_task(settings, lv, c))
        elif todo:
            if client is None:
                client, own = _client(None, n_workers, connect_timeout)
            try:
                link = getattr(client, "dashboard_link", None)
                if link:
                    say(f"Dask dashboard: {link}")
                futures = {client.submit(run_task, settings, lv, c, pure=False, key=f"ldpend-{lv.name}-{c}"): (lv, c)
                           for lv, c in todo}
                _gather(client, futures, done, scheduler=scheduler, worker_timeout=worker_timeout)
            finally:
                if own is not None:
                    client.close()
                    own.close()
    finally:
        bar.close()
    for lv in levels:  # levels finished in an earlier run whose summary was not written
        if remaining[lv] == 0:
            finish_level(lv)
    for first in {(lv.alpha, lv.sigma): lv for lv in levels}.values():  # one file of summaries per pair
        store.compact_summaries(first)
    return read_levels(store.path)


def read_points(path) -> pd.DataFrame:
    """Every stored point of a store, one row per point (all columns, α, σ, H0 included).

    Only files that are what their path promises are read (:meth:`Store.read_folder`): a torn,
    corrupted or foreign file is reported by a warning and left out (the next run of the sweep
    recomputes it).  A level's compacted file is preferred to its chunk files when both exist (a
    crash during compaction), so no point is read twice.  Raises :class:`StoreError` if ``path``
    is not a store.
    """
    df = Store.open(path, None, create=False).read_folder("points")
    if df is None:
        return pd.DataFrame(columns=POINT_COLUMNS)
    return df.sort_values(["alpha", "sigma", "energy", "index"], kind="stable").reset_index(drop=True)


def _read_files(listing, read=None, attempts=5):
    """Concatenate the Parquet files that ``listing()`` names (None if there are none).

    ``read(path)`` returns ``(DataFrame, None)`` or ``(None, reason)``; a file with a reason is
    left out with a warning.  A sweep running beside the reader merges finished files and
    removes the parts; a file that vanishes between the listing and its reading makes the whole
    listing be taken again.
    """
    if read is None:
        def read(f):
            return pd.read_parquet(f), None

    for attempt in range(attempts):
        files = listing()
        if not files:
            return None
        try:
            parts, bad = [], []
            for f in files:
                df, reason = read(f)
                if reason == "missing":
                    raise FileNotFoundError(f)
                if df is None:
                    bad.append(f"{f} ({reason})")
                else:
                    parts.append(df)
        except FileNotFoundError:
            if attempt == attempts - 1:
                raise
            time.sleep(0.2)
            continue
        if bad:
            warnings.warn(f"{len(bad)} file(s) of the store not read, the next run of the sweep recomputes "
                          f"them: {'; '.join(bad)}", stacklevel=3)
        return pd.concat(parts, ignore_index=True) if parts else None


def read_levels(path, *, check_rule: bool = True) -> pd.DataFrame:
    """The per-level summaries of a store: thresholds, modality and chaotic fraction per indicator.

    Reads the merged file of each (alpha, sigma) and any single-level files beside it (levels
    finished after the merge, or a crash during it); a level is never counted twice.  Files are
    checked as by :func:`read_points`.  Raises :class:`StoreError` if ``path`` is not a store.
    With ``check_rule``, a ``UserWarning`` says when some summaries were classified by another
    single-peak rule than today's (columns ``rule_single_peak``, ``rule_delta``; absent in
    summaries older than the columns): ``ldpend sweep --store PATH --reclassify`` rewrites them.
    """
    order = ["alpha", "sigma", "energy"]
    df = Store.open(path, None, create=False).read_folder("levels")
    if df is None:
        return pd.DataFrame(columns=order)
    df = df.sort_values(order, kind="stable").reset_index(drop=True)
    df = df.drop_duplicates(order).reset_index(drop=True)
    if check_rule:
        same = (df["rule_single_peak"].eq(SINGLE_PEAK) & df["rule_delta"].eq(SINGLE_PEAK_DELTA)) \
            if {"rule_single_peak", "rule_delta"} <= set(df.columns) else pd.Series(False, index=df.index)
        if not same.all():
            warnings.warn(f"{int((~same).sum())} of the {len(df)} level summaries of {str(path)!r} were classified "
                          f"by another single-peak rule than ldpend's ({SINGLE_PEAK}, delta = {SINGLE_PEAK_DELTA:g}); "
                          f"'ldpend sweep --store {path} --reclassify' reclassifies them from the stored points",
                          UserWarning, stacklevel=2)
    return df


def sweep_status(path) -> pd.DataFrame:
    """What is done and what remains, per (α, σ), for the levels ever requested of a store.

    Columns: ``alpha, sigma, levels, levels_done, chunks, chunks_done`` and, from the summaries
    of the finished levels, their measured cost: ``core_hours`` (the sum of the tasks' own
    timings, one core each), ``ms_per_point`` and ``median_level_s`` (NaN while no level of
    the pair is finished).
    """
    store = Store.open(path, None, create=False)
    requested = store.requested_levels()
    rows = {}
    for lv in requested:
        r = rows.setdefault((lv.alpha, lv.sigma), {"alpha": lv.alpha, "sigma": lv.sigma, "levels": 0,
                                                    "levels_done": 0, "chunks": 0, "chunks_done": 0})
        r["levels"] += 1
        r["levels_done"] += store.level_done(lv)
        r["chunks"] += store.settings.n_chunks
        r["chunks_done"] += len(store.done_chunks(lv))
    out = pd.DataFrame(list(rows.values()), columns=["alpha", "sigma", "levels", "levels_done", "chunks",
                                                     "chunks_done"])
    for k in ("core_hours", "ms_per_point", "median_level_s"):
        out[k] = math.nan
    lv = read_levels(path)
    if not lv.empty and "seconds" in lv.columns:
        keys = {(r.alpha, r.sigma, r.energy) for r in requested}
        lv = lv[[k in keys for k in zip(lv["alpha"], lv["sigma"], lv["energy"])]]
        for i, r in out.iterrows():
            part = lv[(lv["alpha"] == r["alpha"]) & (lv["sigma"] == r["sigma"])]
            sec = part["seconds"].to_numpy(dtype=float)
            if part.empty or not np.isfinite(sec).any():
                continue
            out.loc[i, "core_hours"] = np.nansum(sec) / 3600.0
            out.loc[i, "ms_per_point"] = 1e3 * np.nansum(sec) / part["n_points"][np.isfinite(sec)].sum()
            out.loc[i, "median_level_s"] = float(np.nanmedian(sec))
    return out


def read_complete_levels(path):
    """The level summaries of the (α, σ) pairs whose requested levels are all stored.

    A figure drawn over a pair's energies (a maximum, a curve) is only meaningful once the pair is
    complete; a running sweep leaves some pairs partial.  Returns ``(levels, status)``: the rows of
    :func:`read_levels` for the complete pairs, and :func:`sweep_status` of the whole store.
    """
    status = sweep_status(path)
    done = status[status.levels_done == status.levels]
    return read_levels(path).merge(done[["alpha", "sigma"]], on=["alpha", "sigma"]), status


def study_cost(full, coarse, *, n_pairs=len(PAPER_ALPHAS) * len(PAPER_SIGMAS), n_levels=170,
               n_points=10_000, reference_alpha=1.0):
    r"""Core-hours of a study of ``n_pairs`` pairs x ``n_levels`` energies x ``n_points``, from stored timings.

    A coarse store (few energies per pair, such as the Figure 5 slice) measures how the cost
    per point varies over (α, σ); a full store (all energies, at ``alpha = reference_alpha``)
    measures how much dearer the full energy range is than the coarse one's energies.  Each
    complete pair of ``coarse`` is scaled by that ratio at its σ,

    .. math:: c_{\text{full}}(\alpha, \sigma) = c_{\text{coarse}}(\alpha, \sigma)\,
              \frac{c_{\text{full}}(\alpha_{\text{ref}}, \sigma)}{c_{\text{coarse}}(\alpha_{\text{ref}}, \sigma)},

    and the study costs ``mean(c_full) * n_pairs * n_levels * n_points`` (pairs not measured are
    taken at the mean of those measured).  Costs are the tasks' own timings (one core each,
    :func:`sweep_status`), so the result is in core-hours of the machine that ran the sweeps.

    Parameters
    ----------
    full, coarse : path-like
        The two stores (``coarse`` must hold ``reference_alpha`` at the σ it is scaled by).
    n_pairs, n_levels, n_points : int
        The study's size (default: the paper's, 81 x 170 x 10^4).

    Returns
    -------
    core_hours : float
    pairs : DataFrame
        The complete pairs of ``coarse`` with a factor: ``alpha, sigma, ms_per_point``,
        ``energy_factor`` and ``full_range_ms`` (cost per point over the full energy range).
    """
    ref = sweep_status(full)
    ref = ref[(ref.alpha == reference_alpha) & (ref.levels_done == ref.levels)].set_index("sigma").ms_per_point
    pairs = sweep_status(coarse)
    pairs = pairs[pairs.levels_done == pairs.levels]
    factor = (ref / pairs[pairs.alpha == reference_alpha].set_index("sigma").ms_per_point).dropna()
    pairs = pairs.assign(energy_factor=pairs.sigma.map(factor)).dropna(subset=["energy_factor"])
    pairs = pairs.assign(full_range_ms=pairs.ms_per_point * pairs.energy_factor).reset_index(drop=True)
    if pairs.empty:
        raise ValueError(f"no complete pair of {coarse} has a sigma whose alpha = {reference_alpha:g} pair is "
                         f"complete in both {coarse} and {full}")
    core_hours = float(pairs.full_range_ms.mean()) * n_pairs * n_levels * n_points / 1e3 / 3600
    return core_hours, pairs[["alpha", "sigma", "ms_per_point", "energy_factor", "full_range_ms"]]


def _chaotic(log_values, log_threshold):
    """The histogram rule's verdict (:meth:`ldpend.threshold.ThresholdResult.classify`) on log10 values."""
    return (log_values > log_threshold) | np.isposinf(log_values)


def compare_stores(a, b, indicators=INDICATORS, by=()):
    """How two stores differ on the levels they share: level decisions and point values.

    Meant for the same points computed twice (another code version, tolerance or LD mode):
    the points of each common level must coincide (same seeds, so same ``theta1``, ``p1``),
    which is checked.  Stores of different ensemble sizes but the same chunk size share the
    smaller one's points (a task's points depend only on the seed, the level and the chunk): the
    point columns compare those, each classified by its own store's level thresholds.  Per
    indicator X:

    * ``levels``: common levels; ``modality_flips``: levels whose histogram of X has one peak
      in one store and two in the other (the single-peak rule then decides the level whole);
      ``fraction_mean_abs_diff``, ``fraction_max_abs_diff``, ``levels_diff_gt_0.05``: the
      chaotic fractions;
    * ``points``; ``class_diff``: points classified differently, each store using its own level
      thresholds; ``class_diff_common``: the same with ``b``'s thresholds applied to both (what
      the change of the values alone does); ``median_abs_dlog10``, ``max_abs_dlog10``: median
      and largest ``|log10 X_a - log10 X_b|``;
    * ``max_rel_LD``: the largest ``|LD_a / LD_b - 1|`` of the group's points (the same on each
      indicator's row).

    Parameters
    ----------
    a, b : path-like
        Store directories.
    indicators : sequence of str
        Which of D, R, C, S.
    by : sequence of str
        Level columns (``"alpha"``, ``"sigma"``, ``"energy"``) to break the summary down by.

    Returns
    -------
    summary : DataFrame
        One row per indicator (per group of ``by`` and indicator), the columns above.
    levels : DataFrame
        The common levels with ``fraction_X`` and ``modality_X`` of both (suffixes ``_a``, ``_b``),
        and ``shared_fraction_X_a``, ``shared_fraction_X_b``: the chaotic share of the points the
        two stores share at the level, each classified by its own store's level threshold (the
        paired comparison when the stores' ensembles differ in size).
    """
    key = ["alpha", "sigma", "energy"]
    la, lb = read_levels(a), read_levels(b)
    levels = la.merge(lb, on=key, suffixes=("_a", "_b"))
    if levels.empty:
        raise ValueError(f"the stores {a} and {b} have no level in common")
    pa, pb = read_points(a), read_points(b)
    pts = pa.merge(pb, on=[*key, "chunk", "index"], suffixes=("_a", "_b")).merge(levels, on=key)
    shared = np.minimum(levels["n_points_a"], levels["n_points_b"]).sum()
    if len(pts) != int(shared) or not (
            np.array_equal(pts["theta1_a"], pts["theta1_b"]) and np.array_equal(pts["p1_a"], pts["p1_b"])):
        raise ValueError("the common levels of the two stores do not hold the same points "
                         "(other seeds or ensemble sizes): compare their fractions instead")
    by = list(by)
    if not set(by) <= set(key):
        raise ValueError(f"by must name level columns {key}, got {by!r}")
    for x in indicators:
        if x not in INDICATORS:
            raise ValueError(f"unknown indicator {x!r}; expected one of {INDICATORS}")
    rows = []
    groups = [((), levels, pts)] if not by else [
        (g if isinstance(g, tuple) else (g,), lv, pts.merge(lv[key], on=key)) for g, lv in levels.groupby(by)]
    with np.errstate(divide="ignore", invalid="ignore"):
        for g, lv, pp in groups:
            rel_ld = np.abs(pp["LD_a"].to_numpy(float) / pp["LD_b"].to_numpy(float) - 1.0)
            max_rel_ld = float(np.nanmax(rel_ld)) if np.isfinite(rel_ld).any() else math.nan
            for x in indicators:
                va, vb = np.log10(pp[f"{x}_a"].to_numpy(float)), np.log10(pp[f"{x}_b"].to_numpy(float))
                ta = pp[f"log10_threshold_{x}_a"].to_numpy(float)
                tb = pp[f"log10_threshold_{x}_b"].to_numpy(float)
                df = (lv[f"fraction_{x}_a"] - lv[f"fraction_{x}_b"]).abs()
                dlog = np.abs(va - vb)
                rows.append({
                    **dict(zip(by, g)), "indicator": x, "levels": len(lv),
                    "modality_flips": int((lv[f"modality_{x}_a"] != lv[f"modality_{x}_b"]).sum()),
                    "fraction_mean_abs_diff": float(df.mean()), "fraction_max_abs_diff": float(df.max()),
                    "levels_diff_gt_0.05": int((df > 0.05).sum()), "points": len(pp),
                    "class_diff": int(np.sum(_chaotic(va, ta) != _chaotic(vb, tb))),
                    "class_diff_common": int(np.sum(_chaotic(va, tb) != _chaotic(vb, tb))),
                    "median_abs_dlog10": float(np.median(dlog[np.isfinite(dlog)])) if np.isfinite(dlog).any() else math.nan,
                    "max_abs_dlog10": float(np.max(dlog[np.isfinite(dlog)])) if np.isfinite(dlog).any() else math.nan,
                    "max_rel_LD": max_rel_ld,
                })
    with np.errstate(divide="ignore"):
        for x in indicators:
            for s in "ab":
                flags = _chaotic(np.log10(pts[f"{x}_{s}"].to_numpy(float)),
                                 pts[f"log10_threshold_{x}_{s}"].to_numpy(float))
                share = pd.Series(flags, index=pts.index).groupby([pts[k] for k in key]).mean()
                levels[f"shared_fraction_{x}_{s}"] = share.reindex(pd.MultiIndex.from_frame(levels[key])).to_numpy()
    cols = [*key] + [f"{k}_{x}_{s}" for x in indicators for k in ("fraction", "modality", "shared_fraction")
                     for s in "ab"]
    return pd.DataFrame(rows), levels[cols]
