"""Benchmark circuits, accuracy metrics and small helpers (shared by the workers).

Circuits
--------
R1   issue 7: 800 V DC, ideal three-phase inverter, PMSM (Table 2) at 4000 rpm,
     star winding, 50 kW operating point (i_d = 0), natural-sampled SPWM at
     20 kHz with the carrier minimum at t = 0, steady-state phase currents as x0.
HB   issue 2: 800 V DC, half bridge with anti-parallel diodes, R-L load
     (1 ohm, 1 mH) with a back-EMF 400 V + 100 V sin(2 pi 50 t) in series,
     complementary PWM at 20 kHz, duty 0.55 (load current 40 A DC + ~95 A at
     50 Hz: it changes sign, so transistors and diodes both conduct).

Metrics
-------
Fundamental amplitude |c1| and ripple RMS (current minus its mean and its
fundamental) over a whole number of fundamental periods ending at t_end, by
the trapezoidal rule on the samples (linearly interpolated to the window
ends). See :func:`window_metrics`.
"""

from __future__ import annotations

import math
import os
import resource
import time

import numpy as np

# ----------------------------------------------------------------- R1
N_RPM = 4000.0
P_KW = 50e3
U_DC = 800.0
F_C = 20e3


def r1_operating_point():
    """(motor, omega_e, i_q, m, delta) of the R1 operating point."""
    from pwlsim.machines import PMSMParams

    mot = PMSMParams()
    we = mot.p * N_RPM * 2 * np.pi / 60
    iq = 2 * P_KW / (3 * we * mot.psi_m)
    vd = -we * mot.L_q * iq
    vq = mot.R_s * iq + we * mot.psi_m
    m = float(np.hypot(vd, vq) / (U_DC / 2))
    delta = float(np.arctan2(vq, vd))
    return mot, we, iq, m, delta


def r1_circuit(r_on=0.0, extra=None, sampling="natural", t_c0=0.0):
    """R1 circuit, controls, probes and x0.

    Parameters
    ----------
    r_on : float
        R_on = R_D of every transistor and diode [ohm] (0: ideal, the R1 of issue 7;
        > 0 for the ngspice match, where a switch cannot be 0 ohm).
    extra : None, "cdc" or "cdc+lc"
        Cost-growth variants: "cdc" adds a source resistance 10 mohm and a
        DC-link capacitor 500 uF (3 states); "cdc+lc" also an LC filter
        (50 uH per phase, 10 uF + 0.2 ohm ESR per phase to the DC- rail) between
        inverter and motor (9 states).
    sampling, t_c0 : passed to SPWM3 (the motulator comparison uses regular
        asymmetric sampling with the carrier maximum at t = 0).
    """
    from pwlsim.circuit import Capacitor, Circuit, Inductor, Resistor, ThreePhaseInverter, VoltageSource
    from pwlsim.control import SPWM3
    from pwlsim.machines import PMSM

    mot, we, iq, m, delta = r1_operating_point()
    c = Circuit("r1" if extra is None else f"r1-{extra}")
    kw = dict(R_on=r_on, R_D=r_on)
    if extra is None:
        c.add(VoltageSource("Vdc", "p", "0", value=U_DC))
    else:
        c.add(VoltageSource("Vdc", "s", "0", value=U_DC))
        c.add(Resistor("Rs", "s", "p", R=0.01))
        c.add(Capacitor("Cdc", "p", "0", C=500e-6))
    if extra == "cdc+lc":
        c.add(ThreePhaseInverter("inv", "p", "0", "ia", "ib", "ic", **kw))
        for ph in "abc":
            c.add(Inductor(f"Lf{ph}", f"i{ph}", ph, L=50e-6))
            c.add(Capacitor(f"Cf{ph}", ph, "0", C=10e-6, R_esr=0.2))
    else:
        c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c", **kw))
    M = PMSM("M", ("a", "b", "c"), mot, N_RPM)
    c.add(M)
    i_abc = M.steady_phase_currents(0.0, iq, 0.0)
    net = c.compile()
    names = net.state_names()
    init = {"V(Cdc)": U_DC}
    for k, ph in enumerate("abc"):
        init[f"I(M.L{ph})"] = init[f"I(Lf{ph})"] = i_abc[k]
        init[f"V(Cf{ph})"] = U_DC / 2
    x0 = np.array([init[nm] for nm in names], float)
    ctl = [SPWM3("inv", F_C, m, we / (2 * np.pi), theta0=delta, sampling=sampling, t_c0=t_c0)]
    probes = ["I(M.La)", "I(M.Lb)", "I(M.Lc)"]
    return c, ctl, probes, x0, we / (2 * np.pi)


