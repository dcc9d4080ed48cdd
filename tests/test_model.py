"""The model against SymPy and against the paper's formulas (section 2)."""

import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from ldpend import DoublePendulum

th1, th2, p1, p2, a, b = sp.symbols("theta1 theta2 p1 p2 alpha beta", real=True)
X = sp.Symbol("x", real=True)
STATE = [th1, th2, p1, p2]


def _binv(x):
    return sp.Matrix([[1, -a * x], [-a * x, b]]) / (b - a**2 * x**2)


def _hamiltonian():
    p = sp.Matrix([p1, p2])
    return (p.T * _binv(sp.cos(th1 - th2)) * p)[0] / 2 - (b / a) * sp.cos(th1) - sp.cos(th2)


H = _hamiltonian()
F = sp.Matrix([sp.diff(H, p1), sp.diff(H, p2), -sp.diff(H, th1), -sp.diff(H, th2)])
J = F.jacobian(STATE)
_f = sp.lambdify((STATE, a, b), F, "numpy")
_j = sp.lambdify((STATE, a, b), J, "numpy")
_h = sp.lambdify((STATE, a, b), H, "numpy")

ALPHAS = [2.0**i for i in range(-4, 5)]


def _random_states(rng, n=20):
    return np.column_stack([rng.uniform(-7, 7, n), rng.uniform(-7, 7, n), rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)])


@pytest.mark.parametrize("alpha,sigma", [(1.0, 1.0), (0.0625, 16.0), (16.0, 0.0625), (2.0, 8.0), (0.5, 0.25)])
def test_vector_field_energy_and_jacobian_match_sympy(alpha, sigma):
    pend = DoublePendulum(alpha, sigma)
    rng = np.random.default_rng(7)
    states = _random_states(rng)
    f = pend.vector_field(states)
    jac = pend.jacobian(states)
    h = pend.energy(states)
    for s, fi, ji, hi in zip(states, f, jac, h):
        np.testing.assert_allclose(fi, np.array(_f(list(s), alpha, pend.beta), float).ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ji, np.array(_j(list(s), alpha, pend.beta), float), rtol=1e-11, atol=1e-11)
        assert hi == pytest.approx(float(_h(list(s), alpha, pend.beta)), rel=1e-13, abs=1e-13)


def test_paper_matrix_C_and_momentum_equation():
    """C = -B^-1 B' B^-1 equals the paper's printed C, and p' = sinΔ/2 pᵀCp (1, -1) - ∇V."""
    binv = _binv(X)
    dB = sp.Matrix([[0, a], [a, 0]])
    c_def = -binv * dB * binv
    c_paper = -a / (b - a**2 * X**2) ** 2 * sp.Matrix([[-2 * a * X, b + a**2 * X**2], [b + a**2 * X**2, -2 * a * b * X]])
    assert sp.simplify(c_def - c_paper) == sp.zeros(2, 2)
    # B^-1 really inverts B
    bmat = sp.Matrix([[b, a * X], [a * X, 1]])
    assert sp.simplify(bmat * binv) == sp.eye(2)
    p = sp.Matrix([p1, p2])
    d = th1 - th2
    q = (p.T * c_paper.subs(X, sp.cos(d)) * p)[0]
    p_dot_paper = sp.Matrix([sp.sin(d) / 2 * q - (b / a) * sp.sin(th1), -sp.sin(d) / 2 * q - sp.sin(th2)])
    assert sp.simplify(p_dot_paper - F[2:, :]) == sp.zeros(2, 1)


