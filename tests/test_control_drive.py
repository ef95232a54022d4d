"""Parameter checks and degenerate measurements of the drive blocks (pwlsim.control._drive).

Bad input is a ParameterError naming the block and the parameter, at construction;
a measurement the controllers cannot use (an empty DC link) saturates, never a
traceback or NaN.
"""

import numpy as np
import pytest

from pwlsim import ParameterError, simulate
from pwlsim.circuit import Circuit, HalfBridge, Inductor, VoltageSource
from pwlsim.control import FOC, BoostCurrentControl, DualInverterControl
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