# ----------------------------------------------------------------- HB
HB_F1 = 50.0


def hb_circuit(r_on=0.0):
    """Half bridge with anti-parallel diodes and an R-L-EMF load (see module docstring)."""
    from pwlsim.circuit import Circuit, HalfBridge, Inductor, Resistor, VoltageSource
    from pwlsim.control import PWM

    c = Circuit("hb")
    c.add(VoltageSource("Vdc", "p", "0", value=U_DC))
    c.add(HalfBridge("hb", "p", "0", "o", R_on=r_on, R_D=r_on))
    c.add(Resistor("R", "o", "m1", R=1.0))
    c.add(Inductor("L", "m1", "m2", L=1e-3))
    c.add(VoltageSource("E", "m2", "0", value=400.0, waveform="sine", amplitude=100.0, frequency=HB_F1))
    ctl = [PWM("hb.hi", F_C, 0.55, gate_comp="hb.lo")]
    return c, ctl, ["I(L)"], None, HB_F1


def build(case, **kw):
    if case == "HB":
        return hb_circuit(**kw)
    return r1_circuit(**kw)


# ----------------------------------------------------------------- metrics
def whole_period_window(t_end, f1, span):
    """(t_a, t_b, K): the largest whole number K of periods 1/f1 inside the last ``span``."""
    T1 = 1.0 / f1
    K = int(math.floor(span / T1 + 1e-9))
    return t_end - K * T1, t_end, K


def _clip(t, y, ta, tb):
    """Samples inside [ta, tb] with linearly interpolated end points added."""
    eps = 1e-12 * max(1.0, abs(tb))
    i0 = int(np.searchsorted(t, ta - eps))
    i1 = int(np.searchsorted(t, tb + eps, side="right"))
    tt, yy = t[i0:i1], y[i0:i1]
    if len(tt) == 0 or tt[0] > ta + eps:
        if i0 == 0:
            raise ValueError("window starts before the first sample")
        ya = y[i0 - 1] + (y[i0] - y[i0 - 1]) * (ta - t[i0 - 1]) / (t[i0] - t[i0 - 1])
        tt, yy = np.r_[ta, tt], np.r_[ya, yy]
    if tt[-1] < tb - eps:
        if i1 >= len(t):
            raise ValueError("window ends after the last sample")
        yb = y[i1 - 1] + (y[i1] - y[i1 - 1]) * (tb - t[i1 - 1]) / (t[i1] - t[i1 - 1])
        tt, yy = np.r_[tt, tb], np.r_[yy, yb]
    return tt, yy


def window_metrics(t, y, ta, tb, f1):
    """Fundamental amplitude [A] and ripple RMS [A] over [ta, tb] (whole periods).

    c1 = 2/T_w int y e^{-j w t} dt, a0 = 1/T_w int y dt,
    ripple = sqrt(1/T_w int (y - a0 - Re(c1 e^{j w t}))^2 dt), trapezoidal rule on
    the samples (plus linearly interpolated window ends).
    """
    tt, yy = _clip(np.asarray(t, float), np.asarray(y, float), ta, tb)
    Tw = tb - ta
    w = 2 * np.pi * f1
    e = np.exp(-1j * w * tt)
    c1 = 2.0 / Tw * np.trapezoid(yy * e, tt)
    a0 = np.trapezoid(yy, tt) / Tw
    r = yy - a0 - (c1 * np.conj(e)).real
    rip = math.sqrt(np.trapezoid(r * r, tt) / Tw)
    return float(abs(c1)), rip


