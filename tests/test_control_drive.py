"""Parameter checks and degenerate measurements of the drive blocks (pwlsim.control._drive).

Bad input is a ParameterError naming the block and the parameter, at construction;
a measurement the controllers cannot use (an empty DC link) saturates, never a
traceback or NaN.
"""

import numpy as np
import pytest

from pwlsim import ParameterError, simulate
from pwlsim.circuit import Capacitor, Circuit, HalfBridge, Inductor, Resistor, ThreePhaseInverter, VoltageSource
from pwlsim.control import FOC, BoostCurrentControl, DualInverterControl, SignalProfile, SpeedProfile
from pwlsim.kernel._drive import U_DC_MIN_REL, dual_sample, foc_sample
from pwlsim.machines import PMSM, PMSMParams

MOTOR = PMSMParams()
M3 = PMSM("M", ("a", "b", "c"), MOTOR, 1500.0)
M6 = PMSM("M", ("a1", "b1", "c1", "a2", "b2", "c2"), MOTOR, 1500.0)


def _foc(**kw):
    return FOC(**{**dict(inverter="inv", machine=M3, i_d_ref=0.0, i_q_ref=50.0, f_c=10e3, u_dc=400.0), **kw})


def _dual(**kw):
    return DualInverterControl(**{**dict(inv_fc="fc", inv_bat="bat", machine=M6, i_d_ref=0.0, i_q_ref=100.0,
                                         P_fc_ref=10e3, f_c=10e3, u_fc=300.0, u_bat=400.0), **kw})


BLOCKS = [pytest.param(_foc, "FOC", id="FOC"), pytest.param(_dual, "DualInverterControl", id="Dual")]


@pytest.mark.parametrize("make, owner", BLOCKS)
@pytest.mark.parametrize("pname", ["sampling", "zero_sequence"])
@pytest.mark.parametrize("bad", [["regular_symmetric"], {"none": 1}, None])
def test_an_option_of_the_wrong_type_is_a_parameter_error(make, owner, pname, bad):
    # a list gave "TypeError: unhashable type" from `in` on the options' dict
    with pytest.raises(ParameterError, match=rf"{owner}: {pname} must be one of \[.*\], got "):
        make(**{pname: bad})


_NUMBER = "must be a number"
_FINITE = "must be a finite number"


@pytest.mark.parametrize("pname, bad, msg", [
    # dead time 1e-3 s reversed the current, 1.0 s gave none, nan overflowed the edge queue
    ("dead_time", float("nan"), _FINITE), ("dead_time", -1e-6, "is outside"), ("dead_time", 1e-3, "is outside"),
    ("dead_time", 1.0, r"is outside \[0.0, 2.5e-05\]"), ("dead_time", "x", _NUMBER),
    ("alpha_c", float("nan"), _FINITE), ("alpha_c", -1e4, "is outside"), ("alpha_c", float("inf"), _FINITE),
    ("alpha_c", "x", _NUMBER),
    ("ki_p", float("nan"), _FINITE), ("ki_p", float("inf"), _FINITE), ("ki_p", "x", _NUMBER),
    ("interleave", "no", "must be True or False"), ("interleave", 2, "must be True or False"),
    ("interleave", None, "must be True or False"),
    ("i_fc_probe", "V(pf)", r"must be a current, I\(element\), got 'V\(pf\)'"),
    ("u_fc_probe", "I(M.La)", "must be a voltage"), ("u_fc_probe", 5, "must be a voltage"),
    ("u_bat_probe", "I(M.La)", "must be a voltage"),
])
def test_dual_refuses_what_foc_refuses(pname, bad, msg):
    with pytest.raises(ParameterError, match=rf"DualInverterControl: {pname}.*{msg}"):
        _dual(**{pname: bad})


def test_dual_accepts_the_valid_values_of_those_parameters():
    ctl = _dual(dead_time=2.5e-5, alpha_c=0.0, ki_p=-1.0, interleave=np.bool_(True), i_fc_probe="I(Dfc)",
                u_fc_probe="V(pf)", u_bat_probe="v(pb, nb)")
    assert ctl.interleave
    _dual(ki_p=0.0, interleave=False, u_fc_probe=None, i_fc_probe="")


