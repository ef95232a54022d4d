"""Loss extraction from events vs the analytical models under their own assumptions (eqs. 6-9)."""

import numpy as np
import pytest

from pwlsim import ParameterError, simulate
from pwlsim.circuit import Circuit, CurrentSource, ThreePhaseInverter, VoltageSource
from pwlsim.control import SPWM3
from pwlsim.devices import load_device
from pwlsim.losses import extract_losses, inverter_losses

DEV = load_device("FS400R12A2T4")


def _leg_run(f_c, f_e=50.0, V=800.0, I=150.0, m=0.8, phi=0.5):
    """Inverter legs fed by ideal sinusoidal currents (lagging the reference by phi)."""
    c = Circuit("legs").add(VoltageSource("Vp", "p", "mid", value=V / 2)).add(VoltageSource("Vn", "mid", "0", value=V / 2))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for k, ph in enumerate("abc"):
        # i = I cos(w t - phi - k 2pi/3), out of the leg node into the source
        c.add(CurrentSource("I" + ph, ph, "mid", waveform="sine", amplitude=I, frequency=f_e,
                            phase=np.pi / 2 - phi - k * 2 * np.pi / 3))
    res = simulate(c, t_end=2 / f_e, dt=1e-6, controls=[SPWM3("inv", f_c, m, f_e)], probes=["V(a,mid)"])
    sim = extract_losses(res, {"inv": DEV}, t0=1 / f_e, t1=2 / f_e)["converters"]["inv"]
    ana = inverter_losses(DEV, I, m, np.cos(phi), f_c, V)
    return sim, ana


def test_leg_losses_match_eqs_6_to_9():
    sim, ana = _leg_run(f_c=20e3)
    for cat in ("T_cond", "D_cond", "T_sw"):
        assert sim[cat] == pytest.approx(ana[cat], rel=5e-3), cat
    assert sim["D_rec"] == pytest.approx(ana["D_rec"], rel=1e-2)


def test_window_must_be_on_the_record_grid():
    c = Circuit("x").add(VoltageSource("V", "a", "0", value=1.0)).add(CurrentSource("I", "a", "0", value=1.0))
    res = simulate(c, t_end=1e-3, dt=1e-4, probes=["V(a)"])
    with pytest.raises(ParameterError, match="t0"):
        extract_losses(res, {}, t0=0.33e-4)


