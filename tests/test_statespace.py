"""State-space compiler and exact propagation against closed-form solutions.

Every reference below is derived by hand (formulas in the comments), never taken
from the code under test. Tolerance: max |error| / max |reference| <= 1e-6 at a
step of 1/20 of the smallest time constant of the circuit (or of the source period
/ 2 pi). The propagation is exact, so the errors achieved are ~1e-13.
"""

import math

import numpy as np
import pytest

from helpers import max_rel_err
from pwlsim import simulate
from pwlsim.circuit import Capacitor, Circuit, CurrentSource, Inductor, Resistor, VoltageSource
from pwlsim.statespace import StateSpaceModel

TOL = 1e-6


def _sine_src(V0, A, f, ph):
    if A == 0.0:
        return dict(value=V0)
    return dict(value=V0, waveform="sine", amplitude=A, frequency=f, phase=ph)


# --------------------------------------------------------------------- RC
@pytest.mark.parametrize(
    "V0, A, f, ph",
    [(5.0, 0.0, 0.0, 0.0), (0.0, 3.0, 400.0, 0.7), (2.0, 1.5, 700.0, -1.1)],
    ids=["step", "sine", "dc+sine"],
)
def test_rc_closed_form(V0, A, f, ph):
    # Source -> capacitor with ESR R (the ESR is the only resistor: this also checks
    # the ESR expansion and the I(C1) probe of the expanded capacitor).
    # RC dv/dt = u - v, v(0) = 0, u = V0 + A sin(w t + ph):
    #   v(t) = V0 (1 - e^{-t/tau}) + A g [sin(w t + ph - d) - sin(ph - d) e^{-t/tau}],
    #   g = 1/sqrt(1 + (w tau)^2), d = atan(w tau);   i = (u - v)/R.
    R, C = 1.2e3, 0.8e-6
    tau = R * C
    w = 2 * math.pi * f
    c = Circuit("rc").add(VoltageSource("V1", "in", "0", **_sine_src(V0, A, f, ph)))
    c.add(Capacitor("C1", "in", "0", C=C, R_esr=R))
    dt = min(tau, 1 / w if w else tau) / 20
    r = simulate(c, t_end=8 * tau, dt=dt, probes=["V(C1:esr)", "I(C1)"])
    t = r.t
    g, d = 1 / math.sqrt(1 + (w * tau) ** 2), math.atan(w * tau)
    v = V0 * (1 - np.exp(-t / tau)) + A * g * (np.sin(w * t + ph - d) - math.sin(ph - d) * np.exp(-t / tau))
    u = V0 + A * np.sin(w * t + ph)
    assert max_rel_err(r["V(C1:esr)"], v) <= TOL
    assert max_rel_err(r["I(C1)"], (u - v) / R) <= TOL
    assert abs(r.energy["relative_residual"]) <= 1e-6


# --------------------------------------------------------------------- RL
@pytest.mark.parametrize(
    "V0, A, f, ph",
    [(10.0, 0.0, 0.0, 0.0), (0.0, 20.0, 60.0, 0.2), (-4.0, 7.0, 300.0, 2.5)],
    ids=["step", "sine", "dc+sine"],
)
def test_rl_closed_form(V0, A, f, ph):
    # Inductor with its own series resistance R (Inductor(R=...)) across the source.
    # L di/dt = u - R i, i(0) = 0:
    #   i(t) = V0/R (1 - e^{-t/tau}) + A/|Z| [sin(w t + ph - d) - sin(ph - d) e^{-t/tau}],
    #   |Z| = sqrt(R^2 + (w L)^2), d = atan(w L / R), tau = L/R.
    R, L = 3.0, 15e-3
    tau = L / R
    w = 2 * math.pi * f
    c = Circuit("rl").add(VoltageSource("V1", "in", "0", **_sine_src(V0, A, f, ph)))
    c.add(Inductor("L1", "in", "0", L=L, R=R))
    dt = min(tau, 1 / w if w else tau) / 20
    r = simulate(c, t_end=6 * tau, dt=dt, probes=["I(L1)", "I(V1)"])
    t = r.t
    Z, d = math.hypot(R, w * L), math.atan2(w * L, R)
    i = V0 / R * (1 - np.exp(-t / tau)) + A / Z * (np.sin(w * t + ph - d) - math.sin(ph - d) * np.exp(-t / tau))
    assert max_rel_err(r["I(L1)"], i) <= TOL
    # SPICE convention: a source's current flows from n1 through it to n2, so the
    # current it delivers into node "in" is -I(V1).
    assert max_rel_err(-r["I(V1)"], i) <= TOL
    assert abs(r.energy["relative_residual"]) <= 1e-6


