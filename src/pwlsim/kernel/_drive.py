"""Closed-loop drive blocks run inside the kernel (numba): FOC, boost current control,
dual-inverter control with the FC/battery voltage split, fuel-cell Thevenin update.

Each runs at its sampling instants (carrier minimum/maximum), reads measurements
from ``y`` (output rows named in its parameters), keeps its controller state in
``st``, writes monitoring signals to the bus and pushes gate edges with exact times.
The parameter layouts are defined next to the Python classes in
:mod:`pwlsim.control._drive`, which compile into them.

Controllers (motulator's convention): PI controllers compute the output from the
present integrator state, the output is limited, and the integrator is updated
only when the limit does not bind in the error's direction (conditional
integration), so windup cannot occur. A one-sample computation delay, as in a DSP
that applies at sample k+1 what it computed at sample k, is an option; the
inverse Park transform then uses the rotor angle at the middle of the interval
where the voltage is applied.
"""

import math

import numpy as np
from numba import njit

from ._blocks import push_edge

TWO_PI_3 = 2.0 * np.pi / 3.0

#: the least DC-link voltage the modulation divides by, as a fraction of the block's
#: nominal voltage: an uncharged (0 V) or reversed link gives references saturated at
#: the voltage limit (an inverter makes no voltage from an empty link), not a division
#: by zero; a link above it (every working one) is used as measured, bit for bit
U_DC_MIN_REL = 1e-6


#: cos and sin of 2 pi / 3 (the phase shifts of park / inv_park3 as rotations: one
#: cos/sin pair per transform)
_C3 = -0.5
_S3 = np.sqrt(3.0) / 2.0


@njit(cache=True, _nrt=False)
def park(theta, a, b, c):
    """Amplitude-invariant Park transform (d, q) of phase quantities."""
    ct, st = np.cos(theta), np.sin(theta)
    cb, sb = ct * _C3 + st * _S3, st * _C3 - ct * _S3  # theta - 2 pi/3
    cc, sc = ct * _C3 - st * _S3, st * _C3 + ct * _S3  # theta + 2 pi/3
    d = (2.0 / 3.0) * (a * ct + b * cb + c * cc)
    q = -(2.0 / 3.0) * (a * st + b * sb + c * sc)
    return d, q


@njit(cache=True, _nrt=False)
def inv_park3(theta, d, q):
    """Inverse amplitude-invariant Park transform: the phase quantities (a, b, c)."""
    ct, st = np.cos(theta), np.sin(theta)
    cb, sb = ct * _C3 + st * _S3, st * _C3 - ct * _S3  # theta - 2 pi/3
    cc, sc = ct * _C3 - st * _S3, st * _C3 + ct * _S3  # theta - 4 pi/3 = theta + 2 pi/3
    return d * ct - q * st, d * cb - q * sb, d * cc - q * sc


@njit(cache=True, _nrt=False)
def zero_sequence3(a, b, c):
    """(a, b, c) less (max + min) / 2: the min-max zero sequence (linear range to 2/sqrt(3))."""
    z = 0.5 * (max(a, max(b, c)) + min(a, min(b, c)))
    return a - z, b - z, c - z


@njit(cache=True, _nrt=False, inline="always")
def leg_edges(eq, ta, half, rising, r, g_hi, g_lo, dead):
    """Edges of one leg over the carrier half-period [ta, ta+half] for a held reference r.

    Regular sampling: upper switch on while r exceeds the triangular carrier
    (-1 at a minimum, +1 at a maximum). A pulse of either switch no wider than the
    dead time is dropped (the leg stays in one state over the half-period), so that
    no edges can overtake each other across a dead time: both switches of a leg are
    never gated on together. Returns False on queue overflow.
    """
    ok = True
    r = min(1.0, max(-1.0, r))
    tb = ta + half
    tx = ta + ((r + 1.0) if rising else (1.0 - r)) * 0.5 * half
    if tx - ta <= dead or tb - tx <= dead:
        # one state over the half-period: rising (upper on first) loses its upper pulse
        # where tx is near ta, its lower one where tx is near tb; falling the reverse
        upper = (tx - ta > dead) if rising else (tx - ta <= dead)
        if upper:
            ok &= push_edge(eq, ta, g_lo, 0)
            ok &= push_edge(eq, ta + dead, g_hi, 1)
        else:
            ok &= push_edge(eq, ta, g_hi, 0)
            ok &= push_edge(eq, ta + dead, g_lo, 1)
    elif rising:
        ok &= push_edge(eq, ta, g_lo, 0)
        ok &= push_edge(eq, ta + dead, g_hi, 1)
        ok &= push_edge(eq, tx, g_hi, 0)
        ok &= push_edge(eq, tx + dead, g_lo, 1)
    else:
        ok &= push_edge(eq, ta, g_hi, 0)
        ok &= push_edge(eq, ta + dead, g_lo, 1)
        ok &= push_edge(eq, tx, g_lo, 0)
        ok &= push_edge(eq, tx + dead, g_hi, 1)
    return ok


