r"""The non-dimensional double pendulum (paper, section 2).

State vector :math:`\boldsymbol\sigma = (\theta_1, \theta_2, p_1, p_2)`, parameters
:math:`\alpha = l_1/l_2` and :math:`\sigma = m_1/m_2`, from which
:math:`\beta = \alpha^2(1+\sigma)` and :math:`\mu = 1/(1+\sigma)`.

The Hamiltonian (paper, eq. for :math:`\mathcal H`) is

.. math::

    \mathcal H = \tfrac12 \mathbf p^T B^{-1}(\cos\Delta\theta)\,\mathbf p
                 - \frac{\beta}{\alpha}\cos\theta_1 - \cos\theta_2,
    \qquad
    B^{-1}(x) = \frac{1}{\beta - \alpha^2 x^2}
    \begin{pmatrix} 1 & -\alpha x \\ -\alpha x & \beta \end{pmatrix},

with :math:`\Delta\theta = \theta_1 - \theta_2`.  Hamilton's equations (paper,
eq. ``ham_eqs``) are evaluated here in the equivalent, cheaper form

.. math::

    \theta_1' = u, \quad \theta_2' = v, \quad
    p_1' = -K - \frac{\beta}{\alpha}\sin\theta_1, \quad
    p_2' = K - \sin\theta_2, \qquad K = \alpha\, u\, v \sin\Delta\theta,

where :math:`(u, v) = B^{-1}\mathbf p`.  The identity
:math:`\tfrac{\sin\Delta\theta}{2}\,\mathbf p^T C\,\mathbf p = -\alpha u v\sin\Delta\theta`
with the paper's matrix :math:`C = -B^{-1} B' B^{-1}` is checked symbolically in
``tests/test_model.py``.

The equations live in one place, the numba kernels :func:`rhs_kernel`,
:func:`energy_kernel` and :func:`jacobian_kernel`; everything else (the
vectorised methods of :class:`DoublePendulum`, the integrators, the LD) calls
them.  The right-hand side follows the one signature used by every integrator
in :mod:`ldpend.integrate`: ``rhs(t, y, params, out)`` with ``params`` a flat
float64 array whose first two entries are ``(alpha, beta)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from . import _validate
from ._trig import sincos
from .integrate import RHS_SIGNATURE

__all__ = ["DoublePendulum", "Equilibrium", "rhs_kernel", "pendulum_rhs"]


@nb.njit(cache=True, inline="always", error_model="numpy")
def rhs_kernel(y, alpha, beta, out):
    """Hamilton's equations at state ``y[:4]`` written into ``out[:4]``.

    One sine-cosine pair per angle (:func:`ldpend._trig.sincos`, one range reduction for both);
    sin and cos of Δθ come from the angle-difference formulas.
    """
    s1, c1 = sincos(y[0])
    s2, c2 = sincos(y[1])
    p1 = y[2]
    p2 = y[3]
    x = c1 * c2 + s1 * s2  # cos(θ1 − θ2)
    s = s1 * c2 - c1 * s2  # sin(θ1 − θ2)
    ax = alpha * x
    inv_det = 1.0 / (beta - ax * ax)
    u = (p1 - ax * p2) * inv_det
    v = (beta * p2 - ax * p1) * inv_det
    k = alpha * s * u * v
    out[0] = u
    out[1] = v
    out[2] = -k - (beta / alpha) * s1
    out[3] = k - s2


@nb.njit(cache=True, error_model="numpy")
def energy_kernel(y, alpha, beta):
    """The Hamiltonian at state ``y[:4]``."""
    x = math.cos(y[0] - y[1])
    ax = alpha * x
    p1 = y[2]
    p2 = y[3]
    kinetic = 0.5 * (p1 * p1 - 2.0 * ax * p1 * p2 + beta * p2 * p2) / (beta - ax * ax)
    return kinetic - (beta / alpha) * math.cos(y[0]) - math.cos(y[1])


@nb.njit(cache=True, inline="always", error_model="numpy")
def jacobian_parts(y, alpha, beta):
    """The distinct entries of the Jacobian of Hamilton's equations at ``y``.

    Derived from the form ``K = alpha u v sin(dth)`` of the module docstring (it equals the
    paper's block form of section 2 and is checked against SymPy).  Returns
    ``(u_d, v_d, u_p1, u_p2, v_p2, k_d, k_p1, k_p2, a20, a31)``; the matrix is

    .. code-block:: text

        [[ u_d, -u_d,  u_p1,  u_p2],
         [ v_d, -v_d,  u_p2,  v_p2],
         [ a20,  k_d, -k_p1, -k_p2],
         [ k_d,  a31,  k_p1,  k_p2]]
    """
    s1, c1 = sincos(y[0])
    s2, c2 = sincos(y[1])
    p1 = y[2]
    p2 = y[3]
    x = c1 * c2 + s1 * s2
    s = s1 * c2 - c1 * s2
    ax = alpha * x
    inv_det = 1.0 / (beta - ax * ax)
    u = (p1 - ax * p2) * inv_det
    v = (beta * p2 - ax * p1) * inv_det
    # derivatives with respect to dth = th1 - th2
    u_d = alpha * s * (p2 - 2.0 * ax * u) * inv_det
    v_d = alpha * s * (p1 - 2.0 * ax * v) * inv_det
    # derivatives of (u, v) with respect to (p1, p2): B^{-1} (symmetric: v_p1 = u_p2)
    u_p1 = inv_det
    u_p2 = -ax * inv_det
    v_p2 = beta * inv_det
    k_d = alpha * (x * u * v + s * (u_d * v + u * v_d))
    k_p1 = alpha * s * (u_p1 * v + u * u_p2)
    k_p2 = alpha * s * (u_p2 * v + u * v_p2)
    a20 = -k_d - (beta / alpha) * c1
    a31 = -k_d - c2
    return u_d, v_d, u_p1, u_p2, v_p2, k_d, k_p1, k_p2, a20, a31


@nb.njit(cache=True, error_model="numpy")
def jacobian_kernel(y, alpha, beta, out):
    """The 4x4 Jacobian of Hamilton's equations at ``y`` written into ``out`` (:func:`jacobian_parts`)."""
    u_d, v_d, u_p1, u_p2, v_p2, k_d, k_p1, k_p2, a20, a31 = jacobian_parts(y, alpha, beta)
    out[0, 0] = u_d
    out[0, 1] = -u_d
    out[0, 2] = u_p1
    out[0, 3] = u_p2
    out[1, 0] = v_d
    out[1, 1] = -v_d
    out[1, 2] = u_p2
    out[1, 3] = v_p2
    out[2, 0] = a20
    out[2, 1] = k_d
    out[2, 2] = -k_p1
    out[2, 3] = -k_p2
    out[3, 0] = k_d
    out[3, 1] = a31
    out[3, 2] = k_p1
    out[3, 3] = k_p2


@nb.njit(cache=True, inline="always", error_model="numpy")
def apply_jacobian(parts, w, wo, out, oo):
    """``out[oo:oo+4] = DF w[wo:wo+4]`` from the entries of :func:`jacobian_parts`."""
    u_d, v_d, u_p1, u_p2, v_p2, k_d, k_p1, k_p2, a20, a31 = parts
    w0 = w[wo]
    w1 = w[wo + 1]
    w2 = w[wo + 2]
    w3 = w[wo + 3]
    dw = w0 - w1
    out[oo] = u_d * dw + u_p1 * w2 + u_p2 * w3
    out[oo + 1] = v_d * dw + u_p2 * w2 + v_p2 * w3
    out[oo + 2] = a20 * w0 + k_d * w1 - k_p1 * w2 - k_p2 * w3
    out[oo + 3] = k_d * w0 + a31 * w1 + k_p1 * w2 + k_p2 * w3


def _pendulum_rhs(t, y, params, out):
    rhs_kernel(y, params[0], params[1], out)


#: Hamilton's equations as a compiled C callback with the integrators' signature
#: ``rhs(t, y, params, out)``, ``params = [alpha, beta]``.
@functools.cache
def _pendulum_rhs_cfunc():
    """:data:`pendulum_rhs`, compiled (or loaded from numba's disk cache) on first use, not at import."""
    return nb.cfunc(RHS_SIGNATURE, cache=True, error_model="numpy")(_pendulum_rhs)


def __getattr__(attr):  # PEP 562: ``pendulum_rhs`` is made on first access
    if attr == "pendulum_rhs":
        return _pendulum_rhs_cfunc()
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


@nb.njit(cache=True, error_model="numpy")
def _field_batch(states, alpha, beta):
    out = np.empty_like(states)
    for i in range(states.shape[0]):
        rhs_kernel(states[i], alpha, beta, out[i])
    return out


@nb.njit(cache=True, error_model="numpy")
def _energy_batch(states, alpha, beta):
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = energy_kernel(states[i], alpha, beta)
    return out


@nb.njit(cache=True, error_model="numpy")
def _jacobian_batch(states, alpha, beta):
    out = np.empty((states.shape[0], 4, 4))
    for i in range(states.shape[0]):
        jacobian_kernel(states[i], alpha, beta, out[i])
    return out


@dataclass(frozen=True)
class Equilibrium:
    """One equilibrium of Hamilton's equations (paper, section 2).

    Attributes
    ----------
    name : str
        ``"sigma1"`` ... ``"sigma4"`` in the paper's numbering.
    state : ndarray, shape (4,)
        ``(theta1, theta2, 0, 0)`` with the angles in {0, pi}.
    energy : float
        Its energy, one of H1..H4.
    eigenvalues : ndarray, shape (4,)
        Eigenvalues of the Jacobian at the equilibrium, sorted by real then imaginary part.
    stability : str
        ``"center×center"``, ``"saddle×center"`` or ``"saddle×saddle"``.
    """

    name: str
    state: np.ndarray
    energy: float
    eigenvalues: np.ndarray
    stability: str


_STABILITY = {0: "center×center", 1: "saddle×center", 2: "saddle×saddle"}


class DoublePendulum:
    r"""The non-dimensional double pendulum with length ratio ``alpha`` and mass ratio ``sigma``.

    Parameters
    ----------
    alpha : float
        :math:`\alpha = l_1/l_2 > 0`.
    sigma : float
        :math:`\sigma = m_1/m_2 > 0`.

    Attributes
    ----------
    alpha, sigma : float
        The parameters as given.
    beta : float
        :math:`\beta = \alpha^2(1+\sigma)`.
    mu : float
        :math:`\mu = m_2/(m_1+m_2) = 1/(1+\sigma)`.
    params : ndarray
        ``[alpha, beta]``, the flat parameter array passed to :data:`pendulum_rhs`.

    Examples
    --------
    >>> pend = DoublePendulum(alpha=1.0, sigma=1.0)
    >>> pend.beta, pend.critical_energies()
    (2.0, (-3.0, -1.0, 1.0, 3.0))
    """

    def __init__(self, alpha: float, sigma: float):
        self.alpha = _validate.positive_scalar("alpha", alpha)
        self.sigma = _validate.positive_scalar("sigma", sigma)
        self.beta = self.alpha**2 * (1.0 + self.sigma)
        self.mu = 1.0 / (1.0 + self.sigma)
        self.params = np.array([self.alpha, self.beta], dtype=np.float64)

    def __repr__(self) -> str:
        return f"DoublePendulum(alpha={self.alpha!r}, sigma={self.sigma!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, DoublePendulum) and (self.alpha, self.sigma) == (other.alpha, other.sigma)

    def __hash__(self) -> int:
        return hash((self.alpha, self.sigma))

    # -- vectorised evaluation ------------------------------------------------
    @staticmethod
    def _flat(state):
        arr = _validate.finite_array("state", state, last_dim=4)
        return arr.reshape(-1, 4), arr.shape[:-1]

    def energy(self, state) -> np.ndarray | float:
        """The Hamiltonian :math:`\\mathcal H` of state(s) of shape (..., 4)."""
        flat, lead = self._flat(state)
        out = _energy_batch(np.ascontiguousarray(flat), self.alpha, self.beta).reshape(lead)
        return float(out) if out.ndim == 0 else out

    def potential(self, theta1, theta2) -> np.ndarray:
        r"""The potential :math:`\mathcal V = -(\beta/\alpha)\cos\theta_1 - \cos\theta_2` (paper, eq. ``pot_dpend``)."""
        theta1 = np.asarray(theta1, dtype=float)
        theta2 = np.asarray(theta2, dtype=float)
        return -(self.beta / self.alpha) * np.cos(theta1) - np.cos(theta2)

    def vector_field(self, state) -> np.ndarray:
        """Hamilton's equations :math:`\\mathbf F(\\boldsymbol\\sigma)` for state(s) of shape (..., 4)."""
        flat, lead = self._flat(state)
        return _field_batch(np.ascontiguousarray(flat), self.alpha, self.beta).reshape(lead + (4,))

    def jacobian(self, state) -> np.ndarray:
        """The Jacobian :math:`D_{\\boldsymbol\\sigma}\\mathbf F` for state(s) of shape (..., 4), shape (..., 4, 4)."""
        flat, lead = self._flat(state)
        return _jacobian_batch(np.ascontiguousarray(flat), self.alpha, self.beta).reshape(lead + (4, 4))

    # -- equilibria -------------------------------------------------------------
    def critical_energies(self) -> tuple[float, float, float, float]:
        r"""The energies (H1, H2, H3, H4) of the four equilibria (paper, section 2).

        H1 = −α(1+σ)−1 (minimum, (0, 0)), H2 = −α(1+σ)+1 (saddle at (0, π)),
        H3 = α(1+σ)−1 (saddle at (π, 0)), H4 = α(1+σ)+1 (maximum, (π, π)).
        """
        a = self.alpha * (1.0 + self.sigma)
        return (-a - 1.0, -a + 1.0, a - 1.0, a + 1.0)

    def equilibria(self) -> list[Equilibrium]:
        """The four equilibria with their energy, Jacobian eigenvalues and stability type.

        The stability type counts the pairs of real eigenvalues ±λ (saddle directions);
        the remaining pairs are purely imaginary (centres).  The paper finds sigma1
        centre×centre, sigma2 and sigma3 saddle×centre, sigma4 saddle×saddle, for every
        α, σ > 0.
        """
        result = []
        names = ["sigma1", "sigma2", "sigma3", "sigma4"]
        angles = [(0.0, 0.0), (0.0, math.pi), (math.pi, 0.0), (math.pi, math.pi)]
        for name, (t1, t2), h in zip(names, angles, self.critical_energies()):
            state = np.array([t1, t2, 0.0, 0.0])
            jac = self.jacobian(state)
            # At p = 0 the Jacobian is [[0, B^-1], [-H_V, 0]]: its eigenvalues are ±sqrt(m) for the
            # eigenvalues m of B^-1 (-H_V), which are real (B^-1 is positive definite, H_V symmetric).
            m = np.linalg.eigvals(jac[:2, 2:] @ jac[2:, :2]).real
            n_saddle = int(np.sum(m > 0.0))
            root = np.sqrt(m.astype(complex))
            eig = np.concatenate([-root, root]) + 0.0  # + 0.0 turns -0.0 parts into 0.0
            eig = eig[np.lexsort((eig.imag, eig.real))]
            result.append(Equilibrium(name, state, h, eig, _STABILITY[n_saddle]))
        return result

    def check_energy(self, energy, name: str = "energy") -> float:
        """Validate an energy level: finite and above the minimum H1 of the potential."""
        h0 = _validate.finite_scalar(name, energy)
        h1 = self.critical_energies()[0]
        if h0 <= h1:
            raise ValueError(
                f"{name} = {h0!r} is not above the minimum of the potential H1 = {h1!r} "
                f"for alpha={self.alpha}, sigma={self.sigma}: the energy surface is empty"
            )
        return h0
