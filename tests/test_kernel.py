"""Kernel: switched converters against textbook formulas, event location, energy audit,
determinism, buffering, and the same run without JIT.

Textbook references (ideal devices, small output ripple, steady state):
Erickson & Maksimovic, *Fundamentals of Power Electronics*, 2nd ed., ch. 2 (CCM:
volt-second balance) and ch. 5 (DCM buck: M = 2 / (1 + sqrt(1 + 4K/D^2)),
K = 2L/(R T_s)).
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import boost, buck, half_bridge_rl, max_rel_err, mean_over, period_window
from pwlsim import ParameterError, PwlsimError, SimulationError, simulate
from pwlsim.circuit import (
    Capacitor,
    CurrentSource,
    Circuit,
    Diode,
    Inductor,
    Resistor,
    Switch,
    ThreePhaseInverter,
    Transistor,
    VoltageSource,
)
from pwlsim.control import PWM, SPWM3, GateSchedule

EV_T, EV_DEV, EV_KIND, EV_IB, EV_IA = 0, 1, 2, 3, 4


def _edges(r, dev, kind):
    e = r.events_of(dev)
    return e[e[:, EV_KIND] == kind]


# ------------------------------------------------------------ textbook converters
def test_buck_ccm_textbook():
    # Vin = 48 V, D = 0.5, f = 20 kHz, L = 100 uH, C = 1 mF, R = 5 ohm:
    #   V_out = D Vin = 24 V; I = 4.8 A > dI/2 = 3 A (CCM);
    #   dI = (Vin - V_out) D T / L = 6 A;  output ripple dI T/(8C) = 37 mV (0.16 %),
    #   so the constant-output assumption holds to ~0.1 %.
    # Settling: the LC filter decays with 2RC = 10 ms; after 150 ms the transient is
    # e^-15 ~ 3e-7 of the step. Measured over the last 40 whole periods.
    Vin, D, f, L = 48.0, 0.5, 20e3, 100e-6
    T = 1 / f
    r = simulate(buck(Vin=Vin, L=L, C=1e-3, R=5.0), t_end=0.15, dt=1e-6, controls=[PWM("g", f, D)],
                 probes=["V(out)", "I(L1)"])
    win = period_window(r.t, 0.15 - 40 * T, T, 40)
    v_out = mean_over(r.t, r["V(out)"], win)
    assert v_out == pytest.approx(D * Vin, rel=5e-3)
    # ripple from the event record: inductor current at the switch's turn-off (peak,
    # current before) and turn-on (valley, current after), exact switching instants
    off = _edges(r, "S1.T", 2)
    on = _edges(r, "S1.T", 1)
    late = 0.15 - 40 * T - 1e-12
    i_pk = off[off[:, EV_T] > late, EV_IB]
    i_vl = on[on[:, EV_T] > late, EV_IA]
    dI = np.mean(i_pk) - np.mean(i_vl)
    assert dI == pytest.approx((Vin - D * Vin) * D * T / L, rel=5e-3)
    assert np.mean(r["I(L1)"][win]) == pytest.approx(D * Vin / 5.0, rel=5e-3)
    assert abs(r.energy["relative_residual"]) <= 1e-6


def test_buck_dcm_textbook():
    # Vin = 48 V, D = 0.25, f = 20 kHz, L = 20 uH, R = 20 ohm, C = 2 mF:
    #   K = 2L/(R T) = 0.04 < K_crit = 1 - D = 0.75 -> DCM;
    #   M = 2/(1 + sqrt(1 + 4K/D^2)) = 0.69281 -> V_out = 33.255 V;
    #   peak current (Vin - V_out) D T / L = 9.22 A, valley 0.
    # Output ripple < I_pk * (D + D2) T / (8C) ~ 9 mV (0.03 %): constant-output
    # assumption holds. Settling time constant ~ R C = 40 ms; run 0.3 s.
    Vin, D, f, L, R = 48.0, 0.25, 20e3, 20e-6, 20.0
    T = 1 / f
    K = 2 * L / (R * T)
    M = 2 / (1 + math.sqrt(1 + 4 * K / D**2))
    r = simulate(buck(Vin=Vin, L=L, C=2e-3, R=R), t_end=0.3, dt=2e-6, controls=[PWM("g", f, D)],
                 probes=["V(out)", "I(L1)"])
    win = period_window(r.t, 0.3 - 40 * T, T, 40)
    v_out = mean_over(r.t, r["V(out)"], win)
    assert v_out == pytest.approx(M * Vin, rel=5e-3)
    off = _edges(r, "S1.T", 2)
    i_pk = off[off[:, EV_T] > 0.3 - 40 * T, EV_IB]
    assert np.mean(i_pk) == pytest.approx((Vin - M * Vin) * D * T / L, rel=5e-3)
    # DCM: the current returns to zero every period, and the diode turns off then
    d_off = _edges(r, "D1", 2)
    assert len(d_off) >= 0.3 / T - 2
    assert np.all(np.abs(d_off[:, EV_IA]) <= 1e-9)
    assert np.min(r["I(L1)"][win]) >= -1e-9
    assert abs(r.energy["relative_residual"]) <= 1e-6


def test_boost_ccm_textbook():
    # Vin = 24 V, D = 0.5, f = 20 kHz, L = 200 uH, C = 1 mF, R = 20 ohm:
    #   V_out = Vin/(1 - D) = 48 V; I_L = V_out/(R (1 - D)) = 4.8 A;
    #   dI = Vin D T / L = 3 A < 2 I_L (CCM); output ripple I_out D T / C = 60 mV
    #   (0.13 %). Settling ~ 2RC = 40 ms; run 0.4 s, measure the last 40 periods.
    Vin, D, f, L, R = 24.0, 0.5, 20e3, 200e-6, 20.0
    T = 1 / f
    r = simulate(boost(Vin=Vin, L=L, C=1e-3, R=R), t_end=0.4, dt=2e-6, controls=[PWM("g", f, D)],
                 probes=["V(out)", "I(L1)"])
    win = period_window(r.t, 0.4 - 40 * T, T, 40)
    assert mean_over(r.t, r["V(out)"], win) == pytest.approx(Vin / (1 - D), rel=5e-3)
    assert mean_over(r.t, r["I(L1)"], win) == pytest.approx(Vin / (1 - D) / (R * (1 - D)), rel=5e-3)
    off, on = _edges(r, "S1.T", 2), _edges(r, "S1.T", 1)
    late = 0.4 - 40 * T - 1e-12
    dI = np.mean(off[off[:, EV_T] > late, EV_IB]) - np.mean(on[on[:, EV_T] > late, EV_IA])
    assert dI == pytest.approx(Vin * D * T / L, rel=5e-3)
    assert abs(r.energy["relative_residual"]) <= 1e-6


# ------------------------------------------------------------ event location
def test_gate_edge_inside_a_step_equals_edge_on_the_grid():
    # The same gate schedule run with dt = 1 us (edges at quarter/three-quarter
    # steps) and dt = 0.25 us (every edge is a grid point): identical waveforms at
    # the common grid points. Buck with losses so that the diode also switches.
    edges = []
    for k in range(40):
        t0 = k * 50e-6
        edges += [(t0 + 0.25e-6, "g", 1), (t0 + 20.75e-6, "g", 0)]
    ctl = [GateSchedule(tuple(edges))]
    c = buck(Vin=48.0, L=100e-6, C=100e-6, R=5.0, R_L=0.05)
    a = simulate(c, t_end=2e-3, dt=1e-6, controls=ctl, probes=["V(out)", "I(L1)"])
    b = simulate(c, t_end=2e-3, dt=0.25e-6, controls=ctl, probes=["V(out)", "I(L1)"])
    assert np.allclose(a.t, b.t[::4], rtol=0, atol=1e-15)
    for p in ("V(out)", "I(L1)"):
        assert max_rel_err(a[p], b[p][::4]) <= 1e-6
    np.testing.assert_allclose(a.final_state, b.final_state, rtol=1e-9)
    # the events are at the commanded instants in both runs
    sa = _edges(a, "S1.T", 2)[:, EV_T]
    np.testing.assert_allclose(sa, [e[0] for e in edges if e[2] == 0], rtol=0, atol=1e-15)


def test_dcm_diode_turn_off_instant_is_exact():
    # Buck into a constant voltage Vo (battery), inductor with series R: exponential
    # segments, so linear interpolation would be wrong. Each period starts at i = 0:
    #   on  (0 < t < DT):  i = (Vin - Vo)/R (1 - e^{-t/tau}),  tau = L/R  -> i1 at DT
    #   off (diode):        L di/dt = -Vo - R i  ->  i(s) = (i1 + Vo/R) e^{-s/tau} - Vo/R
    #   zero at s* = tau ln(1 + R i1 / Vo): diode turn-off at kT + DT + s*.
    Vin, Vo, L, R, f, D = 48.0, 20.0, 50e-6, 0.3, 20e3, 0.3
    T, tau = 1 / f, L / R
    c = Circuit("dcm").add(VoltageSource("Vin", "in", "0", value=Vin))
    c.add(Transistor("S1", "in", "sw", gate="g", antiparallel=False)).add(Diode("D1", "0", "sw"))
    c.add(Inductor("L1", "sw", "out", L=L, R=R)).add(VoltageSource("Vo", "out", "0", value=Vo))
    dt = 0.7e-6  # does not divide T: the instants fall at varied positions in the step
    r = simulate(c, t_end=20 * T, dt=dt, controls=[PWM("g", f, D)], probes=["I(L1)"])
    i1 = (Vin - Vo) / R * (1 - math.exp(-D * T / tau))
    s_star = tau * math.log(1 + R * i1 / Vo)
    off = _edges(r, "D1", 2)[:, EV_T]
    ref = np.arange(len(off)) * T + D * T + s_star
    assert len(off) == 20
    frac = (ref % dt) / dt
    assert np.all((frac > 0.01) & (frac < 0.99))  # really inside steps
    assert np.max(np.abs(off - ref)) <= 1e-3 * dt
    # the diode turns on where the switch turns off, carrying i1
    d_on = _edges(r, "D1", 1)
    np.testing.assert_allclose(d_on[:, EV_IA], i1, rtol=1e-9)


@pytest.mark.parametrize("dt", [0.7e-6, 1.3e-6, 3.1e-6])
def test_step_not_dividing_the_period_gives_the_same_average(dt):
    # Buck CCM run for a whole number of periods with dt = 1 us (50 steps per period)
    # and with steps that do not divide the period. Averages over the whole run
    # come from the cumulative integrals at t_end (a whole number of periods):
    # output power R int i_RL^2 dt / t_end, diode mean current, and the final state.
    # A solver that switched only at grid points would be off by ~dt/T = 1.4-6 %.
    f, n_per = 20e3, 60
    t_end = n_per / f
    c = buck(Vin=48.0, L=100e-6, C=220e-6, R=5.0, R_L=0.02)
    ref = simulate(c, t_end=t_end, dt=1e-6, controls=[PWM("g", f, 0.37)], probes=["V(out)"])
    run = simulate(c, t_end=t_end, dt=dt, controls=[PWM("g", f, 0.37)], probes=["V(out)"])
    assert run.t[-1] == pytest.approx(t_end, rel=1e-12)
    for name in ("int_i2(RL)", "int_i(D1)", "int_i(S1.T)"):
        assert run.integral(name)[-1] == pytest.approx(ref.integral(name)[-1], rel=1e-6), name
    np.testing.assert_allclose(run.final_state, ref.final_state, rtol=1e-6)


def test_interrupted_inductor_current_names_time_and_inductor():
    # A switch in series with an inductor opens at 503 us with the current flowing
    # and nothing to free-wheel it.
    c = Circuit("cut").add(VoltageSource("V1", "a", "0", value=10.0)).add(Switch("S1", "a", "b", gate="g"))
    c.add(Inductor("Lchoke", "b", "c", L=1e-3)).add(Resistor("R1", "c", "0", R=1.0))
    ctl = [GateSchedule(((0.0, "g", 1), (503e-6, "g", 0)))]
    with pytest.raises(SimulationError) as exc:
        simulate(c, t_end=1e-3, dt=1e-5, controls=ctl)
    msg = str(exc.value)
    assert "Lchoke" in msg and "t = 0.000503 s" in msg and "free-wheeling" in msg


@pytest.mark.parametrize("between_capacitors", [False, True])
def test_ideal_switch_onto_a_capacitor_is_a_short_circuit(between_capacitors):
    # An ideal (R_on = 0) transistor closing a loop of voltage branches -- source and
    # capacitor, or two capacitors -- would need an impulsive current. Regression: it
    # was reported as "diode chatter" (the kernel turned the transistor off to break
    # the loop, and it wanted to conduct again); it must name the loop.
    c = Circuit("sc").add(VoltageSource("V0", "n0", "0", value=10.0))
    if between_capacitors:
        c.add(Resistor("R0", "n0", "n1", R=1.0)).add(Capacitor("Cin", "n1", "0", C=1e-7))
    else:
        c.add(Resistor("R0", "n0", "0", R=1.0))
    c.add(Transistor("T1", "n1" if between_capacitors else "n0", "n2", gate="g"))
    c.add(Capacitor("Cout", "n2", "0", C=1e-7)).add(Resistor("Rload", "n2", "0", R=1.0))
    with pytest.raises(SimulationError, match="short circuit") as exc:
        simulate(c, t_end=1e-5, dt=5e-7, controls=[PWM("g", 1e3, 1.0)])
    msg = str(exc.value)
    assert "T1.T" in msg and "Cout" in msg and ("Cin" in msg if between_capacitors else "V0" in msg)


def test_free_wheeling_diode_takes_the_interrupted_current():
    # Same circuit with a free-wheeling diode: after the switch opens the current
    # decays as i(t) = i0 e^{-(t - t_off) R / L} through the diode.
    L, R = 1e-3, 1.0
    c = Circuit("fw").add(VoltageSource("V1", "a", "0", value=10.0)).add(Switch("S1", "a", "b", gate="g"))
    c.add(Diode("D1", "0", "b")).add(Inductor("L1", "b", "c", L=L)).add(Resistor("R1", "c", "0", R=R))
    t_off = 503e-6
    r = simulate(c, t_end=2e-3, dt=1e-5, controls=[GateSchedule(((0.0, "g", 1), (t_off, "g", 0)))],
                 probes=["I(L1)", "I(D1)"])
    tau = L / R
    i = np.where(r.t <= t_off, 10 / R * (1 - np.exp(-r.t / tau)),
                 10 / R * (1 - math.exp(-t_off / tau)) * np.exp(-(r.t - t_off) / tau))
    assert max_rel_err(r["I(L1)"], i) <= 1e-9
    assert np.allclose(r["I(D1)"][r.t > t_off], i[r.t > t_off], rtol=1e-9)


# ------------------------------------------------------------ energy audit
def _three_phase_star():
    c = Circuit("3ph").add(VoltageSource("Vdc", "p", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c", V_ce0=0.8, R_on=5e-3, V_f=1.0, R_D=4e-3))
    for ph in "abc":
        c.add(Resistor("R" + ph, ph, ph + "m", R=2.0)).add(Inductor("L" + ph, ph + "m", "n", L=2e-3, R=0.05))
    return c


@pytest.mark.parametrize(
    "case",
    ["buck", "boost", "half_bridge_with_device_drops", "three_phase_star"],
)
def test_energy_audit(case):
    # source energy = dissipated (R, R_on, V_f) + change in stored energy
    if case == "buck":
        r = simulate(buck(R_L=0.02), t_end=5e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.4)])
    elif case == "boost":
        r = simulate(boost(), t_end=5e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.6)])
    elif case == "half_bridge_with_device_drops":
        dev = dict(V_ce0=1.1, R_on=8e-3, V_f=0.9, R_D=6e-3)
        r = simulate(half_bridge_rl(emf=(150.0, 50.0, 0.3), device=dev), t_end=20e-3, dt=1e-6,
                     controls=[PWM("gh", 10e3, 0.6, gate_comp="gl", dead_time=1e-6)])
        assert r.stats["events"] > 400
    else:
        r = simulate(_three_phase_star(), t_end=20e-3, dt=1e-6, controls=[SPWM3("inv", 10e3, 0.8, 50.0)],
                     probes=["I(La)", "I(Lb)", "I(Lc)"])
        assert r.stats["constrained_configurations"] > 0
        assert np.max(np.abs(r["I(La)"] + r["I(Lb)"] + r["I(Lc)"])) <= 1e-9
    e = r.energy
    assert e["source_J"] > 0 and e["dissipated_J"] > 0
    assert abs(e["relative_residual"]) <= 1e-6


def test_spwm3_fundamental_of_star_load():
    # Natural-sampled SPWM: the phase-to-neutral fundamental is m Vdc/2 (the carrier
    # harmonics lie around f_c, far above f_e). Ideal devices, RL star load:
    # I_1 = (m Vdc/2) / (R + j w L). One whole 50 Hz period after two periods of
    # settling (tau = L/R = 1 ms); Fourier coefficient by the trapezoidal rule on the
    # 1 us grid. Tolerance 1e-3 (the carrier-harmonic leakage into the fundamental
    # bin for 200 carrier periods per fundamental period is far below that).
    c = Circuit("3ph").add(VoltageSource("Vdc", "p", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for ph in "abc":
        c.add(Resistor("R" + ph, ph, ph + "m", R=2.0)).add(Inductor("L" + ph, ph + "m", "n", L=2e-3))
    m, fe, theta0 = 0.8, 50.0, 0.4
    # t_c0 not a multiple of the carrier period: half periods before t = 0 are in use
    r = simulate(c, t_end=60e-3, dt=1e-6, controls=[SPWM3("inv", 10e3, m, fe, theta0=theta0, t_c0=13e-6)],
                 probes=["I(La)", "I(Lb)"])
    w = 2 * math.pi * fe
    win = period_window(r.t, 40e-3, 1 / fe, 1)
    t = r.t[win]
    ref = m * 200.0 / (2.0 + 1j * w * 2e-3) * np.exp(1j * theta0)
    for k, p in enumerate(("I(La)", "I(Lb)")):
        I1 = 2 * fe * np.trapezoid(r[p][win] * np.exp(-1j * w * t), t)
        assert abs(I1 - ref * np.exp(-1j * k * 2 * math.pi / 3)) <= 1e-3 * abs(ref), p


def test_spwm3_initial_gates_with_carrier_phase():
    # Regression: with t_c0 = 13 us the half periods [-87, -37] us and [-37, 13] us
    # lie before t = 0 and their crossings are negative times, which were taken for
    # "no crossing". At t = 0 the carrier (falling from +1 at -37 us) is
    # 1 - 2*37/50 = -0.48; references 0.8 cos(0.2 - k 2pi/3) = 0.784, -0.254, -0.534:
    # legs a and b must be high and c low from t = 0.
    c = Circuit("3ph").add(VoltageSource("Vdc", "p", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for ph in "abc":
        c.add(Resistor("R" + ph, ph, ph + "m", R=2.0)).add(Inductor("L" + ph, ph + "m", "n", L=2e-3))
    r = simulate(c, t_end=1e-6, dt=1e-6, controls=[SPWM3("inv", 10e3, 0.8, 50.0, theta0=0.2, t_c0=13e-6)],
                 probes=["V(a)", "V(b)", "V(c)"])
    on0 = {r.device_names[int(e[EV_DEV])] for e in r.events if e[EV_T] == 0.0 and e[EV_KIND] == 1}
    assert on0 == {"inv.a.hi.T", "inv.b.hi.T", "inv.c.lo.T"}
    assert r["V(a)"][-1] == pytest.approx(400.0) and r["V(c)"][-1] == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------ buffering, decimation
def test_small_buffers_and_decimation_do_not_change_results(tmp_path):
    c = buck(R_L=0.01)
    kw = dict(t_end=3e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.45)], probes=["V(out)", "I(L1)"])
    a = simulate(c, **kw)
    assert len(a.events) > 64
    b = simulate(c, settings={"buffer": 16}, **kw)  # in memory: the event store grows, windows of 16 rows
    f = simulate(c, settings={"buffer": 16}, out=tmp_path / "r.h5", **kw)  # streamed: flushed every 16 rows
    for r in (b, f):
        for name in ("t", "signals", "integrals", "events", "event_config", "final_state"):
            assert np.array_equal(getattr(a, name), getattr(r, name)), name
        assert r.stats["samples"] == a.stats["samples"] == len(a.t)
    # every sub-step recorded: the number of rows is not known in advance, so the
    # record buffer grows too (in memory) or is flushed (streamed)
    sub = simulate(c, settings={"record_substeps": True}, **kw)
    assert len(sub.t) > 3001
    for extra in ({}, {"out": tmp_path / "s.h5"}):
        r = simulate(c, settings={"record_substeps": True, "buffer": 16}, **extra, **kw)
        for name in ("t", "signals", "integrals", "events", "event_config", "final_state"):
            assert np.array_equal(getattr(sub, name), getattr(r, name)), name
        assert r.stats["samples"] == len(sub.t)
    # the record store grows while an event sink takes the events (R4's path, in memory)
    got, cfg = [], []
    r = simulate(c, settings={"record_substeps": True, "buffer": 16}, **kw,
                 event_sink=lambda ev, m: (got.append(ev.copy()), cfg.append(m.copy())))
    for name in ("t", "signals", "integrals", "final_state"):
        assert np.array_equal(getattr(sub, name), getattr(r, name)), name
    assert r.stats["samples"] == len(sub.t) and len(r.events) == 0 and len(got) > 2
    assert np.array_equal(np.concatenate(got), sub.events) and np.array_equal(np.concatenate(cfg), sub.event_config)
    d = simulate(c, decimation=7, **kw)
    assert np.array_equal(d.t[:-1], a.t[::7][: len(d.t) - 1])
    assert d.t[-1] == a.t[-1]  # the end point is always recorded
    assert np.array_equal(d.signals[:-1], a.signals[::7][: len(d.t) - 1])
    assert np.array_equal(d.events, a.events)


# ------------------------------------------------------------ determinism (hypothesis)
def _r_small(hi):
    # 0 (ideal) or a physical value: subnormal resistances (hypothesis likes 5e-288)
    # make the network numerically singular, which is reported as such -- not the
    # property under test here
    return st.one_of(st.just(0.0), st.floats(1e-4, hi))


@st.composite
def small_circuits(draw):
    """Random valid ladder circuits: a source, 1-3 stages of (series element, shunt
    element), a load resistor; switches driven by PWM with random frequency/duty."""
    c = Circuit("rand")
    sine = draw(st.booleans())
    V = draw(st.floats(1.0, 400.0))
    c.add(VoltageSource("V0", "n0", "0", value=V, waveform="sine" if sine else "dc",
                        amplitude=draw(st.floats(0.0, 100.0)) if sine else 0.0,
                        frequency=draw(st.floats(10.0, 2e3)) if sine else 0.0))
    controls = []
    n = draw(st.integers(1, 3))
    for k in range(n):
        a, b = f"n{k}", f"n{k + 1}"
        ser = draw(st.sampled_from(["R", "L", "T", "SW"]))
        if ser == "R":
            c.add(Resistor(f"Rs{k}", a, b, R=draw(st.floats(0.1, 100.0))))
        elif ser == "L":
            c.add(Inductor(f"Ls{k}", a, b, L=draw(st.floats(1e-5, 1e-2)), R=draw(_r_small(1.0))))
        else:
            g = f"g{k}"
            if ser == "T":
                c.add(Transistor(f"T{k}", a, b, gate=g, V_ce0=draw(_r_small(2.0)), R_on=draw(_r_small(0.1))))
            else:
                c.add(Switch(f"S{k}", a, b, gate=g, R_on=draw(_r_small(0.1))))
            controls.append(PWM(g, draw(st.floats(1e3, 5e4)), draw(st.floats(0.0, 1.0))))
        sh = draw(st.sampled_from(["R", "C", "D", "RD"]))
        if sh == "R":
            c.add(Resistor(f"Rp{k}", b, "0", R=draw(st.floats(0.1, 100.0))))
        elif sh == "C":
            c.add(Capacitor(f"Cp{k}", b, "0", C=draw(st.floats(1e-7, 1e-3)), R_esr=draw(_r_small(0.5))))
        elif sh == "D":
            c.add(Diode(f"Dp{k}", "0", b, V_f=draw(_r_small(1.0)), R_on=draw(_r_small(0.1))))
        else:
            c.add(Resistor(f"Rp{k}", b, "0", R=draw(st.floats(0.1, 100.0))))
            c.add(Diode(f"Dp{k}", "0", b))
    c.add(Resistor("Rload", f"n{n}", "0", R=draw(st.floats(0.5, 100.0))))
    dt = draw(st.sampled_from([0.5e-6, 1e-6, 2.3e-6]))
    return c, controls, dt


def _run(c, controls, dt):
    try:
        r = simulate(c, t_end=300 * dt, dt=dt, controls=controls)
    except PwlsimError as exc:  # e.g. an inductor current interrupted: must be reproducible too
        return ("error", type(exc).__name__, str(exc))
    return ("ok", r.t.tobytes(), r.signals.tobytes(), r.integrals.tobytes(), r.events.tobytes(),
            r.event_config.tobytes(), r.final_state.tobytes())


@pytest.mark.filterwarnings("ignore::pwlsim.AccuracyWarning")  # (random time constants below the step)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_circuits())
def test_random_circuits_are_bit_identical_when_run_twice(spec):
    c, controls, dt = spec
    first = _run(c, controls, dt)
    second = _run(c, controls, dt)
    assert first == second
    if first[0] == "error":
        assert first[1] == "SimulationError"  # valid input never fails with anything else


# ------------------------------------------------------------ without JIT
_NOJIT_SCRIPT = r"""
import json, sys
import numpy as np
from pwlsim import simulate
from pwlsim.circuit import Circuit, VoltageSource, Transistor, Diode, Inductor, Capacitor, Resistor
from pwlsim.control import PWM
c = Circuit("tiny").add(VoltageSource("Vin", "in", "0", value=48.0))
c.add(Transistor("S1", "in", "sw", gate="g", antiparallel=False)).add(Diode("D1", "0", "sw", V_f=0.7, R_on=0.01))
c.add(Inductor("L1", "sw", "out", L=20e-6, R=0.05)).add(Capacitor("C1", "out", "0", C=10e-6, R_esr=0.01))
c.add(Resistor("RL", "out", "0", R=20.0))
r = simulate(c, t_end=150e-6, dt=1.3e-6, controls=[PWM("g", 20e3, 0.3)], probes=["V(out)", "I(L1)"])
json.dump({"signals": r.signals.tolist(), "events": r.events.tolist(), "integrals": r.integrals.tolist(),
           "stats": {k: v for k, v in r.stats.items() if k != "wall_time_s"}}, sys.stdout)
