"""Compiled kernel of the exact hybrid integrator for zero-order-hold input (ROS-free, numba).

The same algorithm as :class:`hopper_sim.hybrid.HybridSimulator` on its zero-order-hold path
(:meth:`~hopper_sim.hybrid.HybridSimulator.advance`): one exact exponential per period while
no guard is near, the guard's Taylor series and safeguarded Newton for an event inside a
period, the model's plastic reset and consistent domain after it. Every matrix comes from the
model and from the Python integrator's flows (:func:`hopper_sim.fast.tables`): the kernel
holds no equation of the robot, only the stepping. Events piling up at one instant end the
call with :data:`STALL`.

State, shared with the Python integrator (:class:`hopper_sim.fast.FastSimulator`):

* ``X`` (9,): the augmented state ``(q, q', u, du/dt, 1)``;
* ``fs`` (N_FS,): slots ``F_*``: time [s], last touchdown [s] (NaN before the first), end
  of the period [s];
* ``ist`` (N_IST,): slots ``I_*``: domain (1..6), touchdowns, apexes, guard kind that fired
  last (-1 none), samples and events written to the buffers, periods done (:func:`run_zoh`);
  both made by :func:`new_state`;
* ``rt``/``rc`` (4,): time and contact of the last four events (the chatter rule).

Guard kinds: ``c`` impact of contact ``c`` (0 ground, 1 stop, 2 bottom), ``3 + c`` its
release, ``6`` apex.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, prange
from numba.core import cgutils, types
from numba.extending import intrinsic

# LLVM may fuse a multiply and an add into one instruction with one rounding (the Taylor sums
# and dot products are chains of them); nothing else of fast math: no reassociation, and NaN
# and infinities keep their meaning (the kernel uses NaN as "none").
FMA = {"contract"}
# No reference counts inside the kernel: its caller owns every array for the whole call, and
# each count is an atomic operation on a table that the threads of a batch share (measured: a
# fifth of a hop's time). So nothing in it allocates; run_batch, which does, keeps them.
COMPILED = {"cache": True, "fastmath": FMA, "_nrt": False}

NX = 9
# Slots of the kernel's state beside X (module constants: numba compiles them as literals).
F_T = 0  # [s] time
F_TOUCHDOWN = 1  # [s] the last touchdown (NaN before the first)
F_END = 2  # [s] the end of the period
N_FS = 3
I_DOMAIN = 0  # 1..6 (0: the consistent one, found by the caller)
I_TOUCHDOWNS = 1
I_APEXES = 2
I_FIRED = 3  # guard kind that fired last (-1: none)
I_SAMPLES = 4  # samples written to the record buffers
I_EVENTS = 5  # events written to the event buffers
I_PERIODS = 6  # periods done (run_zoh)
N_IST = 7


@njit(cache=True)
def new_state(t0: float, domain: int):
    """The kernel's state beside X at time ``t0`` [s] in ``domain`` (0: the consistent one,
    for the caller to find): ``(fs, ist)``, no touchdown yet, no guard fired, buffers empty.
    The one constructor of the simulator, the batch and the studies' loop."""
    fs = np.empty(N_FS)
    fs[F_T], fs[F_TOUCHDOWN], fs[F_END] = t0, np.nan, t0
    ist = np.zeros(N_IST, np.int64)
    ist[I_DOMAIN], ist[I_FIRED] = domain, -1
    return fs, ist


IU, IS = 6, 7
NTAY = 20
MAX_RHO_H = 0.5  # spectral radius rho times the longest Taylor step (HMAX)
# Terms of the Taylor series for a step tau: the fewest m with (rho tau)^m / m! < 1e-20, what
# the longest step gets from its NTAY terms with a margin; a period of 1 ms needs 11 to 14.
TAYLOR_TOL = 1e-20
TERMS_X = tuple((TAYLOR_TOL * math.factorial(m)) ** (1.0 / m) for m in range(1, NTAY))
APEX = 6
OK, FULL, STALL = 0, 2, 3

# Table fields (a tuple of arrays; a batch stacks each along a leading robot axis).
(
    E_FULL,  # (6, 9, 9) expm(A_bar h) of the period h
    E_SUB,  # (6, 9, 9) expm(A_bar h / msub)
    MSUB,  # (6,) substeps of a period within the Taylor range
    TAY,  # (6, 20, 9, 4) Taylor matrices A_bar^m / m!: per column of X, its rows of q' (and
    # a pad); their rows of q follow from those (see _expand)
    HMAX,  # (6,) longest step of the Taylor range [s]
    NG,  # (6,) guards per domain
    GK,  # (6, 4) guard kinds
    GR,  # (6, 4, 9) guard rows
    GRD,  # (6, 4, 9) their time derivatives
    GRDD,  # (6, 4, 9) second derivatives
    GTOL,  # (6, 4) zero tolerance per guard
    CORDER,  # (6, 2) active contacts of a domain, in its Jacobian's order (-1 pad)
    NACT,  # (6,) number of active contacts
    M2D,  # (8,) domain (1..6) of a contact bit mask, 0 if impossible
    CROW,  # (3, 3) contact rows on q
    COFF,  # (3,) contact offsets [m]
    CPROJ,  # (3,) coordinate a contact's projection moves
    LROWS,  # (6, 2, 9) contact forces of a domain as rows on X (CORDER order)
    GACC,  # (6, 3, 9) gap accelerations of every contact in a domain, rows on X
    IMP,  # (8, 3, 3) impulse of each contact (row) of a bit mask from q' (eq. 8)
    DELTA,  # (6, 3, 3) plastic reset map of each domain
    MASS,  # (3, 3) mass matrix (kinetic energy)
) = range(22)
N_FIELDS = 22


@njit(**COMPILED, inline="always")
def _dot4(A, n, d, g, X):
    """Row g of domain d of robot n of a stacked (robots, 6, rows, NX) table, times X."""
    s = 0.0
    for j in range(NX):
        s += A[n, d, g, j] * X[j]
    return s


@njit(**COMPILED, inline="always")
def _matvec(A, n, d, X, out):
    """The (robots, 6, NX, NX) table's matrix of robot n, domain d, times X: the rows of
    q and q'; u, du/dt and 1 move as their own equations say (du/dt constant)."""
    for i in range(6):
        s = 0.0
        for j in range(NX):
            s += A[n, d, i, j] * X[j]
        out[i] = s
    out[IU], out[IS], out[8] = X[IU] + A[n, d, IU, IS] * X[IS], X[IS], X[8]


