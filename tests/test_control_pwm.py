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
