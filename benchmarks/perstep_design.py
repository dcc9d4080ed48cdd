"""A design study for issue 3: what the LD would cost if it were integrated on each Taylor step's own polynomial.

    python benchmarks/perstep_design.py [--rounds 9] [--write]
    python benchmarks/perstep_design.py --aligned [--rounds 9] [--write]

The fast mode (``ldpend.fast``) cuts the time axis into panels of fixed width (a few mean Taylor
steps, shared by a point and its neighbours), finds for every Gauss--Legendre node of a panel the
step that holds it, evaluates that step's Taylor polynomials there one lane at a time (numba,
scalar), and then picks a rule per component.  It takes about 2.5 times the floor (heyoka's
``propagate_until`` of the same states, ``fast_ld.py --part cost``); the issue's target is 1.5.
``profile_fast.py`` found the time beside heyoka's step spread over many small pieces.  This script
measures a different layout, on the cost part's 28 points (140 trajectories, tau = 700, rtol 1e-8,
one thread, the floor's momentum scales), without changing the fast mode:

1. **Nodes per step, four lanes in one register.**  All lanes of a batch take a step together, so
   nodes at fixed fractions of each lane's own step need no search and no double-length time: the
   states at ``n`` Gauss--Legendre nodes of every step, the vector field there and ``sum_i |f_i|^(1/2)``
   are computed for the four lanes at once by a function written in LLVM IR on ``<4 x double>``
   (:func:`nodes_ir`, built by ``ldpend._simd.compile_loop``), called after every step by a numba
   driver that is otherwise ``ldpend._heyoka_step.propagate_until``.  It is the **plain rule
   only** (no zeros located, no other rule): the cost of sampling the integrand, the part every
   layout pays, not an LD (its difference from the fast mode's LD is printed to show that it is the
   same integrand, and how much the cusps cost a rule that ignores them).  The same in numba's
   scalar code at 3 nodes, for comparison; on panels of 4 steps of the batch with the fast mode's 6
   nodes (each lane's node on the step that holds it, chosen by selects or by gathers:
   :func:`panel_ir`), the fast mode's node density (1.5 per step); and per step with the field as
   the derivatives of the Taylor polynomials of part 3's 8-variable flow (:func:`derivative_ir`:
   four Horner recurrences per node, no state and no field).
2. **How often a step needs more than the plain rule**: per lane-step, the components whose signs
   differ among the step's 6 nodes and two ends (a zero inside), and those that the fast mode's
   routing test (``fast.KAPPA``, ``fast.KAPPA_HERMITE``) on the 6 nodes would send to the careful
   quadrature or to the Hermite rule.
3. **The angles' rates as Taylor polynomials for free**: the flow with two more variables,
   ``theta_i / 2**20`` (their rates ``theta_i' / 2**20`` are subexpressions heyoka computes anyway),
   by heyoka's own ``propagate_until``: whether the steps stay the same (the extra variables never
   set heyoka's norms: they stay below 1 for |theta_i| < 2**20 and their coefficients are 2**20
   times smaller than the rates') and what
   they cost.  With them every component of the field on a step is the derivative of a Taylor
   polynomial (exact to the step's order), which a quadrature could use instead of interpolating.
4. **The budget**: the floor per lane-step in nanoseconds, and what fast/floor <= 1.5 leaves per
   component that needs more than the plain rule, after the sampling of part 1.
5. (``--aligned``, its own results file) **The fast mode's own rules on panels of k steps of the
   batch** (:func:`run_aligned`: the node states on each lane's own steps, then ``fast._panels_simd``,
   the fast mode's fields, routing, plain and Hermite rules and careful quadrature): LD and D, R, C,
   S of the 32 regular orbits of ``fast_ld.py``'s POINTS and HOLDOUT against its converged reference,
   and of the 196 regular orbits of its classification part's ``REGULAR_LEVELS`` against theirs
   (:func:`aligned_regular`: whether panels that a point and its neighbours no longer share keep
   the indicators' accuracy), and the time, with the node states by numba or in SIMD
   (:func:`panel_states_ir`).

No test runs this (it times; it is a measurement for the issue notes, made in issue 3's session
21; the machine's speed moves by a third or more between runs minutes apart, so the ratios are the
medians of ratios within rounds, and the nanoseconds those ratios times the floor's fastest round).
``--write`` saves the table to ``benchmarks/results/perstep_design.txt`` (with ``--aligned``:
``perstep_design_aligned.txt``).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import fast_ld as B  # noqa: E402

import ldpend as L  # noqa: E402
from ldpend import _heyoka_step as hs  # noqa: E402
from ldpend import _quadrature as q  # noqa: E402
from ldpend import _simd, fast  # noqa: E402
from ldpend.descriptors import integrate_ld  # noqa: E402

RESULTS = HERE / "results"
TOL = 1e-8
#: The scale of the extra angle variables of part 3 (a power of two: exact).
ANGLE_SCALE = 2.0 ** -20


def _horner(b, t, coefficient, order, d):
    """``sum_o coefficient(o) d^o`` in IR by Horner's rule with fused multiply-adds (numba's order)."""
    y = coefficient(order)
    for o in range(order - 1, -1, -1):
        y = b.call(t.fma, [y, d, coefficient(o)])
    return y


def _sqrt_sum(b, t, f):
    """``sum_i |f_i|^(1/2)`` of the four components ``f`` in IR."""
    r = [b.call(t.sqrt, [b.call(t.fabs, [fi])]) for fi in f]
    return b.fadd(b.fadd(r[0], r[1]), b.fadd(r[2], r[3]))


def _plain_term(b, t, x, sc, weight, acc):
    """``acc + weight sum_i |f_i|^(1/2)``, ``f`` the field at the state ``x`` (momenta times ``sc``), in IR."""
    va, vb, vba = t.setup["va"], t.setup["vb"], t.setup["vba"]
    fld = _simd.field(b, t, va, vb, vba, x[0], x[1], x[2], x[3], b.fmul(x[4], sc), b.fmul(x[5], sc))
    return b.call(t.fma, [t.const(weight), _sqrt_sum(b, t, (fld[4], fld[5], fld[7], fld[8])), acc])


def _add_half(b, t, outp, width, acc):
    """``out += width / 2 * acc`` (four lanes) in IR."""
    out = t.vec(outp, t.i64(0))
    b.store(b.call(t.fma, [b.fmul(t.const(0.5), width), acc, b.load(out, align=8)]), out, align=8)


def _field_setup(b, t, alpha, beta):
    """alpha, beta and beta / alpha as vectors in ``t.setup``, for :func:`_plain_term` (IR, the entry block)."""
    t.setup.update(va=t.splat(alpha), vb=t.splat(beta), vba=t.splat(b.fdiv(beta, alpha)))


def nodes_ir(order, n_nodes):
    """``f(tc, h, scale, ld, params)`` in LLVM IR on ``<4 x double>``: for the four lanes of a batch,
    ``ld += h/2 sum_m w_m sum_i |f_i(x_m)|^(1/2)`` over the ``n_nodes`` Gauss--Legendre nodes of the
    step just taken (``tc``: its Taylor coefficients as heyoka's step writes them, ``[variable,
    order, lane]``; ``h``: the lanes' steps; ``scale``: their momentum scales; ``params``: ``[4,
    alpha, beta]``).  The state at each node by six Horner recurrences, the field by
    ``ldpend._simd.field``.  Returns ``(address, engine, call)``."""
    xn, wn = np.polynomial.legendre.leggauss(n_nodes)

    def body(b, g, pointers, doubles, t):
        tc, hp, scp, outp = pointers
        alpha, beta = doubles
        if g is None:
            _field_setup(b, t, alpha, beta)
            return
        h = b.load(t.vec(hp, t.i64(0)), align=8)
        sc = b.load(t.vec(scp, t.i64(0)), align=8)
        coef = [[b.load(t.vec(tc, t.i64(4 * (v * (order + 1) + o))), align=8) for o in range(order + 1)]
                for v in range(6)]
        acc = t.const(0.0)
        for m in range(n_nodes):
            d = b.fmul(h, t.const(0.5 * (xn[m] + 1.0)))
            x = [_horner(b, t, coef[v].__getitem__, order, d) for v in range(6)]
            acc = _plain_term(b, t, x, sc, wn[m], acc)
        _add_half(b, t, outp, h, acc)

    return _simd.compile_loop(f"perstep_{order}_{n_nodes}", 4, 2, body)


def _panel_starts(b, t, hp, k_steps):
    """The starts of a panel's ``k_steps`` steps and its width, from their sizes ``h`` ([slot, lane]), in IR."""
    starts = [t.const(0.0)]
    for k in range(k_steps):
        starts.append(b.fadd(starts[-1], b.load(t.vec(hp, t.i64(4 * k)), align=8)))
    return starts[:-1], starts[-1]