@njit(**COMPILED, inline="always")
def _terms(hm, tau):
    """Taylor terms that make a step of tau [s] exact (``hm``: the domain's HMAX)."""
    x = MAX_RHO_H * tau / hm  # rho tau
    for m in range(NTAY - 1):
        if x <= TERMS_X[m]:
            return m + 1
    return NTAY


def _vector_of(builder, value, vt):
    """A vector with ``value`` in every lane."""
    v = ir.Constant(vt, ir.Undefined)
    for lane in range(vt.count):
        v = builder.insert_element(v, value, ir.IntType(32)(lane))
    return v


def _c_array(ty, ndim):
    return isinstance(ty, types.Array) and ty.layout == "C" and ty.ndim == ndim


def _vector_fma(builder, vt):
    return cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(vt, [vt] * 3), f"llvm.fma.v{vt.count}f64"
    )


# The Taylor expansion of the flow from a state X, kept in the work array: per term m,
# w_m = (rows of q' of A_bar^m / m!) X, and w_m / (m + 1), which is the term m + 1 of q (the rows
# of q of A_bar^(m+1) / (m+1)! are those of q' of A_bar^m / m! over m + 1, since dq/dt = q').
# One expansion per step serves the state at any time inside it and every guard's Taylor
# coefficients. Each is NTAY x 4 values (three rows and a pad), from work row W_ROW on.
W_ROW = 5
V_ROW = W_ROW + 4  # w_m / (m + 1)
WORK_ROWS = V_ROW + 4  # rows of the work array (NTAY values each)


def _expansion_parts(context, builder, ty, work):
    """Pointers to the expansion's two parts in the work array (rows W_ROW and V_ROW on)."""
    i64 = ir.IntType(64)
    w_a = context.make_array(ty)(context, builder, work)
    return tuple(
        cgutils.get_item_pointer(context, builder, ty, w_a, [i64(row), i64(0)])
        for row in (W_ROW, V_ROW)
    )


@intrinsic
def _expand(typingctx, tay, n, d, X, nt, work):
    """The first ``nt`` terms of the expansion of the flow of robot n's domain d from X into
    ``work`` (``tay``: (robots, 6, NTAY, NX, 4), the rows of q' of A_bar^m / m! by column
    of X), in vector instructions: a term is its nine columns times X by multiply-adds."""
    if not (_c_array(tay, 5) and _c_array(X, 1) and _c_array(work, 2)):
        return None

    def codegen(context, builder, sig, args):
        i64 = ir.IntType(64)
        n, d, nt = (context.cast(builder, args[k], sig.args[k], types.intp) for k in (1, 2, 4))
        vt = ir.VectorType(ir.DoubleType(), 4)
        fma = _vector_fma(builder, vt)
        tay_a = context.make_array(sig.args[0])(context, builder, args[0])
        base = cgutils.get_item_pointer(
            context, builder, sig.args[0], tay_a, [n, d, i64(0), i64(0), i64(0)]
        )
        x_a = context.make_array(sig.args[3])(context, builder, args[3])
        xv = []
        for j in range(NX):
            at = cgutils.get_item_pointer(context, builder, sig.args[3], x_a, [i64(j)])
            xv.append(_vector_of(builder, builder.load(at), vt))
        wbase, vbase = _expansion_parts(context, builder, sig.args[5], args[5])
        with cgutils.for_range(builder, nt) as loop:
            m = loop.index
            term = builder.gep(base, [builder.mul(m, i64(NX * 4))])
            s = ir.Constant(vt, [0.0] * 4)
            for j in range(NX):
                col = builder.bitcast(builder.gep(term, [i64(4 * j)]), vt.as_pointer())
                s = builder.call(fma, [builder.load(col, align=8), xv[j], s])
            at = builder.gep(wbase, [builder.mul(m, i64(4))])
            builder.store(s, builder.bitcast(at, vt.as_pointer()), align=8)
            m1 = builder.sitofp(builder.add(m, i64(1)), ir.DoubleType())
            v = builder.fdiv(s, _vector_of(builder, m1, vt))
            at = builder.gep(vbase, [builder.mul(m, i64(4))])
            builder.store(v, builder.bitcast(at, vt.as_pointer()), align=8)
        return context.get_dummy_value()

    return types.void(tay, n, d, X, nt, work), codegen


@intrinsic
def _expanded_state(typingctx, work, X, tau, nt, out):
    """out[:6] = the state after tau of the expansion in ``work`` (its first ``nt`` terms): the
    sums over the terms by Horner's rule in tau, three rows in a vector."""
    if not (_c_array(work, 2) and _c_array(X, 1) and _c_array(out, 1)):
        return None

    def codegen(context, builder, sig, args):
        i64, i32 = ir.IntType(64), ir.IntType(32)
        nt = context.cast(builder, args[3], sig.args[3], types.intp)
        tau = context.cast(builder, args[2], sig.args[2], types.float64)
        vt = ir.VectorType(ir.DoubleType(), 4)
        fma = _vector_fma(builder, vt)
        tv = _vector_of(builder, tau, vt)
        wbase, vbase = _expansion_parts(context, builder, sig.args[0], args[0])
        zero = ir.Constant(vt, [0.0] * 4)
        acc_v = cgutils.alloca_once_value(builder, zero)  # q': sum of tau^m w_m, m < nt
        acc_q = cgutils.alloca_once_value(builder, zero)  # (q - q0) / tau: m < nt - 1
        with cgutils.for_range(builder, nt) as loop:
            m = builder.sub(builder.sub(nt, i64(1)), loop.index)  # nt - 1 down to 0
            at = builder.bitcast(builder.gep(wbase, [builder.mul(m, i64(4))]), vt.as_pointer())
            w = builder.load(at, align=8)
            builder.store(builder.call(fma, [builder.load(acc_v), tv, w]), acc_v)
            with builder.if_then(builder.icmp_signed("<", m, builder.sub(nt, i64(1)))):
                at = builder.bitcast(builder.gep(vbase, [builder.mul(m, i64(4))]), vt.as_pointer())
                v = builder.load(at, align=8)
                builder.store(builder.call(fma, [builder.load(acc_q), tv, v]), acc_q)
        x_a = context.make_array(sig.args[1])(context, builder, args[1])
        q0 = ir.Constant(vt, ir.Undefined)
        for i in range(3):
            at = cgutils.get_item_pointer(context, builder, sig.args[1], x_a, [i64(i)])
            q0 = builder.insert_element(q0, builder.load(at), i32(i))
        q = builder.call(fma, [builder.load(acc_q), tv, q0])
        v = builder.load(acc_v)
        out_a = context.make_array(sig.args[4])(context, builder, args[4])
        for i in range(3):
            for vec, row in ((q, i), (v, 3 + i)):
                at = cgutils.get_item_pointer(context, builder, sig.args[4], out_a, [i64(row)])
                builder.store(builder.extract_element(vec, i32(i)), at)
        return context.get_dummy_value()

    return types.void(work, X, tau, nt, out), codegen


