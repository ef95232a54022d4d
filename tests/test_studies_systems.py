"""Both drivetrains settle in closed loop at the paper's 50 kW point (issue 3), Fig. 5 metrics."""

import json

import numpy as np
import pytest

from pwlsim.scenario import load_scenario
from pwlsim.studies import count_levels, phase_metrics, run_fig5


@pytest.fixture(scope="module")
def fig5(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig5")
    res = run_fig5(out, load_scenario(), t_end=0.05, dt=1e-6, n_periods=2)
    return out, res


@pytest.mark.parametrize("system", ["conventional", "dual_inverter"])
def test_closed_loop_reaches_the_50kW_point(fig5, system):
    _, res = fig5
    r = res[system]
    assert r["p_fc_W"] == pytest.approx(50e3, rel=1e-2)
    assert r["torque_Nm"] == pytest.approx(r["torque_ref_Nm"], rel=1e-2)
    assert abs(r["energy_audit_relative_residual"]) < 1e-6
    # the fundamental carries the torque current: I_pk = T / (1.5 p psi_m)
    assert r["i_fundamental_A"] == pytest.approx(280.9 / (1.5 * 5 * 0.127), rel=1e-2)


def test_fig5_levels_and_files(fig5):
    out, res = fig5
    assert res["conventional"]["voltage_levels"] == 5  # 0, ±u/3, ±2u/3 of a two-level inverter
    # two different DC voltages (FC ~275 V, battery 400 V): more than the 9 levels of equal ones
    assert res["dual_inverter"]["voltage_levels"] > 9
    data = json.loads((out / "fig5.json").read_text())
    for key in ("voltage_levels", "i_fundamental_A", "i_ripple_rms_A", "p_fc_W", "f_sw_Hz"):
        assert key in data["conventional"] and key in data["dual_inverter"]
    assert data["ripple_ratio"] == pytest.approx(
        data["dual_inverter"]["i_ripple_rms_A"] / data["conventional"]["i_ripple_rms_A"])
    assert (out / "fig5.png").stat().st_size > 10_000 and (out / "fig5.h5").exists()


def test_count_levels_and_phase_metrics_on_synthetic_signals():
    v = np.repeat([0.0, 100.0, 200.0, 100.0, 0.0, -100.0], 1000) + 0.1 * np.sin(np.arange(6000))
    assert count_levels(v, tol=5.0)[0] == 4
    t = np.linspace(0, 0.02, 20001)
    i = 3.0 + 10 * np.cos(2 * np.pi * 100 * t + 0.3) + 0.5 * np.sin(2 * np.pi * 5000 * t)
    i1, rip, n = phase_metrics(t, i, 100.0)
    assert n == 2
    assert i1 == pytest.approx(10.0, rel=1e-3)
    assert rip == pytest.approx(0.5 / np.sqrt(2), rel=1e-2)


@pytest.mark.parametrize("build_name", ["build_conventional", "build_dual_inverter"])
def test_in_kernel_supervisor_drives_the_fc_reference(build_name):
    """The supervisor block (same supervisor_step as the cycle model) in closed loop:
    starting from 20 kW, the FC reference rises no faster than dP_max, stays within
    [P_min, P_rated], and the measured FC power follows it."""
    import pwlsim.studies as st
    from pwlsim import simulate

    sc = load_scenario().with_overrides({"supervisor.tau_f": 0.01, "supervisor.dP_max": 2e5})
    s = getattr(st, build_name)(sc, p_fc=20e3, supervisor=True)
    r = simulate(s.circuit, t_end=0.04, dt=1e-6, controls=s.controls, probes=[s.v_phase_probe], decimation=20)
    ref = r["bus:sup.P_fc_ref"]
    dt = np.diff(r.t)
    assert np.all(np.diff(ref) <= 2e5 * (dt + 1e-3) + 1e-6)  # ramp limit (one supervisor sample of slack)
    assert ref.min() >= sc.supervisor.P_min - 1e-9 and ref.max() <= sc.fuel_cell.P_rated + 1e-9
    assert ref[-1] > 20e3 + 0.5 * 2e5 * 0.02  # it rose towards the ~50 kW demand
    v_fc = r["V(fc)" if "conventional" in build_name else "V(pf)"]
    p_fc = v_fc * r["I(Dfc)"]
    last = r.t >= r.t[-1] - 0.004  # half an electrical period of averaging at 1500 rpm
    assert np.mean(p_fc[last]) == pytest.approx(np.mean(ref[last]), rel=0.03)
    assert abs(r.energy["relative_residual"]) < 1e-6


def test_fc_source_stays_on_its_curve_at_light_load():
    """At 3.5 kW the operating current (~10 A) sits at the PWL breakpoint of the steep
    activation region; the sampled Thevenin source must keep the terminal voltage on
    the polarization curve (it ran away to ~388 V with the local-segment resistance). The
    boost is in discontinuous conduction there: its controller regulates the period-average
    current, so the stack delivers the 3.5 kW (regulating the on-interval's centre sample it
    settled at ~63 % of it; 30 ms, before the stack's RC had settled, hid that)."""
    from pwlsim import simulate
    from pwlsim.studies import build_conventional

    sc = load_scenario()
    s = build_conventional(sc, p_fc=3.5e3)
    r = simulate(s.circuit, t_end=0.12, dt=1e-6, controls=s.controls, probes=["V(fc)"], decimation=10)
    last = r.t > 0.11
    i_fc = np.maximum(r["I(Dfc)"][last], 0.0)
    v_fc = r["V(fc)"][last]
    assert np.mean(v_fc * i_fc) == pytest.approx(3.5e3, rel=5e-3)
    # on the stack's piecewise-linear curve (the circuit's model; in the first segment
    # the chord lies up to ~1 % above the smooth polarization curve)
    assert np.mean(v_fc) == pytest.approx(np.mean(sc.fuel_cell.pwl().V(i_fc)), rel=1e-3)
    assert np.mean(v_fc) == pytest.approx(np.mean(sc.fuel_cell.V_fc(i_fc)), rel=2e-2)