def _node_in_step(b, t, width, starts, fraction):
    """For the node at ``fraction`` of the panel: the masks ``t >= start_k`` (k >= 1; the node lies in the
    last step whose mask holds, or in the first) and its offset from that step's start, in IR."""
    tm = b.fmul(width, t.const(fraction))
    masks = [b.fcmp_ordered(">=", tm, start) for start in starts[1:]]
    return masks, b.fsub(tm, _selected(b, masks, starts))


def _selected(b, masks, values):
    """``values[k]`` for the last ``k`` whose ``masks[k - 1]`` holds, else ``values[0]``, lane by lane, in IR."""
    value = values[0]
    for mask, other in zip(masks, values[1:]):
        value = b.select(mask, other, value)
    return value


def panel_ir(order, n_nodes, k_steps, gather=False):
    """:func:`nodes_ir` on panels of ``k_steps`` consecutive steps of the batch (each lane's panel: its
    own ``k_steps`` steps): ``f(tc, h, scale, ld, params)`` with ``tc`` the ``k_steps`` steps' Taylor
    coefficients (``[slot, variable, order, lane]``) and ``h`` their sizes (``[slot, lane]``); the nodes
    are the panel's ``n_nodes`` Gauss--Legendre nodes, each evaluated on the step that holds it, chosen
    lane by lane: by selects on the four lanes' registers, or (``gather``) by a masked gather per
    coefficient from each lane's own slot."""
    from llvmlite import ir

    xn, wn = np.polynomial.legendre.leggauss(n_nodes)
    size = 6 * (order + 1) * 4

    def body(b, g, pointers, doubles, t):
        tc, hp, scp, outp = pointers
        alpha, beta = doubles
        if g is None:
            _field_setup(b, t, alpha, beta)
            return
        starts, width = _panel_starts(b, t, hp, k_steps)
        sc = b.load(t.vec(scp, t.i64(0)), align=8)
        if gather:
            vi64 = ir.VectorType(ir.IntType(64), 4)
            pv = ir.VectorType(ir.DoubleType().as_pointer(), 4)
            all_lanes = ir.Constant(ir.VectorType(ir.IntType(1), 4), [1] * 4)
            name = "llvm.masked.gather.v4f64.v4p0"
            gather_f = b.module.globals.get(name) or ir.Function(
                b.module, ir.FunctionType(t.v4, [pv, ir.IntType(32), all_lanes.type, t.v4]), name=name)
            base = b.ptrtoint(tc, ir.IntType(64))
            base = b.insert_element(ir.Constant(vi64, ir.Undefined), base, ir.Constant(ir.IntType(32), 0))
            base = b.shuffle_vector(base, ir.Constant(vi64, ir.Undefined), ir.Constant(ir.VectorType(ir.IntType(32), 4),
                                                                                      [0] * 4))
        else:
            coef = [[[b.load(t.vec(tc, t.i64(k * size + 4 * (v * (order + 1) + o))), align=8)
                      for o in range(order + 1)] for v in range(6)] for k in range(k_steps)]
        acc = t.const(0.0)
        for m in range(n_nodes):
            masks, d = _node_in_step(b, t, width, starts, 0.5 * (xn[m] + 1.0))
            if gather:  # each lane's coefficients from its own slot: one masked gather per coefficient
                slot = ir.Constant(vi64, [0] * 4)
                for mask in masks:
                    slot = b.add(slot, b.zext(mask, vi64))
                lane_offset = b.add(b.mul(slot, ir.Constant(vi64, [8 * size] * 4)), ir.Constant(vi64, [0, 8, 16, 24]))
                address = b.add(base, lane_offset)

                def coefficient(v, o):
                    ptrs = b.inttoptr(b.add(address, ir.Constant(vi64, [32 * (v * (order + 1) + o)] * 4)), pv)
                    return b.call(gather_f, [ptrs, ir.Constant(ir.IntType(32), 8), all_lanes, t.const(0.0)])
            else:
                def coefficient(v, o):
                    return _selected(b, masks, [coef[k][v][o] for k in range(k_steps)])
            x = [_horner(b, t, lambda o, v=v: coefficient(v, o), order, d) for v in range(6)]
            acc = _plain_term(b, t, x, sc, wn[m], acc)
        _add_half(b, t, outp, width, acc)

    return _simd.compile_loop(f"panel_{order}_{n_nodes}_{k_steps}_{int(gather)}", 4, 2, body)


@nb.njit(nogil=True, error_model="numpy")
def _ring_step(step_f, t_end, state, pars, thi, tlo, last_h, tcs, hks, filled, h, limit, rem, ok, done, steps):
    """:func:`_advance` into the next slot of a panel's ring (``tcs[filled]``: the step's coefficients,
    ``hks[filled]``: its sizes).  Returns ``(finished, filled, complete)``: all lanes done, the slots now
    filled, and whether the panel is complete (all ``k`` slots, or the last step: the rest set to size 0)."""
    finished = _advance(step_f, t_end, state, pars, thi, tlo, last_h, tcs[filled], h, limit, rem, ok, done, steps)
    for j in range(thi.size):
        hks[filled, j] = h[j]
    filled += 1
    complete = filled == tcs.shape[0] or finished
    if complete:
        for k in range(filled, tcs.shape[0]):  # a last panel of fewer steps
            for j in range(thi.size):
                hks[k, j] = 0.0
    return finished, filled, complete


@nb.njit(nogil=True, error_model="numpy")
def run_panels(step_f, t_end, state, pars, tcs, hks, max_steps, steps, panel_f, params):
    """:func:`run_ir` with :func:`panel_ir`'s function ``panel_f`` after every ``k`` steps (``tcs``:
    (k, 6, order + 1, lanes), the ring of the panel's steps; ``hks``: (k, lanes), their sizes) and
    after the last (its missing steps of size 0)."""
    lanes = state.shape[1]
    thi, tlo, last_h, limit, h, rem, ok, done = _lane_state(lanes, t_end)
    ld = np.zeros(lanes)
    scale = pars[2].copy()
    slot = 0
    for _ in range(max_steps):
        finished, slot, complete = _ring_step(step_f, t_end, state, pars, thi, tlo, last_h, tcs, hks, slot, h, limit,
                                              rem, ok, done, steps)
        if complete:
            hs._call5(panel_f, tcs.ctypes.data, hks.ctypes.data, scale.ctypes.data, ld.ctypes.data, params.ctypes.data)
            slot = 0
        if finished:
            break
    return ld


@nb.njit(nogil=True)
def _lane_state(lanes, t_end):
    """:func:`_advance`'s arrays for ``lanes`` lanes from time 0: ``thi, tlo, last_h, limit, h, rem, ok, done``."""
    return (np.zeros(lanes), np.zeros(lanes), np.zeros(lanes), np.zeros(lanes), np.zeros(2 * lanes),
            np.full(lanes, t_end), np.ones(lanes, dtype=np.bool_), np.zeros(lanes, dtype=np.bool_))


