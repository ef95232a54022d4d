"""Tests of the drive-cycle analytic tier, Table 4, Fig. 7 and the analytic half of Fig. 6."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pwlsim import ParameterError, ScenarioError
from pwlsim.control import run_supervisor
from pwlsim.losses import boost_losses, inverter_losses
from pwlsim.machines import PMSMParams, dual_inverter_point
from pwlsim.scenario import PHYSICAL_READINGS, PRINTED_READINGS, Readings, load_scenario
from pwlsim.studies import (
    PAPER_FIG6_RATIO,
    PAPER_TABLE4,
    analytic_point_losses,
    eq19_efficiency,
    ratio_sweep,
    run_cycle,
    run_fig7,
    run_table4,
    time_weights,
)
from pwlsim.studies._cycle import _supervisor_dt
from pwlsim.studies._drivetrain import boost_losses_any, chord_bounds, dual_split
from pwlsim.vehicle import DriveCycle

MOTOR = PMSMParams()


@pytest.fixture(scope="module")
def sc():
    return load_scenario()


@pytest.fixture(scope="module")
def sc_inject(sc):
    return sc.with_overrides({"supervisor.fc_limited": "inject"})


@pytest.fixture(scope="module")
def cycles(sc):
    return {c: run_cycle(sc, c) for c in ("highway", "urban")}


# ---------------------------------------------------------------- eq. 19 on a hand-computed case
def test_eq19_hand_computed():
    # 5 samples, 1 s apart: trapezoid weights 0.5, 1, 1, 1, 0.5
    w = time_weights([0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(w, [0.5, 1, 1, 1, 0.5])
    P_ac = np.array([0.0, 1000.0, 2000.0, -1000.0, 0.0])
    P_loss = np.array([0.0, 100.0, 200.0, 100.0, 0.0])  # eq. 10/11 incl. copper
    P_cu = np.array([0.0, 40.0, 80.0, 40.0, 0.0])
    P_dc = P_ac + P_loss  # eq. 18: braking sample gives -900 W
    # traction 3000 J, braking p_dc -900 J, loss_inv 400 J, copper 160 J
    e = eq19_efficiency(P_ac, P_dc, P_loss, P_cu, w, "twice", "signed")
    assert e["E_traction"] == 3000.0 and e["E_braking_dc"] == -900.0
    assert e["eta"] == pytest.approx(2100.0 / (2100.0 + 400.0 + 160.0))
    assert eq19_efficiency(P_ac, P_dc, P_loss, P_cu, w, "once", "signed")["eta"] == pytest.approx(2100.0 / 2500.0)
    assert eq19_efficiency(P_ac, P_dc, P_loss, P_cu, w, "twice", "recovered")["eta"] == pytest.approx(
        3900.0 / (3900.0 + 560.0))
    assert eq19_efficiency(P_ac, P_dc, P_loss, P_cu, w, "once", "recovered")["eta"] == pytest.approx(3900.0 / 4300.0)
    with pytest.raises(ScenarioError, match="copper_in_eq19"):
        eq19_efficiency(P_ac, P_dc, P_loss, P_cu, w, "thrice", "signed")


def test_tiny_synthetic_cycle_by_hand(sc):
    """A 4 s trapezoid speed profile; road load, one operating point and eq. 19 by hand."""
    cyc = DriveCycle("tiny", t=[0.0, 1.0, 2.0, 3.0, 4.0], v=[0.0, 2.0, 4.0, 2.0, 0.0])
    rd = PRINTED_READINGS
    r = run_cycle(sc, cyc, rd)
    veh = sc.vehicle
    a = np.array([2.0, 2.0, 0.0, -2.0, -2.0])  # central differences, one-sided at the ends
    v = np.array([0.0, 2.0, 4.0, 2.0, 0.0])
    P_ac = veh.M_car * v * a + v * (0.5 * veh.rho_air * veh.C_d * veh.A_f * v**2 + veh.C_r * veh.M_car * veh.g)
    np.testing.assert_allclose(r.P_ac, P_ac, rtol=1e-12)
    # conventional sample k=1: i_d = 0 (far below base speed), I_pk = T / (1.5 p psi_m)
    k = 1
    w_m = veh.gear_ratio * v[k] / veh.r_tire
    T = P_ac[k] / w_m
    I = T / (1.5 * 5 * 0.127)
    conv = r["conventional"]
    assert conv.I_pk[k] == pytest.approx(I, rel=1e-12)
    wL = 5 * w_m * 0.838e-3
    v_d, v_q = -wL * I, 0.045 * I + 5 * w_m * 0.127
    V = math.hypot(v_d, v_q)
    m, cphi = V / 400.0, v_q / V  # i along q: cos phi = v_q/|v|
    inv = inverter_losses(sc.device("conventional_inverter"), I, m, cphi, 20e3, 800.0)
    P_fc = conv.P_fc[k]
    I_fc = sc.fuel_cell.I_for_power(P_fc)
    V_fc = float(sc.fuel_cell.V_fc(I_fc))
    bst = boost_losses(sc.device("boost"), I_fc, V_fc, 800.0, 20e3, 0.3e-3, 1.2e-3, ripple="mean")
    P_loss_k = sum(inv.values()) + sum(bst.values()) + 3 * (I / math.sqrt(2)) ** 2 * 0.045
    assert conv.P_loss[k] == pytest.approx(P_loss_k, rel=1e-9)
    # dual sample k=1: the same motor point; eqs. 6-9 for each inverter with the motor's m
    # (|v| over the half-sum of the DC voltages) and cos phi (printed reading "motor"), the
    # FC inverter at the stack's own voltage (from the FC curve at the delivered power)
    dual = r["dual_inverter"]
    assert dual.I_pk[k] == pytest.approx(I, rel=1e-12)
    V_fc_d = float(sc.fuel_cell.V_fc(sc.fuel_cell.I_for_power(dual.P_fc[k]))) if dual.P_fc[k] > 0 else sc.fuel_cell.V_fc(0.0)
    assert dual.V_fc[k] == pytest.approx(V_fc_d, rel=1e-6)
    V_bat_d = sc.battery.dual.V_oc
    m_d = V / (0.5 * (dual.V_fc[k] + V_bat_d))
    dev = sc.device("dual_inverter")
    inv_fc = inverter_losses(dev, I, m_d, cphi, 10e3, dual.V_fc[k])
    inv_bat = inverter_losses(dev, I, m_d, cphi, 10e3, V_bat_d)
    P_loss_d = sum(inv_fc.values()) + sum(inv_bat.values()) + 3 * (I / math.sqrt(2)) ** 2 * 0.045
    assert dual.P_loss[k] == pytest.approx(P_loss_d, rel=1e-9)
    assert dual.P_fc[k] == pytest.approx(dual.extra["P_fc_ac"][k] + sum(inv_fc.values()), rel=1e-9)
    # eq. 19 by explicit sums over the samples (trapezoid weights)
    for name in ("dual_inverter", "conventional"):
        s = r[name]
        wts = [0.5, 1.0, 1.0, 1.0, 0.5]
        out = sum(wts[i] * (s.P_dc[i] if r.P_ac[i] < 0 else r.P_ac[i]) for i in range(5))
        loss = sum(wts[i] * (s.P_loss[i] + s.P_cu[i]) for i in range(5))
        assert r.efficiency(name)["eta"] == pytest.approx(out / (out + loss), rel=1e-12)


# ---------------------------------------------------------------- voltage split
def test_chord_bounds_against_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(200):
        v_i, v_j = rng.uniform(-300, 300, 2)
        r_a, r_b = rng.uniform(50, 250, 2)
        c_min, c_max = chord_bounds(v_i, v_j, r_a, r_b)
        th = np.linspace(0, 2 * np.pi, 721)
        rr = np.linspace(0, 1, 101)[:, None]
        x, y = (r_a * rr * np.cos(th)).ravel(), (r_a * rr * np.sin(th)).ravel()
        inside = (x - v_i) ** 2 + (y - v_j) ** 2 <= r_b**2
        if not inside.any():
            assert math.hypot(v_i, v_j) > r_a + r_b - 2.0 or not np.isfinite(c_max)
            continue
        assert float(c_max) >= x[inside].max() - 1e-6
        assert float(c_max) <= x[inside].max() + 0.02 * r_a
        assert float(c_min) <= x[inside].min() + 1e-6
        assert float(c_min) >= x[inside].min() - 0.02 * r_a


def test_split_matches_dual_inverter_point_where_it_is_linear():
    rng = np.random.default_rng(2)
    w = rng.uniform(50, 600, 400)
    T = rng.uniform(-150, 250, 400)
    P = rng.uniform(0, 40e3, 400)
    V_fc = rng.uniform(260, 340, 400)
    ref = dual_inverter_point(MOTOR, w, T, P, V_fc, 400.0)
    sp = dual_split(MOTOR, w, T, P, V_fc, 400.0, 1.0, "curtail")
    ok = ref.feasible & ~ref.fc_limited & (ref.motor.I_pk > 0)
    assert ok.sum() > 50
    for a, b in ((sp.v_d_fc, ref.v_d_fc), (sp.v_q_fc, ref.v_q_fc), (sp.m_bat, ref.m_bat), (sp.m_fc, ref.m_fc),
                 (sp.P_fc_ac, ref.P_fc), (sp.P_bat_ac, ref.P_bat)):
        np.testing.assert_allclose(a[ok], b[ok], rtol=1e-9, atol=1e-6)
    # everywhere: the split is within both inverters' limits unless flagged
    good = ~sp.split_infeasible
    assert np.all(sp.m_fc[good] <= 1 + 1e-6) and np.all(sp.m_bat[good] <= 1 + 1e-6)
    # vectors add up to the motor voltage, eqs. (4)-(5)
    np.testing.assert_allclose(sp.v_d_fc + sp.v_d_bat, sp.v_d, atol=1e-9)
    np.testing.assert_allclose(sp.v_q_fc + sp.v_q_bat, sp.v_q, atol=1e-9)


def test_injection_at_standstill_and_light_load():
    # standstill: no torque, the FC must still deliver 3.5 kW into the winding
    sp = dual_split(MOTOR, 0.0, 0.0, 3500.0, 340.0, 400.0, 1.0, "inject")
    assert bool(sp.injected) and not bool(sp.fc_undeliverable)
    assert float(sp.i_q) == 0.0 and float(sp.i_d) < 0.0
    assert float(sp.P_fc_ac) == pytest.approx(3500.0, rel=1e-8)
    assert float(sp.I_pk) == pytest.approx(4 * 3500.0 / (3 * 340.0), rel=1e-6)  # m_fc = 1: I = 4P/(3 V_fc)
    assert float(sp.m_fc) <= 1 + 1e-6 and float(sp.m_bat) <= 1 + 1e-6
    # highway cruise: 20 kW at 5800 rpm needs much more than the torque current
    w = 5800 * np.pi / 30
    sp = dual_split(MOTOR, w, 30.0, 20e3, 300.0, 400.0, 1.0, "inject")
    assert bool(sp.fc_limited) and bool(sp.injected)
    assert float(sp.P_fc_ac) == pytest.approx(20e3, rel=1e-6)
    assert float(sp.I_pk) > 2 * float(sp.I_pk_torque)
    # curtail delivers less, keeps the torque current
    sc_ = dual_split(MOTOR, w, 30.0, 20e3, 300.0, 400.0, 1.0, "curtail")
    assert float(sc_.I_pk) == pytest.approx(float(sp.I_pk_torque)) and float(sc_.P_fc_ac) < 20e3
    assert float(sc_.P_fc_ac) == pytest.approx(float(sc_.P_fc_cap), rel=1e-9)


def test_boost_exact_continues_into_dcm_continuously(sc):
    dev = sc.device("boost")
    V_fc, V_o, f, L = 330.0, 800.0, 20e3, 0.3e-3
    I_b = 0.5 * V_fc * (1 - V_fc / V_o) / (L * f)  # CCM boundary
    lo = boost_losses_any(dev, I_b * (1 - 1e-7), V_fc, V_o, f, L, 1.2e-3, "exact")
    hi = boost_losses_any(dev, I_b * (1 + 1e-7), V_fc, V_o, f, L, 1.2e-3, "exact")
    for k in lo:
        assert float(lo[k]) == pytest.approx(float(hi[k]), rel=1e-5, abs=1e-4), k
    z = boost_losses_any(dev, 0.0, V_fc, V_o, f, L, 1.2e-3, "exact")
    assert all(float(v) == 0.0 for v in z.values())
    # DCM: no turn-on and no recovery loss
    d = boost_losses_any(dev, 0.3 * I_b, V_fc, V_o, f, L, 1.2e-3, "exact")
    assert float(d["D_rec"]) == 0.0 and float(d["T_sw"]) > 0.0


# ---------------------------------------------------------------- cycles
def test_supervisor_constraints_over_whole_cycles(sc, sc_inject, cycles):
    sup = sc.supervisor_params
    for scen, res in ((sc, cycles), (sc_inject, {c: run_cycle(sc_inject, c) for c in cycles})):
        for r in res.values():
            dt = np.concatenate(([1.0], np.diff(r.t)))
            for name in ("dual_inverter", "conventional"):
                s = r[name]
                p = s.p_fc_ref
                assert np.all(p >= sup.P_min) and np.all(p <= sup.P_rated) and np.all(p >= 0)
                assert np.all(np.abs(np.diff(p)) <= sup.dP_max * dt[1:] * (1 + 1e-12))
                # the reference is the supervisor's output for this demand, re-run here
                np.testing.assert_array_equal(p, run_supervisor(scen.supervisor_params, s.P_demand, _supervisor_dt(r.t))[0])
                assert np.all(s.P_fc >= 0.0) and np.all(s.P_fc <= sup.P_rated * (1 + 1e-9))
            # conventional: the stack follows the reference exactly
            np.testing.assert_array_equal(r["conventional"].P_fc, r["conventional"].p_fc_ref)
            d = r["dual_inverter"]
            if scen.supervisor.fc_limited == "inject":
                # the stack delivers its reference (constraints hold on the delivered power) except forced samples
                free = ~d.flags["fc_forced"]
                np.testing.assert_allclose(d.P_fc[free], d.p_fc_ref[free], rtol=1e-6)
                assert not d.flags["fc_undeliverable"].any()
                assert d.flags["fc_below_min"].sum() == 0
            else:
                # curtailed: the stack never delivers more than its reference (except forced samples)
                free = ~d.flags["fc_forced"]
                assert np.all(d.P_fc[free] <= d.p_fc_ref[free] * (1 + 1e-6) + 1e-6)


@pytest.mark.parametrize("policy", ["curtail", "inject"])
def test_energy_bookkeeping(sc, policy):
    scen = sc.with_overrides({"supervisor.fc_limited": policy})
    for c in ("highway", "urban"):
        r = run_cycle(scen, c, PRINTED_READINGS)  # rms copper: physical bookkeeping
        for name in ("dual_inverter", "conventional"):
            s = r[name]
            E = r.energies(name)
            # sources = shaft + losses (eq. 18), and losses = sum of components (these three
            # hold by the bookkeeping's definitions: they guard its sums, not its physics;
            # the dq-model checks below are the independent ones)
            assert E["balance_error"] == pytest.approx(0.0, abs=1e-6 * E["E_fc"])
            assert E["E_loss"] == pytest.approx(sum(v for k, v in E.items()
                                                    if k.startswith("E_loss_")), rel=1e-12)
            np.testing.assert_allclose(s.P_dc, r.P_ac + s.P_loss, rtol=1e-12)
        # per converter: dual FC inverter and battery inverter balances meet in the winding
        d = r["dual_inverter"]
        L = {k: sum(v.values()) for k, v in d.losses.items()}
        P_fc_ac = d.extra["P_fc_ac"]  # (P_fc = P_fc_ac + the FC inverter's loss: by hand in the tiny cycle)
        P_bat_ac = d.P_bat - L["inverter_bat"]
        # winding power = shaft + copper (3/2 R I_pk^2) incl. injection current
        P_e = P_fc_ac + P_bat_ac
        np.testing.assert_allclose(P_e, r.P_ac + 1.5 * 0.045 * d.I_pk**2, atol=0.05)
        # independently of the bookkeeping, from the dq model of the machine (the paper's
        # Table 2 values written here, not read from the code): the split's winding
        # voltage obeys v_d = R i_d - w_e L i_q, v_q = R i_q + w_e (L i_d + psi_m); the two
        # inverters' voltages add up to it; each inverter's AC power is 3/2 v.i; and the
        # torque 3/2 p psi_m i_q times the shaft speed is the shaft power
        R_s, L_s, psi_m, p = 0.045, 0.838e-3, 0.127, 5
        sp = d.extra["split"]
        w_e = p * r.omega_m
        np.testing.assert_allclose(sp.v_d, R_s * sp.i_d - w_e * L_s * sp.i_q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sp.v_q, R_s * sp.i_q + w_e * (L_s * sp.i_d + psi_m), rtol=0, atol=1e-9)
        np.testing.assert_allclose(sp.v_d_fc + sp.v_d_bat, sp.v_d, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sp.v_q_fc + sp.v_q_bat, sp.v_q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(P_fc_ac, 1.5 * (sp.v_d_fc * sp.i_d + sp.v_q_fc * sp.i_q), rtol=0, atol=1e-6)
        np.testing.assert_allclose(P_bat_ac, 1.5 * (sp.v_d_bat * sp.i_d + sp.v_q_bat * sp.i_q), rtol=0, atol=1e-6)
        np.testing.assert_allclose(1.5 * p * psi_m * sp.i_q * r.omega_m, r.P_ac, rtol=0, atol=1e-6)
        np.testing.assert_allclose(np.hypot(sp.i_d, sp.i_q), d.I_pk, rtol=1e-12)
        # copper loss of both drives: 3/2 R_s I_pk^2 of their own currents
        Lc = {k: sum(v.values()) for k, v in r["conventional"].losses.items()}
        np.testing.assert_allclose(L["motor"], 1.5 * R_s * d.I_pk**2, rtol=1e-12)
        np.testing.assert_allclose(Lc["motor"], 1.5 * R_s * r["conventional"].I_pk**2, rtol=1e-12)
        # conventional: FC - boost loss + battery = inverter DC input = shaft + inverter loss + copper
        cv = r["conventional"]
        Lc = {k: sum(v.values()) for k, v in cv.losses.items()}
        np.testing.assert_allclose(cv.P_fc - Lc["boost"] + cv.P_bat, r.P_ac + Lc["inverter"] + Lc["motor"],
                                   atol=1e-6)


def test_regenerative_braking_subtracts_loss(cycles):
    r = cycles["urban"]
    br = r.P_ac < 0
    for name in ("dual_inverter", "conventional"):
        s = r[name]
        np.testing.assert_allclose(-s.P_dc[br], -r.P_ac[br] - s.P_loss[br])
        assert np.all(-s.P_dc[br] < -r.P_ac[br])


def test_flags_and_voltage_split_in_default_run(cycles, sc_inject):
    for c, r in cycles.items():
        d = r["dual_inverter"]
        assert not d.flags["motor_infeasible"].any()
        assert not r["conventional"].flags["overmodulated"].any()
        # with the torque current only ("curtail"), braking at high speed would need the FC
        # inverter to absorb power; those samples over-modulate the battery inverter (flagged)
        om = d.flags["overmodulated"]
        assert np.all(r.P_ac[om] < 0.0)
        assert r.flag_summary("dual_inverter")["overmodulated"]["energy_share"] < 0.05
        mod = d.modulation
        assert np.all(mod["inverter_fc"]["m"] <= 1 + 1e-6)
        assert np.all(mod["inverter_bat"]["m"][~om] <= 1 + 1e-6)
        assert d.residual < 1e-3
        # with d-axis injection the dual drive stays linear everywhere
        ri = run_cycle(sc_inject, c)["dual_inverter"]
        assert not ri.flags["overmodulated"].any()
        assert np.all(ri.modulation["inverter_bat"]["m"] <= 1 + 1e-6)


def test_cycle_is_deterministic(sc):
    r1 = run_cycle(sc, "urban")
    r2 = run_cycle(sc, "urban")
    np.testing.assert_array_equal(r1["dual_inverter"].P_loss, r2["dual_inverter"].P_loss)


def test_run_cycle_argument_errors(sc):
    with pytest.raises(ScenarioError):
        run_cycle("paper", "urban")
    with pytest.raises(ScenarioError):
        run_cycle(sc, 3)
    with pytest.raises(ScenarioError):
        run_cycle(sc, "urban", readings={"motor_current": "rms"})


def test_regression_bounds_default(cycles):
    for c, r in cycles.items():
        eta_d = r.efficiency("dual_inverter")["eta"]
        eta_c = r.efficiency("conventional")["eta"]
        assert 0.5 < eta_c < eta_d < 1.0
    # highway more efficient than urban for both systems
    for s in ("dual_inverter", "conventional"):
        assert cycles["highway"].efficiency(s)["eta"] > cycles["urban"].efficiency(s)["eta"]
    # golden values of the analytic tier (printed reading): change only with a reason
    assert 100 * cycles["highway"].efficiency("dual_inverter")["eta"] == pytest.approx(97.60, abs=0.05)
    assert 100 * cycles["highway"].efficiency("conventional")["eta"] == pytest.approx(94.93, abs=0.05)
    assert 100 * cycles["urban"].efficiency("dual_inverter")["eta"] == pytest.approx(89.69, abs=0.05)
    assert 100 * cycles["urban"].efficiency("conventional")["eta"] == pytest.approx(84.47, abs=0.05)


def test_readings_move_in_the_expected_direction(sc, cycles):
    r0 = cycles["urban"]
    r_pk = run_cycle(sc, "urban", PRINTED_READINGS.replace(motor_current="peak"))
    for s in ("dual_inverter", "conventional"):
        assert r_pk.efficiency(s)["eta"] < r0.efficiency(s)["eta"]  # copper x2
        assert r0.efficiency(s, "once")["eta"] > r0.efficiency(s)["eta"]
        assert r0.efficiency(s, None, "recovered")["eta"] > r0.efficiency(s)["eta"]
    E_cu_pk = r_pk.energies("dual_inverter")["E_cu"]
    assert E_cu_pk == pytest.approx(2 * r0.energies("dual_inverter")["E_cu"], rel=1e-9)


# ---------------------------------------------------------------- outputs
@pytest.fixture(scope="module")
def table4(tmp_path_factory, sc):
    out = tmp_path_factory.mktemp("t4")
    return out, run_table4(out, sc)


def test_run_table4_files_and_keys(table4):
    out, d = table4
    j = json.loads((out / "table4.json").read_text())
    for key in ("highway", "urban", "paper", "tier", "assumptions", "energy_per_km_Wh", "readings_table",
                "sensitivity", "statements", "diagnostics", "factorial"):
        assert key in j, key
    assert j["tier"] == "analytic"
    assert j["paper"] == PAPER_TABLE4
    assert j["paper"]["highway"] == {"dual_inverter": 94.62, "conventional": 89.35}
    for c in ("highway", "urban"):
        assert set(j[c]) == {"dual_inverter", "conventional"}
        for s in ("dual_inverter", "conventional"):
            assert 50.0 < j[c][s] < 100.0
            assert j["energy_per_km_Wh"][c][s]["dc_input"] > 0
            assert j["statements"][c][s]["text"]
        assert j[c]["dual_inverter"] > j[c]["conventional"]
    assert "supervisor.P_min" in j["assumptions"]
    md = (out / "table4.md").read_text()
    for head in ("beside the paper", "Named readings", "Sensitivity", "Statements", "Diagnostics"):
        assert head in md
    names = {r["assumption"] for r in j["sensitivity"]}
    for a in ("supervisor.P_min [kW]", "supervisor.tau_f [s]", "supervisor.dP_max [kW/s]",
              "FC curve scale (N_cell/400)", "battery R_int dual/conv. [Ohm]"):
        assert a in names
    assert len(j["factorial"]) == 2 * 8 * 3 * 4  # policy x loss readings x dv/dt x eq. 19 readings


def test_table4_statements_are_consistent(table4):
    _, d = table4
    for c in ("highway", "urban"):
        for s in ("dual_inverter", "conventional"):
            st = d["statements"][c][s]
            lo, hi = st["range_over_readings"]
            assert lo <= d[c][s] <= hi
            n_within = sum(abs(f["eta"][c][s] - st["paper"]) <= 1.0 for f in d["factorial"])
            assert st["n_within_1pp"] == n_within and st["within_1pp_any"] == (n_within > 0)
            assert st["within_1pp_printed"] == (abs(d[c][s] - st["paper"]) <= 1.0)
            if not st["within_1pp_any"]:
                assert "cannot give" in st["text"]


def test_run_table4_rejects_other_tiers(tmp_path, sc):
    with pytest.raises(ParameterError, match="tier"):
        run_table4(tmp_path, sc, tier="simulated")


def test_run_fig7_writes_files(tmp_path, sc):
    d = run_fig7(tmp_path, sc)
    assert (tmp_path / "fig7.png").stat().st_size > 10_000
    j = json.loads((tmp_path / "fig7.json").read_text())
    for c in ("highway", "urban"):
        cyc = j["cycles"][c]
        assert len(cyc["t_s"]) == len(cyc["v_kmh"]) == len(cyc["P_loss_W"]["dual_inverter"])
        assert cyc["loss_energy_Wh"]["conventional"] > cyc["loss_energy_Wh"]["dual_inverter"] > 0
    assert d["cycles"]["urban"]["v_kmh"] == j["cycles"]["urban"]["v_kmh"]


# ---------------------------------------------------------------- Fig. 6 analytic
def test_fig6_point(sc):
    for rd in ("printed", "physical"):
        r = analytic_point_losses(sc, rd)
        op = r["operating_point"]
        assert op["dual_inverter"]["reachable"] and op["conventional"]["reachable"]
        assert op["dual_inverter"]["m_fc"] <= 1.0 and op["dual_inverter"]["m_bat"] <= 1.0
        assert op["dual_inverter"]["P_fc_ac_W"] + r["dual_inverter"]["component_totals"]["inverter_fc"] == \
            pytest.approx(50e3, rel=1e-6)
        for s in ("dual_inverter", "conventional"):
            tot = sum(sum(c.values()) for c in r[s]["components"].values())
            assert tot == pytest.approx(r[s]["total"], rel=1e-12)
            assert sum(r[s]["by_category"].values()) == pytest.approx(r[s]["total"], rel=1e-12)
        assert 1.0 < r["ratio"] < 2.0
        assert r["paper_ratio"] == PAPER_FIG6_RATIO == 1.4593
        json.dumps(r)
    # the conventional inverter's switching loss is the largest single item (paper, section 3C)
    r = analytic_point_losses(sc, "printed")
    sw_conv = r["conventional"]["components"]["inverter"]["T_sw"]
    assert sw_conv > max(v for c in r["dual_inverter"]["components"].values() for k, v in c.items() if k == "T_sw")


def test_fig6_ratio_sweep(sc):
    s = ratio_sweep(sc, np.arange(250.0, 3001.0, 250.0))
    ratio = np.array(s["ratio"])
    reach = np.array(s["reachable"])
    assert reach[0] and not reach[-1]
    assert np.all(np.diff(ratio) > 0)  # ratio rises with speed (less current, less copper)
    assert 1700 <= s["max_reachable_rpm"] <= 1760
    assert len(s["paper_ratio_speeds_rpm"]) == 1
    assert 1760 < s["paper_ratio_speeds_rpm"][0] < 2200
    assert not s["paper_ratio_reachable"]
    # the scenario point lies on the sweep
    p = analytic_point_losses(sc, "printed")
    k = s["speed_rpm"].index(1500.0)
    assert ratio[k] == pytest.approx(p["ratio"], rel=2e-3)
    with pytest.raises(ScenarioError):
        ratio_sweep(sc, [0.0, 100.0])
    with pytest.raises(ScenarioError):
        analytic_point_losses(sc, "nonsense")


def test_overflowing_cycle_names_the_keys_without_warnings(sc):
    """A DriveCycle passed directly bypasses the scenario's bounds: eqs. 15-17 overflow and
    run_cycle names the keys involved (no RuntimeWarning, no anonymous 'must be finite')."""
    import warnings

    cyc = DriveCycle("huge", np.array([0.0, 1.0, 2.0]), np.array([0.0, 1e200, 0.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ScenarioError, match=r"run_cycle \(huge\): .*overflows.*cycles\.\*"):
            run_cycle(sc, cyc)


def test_a_drivetrain_model_failure_is_a_scenario_error(sc):
    """A battery too weak for the cycle: the ScenarioError naming the cycle and system
    (this path once raised a NameError for the missing ParameterError import)."""
    from pwlsim import ScenarioError

    with pytest.raises(ScenarioError, match="run_cycle .*dual_inverter.*maximum deliverable power"):
        run_cycle(sc.with_overrides({"battery.R_int_dual": 10.0}), "urban")


def test_the_loss_factor_needed_for_the_paper_gives_the_paper(cycles):
    """Table 4's diagnostic factors, put back into eq. 19, give the paper's numbers (the
    printed braking reading counts the braking power P_ac + P_loss as output, so the
    factor is not L_needed / L with the output held fixed: 1.98 instead of 2.06 on the
    urban conventional cycle)."""
    from pwlsim.studies._table4 import PAPER_TABLE4, _scale_needed, _scaled_eta

    for c, r in cycles.items():
        for s in ("dual_inverter", "conventional"):
            cats = {q for d in r[s].losses.values() for q in d} | {"copper"}
            k = _scale_needed(r, s, cats, PAPER_TABLE4[c][s])
            assert k > 1.0
            assert _scaled_eta(r, s, dict.fromkeys(cats, k)) == pytest.approx(PAPER_TABLE4[c][s], abs=1e-6)
            ksw = _scale_needed(r, s, {"T_sw", "D_rec"}, PAPER_TABLE4[c][s])
            if ksw is not None:
                assert _scaled_eta(r, s, {"T_sw": ksw, "D_rec": ksw}) == pytest.approx(PAPER_TABLE4[c][s], abs=1e-6)
    assert _scaled_eta(cycles["urban"], "conventional", {}) == pytest.approx(
        100 * cycles["urban"].efficiency("conventional")["eta"], rel=1e-12)


def test_table4_diagnostic_factors_reproduce_the_paper(table4, cycles):
    """run_table4's own diagnostics (loss_scale_needed, extra_loss_needed_Wh), put back
    into eq. 19 of the same runs, give the paper's Table 4 numbers."""
    from pwlsim.studies._table4 import PAPER_TABLE4, _scaled_eta

    _, d = table4
    diag = d["diagnostics"]
    for c, r in cycles.items():
        for s in ("dual_inverter", "conventional"):
            k = diag["loss_scale_needed"][c][s]
            cats = {q for dd in r[s].losses.values() for q in dd} | {"copper"}
            assert _scaled_eta(r, s, dict.fromkeys(cats, k)) == pytest.approx(PAPER_TABLE4[c][s], abs=1e-6)
            e = r.efficiency(s)
            assert diag["extra_loss_needed_Wh"][c][s] == pytest.approx(
                (k - 1) * (e["E_loss_inv"] + e["E_loss_motor"]) / 3600.0)