@njit(cache=True, _nrt=False, inline="always")
def _meas(y, row, default):
    return y[int(row)] if row >= 0 else default


@njit(cache=True, _nrt=False, inline="always")
def _rotor(par, bus, o_const, o_bus, t):
    """Electrical speed [rad/s] and rotor angle [rad] at t.

    par[o_const], par[o_const+1]: constant omega_e and theta0; par[o_bus..o_bus+2]:
    bus indices of (omega_e, theta at the last speed update, time of that update),
    -1 for a constant speed. Between updates the speed is held, as in the circuit's
    back-EMF sources, so the angle is exact.
    """
    if par.shape[0] > o_bus + 2 and par[o_bus] >= 0:
        w = bus[int(par[o_bus])]
        return w, bus[int(par[o_bus + 1])] + w * (t - bus[int(par[o_bus + 2])])
    return par[o_const], par[o_const] * t + par[o_const + 1]


@njit(cache=True, _nrt=False, inline="always")
def interp_hold(ts, vs, t):
    """Linear interpolation in (ts, vs) at t, held constant outside [ts[0], ts[-1]]."""
    n = ts.shape[0]
    if t <= ts[0]:
        return vs[0]
    if t >= ts[n - 1]:
        return vs[n - 1]
    # bisection: ts[j] < t <= ts[j + 1] (a drive cycle has thousands of points)
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ts[mid] < t:
            lo = mid
        else:
            hi = mid
    j = lo
    return vs[j] + (vs[j + 1] - vs[j]) * (t - ts[j]) / (ts[j + 1] - ts[j])


@njit(cache=True, _nrt=False, inline="always")
def _set_bus(bus, idx, value):
    if idx >= 0:
        bus[int(idx)] = value


# --------------------------------------------------------------------------- FOC
# par: 0 f_c, 1 t_c0, 2 sampling (1 sym, 2 asym), 3 dead, 4..9 gates a_hi a_lo b_hi b_lo c_hi c_lo,
#      10..12 rows i_a i_b i_c, 13 row u_dc (-1: nominal), 14 u_dc_nom, 15 omega_e, 16 theta0,
#      17 R_s, 18 L_d, 19 L_q, 20 psi_m, 21 kp_d, 22 ki_d, 23 kp_q, 24 ki_q, 25 i_d_ref, 26 i_q_ref,
#      27 delay, 28 m_max, 29 k_fw (field weakening integrator gain [A/(V s)], 0 off),
#      30 bus i_d, 31 bus i_q, 32 bus v_d, 33 bus v_q, 34 bus P_e, 35 zero-sequence (0 none, 1 min-max),
#      36..38 bus (omega_e, theta, t) of a speed block (-1: constant speed),
#      39, 40 bus i_q_ref, i_d_ref (-1: the constants 26, 25), 41 pulse inhibit (1: gates off at
#      standstill with zero current references)
# st:  0 k, 1 int_d, 2 int_q, 3..5 pending refs, 6 i_d_fw, 7 pending flag, 8 inhibited
@njit(cache=True, _nrt=False, inline="always")
def _foc_voltage(par, st, bus, i_d, i_q, u_dc, Ts, omega, o_base, o_ref):
    """dq current PI with decoupling, voltage limit and conditional integration.

    o_base: offset of the (R_s, L_d, L_q, psi_m, kp_d, ki_d, kp_q, ki_q, i_d_ref, i_q_ref)
    group in par. Returns (v_d, v_q, i_d_ref_used, saturated).
    """
    R, Ld, Lq, psi = par[o_base], par[o_base + 1], par[o_base + 2], par[o_base + 3]
    kpd, kid, kpq, kiq = par[o_base + 4], par[o_base + 5], par[o_base + 6], par[o_base + 7]
    idr = par[o_base + 8]
    iqr = par[o_base + 9]
    # current references from bus signals (e.g. a torque profile), -1: constant
    if par.shape[0] > o_ref + 1:
        if par[o_ref] >= 0:
            iqr = bus[int(par[o_ref])]
        if par[o_ref + 1] >= 0:
            idr = bus[int(par[o_ref + 1])]
    idr += st[6]
    e_d = idr - i_d
    e_q = iqr - i_q
    v_d = kpd * e_d + st[1] - omega * Lq * i_q
    v_q = kpq * e_q + st[2] + omega * (Ld * i_d + psi)
    return v_d, v_q, idr, e_d, e_q


