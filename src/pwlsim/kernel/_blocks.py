"""Modulator and controller blocks that run inside the kernel (numba).

A block is data: an integer kind, a row of float parameters and a row of float
state. The kernel calls :func:`block_sample` at the block's sampling instants;
the block reads measurements (``y``, the output vector of the present
configuration) and the signal bus, updates its state, writes bus signals, and
pushes gate edges -- each with its exact time, which may lie anywhere inside a
later step -- into the kernel's edge queue. It returns its next sampling instant.

Kinds
-----
BLK_PWM (1)
    Fixed-frequency PWM on one gate with an optional complementary gate and dead
    time. par = [f_sw, duty, t0, gate, gate_comp (-1: none), dead_time].
BLK_SCHEDULE (2)
    Gate edges at given instants. par = [count, t_1, gate_1, value_1, t_2, ...].
BLK_SPWM3 (3)
    Three-phase sinusoidal PWM with a triangular carrier (-1..1, minimum at
    t_c0), references r_x = m cos(2 pi f_e t + theta0 - x 2 pi/3) or, when
    ref_bus_a >= 0, the bus signals ref_bus_a.. (normalised to u_dc/2).
    par = [f_c, t_c0, m, f_e, theta0, sampling, dead_time, g_ah, g_al, g_bh,
    g_bl, g_ch, g_cl, ref_bus_a, ref_bus_b, ref_bus_c, zero_sequence]; sampling 0 natural,
    1 regular symmetric (sampled at the carrier minimum), 2 regular asymmetric
    (sampled at minimum and maximum). The references are known functions of time, so
    the block runs once per carrier period and pushes both halves' edges; an edge that
    would only re-assert a leg's state at the carrier maximum is not pushed. The kernel
    then has no discrete instant at the carrier maximum (R1 at dt = 50 us: 14,203
    instead of 16,203 sub-steps per 0.1 s; at dt = 1 us, where the maxima are grid
    points, every result is bit-identical). Nor at the minimum: after its first run
    (at t_c0, where it sets every gate) the block runs at the last edge of the period
    it pushed -- an instant the kernel stops at anyway -- pushes the next period, and
    leaves out the edges that would re-assert a gate (it keeps the legs' states in
    st[4]; st = [half-period index, regular-symmetric samples a, b, c, 1 + leg bits]).
    On a grid whose points include every minimum (R1 at dt <= 50 us) the sub-steps and
    every result are bit for bit as before; on a coarser grid, R1 at dt = 1 ms has
    2,463 instead of 2,843 sub-steps per 0.02 s, the same events and currents to 3e-12 A.
    Closed-loop references (ref_bus_a >= 0) are sampled by another block at run time:
    the block then runs at every half-period start, as before.
    Natural sampling of the open-loop references without the zero sequence (R1) takes
    the three phases' reference angles' cos and sin at a carrier extreme from one cos
    and one sin (:func:`_cs3`), each extreme shared by the halves beside it (instants
    ``t_c0 + k half``), and locates each edge by :func:`_newton_edge` from the start's
    pair: R1 makes 1 libm call per edge instead of 6 (3 cos/sin pairs per carrier
    period instead of 12 cos and 4 calls per edge in the Newton iteration). Its edges agree with the former solver's to a few units in the last
    place (``tests/test_kernel_blocks.py``: with bisection on the comparator, to 4e-15 max(1, t)).
"""

import numpy as np
from numba import njit

BLK_PWM = 1
BLK_SCHEDULE = 2
BLK_SPWM3 = 3
BLK_FOC = 4
BLK_BOOST = 5
BLK_DUAL = 6
BLK_FC = 7
BLK_SUPERVISOR = 8
BLK_SPEED = 9
BLK_PROFILE = 10

SPWM_NATURAL = 0
SPWM_REGULAR_SYM = 1
SPWM_REGULAR_ASYM = 2


