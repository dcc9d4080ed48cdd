"""numba's disk cache of ldpend's kernels is invalidated by an edit of any module of the package."""

import os
import subprocess
import sys
import textwrap

import ldpend
from ldpend import _numba_cache


def test_ldpend_kernels_use_the_package_stamp():
    from ldpend import descriptors, fast, integrate

    package = os.path.realpath(os.path.dirname(ldpend.__file__))
    # jitted functions of two modules and a cfunc of a third
    for kernel in (fast._quadrature, integrate._integrate, descriptors.ld_rhs):
        locator = kernel._cache._impl.locator
        assert isinstance(locator, _numba_cache._PackageStamp), type(locator)
        assert locator.get_source_stamp() == ("package-digest", _numba_cache.package_digest(package),
                                              _numba_cache.codegen_settings())


def test_digest_covers_every_source_file(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    (tmp_path / "notes.txt").write_text("not source\n")
    d0 = _numba_cache.package_digest(str(tmp_path))
    (tmp_path / "notes.txt").write_text("changed\n")
    assert _numba_cache.package_digest(str(tmp_path)) == d0
    (tmp_path / "b.py").write_text("y = 3\n")
    d1 = _numba_cache.package_digest(str(tmp_path))
    assert d1 != d0
    (tmp_path / "c.py").write_text("")
    assert _numba_cache.package_digest(str(tmp_path)) not in (d0, d1)


def _run(pkg_parent, env):
    code = "import pkg.a; print(pkg.a.f(1.0), sum(pkg.a.f.stats.cache_hits.values()))"
    out = subprocess.run([sys.executable, "-c", code], cwd=pkg_parent, env=env, capture_output=True, text=True, check=True)
    value, hits = out.stdout.split()
    return float(value), int(hits)


def _package(tmp_path, body):
    """A package ``pkg`` under ``tmp_path`` registered with ldpend's cache stamp; its module ``a.py``
    holds ``body``."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent(f"""
        import importlib.util, os
        spec = importlib.util.spec_from_file_location("_nc", {_numba_cache.__file__!r})
        _nc = importlib.util.module_from_spec(spec); spec.loader.exec_module(_nc)
        assert _nc.register(os.path.dirname(__file__))
    """))
    (pkg / "a.py").write_text(textwrap.dedent(body))
    return pkg


def test_codegen_settings_are_in_the_stamp(tmp_path):
    """A kernel cached under other code-generation settings (here NUMBA_OPT=0, then
    NUMBA_ENABLE_PROFILING=1) is compiled again, not loaded: numba's own key leaves them out."""
    _package(tmp_path, """
        import numba as nb

        @nb.njit(cache=True)
        def f(x):
            return 2.0 * x
    """)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    for name in ("NUMBA_OPT", "NUMBA_ENABLE_PROFILING"):
        env.pop(name, None)
    assert _run(tmp_path, env) == (2.0, 0)
    assert _run(tmp_path, env) == (2.0, 1)
    assert _run(tmp_path, dict(env, NUMBA_OPT="0")) == (2.0, 0)
    assert _run(tmp_path, dict(env, NUMBA_OPT="0")) == (2.0, 1)
    assert _run(tmp_path, dict(env, NUMBA_ENABLE_PROFILING="1")) == (2.0, 0)
    assert _run(tmp_path, env) == (2.0, 0)  # the default settings' code was overwritten: compiled again
    assert _run(tmp_path, env) == (2.0, 1)


def test_edit_of_a_called_module_recompiles_the_caller(tmp_path):
    """A cached kernel in a.py calls one in b.py; after b.py changes, a.py's kernel must see it.

    With numba's own stamp (a.py's file only) the second run would load the stale code and print
    the old value: the failure this module exists to prevent.
    """
    pkg = _package(tmp_path, """
        import numba as nb
        from .b import g

        @nb.njit(cache=True)
        def f(x):
            return g(x) + 1.0
    """)
    (pkg / "b.py").write_text("import numba as nb\n\n@nb.njit(cache=True)\ndef g(x):\n    return 10.0 * x\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    assert _run(tmp_path, env) == (11.0, 0)  # compiled and cached
    assert _run(tmp_path, env) == (11.0, 1)  # loaded from the cache
    (pkg / "b.py").write_text("import numba as nb\n\n@nb.njit(cache=True)\ndef g(x):\n    return 20.0 * x\n")
    assert _run(tmp_path, env) == (21.0, 0)  # b.py changed: recompiled, not the stale 11.0
    assert _run(tmp_path, env) == (21.0, 1)
