"""The fixed-step piecewise-linear simulation kernel (numba).

One call of :func:`run_kernel` advances the simulation until the end time or
until it needs Python: an unknown switch configuration (``ST_NEED_CONFIG``: the
caller builds it and calls again), a full probe or event buffer (the caller
flushes it, e.g. to HDF5, and calls again), or an error. All simulation state
lives in the arrays passed in, so the kernel is resumable at any return.

Per fixed step ``[t_k, t_k + h]``:

1. The next discrete instant is the earliest of: the grid point, a queued gate
   edge, a block's sampling instant. The state is propagated exactly to it and to
   the sub-step's midpoint with one set of half-step coefficients
   (:mod:`~pwlsim.kernel._propagate`); a full fixed step uses the configuration's
   precomputed half-step matrices (``f_*``, built lazily in the kernel, valid for
   one h and one set of group frequencies).
2. Diode-like devices are checked at the end and the midpoint of the sub-step: a
   conducting one whose current fell below zero, or a blocking one whose voltage
   rose above its threshold, crossed inside the sub-step. Where it is fine at both
   but the parabola through its values at the start, midpoint and end dips towards
   zero, the minimum of the exact solution is searched (:func:`_dip`): a conduction
   that starts and ends inside one sub-step. A device at its threshold at the start
   (just turned on, no current yet) whose quantity rises first crosses after its
   maximum, not at once. That test needs one turning point of the quantity in the
   sub-step, so a sub-step longer than the device row's fastest time scale (1 / the
   largest |lambda| of the modes the row sees, ``c_wr``, or 1 / an input's frequency)
   is checked in panels that short instead (:func:`_scan`; a mode whose transient is
   below a thousandth of the tolerance, decayed or at rest, and a source whose forced
   response in the row is, do not count, so a stiff parasitic mode costs panels only
   just after it is excited; a row that cannot reach its threshold, by the bound of its
   terms, and the part after an earlier device's crossing are not sampled; past
   :data:`SCAN_PANELS` panels the rest is one and the run warns). The earliest crossing is located
   by a safeguarded Newton iteration on the exact solution (Illinois fallback), the
   state re-propagated to it, and the device flipped there (tests/test_kernel.py:
   ringing several periods per sub-step, damped and undamped).
3. At every discrete instant the consistency iteration resolves which devices
   conduct (bounded; chattering is an error naming the devices), every change
   of a device's state is recorded as an event, and the state is projected onto
   the new configuration's constraints.
4. Conduction integrals (int i dt, int i^2 dt of every device, i^2 of every
   resistor, source power) are accumulated by Simpson's rule on the exact
   solution at the ends and middle of every sub-step.

Fast paths (``fast = 1``; ``fast = 0`` is the general path everywhere, the
reference of the tests): per configuration only the devices whose checked
quantity can change between discrete instants are watched (``c_w``), only the
integral channels that can be nonzero are accumulated (``c_ia``), Simpson's start
values are the last sub-step's end values (and so are the start values of the crossing
check's dip test, or the complementarity check's ``Q``), the complementarity check evaluates
every device's checked quantity at once from rows packed over the configuration's
nonzero columns (``c_KC``; the same values as the sparse rows), a configuration with a real
eigen-decomposition (``c_real``) propagates in real arithmetic (bit-identical to the general
path), an instant where no gate and no
bus signal changes skips the consistency iteration, and so does one where only
gates changed, no conducting device lost its gate, no ideal switch changed, the
configuration has no cutset of current sources only, and no transistor whose gate
came on is forward-biased (:func:`_gates_only_quiet`; with dead time, the edges
beside a conducting antiparallel diode: R1 with 1 us dead time needs 1222 instead
of 1700 iterations. R1-R4 have no dead time; there it never fires). The phase of sinusoidal
inputs is ``theta_g(t) = theta_g(t_call) + omega_g (t - t_call)``, not a running
sum. Nothing is allocated per call but the one-element edge counter: the caller
passes the scratch arrays (:func:`scratch_sizes`).
"""

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic, overload

from ._blocks import block_sample
from ._compiler import KernelCompiler
from ._propagate import apply_coef, cdiv, cis, cmul, coef, fast_coef, input_wu, phi1_horner, phi1_real, rmul

# ---- status codes
ST_DONE = 0
ST_NEED_CONFIG = 1
ST_REC_FULL = 2
ST_EV_FULL = 3
ST_INIT = 4  # initial configuration resolved (state projected)
ST_ERR_INTERRUPT = 10  # inductor current interrupted (no path)
ST_ERR_SHORT = 11  # loop of voltage branches with only gated devices (shoot-through)
ST_ERR_CHATTER = 12  # consistency iteration did not converge
ST_ERR_FALLBACK = 13  # configuration not diagonalisable
ST_ERR_QUEUE = 14  # edge queue overflow
ST_ERR_NONFINITE = 15
ST_ERR_BLOCK = 16
ST_ERR_STALL = 17  # too many sub-steps in one fixed step

EDGE_QUEUE = 257  # rows of the caller's gate-edge queue eq (row 0: the count)

# ---- integer state slots (ist)
I_STEP = 0  # fixed-step index k (t_k = k h)
I_MASK = 1  # present configuration
I_PENDING = 2  # consistency iteration pending at the present instant
I_MASK_BEFORE = 3  # configuration before the pending instant's changes
I_NEED = 4  # configuration requested from Python
I_REC_N = 5
I_EV_N = 6
I_EQ_N = 7
I_ERR_DEV = 8  # device or constraint index for errors
I_ERR_MASK = 9
I_STARTED = 10  # 0 not started, 1 running, 2 at a grid point, 3 at a sub-step end (record_substeps)
I_NSUB = 11  # statistics: sub-steps
I_NITER = 12  # consistency iterations
I_NROOT = 13  # located crossings
I_NEVT = 14  # events in total
I_NSTEPS = 15  # completed fixed steps
I_MAXITER = 16
I_NZERO = 17  # consecutive zero-length sub-steps (chatter guard)
I_INITDONE = 18  # initial configuration resolved and reported
I_SUBK = 19  # sub-steps taken in the present fixed step (stall guard)
# continuity of the loop's running values across returns to Python, so that where a
# run returns (a new configuration, a full buffer) does not change a single bit
I_RUN_INIT = 20  # 1 once the phase reference below has been set
I_ETH_OK = 21
I_NROT = 22
I_YBUF_CI = 23
I_EV_RESUME = 24  # the iteration converged before a return for a full event buffer
I_NSCAP = 25  # statistics: sub-step checks that reached _scan's SCAN_PANELS (see there)
I_NPANEL = 26  # statistics: panels _scan sampled
N_IST = 27

# ---- float state slots (fst)
F_T = 0
F_ERR_T = 1
F_TREF = 2  # t_ref of the phases theta_g(t) = theta_ref_g + omega_g (t - t_ref)
N_FST = 3

# event record columns
EV_T, EV_DEV, EV_KIND, EV_IB, EV_IA, EV_VB, EV_VA = 0, 1, 2, 3, 4, 5, 6
N_EVCOL = 7

DEV_SW, DEV_T, DEV_D = 0, 1, 2


@njit(cache=True, _nrt=False)
def config_hash(mask, hs):
    """Slot of a configuration mask in a table of size hs, a power of two (same in
    Python and numba; a mask, not a division: the kernel looks up a configuration at
    every iteration)."""
    return (mask ^ (mask >> 12) ^ (mask >> 24) ^ (mask >> 36) ^ (mask >> 48)) & (hs - 1)


def config_slot(mask, hs):
    """:func:`config_hash` in plain Python, for the tables' owner (the same slot for every
    int64 mask: Python's shifts, xor and bitwise and of ints agree with numba's on int64).
    Calling the numba function from Python would load a second compiled entry point
    from numba's cache at every process start (~10 ms of a warm start)."""
    mask = int(mask)
    return (mask ^ (mask >> 12) ^ (mask >> 24) ^ (mask >> 36) ^ (mask >> 48)) & (int(hs) - 1)


@njit(cache=True, _nrt=False)
def _lookup(hkeys, hvals, mask):
    hs = hkeys.shape[0]
    h = config_hash(mask, hs)
    for _ in range(hs):
        if hkeys[h] == mask:
            return hvals[h]
        if hkeys[h] == -1:
            return -1
        h = (h + 1) & (hs - 1)
    return -1


def _low_bit(mask):
    """Index of the lowest set bit of a nonzero integer mask.

    Compiled, LLVM's ``cttz`` (one instruction; :func:`_cttz`); as plain Python
    (``NUMBA_DISABLE_JIT=1``), the same by integer arithmetic.
    """
    mask = int(mask)
    return (mask & -mask).bit_length() - 1


@intrinsic
def _cttz(typingctx, mask):
    if mask != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))

    return types.int64(types.int64), codegen


@overload(_low_bit)
def _low_bit_jit(mask):
    if mask == types.int64:
        return lambda mask: _cttz(mask)
    return None


@njit(cache=True, _nrt=False, inline="always")
def _device_allowed(dev_kind, dev_gate, gate, d):
    """May device d conduct under the present gates?"""
    du = np.uint64(d)  # (unsigned indices: see _row)
    if dev_kind[du] == DEV_D:
        return True
    return gate[np.uint64(dev_gate[du])] == 1


@njit(cache=True, _nrt=False, inline="always")
def _row(sn, si, sv, ci, r, x, u):
    """y_r = C[ci, r] x + D[ci, r] u from the sparse rows (nonzero terms only, in
    the dense order: the same rounding). No array views: they cost reference counting."""
    acc = 0.0
    # unsigned indices: numba skips the negative-index wrap-around for them (three
    # instructions per index; ci, r and the table's column indices are never negative)
    c = np.uint64(ci)
    rr = np.uint64(r)
    nx = sn[c, rr, 0]
    for a in range(nx):
        acc += sv[c, rr, a] * x[np.uint64(si[c, rr, a])]
    for q in range(sn[c, rr, 1]):
        a = np.uint64(nx + q)
        acc += sv[c, rr, a] * u[np.uint64(si[c, rr, a])]
    return acc