@njit(cache=True, _nrt=False, inline="always")
def push_edge(eq, t, gate, value):
    """Insert a gate edge into the queue ``eq`` (row 0: [count, -, -]; rows 1..count:
    [t, gate, value]: one array, so a call costs one reference count, not four), kept
    in time order with edges of equal time in the order they were pushed (a leg's
    "off, then on"), so the kernel finds the next edge and the due ones at the front;
    a time that is not a number goes last (never due, as before the order was kept).
    Returns False when the queue is full."""
    n = int(eq[0, 0])
    if n + 1 >= eq.shape[0]:
        return False
    p = n + 1
    if t == t:
        while p > 1 and not (eq[p - 1, 0] <= t):
            eq[p, 0] = eq[p - 1, 0]
            eq[p, 1] = eq[p - 1, 1]
            eq[p, 2] = eq[p - 1, 2]
            p -= 1
    eq[p, 0] = t
    eq[p, 1] = gate
    eq[p, 2] = value
    eq[0, 0] = n + 1
    return True


@njit(cache=True, _nrt=False)
def _ref_sine(m, w, th0, zs, phase, t):
    """r_x(t) = m cos(w t + th0 - x 2 pi/3), less the min-max zero sequence if zs.

    Scalars only: a call with array arguments costs numba two atomic reference
    count operations per array, which dominated the natural-sampling solver.
    """
    r = m * np.cos(w * t + th0 - phase * 2.0 * np.pi / 3.0)
    if zs:
        # min-max zero-sequence injection (the SVPWM-equivalent carrier-based form):
        # subtract the mean of the largest and smallest phase references
        ra = m * np.cos(w * t + th0)
        rb = m * np.cos(w * t + th0 - 2.0 * np.pi / 3.0)
        rc = m * np.cos(w * t + th0 + 2.0 * np.pi / 3.0)
        r -= 0.5 * (max(ra, max(rb, rc)) + min(ra, min(rb, rc)))
    return r


@njit(cache=True, _nrt=False, inline="always")
def _spwm_ref(par, bus, phase, t):
    if par[13] >= 0:
        return bus[int(par[13 + phase])]
    return _ref_sine(par[2], 2.0 * np.pi * par[3], par[4], par[16] > 0.0, phase, t)


#: cos and sin of 2 pi / 3 (the phase shifts of phases b and c)
_C3 = -0.5
_S3 = 0.8660254037844386


@njit(cache=True, _nrt=False, inline="always")
def _cs3(w, th0, t):
    """cos and sin of w t + th0 - x 2 pi/3, x = 0, 1, 2 (the three phases' reference
    angles) at t, from one cos and one sin: cos(A - d) = cos A cos d + sin A sin d,
    sin(A - d) = sin A cos d - cos A sin d."""
    A = w * t + th0
    c = np.cos(A)
    s = np.sin(A)
    return (c, s, _C3 * c + _S3 * s, _C3 * s - _S3 * c, _C3 * c - _S3 * s, _C3 * s + _S3 * c)


#: |e| [rad] up to which _newton_edge rotates its base angle by the Taylor series of
#: cos e and sin e (to e^10 and e^11: truncation below 3e-21)
_E_MAX = 0.1