@njit(**COMPILED, inline="always")
def _state_of(work, X, tau, out, nt):
    """Exact state after tau (within the Taylor range) of the expansion in ``work`` from X
    (:func:`_expand`) over its first ``nt`` terms (:func:`_terms`); u, du/dt and 1 as their
    own equations say."""
    _expanded_state(work, X, tau, nt, out)
    out[IU], out[IS], out[8] = X[IU] + tau * X[IS], X[IS], X[8]


@njit(**COMPILED)
def _state_at(tay, n, d, X, tau, out, nt, work):
    """Exact state after tau (within the Taylor range) from X, robot n, domain d: its
    expansion (:func:`_expand`, ``nt`` terms) summed at tau."""
    _expand(tay, n, d, X, nt, work)
    _state_of(work, X, tau, out, nt)


@njit(**COMPILED)
def _coef(gr, n, d, g, X, work, out, nt):
    """Taylor coefficients of guard g of domain d of robot n (its row on X in ``gr``) along
    the expansion from X in ``work``, the first ``nt`` of them (the rest zero): the row's q
    part on the terms of q, its q' part on those of q', u's on du/dt."""
    out[0] = _dot4(gr, n, d, g, X)
    # the expansion's terms, four values each, in a row: w_m at 4 m, w_m / (m + 1) after them
    ex = work[W_ROW:WORK_ROWS].reshape((WORK_ROWS - W_ROW) * NTAY)
    r0, r1, r2 = gr[n, d, g, 0], gr[n, d, g, 1], gr[n, d, g, 2]
    r3, r4, r5 = gr[n, d, g, 3], gr[n, d, g, 4], gr[n, d, g, 5]
    v = 4 * NTAY
    for m in range(1, nt):
        a, b = v + 4 * (m - 1), 4 * m
        out[m] = (r0 * ex[a] + r1 * ex[a + 1] + r2 * ex[a + 2]) + (
            r3 * ex[b] + r4 * ex[b + 1] + r5 * ex[b + 2]
        )
    for m in range(max(nt, 1), NTAY):
        out[m] = 0.0
    if nt > 1:
        out[1] += gr[n, d, g, IU] * X[IS]


@njit(**COMPILED, inline="always")
def _degree(c, n0):
    """The highest m >= n0 with c[m] != 0 (n0 if none): where Horner's rule starts."""
    top = NTAY - 1
    while top > n0 and c[top] == 0.0:
        top -= 1
    return top


@njit(**COMPILED)
def _root(c, n0, lo, hi):
    """Root in [lo, hi] of the polynomial c[n0:] with p(lo) > 0 >= p(hi): Newton safeguarded
    by bisection (hybrid._root)."""
    tau = hi
    top = _degree(c, n0)
    for _ in range(60):
        f, df = c[top], 0.0
        for m in range(top - 1, n0 - 1, -1):
            df = df * tau + f
            f = f * tau + c[m]
        if f == 0.0:
            return tau
        if f > 0:
            lo = tau
        else:
            hi = tau
        tau_n = tau - f / df if df != 0 else 0.5 * (lo + hi)
        # Converged before the bracket's test: a step that rounds to nothing lands on the
        # bracket's end, and bisecting from there would start the search over.
        if abs(tau_n - tau) < 1e-15:
            return tau_n
        if not lo < tau_n < hi:
            tau_n = 0.5 * (lo + hi)
        if hi - lo < 1e-15:
            return tau_n
        tau = tau_n
    return tau


@njit(**COMPILED)
def _first_nonpositive(c, n0, h):
    """The first of the 32 points h i / 32 (i = 1..32) where the polynomial c[n0:] is <= 0
    (0 if none). Four points at a time: four Horner chains side by side."""
    top = _degree(c, n0)
    for i in range(1, 33, 4):
        t0, t1, t2, t3 = h * i / 32.0, h * (i + 1) / 32.0, h * (i + 2) / 32.0, h * (i + 3) / 32.0
        f0 = f1 = f2 = f3 = 0.0
        for m in range(top, n0 - 1, -1):
            cm = c[m]
            f0 = f0 * t0 + cm
            f1 = f1 * t1 + cm
            f2 = f2 * t2 + cm
            f3 = f3 * t3 + cm
        if f0 <= 0.0:
            return i
        if f1 <= 0.0:
            return i + 1
        if f2 <= 0.0:
            return i + 2
        if f3 <= 0.0:
            return i + 3
    return 0


@njit(**COMPILED)
def _scan_root(c, n0, h):
    """First root after a sign change on 32 points of (0, h] (-1 if none)."""
    i = _first_nonpositive(c, n0, h)
    if i == 0:
        return -1.0
    return _root(c, n0, h * (i - 1) / 32.0, h * i / 32.0)


@njit(**COMPILED)
def _stays_positive(c, j, h):
    """Whether the polynomial c (leading term c[j] t^j > 0, the terms below it within the
    guard's zero) is positive, with a margin for the rounding of its evaluation, at every
    point h i / 32 (i = 1..32) that :func:`_first_nonpositive` evaluates: a bound instead of
    the scan where the leading term outweighs all the terms above it on (0, h]."""
    low, size = c[0], abs(c[0])
    p = 1.0
    for m in range(1, j):
        p *= h
        low -= abs(c[m]) * p
        size += abs(c[m]) * p
    lead, q = c[j], 1.0
    for m in range(j + 1, NTAY):
        q *= h
        lead -= abs(c[m]) * q
        size += abs(c[m]) * q * p * h
    if lead <= 0.0:
        return False
    t1 = h / 32.0
    tj = 1.0
    for _ in range(j):
        tj *= t1
    size += abs(c[j]) * p * h
    return low + tj * lead > 1e-13 * size


@njit(**COMPILED)
def _reentry(c, h, zero):
    """hybrid._reentry: 0 if the guard turns negative at once, the first return to zero in
    (0, h] after it turned positive, -1 if it stays positive."""
    j = -1
    p = h
    for m in range(1, NTAY):
        if abs(c[m]) * p > zero:
            j = m
            break
        p *= h
    if j < 0:
        return -1.0
    if c[j] < 0:
        return 0.0
    if _stays_positive(c, j, h):
        return -1.0
    i = _first_nonpositive(c, 0, h)
    if i == 0:
        return -1.0
    return _root(c, j, h * (i - 1) / 32.0, h * i / 32.0)


