r"""heyoka's own compiled Taylor step, driven from numba: the fast mode's steps without Python.

heyoka compiles, for each integrator, two LLVM functions:

* ``step(state, pars, time, h, tc)``: one adaptive Taylor step of every SIMD lane (the jet, the
  step size ``h[i]`` capped at its input value, the new state, and the Taylor coefficients
  written to ``tc`` of shape (dim, order + 1, lanes));
* ``d_out_f(out, tc, h)``: the Taylor polynomials of the last step evaluated at ``h[i]`` from its
  start.

heyoka.py calls them from C++ loops (``propagate_until``, ``propagate_grid`` and the like).
heyoka.py exposes each integrator's compiled object code (``llvm_state.object_code``).  Here that
object code is loaded into an llvmlite MCJIT engine (llvmlite is numba's LLVM binding, already a
dependency) and the addresses of the two functions are looked up (:func:`compiled_functions`,
which checks one step and one dense output bit for bit against heyoka's own on every load), so
that a numba kernel can take the steps itself: :func:`propagate_until` re-implements heyoka's
batch ``propagate_until`` around the step (the same steps, the same double-length time keeping:
Knuth's two-sum and Dekker's fast two-sum, the same step limit at the end), and the fast mode's
kernel (:func:`ldpend.fast._run_batch`) does the same while it walks its quadrature panels, on
each step's Taylor coefficients.  (Until session 10 of issue 3 a numba re-implementation of
heyoka's ``propagate_grid`` gave the states at the quadrature nodes, bitwise those of heyoka's.)

It differs from heyoka's in one respect only, on failure: a lane whose state turns non-finite stops
alone (heyoka stops the whole batch), so a lane's result never depends on the other lanes.

If anything is missing (no object code, no symbol, a heyoka whose step has another signature: the
self-check of :func:`compiled_functions` fails), :func:`compiled_functions` returns None and the fast
mode calls heyoka's own ``step`` through a C callback instead (``ldpend.fast._python_step``), with
the same results.

References: F. Biscani and D. Izzo, MNRAS 504 (2021) 2614 (heyoka); D. E. Knuth, TAOCP vol. 2,
4.2.2 (two-sum); T. J. Dekker, Numer. Math. 18 (1971) 224 (fast two-sum).
"""

from __future__ import annotations

import glob
import math
import os
import re
import threading

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["compiled_functions", "propagate_until", "OK", "STEP_LIMIT", "NOT_FINITE"]

#: Lane status codes of :func:`propagate_grid` (sticky across calls).
OK, STEP_LIMIT, NOT_FINITE = 0, 1, 2


def _pointer_call(n_args):
    """An intrinsic ``call(address, p1, ..., pn)`` calling ``void f(void *p1, ..., void *pn)``."""

    def call(typingctx, address, *pointers):
        sig = types.void(address, *pointers)

        def codegen(context, builder, signature, args):
            ptr = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [ptr] * n_args)
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(a, ptr) for a in args[1:]])
            return context.get_dummy_value()

        return sig, codegen

    return call


@intrinsic
def _call5(typingctx, address, a, b, c, d, e):
    return _pointer_call(5)(typingctx, address, a, b, c, d, e)


@intrinsic
def _call7(typingctx, address, a, b, c, d, e, f, g):
    return _pointer_call(7)(typingctx, address, a, b, c, d, e, f, g)


@intrinsic
def _call4(typingctx, address, a, b, c, d):
    return _pointer_call(4)(typingctx, address, a, b, c, d)


@intrinsic
def _call3(typingctx, address, a, b, c):
    return _pointer_call(3)(typingctx, address, a, b, c)


_lock = threading.Lock()
_engines: dict = {}  # tol -> (engine, (step, d_out_f)) or None; engines must stay alive