def test_table4_statements_name_the_sources_energy(table4, cycles):
    """Eq. 19 counts FC and battery energy alike: the statements say how much each system
    drew from each over the cycle (from the runs' own energies)."""
    _, d = table4
    for c, r in cycles.items():
        for s in ("dual_inverter", "conventional"):
            E = r.energies(s)
            src = d["diagnostics"]["source_energy_Wh"][c][s]
            assert src["E_fc"] == pytest.approx(E["E_fc"] / 3600) and src["E_bat"] == pytest.approx(E["E_bat"] / 3600)
            assert f"FC {E['E_fc'] / 3600:.0f} Wh, battery {E['E_bat'] / 3600:+.0f} Wh net" in d["statements"][c][s]["text"]
            other = "conventional" if s == "dual_inverter" else "dual_inverter"
            e_o = r.energies(other)["E_bat"] / 3600
            same = abs(e_o - E["E_bat"] / 3600) <= 0.5 + 1e-3 * max(abs(e_o), abs(E["E_bat"] / 3600))
            # whether the two end at the same charge is said from the two numbers
            assert ("do not end the cycle at the same battery charge" in d["statements"][c][s]["text"]) == (not same)
            if not same:
                assert f"({e_o:+.0f} Wh for the other)" in d["statements"][c][s]["text"]