# --------------------------------------------------------------------- RLC
def _rlc_reference(t, R, L, C, V0, A, w, ph):
    """Series RLC from rest: v_C and i by hand.

    Particular solution: DC -> v_p = V0, i_p = 0; sine A sin(w t + ph) = Re(U e^{jwt})
    with U = A e^{j(ph - pi/2)}: I = U / (R + jwL + 1/(jwC)), v_p = Re(I/(jwC) e^{jwt}),
    i_p = Re(I e^{jwt}). Homogeneous: v_h = k1 e^{s1 t} + k2 e^{s2 t}, with s1,2 the
    roots of L C s^2 + R C s + 1 = 0 (complex pair when underdamped), fitted to
    v_h(0) = -v_p(0), v_h'(0) = -i_p(0)/C (i = C dv/dt, both states start at 0).
    """
    vp0, ip0 = V0, 0.0
    vp, ip = V0 * np.ones_like(t), np.zeros_like(t)
    if A:
        U = A * np.exp(1j * (ph - math.pi / 2))
        Icpx = U / (R + 1j * w * L + 1 / (1j * w * C))
        e = np.exp(1j * w * t)
        vp = vp + (Icpx / (1j * w * C) * e).real
        ip = ip + (Icpx * e).real
        vp0 += (Icpx / (1j * w * C)).real
        ip0 += Icpx.real
    alpha = R / (2 * L)
    disc = complex(alpha**2 - 1 / (L * C))
    s1, s2 = -alpha + np.sqrt(disc), -alpha - np.sqrt(disc)
    a, b = -vp0, -ip0 / C
    k1 = (b - s2 * a) / (s1 - s2)
    k2 = a - k1
    vh = (k1 * np.exp(s1 * t) + k2 * np.exp(s2 * t)).real
    ih = (C * (k1 * s1 * np.exp(s1 * t) + k2 * s2 * np.exp(s2 * t))).real
    return vp + vh, ip + ih, alpha, abs(np.sqrt(disc))


@pytest.mark.parametrize(
    "R, V0, A, f, ph",
    [
        (2.0, 12.0, 0.0, 0.0, 0.0),  # underdamped step
        (2.0, 0.0, 5.0, 800.0, 0.4),  # underdamped, sine near resonance (1.3 kHz)
        (2.0, 3.0, 5.0, 3000.0, -2.0),  # underdamped, dc + sine above resonance
        (50.0, 12.0, 0.0, 0.0, 0.0),  # overdamped step
        (50.0, 0.0, 4.0, 500.0, 1.0),  # overdamped sine
    ],
    ids=["under-step", "under-sine", "under-dc+sine", "over-step", "over-sine"],
)
def test_rlc_closed_form(R, V0, A, f, ph):
    L, C = 1e-3, 15e-6  # w0 = 8165 rad/s (1.3 kHz); critical R = 2 sqrt(L/C) = 16.3 ohm
    w = 2 * math.pi * f
    c = Circuit("rlc").add(VoltageSource("V1", "in", "0", **_sine_src(V0, A, f, ph)))
    c.add(Resistor("R1", "in", "x", R=R)).add(Inductor("L1", "x", "y", L=L)).add(Capacitor("C1", "y", "0", C=C))
    t_probe = np.linspace(0, 1, 3)
    _, _, alpha, beta = _rlc_reference(t_probe, R, L, C, V0, A, w, ph)
    # time constants: 1/alpha and 1/beta (underdamped: 1/w_d; overdamped: the
    # fast and slow roots are alpha +- beta -> smallest 1/(alpha + beta))
    taus = [1 / (alpha + beta), 1 / alpha] + ([1 / beta] if R < 16 else []) + ([1 / w] if w else [])
    dt = min(taus) / 20
    t_end = 400 * dt
    r = simulate(c, t_end=t_end, dt=dt, probes=["V(y)", "I(L1)", "I(R1)"])
    v, i, _, _ = _rlc_reference(r.t, R, L, C, V0, A, w, ph)
    assert max_rel_err(r["V(y)"], v) <= TOL
    assert max_rel_err(r["I(L1)"], i) <= TOL
    assert max_rel_err(r["I(R1)"], i) <= TOL
    assert abs(r.energy["relative_residual"]) <= 1e-6