def _load(ta):
    import heyoka as hy
    import llvmlite.binding as llvm

    try:
        llvm.initialize_native_target()
        llvm.initialize_native_asmprinter()
    except RuntimeError:  # pragma: no cover - newer llvmlite initialises itself
        pass
    # heyoka's step calls SLEEF's vector pow (the step-size rule); the library is already loaded
    # by heyoka, this makes its symbols visible to the engine's linker.
    here = os.path.dirname(hy.__file__)
    for pattern in (os.path.join(here, os.pardir, "heyoka.libs", "libsleef*"),
                    os.path.join(here, os.pardir, os.pardir, os.pardir, "libsleef*")):
        for lib in glob.glob(pattern):
            llvm.load_library_permanently(lib)
    # Every external function the code calls must resolve before it is linked: an unresolved
    # symbol is a fatal error inside LLVM (the process would abort), not an exception.
    for name in re.findall(r"^declare [^@]*@([\w.$]+)\(", ta.llvm_state.ir, flags=re.M):
        if not name.startswith("llvm.") and not llvm.address_of_symbol(name):
            return None
    machine = llvm.Target.from_default_triple().create_target_machine()
    engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), machine)
    engine.add_object_file(llvm.ObjectFileRef.from_data(bytes(ta.llvm_state.object_code)))
    engine.finalize_object()
    step = engine.get_function_address("step")
    d_out = engine.get_function_address("d_out_f")
    if not step or not d_out:
        return None
    return engine, (int(step), int(d_out))


def _self_check(ta, functions):
    """One step and one dense output of ``functions`` against heyoka's own, bit for bit."""
    b = ta.batch_size
    state = np.empty((6, b))
    angles = np.linspace(0.3, 2.9, b)
    state[0], state[1] = np.cos(angles), np.sin(angles)
    state[2], state[3] = np.cos(-angles), np.sin(-angles)
    state[4] = np.linspace(-1.0, 2.0, b)
    state[5] = np.linspace(0.5, -0.7, b)
    pars = np.empty((ta.pars.shape[0], b))
    pars[0] = 0.8
    pars[1] = 2.5
    pars[2:] = 2.0  # the fast mode's momentum scale, if it has one
    saved = (np.array(ta.state), np.array(ta.pars), np.array(ta.time))
    try:
        ta.pars[:] = pars
        ta.state[:] = state
        ta.set_time(np.zeros(b))
        ta.step(write_tc=True)
        want_state, want_tc = np.array(ta.state), np.array(ta.tc)
        want_h = np.array([r[1] for r in ta.step_res])
        ta.update_d_output(0.5 * want_h)
        want_out = np.array(ta.d_output)
    finally:
        ta.state[:], ta.pars[:] = saved[0], saved[1]
        ta.set_time(saved[2])
    got_tc = np.zeros((6, ta.order + 1, b))
    got_h = np.full(2 * b, np.inf)
    got_out = np.empty((6, b))
    _check_kernel(functions[0], functions[1], state, pars, got_h, got_tc, np.zeros(b), 0.5 * want_h, got_out)
    return (np.array_equal(state, want_state) and np.array_equal(got_tc, want_tc)
            and np.array_equal(got_h[:b], want_h) and np.array_equal(got_out, want_out))


@nb.njit(cache=True)
def _check_kernel(step_f, d_out_f, state, pars, h, tc, time, dtime, out):
    _call5(step_f, state.ctypes.data, pars.ctypes.data, time.ctypes.data, h.ctypes.data, tc.ctypes.data)
    _call3(d_out_f, out.ctypes.data, tc.ctypes.data, dtime.ctypes.data)


def compiled_functions(ta):
    """Addresses ``(step, d_out_f)`` of heyoka's compiled functions for the integrator ``ta``, or None.

    Loaded once per tolerance and process; None if loading fails or the self-check (one step and
    one dense output, compared bit for bit with heyoka's ``step`` and ``update_d_output``) does not
    pass.  The environment variable ``LDPEND_HEYOKA_LOOP=1`` disables them (the fast mode then
    calls heyoka's own ``step`` through a C callback, with the same results).
    """
    if os.environ.get("LDPEND_HEYOKA_LOOP", "") not in ("", "0"):
        return None
    key = (float(ta.tol), int(ta.batch_size), int(ta.order))
    with _lock:
        if key not in _engines:
            try:
                loaded = _load(ta)
                if loaded is not None and not _self_check(ta, loaded[1]):
                    loaded = None
            except Exception:  # noqa: BLE001 - any failure means: use heyoka's own loop
                loaded = None
            _engines[key] = loaded
        loaded = _engines[key]
    return None if loaded is None else loaded[1]


# --- double-length time (heyoka's dfloat): value hi + lo, |lo| <= ulp(hi) / 2 -------------------

@nb.njit(cache=True, inline="always")
def _two_sum(a, b):
    x = a + b
    z = x - a
    return x, (a - (x - z)) + (b - z)


