r"""Parts of the fast mode's quadrature written in LLVM IR for SIMD: four at a time in one register.

numba compiles the fast mode's kernel (:func:`ldpend.fast._panels_sized`) one lane and one
component at a time: its loop vectoriser does not turn that code into vector code, and a scalar
square root costs 8.5 cycles here against 1.7 for a vector one (issue 3, session 17).  This
module builds three of the kernel's steps by hand in LLVM IR on ``<4 x double>``, compiled by
llvmlite (numba's own LLVM binding) for this CPU:

* :func:`panel_rules`: per panel, the vector field and its derivative along the flow at the
  nodes (:func:`ldpend.fast._node_fields`), which rule each component takes (the plain rule, the
  Hermite rule, or the careful quadrature) and the first two rules, for the four lanes of a batch
  side by side (one register per quantity: the layout ``[row, variable, lane]`` in which the
  kernel queues the node states).  Both rules are computed for every component and the one the
  routing test picks is kept by a select, without a branch.
* :func:`careful_start`: the careful quadrature's first stages (:func:`ldpend._quadrature.careful_sized`:
  the interpolant's coefficients, P and P' at the scan points, which intervals between them may
  hold a zero or a minimum), four components side by side.
* :func:`jacobi_pieces`: the Gauss--Jacobi rules on the pieces into which the careful quadrature
  cuts a panel (:func:`ldpend._quadrature._rule`), four pieces side by side, each with its own
  interpolant and rule (:func:`ldpend._quadrature._segment_pieces` records them,
  :func:`ldpend._quadrature._fold_pieces` adds them up in the original order).

Every operation is numba's, in numba's order, with fused multiply-adds exactly where it has them
(``llvm.fma``; no contraction, no fast-math), so the values are the same bit for bit:
``tests/test_simd.py`` checks each function against the numba code it replaces, and the fast
mode's LDs do not change with :func:`ldpend.fast.simd` on or off.  :func:`compile_loop` is the
general builder (a loop over groups of four, a body that emits IR);
``benchmarks/fast_ld.py --part budget`` builds its measurement kernels with it too.

Only the default case is built: 6 nodes, and ``p = 1/2`` (the square root) for the rules.  For
any other resolution or exponent, or if llvmlite cannot compile for this CPU, the functions
return 0.  The fast mode takes all three (its kernel :func:`ldpend.fast._run_batch_simd`) or none
(numba's kernels, :func:`ldpend.fast._kernel_for`), so that each compiled kernel holds one path.
"""

from __future__ import annotations

import ctypes
import threading
import types as pytypes

import numpy as np

__all__ = ["compile_loop", "field", "panel_rules", "careful_start", "jacobi_pieces", "PARAMS"]

#: The length of the parameter block of :func:`panel_rules`' function: lanes, alpha, beta, kappa,
#: kappa_hermite.
PARAMS = 5

_lock = threading.Lock()
_built: dict = {}  # key -> (address, engine) or (0, None); the engines must outlive the calls


def _cached(key, build):
    """The address ``build()`` compiles (``(address, engine, call)``, :func:`compile_loop`), built once
    per process and key (its engine kept alive); 0 if building fails (then the kernel keeps numba's
    code)."""
    with _lock:
        if key not in _built:
            try:
                address, engine, _ = build()
                _built[key] = (int(address), engine)
            except Exception:  # pragma: no cover - llvmlite cannot build for this CPU
                _built[key] = (0, None)
        return _built[key][0]


def _initialise():
    import llvmlite.binding as llvm

    try:
        llvm.initialize_native_target()
        llvm.initialize_native_asmprinter()
    except RuntimeError:  # pragma: no cover - newer llvmlite initialises itself
        pass
    return llvm