@pytest.mark.parametrize("make, owner", BLOCKS)
@pytest.mark.parametrize("bad, msg", [
    # nan: "cannot convert float NaN to integer", inf: OverflowError, "x": TypeError (at compile)
    (float("nan"), _FINITE), (float("inf"), _FINITE), ("x", _NUMBER), (None, _NUMBER), (True, _NUMBER),
    (1e300, r"more than 1e\+09 periods"),
])
def test_carrier_phase_t_c0_is_checked(make, owner, bad, msg):
    with pytest.raises(ParameterError, match=rf"{owner}: t_c0.*{msg}"):
        make(t_c0=bad)


@pytest.mark.parametrize("make, owner", BLOCKS)
@pytest.mark.parametrize("bad", [True, False, np.True_, 2, 0.5, "1", [1], None])
def test_delay_is_0_or_1_not_a_bool(make, owner, bad):
    with pytest.raises(ParameterError, match=rf"{owner}: delay must be 0 or 1, got "):
        make(delay=bad)
    assert make(delay=1.0).delay == 1 and make(delay=0).delay == 0


@pytest.mark.parametrize("bad", ["I(M.La)", 5, "M.La", ["V(p)"]])
def test_foc_dc_voltage_probe_must_be_a_voltage(bad):
    # "I(M.La)" ran (dividing by a zero current: ZeroDivisionError), 5 raised AttributeError
    with pytest.raises(ParameterError, match=r"FOC: u_dc_probe must be a voltage, V\(node\) or V\(a,b\), got "):
        _foc(u_dc_probe=bad)
    assert _foc(u_dc_probe="V(p,0)").u_dc_probe == "V(p,0)"


# --------------------------------------------------------------------------- empty DC link