@nb.njit(nogil=True, error_model="numpy")
def _advance(step_f, t_end, state, pars, thi, tlo, last_h, tc, h, limit, rem, ok, done, steps):
    """One step of every lane (``ldpend._heyoka_step.propagate_until``'s loop body); True when all are done."""
    lanes = thi.size
    for i in range(lanes):
        limit[i] = rem[i] if (ok[i] and not done[i]) else 0.0
    hs._step(step_f, state, pars, thi, tlo, last_h, tc, h, limit, ok)
    n = 0
    for i in range(lanes):
        if ok[i] and not done[i]:
            steps[i] += h[i] != 0.0
            if h[i] == rem[i]:
                done[i] = True
            else:
                rem[i] = hs._dadd(t_end, 0.0, -thi[i], -tlo[i])[0]
        n += done[i] or not ok[i]
    return n == lanes


@nb.njit(nogil=True, error_model="numpy")
def run_ir(step_f, t_end, state, pars, tc, max_steps, steps, nodes_f, params):
    """Every lane to ``t_end`` by heyoka's step, :func:`nodes_ir`'s function ``nodes_f`` after each step; the sums."""
    lanes = state.shape[1]
    thi, tlo, last_h, limit, h, rem, ok, done = _lane_state(lanes, t_end)
    ld = np.zeros(lanes)
    scale = pars[2].copy()
    for _ in range(max_steps):
        finished = _advance(step_f, t_end, state, pars, thi, tlo, last_h, tc, h, limit, rem, ok, done, steps)
        hs._call5(nodes_f, tc.ctypes.data, h.ctypes.data, scale.ctypes.data, ld.ctypes.data, params.ctypes.data)
        if finished:
            break
    return ld


@nb.njit(nogil=True, error_model="numpy")
def run_scalar(step_f, t_end, state, pars, tc, max_steps, steps, xn, wn, alpha, beta):
    """:func:`run_ir` in numba's scalar code (lane by lane, node by node)."""
    lanes = state.shape[1]
    order = tc.shape[1] - 1
    thi, tlo, last_h, limit, h, rem, ok, done = _lane_state(lanes, t_end)
    ld = np.zeros(lanes)
    for _ in range(max_steps):
        finished = _advance(step_f, t_end, state, pars, thi, tlo, last_h, tc, h, limit, rem, ok, done, steps)
        for j in range(lanes):
            sc = pars[2, j]
            acc = 0.0
            for g in range(xn.size):
                d = 0.5 * h[j] * (xn[g] + 1.0)
                x0, x1, x2 = tc[0, order, j], tc[1, order, j], tc[2, order, j]
                x3, x4, x5 = tc[3, order, j], tc[4, order, j], tc[5, order, j]
                for o in range(order - 1, -1, -1):
                    x0 = q.fma(x0, d, tc[0, o, j])
                    x1 = q.fma(x1, d, tc[1, o, j])
                    x2 = q.fma(x2, d, tc[2, o, j])
                    x3 = q.fma(x3, d, tc[3, o, j])
                    x4 = q.fma(x4, d, tc[4, o, j])
                    x5 = q.fma(x5, d, tc[5, o, j])
                u, v, f3, f4 = fast._field(x0, x1, x2, x3, x4 * sc, x5 * sc, alpha, beta)
                acc += wn[g] * (math.sqrt(abs(u)) + math.sqrt(abs(v)) + math.sqrt(abs(f3)) + math.sqrt(abs(f4)))
            ld[j] += 0.5 * h[j] * acc
        if finished:
            break
    return ld


@nb.njit(nogil=True, error_model="numpy")
def _observe(f, pos, neg, lo, hi):
    """The routing test's record of one node's field ``f`` (four components): signs seen, min and max |f_i|."""
    for i in range(4):
        pos[i] |= f[i] > 0.0
        neg[i] |= f[i] < 0.0
        lo[i] = min(lo[i], abs(f[i]))
        hi[i] = max(hi[i], abs(f[i]))


@nb.njit(nogil=True, error_model="numpy")
def _tally(pos, neg, lo, hi, kappa, lam):
    """The fast mode's routing test (``fast._rule_kind``) on a panel's record (:func:`_observe`): how many of
    its four components change sign, go to the careful quadrature, and go to the Hermite rule."""
    changes = careful = hermite = 0
    for i in range(4):
        change = pos[i] and neg[i]
        changes += change
        if change or lo[i] < lam * hi[i]:
            careful += 1
        elif lo[i] < kappa * hi[i]:
            hermite += 1
    return changes, careful, hermite


@nb.njit(nogil=True, error_model="numpy")
def run_counts(step_f, t_end, state, pars, tc, max_steps, xs, alpha, beta, kappa, lam):
    """Every lane to ``t_end``; per lane-step and component, on the field at the step's fractions
    ``xs`` (in [0, 1]): ``[lane-steps, a sign change, min|f| < lam max|f| or a sign change (the
    careful quadrature), else min|f| < kappa max|f| (the Hermite rule)]``."""
    lanes = state.shape[1]
    order = tc.shape[1] - 1
    thi, tlo, last_h, limit, h, rem, ok, done = _lane_state(lanes, t_end)
    steps = np.zeros(lanes, dtype=np.int64)
    out = np.zeros(4, dtype=np.int64)
    x = np.empty(6)
    for _ in range(max_steps):
        before = steps.sum()
        finished = _advance(step_f, t_end, state, pars, thi, tlo, last_h, tc, h, limit, rem, ok, done, steps)
        out[0] += steps.sum() - before
        for j in range(lanes):
            if h[j] == 0.0:
                continue
            sc = pars[2, j]
            lo = np.full(4, np.inf)
            hi = np.zeros(4)
            pos = np.zeros(4, dtype=np.bool_)
            neg = np.zeros(4, dtype=np.bool_)
            for g in range(xs.size):
                d = h[j] * xs[g]
                for v in range(6):
                    y = tc[v, order, j]
                    for o in range(order - 1, -1, -1):
                        y = q.fma(y, d, tc[v, o, j])
                    x[v] = y
                _observe(fast._field(x[0], x[1], x[2], x[3], x[4] * sc, x[5] * sc, alpha, beta), pos, neg, lo, hi)
            changes, careful, hermite = _tally(pos, neg, lo, hi, kappa, lam)
            out[1] += changes
            out[2] += careful
            out[3] += hermite
        if finished:
            break
    return out


