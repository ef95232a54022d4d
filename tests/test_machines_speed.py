"""Variable speed: speed-driven back-EMF sources, imposed speed profiles, mechanical model."""

import numpy as np
import pytest

from pwlsim import ParameterError, simulate
from pwlsim.circuit import Circuit, ThreePhaseInverter, VoltageSource
from pwlsim.control import FOC, SPWM3, MechanicalLoad, SpeedProfile
from pwlsim.machines import PMSM, PMSMParams, dq_transform

MOTOR = PMSMParams()


def _drive(M, u_dc=800.0):
    return Circuit("vs").add(VoltageSource("Vdc", "p", "0", value=u_dc)).add(
        ThreePhaseInverter("inv", "p", "0", "a", "b", "c")).add(M)


def test_speed_driven_sources_at_constant_speed_equal_the_constant_model():
    out = []
    for sig in ("", "M.w_e"):
        M = PMSM("M", ("a", "b", "c"), MOTOR, 4000.0, speed_signal=sig)
        r = simulate(_drive(M), t_end=0.005, dt=1e-6, controls=[SPWM3("inv", 20e3, 0.87, M.omega_e / (2 * np.pi), theta0=1.79)],
                     probes=["I(M.La)"])
        out.append(r["I(M.La)"])
    assert np.max(np.abs(out[0] - out[1])) < 1e-9


def test_speed_ramp_with_foc():
    M = PMSM("M", ("a", "b", "c"), MOTOR, 1000.0, speed_signal="M.w_e")
    r = simulate(_drive(M), t_end=0.06, dt=1e-6, decimation=5, probes=["V(M:a,M.n)"],
                 controls=[SpeedProfile(M, (0.0, 0.05), (1000.0, 3000.0)), FOC("inv", M, 0.0, 100.0, 20e3, 800.0)])
    w_end = 3000.0 * MOTOR.p * 2 * np.pi / 60
    assert r["bus:M.w_e"][-1] == pytest.approx(w_end, rel=1e-12)
    # the controller's angle is the machine's: the true dq current tracks the reference
    theta = r["bus:M.w_e.theta"] + r["bus:M.w_e"] * (r.t - r["bus:M.w_e.t"])
    i_d, i_q = dq_transform(theta, r["I(M.La)"], r["I(M.Lb)"], r["I(M.Lc)"])
    late = r.t > 0.052
    assert np.mean(i_q[late]) == pytest.approx(100.0, rel=1e-3)
    assert abs(np.mean(i_d[late])) < 0.2
    # back-EMF amplitude follows the speed: psi_m * omega_e after the ramp
    assert np.max(np.abs(r["V(M:a,M.n)"][late])) == pytest.approx(MOTOR.psi_m * w_end, rel=1e-3)
    # and during the ramp it is lower (1000 -> 3000 rpm)
    early = r.t < 0.005
    assert np.max(np.abs(r["V(M:a,M.n)"][early])) < 0.5 * MOTOR.psi_m * w_end
    assert abs(r.energy["relative_residual"]) < 1e-9


def test_mechanical_model_integrates_the_torque():
    J = 0.05
    M = PMSM("M", ("a", "b", "c"), MOTOR, 500.0, speed_signal="M.w_e")
    r = simulate(_drive(M), t_end=0.04, dt=1e-6, decimation=1, probes=[],
                 controls=[FOC("inv", M, 0.0, 100.0, 20e3, 800.0), MechanicalLoad(M, J, "inv.i_q", f_s=10e3)])
    w_m = r["bus:M.w_e"] / MOTOR.p
    T_e = 1.5 * MOTOR.p * MOTOR.psi_m * r["bus:inv.i_q"]
    expected = w_m[0] + np.trapezoid(T_e, r.t) / J
    assert w_m[-1] == pytest.approx(expected, rel=2e-3)
    assert w_m[-1] > 2.2 * w_m[0]  # it accelerated: ~1900 rad/s^2 for 40 ms from 52 rad/s (-> ~128)