@njit(cache=True, _nrt=False)
def _limit(v_d, v_q, v_lim):
    mag = np.sqrt(v_d * v_d + v_q * v_q)
    if mag > v_lim and mag > 0.0:
        s = v_lim / mag
        return v_d * s, v_q * s, True, mag
    return v_d, v_q, False, mag


@njit(cache=True, _nrt=False)
def chord_bounds(v_i, v_j, r_a, r_b):
    """Extent [c_lo, c_hi] along i^ of the lens A ∩ B (disk r_a around 0, disk r_b around
    (v_i, v_j)); (inf, -inf) if it is empty. Scalar form of studies._drivetrain.chord_bounds."""
    tol = 1e-9
    d = np.sqrt(v_i * v_i + v_j * v_j)
    if d > (r_a + r_b) * (1.0 + tol):
        return np.inf, -np.inf
    d_safe = d if d > 0.0 else 1.0
    a = (r_a * r_a - r_b * r_b + d * d) / (2.0 * d_safe)
    h = np.sqrt(max(r_a * r_a - a * a, 0.0))
    x_mid = a * v_i / d_safe
    x_h = h * abs(v_j) / d_safe
    if (r_a - v_i) ** 2 + v_j * v_j <= r_b * r_b * (1.0 + tol):
        c_hi = r_a
    elif (v_i + r_b) ** 2 + v_j * v_j <= r_a * r_a * (1.0 + tol):
        c_hi = v_i + r_b
    else:
        c_hi = x_mid + x_h
    if (r_a + v_i) ** 2 + v_j * v_j <= r_b * r_b * (1.0 + tol):
        c_lo = -r_a
    elif (v_i - r_b) ** 2 + v_j * v_j <= r_a * r_a * (1.0 + tol):
        c_lo = v_i - r_b
    else:
        c_lo = x_mid - x_h
    return c_lo, c_hi


@njit(cache=True, _nrt=False)
def chord_point(v_i, v_j, r_a, r_b, c):
    """s of the point of A ∩ B on x·i^ = c closest to s = 0 (scalar studies._drivetrain.chord_point)."""
    hA = np.sqrt(max(r_a * r_a - c * c, 0.0))
    hB = np.sqrt(max(r_b * r_b - (c - v_i) ** 2, 0.0))
    lo = max(-hA, v_j - hB)
    hi = min(hA, v_j + hB)
    if lo <= hi:
        return min(max(0.0, lo), hi)
    return 0.5 * (lo + hi)


