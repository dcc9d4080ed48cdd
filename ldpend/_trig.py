"""sin and cos of one angle together, compiled inline (Cephes' algorithm).

The right-hand side of the double pendulum spends most of its time in four calls to the C
library's ``sin``/``cos``.  :func:`sincos` computes both for one argument with a single range
reduction and two short polynomials: Cody–Waite reduction modulo π/4 with π/4 split in three
parts (DP1 + DP2 + DP3, DP1 and DP2 short enough that the products with the octant index are
exact for |x| < 2**29), then the minimax polynomials of S. L. Moshier's Cephes library
(``sin.c``) on [-π/4, π/4].  Error: a few units in the last place for |x| up to 1e6 (checked
against NumPy in ``tests/test_trig.py``), i.e. far below any integration tolerance.

Reference: S. L. Moshier, *Methods and Programs for Mathematical Functions*, Prentice-Hall
(1989); Cephes Math Library, ``sin.c``.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["sincos"]

_DP1 = 7.85398125648498535156e-1
_DP2 = 3.77489470793079817668e-8
_DP3 = 2.69515142907905952645e-15
_FOPI = 1.27323954473516268615  # 4/π

_S0 = 1.58962301576546568060e-10
_S1 = -2.50507477628578072866e-8
_S2 = 2.75573136213857245213e-6
_S3 = -1.98412698295895385996e-4
_S4 = 8.33333333332211858878e-3
_S5 = -1.66666666666666307295e-1

_C0 = -1.13585365213876817300e-11
_C1 = 2.08757008419747316778e-9
_C2 = -2.75573141792967388112e-7
_C3 = 2.48015872888517045348e-5
_C4 = -1.38888888888730564116e-3
_C5 = 4.16666666666665929218e-2


@nb.njit(cache=True, inline="always", error_model="numpy")
def sincos(x):
    """Return (sin x, cos x) for a finite float x (|x| < 2**29 for full accuracy)."""
    ax = abs(x)
    y = math.floor(ax * _FOPI)
    j = int(y)
    if j & 1:  # map zeros to origin
        j += 1
        y += 1.0
    j &= 7
    z = ((ax - y * _DP1) - y * _DP2) - y * _DP3
    zz = z * z
    ps = z + z * zz * (((((_S0 * zz + _S1) * zz + _S2) * zz + _S3) * zz + _S4) * zz + _S5)
    pc = 1.0 - 0.5 * zz + zz * zz * (((((_C0 * zz + _C1) * zz + _C2) * zz + _C3) * zz + _C4) * zz + _C5)
    # octants 0, 2, 4, 6 after the shift: (sin, cos) = (ps, pc), (pc, -ps), (-ps, -pc), (-pc, ps)
    if j == 0:
        s, c = ps, pc
    elif j == 2:
        s, c = pc, -ps
    elif j == 4:
        s, c = -ps, -pc
    else:
        s, c = -pc, ps
    if x < 0.0:
        s = -s
    return s, c
