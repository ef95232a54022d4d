"""Zero-sequence (min-max) injection: same fundamental, no zero-sequence current, wider linear range."""

import numpy as np
import pytest

from pwlsim import ParameterError, simulate
from pwlsim.circuit import Circuit, Inductor, ThreePhaseInverter, VoltageSource
from pwlsim.control import FOC, SPWM3
from pwlsim.machines import PMSM, PMSMParams, dq_transform

MOTOR = PMSMParams()


def _run(m, zs, f=333.333, t_end=0.03):
    """Star R-L load (1 ohm, 1 mH, floating neutral); fundamental of the phase current."""
    c = Circuit("zs").add(VoltageSource("Vdc", "p", "0", value=800.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for ph in "abc":
        c.add(Inductor("L" + ph, ph, "n", L=1e-3, R=1.0))
    res = simulate(c, t_end=t_end, dt=1e-6, controls=[SPWM3("inv", 20e3, m, f, theta0=1.8, zero_sequence=zs)],
                   probes=["I(La)", "I(Lb)", "I(Lc)"])
    w = 2 * np.pi * f
    sel = res.t > res.t[-1] - 6 / f  # six whole periods
    i = res["I(La)"][sel][1:]
    tt = res.t[sel][1:]
    i1 = abs(2 * np.mean(i * np.exp(-1j * w * tt)))
    z = abs(1.0 + 1j * w * 1e-3)
    return res, i1, m * 400.0 / z  # simulated and linear-modulation fundamental [A]


@pytest.mark.parametrize("m", [0.6, 0.9])
def test_minmax_injection_keeps_the_fundamental(m):
    res_p, i_plain, i_lin = _run(m, "none")
    res_z, i_zs, _ = _run(m, "minmax")
    assert i_plain == pytest.approx(i_lin, rel=1e-4)  # natural SPWM: fundamental m u_dc/2 exactly
    assert i_zs == pytest.approx(i_lin, rel=1e-4)  # the injected zero sequence drives no current
    s = res_z["I(La)"] + res_z["I(Lb)"] + res_z["I(Lc)"]
    assert np.max(np.abs(s)) < 1e-9


def test_minmax_injection_extends_the_linear_range():
    m = 1.1  # beyond SPWM's linear range (1), inside min-max's (2/sqrt(3) = 1.155)
    _, i_plain, i_lin = _run(m, "none")
    _, i_zs, _ = _run(m, "minmax")
    assert i_zs == pytest.approx(i_lin, rel=1e-4)
    assert i_plain < 0.99 * i_lin  # plain SPWM over-modulates: the fundamental falls short


def test_foc_with_injection_reaches_a_voltage_spwm_cannot():
    """At 4000 rpm and 125 A the motor needs ~0.874 of u_dc/2 at 800 V; at 650 V that is 1.076."""
    M = PMSM("M", ("a", "b", "c"), MOTOR, 4000.0)
    c = Circuit("foc").add(VoltageSource("Vdc", "p", "0", value=650.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c")).add(M)
    iq = {}
    for zs, m_max in (("none", 1.0), ("minmax", 2 / np.sqrt(3))):
        r = simulate(c, t_end=0.02, dt=1e-6, controls=[FOC("inv", M, 0.0, 125.3, 20e3, 650.0, m_max=m_max, zero_sequence=zs)],
                     decimation=10)
        sel = r.t > 0.012
        _, q = dq_transform(M.theta(r.t[sel]), r["I(M.La)"][sel], r["I(M.Lb)"][sel], r["I(M.Lc)"][sel])
        iq[zs] = q.mean()
    assert iq["minmax"] == pytest.approx(125.3, rel=5e-3)
    assert iq["none"] < 0.97 * 125.3  # voltage-limited without injection


def test_bad_zero_sequence_option():
    with pytest.raises(ParameterError, match="zero_sequence"):
        SPWM3("inv", 20e3, 0.5, 50.0, zero_sequence="thirdharmonic")


def test_natural_crossing_newton_agrees_with_the_bracketing_solver():
    """The natural-sampling edge solver (safeguarded Newton) against plain bisection."""
    from pwlsim.kernel._blocks import _natural_crossing

    rng = np.random.default_rng(3)
    n_found = 0
    for _ in range(3000):
        m, w = rng.uniform(0.05, 1.15), 2 * np.pi * rng.uniform(1.0, 2000.0)
        th, ph = rng.uniform(-np.pi, np.pi), int(rng.integers(0, 3))
        ta = float(rng.integers(0, 40000)) * 25e-6
        tb, rising = ta + 25e-6, bool(rng.integers(0, 2))
        zs = bool(rng.integers(0, 2))  # with min-max zero sequence: the bracketing (Illinois) path
        tx = _natural_crossing(m, w, th, zs, ph, ta, tb, rising)

        def f(t):
            c = -1 + 2 * (t - ta) / 25e-6 if rising else 1 - 2 * (t - ta) / 25e-6
            r = [m * np.cos(w * t + th - k * 2 * np.pi / 3) for k in range(3)]  # independent of _ref_sine
            return r[ph] - (0.5 * (max(r) + min(r)) if zs else 0.0) - c

        if (f(ta) > 0) == (f(tb) > 0):
            assert tx == -np.inf
            continue
        lo, hi = ta, tb
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if (f(mid) > 0) == (f(lo) > 0):
                lo = mid
            else:
                hi = mid
        assert tx == pytest.approx(0.5 * (lo + hi), abs=2e-15 * max(1.0, tb))
        n_found += 1
    assert n_found > 1000