def compile_loop(name, n_pointers, n_doubles, body):
    """A function ``void f(double *p_1, ..., double *p_n, double *params)`` compiled by llvmlite
    for this CPU, with ``params = [count, x_1, ..., x_n_doubles]`` (``count``, a multiple of 4, as a
    double): its loop over ``g = 0, 4, ..., count - 4`` runs ``body(b, g, pointers, doubles, t)``,
    ``b`` an IR builder and ``t`` a namespace of helpers: ``v4``, the ``<4 x double>`` type;
    ``fma``, ``sqrt``, ``fabs``, the LLVM intrinsics on it; ``vec(pointer, index)``, a
    ``<4 x double>*`` at ``pointer + index``; ``splat(x)``; ``const(x)``, a constant vector;
    ``i64(k)``, an integer constant; ``n``, the count as an ``i64``; ``setup``, a dict for what
    ``body`` computes once.  ``body`` is first called once with ``g = None`` in the entry block
    (for ``setup``), then once to emit the loop's block.

    Returns ``(address, engine, call)``: the function's address, the MCJIT engine that holds it
    (it must outlive every call) and a ctypes wrapper ``call(*pointers, params)`` taking
    addresses.  Raises whatever llvmlite raises if the IR does not verify or compile."""
    llvm = _initialise()
    from llvmlite import ir

    dbl, i64 = ir.DoubleType(), ir.IntType(64)
    v4 = ir.VectorType(dbl, 4)
    mod = ir.Module(name=name)
    mod.triple = llvm.get_process_triple()
    fn = ir.Function(mod, ir.FunctionType(ir.VoidType(), [dbl.as_pointer()] * (n_pointers + 1)), name=name)
    pointers, params = fn.args[:n_pointers], fn.args[n_pointers]
    entry, loop, block, done = (fn.append_basic_block(label) for label in ("entry", "loop", "block", "done"))
    b = ir.IRBuilder(entry)

    def splat(x):
        v = ir.Constant(v4, ir.Undefined)
        for lane in range(4):
            v = b.insert_element(v, x, ir.Constant(ir.IntType(32), lane))
        return v

    def scalar(k):
        return b.load(b.gep(params, [ir.Constant(i64, k)]), align=8)

    n = b.fptosi(scalar(0), i64)
    doubles = [scalar(k + 1) for k in range(n_doubles)]
    t = pytypes.SimpleNamespace(
        v4=v4, splat=splat, const=lambda x: ir.Constant(v4, [float(x)] * 4), i64=lambda k: ir.Constant(i64, k),
        fma=ir.Function(mod, ir.FunctionType(v4, [v4, v4, v4]), name="llvm.fma.v4f64"),
        sqrt=ir.Function(mod, ir.FunctionType(v4, [v4]), name="llvm.sqrt.v4f64"),
        fabs=ir.Function(mod, ir.FunctionType(v4, [v4]), name="llvm.fabs.v4f64"),
        vec=lambda pointer, index: b.bitcast(b.gep(pointer, [index]), v4.as_pointer()), n=n, setup={})
    body(b, None, pointers, doubles, t)
    b.branch(loop)
    b.position_at_end(loop)
    g = b.phi(i64)
    g.add_incoming(ir.Constant(i64, 0), entry)
    b.cbranch(b.icmp_signed("<", g, n), block, done)
    b.position_at_end(block)
    body(b, g, pointers, doubles, t)
    g.add_incoming(b.add(g, ir.Constant(i64, 4)), b.block)
    b.branch(loop)
    b.position_at_end(done)
    b.ret_void()
    machine = llvm.Target.from_default_triple().create_target_machine(
        cpu=llvm.get_host_cpu_name(), features=llvm.get_host_cpu_features().flatten(), opt=3)
    compiled = llvm.parse_assembly(str(mod))
    compiled.verify()
    engine = llvm.create_mcjit_compiler(compiled, machine)
    engine.finalize_object()
    address = engine.get_function_address(name)
    call = ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * (n_pointers + 1)))(address)
    return address, engine, call


def field(b, t, va, vb, vba, c1, s1, c2, s2, p1, p2):
    """The vector field in IR (builder ``b``, helpers ``t`` of :func:`compile_loop`; ``va``, ``vb``,
    ``vba``: alpha, beta and beta / alpha as vectors) with :func:`ldpend.fast._parts`' and
    :func:`ldpend.fast._field`'s operations in their order: ``(x, s, alpha x, 1/D, u, v, k, p1',
    p2')`` with x = cos(dth), s = sin(dth), D = beta - (alpha x)^2, u = theta1', v = theta2',
    k = alpha s u v (the paper's Eq. (4) in the variables (cos theta_i, sin theta_i, p_i))."""
    x = b.fadd(b.fmul(c1, c2), b.fmul(s1, s2))
    s = b.fsub(b.fmul(s1, c2), b.fmul(c1, s2))
    ax = b.fmul(va, x)
    inv = b.fdiv(t.const(1.0), b.fsub(vb, b.fmul(ax, ax)))
    u = b.fmul(b.fsub(p1, b.fmul(ax, p2)), inv)
    v = b.fmul(b.fsub(b.fmul(vb, p2), b.fmul(ax, p1)), inv)
    k = b.fmul(b.fmul(b.fmul(va, s), u), v)
    return x, s, ax, inv, u, v, k, b.fsub(b.fneg(k), b.fmul(vba, s1)), b.fsub(k, s2)