def test_speed_blocks_validate():
    M = PMSM("M", ("a", "b", "c"), MOTOR, 500.0)
    with pytest.raises(ParameterError, match="speed_signal"):
        SpeedProfile(M, (0.0, 1.0), (0.0, 100.0))
    Ms = PMSM("M", ("a", "b", "c"), MOTOR, 500.0, speed_signal="w")
    with pytest.raises(ParameterError, match="increasing"):
        SpeedProfile(Ms, (0.0, 0.0), (0.0, 100.0))
    with pytest.raises(ParameterError, match="J"):
        MechanicalLoad(Ms, -1.0, "inv.i_q")


def test_current_reference_profile_with_speed_profile():
    """A drive-cycle-like run: speed and torque-current references both follow profiles."""
    from pwlsim.control import SignalProfile

    M = PMSM("M", ("a", "b", "c"), MOTOR, 800.0, speed_signal="M.w_e")
    ctl = [SpeedProfile(M, (0.0, 0.03), (800.0, 1600.0)),
           SignalProfile("iq_ref", (0.0, 0.01, 0.011, 0.03), (50.0, 50.0, 150.0, 150.0)),
           FOC("inv", M, 0.0, 0.0, 20e3, 800.0, i_q_ref_signal="iq_ref")]
    r = simulate(_drive(M), t_end=0.03, dt=1e-6, decimation=10, probes=[], controls=ctl)
    iq = r["bus:inv.i_q"]
    # tracking during the speed ramp (the PI integrators follow the ramping back-EMF)
    assert np.mean(iq[(r.t > 0.006) & (r.t < 0.0095)]) == pytest.approx(50.0, rel=1e-2)
    assert np.mean(iq[r.t > 0.02]) == pytest.approx(150.0, rel=1e-2)
    assert abs(r.energy["relative_residual"]) < 1e-9
    with pytest.raises(ParameterError, match="increasing"):
        SignalProfile("x", (0.0, 0.0), (1.0, 2.0))


def test_long_profiles_interpolate_like_numpy():
    """A drive-cycle-length profile (thousands of points, found by bisection)."""
    from numba import njit

    from pwlsim.kernel._drive import interp_hold

    interp = njit(lambda ts, vs, t: interp_hold(ts, vs, t))
    rng = np.random.default_rng(7)
    ts = np.cumsum(rng.uniform(0.1, 2.0, 2000))
    vs = rng.normal(size=2000)
    for t in np.concatenate((rng.uniform(ts[0] - 5, ts[-1] + 5, 3000), ts[:50], [ts[0], ts[-1]])):
        assert interp(ts, vs, t) == pytest.approx(float(np.interp(t, ts, vs)), abs=1e-12)


def test_pulse_inhibit_at_standstill_then_restart():
    """FOC(pulse_inhibit=True): no switching while the machine stands still with zero
    references; tracking after the start is that of the uninhibited controller."""
    from pwlsim.control import SignalProfile

    out = {}
    for inhibit in (False, True):
        M = PMSM("M", ("a", "b", "c"), MOTOR, 0.0, speed_signal="M.w_e")
        ctl = [SpeedProfile(M, (0.0, 0.01, 0.03), (0.0, 0.0, 600.0)),
               SignalProfile("iq_ref", (0.0, 0.01, 0.0101, 0.03), (0.0, 0.0, 80.0, 80.0)),
               FOC("inv", M, 0.0, 0.0, 20e3, 800.0, i_q_ref_signal="iq_ref", pulse_inhibit=inhibit)]
        out[inhibit] = simulate(_drive(M), t_end=0.03, dt=1e-6, decimation=10, probes=[], controls=ctl)
    r0, r1 = out[False], out[True]
    assert np.sum(r0.events[:, 0] < 0.0099) > 1000  # the plain controller switches at standstill
    assert np.sum(r1.events[:, 0] < 0.0099) == 0  # inhibited: every gate stays off
    late = r1.t > 0.02
    assert np.mean(r1["bus:inv.i_q"][late]) == pytest.approx(80.0, rel=1e-2)
    assert np.mean(r1["bus:inv.i_q"][late]) == pytest.approx(np.mean(r0["bus:inv.i_q"][late]), rel=2e-3)
    with pytest.raises(ParameterError, match="pulse_inhibit"):
        FOC("inv", PMSM("M", ("a", "b", "c"), MOTOR, 0.0), 0.0, 0.0, 20e3, 800.0, pulse_inhibit=1)