@njit(cache=True, _nrt=False)
def foc_sample(par, st, t, y, bus, eq):
    """FOC of a star PMSM (layout above); a measured DC voltage below ``U_DC_MIN_REL`` of
    the nominal counts as that (an empty link saturates the references)."""
    fc, tc0, mode, dead = par[0], par[1], int(par[2]), par[3]
    half = 0.5 / fc
    k = st[0]
    ta = tc0 + k * half
    rising = (int(k) % 2) == 0
    sample_now = mode == 2 or rising
    if sample_now and par.shape[0] > 41 and par[41] > 0.0:
        # pulse inhibit: at standstill with zero current references every gate is off
        # (a drive's pulse block); the controller restarts from zero state
        omega, theta = _rotor(par, bus, 15, 36, ta)
        iqr = bus[int(par[39])] if par[39] >= 0 else par[26]
        idr = bus[int(par[40])] if par[40] >= 0 else par[25]
        if omega == 0.0 and iqr == 0.0 and idr == 0.0:
            ok = True
            if st[8] == 0.0:
                for x in range(3):
                    ok &= push_edge(eq, ta, int(par[4 + 2 * x]), 0)
                    ok &= push_edge(eq, ta, int(par[5 + 2 * x]), 0)
            for j in (1, 2, 3, 4, 5, 6, 7):
                st[j] = 0.0
            st[8] = 1.0
            i_d, i_q = park(theta, y[int(par[10])], y[int(par[11])], y[int(par[12])])
            _set_bus(bus, par[30], i_d)
            _set_bus(bus, par[31], i_q)
            _set_bus(bus, par[32], 0.0)
            _set_bus(bus, par[33], 0.0)
            _set_bus(bus, par[34], 0.0)
            st[0] = k + 1
            return ta + half if ok else -1.0
        st[8] = 0.0
    elif st[8] == 1.0:
        st[0] = k + 1  # inhibited: gates stay off until the next sample
        return ta + half
    if sample_now:
        Ts = half if mode == 2 else 2.0 * half
        omega, theta = _rotor(par, bus, 15, 36, ta)
        i_d, i_q = park(theta, y[int(par[10])], y[int(par[11])], y[int(par[12])])
        u_dc = max(_meas(y, par[13], par[14]), U_DC_MIN_REL * par[14])
        v_lim = par[28] * 0.5 * u_dc
        v_d, v_q, idr, e_d, e_q = _foc_voltage(par, st, bus, i_d, i_q, u_dc, Ts, omega, 17, 39)
        v_d_s, v_q_s, sat, mag = _limit(v_d, v_q, v_lim)
        if not sat:
            st[1] += par[22] * Ts * e_d
            st[2] += par[24] * Ts * e_q
        # field weakening: drive i_d negative while the voltage demand exceeds 95 % of the limit
        if par[29] > 0.0:
            st[6] = min(0.0, st[6] + par[29] * Ts * (0.95 * v_lim - mag))
        delay = par[27]
        theta_apply = theta + omega * (0.5 + delay) * Ts
        ra, rb, rc = inv_park3(theta_apply, v_d_s, v_q_s)
        ra, rb, rc = ra / (0.5 * u_dc), rb / (0.5 * u_dc), rc / (0.5 * u_dc)
        if par[35] > 0.0:
            ra, rb, rc = zero_sequence3(ra, rb, rc)
        _set_bus(bus, par[30], i_d)
        _set_bus(bus, par[31], i_q)
        _set_bus(bus, par[32], v_d_s)
        _set_bus(bus, par[33], v_q_s)
        _set_bus(bus, par[34], 1.5 * (v_d_s * i_d + v_q_s * i_q))
        # st[3..5] hold the last computed references; with the one-sample delay the
        # previous ones apply now (the first sample applies its own)
        if delay > 0.0 and st[7] != 0.0:
            r = (st[3], st[4], st[5])
        else:
            r = (ra, rb, rc)
        if delay > 0.0:
            st[7] = 1.0
        st[3], st[4], st[5] = ra, rb, rc
    else:
        r = (st[3], st[4], st[5])
    ok = True
    for x in range(3):
        ok &= leg_edges(eq, ta, half, rising, r[x], int(par[4 + 2 * x]), int(par[5 + 2 * x]), dead)
    st[0] = k + 1
    if not ok:
        return -1.0
    return ta + half