@njit(cache=True, _nrt=False)
def _newton_edge(m, w, phi, ta, tb, rising, fa, fb, ca, sa):
    """Root in [ta, tb] of f(t) = m cos(w t + phi) - carrier(t), a triangular carrier
    rising from -1 at ta to 1 at tb (falling if not rising), given f(ta) = fa and f(tb)
    = fb of opposite signs (fa != 0) and ca, sa = cos, sin of w ta + phi.

    Safeguarded Newton from the secant estimate: converges in 2-4 evaluations (Illinois
    needs ~10). An iterate within _E_MAX rad of the base angle (ta's, or the last one
    libm evaluated) takes cos and sin from it by the Taylor series of cos e and sin e,
    e = w (t - t_base), which libm does not beat in accuracy; farther ones call libm and
    become the base. R1 (w ta up to 0.052 rad across a half period) makes no libm call
    here; the former solver made 4 per edge (2 iterations).
    """
    half = tb - ta
    sl = 2.0 / half if rising else -2.0 / half
    c0 = -1.0 if rising else 1.0
    lo, hi, flo, fhi = ta, tb, fa, fb
    tol = 1e-15 * max(1.0, abs(tb))
    tn = lo - flo * (hi - lo) / (fhi - flo)
    t_base, cb, sb = ta, ca, sa
    for _ in range(30):
        e = w * (tn - t_base)
        if abs(e) < _E_MAX:
            e2 = e * e
            ce = 1.0 - e2 * (0.5 - e2 * (1.0 / 24.0 - e2 * (1.0 / 720.0 - e2 * (1.0 / 40320.0
                                                                                 - e2 * (1.0 / 3628800.0)))))
            se = e * (1.0 - e2 * (1.0 / 6.0 - e2 * (1.0 / 120.0 - e2 * (1.0 / 5040.0 - e2 * (
                1.0 / 362880.0 - e2 * (1.0 / 39916800.0))))))
            c = cb * ce - sb * se
            s = sb * ce + cb * se
        else:
            arg = w * tn + phi
            c = np.cos(arg)
            s = np.sin(arg)
            t_base, cb, sb = tn, c, s
        fm = m * c - (c0 + sl * (tn - ta))
        if fm == 0.0:
            return tn
        if (fm > 0.0) == (flo > 0.0):
            lo, flo = tn, fm
        else:
            hi, fhi = tn, fm
        d = -m * w * s - sl
        step = fm / d if d != 0.0 else 0.0
        t_new = tn - step
        if d != 0.0 and abs(step) < tol:
            # converged: tested before the bracket safeguard, which would reject a
            # step that lands on the bracket end tn has just become and bisect away
            # from the root (1,650 of R1's 12,000 edges took 17-22 evaluations)
            return t_new
        if d == 0.0 or not (lo < t_new < hi):
            t_new = 0.5 * (lo + hi)
            step = tn - t_new
        tn = t_new
        if abs(step) < tol or hi - lo < tol:
            return tn
    return tn


@njit(cache=True, _nrt=False)
def _natural_crossing(m, w, th0, zs, phase, ta, tb, rising):
    """Instant in [ta, tb] where the sine reference meets the carrier.

    Returns -inf when they do not meet (the sign is the same at both ends); any
    finite value is a crossing time, which may be negative (half periods before
    t = 0 when the carrier phase t_c0 is not a multiple of the period). Without the
    zero sequence, :func:`_newton_edge`; with it, Illinois.
    """
    half = tb - ta
    sl = 2.0 / half if rising else -2.0 / half
    c0 = -1.0 if rising else 1.0
    fa = _ref_sine(m, w, th0, zs, phase, ta) - c0
    fb = _ref_sine(m, w, th0, zs, phase, tb) + c0
    if fa == 0.0:
        return ta
    if (fa > 0.0) == (fb > 0.0):
        return -np.inf
    if not zs:
        phi = th0 - phase * 2.0 * np.pi / 3.0
        return _newton_edge(m, w, phi, ta, tb, rising, fa, fb, np.cos(w * ta + phi), np.sin(w * ta + phi))
    lo, hi, flo, fhi = ta, tb, fa, fb
    tol = 1e-15 * max(1.0, abs(tb))
    for _ in range(100):
        tm = lo - flo * (hi - lo) / (fhi - flo)
        if not (lo < tm < hi):
            tm = 0.5 * (lo + hi)
        fm = _ref_sine(m, w, th0, zs, phase, tm) - (c0 + sl * (tm - ta))
        if fm == 0.0 or hi - lo < tol:
            return tm
        if (fm > 0.0) == (flo > 0.0):
            lo, flo = tm, fm
            fhi *= 0.5  # Illinois modification
        else:
            hi, fhi = tm, fm
            flo *= 0.5
    return 0.5 * (lo + hi)


