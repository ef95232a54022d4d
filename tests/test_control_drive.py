"""Parameter checks and degenerate measurements of the drive blocks (pwlsim.control._drive).

Bad input is a ParameterError naming the block and the parameter, at construction;
a measurement the controllers cannot use (an empty DC link) saturates, never a
traceback or NaN.
"""

import numpy as np
import pytest

from pwlsim import ParameterError
from pwlsim.control import FOC, DualInverterControl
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