@njit(**COMPILED)
def _hermite_dip(g0, g1, d0, d1, h):
    """Whether the cubic Hermite interpolant of a positive guard dips to <= 0 inside."""
    c = d0 * h
    b = 3 * (g1 - g0) - 2 * d0 * h - d1 * h
    a = 2 * (g0 - g1) + d0 * h + d1 * h
    disc = b * b - 3 * a * c
    sq = math.sqrt(max(disc, 0.0))
    for k in range(2):
        if a != 0:
            s = (-b + sq) / (3 * a) if k == 0 else (-b - sq) / (3 * a)
        elif b != 0:
            s = -c / (2 * b)
        else:
            continue
        if disc >= 0 and 0 < s < 1 and ((a * s + b) * s + c) * s + g0 <= 0:
            return True
    return False


@njit(**COMPILED, inline="always")
def _closed_twice(chat, c):
    """Whether contact c closed and released twice at this instant (``chat``: 4 bits each)."""
    return (chat >> (4 * c)) & 15 >= 2


@njit(**COMPILED)
def _contact_of(kind):
    if kind < 0 or kind == APEX:
        return -1
    return kind % 3


# Inlined into its callers: it takes the whole tables tuple (see _event_period_inline).
@njit(**COMPILED, inline="always")
def _consistent_domain(tb, n, X, tol):
    """HopperModel.consistent_domain on the model's rows: candidate contacts closed and not
    separating; the largest subset with compressive forces whose released contacts
    accelerate apart."""
    cr, co, m2d, nact, lrows, gacc = tb[CROW], tb[COFF], tb[M2D], tb[NACT], tb[LROWS], tb[GACC]
    nc, cand = 0, 0  # the candidates, 2 bits each, in the model's order
    for c in (1, 2, 0):  # stop, bottom, ground
        gap = cr[n, c, 0] * X[0] + cr[n, c, 1] * X[1] + cr[n, c, 2] * X[2] + co[n, c]
        rate = cr[n, c, 0] * X[3] + cr[n, c, 1] * X[4] + cr[n, c, 2] * X[5]
        if gap <= tol and rate <= tol:
            cand |= c << (2 * nc)
            nc += 1
    for size in range(nc, -1, -1):  # larger first, generation order within a size
        for s in range(1 << nc):  # bit i of s takes candidate i
            cnt, mask = 0, 0
            for i in range(nc):
                if (s >> i) & 1:
                    cnt += 1
                    mask |= 1 << ((cand >> (2 * i)) & 3)
            if cnt != size or (mask & 6) == 6:
                continue
            d = m2d[n, mask] - 1
            good = True
            for i in range(nact[n, d]):
                if _dot4(lrows, n, d, i, X) < -tol:
                    good = False
            if not good:
                continue
            for i in range(nc):
                c = (cand >> (2 * i)) & 3
                if (mask >> c) & 1 == 0 and _dot4(gacc, n, d, c, X) < -tol:
                    good = False
            if good:
                return d + 1
    mask = 0
    for i in range(nc):
        mask |= 1 << ((cand >> (2 * i)) & 3)
    return m2d[n, mask]


@njit(**COMPILED)
def _kinetic(M, X):
    e = 0.0
    for i in range(3):
        for j in range(3):
            e += 0.5 * X[3 + i] * M[i, j] * X[3 + j]
    return e


@njit(**COMPILED)
def _record(rec_t, rec_x, rec_u, rec_d, ist, t, X, d):
    n = ist[I_SAMPLES]
    if n < len(rec_t):
        rec_t[n] = t
        for i in range(6):
            rec_x[n, i] = X[i]
        rec_u[n] = X[IU]
        rec_d[n] = d
        ist[I_SAMPLES] = n + 1


@njit(**COMPILED, inline="always")
def _fire(tb, n, g, Xev, X, fs, ist, rt, rc, ev_f, ev_i, rec, record):
    """Apply the event of guard g of the current domain at Xev (time fs[F_T])."""
    d0 = ist[I_DOMAIN]
    kind = tb[GK][n, d0 - 1, g]
    for i in range(NX):
        X[i] = Xev[i]
    loss = 0.0
    if record:
        _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], X, d0)
    after = d0
    if kind < 3:  # impact: close the gap exactly, plastic reset onto the consistent set
        c = kind
        i = tb[CPROJ][n, c]
        gap = tb[CROW][n, c, 0] * X[0] + tb[CROW][n, c, 1] * X[1] + tb[CROW][n, c, 2] * X[2]
        X[i] -= (gap + tb[COFF][n, c]) / tb[CROW][n, c, i]
        active = 0  # the contacts in the Jacobian's order, 2 bits each
        na = 0
        for k in range(tb[NACT][n, d0 - 1]):
            active |= tb[CORDER][n, d0 - 1, k] << (2 * na)
            na += 1
        active |= c << (2 * na)
        na += 1
        while True:
            mask = 0
            for k in range(na):
                mask |= 1 << ((active >> (2 * k)) & 3)
            bad = -1
            for k in range(na):
                a = (active >> (2 * k)) & 3
                lam = (
                    tb[IMP][n, mask, a, 0] * X[3]
                    + tb[IMP][n, mask, a, 1] * X[4]
                    + tb[IMP][n, mask, a, 2] * X[5]
                )
                if lam < -1e-12:
                    bad = k
                    break
            if bad < 0:
                break
            low = active & ((1 << (2 * bad)) - 1)  # drop entry ``bad``
            active = low | ((active >> (2 * (bad + 1))) << (2 * bad))
            na -= 1
        e0 = _kinetic(tb[MASS][n], X)
        dp = tb[M2D][n, mask] - 1
        v0, v1, v2 = X[3], X[4], X[5]
        D = tb[DELTA]
        for r in range(3):
            X[3 + r] = D[n, dp, r, 0] * v0 + D[n, dp, r, 1] * v1 + D[n, dp, r, 2] * v2
        loss = e0 - _kinetic(tb[MASS][n], X)
        after = _consistent_domain(tb, n, X, 1e-9)
        if kind == 0:
            ist[I_TOUCHDOWNS] += 1
            fs[F_TOUCHDOWN] = fs[F_T]
    elif kind < APEX:
        c = kind - 3
        mask = 0
        for k in range(tb[NACT][n, d0 - 1]):
            mask |= 1 << tb[CORDER][n, d0 - 1, k]
        after = tb[M2D][n, mask & ~(1 << c)]
    else:
        ist[I_APEXES] += 1
    ist[I_DOMAIN] = after
    ist[I_FIRED] = kind
    # the chatter memory: newest last
    for k in range(3):
        rt[k], rc[k] = rt[k + 1], rc[k + 1]
    rt[3], rc[3] = fs[F_T], _contact_of(kind)
    ne = ist[I_EVENTS]
    if ne < ev_i.shape[0]:
        ev_f[ne, 0] = fs[F_T]
        ev_f[ne, 1] = loss
        for i in range(6):
            ev_f[ne, 2 + i] = Xev[i]  # before the reset
            ev_f[ne, 8 + i] = X[i]
        ev_i[ne, 0] = kind
        ev_i[ne, 1] = d0
        ev_i[ne, 2] = after
        ev_i[ne, 3] = ist[I_TOUCHDOWNS]
        ist[I_EVENTS] = ne + 1
    if record and (after != d0 or kind < 3):
        _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], X, after)