def test_loss_series_integrates_to_the_window_average():
    """Bins of the loss time series average to the whole-window losses of extract_losses."""
    from pwlsim.losses import loss_series

    f_e = 50.0
    c = Circuit("legs").add(VoltageSource("Vp", "p", "mid", value=400.0)).add(VoltageSource("Vn", "mid", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for k, ph in enumerate("abc"):
        c.add(CurrentSource("I" + ph, ph, "mid", waveform="sine", amplitude=150.0, frequency=f_e,
                            phase=np.pi / 2 - 0.5 - k * 2 * np.pi / 3))
    res = simulate(c, t_end=2 / f_e, dt=1e-6, controls=[SPWM3("inv", 20e3, 0.8, f_e)], probes=["V(a,mid)"])
    whole = extract_losses(res, {"inv": DEV}, t0=1 / f_e, t1=2 / f_e)["converters"]["inv"]
    ser = loss_series(res, {"inv": DEV}, dt_bin=1e-3, t0=1 / f_e, t1=2 / f_e)
    assert len(ser["t"]) == 20
    for cat in ("T_cond", "D_cond", "T_sw", "D_rec"):
        assert np.mean(ser["inv"][cat]) == pytest.approx(whole[cat], rel=1e-9), cat
    # losses follow the current: the bins are not all alike
    assert np.ptp(ser["inv"]["T_sw"]) > 0.05 * whole["T_sw"]
    with pytest.raises(ParameterError, match="dt_bin"):
        loss_series(res, {"inv": DEV}, dt_bin=-1.0)


def test_a_natural_commutation_costs_no_recovery_energy_with_a_table_device():
    """An ungated half bridge carrying a sine current: every diode turn-off is at zero
    current. A datasheet-like E_rr table transcribed from 100 A extrapolates to 3 mJ at
    0 A; the extraction must charge nothing there (by hand: 0 W), as the scalar model's
    E proportional to i does."""
    from pwlsim.circuit import HalfBridge
    from pwlsim.devices import EnergyTable, OnStateTable, TableDevice
    from pwlsim.losses import loss_series

    c = Circuit("hb").add(VoltageSource("V", "p", "0", value=600.0)).add(HalfBridge("leg", "p", "0", "a"))
    c.add(CurrentSource("I", "a", "0", waveform="sine", amplitude=100.0, frequency=1e3, phase=0.0))
    res = simulate(c, t_end=2e-3, dt=1e-6, probes=["V(a)"])
    off = res.events[(res.events[:, 2] == 2)]
    assert len(off) >= 2 and np.all(np.abs(off[:, 3]) <= 1e-8)  # natural turn-offs
    e_rr = EnergyTable([100, 200, 400], [600], [[6e-3], [9e-3], [14e-3]], name="E_rr")
    zero = EnergyTable([100, 200, 400], [600], [[0.0], [0.0], [0.0]], name="zero")
    vt = OnStateTable([0, 100], [1.0, 2.0])
    dev = TableDevice("tab", zero, zero, e_rr, vt, vt)
    assert dev.E_rr(0.0, 600.0) > 1e-3  # (the table's own extrapolation)
    out = extract_losses(res, {"leg": dev})
    assert out["converters"]["leg"]["D_rec"] == 0.0 and out["converters"]["leg"]["D_cond"] > 10.0
    assert np.all(loss_series(res, {"leg": dev}, 1e-3)["leg"]["D_rec"] == 0.0)


def test_a_bidirectional_switch_has_no_loss_model():
    """A Switch carries current both ways; booking it as a diode lost V_0 * int |i|
    (int i of an AC current is ~0): refused, naming it."""
    from pwlsim.circuit import Resistor, Switch
    from pwlsim.control import PWM

    c = Circuit("sw").add(Switch("conv.S", "a", "0", gate="g", R_on=1e-3)).add(Resistor("R", "a", "0", R=1e3))
    c.add(CurrentSource("I", "0", "a", waveform="sine", amplitude=100.0, frequency=1e3, phase=0.0))
    res = simulate(c, t_end=1e-3, dt=1e-6, controls=[PWM("g", 1e3, 1.0)], probes=["V(a)"])
    assert res.meta["device_kinds"] == ["SW"]
    with pytest.raises(ParameterError, match="'conv.S' is a bidirectional Switch"):
        extract_losses(res, {"conv": load_device("FS400R12A2T4")})
    # a record written before the kinds were stored: the component reprs say it is a Switch
    del res.meta["device_kinds"]
    with pytest.raises(ParameterError, match="'conv.S' is a bidirectional Switch"):
        extract_losses(res, {"conv": load_device("FS400R12A2T4")})


@pytest.fixture(scope="module")
def leg_run():
    """An ungated half bridge ``leg`` carrying a sine current (2 ms at 1 us)."""
    from pwlsim.circuit import HalfBridge

    c = Circuit("hb").add(VoltageSource("V", "p", "0", value=600.0)).add(HalfBridge("leg", "p", "0", "a"))
    c.add(CurrentSource("I", "a", "0", waveform="sine", amplitude=100.0, frequency=1e3, phase=0.0))
    return c, simulate(c, t_end=2e-3, dt=1e-6, probes=["V(a)"])


def test_a_prefix_that_matches_no_device_is_refused(leg_run):
    """A typo in a prefix read as zero losses ({'per_device': {}, 'converters': {}}):
    refused, naming it and the prefixes the result has."""
    from pwlsim.losses import loss_series

    _, res = leg_run
    for call in (lambda d: extract_losses(res, d), lambda d: loss_series(res, d, 1e-3)):
        with pytest.raises(ParameterError, match=r"'legg'.*matches no device.*'leg' \(4 devices"):
            call({"legg": DEV})
        with pytest.raises(ParameterError, match="'inv'"):
            call({"leg": DEV, "inv": DEV})
    assert extract_losses(res, {"leg": DEV})["converters"]["leg"]["D_cond"] > 10.0


@pytest.mark.parametrize("devices", ["FS400R12A2T4", ["leg"], {"leg": "FS400R12A2T4"}, {"leg": None}])
def test_devices_must_map_prefixes_to_loss_models(leg_run, devices):
    """A str, list or None for devices (or a device name for a model) raised
    AttributeError or TypeError."""
    from pwlsim.losses import loss_series

    _, res = leg_run
    for call in (lambda: extract_losses(res, devices), lambda: loss_series(res, devices, 1e-3)):
        with pytest.raises(ParameterError, match=r"devices.* must be a (dict|loss model)"):
            call()


def test_loss_series_refuses_a_span_outside_the_record(leg_run):
    """Bins before or after the record were zero losses (np.interp holds the integrals
    constant there); a non-finite or non-numeric t0 / t1 raised ValueError or
    OverflowError."""
    from pwlsim.losses import loss_series

    _, res = leg_run
    with pytest.raises(ParameterError, match=r"t0 = -0.001 s is before the record"):
        loss_series(res, {"leg": DEV}, 1e-3, t0=-1e-3)
    with pytest.raises(ParameterError, match=r"t1 = 0.004 s is past the end of the record"):
        loss_series(res, {"leg": DEV}, 1e-3, t1=4e-3)
    for key, bad in (("t0", float("nan")), ("t1", float("inf")), ("t0", "x"), ("t1", [1e-3])):
        with pytest.raises(ParameterError, match=f"loss_series: {key} must be"):
            loss_series(res, {"leg": DEV}, 1e-3, **{key: bad})
        with pytest.raises(ParameterError, match=f"extract_losses: {key} must be"):
            extract_losses(res, {"leg": DEV}, **{key: bad})
    # the whole record, given by its ends up to rounding, is still fine
    ser = loss_series(res, {"leg": DEV}, 1e-3, t0=0.0, t1=res.t[-1] * (1 + 1e-15))
    assert len(ser["t"]) == 2 and np.all(ser["leg"]["D_cond"] > 10.0)


def test_a_run_without_conduction_integrals_is_refused(leg_run):
    """settings={'integrals': False} records no integrals: a KeyError naming the
    integral column became a ParameterError saying what the losses need."""
    from pwlsim.losses import loss_series

    c, _ = leg_run
    res = simulate(c, t_end=2e-3, dt=1e-6, probes=["V(a)"], settings={"integrals": False})
    with pytest.raises(ParameterError, match="conduction losses need the run's conduction integrals"):
        extract_losses(res, {"leg": DEV})
    with pytest.raises(ParameterError, match="conduction losses need the run's conduction integrals"):
        loss_series(res, {"leg": DEV}, 1e-3)


def test_devices_default_to_the_modules_the_components_name(leg_run):
    """devices=None takes the module each component names (device=...); it was a field
    nothing read. Without one, the error says how to give devices."""
    from pwlsim.circuit import HalfBridge
    from pwlsim.losses import loss_series

    _, res = leg_run
    with pytest.raises(ParameterError, match="no component of the run names its power module"):
        extract_losses(res)
    c = Circuit("hb").add(VoltageSource("V", "p", "0", value=600.0)).add(
        HalfBridge("leg", "p", "0", "a", device="FS400R12A2T4"))
    c.add(CurrentSource("I", "a", "0", waveform="sine", amplitude=100.0, frequency=1e3, phase=0.0))
    named = simulate(c, t_end=2e-3, dt=1e-6, probes=["V(a)"])
    assert named.meta["device_modules"] == {"leg": "FS400R12A2T4"}
    assert extract_losses(named) == extract_losses(named, {"leg": DEV}) == extract_losses(res, {"leg": DEV})
    a, b = loss_series(named, None, 1e-3), loss_series(named, {"leg": DEV}, 1e-3)
    np.testing.assert_array_equal(a["leg"]["D_cond"], b["leg"]["D_cond"])


def test_default_devices_of_a_dotted_component_name():
    """A component named 'leg.1' keys its module by its devices' prefix 'leg' (the default
    mapping used the component name, which matched no prefix); two dotted components with
    different modules under one prefix cannot be defaulted and say so."""
    from pwlsim.circuit import HalfBridge

    def run(*legs):
        c = Circuit("hb").add(VoltageSource("V", "p", "0", value=600.0))
        for k, (name, dev) in enumerate(legs):
            c.add(HalfBridge(name, "p", "0", f"a{k}", device=dev))
            c.add(CurrentSource(f"I{k}", f"a{k}", "0", waveform="sine", amplitude=100.0, frequency=1e3))
        return simulate(c, t_end=1e-3, dt=1e-6)

    r = run(("leg.1", "FS400R12A2T4"))
    assert extract_losses(r) == extract_losses(r, {"leg": DEV})
    with pytest.raises(ParameterError, match="share the prefix 'leg' but name different modules"):
        extract_losses(run(("leg.1", "FS400R12A2T4"), ("leg.2", "FF450R12KT4P")))