def rel(a, b):
    return abs(a - b) / abs(b)


#: The timed runs of a benchmark row: at least this many, after one warm-up run ...
MIN_REPEATS = 3
#: ... and repeated until they add up to at least this much wall time [s].
MIN_TIMED_S = 1.0


def timed_repeats(run, min_repeats=MIN_REPEATS, min_total_s=MIN_TIMED_S, inner_wall=False):
    """Call ``run()`` until it has run ``min_repeats`` times and ``min_total_s`` has passed.

    The protocol of timeit's autorange, for runs of a few milliseconds: session 18
    found a 0.1 s R1 run (about 7 ms) taking 8-33 ms in the first dozen runs after a
    process's warm-up and then settling (the host's clock ramping and the caches
    filling), so a median of three was a median of the transient. With the time
    budget the median is the steady state; runs longer than ``min_total_s / min_repeats``
    are timed ``min_repeats`` times, as before.

    Parameters
    ----------
    run : callable
        Called with no arguments; returns whatever the caller keeps, or, with
        ``inner_wall``, a pair ``(wall_s, output)``.
    min_repeats : int
        Fewest timed calls.
    min_total_s : float
        Least total wall time of the timed calls [s]: of the walls returned, so the
        rule and the reported walls are the same numbers.
    inner_wall : bool
        ``run`` times itself (say, ``simulate()`` alone, without building the circuit
        around it) and returns ``(wall_s, output)``; those walls are the ones returned
        and summed. Otherwise each call is timed whole.

    Returns
    -------
    walls : list of float
        Wall time of each call [s], in order.
    last
        What the last call returned (only the last is kept, so a long row's results
        do not pile up in its peak RSS).
    """
    if min_repeats < 1:
        raise ValueError(f"min_repeats must be >= 1, got {min_repeats}")
    walls, last = [], None
    while len(walls) < min_repeats or sum(walls) < min_total_s:
        if inner_wall:
            w, last = run()
        else:
            t0 = time.perf_counter()
            last = run()
            w = time.perf_counter() - t0
        if not w > 0.0:
            raise ValueError(f"a timed run reported a wall of {w!r} s; walls must be > 0")
        walls.append(w)
    return walls, last


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def nproc():
    return os.cpu_count()


def float_environment():
    """What decides the last bits of a floating-point result on this host.

    numba compiles for the host CPU (``llvm_host_cpu``), and the OpenBLAS in
    numpy's and scipy's wheels picks its kernels at run time by CPU
    (``openblas_core``; eigendecompositions and solves of the configuration
    matrices go through it). Two hosts that differ here can give results that
    differ in the last bits, and over a whole cycle of switching decisions by
    more: session 13 found session 11's code giving session 12's R4 numbers on
    session 12's host (znver4, SkylakeX kernels), not session 11's numbers.
    Compare results bit for bit only between rows with the same values here.
    """
    env = {"llvm_host_cpu": None, "openblas_core": None}
    try:
        import llvmlite.binding as ll

        env["llvm_host_cpu"] = ll.get_host_cpu_name()
    except Exception:  # (not a benchmark failure)
        pass
    try:
        import ctypes
        import glob

        d = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
        for path in sorted(glob.glob(os.path.join(d, "*openblas*"))):
            lib = ctypes.CDLL(path)
            for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename64_",
                         "openblas_get_corename"):
                f = getattr(lib, name, None)
                if f is not None:
                    f.restype = ctypes.c_char_p
                    env["openblas_core"] = f().decode()
                    break
            if env["openblas_core"]:
                break
    except Exception:
        pass
    return env