def test_current_source_rc_closed_form():
    # I source into a parallel RC: C dv/dt = I - v/R, v = I R (1 - e^{-t/RC}). The source
    # current flows n1 -> n2 through the source, so I("0" -> "out") enters "out".
    R, C, I = 50.0, 2e-6, 0.3
    tau = R * C
    c = Circuit("irc").add(CurrentSource("I1", "0", "out", value=I))
    c.add(Resistor("R1", "out", "0", R=R)).add(Capacitor("C1", "out", "0", C=C))
    r = simulate(c, t_end=10 * tau, dt=tau / 20, probes=["V(out)", "I(R1)"])
    v = I * R * (1 - np.exp(-r.t / tau))
    assert max_rel_err(r["V(out)"], v) <= TOL
    assert max_rel_err(r["I(R1)"], v / R) <= TOL


def test_step_does_not_change_exact_solution():
    # Exactness: a 10x coarser step gives the same values at common grid points.
    c = Circuit("rlc").add(VoltageSource("V1", "in", "0", value=1.0, waveform="sine", amplitude=2.0, frequency=900.0))
    c.add(Resistor("R1", "in", "x", R=3.0)).add(Inductor("L1", "x", "y", L=2e-3)).add(Capacitor("C1", "y", "0", C=5e-6))
    fine = simulate(c, t_end=5e-3, dt=1e-6, probes=["V(y)", "I(L1)"])
    coarse = simulate(c, t_end=5e-3, dt=1e-5, probes=["V(y)", "I(L1)"])
    assert np.allclose(fine.t[::10], coarse.t, rtol=0, atol=1e-15)
    for p in ("V(y)", "I(L1)"):
        assert max_rel_err(coarse[p], fine[p][::10]) <= 1e-9


# ------------------------------------------------ floating parts and cutsets
def test_star_rl_floating_neutral_closed_form():
    # Three equal R-L branches from three sources to a floating star point n. With
    # equal impedances KCL gives v_n = (v_a + v_b + v_c)/3 exactly, so phase k obeys
    # L di/dt + R i = v_k - v_n: the RL closed form for each sine / DC component.
    # Sources: unbalanced on purpose (a DC offset and a 5 % amplitude difference,
    # both with zero-sequence parts that must not drive any current).
    R, L, f = 1.5, 4e-3, 50.0
    w, tau = 2 * math.pi * f, L / R
    amps, phases, dcs = (100.0, 105.0, 100.0), (0.0, -2 * math.pi / 3, 2 * math.pi / 3), (20.0, 20.0, 5.0)
    c = Circuit("star")
    for k, ph in enumerate("abc"):
        c.add(VoltageSource(f"V{ph}", ph, "0", value=dcs[k], waveform="sine", amplitude=amps[k], frequency=f,
                            phase=phases[k]))
        c.add(Resistor(f"R{ph}", ph, f"{ph}m", R=R)).add(Inductor(f"L{ph}", f"{ph}m", "n", L=L))
    r = simulate(c, t_end=40e-3, dt=min(tau, 1 / w) / 20, probes=["I(La)", "I(Lb)", "I(Lc)", "V(n)"])
    t = r.t
    Z, d = math.hypot(R, w * L), math.atan2(w * L, R)

    def i_sine(Ak, phk):
        return Ak / Z * (np.sin(w * t + phk - d) - math.sin(phk - d) * np.exp(-t / tau))

    dc_mean = sum(dcs) / 3
    vn_ref = dc_mean + sum(amps[k] * np.sin(w * t + phases[k]) for k in range(3)) / 3
    for k, ph in enumerate("abc"):
        # v_k - v_n = (dc_k - mean dc) + sum_j (delta_kj - 1/3) A_j sin(w t + ph_j)
        i = (dcs[k] - dc_mean) / R * (1 - np.exp(-t / tau))
        for j in range(3):
            i = i + ((1.0 if j == k else 0.0) - 1 / 3) * i_sine(amps[j], phases[j])
        assert max_rel_err(r[f"I(L{ph})"], i) <= TOL, ph
    assert max_rel_err(r["V(n)"], vn_ref) <= TOL
    assert np.max(np.abs(r["I(La)"] + r["I(Lb)"] + r["I(Lc)"])) <= 1e-9
    assert abs(r.energy["relative_residual"]) <= 1e-6