# --------------------------------------------------------------------------- boost
# par: 0 f_sw, 1 t0 (a carrier minimum), 2 gate, 3 row i_L, 4 row v_in, 5 row v_out (-1: nominal),
#      6 v_out_nom, 7 kp, 8 ki, 9 i_ref, 10 bus P_ref (-1: use i_ref), 11 bus duty, 12 bus i_ref out,
#      13 d_max, 14 L
# st:  0 k, 1 integrator, 2 duty
@njit(cache=True, _nrt=False)
def boost_sample(par, st, t, y, bus, eq):
    """Boost inductor-current control with duty feed-forward, symmetric triangular PWM.

    The switch is on in an interval centred on every carrier minimum (where the
    inductor current equals its period average in CCM, so the sample is ripple-free).
    In discontinuous conduction the current starts each on-interval at zero, so the
    sample is half the peak, ``v_in d T / (2 L)`` at most, and the period average is the
    sample times ``d + d_2`` with the fall time ``d_2 T = 2 i L / (v_out - v_in)``: the
    controller regulates that average (it regulated the sample: at light load the mean
    current, and the FC power, were ~56 % of the reference). The test has a 25 % margin
    (an input capacitor's droop or an inductance below ``L`` steepen the rise a little;
    without it every DCM sample read as CCM); a CCM sample is unchanged either way, as
    there ``d + d_2 >= 1`` caps the factor at 1. The fall time uses ``v_out`` as measured
    (``v_out_probe``) or nominal: with the nominal value a DC link off it by x % gives
    about that error in the DCM current. The duty
    feed-forward is the smaller of the CCM duty ``1 - v_in / v_out`` and the DCM duty
    that gives ``i_ref`` as the average, ``sqrt(2 L i_ref (v_out - v_in) / (v_in v_out T))``.
    """
    fsw, t0, g = par[0], par[1], int(par[2])
    T = 1.0 / fsw
    k = st[0]
    tv = t0 + k * T
    i_L = y[int(par[3])]
    v_in = y[int(par[4])]
    v_out = _meas(y, par[5], par[6])
    if par[10] >= 0:
        i_ref = bus[int(par[10])] / max(v_in, 1.0)
    else:
        i_ref = par[9]
    d_prev, L = st[2], par[14]
    if d_prev > 0.0 and v_out > v_in > 0.0 and i_L > 0.0 and i_L <= v_in * d_prev * T / (2.0 * L) * 1.25:
        i_L *= min(1.0, d_prev + 2.0 * i_L * L / ((v_out - v_in) * T))  # DCM: the period average
    e = i_ref - i_L
    d_ff = 1.0 - v_in / v_out if v_out > 0 else 0.0
    if v_out > v_in > 0.0 and i_ref > 0.0:
        # feed-forward of the duty that gives i_ref as a DCM average, where that is below the CCM duty
        d_ff = min(d_ff, math.sqrt(2.0 * L * i_ref * (v_out - v_in) / (v_in * v_out * T)))
    d = d_ff + par[7] * e / max(v_out, 1.0) + st[1]
    d_max = par[13]
    d_sat = min(d_max, max(0.0, d))
    if d_sat == d:
        st[1] += par[8] * T * e / max(v_out, 1.0)
    st[2] = d_sat
    _set_bus(bus, par[11], d_sat)
    _set_bus(bus, par[12], i_ref)
    ok = True
    half_on = 0.5 * d_sat * T
    if d_sat > 0.0:
        ok &= push_edge(eq, tv, g, 1)
        ok &= push_edge(eq, tv + half_on, g, 0)
        ok &= push_edge(eq, tv + T - half_on, g, 1)
    else:
        ok &= push_edge(eq, tv, g, 0)
    st[0] = k + 1
    if not ok:
        return -1.0
    return tv + T