def _panel_body(wn, hx, hw):
    """The IR body of :func:`panel_rules` (see there) for the rules ``wn``, ``hx``, ``hw``."""
    n_nodes = wn.size
    nh = 2 * n_nodes

    def body(b, g, pointers, doubles, t):
        st, halves, values, kinds, fv_out, dfv_out = pointers
        alpha, beta, kappa, lam = doubles
        c = t.const
        if g is None:
            t.setup.update(va=t.splat(alpha), vb=t.splat(beta), vba=t.splat(b.fdiv(beta, alpha)), vk=t.splat(kappa),
                           vl=t.splat(lam))
            return
        va, vb, vba, vk, vl = (t.setup[key] for key in ("va", "vb", "vba", "vk", "vl"))
        lanes = t.n

        def at(pointer, row):  # element ``row * lanes + g``: lanes g..g+3 of row ``row``
            return t.vec(pointer, b.add(b.mul(t.i64(row), lanes), g))

        half = b.load(at(halves, 0), align=8)
        fv = [[None] * n_nodes for _ in range(4)]
        dfv = [[None] * n_nodes for _ in range(4)]
        for m in range(n_nodes):
            c1, s1, c2, s2, p1, p2 = (b.load(at(st, 6 * m + v), align=8) for v in range(6))
            x, s, ax, inv, u, v, k, q1, q2 = field(b, t, va, vb, vba, c1, s1, c2, s2, p1, p2)
            w = b.fsub(u, v)  # ldpend.fast._node_fields' derivatives, its operations in its order
            xd = b.fmul(b.fneg(s), w)
            sd = b.fmul(x, w)
            dd = b.fmul(b.fmul(b.fmul(c(-2.0), va), ax), xd)
            ud = b.fmul(b.fsub(b.fsub(q1, b.fmul(va, b.fadd(b.fmul(xd, p2), b.fmul(x, q2)))), b.fmul(u, dd)), inv)
            vd = b.fmul(b.fsub(b.fsub(b.fmul(vb, q2), b.fmul(va, b.fadd(b.fmul(xd, p1), b.fmul(x, q1)))),
                               b.fmul(v, dd)), inv)
            kd = b.fmul(va, b.fadd(b.fadd(b.fmul(b.fmul(sd, u), v), b.fmul(b.fmul(s, ud), v)),
                                   b.fmul(b.fmul(s, u), vd)))
            fv[0][m], fv[1][m], fv[2][m], fv[3][m] = u, v, q1, q2
            dfv[0][m], dfv[1][m] = b.fmul(ud, half), b.fmul(vd, half)
            dfv[2][m] = b.fmul(b.fsub(b.fneg(kd), b.fmul(b.fmul(vba, c1), u)), half)
            dfv[3][m] = b.fmul(b.fsub(kd, b.fmul(c2, v)), half)
        for i in range(4):
            f, df = fv[i], dfv[i]
            for m in range(n_nodes):
                b.store(f[m], at(fv_out, i * n_nodes + m), align=8)
                b.store(df[m], at(dfv_out, i * n_nodes + m), align=8)
            ab = [b.call(t.fabs, [f[m]]) for m in range(n_nodes)]
            lo, hi = ab[0], ab[0]
            pos, neg = b.fcmp_ordered(">", f[0], c(0.0)), b.fcmp_ordered("<", f[0], c(0.0))
            for m in range(1, n_nodes):
                lo = b.select(b.fcmp_ordered("<", ab[m], lo), ab[m], lo)
                hi = b.select(b.fcmp_ordered(">", ab[m], hi), ab[m], hi)
                pos = b.or_(pos, b.fcmp_ordered(">", f[m], c(0.0)))
                neg = b.or_(neg, b.fcmp_ordered("<", f[m], c(0.0)))
            plain = c(0.0)
            for m in range(n_nodes):
                plain = b.fadd(plain, b.fmul(c(wn[m]), b.call(t.sqrt, [ab[m]])))
            hv = [c(0.0)] * nh
            for q in range(n_nodes):
                hv = [b.call(t.fma, [c(hx[q, mm]), f[q], hv[mm]]) for mm in range(nh)]
                hv = [b.call(t.fma, [c(hx[n_nodes + q, mm]), df[q], hv[mm]]) for mm in range(nh)]
            herm = c(0.0)
            for mm in range(nh):
                herm = b.call(t.fma, [c(hw[mm]), b.call(t.sqrt, [b.call(t.fabs, [hv[mm]])]), herm])
            careful = b.or_(b.and_(pos, neg), b.fcmp_ordered("<", lo, b.fmul(vl, hi)))
            value = b.select(careful, c(0.0), b.select(b.fcmp_ordered("<", lo, b.fmul(vk, hi)), herm, plain))
            b.store(value, at(values, i), align=8)
            b.store(b.select(careful, c(1.0), c(0.0)), at(kinds, i), align=8)

    return body


