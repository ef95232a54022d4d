"""PMSM inverter against ngspice (issue 3 "Show" item; issue 7 peer netlist).

Circuit: 800 V DC link, ideal two-level ``ThreePhaseInverter`` (no dead time),
``PMSM('M', ('a','b','c'), PMSMParams(), n_rpm)`` at constant speed, open-loop
natural-sampled ``SPWM3`` at 20 kHz with the reference of the i_d = 0, 50 kW
steady-state dq point (m and theta0 as in tests/test_machines_pmsm.py) and the
initial phase currents of that point (``x0``, so the run is in steady state from
t = 0). The same circuit is exported by :func:`pwlsim.spice.export_spice`
(back-EMFs as ``SIN`` sources, ``IC=`` on the phase inductors, ``UIC``).

Settings: 3 electrical periods (9 ms at 4000 rpm, 24 ms at 1500 rpm); pwlsim
dt = 1 us; ngspice 39 ``.tran 2e-8 t_end 0 2e-7 UIC`` (dt_max = 0.2 us, at least
250 points per 50 us carrier period) with the exporter's defaults ``.options
RELTOL=1e-6 ABSTOL=1e-12 VNTOL=1e-9 METHOD=gear MAXORD=2 PIVREL=1``, switches
RON = 1e-5 / ROFF = 1e4 ohm, near-ideal junction diodes, comparator gain
k_gate = 1e3, star-point leak r_float = 1e6 ohm; ngspice runs ~0.6 s (4000 rpm)
and ~1.7 s (1500 rpm). Measure: normalised RMS difference of each phase current
over the 3 whole electrical periods, ngspice linearly interpolated onto pwlsim's
grid. Required <= 1 %; achieved ~1e-5 (4000 rpm) to ~3e-5 (1500 rpm), limited by
ngspice's edge placement (each switch changes state at the first time point past
its threshold; the steep gate bounds that to ~1 ns) and the exporter's r_on drop
(1 mV at 100 A). With a unit comparator gain the edges were up to dt_max late
and the NRMS was ~2e-3 (the volt-second errors integrate in L_s, L/R = 19 ms);
the second bound below guards that.
"""

import math
import re
import shutil

import numpy as np
import pytest

from helpers import nrms, period_window
from pwlsim import simulate
from pwlsim.circuit import Circuit, ThreePhaseInverter, VoltageSource
from pwlsim.control import SPWM3
from pwlsim.machines import PMSM, PMSMParams
from pwlsim.spice import SPICE_DEFAULTS, export_spice, run_ngspice

HAVE_NGSPICE = shutil.which("ngspice") is not None
needs_ngspice = pytest.mark.skipif(not HAVE_NGSPICE, reason="ngspice is not installed (CI installs it: apt-get install ngspice)")

MOTOR = PMSMParams()
U_DC = 800.0
F_C = 20e3
DT = 1e-6  # pwlsim step [s]
DT_MAX = 2e-7  # ngspice maximum step [s]
N_PERIODS = 3
PROBES = ["I(M.La)", "I(M.Lb)", "I(M.Lc)"]


def _r1(n_rpm, P=50e3):
    """Circuit, SPWM3 control, x0 and electrical period of the i_d = 0 steady state at power P."""
    w = MOTOR.p * n_rpm * 2 * np.pi / 60
    # 1.5 (R i_q^2 + w psi i_q) = P; v_d = -w L i_q, v_q = R i_q + w psi
    a, b = 1.5 * MOTOR.R_s, 1.5 * w * MOTOR.psi_m
    i_q = (-b + np.sqrt(b * b + 4 * a * P)) / (2 * a)
    v_d, v_q = -w * MOTOR.L_q * i_q, MOTOR.R_s * i_q + w * MOTOR.psi_m
    m = np.hypot(v_d, v_q) / (U_DC / 2)
    M = PMSM("M", ("a", "b", "c"), MOTOR, n_rpm)
    c = Circuit("r1").add(VoltageSource("Vdc", "p", "0", value=U_DC))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c")).add(M)
    ctl = [SPWM3("inv", F_C, m, w / (2 * np.pi), theta0=np.arctan2(v_q, v_d))]
    return c, ctl, M.steady_phase_currents(0.0, i_q), 2 * np.pi / w, M


def test_export_pmsm_sources_initial_currents_and_star_leak():
    c, ctl, x0, T_e, M = _r1(4000.0)
    txt = export_spice(c, ctl, N_PERIODS * T_e, DT_MAX, probes=PROBES, x0=x0)
    lines = txt.splitlines()
    # back-EMF e_x = -w psi sin(theta - x 2pi/3) = w psi sin(theta + pi - x 2pi/3)
    for k, ph in enumerate("abc"):
        (src,) = [ln for ln in lines if ln.startswith("V") and f"_m_e{ph} " in ln]
        vo, va, f, td, th, deg = (float(v) for v in src.split("SIN(")[1].rstrip(")").split())
        assert (vo, td, th) == (0.0, 0.0, 0.0)
        assert va == pytest.approx(M.omega_e * MOTOR.psi_m, rel=1e-12)
        assert f == pytest.approx(M.omega_e / (2 * math.pi), rel=1e-12)
        assert deg == pytest.approx(math.degrees(math.pi - k * 2 * math.pi / 3), abs=1e-9)
        # the phase inductor starts at the steady-state phase current
        (ind,) = [ln for ln in lines if re.match(rf"L\d+_m_l{ph} ", ln)]
        assert ind.split()[3] == repr(MOTOR.L_d)
        assert float(ind.split("IC=")[1]) == pytest.approx(x0[k], abs=1e-12)
    assert ".tran 2e-08" in txt and " UIC" in txt
    # the isolated star point (with the back-EMF nodes) has no path to ground but the
    # inductors: it gets the r_float leak that keeps ngspice's Newton iteration well posed
    (leak,) = [ln for ln in lines if ln.startswith("R") and "float_" in ln]
    assert leak.split()[2] == "0" and float(leak.split()[3]) == SPICE_DEFAULTS["r_float"]
    assert export_spice(c, ctl, T_e, DT_MAX, x0=x0, r_float=0).count("float_") == 0