# --------------------------------------------------------------------------- dual inverter
# par: 0 f_c, 1 t_c0, 2 interleave (0: same carrier, 1: battery carrier shifted half a period),
#      3 sampling (1 sym, 2 asym), 4 dead, 5..10 gates FC inverter, 11..16 gates battery inverter,
#      17..19 rows i_a i_b i_c, 20 row u_fc, 21 row u_bat (-1: nominal), 22 u_fc_nom, 23 u_bat_nom,
#      24 omega_e, 25 theta0, 26..35 (R_s, L_d, L_q, psi_m, kp_d, ki_d, kp_q, ki_q, i_d_ref, i_q_ref),
#      36 delay, 37 m_max, 38 P_fc_ref, 39 bus P_fc_ref (-1: constant), 40 row i_fc, 41 ki_p
#      (FC power trim integrator gain [V/(W s)]), 42 k_fw,
#      43 bus i_d, 44 bus i_q, 45 bus P_fc, 46 bus m_fc, 47 bus m_bat, 48 bus P_e,
#      49 zero-sequence (0 none, 1 min-max), 50..52 bus (omega_e, theta, t) of a speed block (-1: constant),
#      53, 54 bus i_q_ref, i_d_ref (-1: the constants), 55 fw_margin
# st:  0 k, 1 int_d, 2 int_q, 3..5 pending FC refs, 6 i_d_fw, 7 pending flag, 8..10 pending bat refs,
#      11 FC power trim (added to |v_fc|)
@njit(cache=True, _nrt=False)
def dual_sample(par, st, t, y, bus, eq):
    """Open-winding dual inverter: FOC of the winding voltage, split between the inverters.

    Strategy (paper eqs. 4-5): the FC inverter's voltage vector is in phase with the
    winding current, so it exchanges only active power, |v_fc| = 2 P_fc,ref / (3 |i|)
    (plus an integral trim on the measured FC power); the battery inverter supplies
    the rest, v_bat = v - v_fc. Where that would take the battery inverter beyond its
    limit (high speed) the FC vector turns off the current axis, as far as needed and
    no further (the chord split of the analytic tier); where the FC inverter cannot
    carry the requested power with this current (light load) it delivers what the
    lens of linear splits allows and the battery inverter takes the shortfall. When
    no split keeps both linear, the total voltage is limited and the current
    controllers stop integrating (no windup). A measured DC voltage below
    ``U_DC_MIN_REL`` of its nominal counts as that (an empty link: saturation, no
    division by zero).
    """
    fc, tc0, inter, mode, dead = par[0], par[1], int(par[2]), int(par[3]), par[4]
    half = 0.5 / fc
    k = st[0]
    ta = tc0 + k * half
    rising = (int(k) % 2) == 0
    rising_b = rising if inter == 0 else not rising
    sample_now = mode == 2 or rising
    if sample_now:
        Ts = half if mode == 2 else 2.0 * half
        omega, theta = _rotor(par, bus, 24, 50, ta)
        i_d, i_q = park(theta, y[int(par[17])], y[int(par[18])], y[int(par[19])])
        u_fc = max(_meas(y, par[20], par[22]), U_DC_MIN_REL * par[22])
        u_bat = max(_meas(y, par[21], par[23]), U_DC_MIN_REL * par[23])
        m_max = par[37]
        v_d, v_q, idr, e_d, e_q = _foc_voltage(par, st, bus, i_d, i_q, u_fc, Ts, omega, 26, 53)
        v_lim_tot = m_max * 0.5 * (u_fc + u_bat)
        v_d, v_q, sat, mag = _limit(v_d, v_q, v_lim_tot)
        # FC share (the analytic tier's chord split, studies._drivetrain): in the frame of
        # the measured current, v_fc = c i^ + s j^ with c = 2 P_fc / (3 |i|) (plus an
        # integral trim on the measured FC power), clipped to the extent [c_lo, c_hi] of
        # the lens where both inverters stay linear (and c >= 0: the stack cannot
        # absorb); s is the point of the chord closest to 0 (the FC vector in phase with
        # the current unless the battery inverter's limit needs it turned)
        i_mag = np.sqrt(i_d * i_d + i_q * i_q)
        i_q_ref = e_q + i_q
        i_ref_mag = np.sqrt(idr * idr + i_q_ref * i_q_ref)
        # p_ref is compared with the stack's measured terminal power; with ideal switches
        # in the circuit (losses computed from the run) that equals the FC inverter's AC power
        p_ref = bus[int(par[39])] if par[39] >= 0 else par[38]
        p_fc_meas = _meas(y, par[20], par[22]) * _meas(y, par[40], 0.0)
        a_lim = m_max * 0.5 * u_fc
        b_lim = m_max * 0.5 * u_bat
        # (a current reference of zero: no power can pass, whatever the ripple current's
        # direction; the zero-current split below)
        on_current = i_mag > 1e-3 and i_ref_mag > 0.1
        if on_current:
            ed = i_d / i_mag
            eq_ = i_q / i_mag
            a_ff = 2.0 * p_ref / (3.0 * i_mag)
        else:
            # no current (yet): no power flows whatever the split; both vectors along v
            # with equal modulation (the analytic tier's split at zero current), so the
            # whole voltage range is there to build the current up
            v_mag = np.sqrt(v_d * v_d + v_q * v_q)
            ed, eq_ = (v_d / v_mag, v_q / v_mag) if v_mag > 0.0 else (0.0, 1.0)
            a_ff = v_mag * a_lim / (a_lim + b_lim)
        v_i = v_d * ed + v_q * eq_
        v_j = -v_d * eq_ + v_q * ed
        c_lo, c_hi = chord_bounds(v_i, v_j, a_lim, b_lim)
        c_lo = max(c_lo, 0.0)
        if on_current:
            a_fc = a_ff + st[11]
            # conditional integration of the FC-power trim: not while the split is held
            # at a bound the error pushes it against (no windup), but back from it
            e_p = p_ref - p_fc_meas
            if not sat and ((c_lo < a_fc < c_hi) or (a_fc <= c_lo and e_p > 0.0)
                            or (a_fc >= c_hi and e_p < 0.0)):
                st[11] += par[41] * Ts * e_p
                st[11] = min(max(st[11], -0.2 * a_lim), 0.2 * a_lim)
            a_ff += st[11]
        if c_hi >= c_lo:
            c = min(max(a_ff, c_lo), c_hi)
            s_ = chord_point(v_i, v_j, a_lim, b_lim, c)
        else:
            # no linear split with P_fc >= 0 (strong braking at high speed): the FC
            # inverter passes no power but supplies what it can of the voltage
            # perpendicular to the current; the battery inverter saturates
            c = 0.0
            s_ = min(max(v_j, -a_lim), a_lim)
        vfd = c * ed - s_ * eq_
        vfq = c * eq_ + s_ * ed
        vfd, vfq, _, _ = _limit(vfd, vfq, a_lim)  # (rounding at the lens edge)
        vbd = v_d - vfd
        vbq = v_q - vfq
        vbd_s, vbq_s, sat_b, mag_b = _limit(vbd, vbq, b_lim * (1.0 + 1e-9))
        if not (sat or sat_b):
            st[1] += par[31] * Ts * e_d
            st[2] += par[33] * Ts * e_q
        if par[42] > 0.0:
            # field weakening: drive i_d negative while the voltage demand exceeds
            # fw_margin (par 55) of the combined limit, or while the lens of linear splits
            # leaves the FC inverter (almost) no room to deliver power (c_hi below 2 % of
            # its limit: braking at high speed, where the winding voltage opposes the
            # current and only an FC inverter that absorbed power could help the battery
            # inverter, which the stack's diode forbids); relaxes back to zero otherwise,
            # and stops at i_d = -psi_m / L_d (zero flux: beyond it nothing is gained)
            fw_margin = par[55] if par.shape[0] > 55 else 0.95
            e_fw = fw_margin * v_lim_tot - mag
            if on_current and c_hi - 0.02 * a_lim < e_fw:
                e_fw = c_hi - 0.02 * a_lim
            st[6] = min(0.0, max(st[6] + par[42] * Ts * e_fw, -par[29] / par[27]))
        delay = par[36]
        theta_apply = theta + omega * (0.5 + delay) * Ts
        fa, fb, fc_ = inv_park3(theta_apply, vfd, vfq)
        ba, bb, bc = inv_park3(theta_apply, vbd_s, vbq_s)
        fa, fb, fc_ = fa / (0.5 * u_fc), fb / (0.5 * u_fc), fc_ / (0.5 * u_fc)
        # the battery inverter drives the winding's far end
        ba, bb, bc = -ba / (0.5 * u_bat), -bb / (0.5 * u_bat), -bc / (0.5 * u_bat)
        if par[49] > 0.0:
            # each inverter's own zero sequence: it cannot drive current (isolated sources)
            fa, fb, fc_ = zero_sequence3(fa, fb, fc_)
            ba, bb, bc = zero_sequence3(ba, bb, bc)
        _set_bus(bus, par[43], i_d)
        _set_bus(bus, par[44], i_q)
        _set_bus(bus, par[45], p_fc_meas)
        _set_bus(bus, par[46], np.sqrt(vfd * vfd + vfq * vfq) / (0.5 * u_fc))
        _set_bus(bus, par[47], mag_b / (0.5 * u_bat))
        _set_bus(bus, par[48], 1.5 * (v_d * i_d + v_q * i_q))
        # st[3..5], st[8..10] hold the last computed references (see foc_sample)
        if delay > 0.0 and st[7] != 0.0:
            r_f = (st[3], st[4], st[5])
            r_b = (st[8], st[9], st[10])
        else:
            r_f = (fa, fb, fc_)
            r_b = (ba, bb, bc)
        if delay > 0.0:
            st[7] = 1.0
        st[3], st[4], st[5] = fa, fb, fc_
        st[8], st[9], st[10] = ba, bb, bc
    else:
        r_f = (st[3], st[4], st[5])
        r_b = (st[8], st[9], st[10])
    ok = True
    for x in range(3):
        ok &= leg_edges(eq, ta, half, rising, r_f[x], int(par[5 + 2 * x]), int(par[6 + 2 * x]), dead)
        ok &= leg_edges(eq, ta, half, rising_b, r_b[x], int(par[11 + 2 * x]), int(par[12 + 2 * x]), dead)
    st[0] = k + 1
    if not ok:
        return -1.0
    return ta + half


