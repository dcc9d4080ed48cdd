"""ldpend: chaos and regularity in the double pendulum with Lagrangian descriptors.

A library that reproduces J. Jiménez López & V. J. García-Garrido, "Chaos and Regularity in
the Double Pendulum with Lagrangian Descriptors", arXiv:2403.07000 (Int. J. Bifurcation and
Chaos 34(16), 2450201, 2024).

Public API
----------
DoublePendulum            the model: energy, vector field, Jacobian, equilibria (section 2)
section_state             (theta1, p1) -> state on the Poincaré section Σ(H0)
sample_section            seeded uniform points of Σ(H0)
poincare_section          Poincaré section crossings of orbits
lagrangian_descriptor     forward LD of states (section 3)
chaos_indicators          LD, D, R, C, S for points of Σ(H0)
histogram_threshold       the adaptive histogram threshold
classify                  chaotic / regular per indicator, chaotic fractions
sali                      SALI classification (the classical indicator the LD indicators are checked against)
sweep                     the module of grids, Dask execution and the resumable results store
"""

from importlib.metadata import PackageNotFoundError, version as _version
from pathlib import Path as _Path

from . import _numba_cache

# Before any jitted function is defined: numba's disk cache is keyed on all of ldpend's sources,
# so an edit of one module recompiles the kernels of the others that call it (ldpend._numba_cache).
_numba_cache.register(str(_Path(__file__).parent))

from .descriptors import LD_MODES, lagrangian_descriptor
from .indicators import INDICATORS, chaos_indicators, indicators_from_ld
from .integrate import IntegrationError
from .model import DoublePendulum, Equilibrium
from .section import neighbours, on_section, poincare_section, sample_section, section_state, section_theta1_max
from .sali import sali, sali_history
from .threshold import Classification, ThresholdResult, chaotic_fraction, classify, histogram_threshold
from . import sweep  # noqa: E402  (a module: ldpend.sweep.run_sweep, ...)

try:
    __version__ = _version("ldpend")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0+unknown"

__all__ = [
    "DoublePendulum", "Equilibrium", "section_state", "sample_section", "neighbours", "on_section",
    "section_theta1_max", "poincare_section", "lagrangian_descriptor", "LD_MODES", "chaos_indicators",
    "indicators_from_ld", "INDICATORS", "histogram_threshold", "ThresholdResult", "classify",
    "Classification", "chaotic_fraction", "IntegrationError", "sali", "sali_history", "sweep", "__version__",
]
