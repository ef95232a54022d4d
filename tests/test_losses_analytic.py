"""Tests of pwlsim.losses._analytic (paper eqs. 6-14) against independent oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from pwlsim import ParameterError
from pwlsim.devices import ScalarDevice, load_device
from pwlsim.losses import (
    boost_losses,
    conventional_losses,
    dual_inverter_losses,
    inverter_losses,
    motor_copper_loss,
    p_cond_diode,
    p_cond_igbt,
    p_rec_diode,
    p_sw_igbt,
)

DEV = ScalarDevice(name="T", V_ces=1200, V_nom=500, I_nom=300, V_ce0=0.889, V_D0=0.92, R_on=3e-3, R_D=1.78e-3,
                   E_on_nom=16.5e-3, E_off_nom=18.272e-3, E_rec_nom=14.331e-3)
CATS = {"T_cond", "D_cond", "T_sw", "D_rec"}

CASES = [(250.0, 0.9, 0.95), (100.0, 0.3, -0.6), (400.0, 1.15, 0.0), (50.0, 0.0, 1.0), (180.0, 1.0, -1.0)]


def _quad_period(f):
    """(1/2π) ∫_0^{2π} f(θ) dθ, split at the current zero crossings."""
    a, _ = quad(f, 0.0, math.pi, epsabs=0, epsrel=1e-13, limit=200)
    b, _ = quad(f, math.pi, 2 * math.pi, epsabs=0, epsrel=1e-13, limit=200)
    return (a + b) / (2 * math.pi)


# ------------------------------------------------------------------ eqs. 6, 7
@pytest.mark.parametrize("I, m, c", CASES)
def test_conduction_matches_spwm_quadrature(I, m, c):
    """Upper IGBT conducts i>0 with duty d; lower diode conducts i>0 with duty 1-d."""
    phi = math.acos(c)
    V0, R = 0.9, 2.5e-3
    i = lambda th: I * math.sin(th)
    d = lambda th: 0.5 * (1.0 + m * math.sin(th + phi))
    pT = _quad_period(lambda th: max(i(th), 0.0) * (V0 + R * i(th)) * d(th))
    pD = _quad_period(lambda th: max(i(th), 0.0) * (V0 + R * i(th)) * (1.0 - d(th)))
    assert p_cond_igbt(I, m, c, V0, R) == pytest.approx(pT, rel=1e-9)
    assert p_cond_diode(I, m, c, V0, R) == pytest.approx(pD, rel=1e-9)
    # the lower IGBT (i<0, duty 1-d) sees the same loss as the upper one
    pT_low = _quad_period(lambda th: max(-i(th), 0.0) * (V0 - R * i(th)) * (1.0 - d(th)))
    assert pT_low == pytest.approx(pT, rel=1e-9)


def test_conduction_at_zero_mcosphi_is_half_of_half_wave_average():
    I, V0, R = 300.0, 0.8, 2e-3
    # average over a period of V0|i|+R i² restricted to one half-wave: V0 I/π + R I²/4; split in two devices
    half_wave = V0 * I / math.pi + R * I**2 / 4.0
    for c in (0.0,):
        assert p_cond_igbt(I, 0.7, c, V0, R) == pytest.approx(half_wave / 2, rel=1e-14)
        assert p_cond_diode(I, 0.7, c, V0, R) == pytest.approx(half_wave / 2, rel=1e-14)
    assert p_cond_igbt(I, 0.0, 1.0, V0, R) + p_cond_diode(I, 0.0, 1.0, V0, R) == pytest.approx(half_wave, rel=1e-14)
    # T + D is independent of m cos φ for equal device parameters
    assert p_cond_igbt(I, 1.0, 0.9, V0, R) + p_cond_diode(I, 1.0, 0.9, V0, R) == pytest.approx(half_wave, rel=1e-13)


def test_conduction_vectorised():
    I = np.array([[100.0], [200.0]])
    m = np.array([0.2, 0.8, 1.0])
    out = p_cond_igbt(I, m, 0.9, 0.9, 2e-3)
    assert out.shape == (2, 3)
    assert out[1, 2] == pytest.approx(float(p_cond_igbt(200.0, 1.0, 0.9, 0.9, 2e-3)))
    assert isinstance(p_cond_igbt(1.0, 0.5, 0.5, 1.0, 1.0), float)


# ------------------------------------------------------------------ eqs. 8, 9
@pytest.mark.parametrize("I, V_dc", [(250.0, 800.0), (40.0, 300.0), (0.0, 500.0)])
def test_switching_matches_average_of_energy_over_conducting_half(I, V_dc):
    f_sw = 20e3
    # one turn-on + one turn-off per carrier period while the IGBT carries current (θ in (0, π))
    e_sw = lambda th: float(DEV.E_on(I * math.sin(th), V_dc) + DEV.E_off(I * math.sin(th), V_dc))
    e_rr = lambda th: float(DEV.E_rr(I * math.sin(th), V_dc))
    p_sw = f_sw * quad(e_sw, 0.0, math.pi, epsrel=1e-13)[0] / (2 * math.pi)
    p_rr = f_sw * quad(e_rr, 0.0, math.pi, epsrel=1e-13)[0] / (2 * math.pi)
    got_sw = p_sw_igbt(I, f_sw, V_dc, DEV.E_on_nom, DEV.E_off_nom, DEV.I_nom, DEV.V_nom)
    got_rr = p_rec_diode(I, f_sw, V_dc, DEV.E_rec_nom, DEV.I_nom, DEV.V_nom)
    assert got_sw == pytest.approx(p_sw, rel=1e-9, abs=1e-12)
    assert got_rr == pytest.approx(p_rr, rel=1e-9, abs=1e-12)


def test_switching_by_hand():
    # E_on + E_off = 10 mJ at 100 A / 400 V; at I = 100 A, 400 V, 10 kHz: 10e-3 * 1e4 / π
    assert p_sw_igbt(100.0, 1e4, 400.0, 4e-3, 6e-3, 100.0, 400.0) == pytest.approx(100.0 / math.pi, rel=1e-14)
    assert p_rec_diode(200.0, 1e4, 200.0, 5e-3, 100.0, 400.0) == pytest.approx(50.0 / math.pi, rel=1e-14)


# ------------------------------------------------------------------ eq. 12
def test_inverter_losses_is_six_times_per_device():
    I, m, c, f, V = 220.0, 0.85, 0.8, 20e3, 800.0
    out = inverter_losses(DEV, I, m, c, f, V)
    assert set(out) == CATS
    phi = math.acos(c)
    d = lambda th: 0.5 * (1.0 + m * math.sin(th + phi))
    pT = _quad_period(lambda th: max(I * math.sin(th), 0.0) * float(DEV.v_T(I * math.sin(th))) * d(th))
    pD = _quad_period(lambda th: max(I * math.sin(th), 0.0) * float(DEV.v_D(I * math.sin(th))) * (1 - d(th)))
    assert out["T_cond"] == pytest.approx(6 * pT, rel=1e-9)
    assert out["D_cond"] == pytest.approx(6 * pD, rel=1e-9)
    assert out["T_sw"] == pytest.approx(6 * (16.5e-3 + 18.272e-3) * (I / 300) * f * (V / 500) / math.pi, rel=1e-13)
    assert out["D_rec"] == pytest.approx(6 * 14.331e-3 * (I / 300) * f * (V / 500) / math.pi, rel=1e-13)


class _Duck:
    V_ce0, R_on, V_D0, R_D = 1.0, 1e-3, 1.0, 1e-3
    E_on_nom, E_off_nom, E_rec_nom, I_nom, V_nom = 1e-3, 1e-3, 1e-3, 100.0, 100.0


def test_inverter_accepts_duck_and_rejects_incomplete():
    out = inverter_losses(_Duck(), 100.0, 0.0, 0.0, 1e3, 100.0)
    assert out["T_sw"] == pytest.approx(6 * 2e-3 * 1e3 / math.pi)

    class Bad:
        V_ce0 = 1.0
    with pytest.raises(ParameterError, match="R_on"):
        inverter_losses(Bad(), 100.0, 0.5, 0.5, 1e3, 100.0)


# ------------------------------------------------------------------ eq. 13
def _boost_numeric(dev, I, V_fc, V_out, f, L, R_L):
    """One ripple period built from the inductor slopes, integrated numerically."""
    T = 1.0 / f
    D = 1.0 - V_fc / V_out
    up, down = V_fc / L, (V_fc - V_out) / L
    dI = up * D * T
    i0 = I - dI / 2.0  # the mean of the triangle is I
    i_on = lambda t: i0 + up * t
    i_off = lambda t: i0 + dI + down * (t - D * T)
    pT = quad(lambda t: i_on(t) * float(dev.v_T(i_on(t))), 0, D * T, epsrel=1e-13)[0] / T
    pD = quad(lambda t: i_off(t) * float(dev.v_D(i_off(t))), D * T, T, epsrel=1e-13)[0] / T
    cu = (quad(lambda t: i_on(t) ** 2, 0, D * T, epsrel=1e-13)[0]
          + quad(lambda t: i_off(t) ** 2, D * T, T, epsrel=1e-13)[0]) * R_L / T
    assert i_off(T) == pytest.approx(i0, rel=1e-12)  # periodic steady state
    # IGBT turns on at the valley (diode recovers there, at V_out), turns off at the peak
    e_sw = float(dev.E_on(i_on(0.0), V_out) + dev.E_off(i_on(D * T), V_out))
    e_rr = float(dev.E_rr(i_off(T), V_out))
    return {"T_cond": pT, "D_cond": pD, "T_sw": e_sw * f, "D_rec": e_rr * f, "L_cu": cu}


@pytest.mark.parametrize("I, V_fc, f, L", [(178.0, 280.0, 20e3, 0.3e-3), (60.0, 350.0, 10e3, 0.2e-3)])
def test_boost_exact_matches_numerical_ripple_period(I, V_fc, f, L):
    dev = load_device("FF450R12KT4P")
    ref = _boost_numeric(dev, I, V_fc, 800.0, f, L, 1.2e-3)
    got = boost_losses(dev, I, V_fc, 800.0, f, L, 1.2e-3, ripple="exact")
    assert set(got) == set(ref)
    for k in ref:
        assert got[k] == pytest.approx(ref[k], rel=1e-9), k


def test_boost_mean_by_hand_and_ripple_difference():
    dev = load_device("FF450R12KT4P")
    I, Vfc, Vo, f = 180.0, 280.0, 800.0, 20e3
    D = 1 - 280 / 800
    got = boost_losses(dev, I, Vfc, Vo, f, 0.3e-3, 1.2e-3)  # default ripple="mean"
    assert got["T_cond"] == pytest.approx(D * (0.78 * 180 + 2.78e-3 * 180**2), rel=1e-13)
    assert got["D_cond"] == pytest.approx((1 - D) * (0.8 * 180 + 1.27e-3 * 180**2), rel=1e-13)
    assert got["T_sw"] == pytest.approx(f * (13.689e-3 + 18.31e-3) * 180 / 450 * 800 / 600, rel=1e-13)
    assert got["D_rec"] == pytest.approx(f * 23.936e-3 * 180 / 450 * 800 / 600, rel=1e-13)
    assert got["L_cu"] == pytest.approx(180**2 * 1.2e-3, rel=1e-13)
    ex = boost_losses(dev, I, Vfc, Vo, f, 0.3e-3, 1.2e-3, ripple="exact")
    dI = 280 * D / (0.3e-3 * f)
    assert ex["L_cu"] - got["L_cu"] == pytest.approx(dI**2 / 12 * 1.2e-3, rel=1e-9)
    assert ex["D_rec"] < got["D_rec"]  # recovery at the valley current


def test_boost_vectorised_and_errors():
    dev = load_device("FF450R12KT4P")
    out = boost_losses(dev, np.array([50.0, 100.0, 200.0]), 300.0, 800.0, 20e3, 0.3e-3, 1e-3, ripple="exact")
    assert out["T_cond"].shape == (3,)
    with pytest.raises(ParameterError, match="I_fc"):  # DCM at light load
        boost_losses(dev, 5.0, 300.0, 800.0, 20e3, 0.3e-3, 1e-3, ripple="exact")
    with pytest.raises(ParameterError, match="V_out"):
        boost_losses(dev, 100.0, 300.0, 200.0, 20e3, 0.3e-3, 1e-3)
    with pytest.raises(ParameterError, match="ripple"):
        boost_losses(dev, 100.0, 300.0, 800.0, 20e3, 0.3e-3, 1e-3, ripple="avg")
    for name, kw in [("L", dict(L=0.0)), ("f_sw", dict(f_sw=0.0)), ("R_L", dict(R_L=-1.0)),
                     ("V_fc", dict(V_fc=0.0)), ("I_fc", dict(I_fc=np.nan))]:
        args = dict(I_fc=100.0, V_fc=300.0, V_out=800.0, f_sw=20e3, L=0.3e-3, R_L=1e-3)
        args.update(kw)
        with pytest.raises(ParameterError, match=rf"\b{name}\b"):
            boost_losses(dev, **args)


# ------------------------------------------------------------------ eq. 14
def test_motor_copper_readings():
    assert motor_copper_loss(100.0, 0.045) == pytest.approx(3 * 1e4 * 0.045, rel=1e-14)
    assert motor_copper_loss(100.0, 0.045, current="peak") == pytest.approx(1350.0, rel=1e-14)
    # physical loss of a 100 A-peak sinusoid: 3 * (100/√2)^2 * R = 675 W; "peak" reading gives twice that
    t = np.linspace(0, 1, 100001)
    phys = 3 * 0.045 * np.trapezoid((100 * np.sin(2 * np.pi * t)) ** 2, t)
    assert motor_copper_loss(100.0 / math.sqrt(2), 0.045) == pytest.approx(phys, rel=1e-8)
    assert motor_copper_loss(100.0, 0.045, current="peak") == pytest.approx(2 * phys, rel=1e-8)
    with pytest.raises(ParameterError, match="current"):
        motor_copper_loss(1.0, 1.0, current="RMS")


# ------------------------------------------------------------------ eqs. 10, 11
def test_dual_inverter_per_inverter_reading():
    dev = load_device("FS400R07A3E3_H6")
    out = dual_inverter_losses(dev, 300.0, 0.9, 1.0, 280.0, 0.7, 0.6, 400.0, 10e3, 0.045)
    assert set(out) == {"inverter_fc", "inverter_bat", "motor", "total"}
    assert out["inverter_fc"] == inverter_losses(dev, 300.0, 0.9, 1.0, 10e3, 280.0)
    assert out["inverter_bat"] == inverter_losses(dev, 300.0, 0.7, 0.6, 10e3, 400.0)
    assert out["motor"]["copper"] == pytest.approx(3 * (300 / math.sqrt(2)) ** 2 * 0.045, rel=1e-13)
    total = sum(out["inverter_fc"].values()) + sum(out["inverter_bat"].values()) + out["motor"]["copper"]
    assert out["total"] == pytest.approx(total, rel=1e-14) and isinstance(out["total"], float)
    peak = dual_inverter_losses(dev, 300.0, 0.9, 1.0, 280.0, 0.7, 0.6, 400.0, 10e3, 0.045, motor_current="peak")
    assert peak["motor"]["copper"] == pytest.approx(2 * out["motor"]["copper"], rel=1e-13)


def test_dual_inverter_motor_reading():
    dev = load_device("FS400R07A3E3_H6")
    # collinear voltage vectors with equal m and cos φ: the motor reading changes nothing
    a = dual_inverter_losses(dev, 250.0, 0.8, 0.9, 300.0, 0.8, 0.9, 400.0, 10e3, 0.045, reading="motor")
    b = dual_inverter_losses(dev, 250.0, 0.8, 0.9, 300.0, 0.8, 0.9, 400.0, 10e3, 0.045)
    for comp in ("inverter_fc", "inverter_bat"):
        for k in CATS:
            assert a[comp][k] == pytest.approx(b[comp][k], rel=1e-12)
    # FC vector in phase with the current, battery vector in quadrature, equal magnitudes (m·V/2 = 120 V):
    # composite at 45°, |u| = 120√2 V, m_motor = 120√2 / ((300+400)/2), cos φ_motor = 1/√2
    m_mot, c_mot = 120 * math.sqrt(2) / 350.0, 1 / math.sqrt(2)
    out = dual_inverter_losses(dev, 250.0, 0.8, 1.0, 300.0, 0.6, 0.0, 400.0, 10e3, 0.045, reading="motor")
    assert out["inverter_fc"] == pytest.approx(inverter_losses(dev, 250.0, m_mot, c_mot, 10e3, 300.0), rel=1e-12)
    assert out["inverter_bat"] == pytest.approx(inverter_losses(dev, 250.0, m_mot, c_mot, 10e3, 400.0), rel=1e-12)
    # both vectors leading the current: |u_fc| = 0.8·250/2 = 100 V at cos 0.8 (sin 0.6), |u_bat| = 0.5·400/2
    # = 100 V at cos 0.6 (sin 0.8): u = 140 + j140 V, cos φ = 1/√2, m = 140√2 / ((250+400)/2)
    out = dual_inverter_losses(dev, 250.0, 0.8, 0.8, 250.0, 0.5, 0.6, 400.0, 10e3, 0.045, reading="motor")
    m_mot = 140 * math.sqrt(2) / 325.0
    assert out["inverter_bat"] == pytest.approx(inverter_losses(dev, 250.0, m_mot, c_mot, 10e3, 400.0), rel=1e-12)
    with pytest.raises(ParameterError, match="reading"):
        dual_inverter_losses(dev, 250.0, 0.8, 1.0, 300.0, 0.6, 0.0, 400.0, 10e3, 0.045, reading="paper")


def test_conventional_losses_composition():
    inv, bst = load_device("FS400R12A2T4"), load_device("FF450R12KT4P")
    args = (inv, bst, 300.0, 0.8, 0.9, 800.0, 20e3, 178.0, 280.0, 20e3, 0.3e-3, 1.2e-3, 0.045)
    out = conventional_losses(*args)
    assert set(out) == {"inverter", "boost", "motor", "total"}
    assert out["inverter"] == inverter_losses(inv, 300.0, 0.8, 0.9, 20e3, 800.0)
    assert out["boost"] == boost_losses(bst, 178.0, 280.0, 800.0, 20e3, 0.3e-3, 1.2e-3)
    assert set(out["boost"]) == CATS | {"L_cu"}
    total = sum(sum(out[c].values()) for c in ("inverter", "boost", "motor"))
    assert out["total"] == pytest.approx(total, rel=1e-14)
    ex = conventional_losses(*args, ripple="exact", motor_current="peak")
    assert ex["boost"] == boost_losses(bst, 178.0, 280.0, 800.0, 20e3, 0.3e-3, 1.2e-3, ripple="exact")
    assert ex["motor"]["copper"] == pytest.approx(3 * 300**2 * 0.045, rel=1e-13)
    with pytest.raises(ParameterError, match="motor_current"):
        conventional_losses(*args, motor_current="amplitude")
    for k, name in ((6, "f_sw_inv"), (9, "f_sw_boost"), (12, "R_s")):
        bad = list(args)
        bad[k] = -1.0
        with pytest.raises(ParameterError, match=rf"\b{name}\b"):
            conventional_losses(*bad)
    with pytest.raises(ParameterError, match="V_bat"):
        conventional_losses(inv, bst, 300.0, 0.8, 0.9, -800.0, 20e3, 178.0, 280.0, 20e3, 0.3e-3, 1.2e-3, 0.045)


# ------------------------------------------------------------------ validation
GOOD6 = dict(I_pk=100.0, m=0.8, cos_phi=0.9, V_ce0=0.9, R_on=2e-3)
GOOD8 = dict(I_pk=100.0, f_sw=1e4, V_dc=400.0, E_on_nom=1e-3, E_off_nom=1e-3, I_nom=100.0, V_nom=300.0)


@pytest.mark.parametrize(
    "name, bad",
    [("I_pk", -1.0), ("I_pk", np.nan), ("m", 1.3), ("m", -0.1), ("cos_phi", 1.01), ("cos_phi", -1.5),
     ("V_ce0", -0.1), ("R_on", np.inf), ("R_on", "x"), ("m", None)],
)
def test_p_cond_igbt_bad_parameter(name, bad):
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        p_cond_igbt(**{**GOOD6, name: bad})


@pytest.mark.parametrize("name", ["V_D0", "R_D"])
def test_p_cond_diode_bad_parameter(name):
    good = dict(I_pk=100.0, m=0.8, cos_phi=0.9, V_D0=0.9, R_D=2e-3)
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        p_cond_diode(**{**good, name: -1.0})


@pytest.mark.parametrize("name, bad", [("I_pk", -5.0), ("f_sw", -1.0), ("V_dc", np.nan), ("E_on_nom", -1e-3),
                                       ("E_off_nom", np.inf), ("I_nom", 0.0), ("V_nom", -300.0)])
def test_p_sw_igbt_bad_parameter(name, bad):
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        p_sw_igbt(**{**GOOD8, name: bad})


@pytest.mark.parametrize("name", ["E_rec_nom", "I_nom", "V_nom", "f_sw"])
def test_p_rec_diode_bad_parameter(name):
    good = dict(I_pk=100.0, f_sw=1e4, V_dc=400.0, E_rec_nom=1e-3, I_nom=100.0, V_nom=300.0)
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        p_rec_diode(**{**good, name: -1.0})


@pytest.mark.parametrize("name, bad", [("m_fc", 1.5), ("cos_phi_fc", 2.0), ("V_fc", 0.0), ("m_bat", -0.2),
                                       ("cos_phi_bat", np.nan), ("V_bat", -400.0), ("R_s", -1.0), ("f_sw", -1.0),
                                       ("I_pk", -1.0)])
def test_dual_bad_parameter(name, bad):
    dev = load_device("FS400R07A3E3_H6")
    kw = dict(I_pk=250.0, m_fc=0.8, cos_phi_fc=1.0, V_fc=300.0, m_bat=0.6, cos_phi_bat=0.0, V_bat=400.0,
              f_sw=10e3, R_s=0.045)
    kw[name] = bad
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        dual_inverter_losses(dev, **kw)


def test_motor_bad_parameter():
    with pytest.raises(ParameterError, match="I_s"):
        motor_copper_loss(-1.0, 0.045)
    with pytest.raises(ParameterError, match="R_s"):
        motor_copper_loss(1.0, np.nan)


def test_a_device_without_scalar_parameters_is_named():
    """The analytic equations take Table 1's scalar parameters: a device without them (a
    table device) is a ParameterError that says so."""
    class Curves:
        name = "xt"

    with pytest.raises(ParameterError, match=r"device 'xt' has no attribute .*scalar device"):
        inverter_losses(Curves(), 100.0, 0.8, 0.9, 10e3, 400.0)