# --------------------------------------------------------------------------- fuel cell
# par: 0 f_s, 1 row i_fc, 2 bus E, 3 R_series (fixed, in the circuit), 4 n_seg,
#      5.. I_break (n_seg + 1), then E_k (n_seg), then R_k (n_seg)
# st:  0 k
@njit(cache=True, _nrt=False)
def fc_sample(par, st, t, y, bus, eq):
    """Thevenin update of the PEM stack at control rate.

    The circuit models the stack as a source E (this block's bus signal) behind a
    fixed resistance R_series and an ideal diode (it never sinks current). At each
    sample, E = V_pwl(i) + R_series * i with V_pwl the stack's piecewise-linear
    polarization curve at the measured current, so the terminal voltage follows the
    curve; within a segment whose slope equals R_series it is exact.
    """
    i = max(0.0, y[int(par[1])])
    n = int(par[4])
    ib = par[5:5 + n + 1]
    E = par[5 + n + 1:5 + 2 * n + 1]
    Rk = par[5 + 2 * n + 1:5 + 3 * n + 1]
    s = n - 1
    for j in range(n):
        if i < ib[j + 1]:
            s = j
            break
    v = E[s] - Rk[s] * i
    bus[int(par[2])] = v + par[3] * i
    st[0] += 1.0
    return t + 1.0 / par[0]