@njit(cache=True, _nrt=False, inline="always")
def _row2(sn, si, sv, ci, r, xa, ua, xb, ub):
    """The row of :func:`_row` at two points at once (one pass over its terms; each sum
    in _row's order: the same values)."""
    acc_a = 0.0
    acc_b = 0.0
    c = np.uint64(ci)
    rr = np.uint64(r)
    nx = sn[c, rr, 0]
    for a in range(nx):
        k = np.uint64(si[c, rr, a])
        v = sv[c, rr, a]
        acc_a += v * xa[k]
        acc_b += v * xb[k]
    for q in range(sn[c, rr, 1]):
        a = np.uint64(nx + q)
        k = np.uint64(si[c, rr, a])
        v = sv[c, rr, a]
        acc_a += v * ua[k]
        acc_b += v * ub[k]
    return acc_a, acc_b


@njit(cache=True, _nrt=False)
def _y_probes(sn, si, sv, ci, nrec, x, u, y):
    """The probe rows (the first nrec outputs: the blocks' measurements)."""
    for r in range(nrec):
        y[r] = _row(sn, si, sv, ci, r, x, u)


@njit(cache=True, _nrt=False)
def _step_fast3(Phi, Gam, ci, x0, U, x_out):
    """x_out = Phi[ci] x0 + Re(Gam[ci] U) (see _propagate.step_fast)."""
    n = x0.shape[0]
    m = U.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[ci, i, j] * x0[j]
        for k in range(m):
            gk = Gam[ci, i, k]
            uk = U[k]
            acc += gk.real * uk.real - gk.imag * uk.imag
        x_out[i] = acc


@njit(cache=True, _nrt=False)
def _phasors(in_group, in_kind, in_value, in_signal, in_c, bus, eth, U):
    """Input phasors at the present instant; eth[g] = e^{j theta_g}.

    in_kind: 0 constant one, 1 DC value, 2 sine (in_c[k] e^{j theta_g}), 3 bus signal,
    4 speed-driven sine (a back-EMF: amplitude in_amp * omega_g, frequency omega_g =
    bus[in_signal], both piecewise constant between the bus updates; in_c holds
    the present amplitude phasor).
    """
    for k in range(U.shape[0]):
        kind = in_kind[k]
        if kind == 0:
            U[k] = 1.0
        elif kind == 1:
            U[k] = in_value[k]
        elif kind == 2 or kind == 4:
            U[k] = in_c[k] * eth[in_group[k]]
        else:
            U[k] = bus[in_signal[k]]


@njit(cache=True, _nrt=False)
def _rotate(U, in_group, R, U_out, u_out):
    """U_out = U e^{j omega_g tau} (R[g] = e^{j omega_g tau}); u_out = Re(U_out)."""
    for k in range(U.shape[0]):
        v = U[k] * R[np.uint64(in_group[k])]
        U_out[k] = v
        u_out[k] = v.real


@njit(cache=True, _nrt=False)
def _substep(lam, V, Vinv, W, x, U, in_group, omega, tau, E, G, R, wu, work_c, Uh, xm, x1, um, u1):
    """General sub-step of length tau: xm, um at tau/2 and x1, u1 at tau (half-step coefficients)."""
    coef(lam, omega, 0.5 * tau, E, G, R)
    input_wu(W, U, in_group, wu)
    apply_coef(V, Vinv, x, wu, E, G, R, False, work_c, xm)
    apply_coef(V, Vinv, xm, wu, E, G, R, True, work_c, x1)
    _rotate(U, in_group, R, Uh, um)
    for k in range(U.shape[0]):
        u1[k] = (Uh[k] * R[np.uint64(in_group[k])]).real


@njit(cache=True, _nrt=False, inline="always")
def _modal_f(s, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu, in_group, U, off, sgn):
    """A checked row at s in a sub-step, from its modal form: (f, df/ds, the size of f's terms).

    y(s) = Re sum_i (C_r V)_i [e^{lam_i s} (V^-1 x)_i + sum_g g_ig(s) wu_gi] + sum_k D_rk Re(U_k e^{j w_k s}),
    f = sgn (y - off); E2 = V^-1 x, work_c = C_r V, wu = V^-1 B U by frequency group (the
    derivative comes with it: dz_i/ds = lam_i z_i + sum_g wu_gi e^{j w_g s}). R2 is scratch.
    """
    for g in range(ngrp):
        w = omega[g]
        R2[g] = cis(w * s) if w != 0.0 else 1.0 + 0.0j
    fs = -off
    dfs = 0.0
    fscale = abs(off)  # size of the terms: the rounding floor of f
    for i in range(n):
        li = c_lam[cu, i]
        real = li.imag == 0.0
        if real:
            er = np.exp(li.real * s)
            e = complex(er, 0.0)
        else:
            er = 0.0
            e = np.exp(rmul(s, li))
        a = cmul(e, E2[i])
        da = 0.0j
        for g in range(ngrp):
            wgi = wu[g, i]
            if wgi == 0.0:
                continue
            w = omega[g]
            if w == 0.0 and real:
                zr = -li.real * s
                if zr == 0.0:
                    gg = complex(s, 0.0)
                elif abs(zr) < 0.5:
                    gg = complex(s * er * phi1_real(zr), 0.0)
                else:
                    gg = complex((1.0 - er) / (-li.real), 0.0)
            else:
                z = complex(-li.real * s, (w - li.imag) * s)
                if z.real * z.real + z.imag * z.imag < 0.25:
                    gg = rmul(s, cmul(e, phi1_horner(z)))
                else:
                    gg = cdiv(R2[g] - e, complex(-li.real, w - li.imag))
            a += cmul(gg, wgi)
            da += cmul(wgi, R2[g])
        da += cmul(li, a)
        cr = work_c[i]
        fs += cr.real * a.real - cr.imag * a.imag
        dfs += cr.real * da.real - cr.imag * da.imag
        fscale += (abs(cr.real) + abs(cr.imag)) * (abs(a.real) + abs(a.imag))
    for qq in range(nu):
        qu = np.uint64(nx + qq)
        ku = np.uint64(c_si[cu, rw, qu])
        gk = np.uint64(in_group[ku])
        rg = R2[gk]
        svq = c_sv[cu, rw, qu]
        fs += svq * (U[ku].real * rg.real - U[ku].imag * rg.imag)
        fscale += abs(svq) * (abs(U[ku].real) + abs(U[ku].imag))
        # d/ds Re(U e^{j w s}) = -w Im(U e^{j w s})
        dfs -= svq * omega[gk] * (U[ku].real * rg.imag + U[ku].imag * rg.real)
    if sgn < 0.0:
        fs = -fs
        dfs = -dfs
    return fs, dfs, fscale


@njit(cache=True, _nrt=False, inline="never")
def _modal_f_call(s, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu, in_group, U, off, sgn):
    """:func:`_modal_f` as a call: for the rare paths (the dip search, the turn-on probe),
    so that the kernel holds one inlined copy of it (its Newton loop's), not three (less
    code to compile: the kernel's compilation peak and time are those before them)."""
    return _modal_f(s, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu, in_group, U, off, sgn)


@njit(cache=True, _nrt=False, inline="never")
def _dip(s0, tau, tol, f0, fm, f1, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu, in_group,
         U, off, sgn):
    """An instant in (s0, s0 + tau) where the checked f (fine at s0, s0 + tau/2 and s0 +
    tau; the sub-step's own s: s0 = 0 but in :func:`_scan`'s panels) is below -tol.

    Called where the parabola through f(0), f(tau/2), f(tau) has its minimum near the
    sub-step and near zero. The minimum of f itself is searched from the parabola's:
    secant steps on df/ds = 0, kept inside the bracket of df/ds's sign change (bisection
    otherwise). Returns (s, f(s)) at the first probe with f(s) < -tol, or (-1, 0) where the
    minimum is found fine. Exact for an f with one turning point in the interval; with
    several a dip can be missed, which is why a sub-step longer than the row's fastest
    time scale is searched in :func:`_scan`'s panels.
    """
    b = f1 - f0
    c2 = f0 - 2.0 * fm + f1
    s = s0 + min(max(tau * (0.5 - b / (4.0 * c2)), 0.0), tau)
    lo = s0
    hi = s0 + tau
    sp = -1.0
    dp = 0.0
    for _ in range(40):
        fs, dfs, _sc = _modal_f_call(s, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu,
                                     in_group, U, off, sgn)
        if fs < -tol:
            return s, fs
        if dfs < 0.0:
            lo = s
        elif dfs > 0.0:
            hi = s
        else:
            break
        if hi - lo <= 1e-9 * tau:
            break
        s_n = 0.5 * (lo + hi)
        if sp >= 0.0 and dfs != dp:
            s_sec = s - dfs * (s - sp) / (dfs - dp)
            if lo < s_sec < hi:
                s_n = s_sec
        if abs(s_n - s) <= 1e-9 * tau:
            break
        sp = s
        dp = dfs
        s = s_n
    return -1.0, 0.0


@njit(cache=True, _nrt=False)
def _parabola_dips(f0, fm, f1, tol):
    """Does the parabola through f(0), f(tau/2), f(tau) have its minimum inside [-tau/2,
    3 tau/2] and within a quarter of f's variation over the interval from zero (or below
    it)? Then f's own minimum is searched (:func:`_dip`)."""
    b = f1 - f0
    c2 = f0 - 2.0 * fm + f1
    if not (c2 > 0.0 and abs(b) <= 4.0 * c2):
        return False
    var = max(f0, fm, f1) - min(f0, fm, f1)
    return not (var <= tol or fm - b * b / (8.0 * c2) >= 0.25 * var)


#: most panels :func:`_scan` samples a sub-step in (beyond, the rest is one panel, and
#: the run counts the sub-step in ``stats["scan_capped_substeps"]`` and warns)
SCAN_PANELS = 2048
#: panels of one sub-step's check whose bound 16 halvings did not settle, after which
#: the parabola test alone decides (terms that nearly cancel, as near a resonance)
SCAN_SPLIT_FAILS = 16


@njit(cache=True, _nrt=False)
def _forced(wgi, li, w):
    """wu_gi / (j w - lam_i): mode i's forced response to input group g (inf at an exact
    resonance, where it is unbounded)."""
    d = complex(-li.real, w - li.imag)
    if d.real == 0.0 and d.imag == 0.0:
        return complex(np.inf, 0.0)
    return cdiv(wgi, d)