@needs_ngspice
@pytest.mark.parametrize("n_rpm", [4000.0, 1500.0])
def test_ngspice_pmsm_open_loop_spwm(n_rpm):
    c, ctl, x0, T_e, _ = _r1(n_rpm)
    t_end = N_PERIODS * T_e
    r = simulate(c, t_end=t_end, dt=DT, controls=ctl, probes=PROBES, x0=x0)
    out = run_ngspice(export_spice(c, ctl, t_end, DT_MAX, probes=PROBES, x0=x0), PROBES, timeout=120)
    win = period_window(r.t, 0.0, T_e, N_PERIODS)
    ys = {}
    for p in PROBES:
        ts, y = out[p]
        assert ts[-1] == pytest.approx(t_end, rel=1e-9)
        ys[p] = np.interp(r.t, ts, y)
        err = nrms(ys[p][win], r[p][win])
        assert err <= 1e-2, p  # the requirement
        assert err <= 1e-3, p  # regression guard: exact-instant gate edges (see module docstring)
    # the star point's only zero-sequence path in the netlist is the r_float leak
    assert np.max(np.abs(ys["I(M.La)"] + ys["I(M.Lb)"] + ys["I(M.Lc)"])) < 1e-2
    assert r.stats["events"] > 2000



@needs_ngspice
def test_ngspice_open_winding_between_two_isolated_sources():
    """The dual-inverter topology: an open-winding PMSM between a grounded (300 V) and a
    floating (400 V) inverter, both open-loop SPWM3 at 10 kHz, carriers a quarter
    period apart (tests/test_machines_pmsm.py). In ngspice the floating side and the
    winding get the r_float leak to ground. Achieved NRMS ~9e-5 (I(M.La)) and
    ~4e-5 (I(M.Lb)) over 10 ms from rest."""
    M = PMSM("M", ("a1", "b1", "c1", "a2", "b2", "c2"), MOTOR, 2000.0)
    c = Circuit("dual").add(VoltageSource("Vfc", "pf", "0", value=300.0))
    c.add(VoltageSource("Vbat", "pb", "nb", value=400.0))
    c.add(ThreePhaseInverter("invf", "pf", "0", "a1", "b1", "c1"))
    c.add(ThreePhaseInverter("invb", "pb", "nb", "a2", "b2", "c2")).add(M)
    f_e = M.omega_e / (2 * np.pi)
    ctl = [SPWM3("invf", 10e3, 0.6, f_e, theta0=1.8), SPWM3("invb", 10e3, 0.6, f_e, theta0=1.8 + np.pi, t_c0=0.25 / 10e3)]
    probes = ["I(M.La)", "I(M.Lb)"]
    r = simulate(c, t_end=0.01, dt=DT, controls=ctl, probes=probes)
    out = run_ngspice(export_spice(c, ctl, 0.01, DT_MAX, probes=probes), probes, timeout=300)
    for p in probes:
        ts, y = out[p]
        assert ts[-1] == pytest.approx(0.01, rel=1e-9)
        assert np.max(np.abs(r[p])) > 10.0  # it drives current
        assert nrms(np.interp(r.t, ts, y), r[p]) <= 1e-3, p


def test_cli_export_spice_of_a_pmsm_drive_file(tmp_path, capsys):
    from pwlsim.cli import main

    c, ctl, x0, T_e, M = _r1(4000.0)
    s = ctl[0]
    toml = f"""
name = "r1"
probes = ["I(M.La)"]
[[components]]
type = "voltage_source"
name = "Vdc"
nodes = ["p", "0"]
value = {U_DC}
[[components]]
type = "inverter3"
name = "inv"
nodes = ["p", "0", "a", "b", "c"]
[[components]]
type = "pmsm"
name = "M"
terminals = ["a", "b", "c"]
p = {MOTOR.p}
R_s = {MOTOR.R_s}
L_s = {MOTOR.L_d}
psi_m = {MOTOR.psi_m}
n_rpm = 4000.0
[[controls]]
type = "spwm3"
inverter = "inv"
f_c = {s.f_c}
m = {s.m}
f_e = {s.f_e}
theta0 = {s.theta0}
[simulation]
t_end = {T_e}
dt = 1e-6
"""
    (tmp_path / "r1.toml").write_text(toml)
    out = tmp_path / "r1.cir"
    assert main(["export-spice", str(tmp_path / "r1.toml"), "--dt-max", "2e-7", "--out", str(out)]) == 0
    assert "ngspice netlist of 'r1'" in capsys.readouterr().out
    # the same netlist as export_spice() of the Python circuit (zero initial state)
    assert out.read_text() == export_spice(c, ctl, T_e, DT_MAX, probes=["I(M.La)"])
    assert main(["export-spice", str(tmp_path / "r1.toml"), "--dt-max", "2e-7", "--out", str(tmp_path / "no" / "x.cir")]) == 2
    assert "does not exist" in capsys.readouterr().err