# --------------------------------------------------------------------------- supervisor
# par: 0 f_s, 1 bus in (motor electrical power demand), 2 bus out (FC power reference),
#      3..6 SupervisorParams.to_array() (P_rated, P_min, tau_f, dP_max), 7 initial FC reference
# st:  0 k, 1.. supervisor state (x_lp, p_fc)
@njit(cache=True, _nrt=False)
def supervisor_sample(par, st, t, y, bus, eq):
    """The power-sharing supervisor of section 2B at its sampling rate, on the bus.

    Calls the same ``supervisor_step`` as the drive-cycle model (one implementation).
    """
    dt = 1.0 / par[0]
    if st[0] == 0.0:
        st[1] = par[7]  # filter and ramp start at the initial reference
        st[2] = par[7]
    bus[int(par[2])] = supervisor_step(par[3:7], st[1:3], bus[int(par[1])], dt)
    st[0] += 1.0
    return t + dt


from ..control._supervisor import supervisor_step  # noqa: E402


# --------------------------------------------------------------------------- speed
# par: 0 f_s, 1 bus omega_e, 2 bus theta, 3 bus t, 4 mode (0 profile, 1 mechanical), 5 p,
#      6 theta0, 7 J, 8 B_visc, 9 T_load, 10 bus i_q (-1: none), 11 psi_m, 12 n points,
#      13.. times [s], then omega_m [rad/s] of the profile
# st:  0 k, 1 theta_e, 2 omega_m, 3 t of the last sample
@njit(cache=True, _nrt=False)
def speed_sample(par, st, t, y, bus, eq):
    """Machine speed at its sampling rate: an imposed profile or a mechanical model.

    Profile: omega_m(t) linear between the given points (held outside them).
    Mechanical: J d(omega_m)/dt = T_e - T_load - B omega_m, with T_e = 1.5 p psi_m i_q
    from the current controller's last sample, integrated over the sampling period
    (forward Euler). The rotor angle integrates the held speed exactly, as the
    circuit's back-EMF sources do; both are written to the bus with the instant.
    """
    p = par[5]
    n = int(par[12])
    if st[0] == 0.0:
        st[1] = par[6]
        st[2] = bus[int(par[1])] / p
    else:
        dt = t - st[3]
        st[1] += bus[int(par[1])] * dt  # angle under the speed held since the last sample
        if par[4] == 0.0:
            pass
        else:
            T_e = 1.5 * p * par[11] * (bus[int(par[10])] if par[10] >= 0 else 0.0)
            st[2] += dt * (T_e - par[9] - par[8] * st[2]) / par[7]
    if par[4] == 0.0:
        st[2] = interp_hold(par[13:13 + n], par[13 + n:13 + 2 * n], t)
    bus[int(par[1])] = p * st[2]
    bus[int(par[2])] = st[1]
    bus[int(par[3])] = t
    st[3] = t
    st[0] += 1.0
    return t + 1.0 / par[0]


# --------------------------------------------------------------------------- profile
# par: 0 f_s, 1 bus out, 2 n points, 3.. times [s], then values
# st:  0 k
@njit(cache=True, _nrt=False)
def profile_sample(par, st, t, y, bus, eq):
    """A bus signal following a piecewise-linear profile, updated at f_s (held between)."""
    n = int(par[2])
    bus[int(par[1])] = interp_hold(par[3:3 + n], par[3 + n:3 + 2 * n], t)
    st[0] += 1.0
    return t + 1.0 / par[0]
