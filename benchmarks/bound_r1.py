#!/usr/bin/env python
"""How fast could R1 run at all? A hand-written R1-only kernel, timed beside pwlsim.

Usage::

    python benchmarks/bound_r1.py [--dt 5e-5] [--t-end 0.1] [--repeats 30] [--json OUT.json]

This is a measurement for issue 7, not part of pwlsim. It answers "what would a
kernel generated for one topology gain?" by writing that kernel by hand for R1
(``_common.r1_circuit``: ideal 800 V inverter, natural-sampled SPWM at 20 kHz,
R-L-EMF star winding), doing the work pwlsim's kernel does for it and no more:

- the exact natural-sampling edges (the same safeguarded Newton as pwlsim's block);
- exact propagation between instants: ``i(t+tau) = a i + (1 - a) w / R_s - Re(E g) / L_s``
  with ``a = e^{-R_s tau / L_s}``, ``g = (e^{j w_e tau} - a) / (R_s / L_s + j w_e)``;
- the sub-steps at every grid point and every edge (no instant at the carrier maximum);
- device events (time, device, kind, current and voltage before and after) at every
  edge and at every located zero crossing of a phase current (transistor <-> diode);
- the samples of the three phase currents at every grid point.

What it leaves out is what makes pwlsim a general simulator: configuration lookup and
the consistency iteration (it knows which device conducts from the current's sign),
sparse output rows (it knows the circuit's equations), the edge queue and block
dispatch, the checks of the watch list, the bookkeeping for returns to Python. Its time
is therefore a floor for any kernel with exact switching instants on this host, and
its distance from pwlsim is the most a per-topology generated kernel could win.

Correctness: its samples are compared with pwlsim's at the same instants (``max_abs_diff_A``)
and its event count with pwlsim's; the row is flagged ``"agrees": false`` if they differ.

Prints a JSON list of rows (the fields of ``run.py``'s rows).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

import _common as C  # noqa: E402

TWO_PI_3 = 2.0 * math.pi / 3.0


@njit(cache=True)
def _crossing(m, w, phi, ta, tb, rising):
    """t in [ta, tb] with m cos(w t + phi) = carrier (rising -1 -> 1 or falling), Newton."""
    half = tb - ta
    sl = 2.0 / half if rising else -2.0 / half
    c0 = -1.0 if rising else 1.0
    fa = m * math.cos(w * ta + phi) - c0
    fb = m * math.cos(w * tb + phi) + c0
    lo, hi, flo = ta, tb, fa
    tn = ta - fa * half / (fb - fa)
    tol = 1e-15 * max(1.0, abs(tb))
    for _ in range(30):
        arg = w * tn + phi
        fm = m * math.cos(arg) - (c0 + sl * (tn - ta))
        if fm == 0.0:
            return tn
        if (fm > 0.0) == (flo > 0.0):
            lo, flo = tn, fm
        else:
            hi = tn
        d = -m * w * math.sin(arg) - sl
        t_new = tn - fm / d
        if abs(fm / d) < tol:
            return t_new  # converged (before the bracket test: see pwlsim's _natural_crossing)
        if not (lo < t_new < hi):
            t_new = 0.5 * (lo + hi)
        step = tn - t_new
        tn = t_new
        if abs(step) < tol or hi - lo < tol:
            break
    return tn


@njit(cache=True)
def r1_kernel(t_end, h, u_dc, R, L, w, psi, m, th0, f_c, i_tol, x0, rec, ev):
    """R1 from 0 to t_end; returns (samples, events, sub-steps, crossings)."""
    T = 1.0 / f_c
    aR = R / L
    iL = 1.0 / L
    den = complex(aR, w)
    inv_den = 1.0 / den
    # e_x(t) = -w psi sin(w t - x 2 pi/3) = Re(E_x e^{j w t}),  E_x = j w psi e^{-j x 2 pi/3}
    E = np.empty(3, np.complex128)
    for x in range(3):
        E[x] = 1j * w * psi * complex(math.cos(-x * TWO_PI_3), math.sin(-x * TWO_PI_3))
    i = x0.copy()
    g = np.ones(3, np.int64)  # carrier at its minimum at t = 0: every upper switch on
    # conducting side of each phase: +1 current out of the leg (upper transistor or lower
    # diode), -1 into it; it flips where the current crosses -i_tol (pwlsim's i_tol)
    sd = np.empty(3)
    for x in range(3):
        sd[x] = 1.0 if x0[x] >= 0.0 else -1.0
    et = np.empty(6)  # this carrier period's edges, sorted
    ep = np.empty(6, np.int64)  # their phases
    ev_v = np.empty(6, np.int64)  # their new gate values
    n_ev_p = 0
    k_ev = 6
    period = -1
    t = 0.0
    ejt = 1.0 + 0.0j  # e^{j w t}
    nrot = 0
    step = 0
    nrec = 0
    nev = 0
    nsub = 0
    ncross = 0
    rec[0, 0] = 0.0
    for x in range(3):
        rec[0, 1 + x] = i[x]
    nrec = 1
    eps_t = 1e-9 * h
    inew = np.empty(3)
    while t < t_end - eps_t:
        if k_ev >= n_ev_p:
            # the next carrier period's edges: off in the rising half, on in the falling half
            period += 1
            t0 = period * T
            n_ev_p = 0
            for half in range(2):
                ta = t0 + 0.5 * half * T
                tb = ta + 0.5 * T
                n0 = n_ev_p
                for x in range(3):
                    te = _crossing(m, w, th0 - x * TWO_PI_3, ta, tb, half == 0)
                    # insertion into the sorted half
                    j = n_ev_p
                    while j > n0 and et[j - 1] > te:
                        et[j] = et[j - 1]
                        ep[j] = ep[j - 1]
                        ev_v[j] = ev_v[j - 1]
                        j -= 1
                    et[j] = te
                    ep[j] = x
                    ev_v[j] = 0 if half == 0 else 1
                    n_ev_p += 1
            k_ev = 0
            while k_ev < n_ev_p and et[k_ev] < t - eps_t:
                k_ev += 1
            continue
        t_grid = (step + 1) * h
        if t_grid > t_end:
            t_grid = t_end
        t_e = et[k_ev]
        t_next = t_grid if t_grid < t_e else t_e
        tau = t_next - t
        at_grid = abs(t_next - t_grid) <= eps_t
        at_edge = abs(t_next - t_e) <= eps_t
        vn = u_dc * (g[0] + g[1] + g[2]) / 3.0
        if tau > 0.0:
            a = math.exp(-aR * tau)
            cs = complex(math.cos(w * tau), math.sin(w * tau))
            gg = (cs - a) * inv_den * ejt
            crossed = -1
            for x in range(3):
                inew[x] = a * i[x] + (1.0 - a) * (u_dc * g[x] - vn) / R - iL * (E[x] * gg).real
                if sd[x] * inew[x] < -i_tol:
                    crossed = x
            if crossed >= 0:
                # zero crossing of phase `crossed`: Newton on its exact solution (the
                # earliest of several is not needed for R1: one phase crosses at a time)
                x = crossed
                s = tau * i[x] / (i[x] - inew[x]) if i[x] != inew[x] else 0.0
                wx = (u_dc * g[x] - vn) / R
                for _ in range(20):
                    a_s = math.exp(-aR * s)
                    c_s = complex(math.cos(w * s), math.sin(w * s))
                    e_s = E[x] * ejt * c_s
                    f = a_s * i[x] + (1.0 - a_s) * wx - iL * (E[x] * (c_s - a_s) * inv_den * ejt).real
                    df = -aR * f + iL * (u_dc * g[x] - vn - e_s.real)
                    ds = f / df
                    s -= ds
                    if abs(ds) < 1e-12 * h:
                        break
                tau = s
                t_next = t + tau
                at_grid = False
                at_edge = False
                a = math.exp(-aR * tau)
                cs = complex(math.cos(w * tau), math.sin(w * tau))
                gg = (cs - a) * inv_den * ejt
                for y in range(3):
                    inew[y] = a * i[y] + (1.0 - a) * (u_dc * g[y] - vn) / R - iL * (E[y] * gg).real
                # transistor <-> diode of the conducting side: two events
                for q in range(2):
                    ev[nev, 0] = t_next
                    ev[nev, 1] = 4 * x + 2 * (1 - g[x]) + q
                    ev[nev, 2] = 1.0 + q
                    ev[nev, 3] = i[x]
                    ev[nev, 4] = 0.0
                    ev[nev, 5] = inew[x]
                    ev[nev, 6] = 0.0
                    nev += 1
                sd[x] = -sd[x]
                ncross += 1
            for x in range(3):
                i[x] = inew[x]
            nsub += 1
            nrot += 1
            if nrot >= 64 or crossed >= 0:
                ejt = complex(math.cos(w * t_next), math.sin(w * t_next))
                nrot = 0
            else:
                ejt = ejt * cs
        t = t_next
        if at_grid:
            t = t_grid
            step += 1
            rec[nrec, 0] = t
            for x in range(3):
                rec[nrec, 1 + x] = i[x]
            nrec += 1
        if at_edge:
            x = ep[k_ev]
            v = ev_v[k_ev]
            k_ev += 1
            if g[x] != v:
                # the leg commutates: the conducting device hands over to the other side
                up = sd[x] > 0.0
                for q in range(2):
                    ev[nev, 0] = t
                    ev[nev, 1] = 4 * x + q
                    ev[nev, 2] = 1.0 + q
                    ev[nev, 3] = i[x] if (q == 0) == up else 0.0
                    ev[nev, 4] = 0.0 if (q == 0) == up else u_dc
                    ev[nev, 5] = 0.0 if (q == 0) == up else i[x]
                    ev[nev, 6] = u_dc if (q == 0) == up else 0.0
                    nev += 1
                g[x] = v
    return nrec, nev, nsub, ncross


def run_bound(t_end, dt):
    mot, we, iq, m, delta = C.r1_operating_point()
    from pwlsim.machines import PMSM

    i_abc = PMSM("M", ("a", "b", "c"), mot, C.N_RPM).steady_phase_currents(0.0, iq, 0.0)
    n_grid = int(round(t_end / dt))
    rec = np.empty((n_grid + 2, 4))
    ev = np.empty((int(t_end * C.F_C * 12 + 4 * t_end * 1e4 + 100), 7))
    out = r1_kernel(t_end, dt, C.U_DC, mot.R_s, mot.L_d, we, mot.psi_m, m, delta, C.F_C, 1e-9,
                    np.asarray(i_abc, float), rec, ev)
    return out, rec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--dt", type=float, default=5e-5)
    ap.add_argument("--t-end", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    from pwlsim import simulate

    t0 = time.perf_counter()
    run_bound(a.t_end, a.dt)
    cold = time.perf_counter() - t0
    walls = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        (nrec, nev, nsub, ncross), rec = run_bound(a.t_end, a.dt)
        walls.append(time.perf_counter() - t0)
    # pwlsim on the same circuit, same process, integrals off (the target row)
    c, ctl, probes, x0, f1 = C.r1_circuit()
    r = simulate(c, t_end=a.t_end, dt=a.dt, controls=ctl, probes=probes, x0=x0, settings={"integrals": False})
    pw = []
    for _ in range(max(5, a.repeats // 2)):
        c, ctl, probes, x0, f1 = C.r1_circuit()
        t0 = time.perf_counter()
        r = simulate(c, t_end=a.t_end, dt=a.dt, controls=ctl, probes=probes, x0=x0, settings={"integrals": False})
        pw.append(time.perf_counter() - t0)
    yb = rec[:nrec, 1:4]
    tb = rec[:nrec, 0]
    yp = np.column_stack([r[p] for p in probes])
    same_t = len(tb) == len(r.t) and float(np.max(np.abs(tb - r.t))) < 1e-12
    diff = float(np.max(np.abs(yb - yp))) if same_t else float("inf")
    ta, tw, _K = C.whole_period_window(a.t_end, f1, 0.04)
    A_b, R_b = C.window_metrics(tb, yb[:, 0], ta, tw, f1)
    A_p, R_p = C.window_metrics(r.t, r[probes[0]], ta, tw, f1)
    st = r.stats
    # the same sub-steps and crossings, the events but for the initial configuration's
    # (at most one per device: 12), and the samples within 1e-6 of the peak
    agrees = bool(same_t and diff < 1e-6 * float(np.max(np.abs(yp))) and nsub == st["substeps"]
                  and ncross == st["located_crossings"] and 0 <= st["events"] - nev <= 12)
    rows = []
    for tool, ws, extra in (
            ("bound (hand-written R1 kernel)", walls,
             dict(substeps=nsub, events=nev, crossings=ncross, cold_wall_s=cold,
                  max_abs_diff_A=diff, i1_rel_diff=C.rel(A_b, A_p), ripple_rel_diff=C.rel(R_b, R_p),
                  agrees=agrees, us_per_substep=statistics.median(walls) / nsub * 1e6)),
            ("pwlsim (integrals off)", pw,
             dict(substeps=st["substeps"], events=st["events"], crossings=st.get("located_crossings"),
                  us_per_substep=statistics.median(pw) / st["substeps"] * 1e6))):
        w = statistics.median(ws)
        rows.append({"case": "R1", "tool": tool,
                     "settings": f"dt={a.dt:g} s, t_end={a.t_end:g} s, median of {len(ws)} in one process",
                     "sim_s": a.t_end, "wall_s": w, "wall_min_s": min(ws), "sim_s_per_wall_s": a.t_end / w,
                     "i1_rel_err": None, "ripple_rel_err": None, "peak_rss_MB": C.peak_rss_mb(), **extra})
    rows.append({"case": "R1", "tool": "ratio", "settings": "pwlsim wall / bound wall (medians; minima)",
                 "ratio_median": rows[1]["wall_s"] / rows[0]["wall_s"],
                 "ratio_min": rows[1]["wall_min_s"] / rows[0]["wall_min_s"]})
    text = json.dumps(rows, indent=1)
    print(text)
    if a.json:
        with open(a.json + ".tmp", "w") as f:
            f.write(text + "\n")
        os.replace(a.json + ".tmp", a.json)
    return 0 if agrees else 1


if __name__ == "__main__":
    sys.exit(main())