def _foc_circuit(u_src=400.0):
    """The DC link behind 1 ohm: uncharged (0 V) at t = 0 (a 1 ms time constant)."""
    return (Circuit("foc_dc0").add(VoltageSource("Vdc", "s", "0", value=u_src)).add(Resistor("Rs", "s", "p", R=1.0))
            .add(Capacitor("Cdc", "p", "0", C=1e-3)).add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c")).add(M3))


def _dual_circuit():
    """The FC-side link behind 1 ohm, uncharged at t = 0; the battery side a source."""
    return (Circuit("dual_dc0").add(VoltageSource("Vfc", "s", "0", value=300.0)).add(Resistor("Rf", "s", "pf", R=1.0))
            .add(Capacitor("Cfc", "pf", "0", C=1e-3)).add(ThreePhaseInverter("fc", "pf", "0", "a1", "b1", "c1"))
            .add(VoltageSource("Vb", "pb", "nb", value=400.0))
            .add(ThreePhaseInverter("bat", "pb", "nb", "a2", "b2", "c2")).add(M6))


def _one_sample(ctl, circuit, sample, n_state, dc_rows):
    """One sampling instant of the block at t = 0 with the measured DC voltages ``dc_rows``."""
    net = circuit.compile()
    probes = ctl.required_probes(net)
    bus = []
    _, par, _, _ = ctl.compile(net, bus=bus, probes=probes)
    y = np.zeros(len(probes))
    for name, u in dc_rows.items():
        y[probes.index(name)] = u
    st, eq, b = np.zeros(n_state), np.zeros((257, 3)), np.zeros(max(len(bus), 1))
    nxt = sample(par, st, 0.0, y, b, eq)
    return nxt, st, b, bus


@pytest.mark.parametrize("u", [0.0, -400.0, 1e-300, -0.0])
def test_foc_sample_on_an_empty_or_reversed_link_saturates(u):
    # the references were divided by the measured voltage: ZeroDivisionError at 0 V
    ctl = _foc(u_dc_probe="V(p)")
    nxt, st, b, bus = _one_sample(ctl, _foc_circuit(), foc_sample, 9, {"V(p)": u})
    assert nxt == pytest.approx(0.5 / 10e3)
    r = st[3:6]  # the phase references [-] (of u_dc / 2), balanced: amplitude sqrt(2/3 sum r^2)
    assert np.all(np.isfinite(r))
    assert np.sqrt(2 / 3 * np.sum(r**2)) == pytest.approx(ctl.m_max, rel=1e-9)  # at the limit
    v = np.hypot(b[bus.index("inv.v_d")], b[bus.index("inv.v_q")])
    assert v <= ctl.m_max * 0.5 * U_DC_MIN_REL * ctl.u_dc * (1 + 1e-12)  # (no voltage from an empty link)
    assert st[1] == 0.0 and st[2] == 0.0  # saturated: the integrators hold


@pytest.mark.parametrize("u_fc, u_bat", [(0.0, 400.0), (-300.0, 400.0), (300.0, 0.0), (0.0, 0.0)])
def test_dual_sample_on_an_empty_link_saturates_that_inverter(u_fc, u_bat):
    ctl = _dual(u_fc_probe="V(pf)", u_bat_probe="V(pb,nb)")
    nxt, st, b, bus = _one_sample(ctl, _dual_circuit(), dual_sample, 12, {"V(pf)": u_fc, "V(pb,nb)": u_bat})
    assert nxt == pytest.approx(0.5 / 10e3)
    assert np.all(np.isfinite(st)) and np.all(np.isfinite(b))
    for refs in (st[3:6], st[8:11]):  # each inverter's phase references, within its limit
        assert np.sqrt(2 / 3 * np.sum(refs**2)) <= ctl.m_max * (1 + 1e-6)
    # (the bus's m_bat is the battery inverter's demand before its limit: finite)
    assert b[bus.index("dual.m_fc")] <= ctl.m_max * (1 + 1e-6)


def test_foc_runs_from_an_uncharged_dc_link():
    """The review's foc_dc0.toml: V(p) = 0 at t = 0 raised ZeroDivisionError from the
    kernel. The link charges through 1 ohm (the back-EMF, 100 V peak at 1500 rpm, above
    it at first, rectified); the FOC takes over as it charges and drives i_q to 50 A."""
    r = simulate(_foc_circuit(), t_end=4e-3, dt=5e-6, controls=[_foc(u_dc_probe="V(p)")],
                 probes=["I(M.La)", "V(p)"])
    for k in ("I(M.La)", "V(p)", "bus:inv.i_q", "bus:inv.v_q"):
        assert np.all(np.isfinite(r[k])), k
    assert r["V(p)"][0] == 0.0 and r["V(p)"][-1] > 350.0
    assert r["bus:inv.i_q"][-1] == pytest.approx(50.0, abs=2.0)


def test_dual_runs_from_an_uncharged_fc_link():
    r = simulate(_dual_circuit(), t_end=2e-3, dt=5e-6,
                 controls=[_dual(u_fc_probe="V(pf)", u_bat_probe="V(pb,nb)", i_fc_probe="I(Rf)")],
                 probes=["I(M.La)", "V(pf)"])
    for k in ("I(M.La)", "V(pf)", "bus:dual.i_q", "bus:dual.m_fc", "bus:dual.P_fc"):
        assert np.all(np.isfinite(r[k])), k
    assert r["V(pf)"][0] == 0.0 and r["V(pf)"][-1] > 100.0
    assert r["bus:dual.i_q"][-1] == pytest.approx(100.0, abs=5.0)  # the battery inverter drives the current


# --------------------------------------------------------------------------- boost


def _boost_circuit():
    return (Circuit("b").add(VoltageSource("Vin", "fc", "0", value=200.0)).add(Inductor("Lb", "fc", "sw", L=0.3e-3))
            .add(HalfBridge("boost", "p", "0", "sw")).add(VoltageSource("Vbat", "p", "0", value=400.0)))


def _boost(**kw):
    return BoostCurrentControl(**{**dict(gate="boost.lo", inductor="Lb", v_in_probe="V(fc)", f_sw=20e3, L=0.3e-3,
                                         v_out=400.0, i_ref=50.0), **kw})


@pytest.mark.parametrize("pname, bad, msg", [
    ("t0", float("nan"), "must be a finite number"), ("t0", float("inf"), "must be a finite number"),
    ("t0", "x", "must be a number"),
    ("t0", 1e300, r"more than 1e\+09 periods"), ("t0", -1e300, r"more than 1e\+09 periods"),
    ("alpha_c", float("nan"), r"must be a finite number in \[0.0, None\]"), ("alpha_c", -1e5, "is outside"),
    ("alpha_c", float("inf"), "must be a finite number"),
    ("alpha_c", "x", "must be a number"), ("alpha_c", True, "must be a number"),
])
def test_boost_refuses_a_bad_phase_or_bandwidth(pname, bad, msg):
    # t0 / alpha_c = nan, inf, 1e300 or a negative alpha_c gave a controller that never
    # switched (0 A, no events), silently
    with pytest.raises(ParameterError, match=f"BoostCurrentControl: {pname}.*{msg}"):
        _boost(**{pname: bad})


def test_boost_negative_t0_is_a_phase_shift_as_for_pwm():
    """t0 = -1 s (20000 periods before t = 0) overflowed the gate-edge queue; it is the
    phase of t0 = 0, and t0 = -1 s - 0.3 periods that of -0.3 periods (PWM's rule)."""
    T = 1 / 20e3
    kw = dict(t_end=1e-3, dt=1e-6, probes=["I(Lb)"])
    for far, near in ((-1.0, 0.0), (-1.0 - 0.3 * T, -0.3 * T)):
        a = simulate(_boost_circuit(), controls=[_boost(t0=far)], **kw)
        b = simulate(_boost_circuit(), controls=[_boost(t0=near)], **kw)
        assert a.stats["events"] > 40  # (it switches: 20 periods)
        np.testing.assert_allclose(a.events[:, 0], b.events[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a["I(Lb)"], b["I(Lb)"], rtol=1e-9, atol=1e-9)
    # a positive t0 is the first carrier minimum, as before: the gate is off until then
    c = simulate(_boost_circuit(), controls=[_boost(t0=0.5e-3)], **kw)
    assert c.events[0, 0] == pytest.approx(0.5e-3, abs=1e-12)


# --------------------------------------------------------------------------- profiles

M_SPEED = PMSM("Ms", ("a", "b", "c"), MOTOR, 1500.0, speed_signal="w")
PROFILES = [pytest.param(lambda t, v: SpeedProfile(M_SPEED, t, v), "SpeedProfile", "n_rpm", id="SpeedProfile"),
            pytest.param(lambda t, v: SignalProfile("s", t, v), "SignalProfile", "values", id="SignalProfile")]


@pytest.mark.parametrize("make, owner, vname", PROFILES)
@pytest.mark.parametrize("which", ["t", "values"])
@pytest.mark.parametrize("bad", ["abc", [0.0, "1"], [0.0, True], [0.0, {1: 2}], [0.0, 10**400], None, 5.0])
def test_profile_points_that_are_not_numbers_are_a_parameter_error(make, owner, vname, which, bad):
    # t = "abc" raised a raw ValueError from numpy (a dict item TypeError, 10**400 OverflowError)
    good = [0.0, 1.0]
    pname = "t" if which == "t" else vname
    with pytest.raises(ParameterError, match=rf"{owner}: {pname} must be a sequence of numbers, got "):
        make(bad, good) if which == "t" else make(good, bad)


@pytest.mark.parametrize("make, owner, vname", PROFILES)
def test_profile_points_as_lists_tuples_and_arrays_are_taken(make, owner, vname):
    a = make([0, 1.5], (10.0, np.float32(20.0)))
    b = make(np.array([0.0, 1.5]), np.array([10, 20]))
    assert a == b and a.t == (0.0, 1.5)
    with pytest.raises(ParameterError, match=f"{owner}: t and {vname} must be equal-length finite sequences"):
        make([0.0, 1.0], [1.0, np.nan])


def test_boost_regulates_the_mean_current_in_discontinuous_conduction():
    """At 3 A (the boundary is 8.3 A here) the current starts every on-interval at zero and
    the sample at its centre is half the peak: the controller regulated that sample, so the
    mean was i_ref (d + d_2) ~ 0.6 i_ref (the drive cycle's stack delivered 1.97 of 3.5 kW
    at standstill). Now the period average is regulated; in CCM (50 A) nothing changed."""
    kw = dict(t_end=20e-3, dt=1e-6, probes=["I(Lb)"], settings={"record_substeps": True})
    T = 1 / 20e3
    for i_ref in (3.0, 6.0, 50.0):
        r = simulate(_boost_circuit(), controls=[_boost(i_ref=i_ref)], **kw)
        t, i = r.t, np.asarray(r["I(Lb)"])
        sel = t >= t[-1] - 100 * T - 1e-12  # the last 100 periods (piecewise linear: trapezoid is exact)
        mean = np.trapezoid(i[sel], t[sel]) / (t[sel][-1] - t[sel][0])
        assert mean == pytest.approx(i_ref, rel=2e-3), (i_ref, mean)
        if i_ref < 8.0:
            assert np.min(i[sel]) == pytest.approx(0.0, abs=1e-9)  # (discontinuous indeed)


def test_blocks_refuse_names_that_are_not_strings():
    """FuelCellThevenin(pwl=None) raised AttributeError at compile; SPWM3 with inverter=5
    failed later as an unknown gate, MechanicalLoad with a signal of 5 at compile."""
    from pwlsim.control import SPWM3, FuelCellThevenin, MechanicalLoad
    from pwlsim.sources import FuelCellParams

    pwl = FuelCellParams().pwl()
    FuelCellThevenin("fc.E", "I(Dfc)", pwl, 1.0, 20e3)  # valid
    with pytest.raises(ParameterError, match="FuelCellThevenin: pwl must be a FuelCellPWL"):
        FuelCellThevenin("fc.E", "I(Dfc)", None, 1.0, 20e3)
    with pytest.raises(ParameterError, match="FuelCellThevenin: signal must be a bus signal name"):
        FuelCellThevenin(5, "I(Dfc)", pwl, 1.0, 20e3)
    with pytest.raises(ParameterError, match="SPWM3: inverter must be the name"):
        SPWM3(5, 20e3, 0.8, 50.0)
    with pytest.raises(ParameterError, match="MechanicalLoad: torque_current_signal must be a bus signal name"):
        MechanicalLoad(M_SPEED, J=0.1, torque_current_signal=5)


@pytest.mark.parametrize("R_s, C_in, L_circuit", [(0.5, 100e-6, 0.3e-3), (0.0, 0.0, 0.27e-3)])
def test_boost_dcm_detection_tolerates_a_real_input_and_inductance(R_s, C_in, L_circuit):
    """The DCM test had no margin: an input capacitor's droop (200 V behind 0.5 Ohm and
    100 uF) or an inductor 10 % below the controller's L made every DCM sample read as CCM
    and the controller regulated half the peak again (1.33 / 1.71 A mean for 3 A)."""
    c = Circuit("b").add(VoltageSource("Vs", "s", "0", value=200.0))
    if C_in:
        c.add(Resistor("Rs", "s", "fc", R=R_s)).add(Capacitor("Cfc", "fc", "0", C=C_in))
    else:
        c.add(Resistor("Rs", "s", "fc", R=1e-3))
    c.add(Inductor("Lb", "fc", "sw", L=L_circuit)).add(HalfBridge("boost", "p", "0", "sw")).add(
        VoltageSource("Vbat", "p", "0", value=400.0))
    x0 = [0.0, 200.0 - R_s * 3.0] if C_in else [0.0]
    r = simulate(c, t_end=40e-3, dt=1e-6, controls=[_boost(i_ref=3.0)], probes=["I(Lb)"], x0=x0,
                 settings={"record_substeps": True})
    T = 1 / 20e3
    t, i = r.t, np.asarray(r["I(Lb)"])
    sel = t >= t[-1] - 100 * T - 1e-12
    mean = np.trapezoid(i[sel], t[sel]) / (t[sel][-1] - t[sel][0])
    # (with the inductance 10 % off the controller's L the fall time, and so the estimated
    # average, is ~5 % off: 2.89 A; the sample-as-CCM error was -43 %)
    assert mean == pytest.approx(3.0, rel=1e-2 if L_circuit == 0.3e-3 else 5e-2)