@nb.njit(nogil=True, error_model="numpy")
def run_aligned(step_f, t_end, state, pars, tcs, hks, max_steps, steps, xn, wn, hinv, tx, tw, hx, hw, p, alpha, beta,
                kappa, lam, simd_f, qrows, states_f, counts):
    """The LD of each lane on panels of ``k`` steps of the batch (``tcs``: (k, 6, order + 1, lanes), the ring of
    a panel's steps; ``hks``: (k, lanes), their sizes; the last panel may hold fewer), with the fast mode's own
    quadrature (``fast._panels_simd``: its fields at the nodes, routing test, plain and Hermite rules and
    careful quadrature, at 6 nodes and 8-node Jacobi rules; ``simd_f``: ``fast._simd_functions``): each lane's
    node states on the step that holds the node (numba's code, lane by lane and one variable's Horner chain at a
    time, where the fast mode's kernel runs six side by side), the panels queued ``qrows`` at a time.  The
    same as the fast mode but for where the panels lie: on the steps of each lane instead of on a time grid
    shared by a point and its neighbours.  ``states_f``: if not 0, the address of :func:`panel_states_ir`'s
    function, which computes the node states of all four lanes at once (the same values bit for bit).
    ``counts`` (4 int64, or empty): incremented by ``[lane-steps, panel components, careful, Hermite]`` by
    the fast mode's routing test on the fields at the panels' nodes (all lanes)."""
    lanes = state.shape[1]
    params = np.array([4.0])
    scale_dummy = np.zeros(1)
    k_steps = tcs.shape[0]
    order = tcs.shape[2] - 1
    nn = xn.size
    thi, tlo, last_h, limit, h, rem, ok, done = _lane_state(lanes, t_end)
    ld = np.zeros(lanes)
    work = fast._panel_work(lanes, nn, tx.shape[1])
    qst = np.empty((qrows * nn, 6, lanes))
    qhalf = np.empty((qrows, lanes))
    n_panels = np.zeros(lanes, dtype=np.int64)
    start = np.empty(k_steps + 1)
    nq = 0
    slot = 0
    for _ in range(max_steps):
        finished, slot, complete = _ring_step(step_f, t_end, state, pars, thi, tlo, last_h, tcs, hks, slot, h, limit,
                                              rem, ok, done, steps)
        if complete and states_f != 0:  # the node states and half-widths of all lanes at once (panel_states_ir)
            hs._call7(states_f, tcs.ctypes.data, hks.ctypes.data, pars[2].ctypes.data,
                      qst.ctypes.data + 8 * nq * nn * 6 * lanes, qhalf.ctypes.data + 8 * nq * lanes,
                      scale_dummy.ctypes.data, params.ctypes.data)
        elif complete:
            for j in range(lanes):
                start[0] = 0.0
                for k in range(k_steps):
                    start[k + 1] = start[k] + hks[k, j]
                width = start[k_steps]
                for g in range(nn):
                    t = width * (0.5 * (xn[g] + 1.0))
                    k = 0
                    while k + 1 < slot and t >= start[k + 1]:
                        k += 1
                    d = t - start[k]
                    for v in range(6):
                        y = tcs[k, v, order, j]
                        for o in range(order - 1, -1, -1):
                            y = q.fma(y, d, tcs[k, v, o, j])
                        qst[nq * nn + g, v, j] = y * (pars[2, j] if v >= 4 else 1.0)
                qhalf[nq, j] = 0.5 * width
        if complete:
            nq += 1
            slot = 0
            if nq == qrows or finished:
                n_panels[:] = nq
                if counts.size:
                    _count_rules(qst, nq, nn, alpha, beta, kappa, lam, counts)
                fast._panels_simd(qst, 0, nq, n_panels, qhalf, nn, tx.shape[1], xn, wn, hinv, tx, tw, hx, hw, p, alpha,
                                  beta, kappa, lam, ld, work, simd_f)
                nq = 0
        if finished:
            break
    if counts.size:
        counts[0] += steps.sum()
    return ld


@nb.njit(nogil=True, error_model="numpy")
def _count_rules(qst, nq, nn, alpha, beta, kappa, lam, counts):
    """:func:`run_aligned`'s ``counts[1:]`` for the ``nq`` queued panels of ``qst``: components, and those the
    routing test (``fast._rule_kind``'s) sends to the careful quadrature and to the Hermite rule."""
    lanes = qst.shape[2]
    for k in range(nq):
        for j in range(lanes):
            lo = np.full(4, np.inf)
            hi = np.zeros(4)
            pos = np.zeros(4, dtype=np.bool_)
            neg = np.zeros(4, dtype=np.bool_)
            for g in range(nn):
                r = k * nn + g
                _observe(fast._field(qst[r, 0, j], qst[r, 1, j], qst[r, 2, j], qst[r, 3, j], qst[r, 4, j],
                                     qst[r, 5, j], alpha, beta), pos, neg, lo, hi)
            _, careful, hermite = _tally(pos, neg, lo, hi, kappa, lam)
            counts[1] += 4
            counts[2] += careful
            counts[3] += hermite


def panel_states_ir(order, n_nodes, k_steps):
    """:func:`run_aligned`'s node states in LLVM IR, the four lanes in one register: ``f(tc, h, scale, st, half,
    unused, params)`` writes the states at the ``n_nodes`` Gauss--Legendre nodes of the panel of ``k_steps``
    steps (``tc``: [slot, variable, order, lane], ``h``: [slot, lane]) to ``st`` ([node, variable, lane]; the
    momenta multiplied by ``scale``) and its half-width to ``half``, each node on the step that holds it by
    selects (:func:`panel_ir`); the operations of :func:`run_aligned`'s numba code in its order."""
    xn, _ = np.polynomial.legendre.leggauss(n_nodes)
    size = 6 * (order + 1) * 4

    def body(b, g, pointers, doubles, t):
        tc, hp, scp, stp, halfp, _unused = pointers
        if g is None:
            return
        starts, width = _panel_starts(b, t, hp, k_steps)
        sc = b.load(t.vec(scp, t.i64(0)), align=8)
        b.store(b.fmul(t.const(0.5), width), t.vec(halfp, t.i64(0)), align=8)
        for m in range(n_nodes):
            masks, d = _node_in_step(b, t, width, starts, 0.5 * (xn[m] + 1.0))
            for v in range(6):
                def coefficient(o, v=v):
                    return _selected(b, masks, [b.load(t.vec(tc, t.i64(k * size + 4 * (v * (order + 1) + o))), align=8)
                                                for k in range(k_steps)])
                y = _horner(b, t, coefficient, order, d)
                if v >= 4:
                    y = b.fmul(y, sc)
                b.store(y, t.vec(stp, t.i64(4 * (6 * m + v))), align=8)

    return _simd.compile_loop(f"panel_states_{order}_{n_nodes}_{k_steps}", 6, 0, body)


_STATES_IR = {}


def aligned_ld(pend, states, scales, k_steps=4, simd_states=False, counts=None):
    """:func:`run_aligned`'s LD of each of ``states`` (n, 4), the momenta divided by ``scales`` (n,); with
    ``simd_states`` the node states by :func:`panel_states_ir`; ``counts``: :func:`run_aligned`'s."""
    counts = np.zeros(0, dtype=np.int64) if counts is None else counts
    rules = fast._rules(TOL, 0.5)
    xn, wn, hinv, tx, tw, hx, hw, _ = rules
    simd_f = fast._simd_functions(rules, 0.5, fast.BATCH)
    assert np.all(simd_f != 0)
    out = np.empty(states.shape[0])
    for start in range(0, states.shape[0], fast.BATCH):
        block, lanes = fast._padded(states, start)
        ta, step_f, y0, pars = fast._lanes(pend, block, fast.heyoka_tolerance(TOL))
        pars[2] = fast._padded(scales, start)[0]
        y0[4:] /= pars[2]
        steps = np.zeros(fast.BATCH, dtype=np.int64)
        states_f = 0
        if simd_states:
            key = (ta.order, xn.size, k_steps)
            if key not in _STATES_IR:
                _STATES_IR[key] = panel_states_ir(*key)
            states_f = _STATES_IR[key][0]
        ld = run_aligned(step_f, B.TAU, y0, pars, np.zeros((k_steps, 6, ta.order + 1, fast.BATCH)),
                         np.zeros((k_steps, fast.BATCH)), 10**8, steps, xn, wn, hinv, tx, tw, hx, hw, 0.5, pend.alpha,
                         pend.beta, fast.KAPPA, fast.KAPPA_HERMITE, simd_f, 64, states_f, counts)
        out[start:start + lanes] = ld[:lanes]
    return out


def aligned_indicators(pend, energy, theta1, p1, k_steps=4):
    """``chaos_indicators``' LD and D, R, C, S by :func:`aligned_ld` (each neighbour with its centre's momentum
    scale, as the fast mode gives it)."""
    from ldpend.indicators import indicators_from_ld
    from ldpend.section import neighbours

    centre = L.section_state(pend, energy, theta1, p1)
    nb_states, valid = neighbours(pend, energy, theta1, p1, 1e-4)
    _, scales = fast.pilot(pend, centre, B.TAU, TOL)
    ld0 = aligned_ld(pend, centre, scales, k_steps)
    ld_nb = np.full(valid.shape, np.nan)
    flat = nb_states[valid]
    ld_nb[valid] = aligned_ld(pend, flat, np.repeat(scales, valid.sum(axis=1)), k_steps)
    ind = indicators_from_ld(ld0, ld_nb, 1e-4, valid)
    return ld0, ind


