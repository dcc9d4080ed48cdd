"""SALI: tangent dynamics against finite differences, regular and chaotic orbits, bad input."""

import math

import numpy as np
import pytest

import ldpend as L
from ldpend.integrate import solve
from ldpend.model import pendulum_rhs
from ldpend.sali import sali, sali_history, variational_rhs

PEND = L.DoublePendulum(1.0, 1.0)
REGULAR = (0.12, 0.55)
CHAOTIC = (1.96, 5.31)


def test_tangent_dynamics_match_finite_differences_of_the_flow():
    s = L.section_state(PEND, 20.0, *REGULAR)
    T, eps = 3.0, 1e-6
    for k, j in ((0, 1), (2, 3)):
        z0 = np.zeros(12)
        z0[:4] = s
        z0[4 + k] = 1.0
        z0[8 + j] = 1.0
        z, st = solve(variational_rhs, z0, PEND.params, T, rtol=1e-12, atol=1e-12)
        assert st["status"] == 0
        for idx, w in ((k, z[4:8]), (j, z[8:12])):
            e = np.zeros(4)
            e[idx] = eps
            plus, _ = solve(pendulum_rhs, s + e, PEND.params, T, rtol=1e-12, atol=1e-12)
            minus, _ = solve(pendulum_rhs, s - e, PEND.params, T, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(w, (plus - minus) / (2 * eps), rtol=1e-5, atol=1e-5 * np.abs(w).max())
        np.testing.assert_allclose(z[:4], solve(pendulum_rhs, s, PEND.params, T, rtol=1e-12, atol=1e-12)[0],
                                   atol=1e-10)


def test_regular_and_chaotic_orbits():
    df = sali(PEND, 20.0, [REGULAR[0], CHAOTIC[0]], [REGULAR[1], CHAOTIC[1]], t_final=2000.0)
    reg, cha = df.iloc[0], df.iloc[1]
    assert not reg["chaotic"] and math.isnan(reg["t_cross"])
    assert reg["SALI"] > 1e-4 and reg["mlce"] < 0.01
    assert cha["chaotic"] and cha["t_cross"] < 500 and cha["SALI"] < 1e-8
    assert cha["mlce"] > 0.1
    assert (df["status"] == 0).all()
    assert df.attrs["threshold"] == 1e-8


def test_history():
    s = L.section_state(PEND, 20.0, *CHAOTIC)
    t, hist, mlce = sali_history(PEND, s, t_final=100.0, renorm_interval=2.0)
    assert t.shape == hist.shape == (50,) and t[-1] == 100.0
    assert np.all((hist >= 0) & (hist <= math.sqrt(2) + 1e-12))
    assert hist[-1] < 1e-6 < hist[0]  # exponential decay on a chaotic orbit
    assert mlce > 0.1


@pytest.mark.parametrize("kwargs,name", [({"t_final": 0.0}, "t_final"), ({"threshold": 2.0}, "threshold"),
                                         ({"renorm_interval": -1.0}, "renorm_interval"),
                                         ({"renorm_interval": 1e4}, "renorm_interval"), ({"rtol": 0.0}, "rtol")])
def test_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        sali(PEND, 20.0, [0.1], [0.0], **kwargs)


def test_bad_points():
    with pytest.raises(ValueError, match="off the section"):
        sali(PEND, 20.0, [0.1], [100.0])
    with pytest.raises(ValueError, match="energy"):
        sali(PEND, -5.0, [0.1], [0.0])
    with pytest.raises(ValueError, match="pend"):
        sali(None, 20.0, [0.1], [0.0])
