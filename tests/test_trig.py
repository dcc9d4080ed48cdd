"""The inline sincos used by the right-hand side, against NumPy's sin and cos."""

import numba as nb
import numpy as np
import pytest

from ldpend._trig import sincos


@nb.njit
def _both(x):
    s = np.empty_like(x)
    c = np.empty_like(x)
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])
    return s, c


@pytest.mark.parametrize("scale", [1e-300, 1e-8, 1.0, 10.0, 1e3, 1e5, 1e6])
def test_sincos_matches_numpy_to_a_few_ulp(scale):
    x = np.random.default_rng(0).uniform(-scale, scale, 200_000)
    s, c = _both(x)
    assert np.max(np.abs(s - np.sin(x))) <= 4.5e-16
    assert np.max(np.abs(c - np.cos(x))) <= 4.5e-16


def test_sincos_special_points():
    x = np.array([0.0, -0.0, np.pi / 4, np.pi / 2, np.pi, 3 * np.pi / 2, 2 * np.pi, -np.pi / 3, 1e4 * np.pi])
    s, c = _both(x)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(s * s + c * c, 1.0, atol=1e-15)