def aligned_regular(ks=(4, 6), n=100, seed=21, t_final=5000.0):
    """Part 5's second check, on ``fast_ld.py``'s classification part's regular orbits (its ``regular_orbits``:
    ``n`` points per level of ``REGULAR_LEVELS``, those SALI calls regular, against the fast mode at tol 1e-12
    with quadrature REF2): each layout's worst factor per indicator and how many orbits have one beyond 2 (the
    check that moved ``fast.KAPPA`` in issue 3's session 14)."""
    lines = [f"# the regular orbits of fast_ld.py's classification part: {n} points per level of REGULAR_LEVELS "
             f"(sample_section, seed {seed}), those SALI (t_final {t_final:g}) calls regular; D, R, C, S / converged "
             f"(fast mode, tol 1e-12, quadrature {B.REF2}), rtol {TOL:g}", ""]
    total = {"fast": 0, **{f"k{k}": 0 for k in ks}}
    n_reg = 0
    for alpha, sigma, energy in B.REGULAR_LEVELS:
        pend = L.DoublePendulum(alpha, sigma)
        pts = L.sample_section(pend, energy, n, seed=seed)
        chaotic = L.sali(pend, energy, pts[:, 0], pts[:, 1], t_final=t_final)["chaotic"].to_numpy(dtype=bool)
        reg = pts[~chaotic]
        n_reg += len(reg)
        with fast.quadrature(**B.REF2):
            conv = L.chaos_indicators(pend, energy, reg[:, 0], reg[:, 1], mode="fast", rtol=1e-12, atol=1e-12)
        got = {"fast": L.chaos_indicators(pend, energy, reg[:, 0], reg[:, 1], mode="fast", rtol=TOL, atol=TOL)}
        for k in ks:
            got[f"k{k}"] = aligned_indicators(pend, energy, reg[:, 0], reg[:, 1], k)[1]
        parts = []
        for name, res in got.items():
            f = {k: np.exp(np.abs(np.log(np.asarray(res[k]) / conv[k].to_numpy()))) for k in B.INDICATORS}
            worst = np.maximum.reduce([f[k] for k in B.INDICATORS])
            beyond = int((worst > 2).sum())
            total[name] += beyond
            parts.append(f"{name}: " + ", ".join(f"{k} {f[k].max():.3g}" for k in B.INDICATORS) + f"; {beyond} beyond 2")
        lines.append(f"alpha = {alpha:g}, sigma = {sigma:g}, H0 = {energy:g}: {len(reg)} regular; worst factor "
                     + "; ".join(parts))
    lines.append(f"all levels: {n_reg} regular orbits; with an indicator beyond a factor 2: "
                 + ", ".join(f"{m} {c}" for m, c in total.items()))
    return lines


def part_aligned(rounds, ks=(4, 6)):
    """Part 5: the fast mode's own rules on panels of ``k`` steps of the batch (:func:`run_aligned`, ``k`` in
    ``ks``): LD and D, R, C, S of the regular orbits of ``fast_ld.py``'s POINTS and HOLDOUT against the converged
    reference (the fast mode at tol 1e-15 with fast_ld.py's REF quadrature, as its accuracy part), the fast mode
    itself beside it; and the times against the fast mode's and the floor's on the cost part's points, with the
    node states by numba and by :func:`panel_states_ir` (asserted the same bit for bit)."""
    import pandas as pd

    points = B.POINTS + B.HOLDOUT
    label = np.concatenate([B.sali_labels(B.POINTS), B.sali_labels(B.HOLDOUT)])
    rows = []
    for (alpha, sigma, energy), g in B.groups(points):
        pend = L.DoublePendulum(alpha, sigma)
        th, pp = g.theta1.to_numpy(), g.p1.to_numpy()
        with fast.quadrature(**B.REF):
            ref = L.chaos_indicators(pend, energy, th, pp, mode="fast", rtol=1e-15, atol=1e-15)
        now = L.chaos_indicators(pend, energy, th, pp, mode="fast", rtol=TOL, atol=TOL)
        got = {k: aligned_indicators(pend, energy, th, pp, k) for k in ks}
        for i in range(len(g)):
            row = {"alpha": alpha, "sigma": sigma, "H0": energy, "theta1": th[i], "p1": pp[i],
                   "ld_fast": abs(now.LD[i] / ref.LD[i] - 1)}
            row.update({f"ld_k{k}": abs(got[k][0][i] / ref.LD[i] - 1) for k in ks})
            for k in B.INDICATORS:
                row[f"{k}_fast"] = now[k][i] / ref[k][i]
                row.update({f"{k}_k{kk}": got[kk][1][k][i] / ref[k][i] for kk in ks})
            rows.append(row)
    t = pd.DataFrame(rows)
    reg = label == "regular"
    names = ["fast"] + [f"k{k}" for k in ks]
    lines = [B.header("Design study, part 5: the fast mode's own rules on panels of k steps of the batch (issue 3, "
                      "session 21)").rstrip("\n"), "",
             f"# LD and indicators of the {reg.sum()} SALI-regular orbits of fast_ld.py's POINTS and HOLDOUT at rtol "
             f"{TOL:g}, against the converged reference (the fast mode at tol 1e-15, quadrature {B.REF}); "
             "fast: the fast mode as it is (its panels on a time grid shared by a point and its neighbours); kK: its "
             "rules (6 nodes, fast.KAPPA, fast.KAPPA_HERMITE, the careful quadrature) on panels of K steps of each "
             "lane (each trajectory's own), each neighbour with its centre's momentum scale", ""]
    r = t[reg]
    lines.append(r.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    lines.append("")
    for name in names:
        worst = {k: float(np.exp(np.abs(np.log(r[f"{k}_{name}"]))).max()) for k in B.INDICATORS}
        lines.append(f"{name}: LD max relative error {r[f'ld_{name}'].max():.2e}, median {r[f'ld_{name}'].median():.2e} "
                     f"(within 1e-8: {(r[f'ld_{name}'] < 1e-8).sum()}/{len(r)}); worst factor from the reference: "
                     + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()))
    lines += [""] + aligned_regular(ks)
    # time, on the cost part's points
    groups = [(pend, states, pilot_of) for _, pend, _, _, states, pilot_of in B.cost_groups()]
    lines += ["", "# how often these panels need the other rules (the fast mode's routing test on the fields at their "
              "nodes), per lane-step of the cost part's 140 trajectories (padding lanes included)", ""]
    for k in ks:
        counts = np.zeros(4, dtype=np.int64)
        for pend, states, pilot_of in groups:
            _, scales = fast.pilot(pend, states, B.TAU, TOL)
            aligned_ld(pend, states, scales[pilot_of], k, True, counts)
        lines.append(f"k = {k}: {counts[1] / 4 / counts[0]:.3f} panels, careful {counts[2] / counts[0]:.3f}, Hermite "
                     f"{counts[3] / counts[0]:.3f}, plain {(counts[1] - counts[2] - counts[3]) / counts[0]:.3f} "
                     "components per lane-step")
    panels = panel_counts()
    if panels is not None:
        total, n_hermite, n_careful = panels
        lines.append(f"(the fast mode's base panels, fast_ld_budget.txt: {total / 4 / counts[0]:.3f} panels, careful "
                     f"{n_careful / counts[0]:.3f}, Hermite {n_hermite / counts[0]:.3f} per lane-step, over these "
                     "lane-steps; its sub-panels, fast.SPLIT, not counted)")
    pend, states, pilot_of = groups[0]
    _, scales = fast.pilot(pend, states, B.TAU, TOL)
    assert np.array_equal(aligned_ld(pend, states, scales[pilot_of]),
                          aligned_ld(pend, states, scales[pilot_of], simd_states=True))

    def floor():
        for pend, states, _ in groups:
            B.heyoka_floor(pend, states, TOL)

    def fast_mode():
        for pend, states, pilot_of in groups:
            integrate_ld(pend, states, tau=B.TAU, mode="fast", rtol=TOL, atol=TOL, pilot_of=pilot_of)

    def aligned(k, simd_states):
        def fn():
            for pend, states, pilot_of in groups:
                _, scales = fast.pilot(pend, states, B.TAU, TOL)
                aligned_ld(pend, states, scales[pilot_of], k, simd_states)
        return fn

    timed = [("floor (heyoka_floor)", floor), ("the fast mode", fast_mode),
             (f"k = {ks[0]}, node states by numba", aligned(ks[0], False))]
    timed += [(f"k = {k}, node states by panel_states_ir", aligned(k, True)) for k in ks]
    for _, fn in timed:
        fn()
    seconds = {name: [] for name, _ in timed}
    for _ in range(rounds):
        for name, fn in timed:
            t0 = time.perf_counter()
            fn()
            seconds[name].append(time.perf_counter() - t0)
    fl = np.array(seconds[timed[0][0]])
    fm = np.array(seconds[timed[1][0]])
    lines += ["", f"# time on the cost part's 28 points (140 trajectories), {rounds} interleaved rounds: best, and the "
              "medians of the rounds' ratios to the floor and to the fast mode (the node states by numba and by "
              "panel_states_ir: the same LDs bit for bit, asserted; the pilots, for the momentum scales, included)", ""]
    for name, _ in timed:
        sec = np.array(seconds[name])
        lines.append(f"best {sec.min():.4f} s, /floor {np.median(sec / fl):.3f}, /fast {np.median(sec / fm):.3f}  {name}")
    return "\n".join(lines) + "\n"