def test_isolated_sources_joined_by_inductors_simulate_and_conserve_energy():
    # Open-winding topology in miniature: source V2 (nodes b, c) has no connection to
    # ground except through inductors. The loop V1 - L1 - V2 - L2 is a series circuit:
    # i = (V1 - V2)/(R1 + R2) (1 - e^{-t/tau}), tau = (L1 + L2)/(R1 + R2).
    V1, V2, L1, L2, R1, R2 = 10.0, 3.0, 1e-3, 2e-3, 0.5, 0.2
    c = Circuit("ow").add(VoltageSource("V1", "a", "0", value=V1)).add(VoltageSource("V2", "b", "c", value=V2))
    c.add(Inductor("L1", "a", "b", L=L1, R=R1)).add(Inductor("L2", "c", "0", L=L2, R=R2))
    tau = (L1 + L2) / (R1 + R2)
    r = simulate(c, t_end=5 * tau, dt=tau / 20, probes=["I(L1)", "I(L2)"])
    i = (V1 - V2) / (R1 + R2) * (1 - np.exp(-r.t / tau))
    assert max_rel_err(r["I(L1)"], i) <= TOL
    assert max_rel_err(r["I(L2)"], i) <= TOL
    # conduction integrals use Simpson's rule on the exact solution: O(dt^4)
    assert abs(r.energy["relative_residual"]) <= 1e-6
    # the delivered energy splits as V1 int i dt - V2 int i dt
    e = r.energy
    assert e["per_source_J"]["V1"] == pytest.approx(-e["per_source_J"]["V2"] * V1 / V2, rel=1e-9)


def test_state_space_matrices_of_rlc_by_hand():
    # A, B of a series RLC with states [i_L, v_C]: di/dt = (u - R i - v)/L, dv/dt = i/C.
    R, L, C = 2.0, 1e-3, 1e-6
    c = Circuit("rlc").add(VoltageSource("V1", "in", "0", value=1.0))
    c.add(Resistor("R1", "in", "x", R=R)).add(Inductor("L1", "x", "y", L=L)).add(Capacitor("C1", "y", "0", C=C))
    ss = StateSpaceModel(c.compile(), ["V(y)"])
    cfg = ss.build(0)
    np.testing.assert_allclose(cfg.A, [[-R / L, -1 / L], [1 / C, 0.0]], rtol=1e-12)
    # input 0 is the constant one (device thresholds), input 1 the source value
    np.testing.assert_allclose(cfg.B[:, 1], [1 / L, 0.0], rtol=1e-12)
    np.testing.assert_allclose(cfg.B[:, 0], [0.0, 0.0], atol=1e-18)
    assert not cfg.constrained and not cfg.fallback