def build_panel_rules(wn, hx, hw):
    """Compile :func:`panel_rules`' function for the plain rule's weights ``wn`` (``n_nodes``), the
    Hermite rule ``hx`` (2 ``n_nodes``, 2 ``n_nodes``) and ``hw`` (2 ``n_nodes``) of
    :func:`ldpend._quadrature.hermite_gauss`, and ``p = 1/2``: ``(address, engine, call)`` as
    :func:`compile_loop` returns them (no cache; :func:`panel_rules` keeps one per process)."""
    wn, hx, hw = (np.asarray(a, dtype=np.float64) for a in (wn, hx, hw))
    return compile_loop("panel_rules", 6, PARAMS - 1, _panel_body(wn, hx, hw))


def panel_rules(wn, hx, hw, p):
    r"""The address of a compiled function that does the fast mode's per-panel rules for 4 lanes
    at a time, or 0 where there is none (``p != 1/2``, ``wn.size != 6``, or llvmlite failed).

    The function is ``void f(st, halves, values, kinds, fv, dfv, params)`` (pointers to doubles,
    C order), ``lanes = params[0]`` a multiple of 4, ``params[1:5] = (alpha, beta, kappa,
    kappa_hermite)``:

    * ``st`` (``n_nodes``, 6, lanes): the states at the panel's nodes, as the kernel queues them;
      ``halves`` (lanes): each lane's half-width of the panel (dt/dx);
    * ``fv``, ``dfv`` (4, ``n_nodes``, lanes), out: f_i and d f_i / dx at the nodes, the values
      of :func:`ldpend.fast._node_fields`;
    * ``kinds`` (4, lanes), out: 1 where component i of a lane takes the careful quadrature (a sign
      change on the nodes, or min |f_i| < kappa_hermite max |f_i|), else 0;
    * ``values`` (4, lanes), out: the integral over [-1, 1] of |f_i|^(1/2) by the plain rule
      (``sum_m wn[m] |f_i(x_m)|^(1/2)``, where min |f_i| >= kappa max |f_i|) or by the Hermite rule
      (:func:`ldpend.fast._hermite_rule`, the Gauss rule of ``hw`` on the Hermite interpolant), 0
      for a careful component.

    Compiled once per process and set of rules (a few tenths of a second; the first call pays it)."""
    wn, hx, hw = (np.asarray(a, dtype=np.float64) for a in (wn, hx, hw))
    if p != 0.5 or wn.size != 6:
        return 0
    return _cached(("rules", wn.tobytes(), hx.tobytes(), hw.tobytes()), lambda: build_panel_rules(wn, hx, hw))


def _transpose(b, rows):
    """The 4 x 4 transpose of four ``<4 x double>`` (``out[c][k] = rows[k][c]``), by shuffles."""
    from llvmlite import ir

    def mask(*idx):
        return ir.Constant(ir.VectorType(ir.IntType(32), 4), list(idx))

    r0, r1, r2, r3 = rows
    t0, t1 = b.shuffle_vector(r0, r1, mask(0, 4, 1, 5)), b.shuffle_vector(r0, r1, mask(2, 6, 3, 7))
    t2, t3 = b.shuffle_vector(r2, r3, mask(0, 4, 1, 5)), b.shuffle_vector(r2, r3, mask(2, 6, 3, 7))
    return [b.shuffle_vector(t0, t2, mask(0, 1, 4, 5)), b.shuffle_vector(t0, t2, mask(2, 3, 6, 7)),
            b.shuffle_vector(t1, t3, mask(0, 1, 4, 5)), b.shuffle_vector(t1, t3, mask(2, 3, 6, 7))]