def batches(groups):
    """Per batch of ``fast.BATCH`` states: the pendulum, heyoka's integrator, its step's address, the
    initial state (momenta divided by the floor's scales, ``fast.pilot``) and parameters, and how many
    lanes are real (the rest pad the batch)."""
    out = []
    for pend, states in groups:
        _, scales = fast.pilot(pend, states, B.TAU, TOL)
        for start in range(0, states.shape[0], fast.BATCH):
            block, lanes = fast._padded(states, start)
            ta, step_f, y0, pars = fast._lanes(pend, block, fast.heyoka_tolerance(TOL))
            pars[2] = fast._padded(scales, start)[0]
            y0[4:] /= pars[2]
            out.append((pend, ta, step_f, y0, pars, lanes))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=9, help="interleaved timed rounds (default 9)")
    parser.add_argument("--write", action="store_true", help="save the table to benchmarks/results/perstep_design.txt")
    parser.add_argument("--aligned", action="store_true",
                        help="part 5 only: the fast mode's rules on panels of 4 steps of the batch, accuracy and time "
                             "(results/perstep_design_aligned.txt with --write)")
    args = parser.parse_args()
    nb.set_num_threads(1)
    if args.aligned:
        text = part_aligned(args.rounds)
        print(text, end="")
        if args.write:
            (RESULTS / "perstep_design_aligned.txt").write_text(text)
        return
    cost = list(B.cost_groups())
    groups = [(pend, states) for _, pend, _, _, states, _ in cost]
    pilots = [pilot_of for *_, pilot_of in cost]
    work = batches(groups)
    order = work[0][1].order
    compiled = {n: nodes_ir(order, n) for n in (2, 3, 4, 6)}
    panel_k = 4
    panel_fs = {gather: panel_ir(order, fast.N_NODES, panel_k, gather) for gather in (False, True)}
    step8_f, _engine8, _ta8 = step8()
    derivative_fs = {n: derivative_ir(order, n) for n in (3, 6)}
    xn3, wn3 = np.polynomial.legendre.leggauss(3)

    def floor():
        return sum(B.heyoka_floor(pend, states, TOL)[1] for pend, states in groups)

    def driver():
        total = 0
        for pend, ta, step_f, y0, pars, lanes in work:
            steps = np.zeros(fast.BATCH, dtype=np.int64)
            hs.propagate_until(step_f, np.full(fast.BATCH, B.TAU), y0.copy(), pars, np.zeros(fast.BATCH),
                               np.zeros(fast.BATCH), np.zeros(fast.BATCH), np.zeros((6, order + 1, fast.BATCH)), 10**8,
                               np.zeros(fast.BATCH, dtype=np.int64), steps)
            total += steps[:lanes].sum()
        return total

    def over_batches(run_one):
        """A timed function: ``run_one(pend, step_f, y0, pars, steps)`` on every batch (a copy of its initial
        state), the real lanes' LDs concatenated."""
        def fn():
            return np.concatenate([run_one(pend, step_f, y0.copy(), pars, np.zeros(fast.BATCH, dtype=np.int64))[:lanes]
                                   for pend, ta, step_f, y0, pars, lanes in work])
        return fn

    def per_step(n, simd=True):
        if simd:
            return over_batches(lambda pend, step_f, y0, pars, steps: run_ir(
                step_f, B.TAU, y0, pars, np.zeros((6, order + 1, fast.BATCH)), 10**8, steps, compiled[n][0],
                np.array([4.0, pend.alpha, pend.beta])))
        return over_batches(lambda pend, step_f, y0, pars, steps: run_scalar(
            step_f, B.TAU, y0, pars, np.zeros((6, order + 1, fast.BATCH)), 10**8, steps, xn3, wn3, pend.alpha,
            pend.beta))

    def panels(gather):
        return over_batches(lambda pend, step_f, y0, pars, steps: run_panels(
            step_f, B.TAU, y0, pars, np.zeros((panel_k, 6, order + 1, fast.BATCH)), np.zeros((panel_k, fast.BATCH)),
            10**8, steps, panel_fs[gather][0], np.array([4.0, pend.alpha, pend.beta])))

    def derivative(n):
        return over_batches(lambda pend, step_f, y0, pars, steps: run_ir(
            step8_f, B.TAU, np.vstack([y0, np.zeros((2, fast.BATCH))]), pars, np.zeros((8, order + 1, fast.BATCH)),
            10**8, steps, derivative_fs[n][0], np.array([4.0])))

    def fast_mode():
        return np.concatenate([integrate_ld(pend, states, tau=B.TAU, mode="fast", rtol=TOL, atol=TOL,
                                              pilot_of=pilot_of)[0] for (pend, states), pilot_of in zip(groups, pilots)])

    timed = [("floor: heyoka's propagate_until, no LD (fast_ld.py's heyoka_floor)", floor),
             ("the numba driver of heyoka's step, no LD (_heyoka_step.propagate_until)", driver)]
    timed += [(f"per step, SIMD (LLVM IR, 4 lanes), {n} nodes, plain rule only", per_step(n)) for n in (2, 3, 4, 6)]
    timed += [("per step, numba scalar, 3 nodes, plain rule only", per_step(3, simd=False)),
              (f"panels of {panel_k} steps of the batch, SIMD, {fast.N_NODES} nodes, plain rule only, coefficients by "
               "selects", panels(False)),
              (f"panels of {panel_k} steps of the batch, SIMD, {fast.N_NODES} nodes, plain rule only, coefficients by "
               "gathers", panels(True)),
              ("per step, SIMD, 3 nodes, plain rule only, the field as derivatives of the 8-variable flow's polynomials "
               "(part 3)", derivative(3)),
              ("per step, SIMD, 6 nodes, plain rule only, the field as derivatives of the 8-variable flow's polynomials "
               "(part 3)", derivative(6)),
              ("the fast mode as it is (integrate_ld, mode='fast', neighbours on their centre's pilot)", fast_mode)]
    results = {}
    for name, fn in timed:  # compile / warm up
        results[name] = fn()
    seconds = {name: [] for name, _ in timed}
    for _ in range(args.rounds):  # interleaved: a drift of the machine's speed reaches every column of a round alike
        for name, fn in timed:
            t0 = time.perf_counter()
            fn()
            seconds[name].append(time.perf_counter() - t0)
    floor_rounds = np.array(seconds[timed[0][0]])
    ratio = {name: float(np.median(np.array(seconds[name]) / floor_rounds)) for name, _ in timed}
    lane_steps = driver()
    floor_s = float(floor_rounds.min())
    ns_floor = 1e9 * floor_s / lane_steps
    lines = [B.header("Design study: the LD on each Taylor step's own polynomial, four lanes at a time (issue 3, "
                      "session 21)").rstrip("\n"), "",
             f"# 1. Cost, {args.rounds} interleaved rounds: the cost part's 28 points, {sum(s.shape[0] for _, s in groups)} "
             f"trajectories, tau = {B.TAU:g}, rtol {TOL:g}, heyoka order {order}, {lane_steps} lane-steps (each step "
             f"of each trajectory); /floor: the median over the rounds of each round's time over the floor's in that "
             f"round; ns/lane-step: that ratio times the floor's best ({ns_floor:.1f} ns per lane-step)", "",
             f"{'best s':>8}  {'/floor':>6}  {'ns/lane-step':>12}  what"]
    for name, _ in timed:
        lines.append(f"{min(seconds[name]):8.4f}  {ratio[name]:6.3f}  {ratio[name] * ns_floor:12.1f}  {name}")
    ref = results[timed[-1][0]]
    lines.append("")
    lines.append("the plain rule alone against the fast mode's LD (the same integrand; the difference is what "
                 "ignoring the cusps costs):")
    for name, _ in timed[2:-1]:
        rel = np.abs(results[name] / ref - 1)
        lines.append(f"  max {rel.max():.2e}, median {np.median(rel):.2e}: {name}")
    for k6, k8, n in ((3, 9, 3), (5, 10, 6)):
        rel = np.abs(results[timed[k8][0]] / results[timed[k6][0]] - 1)
        lines.append(f"the field as derivatives of the 8-variable flow's polynomials against the states and the field of "
                     f"the 6-variable flow, {n} nodes per step (the same steps, another evaluation): relative difference "
                     f"max {rel.max():.1e}")
    # part 2: how often a step needs more than the plain rule
    xn6 = np.polynomial.legendre.leggauss(6)[0]
    counts = {}
    for label, xs in (("the 6 Gauss-Legendre nodes of the step", 0.5 * (xn6 + 1.0)),
                      ("the 6 nodes and the step's two ends", np.r_[0.0, 0.5 * (xn6 + 1.0), 1.0])):
        c = np.zeros(4, dtype=np.int64)
        for pend, ta, step_f, y0, pars, lanes in work:
            # padding lanes repeat a real one: counted too, their share is the same as the batch's
            c += run_counts(step_f, B.TAU, y0.copy(), pars, np.zeros((6, order + 1, fast.BATCH)), 10**8, xs,
                            pend.alpha, pend.beta, fast.KAPPA, fast.KAPPA_HERMITE)
        counts[label] = c
    lines += ["", "# 2. Per lane-step (all lanes of the batches, padding lanes included), components (of 4) that need more "
              "than the plain rule, by the fast mode's routing test on the field at:", "",
              f"{'sign change':>11}  {'careful':>7}  {'Hermite':>7}  {'plain':>6}  where"]
    for label, c in counts.items():
        n = c[0]
        lines.append(f"{c[1] / n:11.3f}  {c[2] / n:7.3f}  {c[3] / n:7.3f}  {4 - (c[2] + c[3]) / n:6.3f}  {label}")
    lines.append(f"  (careful: a sign change or min|f_i| < KAPPA_HERMITE = {fast.KAPPA_HERMITE} max|f_i|; Hermite: else "
                 f"min|f_i| < KAPPA = {fast.KAPPA} max|f_i|)")
    panels = panel_counts()
    if panels is not None:
        total, n_hermite, n_careful = panels
        lines.append(f"the fast mode's base panels of 4 mean steps, for comparison (fast_ld.py --part budget's counts on "
                     f"the same 140 trajectories, results/fast_ld_budget.txt, over this run's lane-steps): careful "
                     f"{n_careful / lane_steps:.3f}, Hermite {n_hermite / lane_steps:.3f}, plain "
                     f"{(total - n_hermite - n_careful) / lane_steps:.3f} per lane-step, in {total / 4 / lane_steps:.3f} "
                     f"panels per lane-step")
    # part 3: the angle variables
    lines += ["", "# 3. heyoka's propagate_until of the flow with theta_i * 2**-20 added as two more variables", ""]
    lines += angle_variables(groups, args.rounds)
    # part 4: the budget
    driver_ratio = ratio[timed[1][0]]
    sample6 = (ratio[timed[5][0]] - driver_ratio) * ns_floor
    sample3 = (ratio[timed[3][0]] - driver_ratio) * ns_floor
    sample_panels = (ratio[timed[7][0]] - driver_ratio) * ns_floor
    c = counts["the 6 nodes and the step's two ends"]
    special = (c[2] + c[3]) / c[0]
    careful = c[2] / c[0]
    left6 = (1.5 - ratio[timed[5][0]]) * ns_floor  # what the layout may add to its plain-rule run
    left3 = (1.5 - ratio[timed[3][0]]) * ns_floor
    left_panels = (1.5 - ratio[timed[7][0]]) * ns_floor
    lines += ["", "# 4. The budget at fast/floor = 1.5: what each layout's plain-rule run above leaves for the other rules", "",
              f"the floor: {ns_floor:.1f} ns per lane-step; fast/floor <= 1.5 leaves {(1.5 - driver_ratio) * ns_floor:.1f} "
              f"ns per lane-step beside the numba driver's steps",
              f"per step: sampling the integrand (states, field, |f_i|^(1/2), sum) at 6 nodes per step in SIMD takes "
              f"{sample6:.1f} ns per lane-step beyond the driver (3 nodes: {sample3:.1f}); that leaves {left6:.1f} ns per "
              f"lane-step for the {special:.3f} components per lane-step that need the Hermite rule or the careful "
              f"quadrature: {left6 / special:.0f} ns per component ({left6 / special / ns_floor:.2f} of the floor's time per "
              f"lane-step; {left6 / careful:.0f} ns per careful component if the Hermite rule were free); at 3 nodes "
              f"{left3 / special:.0f} ns per component ({left3 / special / ns_floor:.2f})"]
    left_d6 = (1.5 - ratio[timed[10][0]]) * ns_floor
    left_d3 = (1.5 - ratio[timed[9][0]]) * ns_floor
    lines.append(f"per step, the field as derivatives (8 variables): sampling at 6 nodes "
                 f"{(ratio[timed[10][0]] - driver_ratio) * ns_floor:.1f} ns per lane-step beyond the 6-variable driver "
                 f"(3 nodes: {(ratio[timed[9][0]] - driver_ratio) * ns_floor:.1f}); left: {left_d6 / special:.0f} ns per "
                 f"component at 6 nodes ({left_d6 / special / ns_floor:.2f}), {left_d3 / special:.0f} at 3 "
                 f"({left_d3 / special / ns_floor:.2f})")
    if panels is not None:
        total, n_hermite, n_careful = panels
        special_p = (n_hermite + n_careful) / lane_steps
        lines.append(f"panels of {panel_k} steps of the batch (selects): sampling {sample_panels:.1f} ns per lane-step "
                     f"beyond the driver; if they need the other rules as often as the fast mode's base panels "
                     f"({special_p:.3f} components per lane-step), {left_panels / special_p:.0f} ns per component are "
                     f"left ({left_panels / special_p / ns_floor:.2f})")
    lines += [budget_quote(lane_steps)]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.write:
        (RESULTS / "perstep_design.txt").write_text(text)


