"""The dual-inverter controller's voltage split (issue 7 R4 needs it over whole cycles):
the in-kernel chord rule against the analytic tier's, and a high-speed point where
keeping the FC vector on the current axis would over-modulate the battery inverter."""

import numpy as np
import pytest

from pwlsim import simulate
from pwlsim.kernel._drive import chord_bounds as k_bounds
from pwlsim.kernel._drive import chord_point as k_point
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_dual_inverter
from pwlsim.studies._drivetrain import chord_bounds, chord_point, dual_split


def test_kernel_chord_rule_matches_the_analytic_tier():
    rng = np.random.default_rng(7)
    n = 4000
    v_i, v_j = rng.uniform(-400, 400, n), rng.uniform(-300, 300, n)
    r_a, r_b = rng.uniform(50, 200, n), rng.uniform(50, 250, n)
    lo, hi = chord_bounds(v_i, v_j, r_a, r_b)
    n_lens = 0
    for k in range(n):
        klo, khi = k_bounds(v_i[k], v_j[k], r_a[k], r_b[k])
        if not np.isfinite(lo[k]):
            assert not np.isfinite(klo) and klo > khi
            continue
        n_lens += 1
        assert klo == pytest.approx(lo[k], abs=1e-9) and khi == pytest.approx(hi[k], abs=1e-9)
        c = lo[k] + rng.uniform() * (hi[k] - lo[k])
        s = k_point(v_i[k], v_j[k], r_a[k], r_b[k], c)
        assert s == pytest.approx(float(chord_point(v_i[k], v_j[k], r_a[k], r_b[k], c)), abs=1e-9)
        # the point lies in both disks (both inverters linear)
        assert np.hypot(c, s) <= r_a[k] * (1 + 1e-6) + 1e-6
        assert np.hypot(v_i[k] - c, v_j[k] - s) <= r_b[k] * (1 + 1e-6) + 1e-6
    assert n_lens > 1000


def test_high_speed_point_turns_the_fc_vector():
    """4500 rpm, 80 N m, 15 kW from the stack: in phase with the current the battery
    inverter would need m > 1 (the previous rule lost the current there); the chord rule
    turns the FC vector (87 V across the current) and holds torque and FC power."""
    sc = load_scenario().with_overrides({"operating_point.speed_rpm": 4500.0, "operating_point.torque": 80.0,
                                         "operating_point.P_fc": 15e3}, check_operating_point=False)
    s = build_dual_inverter(sc)
    r = simulate(s.circuit, t_end=0.06, dt=25e-6, controls=s.controls, probes=["V(pf)"])
    late = r.t > 0.04
    m = sc.motor
    i_q_ref = 80.0 / (1.5 * m.p * m.psi_m)
    assert np.mean(r["bus:dual.i_q"][late]) == pytest.approx(i_q_ref, rel=1e-3)
    assert abs(np.mean(r["bus:dual.i_d"][late])) < 0.05
    assert np.mean(r["bus:dual.P_fc"][late]) == pytest.approx(15e3, rel=5e-3)
    assert np.max(r["bus:dual.m_bat"][late]) <= sc.converters.m_max * (1 + 1e-6)
    # the same split as the analytic tier at the simulated stack voltage
    u_fc = float(np.mean(r["V(pf)"][late]))
    sp = dual_split(m, 4500 * 2 * np.pi / 60, 80.0, 15e3, u_fc, sc.battery.dual.V_oc, sc.converters.m_max, "curtail")
    assert float(sp.m_bat) == pytest.approx(1.0, rel=1e-9) and not bool(sp.fc_limited)
    assert np.mean(r["bus:dual.m_fc"][late]) == pytest.approx(float(sp.m_fc), rel=1e-2)
    assert abs(r.energy["relative_residual"]) < 1e-8


def _both_on(masks, names):
    """Event configurations in which both transistors of some leg conduct."""
    bit = {n: i for i, n in enumerate(names)}
    bad = np.zeros(len(masks), bool)
    for n in names:
        if n.endswith(".hi.T"):
            hi, lo = bit[n], bit[n.replace(".hi.T", ".lo.T")]
            bad |= ((masks >> hi) & 1).astype(bool) & ((masks >> lo) & 1).astype(bool)
    return bad


def test_saturated_fc_inverter_never_shoots_through():
    """At the FC inverter's limit (m_fc = 1) the held references reach +-1: a carrier
    half-period then has no pulse. Its edges must not leave both gates of a leg on (the
    FC DC link is a capacitor with ESR, so a shoot-through is not refused as a short:
    it would dump the capacitor, which the energy audit shows)."""
    sc = load_scenario().with_overrides({"operating_point.speed_rpm": 4500.0, "operating_point.torque": 80.0,
                                         "operating_point.P_fc": 25e3}, check_operating_point=False)
    s = build_dual_inverter(sc)
    r = simulate(s.circuit, t_end=0.1, dt=25e-6, controls=s.controls, probes=["V(pf)"])
    assert np.max(r["bus:dual.m_fc"][r.t > 0.05]) == pytest.approx(1.0, abs=1e-9)
    assert not np.any(_both_on(np.asarray(r.event_config, np.int64), r.device_names))
    assert np.min(r["V(pf)"][r.t > 0.05]) > 250.0
    assert abs(r.energy["relative_residual"]) < 1e-8