@njit(**COMPILED)
def _closed_at_rest(kind, new, X0, fs, ist, rt, rc, ev_f, ev_i, rec, record):
    """A contact closed at rest: the domain changes, the state does not (no impact)."""
    d0 = ist[I_DOMAIN]
    ne = ist[I_EVENTS]
    if ne < ev_i.shape[0]:
        ev_f[ne, 0], ev_f[ne, 1] = fs[F_T], 0.0
        for i in range(6):
            ev_f[ne, 2 + i] = X0[i]
            ev_f[ne, 8 + i] = X0[i]
        ev_i[ne, 0], ev_i[ne, 1], ev_i[ne, 2], ev_i[ne, 3] = kind, d0, new, ist[I_TOUCHDOWNS]
        ist[I_EVENTS] = ne + 1
    for k in range(3):
        rt[k], rc[k] = rt[k + 1], rc[k + 1]
    rt[3], rc[3] = fs[F_T], _contact_of(kind)
    if record:
        _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], X0, new)
    ist[I_DOMAIN] = new
    ist[I_FIRED] = kind


@njit(**COMPILED, inline="always")
def _contact_changes_at_start(tb, n, d, ng, X0, X, fs, ist, rt, rc, ev_f, ev_i, rec, record):
    """A contact that the new input releases or presses at once, before the state moves:
    fired (True), or nothing to do (False). :meth:`hybrid.HybridSimulator._contact_changes_
    at_start`."""
    GK_, R, Rd, Rdd = tb[GK], tb[GR], tb[GRD], tb[GRDD]
    # A new input can make a contact force tensile at once: release first.
    gmin, gi = 0.0, -1
    for g in range(ng):
        if 3 <= GK_[n, d, g] < APEX:  # a release guard
            v = _dot4(R, n, d, g, X0)
            if gi < 0 or v < gmin:
                gmin, gi = v, g
    if gi >= 0 and gmin < -1e-9:
        _fire(tb, n, gi, X0, X, fs, ist, rt, rc, ev_f, ev_i, rec, record)
        return True
    # ... or press a contact that touches at rest (gap and gap velocity zero): close it.
    jf = ist[I_FIRED]
    released = _contact_of(jf) if 3 <= jf < APEX else -1
    for g in range(ng):
        kind = GK_[n, d, g]
        if kind < 3 and kind != released:
            if (
                abs(_dot4(R, n, d, g, X0)) <= 1e-9
                and abs(_dot4(Rd, n, d, g, X0)) <= 1e-9
                and _dot4(Rdd, n, d, g, X0) < -1e-9
            ):
                new = _consistent_domain(tb, n, X0, 1e-12)
                if new != ist[I_DOMAIN]:
                    _closed_at_rest(kind, new, X0, fs, ist, rt, rc, ev_f, ev_i, rec, record)
                    return True
                break
    return False


@njit(**COMPILED, inline="always")
def _earliest_root(R, n, d, ng, cross, k, reentry, Xs, Xe, h, work, nt):
    """``(tau, guard)`` of the earliest root among the guards ``cross`` marks in step ``k``
    (the expansion from ``Xs`` in ``work``); guard -1 for a false alarm of the interpolant."""
    coef = work[3]
    best_tau, best_g = -1.0, -1
    for g in range(ng):
        if not (cross >> g) & 1:
            continue
        Gs, Ge = _dot4(R, n, d, g, Xs), _dot4(R, n, d, g, Xe)
        if k == 0 and reentry[g] > -2.0:
            tau = reentry[g]
        elif Gs <= 0:
            tau = 0.0
        elif Ge <= 0:
            _coef(R, n, d, g, Xs, work, coef, nt)
            tau = _root(coef, 0, 0.0, h)
        else:
            _coef(R, n, d, g, Xs, work, coef, nt)
            tau = _scan_root(coef, 0, h)
            if tau < 0:
                continue
        if best_g < 0 or tau < best_tau:
            best_tau, best_g = tau, g
    return best_tau, best_g