def test_fixed_point_converges_and_warns_when_it_cannot(sc, monkeypatch):
    """The battery / FC-voltage fixed point runs to its tolerance (the scenario's dual drive
    needs 9-11 passes; 8 used to end at a 2e-5 W change, unflagged) and an unconverged
    loop raises AccuracyWarning naming the system."""
    import warnings

    import pwlsim.studies._cycle as cyc_mod
    from pwlsim import AccuracyWarning

    sc_r = sc.with_overrides({"battery.R_int_conventional": 0.05})
    with warnings.catch_warnings():
        warnings.simplefilter("error", AccuracyWarning)
        r = run_cycle(sc_r, "highway")
    for name in ("dual_inverter", "conventional"):
        assert 0.0 <= r[name].residual <= cyc_mod._TOL_W, name
    monkeypatch.setattr(cyc_mod, "_N_ITER", 2)
    with pytest.warns(AccuracyWarning) as rec:
        run_cycle(sc_r, "highway")
    msgs = " ".join(str(w.message) for w in rec)
    assert "dual_inverter drive cycle" in msgs and "conventional drive cycle" in msgs


def test_table4_no_pi_diagnostic_scales_only_the_inverters(table4, cycles):
    """Dropping the 1/pi of eqs. 8-9 multiplies the inverters' switching losses by pi; the
    boost's switching terms have no 1/pi and stay (they were scaled too: 88.81 / 73.11 %
    instead of 90.70 / 74.77 % for the conventional drive). Eq. 19 by hand from the runs."""
    from pwlsim.studies import eq19_efficiency

    _, d = table4
    for c, r in cycles.items():
        for s in ("dual_inverter", "conventional"):
            S = r[s]
            P_loss = 0.0
            for comp, cats in S.losses.items():
                for q, v in cats.items():
                    P_loss = P_loss + (np.pi if comp in ("inverter", "inverter_fc", "inverter_bat")
                                       and q in ("T_sw", "D_rec") else 1.0) * v
            eta = 100 * eq19_efficiency(r.P_ac, r.P_ac + P_loss, P_loss, S.P_cu, r.weights,
                                        r.readings.copper_in_eq19, r.readings.braking_output)["eta"]
            assert d["diagnostics"]["no_pi_in_eqs_8_9"][c][s] == pytest.approx(eta, abs=1e-9), (c, s)
    assert "boost" in cycles["highway"]["conventional"].losses


def test_eq19_undefined_cycles_are_refused(sc):
    """A cycle that brakes more than it drives (eq. 19's signed output <= 0: eta came out
    1.09 / 1.13) or never moves (eta NaN, per-km energies 0/0) is a ScenarioError."""
    t = np.arange(20.0)
    brake = DriveCycle("brake", t, np.concatenate([np.full(3, 25.0), np.linspace(25.0, 0.0, 15), np.zeros(2)]))
    with pytest.raises(ScenarioError, match=r"brake, dual_inverter\).*E_out = -.*brakes more than it drives"):
        run_cycle(sc, brake)
    r = run_cycle(sc, brake, PRINTED_READINGS.replace(braking_output="recovered"))
    for s in ("dual_inverter", "conventional"):
        assert 0.0 < r.efficiency(s)["eta"] < 1.0
    with pytest.raises(ScenarioError, match="stand.*covers no distance"):
        run_cycle(sc, DriveCycle("stand", t, np.zeros(20)))
