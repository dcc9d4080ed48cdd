"""Test data for the careful quadrature's tests (tests/test_fast.py)."""

import numpy as np


def careful_cubics(rng, xn, nc):
    """Node data, shape (nc, 2 * xn.size) (values at the nodes ``xn``, then derivatives), of ``nc``
    cubics ``scale ((x - r1) (x - r2) + shift) (2.5 - x)``: zeros inside the panel and in its
    margins, near-tangencies (``r2 - r1`` from 1e-6), pairs lifted off the axis by ``shift`` (a
    near-zero minimum), and none."""
    n = xn.size
    datas = np.empty((nc, 2 * n))
    for c in range(nc):
        r1 = rng.uniform(-2.5, 2.5)
        r2 = r1 + rng.choice([rng.uniform(1e-6, 1e-3), rng.uniform(0.01, 3.0)])
        shift = rng.choice([0.0, rng.uniform(-0.05, 0.05)])  # lifts the pair off the axis: a near-zero minimum
        scale = rng.uniform(0.1, 10.0)
        datas[c, :n] = scale * ((xn - r1) * (xn - r2) + shift) * (2.5 - xn)
        datas[c, n:] = scale * ((2.0 * xn - r1 - r2) * (2.5 - xn) - ((xn - r1) * (xn - r2) + shift))
    return datas