@njit(cache=True, _nrt=False, inline="never")
def _scan(s_end, tau, tol, f0, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu, in_group, U,
          off, sgn):
    """The first transition of the checked f in [0, s_end] of a sub-step of length tau
    longer than its row's fastest time scale (s_end < tau: another device crosses at
    s_end): f sampled at the ends and middle of panels (exact, from the modal form), each
    tested as a whole sub-step is (below -tol at a sample, or the parabola's dip and
    :func:`_dip`).

    f(s) = sgn (c + sum_i Re[(C_r V)_i a_i e^{lam_i s}] + sum_{g: w_g != 0} Re[b_g e^{j w_g s}]):
    the constant c (the DC groups' forced response and D_r U, less the threshold), each
    mode's transient a_i = z_i(0) - sum_g wu_gi / (j w_g - lam_i), each source's forced
    response b_g. Where c stays above tol beyond the sum of every term's bound, f cannot
    cross in [0, s_end]: no panel is sampled (a device far from its threshold).

    Otherwise a panel starting at s is at most 1 / rate(s) long, rate(s) the largest
    |lambda_i| over the modes the row sees whose transient is still above a thousandth of
    tol at s (undamped: its constant amplitude; growing: its amplitude at s_end), and the
    largest |w_g| over the groups whose forced response is above a thousandth of tol: for
    one mode or one source, f then has at most one turning point in each, as the parabola
    test needs. With several, turning points can be closer (two humps of a crest), so a
    panel the samples and the parabola do not settle is also bounded: f >= min(samples) -
    2 a_ign - m2 (l/2)^2 / 8 over each half of length l/2 (the linear interpolant's error;
    m2 bounds |f''| by the counted terms' amplitudes times |lambda|^2 or w^2, a_ign sums
    the ignored terms' amplitudes); where that is not above -tol the panel is halved, up to
    16 times, and the next panel is at most twice as long as the settled one (a
    near-tangent stretch costs a few halvings per panel, not 16); after
    :data:`SCAN_SPLIT_FAILS` panels that 16 halvings did not settle (terms that nearly
    cancel, as near a resonance: their bound says little), the parabola test alone
    decides. A mode at rest or decayed, or a source the
    row does not see, does not shape f: the panels widen once the fast modes have decayed,
    and a sub-step without any is one panel. At most :data:`SCAN_PANELS` panels of full
    length (and 4 SCAN_PANELS in all); beyond, the rest of [0, s_end] is one, and
    ``capped`` is returned True.

    Returns (lo, f(lo), hi, f(hi), found, capped, panels): hi the first instant found with
    f < -tol, lo the last sample before it where f > 0 (0 and f0 where there is none);
    not found: (lo, f(lo), s_end, f(s_end), False, capped, panels).
    """
    top = 0.0
    for i in range(n):
        top = max(top, abs(work_c[i].real) + abs(work_c[i].imag))
    # the terms of f and their bounds (L1 norms of complex products: from above)
    c = -off
    cabs = abs(off)
    bound = 0.0
    for qq in range(nu):
        qu = np.uint64(nx + qq)
        ku = np.uint64(c_si[cu, rw, qu])
        svq = c_sv[cu, rw, qu]
        if omega[np.uint64(in_group[ku])] == 0.0:
            c += svq * U[ku].real
            cabs += abs(svq * U[ku].real)
    for i in range(n):
        cr = work_c[i]
        ca = abs(cr.real) + abs(cr.imag)
        if ca <= 1e-12 * top:
            continue
        li = c_lam[cu, i]
        z = E2[i]
        for g in range(ngrp):
            wgi = wu[g, i]
            if wgi != 0.0:
                p = _forced(wgi, li, omega[g])
                z -= p
                if omega[g] == 0.0:
                    t = cr.real * p.real - cr.imag * p.imag
                    c += t
                    cabs += abs(t)
        grow = 1.0 if li.real <= 0.0 else np.exp(li.real * s_end)
        bound += ca * (abs(z.real) + abs(z.imag)) * grow
    # the inputs' rate: the largest |w_g| whose forced response in f is above a
    # thousandth of tol (a resonant term counts); the counted ones' bound of |f''|
    # (amplitude w^2), the others' amplitudes
    om = 0.0
    m2_src = 0.0
    a_src = 0.0
    for g in range(ngrp):
        w = omega[g]
        if w == 0.0:
            continue
        amp = 0.0
        for i in range(n):
            wgi = wu[g, i]
            if wgi == 0.0:
                continue
            cr = work_c[i]
            p = _forced(wgi, c_lam[cu, i], w)
            amp += (abs(cr.real) + abs(cr.imag)) * (abs(p.real) + abs(p.imag))
        for qq in range(nu):
            qu = np.uint64(nx + qq)
            ku = np.uint64(c_si[cu, rw, qu])
            if in_group[ku] == g:
                amp += abs(c_sv[cu, rw, qu]) * (abs(U[ku].real) + abs(U[ku].imag))
        bound += amp
        if amp > 1e-3 * tol:
            om = max(om, abs(w))
            m2_src += amp * w * w
        else:
            a_src += amp
    if sgn * c - bound > tol + 1e-12 * cabs:
        return 0.0, f0, s_end, f0, False, False, 0
    lo, flo = 0.0, f0
    fa = f0
    sa = 0.0
    npan = 0
    nfull = 0  # panels of full length (SCAN_PANELS of them at most; all panels: 4 SCAN_PANELS)
    lmax = np.inf  # after a halved panel, the next one's length limit: twice its length
    nfail = 0  # panels the bound did not settle in 16 halvings
    capped = False
    for k in range(4 * SCAN_PANELS):
        # at sa: the rate of the terms that shape f, a bound m2 of their |f''| over
        # [sa, s_end] (a decaying mode's largest at sa, a growing one's at s_end), and the
        # amplitudes a_ign of those that do not (each below a thousandth of tol)
        rate = om
        m2 = m2_src
        a_ign = a_src
        for i in range(n):
            cr = work_c[i]
            ca = abs(cr.real) + abs(cr.imag)
            if ca <= 1e-12 * top:
                continue
            li = c_lam[cu, i]
            z = E2[i]
            for g in range(ngrp):
                wgi = wu[g, i]
                if wgi != 0.0:
                    z -= _forced(wgi, li, omega[g])
            amp = ca * (abs(z.real) + abs(z.imag)) * np.exp(li.real * (sa if li.real < 0.0 else s_end))
            if amp <= 1e-3 * tol:
                a_ign += amp
                continue
            ml = abs(li)
            rate = max(rate, ml)
            m2 += amp * ml * ml
        rest = s_end - sa
        last = nfull == SCAN_PANELS - 1 or k == 4 * SCAN_PANELS - 1
        if rate * rest <= 1.0 or last:
            capped = capped or (last and rate * rest > 1.0)
            lp = rest
        else:
            lp = min(1.0 / rate, rest)
        full = True
        if lmax < lp and not last:
            lp = lmax
            full = False
        sb = sa + lp if lp < rest else s_end
        fb, _d, _sc = _modal_f_call(sb, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu,
                                    in_group, U, off, sgn)
        npan += 1
        # the panel [sa, sb], halved while neither a sample below -tol, nor the parabola's
        # dip, nor the bound min(samples) - 2 a_ign - m2 (lp/2)^2 / 8 over its halves (the
        # linear interpolant's error) settles it: a dip between samples that the parabola
        # does not show, as where several frequencies put two turning points in one panel
        halved = False
        settled = False
        for split in range(17):
            sm = 0.5 * (sa + sb)
            fm, _d, _sc = _modal_f_call(sm, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu,
                                        in_group, U, off, sgn)
            if fm < -tol:
                return lo, flo, sm, fm, True, capped, npan
            if fb < -tol:
                if fm > 0.0:
                    lo, flo = sm, fm
                return lo, flo, sb, fb, True, capped, npan
            if _parabola_dips(fa, fm, fb, tol):
                s_neg, f_neg = _dip(sa, sb - sa, tol, fa, fm, fb, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c,
                                    c_si, c_sv, rw, nx, nu, in_group, U, off, sgn)
                if s_neg >= 0.0:
                    if fm > 0.0 and sm < s_neg:
                        lo, flo = sm, fm
                    return lo, flo, s_neg, f_neg, True, capped, npan
            # (halving can settle it only where the samples, less the ignored terms, are
            # above -tol; not where the bound is not finite: an exact resonance's secular term)
            q = 0.5 * (sb - sa)
            base = min(fa, fm, fb) - 2.0 * a_ign
            low = base - m2 * q * q * 0.125
            settled = low >= -tol
            if settled or not (base > -tol and np.isfinite(low)) or nfail >= SCAN_SPLIT_FAILS:
                break
            if split == 16:
                # (where the terms nearly cancel, near a resonance, their bound says little:
                # after SCAN_SPLIT_FAILS such panels, the parabola test alone)
                nfail += 1
                break
            sb, fb = sm, fm
            halved = True
            npan += 1
        if full and not halved:
            nfull += 1
        # a panel the bound settled at its length: the next one up to twice that (back to
        # 1 / rate), so a near-tangent stretch is not halved down from 1 / rate each time
        lmax = 2.0 * (sb - sa) if settled else np.inf
        if fm > 0.0:
            lo, flo = sm, fm
        if fb > 0.0:
            lo, flo = sb, fb
        fa = fb
        if sb >= s_end:
            return lo, flo, s_end, fa, False, capped, npan
        sa = sb
    return lo, flo, s_end, fa, False, capped, npan  # (not reached: the last panel ends at s_end)


@njit(cache=True, _nrt=False, inline="never")
def _gates_only_quiet(c_flags, dev_kind, dev_gate, dev_vf, c_sn, c_si, c_sv, ci, row_dev_v, mask, touched, gate, x, u0,
                      v_tol):
    """May an instant where only gates changed (``touched``: bit g for gate g), leaving
    the device mask as it was, skip the consistency iteration? Yes unless configuration
    ci has a cutset of current sources only (the iteration's look-ahead at their zero
    crossings may need the new gate) or a transistor whose gate came on now is
    forward-biased. (A function of its own, not written into run_kernel's loop: a
    sequential A/B suggested ~8 % more kernel time for the inline version on R4,
    which has no dead time and where it never fires; within this host's noise.)"""
    for c in range(c_flags[ci, 3]):
        if c_flags[ci, 4 + c] == 1:
            return False
    for d in range(dev_kind.shape[0]):
        if dev_kind[d] != DEV_T or (mask >> d) & 1:
            continue
        gd = dev_gate[d]
        if gate[gd] == 1 and (touched >> gd) & 1:
            if _row(c_sn, c_si, c_sv, ci, row_dev_v + d, x, u0) - dev_vf[d] > v_tol:
                return False
    return True