def test_input_columns_of_the_sources():
    # Input 0 is the constant one; a DC source has its value's column, a sine source
    # its rotating phasor's and, only with a DC offset, a DC column (a zero offset
    # would be an input that is zero throughout: every loop over the inputs would
    # carry it for terms that are all zero).
    c = Circuit("cols").add(VoltageSource("Vdc", "a", "0", value=0.0))
    c.add(VoltageSource("Vs", "b", "0", waveform="sine", amplitude=2.0, frequency=50.0))
    c.add(VoltageSource("Vo", "c", "0", value=1.5, waveform="sine", amplitude=2.0, frequency=50.0))
    for node in "abc":
        c.add(Resistor("R" + node, node, "0", R=1.0))
    ss = StateSpaceModel(c.compile())
    kinds = {ss.net.prims[k].name: [ss.inputs[col]["kind"] for col in cols] for k, cols in ss.src_cols.items()}
    assert kinds == {"Vdc": ["dc"], "Vs": ["sine"], "Vo": ["dc", "sine"]}
    assert ss.m == 5 and ss.inputs[0]["kind"] == "one"
    r = simulate(c, t_end=0.02, dt=1e-4, probes=["I(Rb)", "I(Rc)"])
    t = r.t
    np.testing.assert_allclose(r["I(Rb)"], 2.0 * np.sin(2 * np.pi * 50.0 * t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["I(Rc)"], 1.5 + 2.0 * np.sin(2 * np.pi * 50.0 * t), rtol=0, atol=1e-12)


def test_constrained_configuration_keeps_a_well_conditioned_basis():
    # Regression: star-connected RL load with leg c blocking -> two inductor-cutset
    # constraints (i_c = 0 and i_a + i_b + i_c = 0). Diagonalising the projected
    # A P directly gave coinciding eigenvectors (cond ~ 1e263) and the run failed as
    # 'not diagonalisable'. Only i_a = -i_b remains: one eigenvalue -2R/(2L).
    from pwlsim.circuit import ThreePhaseInverter

    c = Circuit("3ph").add(VoltageSource("Vdc", "p", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for ph in "abc":
        c.add(Resistor("R" + ph, ph, ph + "m", R=2.0)).add(Inductor("L" + ph, ph + "m", "n", L=2e-3))
    ss = StateSpaceModel(c.compile(), [])
    names = ss.dev_names
    mask = (1 << names.index("inv.a.hi.T")) | (1 << names.index("inv.b.lo.T"))
    cfg = ss.build(mask)
    assert cfg.constrained and not cfg.fallback
    assert np.linalg.cond(cfg.V) < 1e3
    lam = np.sort(cfg.lam.real)
    np.testing.assert_allclose(lam, [-1000.0, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("kw, culprit", [({"R": 1e308}, "L1 R_s = 1e\\+308"), ({"L": 1e-310}, "L1 L = 1e-310"),
                                         ({"C": 1e-310}, "C1 C = 1e-310")])
def test_values_beyond_double_precision_name_the_element(kw, culprit):
    """State equations that overflow are a CircuitError naming the element (not numpy's
    LinAlgError from the eigendecomposition, nor a page of overflow warnings)."""
    import warnings

    from pwlsim import CircuitError

    c = Circuit("rlc")
    c.add(VoltageSource("V1", "in", "0", value=1.0))
    c.add(Inductor("L1", "in", "out", L=kw.get("L", 1e-3), R=kw.get("R", 0.1)))
    c.add(Capacitor("C1", "out", "0", C=kw.get("C", 1e-6)))
    c.add(Resistor("R1", "out", "0", R=10.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(CircuitError, match=culprit):
            simulate(c, t_end=1e-5, dt=1e-6)


def test_a_singular_network_names_the_extreme_resistances():
    """R = 1e-300 Ohm beside 1 Ohm cannot be solved in double precision: the message names
    both (it named no component)."""
    from pwlsim import SimulationError, simulate
    from pwlsim.circuit import Capacitor, Circuit, Resistor, VoltageSource

    c = Circuit("r").add(VoltageSource("V1", "a", "0", value=1.0)).add(Resistor("R1", "a", "b", R=1e-300)).add(
        Resistor("R2", "b", "0", R=1.0)).add(Capacitor("C1", "b", "0", C=1e-6))
    with pytest.raises(SimulationError, match=r"singular network equations: the resistances span R1 = 1e-300 Ohm "
                                              r"to R2 = 1 Ohm"):
        simulate(c, 1e-5, 1e-6)