def test_paper_jacobians_at_equilibria():
    """The four matrices printed in the paper (with γ = β − α²) equal our Jacobian there."""
    pend = DoublePendulum(1.5, 3.0)
    al, be = pend.alpha, pend.beta
    g = be - al**2
    def paper(s12, s1, s2):
        return np.array([[0, 0, 1, s12 * al], [0, 0, s12 * al, be], [s1 * be * g / al, 0, 0, 0], [0, s2 * g, 0, 0]]) / g
    expected = {"sigma1": paper(-1, -1, -1), "sigma2": paper(1, -1, 1), "sigma3": paper(1, 1, -1), "sigma4": paper(-1, 1, 1)}
    for eq in pend.equilibria():
        np.testing.assert_allclose(pend.jacobian(eq.state), expected[eq.name], atol=1e-14)
        np.testing.assert_allclose(pend.vector_field(eq.state), 0.0, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(i=st.floats(-4, 4), j=st.floats(-4, 4))
def test_critical_energies_and_stability(i, j):
    alpha, sigma = 2.0**i, 2.0**j
    pend = DoublePendulum(alpha, sigma)
    h1, h2, h3, h4 = pend.critical_energies()
    assert pend.beta == pytest.approx(alpha**2 * (1 + sigma))
    assert pend.mu == pytest.approx(1 / (1 + sigma))
    eqs = pend.equilibria()
    for eq in eqs:
        assert eq.energy == pytest.approx(pend.energy(eq.state), abs=1e-12)
        assert eq.energy == pytest.approx(float(pend.potential(eq.state[0], eq.state[1])), abs=1e-12)
        # Hamiltonian spectrum: symmetric under λ -> -λ
        lam = eq.eigenvalues
        assert np.abs(lam[:, None] + lam[None, :]).min(axis=1).max() < 1e-12
        # they are eigenvalues of the full 4x4 Jacobian
        for x in lam:
            assert abs(np.linalg.det(pend.jacobian(eq.state) - x * np.eye(4))) < 1e-8 * max(1.0, abs(x)) ** 4
    assert [e.stability for e in eqs] == ["center×center", "saddle×center", "saddle×center", "saddle×saddle"]
    assert h1 < min(h2, h3) and max(h2, h3) < h4
    if alpha * (1 + sigma) > 1:
        assert h2 < h3
    elif alpha * (1 + sigma) < 1:
        assert h3 < h2


def test_equal_saddle_energies_at_critical_parameter():
    pend = DoublePendulum(0.5, 1.0)  # alpha (1 + sigma) = 1
    _, h2, h3, _ = pend.critical_energies()
    assert h2 == h3 == 0.0


def test_energy_is_conserved_by_the_vector_field():
    """dH/dt = ∇H · F = 0 pointwise (a check that F is Hamiltonian, independent of SymPy)."""
    pend = DoublePendulum(0.7, 2.3)
    rng = np.random.default_rng(3)
    states = _random_states(rng, 50)
    f = pend.vector_field(states)
    eps = 1e-6
    grad = np.empty_like(states)
    for k in range(4):
        d = np.zeros(4)
        d[k] = eps
        grad[:, k] = (pend.energy(states + d) - pend.energy(states - d)) / (2 * eps)
    np.testing.assert_allclose((grad * f).sum(axis=1), 0.0, atol=1e-6)


@pytest.mark.parametrize("alpha,sigma,name", [(-1.0, 1.0, "alpha"), (0.0, 1.0, "alpha"), (1.0, 0.0, "sigma"),
                                              (1.0, -2.0, "sigma"), (math.nan, 1.0, "alpha"), (1.0, math.inf, "sigma"),
                                              ("1", 1.0, "alpha"), (True, 1.0, "alpha")])
def test_bad_parameters(alpha, sigma, name):
    with pytest.raises(ValueError, match=name):
        DoublePendulum(alpha, sigma)


def test_bad_states_and_energy():
    pend = DoublePendulum(1.0, 1.0)
    with pytest.raises(ValueError, match="state"):
        pend.energy([0.0, 0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="state"):
        pend.vector_field(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="energy"):
        pend.check_energy(-3.0)  # = H1
    with pytest.raises(ValueError, match="energy"):
        pend.check_energy(math.nan)


def test_shapes_are_preserved():
    pend = DoublePendulum(1.0, 1.0)
    s = np.zeros((2, 3, 4))
    assert pend.vector_field(s).shape == (2, 3, 4)
    assert pend.jacobian(s).shape == (2, 3, 4, 4)
    assert pend.energy(s).shape == (2, 3)
    assert isinstance(pend.energy(np.zeros(4)), float)