def _careful_body(minv_t, sx, n):
    """The IR body of :func:`careful_start` (see there) for the matrix ``minv_t``, the scan points
    ``sx`` and ``n`` nodes."""
    nd = minv_t.shape[0]
    n_pts = len(sx)
    nm = (n_pts - n) // 2  # the scan points of each margin

    def body(b, g, pointers, doubles, t):
        if g is None:
            t.setup["row"] = b.fptosi(doubles[0], t.n.type)
            t.setup["scan_row"] = b.fptosi(doubles[1], t.n.type)
            return
        datas_t, coefs, scan = pointers
        c = t.const
        row = t.setup["row"]
        dm = [b.load(t.vec(datas_t, b.add(b.mul(t.i64(m), row), g)), align=8) for m in range(nd)]
        coef = [c(0.0)] * nd  # ldpend._quadrature._start's coefficients, its operations in its order
        for m in range(nd):
            coef = [b.call(t.fma, [c(minv_t[m, k]), dm[m], coef[k]]) for k in range(nd)]
        for k0 in range(0, nd, 4):
            for lane, v in enumerate(_transpose(b, coef[k0:k0 + 4])):
                b.store(v, t.vec(coefs, b.add(b.mul(b.add(g, t.i64(lane)), t.i64(nd)), t.i64(k0))), align=8)
        values, slopes = [], []
        for q, x in enumerate(sx):
            if nm <= q < nm + n:  # a node: the data
                values.append(dm[q - nm])
                slopes.append(dm[n + q - nm])
                continue
            vx = c(x)  # a margin's point: P and P' by Horner, as _start
            f = coef[nd - 1]
            for k in range(nd - 2, -1, -1):
                f = b.call(t.fma, [f, vx, coef[k]])
            d = b.fmul(c(nd - 1), coef[nd - 1])
            for k in range(nd - 2, 0, -1):
                d = b.call(t.fma, [d, vx, b.fmul(c(k), coef[k])])
            values.append(f)
            slopes.append(d)
        zero = c(0.0)
        mask = zero
        for q in range(1, n_pts):  # _start's mask: _scan_item_possible | _s_shape_possible
            fa, da, fb, db = values[q - 1], slopes[q - 1], values[q], slopes[q]
            pa, qa, pb, qb = (b.fcmp_ordered(">", v, zero) for v in (fa, da, fb, db))
            fb_nz, da_nz, db_nz = (b.fcmp_unordered("!=", v, zero) for v in (fb, da, db))
            item = b.or_(b.or_(b.fcmp_ordered("==", fa, zero), b.and_(fb_nz, b.xor(pa, pb))),
                         b.and_(b.and_(b.and_(b.and_(fb_nz, da_nz), db_nz), b.xor(qa, qb)), b.xor(qa, pa)))
            h = c(sx[q] - sx[q - 1])
            ch = b.fsub(b.fmul(c(6.0), b.fsub(fb, fa)), b.fmul(b.fmul(c(3.0), b.fadd(da, db)), h))
            s_shape = b.and_(b.and_(b.fcmp_ordered(">", b.fmul(da, db), zero), b.fcmp_ordered("<", b.fmul(ch, da), zero)),
                             b.fcmp_ordered("<", b.fmul(b.call(t.fabs, [b.fsub(db, da)]), h), b.call(t.fabs, [ch])))
            mask = b.fadd(mask, b.select(b.or_(item, s_shape), c(float(2 ** q)), zero))
        scan_row = t.setup["scan_row"]
        for r, v in enumerate(values + slopes + [mask]):
            b.store(v, t.vec(scan, b.add(b.mul(t.i64(r), scan_row), g)), align=8)

    return body


def careful_start(minv_t, xn):
    r"""The address of a compiled function that does the first stages of the careful quadrature
    (:func:`ldpend._quadrature.careful_sized`, its :func:`ldpend._quadrature._start`) for four
    components at a time, or 0 where there is none (``minv_t`` not 12 x 12, i.e. not the Hermite
    interpolant on 6 nodes, or llvmlite failed).

    The function is ``void f(datas_t, coefs, scan, params)``, ``params = [nc, stride, scan_stride]``:
    from the node data of components ``c < nc`` laid out as ``datas_t[datum, c]`` (row length
    ``stride``, at least ``nc`` rounded up to 4), the interpolant's monomial coefficients
    ``coefs[c, k] = sum_m minv_t[m, k] datas[c, m]`` (in that order of m, by fused multiply-adds)
    and its scan ``scan[:, c]`` (row length ``scan_stride``): P and P' at the scan points (by Horner
    at the margins' four, as there; the data at the nodes) and the mask of the scan intervals that
    may hold an item (the flags' comparisons and arithmetic as there): the same values bit for bit,
    the components side by side in a register (``coefs`` and ``scan`` of
    :func:`ldpend._quadrature.workspace`; the columns up to ``nc`` rounded up to 4 are written).
    Compiled once per process and matrix."""
    from . import _quadrature as _q

    minv_t, xn = np.asarray(minv_t, dtype=np.float64), np.asarray(xn, dtype=np.float64)
    if minv_t.shape != (12, 12) or xn.size != 6 or _q.N_MARGIN != 1:
        return 0
    n = xn.size
    sx = [float(_q._scan_point(xn, q)) for q in range(n + 2 + 2 * _q.N_MARGIN)]
    return _cached(("careful", minv_t.tobytes(), np.array(sx).tobytes()),
                   lambda: compile_loop("careful_start", 3, 2, _careful_body(minv_t, sx, n)))