@njit(**COMPILED, inline="always")
def _segment(tb, n, length, full, u, X, fs, ist, rt, rc, ev_f, ev_i, rec, record, work):
    """hybrid.HybridSimulator._segment for one held force over ``length`` [s]."""
    d = ist[I_DOMAIN] - 1
    ng = tb[NG][n, d]
    GK_, R, Rd, TOL = tb[GK], tb[GR], tb[GRD], tb[GTOL]
    hm = tb[HMAX][n, d]
    K = 1
    h = length
    split = False
    if h > hm * (1 + 1e-12):
        K = math.ceil(h / hm - 1e-9)
        h = h / K
        split = True
    X0 = work[0]
    for i in range(NX):
        X0[i] = X[i]
    X0[IU], X0[IS] = u, 0.0
    if _contact_changes_at_start(tb, n, d, ng, X0, X, fs, ist, rt, rc, ev_f, ev_i, rec, record):
        return OK
    jf = ist[I_FIRED]
    ist[I_FIRED] = -1
    # contacts that closed and released at this very instant (no instant reversal)
    chat = 0  # 4 bits per contact
    for k in range(4):
        if rt[k] == fs[F_T] and rc[k] >= 0:
            chat += 1 << (4 * rc[k])
    coef = work[3]
    reentry = work[4][:4]
    for g in range(4):
        reentry[g] = -2.0
    Xs, Xe, Xv = work[0], work[1], work[2]
    E = tb[E_SUB] if split and full else tb[E_FULL]
    cached = full  # the period's exponential (or its substep); else the Taylor series
    nt = _terms(hm, h)  # for the step and for any root in it
    for k in range(K):
        expanded = not cached  # the expansion from Xs is in work (see _expand)
        if cached:
            _matvec(E, n, d, Xs, Xe)
        else:
            _expand(tb[TAY], n, d, Xs, nt, work)
            _state_of(work, Xs, h, Xe, nt)
        cross = 0  # bit g: guard g may cross in this step
        for g in range(ng):
            kind, tol = GK_[n, d, g], TOL[n, d, g]
            Gs, Ge = _dot4(R, n, d, g, Xs), _dot4(R, n, d, g, Xe)
            armed = Gs > tol
            if k == 0 and not armed and abs(Gs) <= tol and 3 <= kind < APEX:
                if _dot4(Rd, n, d, g, Xs) < 0 and kind != jf and not _closed_twice(chat, kind - 3):
                    armed = True
            if armed:
                if Ge <= 0:
                    cross |= 1 << g
                else:
                    Ds, De = _dot4(Rd, n, d, g, Xs), _dot4(Rd, n, d, g, Xe)
                    if Ds < 0 and De > 0 and _hermite_dip(Gs, Ge, Ds, De, h):
                        cross |= 1 << g
            elif k == 0 and abs(Gs) <= tol and kind != APEX:
                if not expanded:
                    _expand(tb[TAY], n, d, Xs, nt, work)
                    expanded = True
                _coef(R, n, d, g, Xs, work, coef, nt)
                tau = _reentry(coef, h, tol)
                if tau >= 0 and not (tau == 0.0 and _closed_twice(chat, _contact_of(kind))):
                    reentry[g] = tau
                    cross |= 1 << g
            elif k > 0 and kind < 3 and Ge < -tol:
                cross |= 1 << g
        if cross == 0:
            fs[F_T] += h
            if k == K - 1:
                for i in range(NX):
                    X[i] = Xe[i]
            if record:
                _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], Xe, ist[I_DOMAIN])
            for i in range(NX):
                Xs[i] = Xe[i]
            continue
        if not expanded:
            _expand(tb[TAY], n, d, Xs, nt, work)
        best_tau, best_g = _earliest_root(R, n, d, ng, cross, k, reentry, Xs, Xe, h, work, nt)
        if best_g < 0:  # a false alarm of the interpolant: accept the step
            fs[F_T] += h
            for i in range(NX):
                X[i] = Xe[i]
            if record:
                _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], Xe, ist[I_DOMAIN])
            return OK
        _state_of(work, Xs, best_tau, Xv, _terms(hm, best_tau))
        fs[F_T] += best_tau
        _fire(tb, n, best_g, Xv, X, fs, ist, rt, rc, ev_f, ev_i, rec, record)
        return OK
    return OK


# The hot table: per domain the exponential of the period on the part of the state that a
# held force moves (rows and columns of q, q', and the columns of u and of the constant: with
# du/dt = 0 the other entries multiply zero), the guard rows and their derivatives on the same
# columns, tolerances, kinds and the guard count: a period reads one array and does 6 x 8
# multiply-adds for the state and 8 per guard.
HC = (0, 1, 2, 3, 4, 5, 6, 8)  # columns of X used
H_E, H_R, H_RD, H_TOL, H_K, H_NG = 0, 48, 80, 112, 116, 120
HOT_WIDTH = 121


def hot_table(tb):
    """The hot table (robots, 6, HOT_WIDTH) of stacked tables (plain numpy). Missing guards
    are padded with the constant 1, which never crosses."""
    cols = list(HC)
    n = tb[E_FULL].shape[0]
    hot = np.zeros((n, 6, HOT_WIDTH))
    hot[:, :, H_E:H_R] = tb[E_FULL][:, :, :6][..., cols].reshape(n, 6, 48)
    rows = tb[GR][..., cols].copy()
    missing = np.arange(4)[None, None, :] >= tb[NG][:, :, None]
    rows[missing] = 0.0
    rows[..., 7][missing] = 1.0
    hot[:, :, H_R:H_RD] = rows.reshape(n, 6, 32)
    hot[:, :, H_RD:H_TOL] = tb[GRD][..., cols].reshape(n, 6, 32)
    hot[:, :, H_TOL:H_K] = tb[GTOL]
    hot[:, :, H_K:H_NG] = tb[GK]
    hot[:, :, H_NG] = tb[NG]
    return hot


@njit(**COMPILED, inline="always")
def _hot_dot(hot, n, d, off, X):
    s = 0.0
    for j in range(6):
        s += hot[n, d, off + j] * X[j]
    return s + hot[n, d, off + 6] * X[IU] + hot[n, d, off + 7]


@njit(**COMPILED, inline="always")  # the common case: no call
def _fast_period(hot, n, u, h, X, fs, ist, Xe):
    """One full period with nothing near a guard: a single exponential (HybridSimulator.
    _fast_period)."""
    if ist[I_FIRED] != -1:
        return False
    d = ist[I_DOMAIN] - 1
    X[IU], X[IS], X[8] = u, 0.0, 1.0
    for i in range(6):
        Xe[i] = _hot_dot(hot, n, d, H_E + 8 * i, X)
    Xe[IU], Xe[IS], Xe[8] = u, 0.0, 1.0
    for g in range(int(hot[n, d, H_NG])):
        off = H_R + 8 * g
        Gs = _hot_dot(hot, n, d, off, X)
        tol = hot[n, d, H_TOL + g]
        if hot[n, d, H_K + g] == APEX and Gs < -tol:
            continue  # falling: the apex guard is not armed
        Ge = _hot_dot(hot, n, d, off, Xe)
        if not (Gs > tol and Ge > 0):
            return False
        Ds = _hot_dot(hot, n, d, H_RD + 8 * g, X)
        if Ds < 0:
            De = _hot_dot(hot, n, d, H_RD + 8 * g, Xe)
            if De > 0 and _hermite_dip(Gs, Ge, Ds, De, h):
                return False
    for i in range(NX):
        X[i] = Xe[i]
    fs[F_T] += h
    return True


@njit(**COMPILED)
def advance(tb, hot, n, u, h, X, fs, ist, rt, rc, ev_f, ev_i, rec, record, work, max_apex):
    """One period of held force ``u`` [N] (HybridSimulator.advance); stops early at the
    ``max_apex``-th apex (-1: never). Returns OK or STALL. ``hot``: :func:`hot_table`."""
    if _fast_period(hot, n, u, h, X, fs, ist, work[1]):
        if record:
            _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], X, ist[I_DOMAIN])
        return OK
    return _event_period(tb, n, u, h, X, fs, ist, rt, rc, ev_f, ev_i, rec, record, work, max_apex)


