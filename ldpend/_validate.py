"""Input checks shared by the public functions.

Every public function of ldpend rejects bad input with a :class:`ValueError`
whose message names the offending parameter, before any work is done.
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def positive_scalar(name: str, value) -> float:
    """Return ``value`` as a float, or raise if it is not a finite number > 0."""
    x = finite_scalar(name, value)
    if x <= 0.0:
        raise ValueError(f"{name} must be > 0, got {x:g}")
    return x


MAX_SPACING = 1e-2


def spacing(value) -> float:
    """The neighbour spacing σ_i of the indicators: a number in (0, MAX_SPACING].

    The indicators are finite differences of the LD over neighbours at distance σ_i in θ1 and
    p1 (paper: 1e-4); above 1e-2 the neighbours leave the point's neighbourhood on the smallest
    sections (near H1 the section spans ~0.1 in p1) and the differences stop measuring a local
    derivative.
    """
    x = positive_scalar("spacing", value)
    if x > MAX_SPACING:
        raise ValueError(f"spacing must be <= {MAX_SPACING:g} (neighbours near the point; the paper uses 1e-4), "
                         f"got {x:g}")
    return x


def finite_scalar(name: str, value) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        if isinstance(value, np.ndarray) and value.ndim == 0:
            return finite_scalar(name, value.item())
        raise ValueError(f"{name} must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def positive_int(name: str, value) -> int:
    """Return ``value`` as an int, or raise if it is not an integer >= 1."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {int(value)}")
    return int(value)


def tolerance(name: str, value) -> float:
    """A relative or absolute tolerance: finite, > 0 and < 1."""
    x = positive_scalar(name, value)
    if x >= 1.0:
        raise ValueError(f"{name} must be < 1, got {x:g}")
    return x


def ld_exponent(value) -> float:
    """The exponent p of the p-norm LD, 0 < p <= 1 (paper, section 3)."""
    x = positive_scalar("p", value)
    if x > 1.0:
        raise ValueError(f"p must satisfy 0 < p <= 1, got {x:g}")
    return x


def finite_array(name: str, value, *, last_dim: int | None = None) -> np.ndarray:
    """Return a float64 array, or raise if it holds NaN/inf or has the wrong last axis."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of real numbers: {exc}") from None
    if last_dim is not None and (arr.ndim == 0 or arr.shape[-1] != last_dim):
        raise ValueError(f"{name} must have shape (..., {last_dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (it contains NaN or inf)")
    return arr


def states_2d(name: str, value) -> np.ndarray:
    """States of shape (n, 4) with n >= 1, C-contiguous float64."""
    arr = finite_array(name, value, last_dim=4)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (n, 4), got {arr.shape}")
    if arr.shape[0] < 1:
        raise ValueError(f"{name} must hold at least one state (n >= 1)")
    return np.ascontiguousarray(arr)


def section_points(theta1, p1):
    """theta1 and p1 as 1-D float arrays of the same length >= 1 (points of a section)."""
    theta1 = np.atleast_1d(finite_array("theta1", theta1)).ravel()
    p1 = np.atleast_1d(finite_array("p1", p1)).ravel()
    if theta1.shape != p1.shape:
        raise ValueError(f"theta1 and p1 must have the same length, got {theta1.size} and {p1.size}")
    if theta1.size < 1:
        raise ValueError("theta1 and p1 must hold at least one point (n >= 1)")
    return theta1, p1