"""


def test_kernel_without_jit_matches_jit():
    # pvlib's habit: run the kernels also as plain Python (NUMBA_DISABLE_JIT=1). The
    # tiny DCM buck exercises diodes with V_f/R_on, root finding and cutsets.
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", _NOJIT_SCRIPT], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    nojit = json.loads(out.stdout)
    jit = json.loads(subprocess.run([sys.executable, "-c", _NOJIT_SCRIPT], capture_output=True, text=True,
                                    timeout=120, env={k: v for k, v in os.environ.items()
                                                      if k != "NUMBA_DISABLE_JIT"}).stdout)
    assert nojit["stats"] == jit["stats"]
    assert nojit["stats"]["located_crossings"] > 0
    for k in ("signals", "events", "integrals"):
        np.testing.assert_allclose(np.array(nojit[k]), np.array(jit[k]), rtol=1e-12, atol=1e-12, err_msg=k)


# ------------------------------------------------------------ event sink (flat memory)
def test_event_sink_receives_every_event_in_order_and_keeps_none():
    c = buck(R_L=0.01)
    kw = dict(t_end=3e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.45)], probes=["V(out)", "I(L1)"])
    a = simulate(c, **kw)
    got, cfg = [], []
    b = simulate(c, settings={"buffer": 16}, event_sink=lambda ev, m: (got.append(ev.copy()), cfg.append(m.copy())),
                 **kw)
    assert len(got) > 1  # several flushes
    assert np.array_equal(np.concatenate(got), a.events)
    assert np.array_equal(np.concatenate(cfg), a.event_config)
    assert len(b.events) == 0 and np.array_equal(b.signals, a.signals) and np.array_equal(b.integrals, a.integrals)
    with pytest.raises(PwlsimError, match="event_sink"):
        simulate(c, event_sink=3, **kw)


def test_integrals_off_gives_the_same_waveforms_and_says_so():
    c = buck(R_L=0.01)
    kw = dict(t_end=2e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.45)], probes=["V(out)", "I(L1)"])
    a = simulate(c, **kw)
    b = simulate(c, settings={"integrals": False}, **kw)
    assert np.array_equal(a.signals, b.signals) and np.array_equal(a.events, b.events)
    assert b.integrals.shape == (len(b.t), 0) and b.integral_names == []
    assert b.energy["computed"] is False and a.energy["relative_residual"] == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(PwlsimError, match="integrals"):
        simulate(c, settings={"integrals": 1}, **kw)


def test_integrals_off_and_no_probes_stream_to_hdf5(tmp_path):
    from pwlsim import load_result

    c = buck(R_L=0.01)
    for name, kw in (("noint", dict(probes=["V(out)"], settings={"integrals": False})), ("noprobe", dict(probes=[]))):
        path = tmp_path / f"{name}.h5"
        r = simulate(c, t_end=1e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.45)], out=path, **kw)
        back = load_result(path)
        assert np.array_equal(back.t, r.t) and np.array_equal(back.events, r.events)
        assert back.integrals.shape == r.integrals.shape and back.signals.shape == r.signals.shape
        r.save(tmp_path / f"{name}_saved.h5")
        assert not list(tmp_path.glob("*.tmp-*"))


def test_returns_to_python_do_not_change_a_bit():
    """A run is bit-identical whether its configurations are known in advance (a repeated
    run) or built on the way, and whatever the buffer size (flushes): the kernel's running
    phase and rotation state persist across its returns to Python."""
    from pwlsim.machines import PMSM, PMSMParams
    from pwlsim.statespace._compile import clear_build_cache

    M = PMSM("M", ("a", "b", "c"), PMSMParams(), 4000.0)
    c = Circuit("r1").add(VoltageSource("Vdc", "p", "0", value=800.0)).add(
        ThreePhaseInverter("inv", "p", "0", "a", "b", "c")).add(M)
    kw = dict(t_end=4e-3, dt=1.3e-6, controls=[SPWM3("inv", 20e3, 0.87, M.omega_e / (2 * np.pi), theta0=1.79)],
              probes=["I(M.La)", "I(M.Lb)"], x0=M.steady_phase_currents(0.0, 125.0))
    clear_build_cache()
    cold = simulate(c, **kw)
    warm = simulate(c, **kw)
    small = simulate(c, settings={"buffer": 64}, **kw)
    assert cold.stats["configurations_added"] > 10 and warm.stats["configurations_added"] == 0
    for r in (warm, small):
        for f in ("t", "signals", "integrals", "events", "event_config", "final_state"):
            assert np.array_equal(getattr(cold, f), getattr(r, f)), f


@pytest.mark.filterwarnings("ignore::pwlsim.AccuracyWarning")  # (Simpson's loss integrals over 2-5 ms
@pytest.mark.parametrize("dt", [2e-3, 5e-3])                    # sub-steps: 0.1 %; the events are exact)
def test_several_crossings_in_one_step_are_taken_in_order(dt):
    """Three-phase diode bridge with source inductance (commutation overlap): a diode
    turns on (voltage crossing) and its partner turns off (current crossing) within one
    large step. The crossing solver must take the earliest first; the event sequence
    and instants are those of a run at a small step."""
    def bridge():
        c = Circuit("rect")
        for k, ph in enumerate("abc"):
            c.add(VoltageSource(f"V{ph}", f"s{ph}", "n", waveform="sine", amplitude=325.0, frequency=50.0,
                                phase=-2 * np.pi * k / 3))
            c.add(Inductor(f"L{ph}", f"s{ph}", ph, L=2e-3, R=0.05))
            c.add(Diode(f"Dp{ph}", ph, "p")).add(Diode(f"Dn{ph}", "m", ph))
        c.add(Resistor("Rn", "n", "0", R=1e3))
        c.add(Inductor("Ld", "p", "q", L=5e-3, R=0.1)).add(Resistor("R", "q", "m", R=20.0))
        c.add(Resistor("Rm", "m", "0", R=1e3))
        return c

    a = simulate(bridge(), t_end=0.06, dt=2e-6, probes=["I(La)"]).events
    b = simulate(bridge(), t_end=0.06, dt=dt, probes=["I(La)"]).events
    assert len(a) == len(b) > 30
    np.testing.assert_array_equal(a[:, EV_DEV], b[:, EV_DEV])
    np.testing.assert_array_equal(a[:, EV_KIND], b[:, EV_KIND])
    assert np.max(np.abs(a[:, EV_T] - b[:, EV_T])) < 1e-12
    # commutation overlap: some turn-on and turn-off fall less than one step apart
    assert np.min(np.diff(b[:, EV_T])[np.diff(b[:, EV_T]) > 0]) < dt


@settings(max_examples=300)
@given(mask=st.integers(min_value=-(2**63), max_value=2**63 - 1), hs=st.sampled_from([1, 2, 4096, 16384, 2**20]))
def test_python_and_numba_configuration_slots_agree(mask, hs):
    """The Python owner of the configuration table inserts where the kernel looks."""
    from pwlsim.kernel._kernel import config_hash, config_slot

    assert config_slot(mask, hs) == int(config_hash(np.int64(mask), hs))
    # a table of a power of two slots: the mask is the remainder of the mixed mask
    m = int(mask)
    assert 0 <= config_slot(mask, hs) == (m ^ (m >> 12) ^ (m >> 24) ^ (m >> 36) ^ (m >> 48)) % hs < hs


# ------------------------------------------------------------ blocks and the signal bus
def test_a_bus_signal_nothing_writes_is_refused():
    """A misspelt power-reference signal read 0 without a word (the boost then
    regulated to ~0 A)."""
    from pwlsim.control import BoostCurrentControl

    c = Circuit("b").add(VoltageSource("V1", "in", "0", value=100.0)).add(Inductor("Lb", "in", "sw", L=1e-3))
    c.add(Transistor("S1", "sw", "0", gate="g", antiparallel=False)).add(Diode("D1", "sw", "out"))
    c.add(Capacitor("C1", "out", "0", C=1e-3)).add(Resistor("R1", "out", "0", R=10.0))
    ctl = BoostCurrentControl("g", "Lb", "V(in)", 20e3, 1e-3, 200.0, p_ref_signal="sup.P_fc_rf")
    with pytest.raises(ParameterError, match="BoostCurrentControl: bus signal 'sup.P_fc_rf' is written by no block"):
        simulate(c, t_end=1e-4, dt=1e-6, controls=[ctl])
    with pytest.raises(ParameterError, match="either i_ref .* or p_ref_signal"):
        BoostCurrentControl("g", "Lb", "V(in)", 20e3, 1e-3, 200.0, i_ref=5.0, p_ref_signal="sup.P_fc_ref")


def test_pwm_phase_far_before_zero_is_its_phase():
    """t0 = -0.013 s (130 periods before t = 0) queued every period's edges at the
    first instant and overflowed the edge queue; it is the same phase as t0 = 0
    (and -0.0130003 s the same as -0.3 us)."""
    c = buck()
    kw = dict(t_end=5e-4, dt=1e-6, probes=["I(L1)"])
    for far, near in ((-0.013, 0.0), (-0.0130003, -0.3e-6)):
        a = simulate(c, controls=[PWM("g", 1e4, 0.3, t0=far)], **kw)
        b = simulate(c, controls=[PWM("g", 1e4, 0.3, t0=near)], **kw)
        np.testing.assert_allclose(a.events[:, 0], b.events[:, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(a["I(L1)"], b["I(L1)"], rtol=1e-9, atol=1e-9)


def test_values_beyond_the_float_range_are_an_error_not_nan(tmp_path):
    c = Circuit("huge").add(VoltageSource("V1", "a", "0", value=1e200)).add(Resistor("R1", "a", "0", R=1.0))
    with pytest.raises(SimulationError, match="overflowed"):
        simulate(c, t_end=1e-5, dt=1e-6, out=tmp_path / "r.h5")
    assert os.listdir(tmp_path) == []


def test_queue_overflow_names_the_block():
    # no bundled block overflows the 256-edge queue any more (PWM reduces its phase,
    # SPWM3 pushes at most 24 edges per sample), so the message is checked directly
    from pwlsim._simulate import _raise_kernel_error
    from pwlsim.kernel import _kernel as K

    class _SS:  # the state-space model's one method used before the message
        def describe(self, mask):
            return "-"

    fst, ist = np.zeros(K.N_FST), np.zeros(K.N_IST, np.int64)
    ist[K.I_ERR_DEV] = 1
    with pytest.raises(SimulationError, match=r"control block 1 \(GateSchedule\) pushed more edges"):
        _raise_kernel_error(K.ST_ERR_QUEUE, _SS(), None, fst, ist, None, [PWM("g", 1e3, 0.5), GateSchedule(())])


def test_two_blocks_on_one_gate_are_refused():
    with pytest.raises(ParameterError, match="gate 'g' is driven by two control blocks: PWM and PWM"):
        simulate(buck(), t_end=1e-4, dt=1e-6, controls=[PWM("g", 20e3, 0.3), PWM("g", 20e3, 0.6)])


def test_an_energy_audit_that_does_not_balance_warns():
    """A capacitor of 1e-22 F behind 5 mohm (a 5e-25 s time constant beside a 1 us step)
    is beyond double precision: the audit's residual is of order 1, and the run says so
    (AccuracyWarning, beside the one on its time constants); the same buck with a real
    capacitor balances and stays quiet."""
    import warnings

    from helpers import buck as _buck
    from pwlsim import AccuracyWarning
    from pwlsim.control import PWM as _PWM

    kw = dict(t_end=1e-4, dt=1e-6, controls=[_PWM("g", 20e3, 0.5)])
    with pytest.warns(AccuracyWarning) as rec:
        r = simulate(_buck(C=1e-22, R_esr=5e-3), **kw)
    msgs = sorted(str(w.message) for w in rec)
    assert len(msgs) == 2 and "energy audit of this run does not balance" in msgs[0]
    assert "time constants are too far apart" in msgs[1]
    assert abs(r.energy["relative_residual"]) > 1e-3
    with warnings.catch_warnings():
        warnings.simplefilter("error", AccuracyWarning)
        r = simulate(_buck(C=470e-6, R_esr=5e-3), **kw)
    assert abs(r.energy["relative_residual"]) < 1e-9


@pytest.mark.parametrize("C, warns", [(1e-9, False), (1e-15, False), (1e-20, True), (1e-50, True)])
def test_time_constants_beyond_double_precision_warn(C, warns):
    """R-L-C with C far below the rest: the eigenvalues carry an error of eps max|lambda|,
    which at 1e-50 F turns the slow mode into that of a shorted C (V(c) = 0 instead of
    6.06 V) while the energy audit balances: the run says so (AccuracyWarning naming the
    smallest C); at 1e-15 F the states are right to 5e-11 and it stays quiet."""
    import warnings

    from pwlsim import AccuracyWarning

    c = (Circuit("x").add(VoltageSource("V1", "a", "0", value=10.0)).add(Resistor("R1", "a", "b", R=1.0))
         .add(Inductor("L1", "b", "c", L=1e-3)).add(Capacitor("C1", "c", "0", C=C)).add(Resistor("R2", "c", "0", R=10.0)))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = simulate(c, t_end=1e-4, dt=1e-6, probes=["V(c)"])
    mine = [x for x in w if issubclass(x.category, AccuracyWarning) and "too far apart" in str(x.message)]
    assert bool(mine) == warns
    if warns:
        assert "smallest C C1 = " in str(mine[0].message)
    else:  # closed form: I = 10/11 (1 - exp(-t 11/L)), V(c) = 10 I
        assert r["V(c)"][-1] == pytest.approx(100 / 11 * (1 - math.exp(-1e-4 * 11 / 1e-3)), rel=1e-5)


def _accuracy_warnings(c, **kw):
    import warnings

    from pwlsim import AccuracyWarning

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = simulate(c, **kw)
    return r, [str(x.message) for x in w if issubclass(x.category, AccuracyWarning)]


def test_mode_error_follows_the_damping_not_the_frequency():
    """A 1 H / 1 uF tank (1 krad/s) with a 10 uohm + 1 nF snubber (1e14 1/s): the slow pair's
    computed damping is eps 1e14 ~ 1e-5 1/s instead of 5e-12, an amplitude error of
    0.8 % after 1000 s (checked against a 60-digit eigen-solution). Its error grows until
    the mode decays (1/|Re lambda|), not over 1/|lambda|: the run warns."""
    c = (Circuit("lcs").add(Inductor("L1", "a", "0", L=1.0)).add(Capacitor("C1", "a", "0", C=1e-6))
         .add(Resistor("Rs", "a", "s", R=1e-5)).add(Capacitor("Cs", "s", "0", C=1e-9)))
    _, w = _accuracy_warnings(c, t_end=1000.0, dt=1e-3, probes=["V(a)"], x0=[0.0, 1.0, 1.0], decimation=1000)
    assert any("time constants are too far apart" in m for m in w)


def test_exact_zero_modes_and_lossless_tanks_stay_quiet():
    """An integrator LAPACK returns as an exact 0 beside a fast snubber it is not coupled
    to, and an ideal LC tank (no source, no loss: the audit's scale is the stored energy)
    are exact runs: no AccuracyWarning, and the closed forms hold."""
    c = (Circuit("int").add(CurrentSource("I1", "0", "a", value=1.0)).add(Capacitor("C1", "a", "0", C=1.0))
         .add(VoltageSource("V2", "b", "0", value=1.0)).add(Resistor("Rs", "b", "s", R=1e-3))
         .add(Capacitor("Cs", "s", "0", C=1e-9)))
    r, w = _accuracy_warnings(c, t_end=10.0, dt=1e-3, probes=["V(a)"])
    assert w == [] and r["V(a)"][-1] == pytest.approx(10.0, rel=1e-12)
    tank = Circuit("lc").add(Inductor("L1", "a", "0", L=1e-3)).add(Capacitor("C1", "a", "0", C=1e-6))
    r, w = _accuracy_warnings(tank, t_end=1.0, dt=1e-5, probes=["V(a)"], x0=[0.0, 1.0])
    assert w == [] and abs(r.energy["relative_residual"]) < 1e-9
    assert r["V(a)"][-1] == pytest.approx(math.cos(1.0 / math.sqrt(1e-9)), abs=1e-9)


def test_an_x0_that_breaks_an_inductor_cutset_names_x0():
    """Inductors in series carry one current: x0 = [1, 0] cannot be projected without a
    jump. Nothing switched, so the error names x0 (ParameterError), not switching."""
    from pwlsim.circuit import Circuit, Inductor, Resistor, VoltageSource

    c = Circuit("ll").add(VoltageSource("V1", "a", "0", value=10.0)).add(Resistor("R1", "a", "b", R=1.0)).add(
        Inductor("L1", "b", "m", L=1e-3)).add(Inductor("L2", "m", "0", L=2e-3))
    with pytest.raises(ParameterError, match=r"x0: the initial currents of inductor\(s\) L1, L2 break a constraint"):
        simulate(c, 1e-4, 1e-5, x0=[1.0, 0.0])
    r = simulate(c, 1e-4, 1e-5, x0=[1.0, 1.0])  # consistent: runs
    assert r.final_state[0] == pytest.approx(r.final_state[1])
    # an R-L loop closed by a transistor gated on from t = 0: x0 is consistent, but the
    # initial configuration is resolved before the first gate edge (all gates low): the
    # message says so instead of blaming x0 (or switching)
    from pwlsim.circuit import Transistor
    from pwlsim.control import PWM

    c2 = Circuit("rlt").add(Inductor("L1", "0", "b", L=1e-3)).add(Resistor("R1", "b", "a", R=1.0)).add(
        Transistor("S1", "a", "0", "g", antiparallel=False))
    with pytest.raises(SimulationError, match="resolved with every gate low, before the controls' first gate edges"):
        simulate(c2, 1e-4, 1e-5, controls=[PWM("g", 1e3, 0.9)], x0=[2.0])


def test_an_ideal_diode_across_a_source_is_a_short_circuit():
    """A forward-biased ideal diode across a voltage source: the kernel turns it off to
    break the loop and on again; the message names the loop (it said 'diode chatter')."""
    from pwlsim.circuit import Circuit, Diode, Resistor, VoltageSource

    c = Circuit("d").add(VoltageSource("V1", "a", "0", value=10.0)).add(Diode("D1", "a", "0")).add(
        Resistor("R1", "a", "0", R=1.0))
    with pytest.raises(SimulationError, match="short circuit through V1, D1"):
        simulate(c, 1e-5, 1e-6)


def test_an_ideal_diode_that_would_clamp_a_capacitor_to_a_source_is_a_short_circuit():
    """An L-C tank whose ringing reaches a source through an ideal diode: at the crossing the
    diode's turn-on would close C1 - D1 - Vp, so the kernel refuses it and finds the same
    crossing again until its sub-step bound (session 26's review: the message was 'the kernel
    stalled ... the last located crossing was of D1'); the message names the loop and R_on."""
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, VoltageSource

    c = Circuit("t").add(Inductor("L1", "t", "0", L=_TANK_L)).add(Capacitor("C1", "t", "0", C=_TANK_C))
    c.add(Diode("D1", "t", "c")).add(VoltageSource("Vp", "c", "0", value=8.0))
    with pytest.raises(SimulationError, match=r"short circuit through C1, D1, Vp: D1 turning on .* R_on > 0"):
        simulate(c, t_end=20 * _TANK_T, dt=_TANK_T / 2000, probes=["V(t)"], x0=[-0.3, 0.0],
                 settings={"integrals": False})


@pytest.mark.parametrize("x0", ["1", [True], ["1.0"]])
def test_x0_of_strings_or_booleans_is_refused(x0):
    """np.array('1', dtype=float) is 1.0: a string or a bool is no initial state."""
    from pwlsim.circuit import Circuit, Inductor, Resistor, VoltageSource

    c = Circuit("rl").add(VoltageSource("V1", "a", "0", value=1.0)).add(Resistor("R1", "a", "b", R=1.0)).add(
        Inductor("L1", "b", "0", L=1e-3))
    with pytest.raises(ParameterError, match=r"x0 must be 1 finite values \['I\(L1\)'\]"):
        simulate(c, 1e-5, 1e-6, x0=x0)


def test_chatter_at_a_valid_configuration_is_not_called_a_short(monkeypatch):
    """The chatter message looks for a loop only in the configuration the kernel reports:
    an ordinary commutation caches invalid neighbours (a leg's hi.T with lo.D), which made
    a chatter at a valid configuration read as 'short circuit' (review)."""
    import pwlsim._simulate as S
    from pwlsim.circuit import HalfBridge, Inductor, Resistor
    from pwlsim.control import PWM

    caches, models = [], []
    init_c, init_m = S._ConfigCache.__init__, S.StateSpaceModel.__init__
    monkeypatch.setattr(S._ConfigCache, "__init__", lambda self, *a, **k: (init_c(self, *a, **k), caches.append(self))[0])
    monkeypatch.setattr(S.StateSpaceModel, "__init__",
                        lambda self, *a, **k: (init_m(self, *a, **k), models.append(self))[0])
    c = (Circuit("hbx").add(VoltageSource("V1", "p", "0", value=400.0)).add(HalfBridge("leg", "p", "0", "sw"))
         .add(Inductor("L1", "sw", "o", L=1e-3)).add(Resistor("R1", "o", "0", R=5.0)))
    simulate(c, 2e-4, 1e-6, controls=[PWM("leg.hi", 20e3, 0.5, gate_comp="leg.lo", dead_time=1e-6)])
    cache, ss = caches[-1], models[-1]
    bad = [m for m, cfg in zip(cache.masks, cache.data) if getattr(cfg, "invalid", False)]
    valid = [m for m, cfg in zip(cache.masks, cache.data) if not getattr(cfg, "invalid", False)
             and any(bin(m ^ b).count("1") == 1 for b in bad)]
    assert bad and valid
    ist, fst = np.zeros(256, np.int64), np.zeros(256)
    ist[S.K.I_ERR_MASK], fst[S.K.F_ERR_T], ist[S.K.I_STEP] = valid[0], 1e-4, 100
    with pytest.raises(SimulationError, match="diode chatter"):
        S._raise_kernel_error(S.K.ST_ERR_CHATTER, ss, cache, fst, ist, ss.net)


def test_x0_of_number_objects_is_accepted():
    """Refusing strings and bools must not refuse numbers held as objects (review)."""
    from fractions import Fraction

    from pwlsim.circuit import Circuit, Inductor, Resistor, VoltageSource

    c = Circuit("rl").add(VoltageSource("V1", "a", "0", value=1.0)).add(Resistor("R1", "a", "b", R=1.0)).add(
        Inductor("L1", "b", "0", L=1e-3))
    ref = simulate(c, 1e-5, 1e-6, x0=[1.0]).final_state
    for x0 in (np.array([1.0], dtype=object), [Fraction(1)], np.array([1]), [np.float32(1.0)]):
        np.testing.assert_array_equal(simulate(c, 1e-5, 1e-6, x0=x0).final_state, ref)


_TANK_L, _TANK_C, _TANK_R, _TANK_V = 1e-3, 1e-6, 10.0, 8.0
_TANK_T = 2 * np.pi * np.sqrt(_TANK_L * _TANK_C)


def _clamped_tank(dt_over_T, n_periods=40):
    """An L-C tank (9.49 V peak) clamped by an ideal diode + 10 Ohm to 8 V: each peak above
    8 V drains it a little, ever more briefly. Returns (ringing amplitude at the end, the
    diode's event times)."""
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, Resistor, VoltageSource

    L, C, T = _TANK_L, _TANK_C, _TANK_T
    c = Circuit("tank").add(Inductor("L1", "t", "0", L=L)).add(Capacitor("C1", "t", "0", C=C))
    c.add(Diode("D1", "t", "k")).add(Resistor("R1", "k", "c", R=_TANK_R))
    c.add(VoltageSource("Vcl", "c", "0", value=_TANK_V))
    r = simulate(c, t_end=n_periods * T, dt=dt_over_T * T, probes=["V(t)", "I(L1)"], x0=[-0.3, 0.0],
                 settings={"integrals": False})
    E = 0.5 * L * r["I(L1)"][-1] ** 2 + 0.5 * C * r["V(t)"][-1] ** 2
    return np.sqrt(2 * E / C), r.events[:, 0]


def _clamped_tank_reference(n_periods=40):
    """The same tank solved piece by piece, not by pwlsim: the off-state L-C sinusoid in
    closed form (turn-on where it reaches 8 V), the on-state by the matrix exponential of
    its 2x2 system (turn-off where the diode current returns to zero, bracketed on a fine
    grid and solved by brentq). Returns (amplitude at the end, event times)."""
    from scipy.linalg import expm
    from scipy.optimize import brentq

    L, C, R, V, T = _TANK_L, _TANK_C, _TANK_R, _TANK_V, _TANK_T
    w, Z = 1.0 / np.sqrt(L * C), np.sqrt(L / C)
    Ma = np.zeros((3, 3))  # on: d/dt [i, v, 1] (i through L1 from t to 0)
    Ma[0, 1] = 1.0 / L
    Ma[1, 0], Ma[1, 1], Ma[1, 2] = -1.0 / C, -1.0 / (R * C), V / (R * C)

    def on(y, s):
        return (expm(Ma * s) @ np.array([y[0], y[1], 1.0]))[:2]

    def off(y, s):
        i, v = y
        return np.array([i * np.cos(w * s) + v / Z * np.sin(w * s), v * np.cos(w * s) - Z * i * np.sin(w * s)])

    t_end, t, y, events = n_periods * T, 0.0, np.array([-0.3, 0.0]), []
    while True:
        A = np.hypot(y[1], Z * y[0])
        theta = np.arctan2(Z * y[0], y[1])  # v(s) = A cos(w s + theta)
        if A <= V:
            y = off(y, t_end - t)
            break
        ts = t + ((-np.arccos(V / A) - theta) % (2 * np.pi)) / w  # v = 8 V, rising
        if ts >= t_end:
            y = off(y, t_end - t)
            break
        y, t = off(y, ts - t), ts
        y[1] = V
        events.append(t)
        grid = np.linspace(0.0, T / 2, 1001)[1:]
        k = next(k for k, s in enumerate(grid) if on(y, s)[1] < V)
        s_off = brentq(lambda s: on(y, s)[1] - V, grid[k - 1] if k else 1e-15, grid[k], xtol=1e-20)
        if t + s_off >= t_end:
            y = on(y, t_end - t)
            break
        y, t = on(y, s_off), t + s_off
        events.append(t)
    return np.hypot(y[1], Z * y[0]), np.array(events)


@pytest.fixture(scope="module")
def tank_reference():
    return _clamped_tank_reference()


@pytest.mark.parametrize("dt_over_T", [0.01, 0.1, 0.25, 0.3, 0.37, 0.5, 0.7, 1.0, 1.3, 2.0, 3.7])
def test_a_clamp_conducting_inside_one_sub_step_is_found(tank_reference, dt_over_T):
    """Diode conductions shorter than a sub-step (the last ones last 0.4 % of a period) are
    found at every step, several periods of the ringing per sub-step included: the events
    and the end amplitude are those of the piecewise exact reference (session 22's review:
    at 0.01 T the end-of-sub-step check found 34 of the 80 events and left 8.0028 V, at 0.5 T
    none and 9.49 V; up to session 24 the check held below 0.37 of the period, now a sub-step
    longer than 1 / omega is sampled in panels that short)."""
    A_ref, ev_ref = tank_reference
    assert len(ev_ref) == 80 and 8.0 < A_ref < 8.001  # the reference itself: 40 clamps
    A, ev = _clamped_tank(dt_over_T)
    assert len(ev) == len(ev_ref)
    np.testing.assert_allclose(ev, ev_ref, rtol=0, atol=1e-9 * _TANK_T)
    assert abs(A - A_ref) < 1e-9 * A_ref


def _damped_clamp(zeta, v_clamp, x0, t_end, dt):
    """A series R-L-C ringing with damping ratio zeta, its capacitor clamped by an ideal
    diode + 10 Ohm to v_clamp: one brief conduction near the first voltage peak. Returns
    (the diode's event times, V(t) at the end)."""
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, Resistor, VoltageSource

    L, C = 1e-3, 1e-6
    c = Circuit("rlc").add(Inductor("L1", "t", "n", L=L)).add(Resistor("R0", "n", "0", R=2 * zeta * np.sqrt(L / C)))
    c.add(Capacitor("C1", "t", "0", C=C)).add(Diode("D1", "t", "k")).add(Resistor("R1", "k", "c", R=10.0))
    c.add(VoltageSource("Vcl", "c", "0", value=v_clamp))
    r = simulate(c, t_end=t_end, dt=dt, probes=["V(t)"], x0=x0, settings={"integrals": False})
    return r.events[:, 0], r["V(t)"][-1]


@pytest.mark.parametrize("zeta, v_clamp, x0, dts", [
    # T_d = 229 us, 1/alpha = 63 us
    (0.5, 1.86614092, [-0.182542, -8.685915], [0.1, 0.3, 0.36, 0.37, 0.5, 1.0, 2.0]),
    (0.95, 2.8, [-0.3, 0.0], [0.05, 0.1, 0.2, 0.37, 0.9]),  # T_d = 636 us, 1/alpha = 33 us
])
def test_a_conduction_of_a_damped_ringing_inside_one_sub_step(zeta, v_clamp, x0, dts):
    """A decaying quantity can dip between samples that no parabola through them shows
    (session 24's review: at zeta = 0.5 the conduction was lost from 0.36 T_d, the end state
    then off by 0.3 %). A sub-step longer than 1 / |lambda| of the modes the diode's row sees
    is sampled in panels that short (session 25), so the conduction is found at every step,
    up to two periods of the ringing per sub-step. Against the events and the end voltage of
    a step of T_d / 4000, which brackets the 7.4 / 28.8 us conduction with 30 / 180 steps."""
    L, C = 1e-3, 1e-6
    T_d = 2 * np.pi * np.sqrt(L * C) / np.sqrt(1 - zeta ** 2)
    t_end = 2 * T_d if zeta < 0.9 else 0.6e-3
    ev_ref, v_ref = _damped_clamp(zeta, v_clamp, x0, t_end, T_d / 4000)
    assert len(ev_ref) == 2
    for k in dts:
        ev, v = _damped_clamp(zeta, v_clamp, x0, t_end, k * T_d)
        assert len(ev) == 2, k
        np.testing.assert_allclose(ev, ev_ref, rtol=0, atol=1e-9 * T_d)
        assert abs(v - v_ref) <= 1e-9 * abs(v_ref), k


def test_a_device_rows_rate_is_its_fastest_visible_mode():
    """The scan's trigger (_row_rates): the largest |lambda| of the modes a device's checked
    row sees -- the R-L-C's 1/sqrt(LC) while the diode blocks, the faster of its two real
    modes while it conducts -- and not a faster mode elsewhere in the circuit (a 1 ns R-C
    beside it, which the diode's row does not see)."""
    from pwlsim._simulate import _row_rates
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, Resistor, VoltageSource
    from pwlsim.statespace import StateSpaceModel

    L, C = 1e-3, 1e-6
    c = Circuit("rlc").add(Inductor("L1", "t", "n", L=L)).add(Resistor("R0", "n", "0", R=np.sqrt(L / C)))
    c.add(Capacitor("C1", "t", "0", C=C)).add(Diode("D1", "t", "k")).add(Resistor("R1", "k", "c", R=10.0))
    c.add(VoltageSource("Vcl", "c", "0", value=2.0))
    c.add(VoltageSource("V2", "a", "0", value=1.0)).add(Resistor("R2", "a", "b", R=1.0))
    c.add(Capacitor("C2", "b", "0", C=1e-9))
    ss = StateSpaceModel(c.compile())
    off, on = ss.build(0), ss.build(1)
    assert np.max(np.abs(off.lam)) == pytest.approx(1e9)  # (the R-C: in the circuit, not in the row)
    r_off = _row_rates(ss, 0, off, 2)
    assert r_off[0] == pytest.approx(1.0 / np.sqrt(L * C), rel=1e-12) and r_off[1] == r_off[0]  # (and the largest)
    lam_on = np.sort(np.abs(on.lam))
    assert lam_on[-1] == pytest.approx(1e9) and np.all(on.lam.imag == 0.0)
    assert _row_rates(ss, 1, on, 2)[0] == pytest.approx(lam_on[-2], rel=1e-12)


def _sine_clamped_tank(dt, t_end=0.6, idle_diode=False):
    """The clamped tank of _clamped_tank (T = 0.2 ms) with the clamp a 1 Hz sine, 10 +-
    2 V: the 9.49 V ringing first reaches it at 0.54 s, 2,700 periods in. ``idle_diode``:
    a second diode from a -100 V source (through 10 Ohm) to the tank, which never conducts."""
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, Resistor, VoltageSource

    c = Circuit("tank").add(Inductor("L1", "t", "0", L=_TANK_L)).add(Capacitor("C1", "t", "0", C=_TANK_C))
    c.add(Diode("D1", "t", "k")).add(Resistor("R1", "k", "c", R=_TANK_R))
    c.add(VoltageSource("Vcl", "c", "0", value=10.0, waveform="sine", amplitude=2.0, frequency=1.0))
    if idle_diode:
        c.add(VoltageSource("Vn", "n", "0", value=-100.0)).add(Resistor("R2", "n", "m", R=_TANK_R))
        c.add(Diode("D2", "m", "t"))
    return _accuracy_warnings(c, t_end=t_end, dt=dt, probes=["V(t)"], x0=[-0.3, 0.0], settings={"integrals": False})


def test_a_sub_step_of_hundreds_of_ringing_periods_is_checked_or_warned():
    """A sub-step of 250 ringing periods (dt = 0.05 s) is checked in panels to its end: the
    590 conductions of the sine-clamped tank are those of a step of T / 20 (session 25's
    review: with the panels capped at 512, about 81 periods, 105 of 161 were found, and
    nothing said so). Past SCAN_PANELS panels (dt = 0.2 s, 1,000 periods) the rest of a
    sub-step is one panel: conductions are lost, and the run counts and warns."""
    from pwlsim.kernel._kernel import SCAN_PANELS

    ref, w_ref = _sine_clamped_tank(1e-5)
    assert len(ref.events) == 590 and not w_ref and ref.stats["scan_panels"] == 0
    r, w = _sine_clamped_tank(0.05)
    assert not w and r.stats["scan_capped_substeps"] == 0 and r.stats["scan_panels"] > 10 * r.stats["substeps"]
    assert len(r.events) == len(ref.events)
    np.testing.assert_allclose(r.events[:, 0], ref.events[:, 0], rtol=0, atol=1e-8 * _TANK_T)
    assert abs(r["V(t)"][-1] - ref["V(t)"][-1]) < 1e-9
    # a diode that cannot conduct (its voltage stays below -90 V) costs no panel (session
    # 26's review: scanned to each sub-step's end, 257 k panels instead of 19.5 k)
    r2, w2 = _sine_clamped_tank(0.05, idle_diode=True)
    assert not w2 and r2.stats["scan_panels"] == r.stats["scan_panels"]
    np.testing.assert_array_equal(r2.events[:, 0], r.events[:, 0])
    r, w = _sine_clamped_tank(0.2)
    assert r.stats["scan_capped_substeps"] > 0 and len(r.events) < len(ref.events)
    assert len(w) == 1 and f"more than {SCAN_PANELS} of the device's fastest time scales" in w[0]
    assert "below 326 periods" in w[0]


def _tank_at_rest_or_with_a_fast_source(x0, dt, fast_source):
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, Resistor, VoltageSource

    c = Circuit("tank").add(Inductor("L1", "t", "0", L=_TANK_L)).add(Capacitor("C1", "t", "0", C=_TANK_C))
    c.add(Diode("D1", "t", "k")).add(Resistor("R1", "k", "c", R=_TANK_R))
    c.add(VoltageSource("Vcl", "c", "0", value=_TANK_V))
    if fast_source:  # a 1 MHz source with its load, in no loop with the tank
        c.add(VoltageSource("Vhf", "h", "0", waveform="sine", amplitude=1.0, frequency=1e6))
        c.add(Resistor("Rh", "h", "0", R=1.0))
    return simulate(c, t_end=40 * _TANK_T, dt=dt, probes=["V(t)"], x0=x0, settings={"integrals": False})


def test_modes_at_rest_and_sources_a_row_does_not_see_cost_no_panel():
    """The panels follow what shapes the checked quantity now (session 25's review): an
    undamped tank at rest, its ringing two periods per sub-step, has nothing to sample (it
    was 512 panels per check, 41-286 us per step), nor has a small ringing far from the
    clamp (session 26's review: 126 k panels), and a 1 MHz source the diode's row does
    not see leaves the tank's 80 clamp events and their cost as they are without it (every
    row was sampled at the source's rate: 5.85 s instead of 0.011 s)."""
    r = _tank_at_rest_or_with_a_fast_source([0.0, 0.0], 2 * _TANK_T, False)
    assert len(r.events) == 0 and r.stats["substeps"] == 20 and r.stats["scan_panels"] == 0
    r = _tank_at_rest_or_with_a_fast_source([-0.01, 0.0], 2 * _TANK_T, False)  # 0.32 V against 8 V
    assert len(r.events) == 0 and r.stats["scan_panels"] == 0
    ref = _tank_at_rest_or_with_a_fast_source([-0.3, 0.0], 1e-5, False)
    r = _tank_at_rest_or_with_a_fast_source([-0.3, 0.0], 1e-5, True)
    assert len(ref.events) == 80 and ref.stats["scan_panels"] == 0
    np.testing.assert_array_equal(r.events[:, 1:3], ref.events[:, 1:3])  # (device, kind)
    np.testing.assert_allclose(r.events[:, 0], ref.events[:, 0], rtol=0, atol=1e-9 * _TANK_T)
    # (the fast source makes every row enter the scan: one panel per check, halved near the
    # clamp's peaks where neither the samples nor the parabola settle it)
    assert r.stats["scan_panels"] < 2 * r.stats["substeps"]


def _rectifier(dt):
    """A 10 V, 100 kHz sine through an ideal diode and 1 Ohm into 1 uF || 1 kOhm (from 9 V):
    a conduction of about 0.3 us near every peak."""
    from pwlsim.circuit import Capacitor, Circuit, Diode, Resistor, VoltageSource

    c = Circuit("rect").add(VoltageSource("Vs", "a", "0", waveform="sine", amplitude=10.0, frequency=1e5))
    c.add(Diode("D1", "a", "k")).add(Resistor("Rs", "k", "o", R=1.0)).add(Capacitor("Co", "o", "0", C=1e-6))
    c.add(Resistor("Rl", "o", "0", R=1e3))
    return simulate(c, t_end=2e-4, dt=dt, probes=["V(o)"], x0=[9.0], settings={"integrals": False})


@pytest.mark.parametrize("dt", [1e-6, 3e-5, 1e-4])
def test_a_source_faster_than_the_step_is_sampled_at_its_rate(dt):
    """A diode row that sees a source of period 10 us, at steps up to ten of its periods: the
    sub-step is sampled in panels of 1 / omega, so every one of the 40 conductions is found,
    at the instants of a 10 ns step."""
    ref = _rectifier(1e-8)
    r = _rectifier(dt)
    assert len(ref.events) == len(r.events) == 40
    np.testing.assert_allclose(r.events[:, 0], ref.events[:, 0], rtol=0, atol=1e-15)
    assert abs(r["V(o)"][-1] - ref["V(o)"][-1]) < 1e-12


def _two_hump_clamp(dt, depth, slow=0.0, t_end=5e-3):
    """10 V at 1 kHz plus 1.2 V at 3 kHz: a crest of two humps 0.235 rad apart (closer than
    a panel of 1 / (3 w)), through an ideal diode + 1 Ohm into a source ``depth`` below the
    crest (an R-C elsewhere holds the state); ``slow``: plus that amplitude at 5 Hz (the
    crests graze the clamp for many periods first). Returns (the run, the crossings of the
    sum with the clamp level by brentq: the exact instants)."""
    from scipy.optimize import brentq

    from pwlsim.circuit import Capacitor, Circuit, Diode, Resistor, VoltageSource

    w = 2e3 * np.pi
    v = lambda t: 10.0 * np.sin(w * t) + 1.2 * np.sin(3 * w * t) + slow * np.sin(0.005 * w * t)  # noqa: E731
    v_cl = v(np.linspace(0.0, 1e-3, 200001)).max() - depth
    c = Circuit("h").add(VoltageSource("V1", "a", "m", waveform="sine", amplitude=10.0, frequency=1e3))
    c.add(VoltageSource("V3", "m", "n", waveform="sine", amplitude=1.2, frequency=3e3))
    c.add(VoltageSource("V5", "n", "0", waveform="sine", amplitude=slow, frequency=5.0))
    c.add(Diode("D1", "a", "k")).add(Resistor("R1", "k", "c", R=1.0)).add(VoltageSource("Vcl", "c", "0", value=v_cl))
    c.add(Resistor("Rx", "c", "y", R=1.0)).add(Capacitor("Cx", "y", "0", C=1e-6))
    r = simulate(c, t_end=t_end, dt=dt, probes=["V(y)"], x0=[0.0], settings={"integrals": False})
    ts = np.linspace(0.0, t_end, int(round(t_end / 1e-8)) + 1)
    g = v(ts) - v_cl
    ref = [brentq(lambda t: v(t) - v_cl, ts[k], ts[k + 1], xtol=1e-16) for k in np.flatnonzero(g[:-1] * g[1:] < 0)]
    return r, np.array(ref)


@pytest.mark.parametrize("dt", [1e-4, 3.3e-4, 1.3e-3])
@pytest.mark.parametrize("depth", [1e-4, 1e-3])
def test_a_conduction_between_two_close_humps_is_found(dt, depth):
    """Two turning points in one panel (session 26's review: 0 to 18 of the 20 conductions
    at these steps, without a warning): a panel that the samples and the parabola do not
    settle is halved until the bound of f'' proves it free of a dip, so every conduction is
    found, at the exact instants."""
    r, ref = _two_hump_clamp(dt, depth)
    assert len(ref) == 20 and r.stats["scan_capped_substeps"] == 0
    assert len(r.events) == 20
    np.testing.assert_allclose(r.events[:, 0], ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("dt", [50e-3 / 12, 12.5e-3, 50e-3])
def test_a_crest_grazing_its_clamp_for_many_periods_costs_no_lost_conduction(dt):
    """The two-hump crest with 1 mV at 5 Hz on top, 0.25 mV of it above the clamp: the
    crests graze the clamp for many periods before they cross it (session 26's third
    review: a budget of 256 halvings per sub-step, spent on the grazing, lost conductions
    without a warning; now a panel after a halved one is at most twice as long, not 1 / rate)."""
    r, ref = _two_hump_clamp(dt, -7.5e-4, slow=1e-3, t_end=50e-3)
    assert len(ref) == 88 and r.stats["scan_capped_substeps"] == 0
    assert len(r.events) == 88
    np.testing.assert_allclose(r.events[:, 0], ref, rtol=0, atol=1e-11)


def _boost_with_c_oss(dt):
    """A 24 V boost at 50 kHz, duty 0.4, in discontinuous conduction at 100 Ohm, with 1 nF
    of C_oss across its switch (R_on = R_D = 50 mOhm): after the inductor current ends,
    L-C_oss rings at 1.1 MHz and the ringing's first peaks re-open the diode for about a
    nanosecond each (its R_D C_oss = 50 ps). Returns (V(out) at 4 ms, events)."""
    from pwlsim.circuit import Capacitor, Circuit, Diode, Inductor, Resistor, Transistor, VoltageSource
    from pwlsim.control import PWM

    c = Circuit("boost_coss").add(VoltageSource("Vin", "in", "0", value=24.0))
    c.add(Inductor("L1", "in", "sw", L=20e-6)).add(Transistor("S1", "sw", "0", gate="g", antiparallel=False, R_on=0.05))
    c.add(Capacitor("Coss", "sw", "0", C=1e-9)).add(Diode("D1", "sw", "out", R_on=0.05))
    c.add(Capacitor("C1", "out", "0", C=47e-6)).add(Resistor("RL", "out", "0", R=100.0))
    r = simulate(c, t_end=4e-3, dt=dt, controls=[PWM("g", 50e3, 0.4)], probes=["V(out)"],
                 settings={"integrals": False})
    return r["V(out)"][-1], r.events


def test_brief_diode_reconductions_of_a_ringing_switch_node_are_found():
    """The diode's nanosecond re-conductions (a device that turns on with no current yet and
    whose conduction ends inside the next sub-step) are found at every step: the same
    events and V(out) to 1e-9 at 5 us (5.6 periods of the 0.89 us ringing, a quarter of the
    switching period) ... 10 ns. Before session 23: 'diode chatter' at 0.3 us ... 10 ns;
    sessions 23-24: found below 0.37 of the ringing period, at 1 / 2 / 5 us 1,650 / 1,336 /
    1,078 of the 4,348 events, V(out) 0.6 / 9.6 / 4.4 % low."""
    v_ref, ev_ref = _boost_with_c_oss(1e-8)
    assert 75.0 < v_ref < 85.0
    for dt in (5e-6, 2e-6, 1e-6, 3e-7, 1e-7):
        v, ev = _boost_with_c_oss(dt)
        assert ev.shape == ev_ref.shape
        np.testing.assert_array_equal(ev[:, 2], ev_ref[:, 2])  # the event kinds, in order
        np.testing.assert_allclose(ev[:, 0], ev_ref[:, 0], rtol=0, atol=1e-12)
        assert abs(v - v_ref) < 1e-9 * v_ref