def _event_period_source(tb, n, u, h, X, fs, ist, rt, rc, ev_f, ev_i, rec, record, work, max_apex):
    """The period of :func:`advance` that the fast period did not take: segment by segment
    to its end, through its events."""
    t_end = fs[F_T] + h
    fs[F_END] = t_end
    same = 0
    while t_end - fs[F_T] > 1e-12:
        if max_apex >= 0 and ist[I_APEXES] >= max_apex:
            return OK
        length = t_end - fs[F_T]
        full = abs(length - h) < 1e-12
        if full:
            length = h
        t_before, n_before = fs[F_T], ist[I_EVENTS]
        status = _segment(tb, n, length, full, u, X, fs, ist, rt, rc, ev_f, ev_i, rec, record, work)
        if status != OK:
            return status
        if fs[F_T] == t_before and ist[I_EVENTS] > n_before:
            same += 1
            if same >= 50:
                return STALL
        else:
            same = 0
    return OK


# The event period twice from one source: inlined into the batch's lanes, a call elsewhere. A
# call passes every array of the tables tuple as arguments of its own (its pointer, shape and
# strides: about 350 machine words), a cost on each of a hop's dozen event periods. Inline it
# only into code compiled as the kernel is, without reference counts (COMPILED): elsewhere its
# array accesses take them on, which costs more than the call. Inlined into one robot's periods
# too (advance, run_zoh), the kernel would take half a minute longer to compile.
_event_period = njit(**COMPILED)(_event_period_source)
_event_period_inline = njit(**COMPILED, inline="always")(_event_period_source)


@njit(**COMPILED)
def run_zoh(tb, hot, forces, h, X, fs, ist, rt, rc, ev_f, ev_i, rec, work, max_apex):
    """Periods of held forces (``forces[k]`` on the k-th period from now) of robot 0 of the
    tables, recording grid points and both sides of events; stops at the ``max_apex``-th
    apex or when a buffer is full (FULL, at a period's end). ``ist[I_PERIODS]`` counts the periods
    done."""
    nf = len(forces)
    while ist[I_PERIODS] < nf:
        if max_apex >= 0 and ist[I_APEXES] >= max_apex:
            return OK
        if ist[I_SAMPLES] + 64 > len(rec[0]) or ist[I_EVENTS] + 16 > ev_i.shape[0]:
            return FULL
        k = ist[I_PERIODS]
        if _fast_period(hot, 0, forces[k], h, X, fs, ist, work[1]):  # the common case
            _record(rec[0], rec[1], rec[2], rec[3], ist, fs[F_T], X, ist[I_DOMAIN])
            ist[I_PERIODS] = k + 1
            continue
        status = _event_period(
            tb, 0, forces[k], h, X, fs, ist, rt, rc, ev_f, ev_i, rec, True, work, max_apex
        )
        if status != OK:
            return status
        if max_apex >= 0 and ist[I_APEXES] >= max_apex:
            return OK
        ist[I_PERIODS] = k + 1
    return OK


# The batch advances LANES robots side by side, each in one lane of a vector: the fast period
# of all of them is one pass of LANES-wide multiply-adds (eight doubles: one AVX-512 register,
# two AVX2 ones). A lane whose period meets a guard leaves the vector for that period and takes
# the scalar event path, as the robot alone would; the other lanes are not held up.
LANES = 8
# The lane buffer: rows of LANES values, row r of lane l at r * LANES + l: each lane's hot row
# of its current domain, its state X, its time [s], its force [N], whether it may take the
# vector fast period (0 or 1) and whether it took it.
L_X = HOT_WIDTH
L_T, L_U, L_VEC, L_OK = L_X + NX, L_X + NX + 1, L_X + NX + 2, L_X + NX + 3
LANE_ROWS = L_OK + 1
DIP_ONLY = 2.0  # L_OK of a lane that only a guard's interpolant kept from the period


@intrinsic
def _lane_periods(typingctx, buf, h):
    """The fast period (:func:`_fast_period`) of every lane of the lane buffer at once, in
    LANES-wide vector instructions and in the scalar period's order of operations, so that a
    lane ends bit for bit where the robot alone would. A lane with row L_VEC 1 and no guard
    near takes the period (its X and time move on, L_OK gets 1); the others keep their state.
    Of those, a lane whose only doubt is a guard's cubic interpolant, which may dip (the scalar
    period's exact test of it decides), gets L_OK DIP_ONLY, the others 0. Written as LLVM
    vector code: numba leaves LLVM's superword vectorizer off, and its loop vectorizer does not
    take a loop body this large."""
    if not (_c_array(buf, 1) and isinstance(h, types.Float)):
        return None

    def codegen(context, builder, sig, args):
        base = context.make_array(sig.args[0])(context, builder, args[0]).data
        vt = ir.VectorType(ir.DoubleType(), LANES)
        fma = _vector_fma(builder, vt)

        def const(v):
            return ir.Constant(vt, [float(v)] * LANES)

        zero, one = const(0.0), const(1.0)

        def row(r):
            at = builder.gep(base, [ir.Constant(ir.IntType(64), r * LANES)])
            return builder.bitcast(at, vt.as_pointer())

        def load(r):
            return builder.load(row(r), align=8)

        def dot(o, x, u):  # _hot_dot: the hot row at o times (q, q', u, 1), in its order
            s = zero
            for j in range(6):
                s = builder.call(fma, [load(o + j), x[j], s])
            return builder.fadd(builder.call(fma, [load(o + 6), u, s]), load(o + 7))

        def less(a, b):
            return builder.fcmp_ordered("<", a, b)

        x = [load(L_X + j) for j in range(NX)]
        u = load(L_U)
        xe = [dot(H_E + 8 * i, x, u) for i in range(6)]
        ok = builder.fcmp_ordered("!=", load(L_VEC), zero)
        sure = ok  # no guard crossed at the period's ends (the interpolants aside)
        for g in range(4):  # a missing guard is the constant 1: it always passes
            gs, ge = dot(H_R + 8 * g, x, u), dot(H_R + 8 * g, xe, u)
            ds, de = dot(H_RD + 8 * g, x, u), dot(H_RD + 8 * g, xe, u)
            tol = load(H_TOL + g)
            falling = builder.and_(
                builder.fcmp_ordered("==", load(H_K + g), const(APEX)),
                less(gs, builder.fneg(tol)),
            )
            clear = builder.and_(less(tol, gs), less(zero, ge))
            dip = builder.and_(less(ds, zero), less(zero, de))  # the interpolant may dip
            ok = builder.and_(ok, builder.or_(falling, builder.and_(clear, builder.not_(dip))))
            sure = builder.and_(sure, builder.or_(falling, clear))
        after = [*xe, u, zero, one]  # X as _fast_period leaves it
        for i in range(NX):
            builder.store(builder.select(ok, after[i], x[i]), row(L_X + i), align=8)
        t = load(L_T)
        h = context.cast(builder, args[1], sig.args[1], types.float64)
        hv = _vector_of(builder, h, vt)  # the period in every lane
        builder.store(builder.select(ok, builder.fadd(t, hv), t), row(L_T), align=8)
        doubt = builder.select(sure, const(DIP_ONLY), zero)
        builder.store(builder.select(ok, one, doubt), row(L_OK), align=8)
        return context.get_dummy_value()

    return types.void(buf, h), codegen