def panel_counts():
    """``(components, Hermite, careful)`` of the fast mode's base panels in ``results/fast_ld_budget.txt``, or None."""
    try:
        text = (RESULTS / "fast_ld_budget.txt").read_text()
    except OSError:
        return None
    m = re.search(r"components of the field on panels: (\d+);.*?fast\._hermite_rule\) (\d+) .*?careful quadrature (\d+)",
                  text)
    return None if m is None else tuple(int(g) for g in m.groups())


def budget_quote(lane_steps, n_points=28):
    """What ``fast_ld.py --part budget`` measured per component (``results/fast_ld_budget.txt``), for part 4, in
    nanoseconds and in units of that run's floor per lane-step (its floor's ms per point over this run's
    ``lane_steps`` of the same ``n_points`` points: the unit moves with the machine's speed as the times do)."""
    try:
        text = (RESULTS / "fast_ld_budget.txt").read_text()
    except OSError:
        return "(fast_ld_budget.txt not found: run fast_ld.py --part budget for the cost per component)"
    floor = re.search(r"heyoka's bare flow \(the floor\) ([\d.]+) ms per point", text)
    unit = 1e6 * float(floor.group(1)) * n_points / lane_steps if floor else math.nan  # ns per lane-step

    def both(ns):
        return f"{ns} ns ({float(ns) / unit:.2f})"

    careful = re.findall(r"^(a sign change among the nodes|no sign change, .+?)\s{2,}\d+\s+[\d.]+%\s+(\d+)", text, re.M)
    hermite = re.search(r"fast\._hermite_rule\) \d+ \([\d.]+ %\), (\d+) ns each", text)
    ideal = re.search(r"written by hand in LLVM IR.*?\), ([\d.]+) and ([\d.]+) ns", text)
    out = (f"for comparison, fast_ld.py --part budget (results/fast_ld_budget.txt; in parentheses in units of its floor's "
           f"time per lane-step, {unit:.0f} ns): the careful quadrature per component, as the SIMD kernel does it, "
           + "; ".join(f"{name.strip()}: {both(ns)}" for name, ns in careful))
    if hermite:
        out += f"; the Hermite rule {both(hermite.group(1))} (numba's)"
    if ideal:
        out += (f"; the arithmetic alone of a sign change (interpolant, three Newton steps, two Jacobi rules, no scan) "
                f"in LLVM IR {both(ideal.group(2))}, of a node {both(ideal.group(1))}")
    return out