@njit(cache=True, _nrt=False)
def block_sample(kind, par, st, t, y, bus, eq):
    """Run one block at its sampling instant ``t``; returns its next sampling instant.

    Returns -1.0 if the edge queue overflowed, -2.0 for an unknown kind.
    """
    ok = True
    if kind == BLK_PWM:
        f, d, t0, g, gc, dead = par[0], par[1], par[2], int(par[3]), int(par[4]), par[5]
        T = 1.0 / f
        k = st[0]
        ts = t0 + k * T
        if d <= 0.0:
            ok &= push_edge(eq, ts, g, 0)
            if gc >= 0:
                ok &= push_edge(eq, ts + dead, gc, 1)
        elif d >= 1.0:
            if gc >= 0:
                ok &= push_edge(eq, ts, gc, 0)
            ok &= push_edge(eq, ts + dead, g, 1)
        else:
            if gc >= 0:
                ok &= push_edge(eq, ts, gc, 0)
                ok &= push_edge(eq, ts + dead, g, 1)
                ok &= push_edge(eq, ts + d * T, g, 0)
                ok &= push_edge(eq, ts + d * T + dead, gc, 1)
            else:
                ok &= push_edge(eq, ts, g, 1)
                ok &= push_edge(eq, ts + d * T, g, 0)
        st[0] = k + 1
        nxt = t0 + (k + 1) * T
    elif kind == BLK_SCHEDULE:
        i = int(st[0])
        count = int(par[0])
        if i < count:
            ok &= push_edge(eq, par[1 + 3 * i], int(par[2 + 3 * i]), int(par[3 + 3 * i]))
            i += 1
            st[0] = i
        nxt = par[1 + 3 * i] if i < count else np.inf
    elif kind == BLK_SPWM3:
        fc, tc0, mode, dead = par[0], par[1], int(par[5]), par[6]
        half = 0.5 / fc
        k0 = st[0]
        # open-loop references are known functions of time, so a carrier period's two
        # halves are computed at once: no discrete instant at the carrier maximum, and
        # none at its minimum either -- the block runs at the period's last edge
        # (an instant that exists anyway) and pushes the next period's edges, of which
        # it leaves out those that would set a gate to the value it already has
        # (st[4] = 1 + the legs' state at the end of the pushed periods; 0: not known)
        ahead = par[13] < 0 and int(k0) % 2 == 0
        nh = 2 if ahead else 1
        known = ahead and st[4] > 0.0
        lev = int(st[4]) - 1 if known else 0  # bit ph: leg ph's upper switch on at the end of the half just pushed
        t_last = -np.inf  # the latest edge pushed
        # natural sampling of the open-loop references without the zero sequence: the
        # three phases' references at each carrier extreme from one cos and one sin
        # (_cs3), the ends shared by adjacent halves (their instants tc0 + k half)
        nat3 = mode == SPWM_NATURAL and par[13] < 0 and not par[16] > 0.0
        w_e = 2.0 * np.pi * par[3]
        ca0 = sa0 = cb0 = sb0 = cc0 = sc0 = ca1 = sa1 = cb1 = sb1 = cc1 = sc1 = 0.0
        if nat3:
            ca1, sa1, cb1, sb1, cc1, sc1 = _cs3(w_e, par[4], tc0 + k0 * half)
        for hk in range(nh):
            k = k0 + hk
            ta = tc0 + k * half
            tb = ta + half
            rising = (int(k) % 2) == 0  # half-period starting at a carrier minimum
            if nat3:
                tb = tc0 + (k + 1) * half  # (the next half's ta)
                ca0, sa0, cb0, sb0, cc0, sc0 = ca1, sa1, cb1, sb1, cc1, sc1
                ca1, sa1, cb1, sb1, cc1, sc1 = _cs3(w_e, par[4], tb)
            for ph in range(3):
                g_hi = int(par[7 + 2 * ph])
                g_lo = int(par[8 + 2 * ph])
                const = False  # no crossing in this half period: the state is constant
                upper = False
                tx = -np.inf
                if nat3:
                    c0 = -1.0 if rising else 1.0
                    cos0 = ca0 if ph == 0 else (cb0 if ph == 1 else cc0)
                    sin0 = sa0 if ph == 0 else (sb0 if ph == 1 else sc0)
                    fa = par[2] * cos0 - c0
                    fb = par[2] * (ca1 if ph == 0 else (cb1 if ph == 1 else cc1)) + c0
                    if fa == 0.0:
                        tx = ta
                    elif (fa > 0.0) == (fb > 0.0):
                        # no crossing: the state over the half period is that at its start
                        upper = fa > 0.0
                        const = True
                    else:
                        tx = _newton_edge(par[2], w_e, par[4] - ph * 2.0 * np.pi / 3.0, ta, tb, rising, fa, fb,
                                          cos0, sin0)
                elif mode == SPWM_NATURAL and par[13] < 0:
                    tx = _natural_crossing(par[2], 2.0 * np.pi * par[3], par[4], par[16] > 0.0, ph, ta, tb, rising)
                    if tx == -np.inf:
                        # no crossing: the state over the half period is that at its start
                        r0 = _spwm_ref(par, bus, ph, ta)
                        upper = r0 > (-1.0 if rising else 1.0)
                        const = True
                else:
                    if mode == SPWM_REGULAR_SYM and not rising:
                        r = st[1 + ph]
                    else:
                        r = _spwm_ref(par, bus, ph, ta)
                        st[1 + ph] = r
                    r = min(1.0, max(-1.0, r))
                    if rising:
                        tx = ta + (r + 1.0) * 0.5 * half
                    else:
                        tx = ta + (1.0 - r) * 0.5 * half
                    if r >= 1.0 or r <= -1.0:
                        upper = r >= 1.0
                        const = True
                if not const and (tx - ta <= dead or tb - tx <= dead):
                    # a pulse no wider than the dead time is dropped (edges across a dead time
                    # could overtake each other and gate both switches of the leg on)
                    upper = (tx - ta > dead) if rising else (tx - ta <= dead)
                    const = True
                # the leg's state at ta: upper on for a constant-upper half or from a
                # carrier minimum; its state at tb: the other one unless constant
                start_upper = upper if const else rising
                end_upper = upper if const else not rising
                # edges that set the state at ta; in the second half of a period it
                # is the one the first half's own edges left (nothing to set)
                if (hk == 0 and not known) or (((lev >> ph) & 1) == 1) != start_upper:
                    if start_upper:
                        ok &= push_edge(eq, ta, g_lo, 0)
                        ok &= push_edge(eq, ta + dead, g_hi, 1)
                    else:
                        ok &= push_edge(eq, ta, g_hi, 0)
                        ok &= push_edge(eq, ta + dead, g_lo, 1)
                    t_last = max(t_last, ta + dead)
                if not const:
                    if rising:
                        # upper on at the minimum, turns off where the carrier passes the reference
                        ok &= push_edge(eq, tx, g_hi, 0)
                        ok &= push_edge(eq, tx + dead, g_lo, 1)
                    else:
                        ok &= push_edge(eq, tx, g_lo, 0)
                        ok &= push_edge(eq, tx + dead, g_hi, 1)
                    t_last = max(t_last, tx + dead)
                if end_upper:
                    lev |= 1 << ph
                else:
                    lev &= ~(1 << ph)
        st[0] = k0 + nh
        nxt = tc0 + (k0 + nh) * half
        if ahead:
            st[4] = 1.0 + lev
            if t_last > t:
                # the next period is pushed at this one's last edge (before its end)
                nxt = t_last
    elif kind == BLK_FOC:
        return foc_sample(par, st, t, y, bus, eq)
    elif kind == BLK_BOOST:
        return boost_sample(par, st, t, y, bus, eq)
    elif kind == BLK_DUAL:
        return dual_sample(par, st, t, y, bus, eq)
    elif kind == BLK_FC:
        return fc_sample(par, st, t, y, bus, eq)
    elif kind == BLK_SUPERVISOR:
        return supervisor_sample(par, st, t, y, bus, eq)
    elif kind == BLK_SPEED:
        return speed_sample(par, st, t, y, bus, eq)
    elif kind == BLK_PROFILE:
        return profile_sample(par, st, t, y, bus, eq)
    else:
        return -2.0
    if not ok:
        return -1.0
    return nxt


from ._drive import (  # noqa: E402
    boost_sample,
    dual_sample,
    fc_sample,
    foc_sample,
    profile_sample,
    speed_sample,
    supervisor_sample,
)
