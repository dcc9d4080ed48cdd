"""numba's on-disk cache, invalidated when any source file of the package changes.

``@nb.njit(cache=True)`` stores the compiled machine code next to the source and reuses it while
*the function's own file* is unchanged.  A jitted function also carries the code of the jitted
functions it calls, and numba does not look at their files: after an edit of
:mod:`ldpend._quadrature`, :func:`ldpend.fast._panels` would go on running the old quadrature
from the cache, and so would every kernel of :mod:`ldpend.descriptors` after an edit of
:mod:`ldpend.integrate` or :mod:`ldpend.model` (a documented limitation: numba's user guide,
"Cache invalidation fails to recognize changes in symbols defined in a different file"; numba
issue #1833).  Here the cache's freshness stamp of every function of a registered package is a
digest of *all* the package's ``.py`` files, so any edit recompiles every kernel once, and a
stale cache is never loaded.

The stamp also holds the numba settings that change the compiled code without reaching numba's
own cache key (:data:`CODEGEN_SETTINGS`: the optimisation level, the vectorizers, debug info,
profiling, bounds checks; numba issue #10821): otherwise a kernel compiled once under, say,
``NUMBA_ENABLE_PROFILING=1`` (for ``perf``) is loaded by every later run without it, and every
timing made with it measures the slower profiling build.

The locators subclass numba's own (in-tree ``__pycache__``, ``NUMBA_CACHE_DIR``, user-wide),
so the cache lives where numba would put it; only the stamp differs.  ``CacheImpl`` and the
locator classes are numba internals (older releases spell them with a leading underscore; both
spellings are looked up); if they are missing, :func:`register` leaves numba's behaviour
unchanged and returns False.
"""

from __future__ import annotations

import hashlib
import os

__all__ = ["register", "package_digest", "codegen_settings", "CODEGEN_SETTINGS"]

#: Attributes of ``numba.core.config`` that change the machine code numba generates but are not
#: part of its cache key (the CPU name and features are).
CODEGEN_SETTINGS = ("OPT", "LOOP_VECTORIZE", "SLP_VECTORIZE", "DEBUGINFO_DEFAULT", "ENABLE_PROFILING", "BOUNDSCHECK",
                    "DISABLE_INTEL_SVML")

#: Registered package directories (absolute, real paths) and the digest of their sources.
_DIGESTS: dict[str, str] = {}


def package_digest(package_dir: str) -> str:
    """SHA-256 of the names and contents of every ``.py`` file under ``package_dir`` (sorted)."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(package_dir):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(root, name)
            h.update(os.path.relpath(path, package_dir).encode())
            h.update(b"\0")
            with open(path, "rb") as f:
                h.update(f.read())
            h.update(b"\0")
    return h.hexdigest()


def codegen_settings() -> tuple:
    """``(name, str(value))`` of each of :data:`CODEGEN_SETTINGS` in this process (None where this
    numba has no such setting)."""
    from numba.core import config

    return tuple((name, str(getattr(config, name, None))) for name in CODEGEN_SETTINGS)


def _package_of(py_file: str):
    path = os.path.realpath(py_file)
    for d in _DIGESTS:
        if path.startswith(d + os.sep):
            return d
    return None


class _PackageStamp:
    """Mixin: the source stamp is the package digest and the code-generation settings; only for
    files of a registered package."""

    def get_source_stamp(self):
        return ("package-digest", _DIGESTS[_package_of(self._py_file)], codegen_settings())

    @classmethod
    def from_function(cls, py_func, py_file):
        if _package_of(py_file) is None:
            return None
        return super().from_function(py_func, py_file)


def _locators():
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    bases = [getattr(caching, name, None) or getattr(caching, "_" + name, None)
             for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")]
    if impl is None or not hasattr(impl, "_locator_classes") or any(b is None for b in bases):
        return None, []
    return impl, [type("Package" + b.__name__.lstrip("_"), (_PackageStamp, b), {}) for b in bases]


def register(package_dir: str) -> bool:
    """Key numba's cache of every jitted function under ``package_dir`` on the digest of its sources.

    Must run before the package's jitted functions are defined (``ldpend/__init__.py`` calls it
    first).  Returns True if the package locators are installed (or already were).
    """
    package_dir = os.path.realpath(package_dir)
    impl, locators = _locators()
    if impl is None:
        return False
    _DIGESTS[package_dir] = package_digest(package_dir)
    if not any(issubclass(c, _PackageStamp) for c in impl._locator_classes):
        impl._locator_classes[0:0] = locators
    return True