@nb.njit(cache=True, inline="always")
def _fast_two_sum(a, b):
    x = a + b
    return x, (a - x) + b


@nb.njit(cache=True, inline="always")
def _dadd(ahi, alo, bhi, blo):
    """(ahi + alo) + (bhi + blo) in double length (the NTL quad_float sum heyoka uses)."""
    xh, yh = _two_sum(ahi, bhi)
    xl, yl = _two_sum(alo, blo)
    u, v = _fast_two_sum(xh, yh + xl)
    return _fast_two_sum(u, v + yl)


@nb.njit(cache=True, inline="always")
def _dless(ah, al, bh, bl, or_equal):
    return ah < bh or (ah == bh and (al <= bl if or_equal else al < bl))


@nb.njit(cache=True, inline="always")
def _step(step_f, state, pars, thi, tlo, last_h, tc, h, limit, ok):
    """One step of every lane, lane i capped at ``limit[i]``; the step taken is left in ``h[i]``."""
    b = thi.size
    for i in range(b):
        h[i] = limit[i]
        h[b + i] = limit[i]
    _call5(step_f, state.ctypes.data, pars.ctypes.data, thi.ctypes.data, h.ctypes.data, tc.ctypes.data)
    for i in range(b):
        thi[i], tlo[i] = _dadd(thi[i], tlo[i], h[i], 0.0)
        last_h[i] = h[i]
        finite = math.isfinite(thi[i]) and math.isfinite(tlo[i])
        for v in range(state.shape[0]):
            finite = finite and math.isfinite(state[v, i])
        if not finite:
            ok[i] = False


@nb.njit(cache=True, inline="always")
def _raise_peak(peak, state, i, peak_from):
    """``peak[i]`` raised to the largest ``|state[v, i]|``, ``v >= peak_from``."""
    for v in range(peak_from, state.shape[0]):
        peak[i] = max(peak[i], abs(state[v, i]))


@nb.njit(cache=True, nogil=True)
def propagate_until(step_f, t_end, state, pars, thi, tlo, last_h, tc, max_steps, status, steps, peak=None,
                    peak_from=0):
    """heyoka's batch ``propagate_until(t_end)`` (no events, no callback, no step-size cap) in numba.

    ``t_end`` (lanes): each lane's final time.  ``state`` (dim, lanes), ``thi``, ``tlo``, ``last_h``
    (lanes) and ``tc`` (dim, order + 1, lanes) are the integrator's state, updated in place (the
    Taylor coefficients of the last step are left in ``tc``); ``steps`` is incremented by each
    lane's nonzero steps; ``status`` is set to :data:`STEP_LIMIT` or :data:`NOT_FINITE` for lanes
    that fail (a lane whose status is not :data:`OK` on entry takes no steps).  ``max_steps``
    bounds the batch steps of this call.  ``peak`` (lanes, optional): raised to the largest
    ``|state[v, i]|``, ``v >= peak_from``, of the state on entry and at each step's end (the fast
    mode's pilot: the largest momenta, ``ldpend.fast._pilot``).
    """
    lanes = thi.size
    h = np.empty(2 * lanes)
    limit = np.empty(lanes)
    rem_hi = np.empty(lanes)
    ok = status == OK
    for i in range(lanes):
        rem_hi[i] = _dadd(t_end[i], 0.0, -thi[i], -tlo[i])[0]
        if peak is not None:
            _raise_peak(peak, state, i, peak_from)
    it = 0
    while True:
        for i in range(lanes):
            limit[i] = rem_hi[i] if ok[i] else 0.0
        _step(step_f, state, pars, thi, tlo, last_h, tc, h, limit, ok)
        done = 0
        for i in range(lanes):
            if ok[i]:
                steps[i] += h[i] != 0.0
                if peak is not None:
                    _raise_peak(peak, state, i, peak_from)
            if h[i] == rem_hi[i] or not ok[i]:
                rem_hi[i] = 0.0
                done += 1
            else:
                rem_hi[i] = _dadd(t_end[i], 0.0, -thi[i], -tlo[i])[0]
        it += 1
        if done == lanes:
            break
        if it == max_steps:
            for i in range(lanes):
                if ok[i] and rem_hi[i] != 0.0:
                    status[i] = STEP_LIMIT
                    ok[i] = False
            break
    for i in range(lanes):
        if not ok[i] and status[i] == OK:
            status[i] = NOT_FINITE