def check_lanes(nd):
    """Lanes of the complementarity check's packed rows (``c_KC``'s last axis, ``Q``):
    the ``nd`` devices rounded up to a multiple of 4, at least 4.

    Whole vectors of 4 doubles (AVX2; two per AVX-512 vector), so that the compiled
    loop over them needs no scalar remainder: without the padding, LLVM's SLP
    vectoriser packed R3's 25 devices with shuffles and inserts (session 17,
    ``benchmarks/README.md``). The kernel computes the same number (``nq``).
    """
    return max(4, (nd + 3) // 4 * 4)


def scratch_sizes(n, m, nd, n_out, ngrp, ni, max_iter, nbus):
    """Sizes of the kernel's scratch arrays (allocated once by the caller).

    Returns (float, complex, int) lengths of the 1-D arrays ``wf``, ``wc``, ``wi``;
    the complex 3-D ``wg`` has shape (3, max(n, ngrp), max(n, ngrp)).
    """
    nf = 5 * m + 5 * n + n_out + ngrp + 3 * ni + nbus + check_lanes(nd)
    nc = 5 * m + 4 * ngrp + 3 * n
    nw = max(max_iter + 1, 1)
    k = max(n, ngrp, 1)
    return nf, nc, nw, (3, k, k)


@njit(cache=True, _nrt=False)
def _build_fast(ci, h, lam, V, Vinv, W, in_group, omega, E, G, R, f_ok, f_h, f_om, f_Phi, f_Gam):
    """Half-step matrices of configuration ci for the full step h (see _propagate)."""
    coef(lam, omega, 0.5 * h, E, G, R)
    fast_coef(V, Vinv, W, in_group, E, G, f_Phi[ci], f_Gam[ci])
    f_h[ci] = h
    for g in range(omega.shape[0]):
        f_om[ci, g] = omega[g]
    f_ok[ci] = 1


@njit(cache=True, _nrt=False, pipeline_class=KernelCompiler)
def run_kernel(
    # model
    dev_kind, dev_gate, dev_vf, in_group, in_kind, in_amp, in_phase, in_value, in_signal,
    row_dev_i, row_dev_v, rec_rows, int_kind, int_row, int_in,
    # configuration cache
    hkeys, hvals, c_flags, c_loop, c_lam, c_V, c_Vinv, c_real, c_W, c_sn, c_si, c_sv, c_P,
    c_Kx, c_Ku, c_cand,
    c_nw, c_w, c_wr, c_ni, c_ia, c_ip, c_np, c_nz, c_zc, c_IC, c_kn, c_kc, c_KC, f_ok, f_h, f_om, f_Phi, f_Gam,
    # blocks and bus
    blk_kind, blk_par, blk_st, blk_next, bus,
    # settings
    h, t_end, decim, i_tol, v_tol, max_iter, max_sub, fast, rec_sub,
    # state
    fst, ist, x, gate, theta, omega, acc, xub, eq,
    # outputs
    rec, ev, ev_mask,
    # scratch (see scratch_sizes)
    wf, wc, wi, wg,
):
    n = x.shape[0]
    m = in_group.shape[0]
    nd = dev_kind.shape[0]
    nq = max(4, (nd + 3) // 4 * 4)  # check_lanes(nd), written out (a constant when nd is)
    n_out = c_sn.shape[1]
    hs_tab = hkeys.shape[0]
    nb = blk_kind.shape[0]
    ngrp = omega.shape[0]
    ni = int_kind.shape[0]
    nrec = rec_rows.shape[0]
    # ---- scratch views (no allocation per call)
    o = 0
    u0 = wf[o:o + m]
    o += m
    um = wf[o:o + m]
    o += m
    u1 = wf[o:o + m]
    o += m
    u2 = wf[o:o + m]
    o += m
    xb_u = wf[o:o + m]
    o += m
    x1 = wf[o:o + n]
    o += n
    xm = wf[o:o + n]
    o += n
    xt = wf[o:o + n]
    o += n
    x2 = wf[o:o + n]
    o += n
    y = wf[o:o + n_out]
    o += n_out
    theta_ref = wf[o:o + ngrp]
    o += ngrp
    bus_b = wf[o:o + bus.shape[0]]  # bus signals before a block sample
    o += bus.shape[0]
    # the packed integrand rows (fast path) at the start, middle and end of a sub-step
    Y0 = wf[o:o + ni]
    o += ni
    Ym = wf[o:o + ni]
    o += ni
    Y1 = wf[o:o + ni]
    o += ni
    # the checked quantities of all devices (fast path's complementarity check)
    Q = wf[o:o + nq]
    o += nq
    work_r = wf[o:o + n]  # the real path's modal coefficients
    o = 0
    U = wc[o:o + m]
    o += m
    Uh = wc[o:o + m]
    o += m
    U2 = wc[o:o + m]
    o += m
    in_c = wc[o:o + m]
    o += m
    in_u = wc[o:o + m]  # e^{j(phase - pi/2)} of every sine input
    o += m
    eth = wc[o:o + ngrp]
    o += ngrp
    R = wc[o:o + ngrp]
    o += ngrp
    R2 = wc[o:o + ngrp]
    o += ngrp
    Rh = wc[o:o + ngrp]
    o += ngrp
    E = wc[o:o + n]
    o += n
    E2 = wc[o:o + n]
    o += n
    work_c = wc[o:o + n]
    G = wg[0, :n, :ngrp]
    G2 = wg[1, :n, :ngrp]
    wu = wg[2, :ngrp, :n]
    seen = wi[0:max_iter + 1]
    # Q holds every checked quantity at the present instant (fast path): set by the
    # consistency check and by each sub-step's end, cleared where neither holds
    q_start = False
    for k in range(m):
        in_u[k] = np.exp(1j * (in_phase[k] - 0.5 * np.pi)) if in_kind[k] == 2 or in_kind[k] == 4 else 0.0
        if in_kind[k] == 2:
            # amp sin(theta + phase) = Re(amp e^{j(theta + phase - pi/2)})
            in_c[k] = in_amp[k] * in_u[k]
        elif in_kind[k] == 4:
            omega[in_group[k]] = bus[in_signal[k]]
            in_c[k] = in_amp[k] * bus[in_signal[k]] * in_u[k]
        else:
            in_c[k] = 0.0
    # theta_g(t) = theta_g(t_ref) + omega_g (t - t_ref): no accumulated rounding; t_ref and
    # theta_ref (in wf) persist across calls of one run
    if ist[I_RUN_INIT] == 0:
        fst[F_TREF] = fst[F_T]
        for g in range(ngrp):
            theta_ref[g] = theta[g]
        ist[I_ETH_OK] = 0
        ist[I_NROT] = 0
        ist[I_YBUF_CI] = -1
        ist[I_RUN_INIT] = 1
    t_ref = fst[F_TREF]
    # e^{j omega_g h/2} of the fast full-step path
    # and the largest input frequency (with the rows' mode rates c_wr: where the crossing
    # check samples a sub-step in panels), a function of omega alone
    om_max = 0.0
    for g in range(ngrp):
        w = omega[g]
        Rh[g] = complex(np.cos(w * 0.5 * h), np.sin(w * 0.5 * h)) if w != 0.0 else 1.0 + 0.0j
        om_max = max(om_max, abs(w))
    eq[0, 0] = ist[I_EQ_N]  # edge queue: row 0 [count, -, -], rows 1..count [t, gate, value]
    eps_t = 1e-9 * h
    ci_mask = -1
    ci = -1
    # e^{j theta_g(t)}: advanced by each sub-step's rotation, recomputed exactly
    # every 64 sub-steps and after located crossings (rounding drift < 1e-14)
    eth_ok = ist[I_ETH_OK] == 1
    nrot = ist[I_NROT]
    # Y1 holds the packed integrand rows at the present instant for configuration
    # ybuf_ci (-1: invalid); the next sub-step's start values are the last one's end values
    ybuf_ci = ist[I_YBUF_CI]

    while True:
        # (stored at every iteration start: a return inside the iteration resumes here)
        fst[F_TREF] = t_ref
        ist[I_ETH_OK] = 1 if eth_ok else 0
        ist[I_NROT] = nrot
        ist[I_YBUF_CI] = ybuf_ci
        t = fst[F_T]
        if not eth_ok or nrot >= 64:
            for g in range(ngrp):
                if omega[g] == 0.0 and theta_ref[g] == 0.0:
                    eth[g] = 1.0 + 0.0j
                else:
                    th = theta_ref[g] + omega[g] * (t - t_ref)
                    eth[g] = complex(np.cos(th), np.sin(th))
            eth_ok = True
            nrot = 0
        # input phasors (written out: a helper call with array arguments costs numba
        # atomic reference counting that its optimiser does not remove here)
        for k in range(m):
            kind = in_kind[k]
            if kind == 0:
                U[k] = 1.0
            elif kind == 1:
                U[k] = in_value[k]
            elif kind == 2 or kind == 4:
                U[k] = cmul(in_c[k], eth[np.uint64(in_group[k])])
            else:
                U[k] = bus[np.uint64(in_signal[k])]
            u0[k] = U[k].real

        # ------------------------------------------------ pending consistency iteration
        if ist[I_PENDING] == 1:
            ybuf_ci = -1
            # the configuration before the changes, if it is the one in hand
            ci_before = ci if ci_mask == ist[I_MASK_BEFORE] and ci_mask >= 0 else -1
            ci_conv = -1
            mask = ist[I_MASK]
            nseen = 0
            converged = False
            q_ok = False  # Q holds the converged configuration's checked quantities
            short_mask = -1  # a voltage loop broken by turning gated transistors off
            n_it = max_iter
            it = 0
            if ist[I_EV_RESUME] == 1:
                # resumed after flushing the event buffer: the converged configuration and
                # its projected state are kept (projecting again would round differently)
                ist[I_EV_RESUME] = 0
                converged = True
                n_it = 0
            for it in range(n_it):
                ist[I_NITER] += 1
                # configuration lookup, written out (see _lookup)
                ci = -1
                hh = config_hash(mask, hs_tab)
                for _ in range(hs_tab):
                    if hkeys[np.uint64(hh)] == mask:
                        ci = hvals[np.uint64(hh)]
                        break
                    if hkeys[np.uint64(hh)] == -1:
                        break
                    hh = (hh + 1) & (hs_tab - 1)
                if ci < 0:
                    ist[I_MASK] = mask
                    ist[I_NEED] = mask
                    ist[I_EQ_N] = int(eq[0, 0])
                    return ST_NEED_CONFIG
                cu = np.uint64(ci)  # (found: ci >= 0)
                # repeated configuration: chatter
                for s in range(nseen):
                    if seen[s] == mask:
                        fst[F_ERR_T] = t
                        ist[I_EQ_N] = int(eq[0, 0])
                        if short_mask >= 0:
                            # the transistors turned off to break a loop want to conduct
                            # again: a short circuit (e.g. an ideal switch onto a capacitor)
                            ist[I_ERR_MASK] = short_mask
                            return ST_ERR_SHORT
                        ist[I_ERR_MASK] = mask
                        return ST_ERR_CHATTER
                seen[nseen] = mask
                nseen += 1
                if c_flags[cu, 0] == 1:
                    # loop of voltage branches: turn off the diodes in it
                    loop = c_loop[cu]
                    newmask = mask
                    for d in range(nd):
                        if (loop >> d) & 1 and dev_kind[d] == DEV_D and (mask >> d) & 1:
                            newmask &= ~(1 << d)
                    if newmask == mask:
                        for d in range(nd):
                            if (loop >> d) & 1 and dev_kind[d] == DEV_T and (mask >> d) & 1:
                                newmask &= ~(1 << d)
                        if newmask != mask and short_mask < 0:
                            short_mask = mask
                    if newmask == mask:
                        ist[I_ERR_MASK] = mask
                        fst[F_ERR_T] = t
                        ist[I_EQ_N] = int(eq[0, 0])
                        return ST_ERR_SHORT
                    mask = newmask
                    continue
                if c_flags[cu, 2] == 1:
                    ist[I_ERR_MASK] = mask
                    fst[F_ERR_T] = t
                    ist[I_EQ_N] = int(eq[0, 0])
                    return ST_ERR_FALLBACK
                # inductor-cutset constraints violated by the present state?
                nc = c_flags[cu, 3]
                newmask = mask
                bad_c = -1
                for c in range(nc):
                    r = 0.0
                    scale = 0.0
                    for j in range(n):
                        r += c_Kx[cu, c, j] * x[j]
                        scale += abs(c_Kx[cu, c, j])
                    sgn = 0
                    if scale == 0.0:
                        # a cutset of current sources only (a leg node whose devices
                        # all block): r(t) = Ku u(t) must stay zero, which the state
                        # cannot enforce. Violated now (|r| > i_tol/2), or about to be:
                        # at a zero crossing of the source current the sign of dr/dt
                        # selects the device that takes the current over.
                        rdot = 0.0
                        for k in range(m):
                            r += c_Ku[cu, c, k] * u0[k]
                            w = omega[in_group[k]]
                            if w != 0.0:
                                rdot += c_Ku[cu, c, k] * (1j * w * U[k]).real
                        if abs(r) > 0.5 * i_tol:
                            sgn = 1 if r > 0 else -1
                        elif abs(rdot) * h > 0.5 * i_tol:
                            sgn = 1 if rdot > 0 else -1
                    else:
                        scale = 0.0
                        for j in range(n):
                            scale += abs(c_Kx[cu, c, j] * x[j])
                        for k in range(m):
                            r += c_Ku[cu, c, k] * u0[k]
                        if abs(r) > i_tol + 1e-9 * scale:
                            sgn = 1 if r > 0 else -1
                    if sgn != 0:
                        found = False
                        for d in range(nd):
                            if c_cand[cu, c, d] == sgn and _device_allowed(dev_kind, dev_gate, gate, d):
                                newmask |= 1 << d
                                found = True
                        if not found:
                            bad_c = c
                            break
                if bad_c >= 0:
                    ist[I_ERR_MASK] = mask
                    ist[I_ERR_DEV] = bad_c
                    fst[F_ERR_T] = t
                    ist[I_EQ_N] = int(eq[0, 0])
                    return ST_ERR_INTERRUPT
                if newmask != mask:
                    mask = newmask
                    continue
                # complementarity: currents of conducting, voltages of blocking devices
                if fast == 1 and c_flags[cu, 1] == 0:
                    # unconstrained: P is the identity; 0.0 + x is exactly what the
                    # product P x gives, +0.0 for a state of -0.0 included
                    for j in range(n):
                        xt[j] = 0.0 + x[j]
                else:
                    for j in range(n):
                        xt[j] = 0.0
                        for l in range(n):
                            xt[j] += c_P[cu, j, l] * x[l]
                worst = 0.0
                wdev = -1
                if fast == 1:
                    # every device's checked quantity at once, from the packed rows (the
                    # nonzero terms of the sparse rows in the same order: the same values)
                    # (over nq >= nd lanes, a multiple of 4: whole vectors, no remainder;
                    # the padding's coefficients are zero and its sums never read)
                    for d in range(nq):
                        Q[d] = 0.0
                    for jj in range(c_kn[cu]):
                        j = c_kc[cu, jj]
                        zj = xt[np.uint64(j)] if j < n else u0[np.uint64(j - n)]
                        if zj == 0.0:
                            # its products are +-0: they leave every sum, started at +0,
                            # as it is (an input switched off, a state at zero)
                            continue
                        for d in range(nq):
                            Q[d] += c_KC[cu, jj, d] * zj
                for d in range(nd):
                    if dev_kind[d] == DEV_SW:
                        continue
                    if (mask >> d) & 1:
                        i_d = Q[d] if fast == 1 else _row(c_sn, c_si, c_sv, ci, row_dev_i + d, xt, u0)
                        if i_d < -i_tol:
                            newmask &= ~(1 << d)
                            if -i_d > worst:
                                worst, wdev = -i_d, d
                    elif _device_allowed(dev_kind, dev_gate, gate, d):
                        v_d = (Q[d] if fast == 1 else _row(c_sn, c_si, c_sv, ci, row_dev_v + d, xt, u0)) - dev_vf[d]
                        if v_d > v_tol:
                            newmask |= 1 << d
                            if v_d > worst:
                                worst, wdev = v_d, d
                if newmask == mask:
                    converged = True
                    q_ok = fast == 1
                    ci_conv = ci
                    for j in range(n):
                        x[j] = xt[j]
                    break
                # if flipping everything leads back to a configuration already seen,
                # flip only the most violated device
                again = False
                for s in range(nseen):
                    if seen[s] == newmask:
                        again = True
                if again and wdev >= 0:
                    newmask = mask ^ (1 << wdev)
                mask = newmask
            if it + 1 > ist[I_MAXITER]:
                ist[I_MAXITER] = it + 1
            if not converged:
                fst[F_ERR_T] = t
                ist[I_EQ_N] = int(eq[0, 0])
                if short_mask >= 0:
                    ist[I_ERR_MASK] = short_mask
                    return ST_ERR_SHORT
                ist[I_ERR_MASK] = mask
                return ST_ERR_CHATTER
            q_start = q_ok
            # record events: devices whose state changed
            mb = ist[I_MASK_BEFORE]
            changed = mb ^ mask
            if changed != 0:
                if ist[I_EV_N] + nd > ev.shape[0]:
                    ist[I_MASK] = mask
                    ist[I_EV_RESUME] = 1
                    ist[I_EQ_N] = int(eq[0, 0])
                    return ST_EV_FULL  # caller flushes; iteration result is kept
                # configuration lookups, written out (see _lookup); the iteration's own
                # result and the configuration in hand before it are reused
                ci = ci_conv
                if ci < 0:
                    hh = config_hash(mask, hs_tab)
                    for _ in range(hs_tab):
                        if hkeys[np.uint64(hh)] == mask:
                            ci = hvals[np.uint64(hh)]
                            break
                        if hkeys[np.uint64(hh)] == -1:
                            break
                        hh = (hh + 1) & (hs_tab - 1)
                    ci_conv = ci
                cb = ci_before
                if cb < 0:
                    hh = config_hash(mb, hs_tab)
                    for _ in range(hs_tab):
                        if hkeys[np.uint64(hh)] == mb:
                            cb = hvals[np.uint64(hh)]
                            break
                        if hkeys[np.uint64(hh)] == -1:
                            break
                        hh = (hh + 1) & (hs_tab - 1)
                for k in range(m):
                    xb_u[k] = xub[n + k]
                for j in range(n):
                    x2[j] = xub[j]
                cbi = max(cb, 0)
                rest = changed
                while rest != 0:
                    # the changed devices in ascending order, by their bits
                    d = _low_bit(rest)
                    rest &= rest - 1
                    e = ist[I_EV_N]
                    eu = np.uint64(e)
                    ev[eu, EV_T] = t
                    ev[eu, EV_DEV] = d
                    ev[eu, EV_KIND] = 1.0 if (mask >> d) & 1 else 2.0
                    if cb >= 0:
                        # device quantities before the changes: configuration mb at xub
                        ev[eu, EV_IB] = _row(c_sn, c_si, c_sv, cbi, row_dev_i + d, x2, xb_u)
                        ev[eu, EV_VB] = _row(c_sn, c_si, c_sv, cbi, row_dev_v + d, x2, xb_u)
                    else:
                        ev[eu, EV_IB] = 0.0
                        ev[eu, EV_VB] = 0.0
                    # after: the iteration's checked quantity (fast path: the packed
                    # row, the sparse row's value) is the current of a conducting
                    # device and the voltage of a blocking one
                    on = (mask >> d) & 1
                    if q_ok and on == 1 and dev_kind[d] != DEV_SW:
                        ev[eu, EV_IA] = Q[d]
                    else:
                        ev[eu, EV_IA] = _row(c_sn, c_si, c_sv, ci, row_dev_i + d, x, u0)
                    if q_ok and on == 0 and dev_kind[d] != DEV_SW:
                        ev[eu, EV_VA] = Q[d]
                    else:
                        ev[eu, EV_VA] = _row(c_sn, c_si, c_sv, ci, row_dev_v + d, x, u0)
                    ev_mask[eu] = mask
                    ist[I_EV_N] = e + 1
                    ist[I_NEVT] += 1
            ist[I_MASK] = mask
            ist[I_MASK_BEFORE] = mask
            ist[I_PENDING] = 0
            # ci is the converged configuration's index when the iteration ran or the
            # events looked it up; otherwise it is looked up below
            if ci_conv >= 0:
                ci = ci_conv
                ci_mask = mask
            else:
                ci_mask = -1
            if rec_sub == 1 and changed != 0 and ist[I_STARTED] == 1:
                ist[I_STARTED] = 3  # record the values after the events too

        if ist[I_MASK] != ci_mask:
            key = ist[I_MASK]
            # configuration lookup, written out (see _lookup)
            ci = -1
            hh = config_hash(key, hs_tab)
            for _ in range(hs_tab):
                if hkeys[np.uint64(hh)] == key:
                    ci = hvals[np.uint64(hh)]
                    break
                if hkeys[np.uint64(hh)] == -1:
                    break
                hh = (hh + 1) & (hs_tab - 1)
            ci_mask = ist[I_MASK]
            if ci < 0:  # pragma: no cover - the iteration guarantees it
                ci_mask = -1
                ist[I_NEED] = ist[I_MASK]
                ist[I_EQ_N] = int(eq[0, 0])
                return ST_NEED_CONFIG

        if ist[I_INITDONE] == 0:
            ist[I_INITDONE] = 1
            ist[I_EQ_N] = int(eq[0, 0])
            return ST_INIT
        # ------------------------------------------------ record at grid points
        if ist[I_STARTED] != 1:
            if ist[I_STARTED] != 2 or ist[I_STEP] % decim == 0 or t >= t_end - eps_t:
                if ist[I_REC_N] >= rec.shape[0]:
                    ist[I_EQ_N] = int(eq[0, 0])
                    return ST_REC_FULL
                rn = ist[I_REC_N]
                ru = np.uint64(rn)
                rec[ru, 0] = t
                for p in range(nrec):
                    rec[ru, 1 + p] = _row(c_sn, c_si, c_sv, ci, rec_rows[p], x, u0)
                nbus = bus.shape[0]
                for b in range(nbus):
                    rec[ru, 1 + nrec + b] = bus[b]
                for q in range(ni):
                    rec[ru, 1 + nrec + nbus + q] = acc[q]
                ist[I_REC_N] = rn + 1
            ist[I_STARTED] = 1
        if t >= t_end - eps_t:
            ist[I_EQ_N] = int(eq[0, 0])
            return ST_DONE

        # ------------------------------------------------ discrete events due now
        t_ev = np.inf
        blk_due = False
        for b in range(nb):
            if blk_next[b] < t_ev:
                t_ev = blk_next[b]
            if blk_next[b] <= t + eps_t:
                blk_due = True
        if eq[0, 0] > 0.0 and eq[1, 0] < t_ev:
            t_ev = eq[1, 0]  # (the queue is in time order: push_edge)
        if t_ev <= t + eps_t:
            ybuf_ci = -1
            # state and inputs before the changes (device quantities of the events)
            for j in range(n):
                xub[j] = x[j]
            for k in range(m):
                xub[n + k] = u0[k]
            nbus = bus.shape[0]
            if blk_due:
                # measurements for the controllers
                _y_probes(c_sn, c_si, c_sv, ci, nrec, x, u0, y)
                for b in range(nbus):
                    bus_b[b] = bus[b]
            changed_any = False
            other_changed = False  # a bus signal or a source amplitude/frequency changed
            touched = 0  # bit g: gate g changed at this instant
            for b in range(nb):
                while blk_next[b] <= t + eps_t:
                    nxt = block_sample(blk_kind[b], blk_par[b], blk_st[b], t, y, bus, eq)
                    if nxt == -1.0:
                        ist[I_ERR_DEV] = b
                        ist[I_EQ_N] = int(eq[0, 0])
                        return ST_ERR_QUEUE
                    if nxt == -2.0:
                        ist[I_ERR_DEV] = b
                        return ST_ERR_BLOCK
                    blk_next[b] = nxt
            # speed-driven sources: a new frequency/amplitude from the bus takes effect
            # now; the phases are re-based at this instant so they stay continuous
            for k in range(m):
                if in_kind[k] != 4:
                    continue
                g = in_group[k]
                w_new = bus[in_signal[k]]
                a_new = in_amp[k] * w_new * in_u[k]
                if w_new != omega[g] or a_new != in_c[k]:
                    if w_new != omega[g]:
                        for g2 in range(ngrp):
                            theta_ref[g2] = theta_ref[g2] + omega[g2] * (t - t_ref)
                        t_ref = t
                        omega[g] = w_new
                        Rh[g] = complex(np.cos(w_new * 0.5 * h), np.sin(w_new * 0.5 * h)) if w_new != 0.0 else 1.0 + 0.0j
                        om_max = 0.0
                        for g2 in range(ngrp):
                            om_max = max(om_max, abs(omega[g2]))
                        eth_ok = False
                    in_c[k] = a_new
                    ybuf_ci = -1
                    changed_any = True
                    other_changed = True
            # apply due edges in time order: the queue's front (push_edge keeps it in
            # time order, and edges due at the same instant in the order they were pushed)
            mask = ist[I_MASK]
            while eq[0, 0] > 0.0 and eq[1, 0] <= t + eps_t:
                best = 1
                g = int(eq[best, 1])
                v = int(eq[best, 2])
                if gate[g] != v:
                    changed_any = True
                    if g < 63:
                        touched |= 1 << g
                    else:
                        other_changed = True  # (no bit for it: the full iteration)
                gate[g] = v
                # remove it, keeping the queue's order
                last = int(eq[0, 0])
                for e2 in range(best, last):
                    eq[e2, 0] = eq[e2 + 1, 0]
                    eq[e2, 1] = eq[e2 + 1, 1]
                    eq[e2, 2] = eq[e2 + 1, 2]
                eq[0, 0] = last - 1
            for d in range(nd):
                if dev_kind[d] == DEV_SW:
                    if gate[dev_gate[d]] == 1:
                        mask |= 1 << d
                    else:
                        mask &= ~(1 << d)
                elif dev_kind[d] == DEV_T and gate[dev_gate[d]] == 0:
                    mask &= ~(1 << d)
            if blk_due:
                for b in range(nbus):
                    if bus[b] != bus_b[b]:
                        changed_any = True
                        other_changed = True
            if fast == 1 and not changed_any:
                # no gate and no bus signal changed (e.g. an edge re-asserting a gate):
                # the configuration stays consistent, no iteration needed
                continue
            if fast == 1 and not other_changed and mask == ist[I_MASK]:
                # only gates changed and no conducting device lost its gate (a transistor
                # gated off while its antiparallel diode conducts, or gated on beside it):
                # the configuration, the state and the inputs are consistent (a sub-step
                # end, or an iteration at this instant), so the iteration could only turn
                # on a transistor whose gate came on now, if its voltage exceeds the
                # threshold. Check those alone; not where a constraint is a cutset of
                # current sources only (the iteration's look-ahead at their zero crossings
                # may need the new gate).
                if _gates_only_quiet(c_flags, dev_kind, dev_gate, dev_vf, c_sn, c_si, c_sv, ci, row_dev_v, mask,
                                     touched, gate, x, u0, v_tol):
                    q_start = False  # (Q has no end value of a device that was not allowed)
                    continue
            ist[I_MASK_BEFORE] = ist[I_MASK]
            ist[I_MASK] = mask
            ist[I_PENDING] = 1
            continue

        # ------------------------------------------------ propagate to the next instant
        cu = np.uint64(ci)  # (ci >= 0 here; unsigned indices: see _row)
        t_grid = (ist[I_STEP] + 1) * h
        if t_grid > t_end:
            t_grid = t_end
        t_next = t_grid
        if t_ev < t_next:
            t_next = t_ev
        tau = t_next - t
        # (t_grid - t of a full step differs from h by the rounding of k h, ~k eps h)
        full = fast == 1 and abs(tau - h) <= eps_t
        if full:
            # full fixed step: precomputed half-step matrices of this configuration
            ok = f_ok[cu] == 1 and f_h[cu] == h
            for g in range(ngrp):
                if f_om[cu, g] != omega[g]:
                    ok = False
            if not ok:
                _build_fast(ci, h, c_lam[cu], c_V[cu], c_Vinv[cu], c_W[cu], in_group, omega, E, G, R,
                            f_ok, f_h, f_om, f_Phi, f_Gam)
            for i in range(n):
                a = 0.0
                for j in range(n):
                    a += f_Phi[cu, i, j] * x[j]
                for k in range(m):
                    gk = f_Gam[cu, i, k]
                    a += gk.real * U[k].real - gk.imag * U[k].imag
                xm[i] = a
            for k in range(m):
                rg = Rh[np.uint64(in_group[k])]
                v = cmul(U[k], rg)
                Uh[k] = v
                um[k] = v.real
                u1[k] = v.real * rg.real - v.imag * rg.imag
            for i in range(n):
                a = 0.0
                for j in range(n):
                    a += f_Phi[cu, i, j] * xm[j]
                for k in range(m):
                    gk = f_Gam[cu, i, k]
                    a += gk.real * Uh[k].real - gk.imag * Uh[k].imag
                x1[i] = a
        else:
            # general sub-step of length tau with the half-step coefficients
            # (_propagate.coef / input_wu / apply_coef, written out as above)
            th = 0.5 * tau
            for g in range(ngrp):
                w = omega[g]
                R[g] = cis(w * th) if w != 0.0 else 1.0 + 0.0j
            for g in range(ngrp):
                for i in range(n):
                    wu[g, i] = 0.0
            for k in range(m):
                uk = U[k]
                gk = np.uint64(in_group[k])
                rg = R[gk]
                v = cmul(uk, rg)
                Uh[k] = v
                um[k] = v.real
                u1[k] = v.real * rg.real - v.imag * rg.imag
            # fast path: a real decomposition (c_real, below) has W = V^-1 B real too, and
            # W_ik U_k is then the two products of W's real part (the terms of W's zero
            # imaginary part are +-0, which leave wu's sums, started at +0, unchanged)
            real_v = fast == 1 and c_real[cu] == 1
            for k in range(m):
                uk = U[k]
                if uk == 0.0:
                    continue
                gk = np.uint64(in_group[k])
                if real_v:
                    for i in range(n):
                        wr = c_W[cu, i, k].real
                        wu[gk, i] += complex(wr * uk.real, wr * uk.imag)
                else:
                    for i in range(n):
                        wu[gk, i] += cmul(c_W[cu, i, k], uk)
            # the eigen-coefficients, only where an input drives the mode (wu != 0: the
            # others are never read) and once per distinct eigenvalue (a symmetric
            # three-phase winding has a repeated one; lam = 0 needs no exponential)
            for i in range(n):
                li = c_lam[cu, i]
                if i > 0 and li == c_lam[cu, i - 1]:
                    E[i] = E[i - 1]
                    for g in range(ngrp):
                        G[i, g] = G[i - 1, g]
                    continue
                real = li.imag == 0.0
                if real:
                    er = np.exp(li.real * th) if li.real != 0.0 else 1.0
                    e = complex(er, 0.0)
                else:
                    er = 0.0
                    e = np.exp(rmul(th, li))
                E[i] = e
                # (all groups of a repeated eigenvalue are computed: the copy above needs them)
                rep = i + 1 < n and c_lam[cu, i + 1] == li
                for g in range(ngrp):
                    if wu[g, i] == 0.0 and not rep:
                        continue
                    w = omega[g]
                    if w == 0.0 and real:
                        zr = -li.real * th
                        if zr == 0.0:
                            G[i, g] = th
                        elif abs(zr) < 0.5:
                            G[i, g] = th * er * phi1_real(zr)
                        else:
                            G[i, g] = (1.0 - er) / (-li.real)
                        continue
                    z = complex(-li.real * th, (w - li.imag) * th)
                    if z.real * z.real + z.imag * z.imag < 0.25:
                        G[i, g] = rmul(th, cmul(e, phi1_horner(z)))
                    else:
                        G[i, g] = cdiv(R[g] - e, complex(-li.real, w - li.imag))
            # fast path: a real decomposition (c_real: V, V^-1 and lam real; every
            # configuration of the drivetrains) needs only the real parts of the modal
            # coefficients: the imaginary ones meet V's zero imaginary parts, and V^-1 x
            # has none. The same products and sums as the complex path, without the terms
            # that are +-0 there (whose sums start at +0 and are left unchanged by them):
            # the general path's results, bit for bit
            for half in range(2):
                # half 0: x -> xm; half 1: xm -> x1 with the inputs advanced by R
                for i in range(n):
                    if real_v:
                        ar = 0.0
                        for j in range(n):
                            ar += c_Vinv[cu, i, j].real * (x[j] if half == 0 else xm[j])
                        cr = ar * E[i].real
                        for g in range(ngrp):
                            wgi = wu[g, i]
                            if wgi == 0.0:
                                continue
                            w = wgi if half == 0 else cmul(wgi, R[g])
                            gg = G[i, g]
                            cr += gg.real * w.real - gg.imag * w.imag
                        work_r[i] = cr
                        continue
                    ar = 0.0
                    ai = 0.0
                    for j in range(n):
                        vij = c_Vinv[cu, i, j]
                        xj = x[j] if half == 0 else xm[j]
                        ar += vij.real * xj
                        ai += vij.imag * xj
                    a = cmul(complex(ar, ai), E[i])
                    for g in range(ngrp):
                        wgi = wu[g, i]
                        if wgi == 0.0:
                            continue
                        a += cmul(G[i, g], wgi if half == 0 else cmul(wgi, R[g]))
                    work_c[i] = a
                for i in range(n):
                    a = 0.0
                    if real_v:
                        for j in range(n):
                            a += c_V[cu, i, j].real * work_r[j]
                    else:
                        for j in range(n):
                            v = c_V[cu, i, j]
                            cj = work_c[j]
                            a += v.real * cj.real - v.imag * cj.imag
                    if half == 0:
                        xm[i] = a
                    else:
                        x1[i] = a
        # crossing detection: the devices of this configuration whose checked
        # quantity can change inside a sub-step (c_w), or all devices
        nwd = c_nw[cu] if fast == 1 else nd
        mask = ist[I_MASK]
        cross_dev = -1
        t_cross = tau
        have_wu = False
        # does any device's row need the panels (its largest rate, c_wr's last column)?
        scan_any = tau * max(c_wr[cu, np.uint64(c_wr.shape[1] - 1)], om_max) > 1.0
        for iw in range(nwd):
            d = c_w[cu, iw] if fast == 1 else iw
            du = np.uint64(d)
            if dev_kind[du] == DEV_SW:
                continue
            # the checked quantity f, signed "positive = fine": a conducting device's
            # current, an allowed blocking device's V_f - v; a transition where f < -tol
            if (mask >> d) & 1:
                row = row_dev_i + d
                off = 0.0
                is_v = False
                tol = i_tol
            elif _device_allowed(dev_kind, dev_gate, gate, d):
                row = row_dev_v + d
                off = dev_vf[du]
                is_v = True
                tol = v_tol
            else:
                continue
            f1, fm = _row2(c_sn, c_si, c_sv, ci, row, x1, u1, xm, um)
            # the start's value: the last sub-step's end value or the consistency check's
            # (Q, fast path; equal up to the rounding of the inputs' phase, which only the
            # dip test below reads: the root search takes the exact one)
            f0_exact = not q_start
            f0 = _row(c_sn, c_si, c_sv, ci, row, x, u0) if f0_exact else Q[du]
            if fast == 1:
                Q[du] = f1
            if is_v:
                # (V_f - v is -(v - V_f) exactly)
                f1, fm, f0 = off - f1, off - fm, off - f0
            hi = tau
            dip = False
            # a sub-step longer than the row's fastest time scale (1 / the largest |lambda|
            # it sees, or the largest input frequency: bounds; _scan counts only the modes
            # and sources that shape f now, one panel where none do): the test below needs
            # one turning point in it, so f is sampled in panels that short, wherever it ends
            scan = scan_any and (tau * om_max > 1.0 or tau * c_wr[cu, du] > 1.0)
            if scan:
                fhi = f1
            elif f1 < -tol:
                fhi = f1
            else:
                # fine at the end: also at the midpoint (the state the half steps pass)?
                if fm < -tol:
                    hi = 0.5 * tau
                    fhi = fm
                else:
                    # and where the parabola through f(0), f(tau/2), f(tau) has its minimum
                    # inside [-tau/2, 3 tau/2] and within a quarter of f's variation over the
                    # sub-step from zero (or below it), f's own minimum in [0, tau] is searched
                    # (_dip): a conduction that starts and ends inside the sub-step. (Over
                    # sinusoids that reach -tol in [0, tau] but not at 0, tau/2 or tau, this
                    # selects all where tau is below 0.37 of their period, ringing included.)
                    b = f1 - f0
                    c2 = f0 - 2.0 * fm + f1
                    if not (c2 > 0.0 and abs(b) <= 4.0 * c2):
                        continue
                    var = max(f0, fm, f1) - min(f0, fm, f1)
                    if var <= tol or fm - b * b / (8.0 * c2) >= 0.25 * var:
                        continue
                    dip = True
            if not f0_exact:
                f0 = _row(c_sn, c_si, c_sv, ci, row, x, u0)
                if is_v:
                    f0 = off - f0
            sgn = 1.0 if (mask >> d) & 1 else -1.0
            # root finding of f(s) on [lo, hi] (0 and tau, or a nearer hi): f(lo) >= 0 > f(hi)
            lo, flo = 0.0, f0
            if not have_wu:
                for g in range(ngrp):
                    for i in range(n):
                        wu[g, i] = 0.0
                for k in range(m):
                    uk = U[k]
                    if uk == 0.0:
                        continue
                    gk = np.uint64(in_group[k])
                    for i in range(n):
                        wu[gk, i] += c_W[cu, i, k] * uk
                have_wu = True
            # the checked row in modal form (_modal_f): E2 = V^-1 x, work_c = C_r V
            rw = np.uint64(row)
            nx = c_sn[cu, rw, 0]
            nu = c_sn[cu, rw, 1]
            for i in range(n):
                ar = 0.0
                ai = 0.0
                for j in range(n):
                    vij = c_Vinv[cu, i, j]
                    ar += vij.real * x[j]
                    ai += vij.imag * x[j]
                E2[i] = complex(ar, ai)
                b = 0.0j
                for q in range(nx):
                    b += rmul(c_sv[cu, rw, q], c_V[cu, np.uint64(c_si[cu, rw, q]), i])
                work_c[i] = b
            if scan:
                # (up to an earlier device's crossing: the sub-step ends there)
                lo, flo, hi, fhi, found, capped, npan = _scan(t_cross, tau, tol, f0, n, ngrp, c_lam, cu, E2, wu,
                                                              omega, R2, work_c, c_si, c_sv, rw, nx, nu, in_group, U,
                                                              off, sgn)
                ist[I_NPANEL] += npan
                if capped:
                    ist[I_NSCAP] += 1
                if not found:
                    if t_cross < tau or not f1 < -tol:
                        continue
                    hi, fhi = tau, f1  # (the end value of the propagation, where the modal one rounds to fine)
                    if lo >= hi:
                        lo, flo = 0.0, f0
            elif dip:
                s_neg, f_neg = _dip(0.0, tau, tol, f0, fm, f1, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si,
                                    c_sv, rw, nx, nu, in_group, U, off, sgn)
                if s_neg < 0.0:
                    continue
                hi, fhi = s_neg, f_neg
            if flo <= tol and lo == 0.0:
                # at the threshold (within tol): the crossing is now, unless f rises first
                # (a device that has just turned on and carries no current yet, or blocks
                # at V_f): then it is the one after f's maximum, bracketed from an instant
                # where f > tol (the largest of tau/2, tau/4, ... that has one; nearer zero
                # the root search would take the start's small f for a root)
                fz, dfz, _sc = _modal_f_call(0.0, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx,
                                             nu, in_group, U, off, sgn)
                if dfz > 0.0:
                    sk = hi
                    for _ in range(40):
                        sk *= 0.5
                        fk, _dk, _sc = _modal_f_call(sk, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv,
                                                     rw, nx, nu, in_group, U, off, sgn)
                        if fk > tol:
                            lo, flo = sk, fk
                            break
            if flo <= 0.0:
                sroot = 0.0
            if flo > 0.0 and lo >= t_cross:
                sroot = tau  # crosses after the earlier crossing, if at all
            elif flo > 0.0:
                # safeguarded Newton on the bracket [lo, hi] (the derivative comes with
                # the modal form: dz_i/ds = lam_i z_i + sum_g wu_gi e^{j w_g s}), regula
                # falsi with the Illinois modification where Newton leaves the bracket.
                # With an earlier crossing already found, f is probed there first: a
                # device still fine at that instant cannot be the first to cross.
                ftol = 1e-3 * (v_tol if is_v else i_tol)
                probe = t_cross < hi
                skipped = False
                s = t_cross if probe else lo - flo * (hi - lo) / (fhi - flo)
                by_f = False
                sroot = hi
                for _ in range(60):
                    if not (lo < s < hi) and not probe:
                        s = 0.5 * (lo + hi)
                    fs, dfs, fscale = _modal_f(s, n, ngrp, c_lam, cu, E2, wu, omega, R2, work_c, c_si, c_sv, rw, nx, nu,
                                               in_group, U, off, sgn)
                    if probe:
                        probe = False
                        if fs > 0.0:
                            skipped = True  # crosses after the earlier crossing, if at all
                            break
                        hi, fhi = s, fs
                        s = lo - flo * (hi - lo) / (fhi - flo)
                        continue
                    if fs > 0.0:
                        lo, flo = s, fs
                    else:
                        hi, fhi = s, fs
                    if fs == 0.0 or hi - lo < 1e-12 * h:
                        break
                    # |f| below a thousandth of the tolerance and |ds| < 1e-10 h, or f at its
                    # rounding floor (nothing better to be had)
                    f_floor = 1e-14 * fscale
                    if abs(fs) <= max(ftol, f_floor) and (abs(fs) <= 1e-10 * h * abs(dfs) or abs(fs) <= f_floor):
                        by_f = True
                        break
                    s_n = s - fs / dfs if dfs != 0.0 else -1.0
                    if lo < s_n < hi:
                        s = s_n
                    else:
                        if fs > 0.0:
                            fhi *= 0.5
                        else:
                            flo *= 0.5
                        s = lo - flo * (hi - lo) / (fhi - flo)
                if skipped:
                    sroot = tau
                elif by_f:
                    sroot = s
                else:
                    sroot = hi
            if sroot < t_cross:
                t_cross = sroot
                cross_dev = d
        # cutsets of current sources only (floating leg nodes): the source current
        # must stay within the tolerance; where it leaves it, the iteration hands the
        # current over to the device it forward-biases
        cross_con = -1
        flip = 0
        for c in range(c_flags[cu, 3]):
            if c_flags[cu, 4 + c] == 0:
                continue
            r1 = 0.0
            for k in range(m):
                r1 += c_Ku[cu, c, k] * u1[k]
            if abs(r1) <= i_tol:
                continue
            sgn = 1.0 if r1 > 0.0 else -1.0
            # Illinois on f(s) = i_tol - sgn r(s): f(0) >= 0 > f(tau)
            r0 = 0.0
            for k in range(m):
                r0 += c_Ku[cu, c, k] * u0[k]
            lo, hi, flo, fhi = 0.0, tau, i_tol - sgn * r0, i_tol - abs(r1)
            if flo <= 0.0:
                sroot = 0.0
            else:
                for _ in range(60):
                    s = lo - flo * (hi - lo) / (fhi - flo)
                    if not (lo < s < hi):
                        s = 0.5 * (lo + hi)
                    for g in range(ngrp):
                        R2[g] = complex(np.cos(omega[g] * s), np.sin(omega[g] * s)) if omega[g] != 0.0 else 1.0 + 0.0j
                    _rotate(U, in_group, R2, U2, u2)
                    fs = 0.0
                    for k in range(m):
                        fs += c_Ku[cu, c, k] * u2[k]
                    fs = i_tol - sgn * fs
                    if fs > 0.0:
                        lo, flo = s, fs
                        fhi *= 0.5
                    else:
                        hi, fhi = s, fs
                        flo *= 0.5
                    if fs == 0.0 or hi - lo < 1e-12 * h:
                        break
                sroot = hi
            if sroot < t_cross:
                t_cross = sroot
                cross_con = c
                cross_dev = -1
        if cross_con < 0 and cross_dev >= 0:
            flip = 1 << cross_dev
        crossed = cross_dev >= 0 or cross_con >= 0
        # Q holds the end values (the next start's) unless the sub-step is cut short
        q_start = fast == 1 and not crossed
        if crossed:
            ist[I_NROOT] += 1
            if t_cross <= 0.0:
                ist[I_NZERO] += 1
                if ist[I_NZERO] > 4 * nd + 10:
                    ist[I_ERR_MASK] = mask
                    ist[I_ERR_DEV] = cross_dev
                    fst[F_ERR_T] = t
                    ist[I_EQ_N] = int(eq[0, 0])
                    # the device keeps trying to close a loop of voltage branches (an
                    # ideal switch between two capacitors): a short circuit, not chatter
                    ci2 = _lookup(hkeys, hvals, mask ^ flip)
                    if flip != 0 and ci2 >= 0 and c_flags[ci2, 0] == 1:
                        ist[I_ERR_MASK] = mask ^ flip
                        return ST_ERR_SHORT
                    return ST_ERR_CHATTER
            else:
                ist[I_NZERO] = 0
            tau = t_cross
            _substep(c_lam[cu], c_V[cu], c_Vinv[cu], c_W[cu], x, U, in_group, omega, tau, E, G, R, wu, work_c,
                     Uh, xm, x1, um, u1)
        # Simpson integrals over [t, t + tau]; only the channels that can be nonzero in
        # this configuration (c_ia), a device row shared by int i and int i^2
        if ni > 0 and tau > 0.0 and fast == 1:
            # fast path: the configuration's distinct integrand rows, packed (c_np rows,
            # coefficients c_IC[ci, j, p] of z = (x, u) over its nonzero columns c_zc),
            # evaluated together column by column -- the same sums in the same order as
            # the sparse rows, in loops over p that vectorise; the start values are the
            # last sub-step's end values within one configuration
            npk = c_np[cu]
            reuse = ybuf_ci == ci
            for p in range(npk):
                if reuse:
                    Y0[p] = Y1[p]
                else:
                    Y0[p] = 0.0
                Ym[p] = 0.0
                Y1[p] = 0.0
            for jj in range(c_nz[cu]):
                j = c_zc[cu, jj]
                if j < n:
                    ju = np.uint64(j)
                    z0, zm, z1 = x[ju], xm[ju], x1[ju]
                else:
                    ju = np.uint64(j - n)
                    z0, zm, z1 = u0[ju], um[ju], u1[ju]
                jc = np.uint64(j)
                if reuse:
                    for p in range(npk):
                        c = c_IC[cu, jc, p]
                        Ym[p] += c * zm
                        Y1[p] += c * z1
                else:
                    for p in range(npk):
                        c = c_IC[cu, jc, p]
                        Y0[p] += c * z0
                        Ym[p] += c * zm
                        Y1[p] += c * z1
            w6 = tau / 6.0
            for a in range(c_ni[cu]):
                qc = np.uint64(c_ia[cu, a])
                kq = int_kind[qc]
                if kq == 3:
                    # square of a state (inductor current): int_row is the state index
                    iru = np.uint64(int_row[qc])
                    acc[qc] += w6 * (x[iru] * x[iru] + 4.0 * xm[iru] * xm[iru] + x1[iru] * x1[iru])
                    continue
                pp = np.uint64(c_ip[cu, a])
                ya = Y0[pp]
                ym = Ym[pp]
                yb = Y1[pp]
                if kq == 0:
                    acc[qc] += w6 * (ya + 4.0 * ym + yb)
                elif kq == 1:
                    acc[qc] += w6 * (ya * ya + 4.0 * ym * ym + yb * yb)
                else:
                    kku = np.uint64(int_in[qc])
                    acc[qc] += w6 * (ya * u0[kku] + 4.0 * ym * um[kku] + yb * u1[kku])
            ybuf_ci = ci
        elif ni > 0 and tau > 0.0:
            # general path (the reference of the tests): every channel, its row sparse
            w6 = tau / 6.0
            last_r = -1
            ya = 0.0
            ym = 0.0
            yb = 0.0
            for q in range(ni):
                ir = int_row[q]
                kq = int_kind[q]
                if kq == 3:
                    acc[q] += w6 * (x[ir] * x[ir] + 4.0 * xm[ir] * xm[ir] + x1[ir] * x1[ir])
                    continue
                if ir != last_r:
                    ya = _row(c_sn, c_si, c_sv, ci, ir, x, u0)
                    ym = _row(c_sn, c_si, c_sv, ci, ir, xm, um)
                    yb = _row(c_sn, c_si, c_sv, ci, ir, x1, u1)
                    last_r = ir
                if kq == 0:
                    acc[q] += w6 * (ya + 4.0 * ym + yb)
                elif kq == 1:
                    acc[q] += w6 * (ya * ya + 4.0 * ym * ym + yb * yb)
                else:
                    kk = int_in[q]
                    acc[q] += w6 * (ya * u0[kk] + 4.0 * ym * um[kk] + yb * u1[kk])
        for j in range(n):
            if not np.isfinite(x1[j]):
                fst[F_ERR_T] = t
                ist[I_EQ_N] = int(eq[0, 0])
                return ST_ERR_NONFINITE
            x[j] = x1[j]
        ist[I_NSUB] += 1
        ist[I_SUBK] += 1
        if ist[I_SUBK] > max_sub:
            fst[F_ERR_T] = t
            ist[I_ERR_MASK] = mask
            ist[I_ERR_DEV] = cross_dev
            ist[I_EQ_N] = int(eq[0, 0])
            return ST_ERR_STALL
        if crossed:
            t_new = t + tau
        else:
            t_new = t_next
        fst[F_T] = t_new
        if abs(t_new - t_grid) <= eps_t:
            fst[F_T] = t_grid
            ist[I_STEP] += 1
            ist[I_NSTEPS] += 1
            ist[I_SUBK] = 0
            ist[I_STARTED] = 2
        elif rec_sub == 1:
            ist[I_STARTED] = 3
        for g in range(ngrp):
            theta[g] = theta_ref[g] + omega[g] * (fst[F_T] - t_ref)
        if crossed:
            eth_ok = False
        elif full:
            for g in range(ngrp):
                eth[g] *= Rh[g] * Rh[g]
            nrot += 1
        else:
            for g in range(ngrp):
                eth[g] *= R[g] * R[g]
            nrot += 1
        if crossed:
            # state and inputs before the flip (device quantities of the events)
            for j in range(n):
                xub[j] = x[j]
            for k in range(m):
                xub[n + k] = u1[k]
            ist[I_MASK_BEFORE] = mask
            ist[I_MASK] = mask ^ flip
            ist[I_PENDING] = 1