def system8(hy):
    """``fast._system``'s flow and two more variables ``theta_i * ANGLE_SCALE``, whose rates are the flow's own
    subexpressions ``u``, ``v`` (theta_i') times ``ANGLE_SCALE``."""
    six = fast._system(hy)
    c1, s1, c2, s2, q1, q2 = (lhs for lhs, _ in six)
    alpha, beta, scale = hy.par[0], hy.par[1], hy.par[2]
    ax = alpha * (c1 * c2 + s1 * s2)
    det = beta - ax * ax
    u = scale * (q1 - ax * q2) / det
    v = scale * (beta * q2 - ax * q1) / det
    t1, t2 = hy.make_vars("t1", "t2")
    return six + [(t1, ANGLE_SCALE * u), (t2, ANGLE_SCALE * v)]


def step8():
    """heyoka's compiled step for :func:`system8` (batch ``fast.BATCH``, the fast mode's heyoka tolerance at
    ``TOL``), loaded as ``ldpend._heyoka_step`` loads the fast mode's: ``(address, engine, integrator)``
    (``_heyoka_step.compiled_functions`` checks a 6-variable step only; part 1 checks this one by its steps
    and its LDs)."""
    import heyoka as hy

    init = np.zeros((8, fast.BATCH))
    init[0] = init[2] = 1.0
    ta = hy.taylor_adaptive_batch(system8(hy), init, pars=np.ones((3, fast.BATCH)) * [[1.0], [2.0], [1.0]],
                                  tol=fast.heyoka_tolerance(TOL))
    engine, (step, _) = hs._load(ta)
    return step, engine, ta


def derivative_ir(order, n_nodes):
    """:func:`nodes_ir` for :func:`system8`'s steps: each component of the field at a node is the derivative
    of a Taylor polynomial, ``theta_i' = theta_i'(tc) / ANGLE_SCALE``, ``p_i' = P q_i'(tc)`` (``tc``: (8, order +
    1, lanes)), by four Horner recurrences of degree ``order - 1`` on the coefficients ``(o + 1) tc[v, o + 1]``;
    no state and no field."""
    xn, wn = np.polynomial.legendre.leggauss(n_nodes)

    def body(b, g, pointers, doubles, t):
        tc, hp, scp, outp = pointers
        if g is None:
            return
        h = b.load(t.vec(hp, t.i64(0)), align=8)
        sc = b.load(t.vec(scp, t.i64(0)), align=8)
        factors = (t.const(1.0 / ANGLE_SCALE), t.const(1.0 / ANGLE_SCALE), sc, sc)
        coef = [[b.fmul(t.const(o + 1.0), b.load(t.vec(tc, t.i64(4 * (v * (order + 1) + o + 1))), align=8))
                 for o in range(order)] for v in (6, 7, 4, 5)]
        acc = t.const(0.0)
        for m in range(n_nodes):
            d = b.fmul(h, t.const(0.5 * (xn[m] + 1.0)))
            f = [b.fmul(_horner(b, t, coef[i].__getitem__, order - 1, d), factors[i]) for i in range(4)]
            acc = b.call(t.fma, [t.const(wn[m]), _sqrt_sum(b, t, f), acc])
        _add_half(b, t, outp, h, acc)

    return _simd.compile_loop(f"derivative_{order}_{n_nodes}", 4, 0, body)


def angle_variables(groups, rounds):
    """Part 3: heyoka's propagate_until of the 6-variable flow (``fast._system``) against the same flow with
    ``theta_i * ANGLE_SCALE`` added; the steps, the final states and the times."""
    import heyoka as hy

    tol = fast.heyoka_tolerance(TOL)
    init6 = np.zeros((6, fast.BATCH))
    init6[0] = init6[2] = 1.0
    pars = np.ones((3, fast.BATCH)) * [[1.0], [2.0], [1.0]]
    ta6 = hy.taylor_adaptive_batch(fast._system(hy), init6, pars=pars, tol=tol)
    ta8 = hy.taylor_adaptive_batch(system8(hy), np.vstack([init6, np.zeros((2, fast.BATCH))]), pars=pars, tol=tol)
    work = []
    for pend, states in groups:
        _, scales = fast.pilot(pend, states, B.TAU, TOL)
        for start in range(0, states.shape[0], fast.BATCH):
            block, lanes = fast._padded(states, start)
            y0 = fast._lanes(pend, block, tol)[2]
            sc = fast._padded(scales, start)[0]
            y0[4:] /= sc
            work.append((pend, y0, sc, lanes))

    def run(ta, extra):
        steps = 0
        finals = []
        for pend, y0, sc, lanes in work:
            ta.pars[0], ta.pars[1], ta.pars[2] = pend.alpha, pend.beta, sc
            ta.set_time(np.zeros(fast.BATCH))
            ta.state[:6] = y0
            if extra:
                ta.state[6:] = 0.0
            ta.propagate_until(B.TAU)
            steps += sum(r[3] for r in ta.propagate_res[:lanes])
            finals.append(np.array(ta.state[:6, :lanes]))
        return steps, np.concatenate(finals, axis=1)

    s6, f6 = run(ta6, False)
    s8, f8 = run(ta8, True)
    seconds = [[], []]
    for _ in range(rounds):
        for k, (ta, extra) in enumerate(((ta6, False), (ta8, True))):
            t0 = time.perf_counter()
            run(ta, extra)
            seconds[k].append(time.perf_counter() - t0)
    ratio = float(np.median(np.array(seconds[1]) / np.array(seconds[0])))
    return [f"steps: {s6} with 6 variables, {s8} with 8; final states of the 6 bit for bit the same: "
            f"{np.array_equal(f6, f8)} (largest difference {np.max(np.abs(f6 - f8)):.1e})",
            f"{rounds} interleaved rounds: best {min(seconds[0]):.4f} s with 6 variables, {min(seconds[1]):.4f} s with 8; "
            f"the median of the rounds' ratios {ratio:.3f}"]


if __name__ == "__main__":
    main()
