"""ldpend._heyoka_step: heyoka's compiled step driven from numba gives heyoka's own results, bit for bit."""

import numpy as np
import pytest

import ldpend as L
from ldpend import _heyoka_step as hs
from ldpend import fast


def _integrator():
    return fast._integrator(1e-8)


def _batch_state(pend, energy, seed):
    pts = L.sample_section(pend, energy, fast.BATCH, seed=seed)
    s = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
    return np.array([np.cos(s[:, 0]), np.sin(s[:, 0]), np.cos(s[:, 1]), np.sin(s[:, 1]), s[:, 2], s[:, 3]])


def test_the_compiled_functions_load_here():
    """On a supported heyoka (the pinned one) the compiled step is found and passes its self-check,
    so the fast mode does not silently fall back to heyoka's loop."""
    assert hs.compiled_functions(_integrator()) is not None


def test_the_switch_turns_them_off(monkeypatch):
    monkeypatch.setenv("LDPEND_HEYOKA_LOOP", "1")
    assert hs.compiled_functions(_integrator()) is None


@pytest.mark.parametrize("sigma,energy,seed", [(1.0, 20.0, 1), (8.0, -9.0, 2), (8.0, 100.0, 3)])
def test_propagate_grid_is_heyokas_bit_for_bit(sigma, energy, seed):
    """The numba loop against ta.propagate_grid on uneven per-lane grids, in two chunks: the states at
    every grid time, the final state and the double-length time are identical."""
    pend = L.DoublePendulum(1.0, sigma)
    y0 = _batch_state(pend, energy, seed)
    ta = _integrator()
    ta.pars[0], ta.pars[1] = pend.alpha, pend.beta
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(0.02, 0.3, size=(400, fast.BATCH))
    grid = np.vstack([np.zeros(fast.BATCH), np.cumsum(gaps, axis=0)])
    chunks = [grid[:201], grid[200:]]  # a chunk starts where the last one ended
    ta.set_time(np.zeros(fast.BATCH))
    ta.state[:] = y0
    want = [ta.propagate_grid(np.ascontiguousarray(c))[1] for c in chunks]
    want_state, want_time = np.array(ta.state), ta.dtime
    f = hs.compiled_functions(ta)
    state, pars = y0.copy(), np.array(ta.pars)
    thi, tlo, last_h = np.zeros(fast.BATCH), np.zeros(fast.BATCH), np.zeros(fast.BATCH)
    tc = np.zeros((6, ta.order + 1, fast.BATCH))
    status, steps = np.zeros(fast.BATCH, np.int64), np.zeros(fast.BATCH, np.int64)
    for c, w in zip(chunks, want):
        out = np.empty((c.shape[0] + 3, 6, fast.BATCH))  # a longer buffer: only the first rows are written
        hs.propagate_grid(f[0], f[1], np.ascontiguousarray(c), state, pars, thi, tlo, last_h, tc, out,
                          10**6, status, steps)
        np.testing.assert_array_equal(out[:c.shape[0]], w)
    np.testing.assert_array_equal(state, want_state)
    np.testing.assert_array_equal(thi, want_time[0])
    np.testing.assert_array_equal(tlo, want_time[1])
    assert np.all(status == hs.OK) and np.all(steps > 100)


def test_fast_mode_is_the_same_with_either_loop(monkeypatch):
    """LDs, final states and step counts of the fast mode, numba loop against heyoka's loop."""
    runs = []
    for switch in ("0", "1"):
        monkeypatch.setenv("LDPEND_HEYOKA_LOOP", switch)
        got = []
        for sigma, energy in ((1.0, 20.0), (8.0, 0.0)):
            pend = L.DoublePendulum(1.0, sigma)
            pts = L.sample_section(pend, energy, 6, seed=11)
            states = L.section_state(pend, energy, pts[:, 0], pts[:, 1])
            ld, final, stats, _ = fast.integrate_ld_fast(pend, states, 300.0, 0.5, 1e-8, workers=1)
            got.append((ld, final, stats))
        runs.append(got)
    for a, b in zip(*runs):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_a_failing_lane_stops_alone():
    """A lane whose state is not finite is flagged NOT_FINITE, its outputs are NaN, and the other
    lanes are those of a clean run (heyoka's loop would stop the whole batch)."""
    pend = L.DoublePendulum(1.0, 1.0)
    y0 = _batch_state(pend, 5.0, 4)
    ta = _integrator()
    f = hs.compiled_functions(ta)
    pars = np.array([[pend.alpha] * fast.BATCH, [pend.beta] * fast.BATCH])
    grid = np.repeat(np.linspace(0.0, 50.0, 101)[:, None], fast.BATCH, axis=1)

    def run(y):
        state = y.copy()
        z = np.zeros(fast.BATCH)
        out = np.empty((101, 6, fast.BATCH))
        status, steps = np.zeros(fast.BATCH, np.int64), np.zeros(fast.BATCH, np.int64)
        hs.propagate_grid(f[0], f[1], grid, state, pars, z.copy(), z.copy(), z.copy(),
                          np.zeros((6, ta.order + 1, fast.BATCH)), out, 10**6, status, steps)
        return out, status

    clean, st_clean = run(y0)
    bad = y0.copy()
    bad[4, 2] = np.nan
    out, st = run(bad)
    assert list(st_clean) == [hs.OK] * 4
    assert list(st) == [hs.OK, hs.OK, hs.NOT_FINITE, hs.OK]
    assert np.all(np.isnan(out[:, :, 2]))
    np.testing.assert_array_equal(np.delete(out, 2, axis=2), np.delete(clean, 2, axis=2))


def test_step_limit_is_flagged():
    pend = L.DoublePendulum(1.0, 1.0)
    ta = _integrator()
    f = hs.compiled_functions(ta)
    pars = np.array([[pend.alpha] * fast.BATCH, [pend.beta] * fast.BATCH])
    grid = np.repeat(np.linspace(0.0, 50.0, 11)[:, None], fast.BATCH, axis=1)
    state = _batch_state(pend, 20.0, 5)
    z = np.zeros(fast.BATCH)
    out = np.empty((11, 6, fast.BATCH))
    status, steps = np.zeros(fast.BATCH, np.int64), np.zeros(fast.BATCH, np.int64)
    hs.propagate_grid(f[0], f[1], grid, state, pars, z.copy(), z.copy(), z.copy(),
                      np.zeros((6, ta.order + 1, fast.BATCH)), out, 20, status, steps)
    assert list(status) == [hs.STEP_LIMIT] * 4
    assert np.all(np.isnan(out[-1]))


def test_bad_shapes_are_refused():
    ta = _integrator()
    f = hs.compiled_functions(ta)
    grid = np.zeros((5, fast.BATCH))
    z = np.zeros(fast.BATCH)
    with pytest.raises(ValueError, match="shapes"):
        hs.propagate_grid(f[0], f[1], grid, np.zeros((6, fast.BATCH)), np.ones((2, fast.BATCH)), z.copy(),
                          z.copy(), z.copy(), np.zeros((6, ta.order + 1, fast.BATCH)),
                          np.empty((4, 6, fast.BATCH)), 10, np.zeros(fast.BATCH, np.int64),
                          np.zeros(fast.BATCH, np.int64))


def test_an_unresolvable_symbol_means_no_compiled_step(monkeypatch):
    """If a function that heyoka's code calls (SLEEF's pow) cannot be found, nothing is linked (LLVM
    would abort the process) and the fast mode falls back to heyoka's loop."""
    import llvmlite.binding as llvm

    monkeypatch.setattr(llvm, "address_of_symbol", lambda name: None)
    assert hs._load(_integrator()) is None