@njit(**COMPILED)
def _load_hot(hots, n, d, B, lane):
    """The hot row of robot n's domain d (1..6) into a lane."""
    for r in range(HOT_WIDTH):
        B[r * LANES + lane] = hots[n, d - 1, r]


@njit(**COMPILED)
def _load_lane(B, lane, X, fs, ist):
    """A robot's state X, time and whether it may take the vector period into a lane."""
    for i in range(NX):
        B[(L_X + i) * LANES + lane] = X[i]
    B[L_T * LANES + lane] = fs[F_T]
    B[L_VEC * LANES + lane] = 1.0 if ist[I_FIRED] == -1 else 0.0


@njit(**COMPILED)
def _unload_lane(B, lane, X, fs):
    for i in range(NX):
        X[i] = B[(L_X + i) * LANES + lane]
    fs[F_T] = B[L_T * LANES + lane]


@njit(**COMPILED)
def _run_lanes(tbs, hots, forces, h, Xs, fss, ists, max_apex, apex_z, status, lo, hi, B, robot,
               lane_d, k_next, rt, rc, ev_f, ev_i, rec, work):  # fmt: skip
    """Robots lo..hi-1 of a batch through their held forces ``forces[n]`` (``forces[0]`` for
    all of them if it has one row), LANES at a time.
    Each period: the vector fast period of every lane, then the scalar path for the lanes it
    did not take (the scalar fast period where only an interpolant was in doubt, else the
    event path). A lane whose robot is done (its forces, or ``max_apex`` apexes) takes the
    next one. ``robot[l]``: robot of lane l (-1: none); ``lane_d[l]``: the domain of its hot
    row; ``k_next[l]``: its next period; ``rt``, ``rc``: each lane's chatter memory."""
    nf = forces.shape[1]
    shared = forces.shape[0] == 1  # one row of forces for every robot
    nxt = lo
    for lane in range(LANES):  # an empty lane's values are never read
        robot[lane] = -1
        k_next[lane] = nf  # empty: "done", so the first pass fills it
    while True:
        live = 0
        for lane in range(LANES):
            n = robot[lane]
            # a robot is done at the end of its forces, at its last apex, or when it stalled
            while (
                k_next[lane] >= nf or (max_apex >= 0 and ists[n, 2] >= max_apex) or status[n] != OK
            ):
                if n >= 0:
                    _unload_lane(B, lane, Xs[n], fss[n])
                    robot[lane] = n = -1
                    k_next[lane] = nf
                if nxt >= hi:
                    break
                robot[lane] = n = nxt
                nxt += 1
                k_next[lane] = 0
                if ists[n, 0] == 0:
                    ists[n, 0] = _consistent_domain(tbs, n, Xs[n], 1e-9)
                lane_d[lane] = ists[n, 0]
                _load_hot(hots, n, lane_d[lane], B, lane)
                _load_lane(B, lane, Xs[n], fss[n], ists[n])
                for i in range(4):
                    rt[lane, i], rc[lane, i] = np.nan, -1
            if n >= 0:
                live += 1
                B[L_U * LANES + lane] = forces[0 if shared else n, k_next[lane]]
        if live == 0:
            return
        _lane_periods(B, h)
        for lane in range(LANES):
            n = robot[lane]
            if n < 0:
                continue
            k_next[lane] += 1
            taken = B[L_OK * LANES + lane]
            if taken == 1.0:
                continue
            X, fs, ist = Xs[n], fss[n], ists[n]
            _unload_lane(B, lane, X, fs)
            u = B[L_U * LANES + lane]
            # the scalar fast period only where the vector one left a doubt: elsewhere it fails
            if not (taken == DIP_ONLY and _fast_period(hots, n, u, h, X, fs, ist, work[1])):
                na = ist[I_APEXES]
                ist[I_EVENTS] = 0
                s = _event_period_inline(tbs, n, u, h, X, fs, ist, rt[lane], rc[lane], ev_f,
                                         ev_i, rec, False, work, max_apex)  # fmt: skip
                if ist[I_APEXES] > na and na < apex_z.shape[1]:
                    for e in range(ist[I_EVENTS]):
                        if ev_i[e, 0] == APEX:
                            apex_z[n, na] = ev_f[e, 2]
                status[n] = s
            if ist[I_DOMAIN] != lane_d[lane]:
                lane_d[lane] = ist[I_DOMAIN]
                _load_hot(hots, n, lane_d[lane], B, lane)
            _load_lane(B, lane, X, fs, ist)


@njit(cache=True, fastmath=FMA, parallel=True)
def run_batch(tbs, hots, forces, h, Xs, fss, ists, max_apex, apex_z, blocks):
    """N robots (tables and hot tables stacked along axis 0), each with its own held forces
    ``forces[n, k]`` in period k (or all with ``forces[0, k]``, one row); no recording;
    ``blocks`` blocks of robots run in parallel, each LANES robots side by side
    (:func:`_run_lanes`). ``apex_z[n, j]`` gets the body height at the j-th apex. Returns the
    status of each robot (OK or STALL). A robot whose domain is 0 starts in its state's
    consistent domain (no impact pending)."""
    N = Xs.shape[0]
    status = np.zeros(N, np.int64)
    for b in prange(blocks):
        B = np.zeros(LANE_ROWS * LANES)
        robot = np.empty(LANES, np.int64)
        lane_d = np.empty(LANES, np.int64)
        k_next = np.empty(LANES, np.int64)
        rt = np.empty((LANES, 4))
        rc = np.empty((LANES, 4), np.int64)
        ev_f = np.empty((8, 14))
        ev_i = np.empty((8, 4), np.int64)
        rec = (np.empty(1), np.empty((1, 6)), np.empty(1), np.empty(1, np.int64))
        work = np.empty((WORK_ROWS, NTAY))
        lo, hi = b * N // blocks, (b + 1) * N // blocks
        _run_lanes(tbs, hots, forces, h, Xs, fss, ists, max_apex, apex_z, status, lo, hi, B,
                   robot, lane_d, k_next, rt, rc, ev_f, ev_i, rec, work)  # fmt: skip
    return status
