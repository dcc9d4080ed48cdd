"""Profiles: how big the ensembles are, chosen by one switch, ``LDPEND_PROFILE``.

=======  ==========================================================================
profile  use
=======  ==========================================================================
test     what CI and nbval execute: seconds per notebook, tiny ensembles
book     the default HTML build: every figure at reduced ensembles, minutes on 2 cores,
         stored sweeps from ``data/`` where a figure needs one
full     the paper's sizes (10⁴ points per level, 170 levels, 81 (α, σ) pairs), run
         through ``ldpend sweep`` on a cluster
=======  ==========================================================================

The physics settings (τ = 700, rtol = atol = 1e-8, spacing 1e-4, p = 1/2) are the paper's in
every profile; profiles change only ensemble sizes.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

__all__ = ["Profile", "PROFILES", "get_profile"]


@dataclass(frozen=True)
class Profile:
    """Ensemble sizes of one profile.

    Attributes
    ----------
    name : str
    n_points : int
        Points of Σ(H0) per energy level in a sweep.
    chunk_size : int
        Points per sweep task.
    figure_points : int
        Points of the single-level ensembles of the indicator and threshold figures.
    map_grid : int
        Grid points per axis of the LD map over the section.
    section_orbits : int
        Orbits drawn in a Poincaré section figure.
    section_t_max : float
        Integration time of each of those orbits.
    sali_t_final : float
        Horizon of the SALI reference classification in the book's figures.
    """

    name: str
    n_points: int
    chunk_size: int
    figure_points: int
    map_grid: int
    section_orbits: int
    section_t_max: float
    sali_t_final: float

    def as_dict(self) -> dict:
        return asdict(self)


PROFILES = {
    "test": Profile("test", n_points=24, chunk_size=8, figure_points=60, map_grid=24, section_orbits=6,
                    section_t_max=300.0, sali_t_final=500.0),
    "book": Profile("book", n_points=400, chunk_size=50, figure_points=1000, map_grid=120, section_orbits=36,
                    section_t_max=3000.0, sali_t_final=2000.0),
    "full": Profile("full", n_points=10_000, chunk_size=100, figure_points=10_000, map_grid=400,
                    section_orbits=80, section_t_max=10_000.0, sali_t_final=5000.0),
}


def get_profile(name: str | None = None) -> Profile:
    """The profile named ``name``, else ``$LDPEND_PROFILE``, else ``book``."""
    key = name if name is not None else os.environ.get("LDPEND_PROFILE", "book")
    if key not in PROFILES:
        raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {key!r} (check LDPEND_PROFILE)")
    return PROFILES[key]