def _pieces_body(tx, tw, nd):
    """The IR body of :func:`jacobi_pieces` (see there)."""
    from llvmlite import ir

    nq = tx.shape[1]

    def body(b, g, pointers, doubles, t):
        if g is None:
            t.setup["n_rows"] = b.fptosi(doubles[0], t.n.type)
            return
        pieces, coefs, out = pointers
        c = t.const

        def row(r):  # lanes g..g+3 of row r of the record
            return b.load(t.vec(pieces, b.add(b.mul(t.i64(r), t.setup["n_rows"]), g)), align=8)

        which, lo, hi, k = row(0), row(1), row(2), row(3)
        # each lane's coefficients (its own interpolant's row of coefs), transposed to one
        # register per coefficient
        rows = [b.mul(b.fptosi(b.extract_element(which, ir.Constant(ir.IntType(32), lane)), t.n.type), t.i64(nd))
                for lane in range(4)]
        coef = []
        for k0 in range(0, nd, 4):
            coef += _transpose(b, [b.load(t.vec(coefs, b.add(r, t.i64(k0))), align=8) for r in rows])
        is1, is2, is3 = (b.fcmp_ordered("==", k, c(float(j))) for j in (1, 2, 3))

        def by_rule(table, m):  # table[k, m] for each lane's k
            v = c(table[0, m])
            for flag, j in ((is1, 1), (is2, 2), (is3, 3)):
                v = b.select(flag, c(table[j, m]), v)
            return v

        half = b.fmul(c(0.5), b.fsub(hi, lo))  # ldpend._quadrature._rule's operations, in its order
        xs = [b.fadd(lo, b.fmul(half, b.fadd(by_rule(tx, m), c(1.0)))) for m in range(nq)]
        fs = [coef[nd - 1]] * nq
        for d in range(nd - 2, -1, -1):
            fs = [b.call(t.fma, [fs[m], xs[m], coef[d]]) for m in range(nq)]
        total = c(0.0)
        for m in range(nq):
            total = b.call(t.fma, [by_rule(tw, m), b.call(t.sqrt, [b.call(t.fabs, [fs[m]])]), total])
        b.store(b.fmul(half, total), t.vec(out, g), align=8)

    return body


def jacobi_pieces(tx, tw, p, nd):
    r"""The address of a compiled function that integrates the careful quadrature's pieces four at
    a time, or 0 where there is none (``p != 1/2``, ``nd`` not a multiple of 4, or llvmlite failed).

    The function is ``void f(pieces, coefs, out, params)``, ``params = [count, n_rows]``: for each
    piece ``i < count`` (rounded up to 4; the record's unused columns must hold valid rows),
    ``pieces[:, i] = (c, lo, hi, k)`` of :func:`ldpend._quadrature._segment_pieces` (``pieces`` has
    ``n_rows`` columns), ``out[i]`` = rule ``k`` of ``(tx, tw)`` (:func:`ldpend._quadrature.rules`) applied to
    |P_c|^(1/2) on [lo, hi], P_c the polynomial ``coefs[c, :nd]``: what
    :func:`ldpend._quadrature._rule` returns, bit for bit, with the pieces side by side in a
    register (each with its own interpolant and rule) and the rule's nodes as independent chains.
    Compiled once per process and set of rules."""
    tx, tw = np.asarray(tx, dtype=np.float64), np.asarray(tw, dtype=np.float64)
    if p != 0.5 or nd % 4 != 0 or tx.shape[0] != 4:
        return 0
    return _cached(("pieces", tx.tobytes(), tw.tobytes(), nd),
                   lambda: compile_loop("jacobi_pieces", 3, 1, _pieces_body(tx, tw, nd)))
