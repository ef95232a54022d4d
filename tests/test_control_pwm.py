"""Parameter checks of the modulators (pwlsim.control._pwm): bad input is a ParameterError naming it."""

import pytest

from pwlsim import ParameterError
from pwlsim.control import PWM, SPWM3


@pytest.mark.parametrize("make, pname", [
    (lambda v: PWM("g", v, 0.5), "f_sw"),
    (lambda v: PWM("g", 1e3, 0.5, t0=-v), "t0"),
    (lambda v: SPWM3("inv", v, 0.5, 50.0), "f_c"),
    (lambda v: SPWM3("inv", 1e4, 0.5, v), "f_e"),
])
def test_an_int_beyond_the_float_range_is_a_parameter_error(make, pname):
    # float(10**400) raises OverflowError, which escaped as a raw traceback
    with pytest.raises(ParameterError, match=rf"{pname} is beyond the float range"):
        make(10**400)


@pytest.mark.parametrize("pname", ["sampling", "zero_sequence"])
@pytest.mark.parametrize("bad", [["natural"], {"none": 1}, None, 5])
def test_spwm3_option_of_the_wrong_type_is_a_parameter_error(pname, bad):
    # a list gave "TypeError: unhashable type" from `in` on the options' dict
    with pytest.raises(ParameterError, match=rf"SPWM3: {pname} must be one of \[.*\], got "):
        SPWM3("inv", 1e4, 0.5, 50.0, **{pname: bad})


@pytest.mark.parametrize("make, pname", [
    (lambda v: PWM("g", 1e3, 0.5, t0=v), "t0"),
    (lambda v: SPWM3("inv", 1e4, 0.5, 50.0, t_c0=v), "t_c0"),
])
@pytest.mark.parametrize("far", [1e300, -1e300, 2e6])
def test_a_phase_beyond_1e9_periods_is_refused(make, pname, far):
    # t0 = 1e300 s left a PWM that never started; -1e300 s a phase lost in rounding
    with pytest.raises(ParameterError, match=rf"{pname} = .* s is more than 1e\+09 periods of .* Hz from t = 0"):
        make(far)
    make(0.9e9 / (1e3 if pname == "t0" else 1e4))  # (within the bound)


@pytest.mark.parametrize("duty", [0.0, 0.3, 1.0])
def test_pwm_dead_time_of_a_period_or_more_is_refused_at_any_duty(duty):
    """Also at duty 0 and 1, where the dead time only delays the gate that is on throughout
    (before: any dead time was accepted there)."""
    with pytest.raises(ParameterError, match=r"PWM: dead_time \(2e-05 s\) must be shorter than"):
        PWM("g", 50e3, duty, gate_comp="gc", dead_time=20e-6)
    if duty in (0.0, 1.0):
        PWM("g", 50e3, duty, gate_comp="gc", dead_time=19e-6)  # below a period: a start-up delay only
    else:
        with pytest.raises(ParameterError, match=r"on \(6e-06 s\) and the off \(1.4e-05 s\) intervals"):
            PWM("g", 50e3, duty, gate_comp="gc", dead_time=6e-6)
