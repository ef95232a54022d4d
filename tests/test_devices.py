"""Tests of pwlsim.devices: scalar, table and PLECS-XML loss models, device files."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from pwlsim import DeviceDataError, ParameterError
from pwlsim.devices import (
    EnergyTable,
    LossModel,
    OnStateTable,
    ScalarDevice,
    TableDevice,
    available_devices,
    load_device,
    load_plecs_xml,
)

REPO = Path(__file__).resolve().parents[1]

# Table 1 of the paper, typed from the paper (mJ, mΩ converted by hand to SI).
TABLE1 = {
    "FS400R07A3E3_H6": dict(V_ces=705, V_nom=300, I_nom=400, V_ce0=0.798, V_D0=0.95, R_on=0.0022, R_D=0.0014,
                            E_on_nom=0.00224, E_off_nom=0.008165, E_rec_nom=0.005151),
    "FS400R12A2T4": dict(V_ces=1200, V_nom=500, I_nom=300, V_ce0=0.889, V_D0=0.92, R_on=0.003, R_D=0.00178,
                         E_on_nom=0.0165, E_off_nom=0.018272, E_rec_nom=0.014331),
    "FF450R12KT4P": dict(V_ces=1200, V_nom=600, I_nom=450, V_ce0=0.78, V_D0=0.8, R_on=0.00278, R_D=0.00127,
                         E_on_nom=0.013689, E_off_nom=0.01831, E_rec_nom=0.023936),
}
PARAMS = list(TABLE1["FS400R12A2T4"])


def _dev(**over):
    kw = dict(name="TEST", **TABLE1["FS400R12A2T4"])
    kw.update(over)
    return ScalarDevice(**kw)


# ----------------------------------------------------------------- ScalarDevice
def test_scalar_energy_scaling_by_hand():
    d = _dev()
    # at the nominal point the energies are the nominal ones
    assert d.E_on(300, 500) == pytest.approx(0.0165, rel=1e-15)
    assert d.E_off(300, 500) == pytest.approx(0.018272, rel=1e-15)
    assert d.E_rr(300, 500) == pytest.approx(0.014331, rel=1e-15)
    # double the current, half the voltage: same energy; 150 A at 800 V: 0.5 * 1.6 = 0.8 x nominal
    assert d.E_on(600, 250) == pytest.approx(0.0165, rel=1e-14)
    assert d.E_off(150, 800) == pytest.approx(0.8 * 0.018272, rel=1e-14)
    # negative inputs clamp to zero energy; T_j ignored
    assert d.E_on(-10, 500) == 0.0 and d.E_rr(100, -5) == 0.0
    assert d.E_on(100, 400, T_j=150) == d.E_on(100, 400)


def test_scalar_vectorised_and_on_state():
    d = _dev()
    i = np.array([[0.0], [100.0], [300.0]])
    v = np.array([0.0, 500.0])
    E = d.E_off(i, v)
    assert E.shape == (3, 2)
    assert E[2, 1] == pytest.approx(0.018272) and E[1, 1] == pytest.approx(0.018272 / 3) and np.all(E[:, 0] == 0)
    assert d.v_T(100.0) == pytest.approx(0.889 + 0.3)
    assert d.v_D(np.array([0.0, 200.0])) == pytest.approx([0.92, 0.92 + 0.356])
    assert d.v_T(-5.0) == pytest.approx(0.889)
    assert d.linear_on_state and isinstance(d, LossModel)


def test_scalar_conduction_from_integrals_matches_quadrature():
    d = _dev()
    t = np.linspace(0.0, 1e-3, 200001)
    i = 50.0 + 30.0 * np.sin(2 * np.pi * 3e3 * t)  # positive current waveform
    direct = np.trapezoid(d.v_T(i) * i, t)
    via = d.E_cond_T(np.trapezoid(i, t), np.trapezoid(i * i, t))
    assert via == pytest.approx(direct, rel=1e-12)
    assert d.E_cond_D(2.0, 3.0) == pytest.approx(0.92 * 2.0 + 0.00178 * 3.0)


@pytest.mark.parametrize("param", PARAMS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0, "1.0", None, True])
def test_scalar_bad_parameter_named(param, bad):
    with pytest.raises(ParameterError, match=rf"\b{param}\b") as exc:
        _dev(**{param: bad})
    assert "TEST" in str(exc.value)


@pytest.mark.parametrize("param", ["V_ces", "V_nom", "I_nom"])
def test_scalar_ratings_must_be_positive(param):
    with pytest.raises(ParameterError, match=param):
        _dev(**{param: 0.0})


def test_scalar_vnom_above_vces_and_name():
    with pytest.raises(ParameterError, match="V_nom"):
        _dev(V_nom=1300.0)
    with pytest.raises(ParameterError, match="name"):
        _dev(name="")
    zero = _dev(E_rec_nom=0.0, R_D=0.0)  # zeros are allowed (ideal device)
    assert zero.E_rr(100, 100) == 0.0


def test_scalar_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        _dev().V_ce0 = 1.0


# ----------------------------------------------------------------- device files
@pytest.mark.parametrize("name", sorted(TABLE1))
def test_bundled_devices_hold_table1(name):
    d = load_device(name)
    assert isinstance(d, ScalarDevice) and d.name == name
    for k, v in TABLE1[name].items():
        assert getattr(d, k) == pytest.approx(v, rel=1e-12), k


def test_bundled_list_and_copies_identical():
    assert set(available_devices()) == set(TABLE1)
    for name in TABLE1:
        human = REPO / "circuits" / "devices" / f"{name}.toml"
        pkg = REPO / "src" / "pwlsim" / "data" / "devices" / f"{name}.toml"
        assert human.read_bytes() == pkg.read_bytes(), name
        text = human.read_text()
        assert "Table 1" in text and re.search(r"\[(9|10|11)\]", text)
        for k in TABLE1[name]:  # every value carries a unit comment
            assert re.search(rf"^{k}\s*=\s*[0-9.eE+-]+\s*#\s*\[(V|A|Ohm|J)\]", text, re.M), (name, k)


def test_load_device_by_path_and_errors(tmp_path):
    src = (REPO / "circuits" / "devices" / "FF450R12KT4P.toml").read_text()
    p = tmp_path / "mine.toml"
    p.write_text(src)
    assert load_device(p).E_rec_nom == pytest.approx(0.023936)
    assert load_device(str(p)).name == "FF450R12KT4P"
    p.write_text(src + "\nV_typo = 3.0\n")
    with pytest.raises(DeviceDataError, match="V_typo"):
        load_device(p)
    p.write_text(src.replace("R_D ", "#R_D "))
    with pytest.raises(DeviceDataError, match="R_D"):
        load_device(p)
    p.write_text(src.replace("V_ce0     = 0.78", "V_ce0     = -0.78"))
    with pytest.raises(DeviceDataError, match="V_ce0"):
        load_device(p)
    p.write_text("name = [unclosed")
    with pytest.raises(DeviceDataError, match="TOML"):
        load_device(p)
    with pytest.raises(DeviceDataError, match="NOPE"):
        load_device("NOPE")
    with pytest.raises(DeviceDataError, match="cannot read"):
        load_device(tmp_path / "absent.toml")


def test_load_device_table_model(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(
        'model = "table"\nname = "TAB"\n'
        "[E_on]\ni = [0.0, 100.0]\nv = [300.0]\nE = [[0.0], [1e-3]]\n"
        "[E_off]\ni = [0.0, 100.0]\nv = [300.0]\nE = [[0.0], [2e-3]]\n"
        "[E_rr]\ni = [0.0, 100.0]\nv = [300.0]\nE = [[0.0], [3e-3]]\n"
        "[v_T]\ni = [0.0, 100.0]\nv_on = [1.0, 1.5]\n"
        "[v_D]\ni = [0.0, 100.0]\nv_on = [0.9, 1.1]\n"
    )
    d = load_device(p)
    assert isinstance(d, TableDevice)
    assert d.E_off(50.0, 600.0) == pytest.approx(2e-3)  # half current, double voltage
    assert d.v_T(200.0) == pytest.approx(2.0)


# ----------------------------------------------------------------- TableDevice
def _grid_table_from(d: ScalarDevice, i_grid, v_grid):
    """Build a TableDevice from the scalar formulas, evaluated here independently."""
    I, V = np.meshgrid(i_grid, v_grid, indexing="ij")
    def e(nom):
        return nom * I / d.I_nom * V / d.V_nom
    i_on = np.array([0.0, 100.0, 400.0])
    return TableDevice(
        d.name,
        EnergyTable(i_grid, v_grid, e(d.E_on_nom), name="E_on"),
        EnergyTable(i_grid, v_grid, e(d.E_off_nom), name="E_off"),
        EnergyTable(i_grid, v_grid, e(d.E_rec_nom), name="E_rr"),
        OnStateTable(i_on, d.V_ce0 + d.R_on * i_on, name="v_T"),
        OnStateTable(i_on, d.V_D0 + d.R_D * i_on, name="v_D"),
    )


def test_table_from_scalar_reproduces_scalar():
    d = _dev()
    t = _grid_table_from(d, np.array([0.0, 50.0, 150.0, 300.0, 450.0]), np.array([200.0, 400.0, 600.0]))
    rng = np.random.default_rng(1)
    i = rng.uniform(0, 450, 200)
    v = rng.uniform(200, 600, 200)
    for meth in ("E_on", "E_off", "E_rr"):
        assert getattr(t, meth)(i, v) == pytest.approx(getattr(d, meth)(i, v), rel=1e-12, abs=1e-18)
    # extrapolation: above the current grid (linear) and outside the voltage grid (proportional)
    i2 = np.array([600.0, 900.0, 30.0, 500.0])
    v2 = np.array([800.0, 100.0, 50.0, 1000.0])
    assert t.E_off(i2, v2) == pytest.approx(d.E_off(i2, v2), rel=1e-12)
    assert t.v_T(np.array([50.0, 800.0])) == pytest.approx(d.v_T(np.array([50.0, 800.0])), rel=1e-12)
    assert t.linear_on_state and isinstance(t, LossModel)
    assert t.E_cond_T(2.0, 5.0) == pytest.approx(d.E_cond_T(2.0, 5.0), rel=1e-12)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_operating_points_are_refused_by_name(bad):
    """A NaN or infinite current, voltage, integral or temperature raises, naming the model
    and the argument (before: ScalarDevice.E_on(nan, v) returned NaN, a silent NaN loss)."""
    d = _dev()
    t = _grid_table_from(d, np.array([0.0, 150.0, 450.0]), np.array([200.0, 600.0]))
    ok = np.array([10.0, 20.0])
    for model, own in ((d, "ScalarDevice 'TEST'"), (t, "table")):
        for meth in ("E_on", "E_off", "E_rr"):
            f = getattr(model, meth)
            with pytest.raises(ParameterError, match=rf"{own}.*: i must be finite, got {bad} at index \(1,\)"):
                f(np.array([10.0, bad]), ok)
            with pytest.raises(ParameterError, match=rf"{own}.*: v must be finite"):
                f(ok, bad)
            with pytest.raises(ParameterError, match=rf"{own}.*: i must be a real number"):
                f("ten", ok)
        for meth in ("v_T", "v_D"):
            with pytest.raises(ParameterError, match=rf"{own}.*: i must be finite"):
                getattr(model, meth)(bad)
    for model, own in ((d, "ScalarDevice 'TEST'"), (t, "TableDevice")):
        for meth in ("E_cond_T", "E_cond_D"):
            with pytest.raises(ParameterError, match=rf"{own}.*: int_i must be finite"):
                getattr(model, meth)(bad, 1.0)
            with pytest.raises(ParameterError, match=rf"{own}.*: int_i2 must be finite"):
                getattr(model, meth)(1.0, [1.0, bad])
    tab = EnergyTable([0.0, 100.0], [300.0], np.ones((2, 1, 2)), T=[25.0, 125.0], name="tT")
    with pytest.raises(ParameterError, match="table tT: T_j must be finite"):
        tab(100.0, 300.0, bad)
    ons = OnStateTable([0.0, 100.0], [[0.0, 0.0], [1.5, 1.8]], T=[25.0, 125.0], name="vT")
    with pytest.raises(ParameterError, match="table vT: T_j must be finite"):
        ons(50.0, bad)
    # finite input is unchanged: 0-d in, 0-d out, negative clamped to zero
    assert d.E_on(-5.0, 300.0) == 0.0 and np.ndim(t.E_on(100.0, 300.0)) == 0


def test_table_extrapolation_rule_on_nonlinear_data():
    # E(i) = i^2 at i = 0,1,2 (v = 100 V): linear extrapolation from the last two points
    tab = EnergyTable([0.0, 1.0, 2.0], [100.0, 200.0], [[0.0, 0.0], [1.0, 3.0], [4.0, 12.0]], name="x")
    assert tab(3.0, 100.0) == pytest.approx(4.0 + (4.0 - 1.0))  # 7
    assert tab(1.5, 100.0) == pytest.approx(2.5)  # linear between 1 and 4
    assert tab(1.0, 150.0) == pytest.approx(2.0)  # linear between 1 and 3
    assert tab(1.0, 400.0) == pytest.approx(3.0 * 400 / 200)  # proportional above the grid
    assert tab(1.0, 50.0) == pytest.approx(1.0 * 50 / 100)  # proportional below the grid
    assert tab(-1.0, 100.0) == 0.0 and tab(1.0, -3.0) == 0.0  # clamped inputs
    # below the first current point: linear from the first two, clamped at 0
    low = EnergyTable([10.0, 20.0], [100.0], [[1.0], [3.0]], name="low")
    assert low(5.0, 100.0) == pytest.approx(0.0) and low(15.0, 100.0) == pytest.approx(2.0)
    assert low(0.0, 100.0) == 0.0  # would be -1 -> clamped
    # single-point axes scale proportionally
    one = EnergyTable([200.0], [400.0], [[2.0]], name="one")
    assert one(100.0, 800.0) == pytest.approx(2.0 * 0.5 * 2.0)


def test_table_temperature_interp_and_clamp():
    E = np.zeros((2, 1, 2))
    E[1, 0, :] = [1.0, 2.0]  # 1 J at 25 °C, 2 J at 125 °C for 100 A, 300 V
    tab = EnergyTable([0.0, 100.0], [300.0], E, T=[25.0, 125.0], name="tT")
    assert tab(100.0, 300.0, 75.0) == pytest.approx(1.5)
    assert tab(50.0, 300.0, 100.0) == pytest.approx(0.5 * 1.75)
    assert tab(100.0, 300.0, 175.0) == pytest.approx(2.0)  # clamped
    assert tab(100.0, 300.0, -40.0) == pytest.approx(1.0)  # clamped
    with pytest.raises(ParameterError, match="T_j"):
        tab(100.0, 300.0)
    ons = OnStateTable([0.0, 100.0], [[0.0, 0.0], [1.5, 1.8]], T=[25.0, 125.0], name="vT")
    assert ons(50.0, 125.0) == pytest.approx(0.9)
    d = TableDevice("TT", tab, tab, tab, ons, ons, T_j_default=125.0)
    assert d.E_on(100.0, 300.0) == pytest.approx(2.0)
    # temperature dependent but affine in current at each temperature: the conduction
    # energy V_0 int i + R int i^2 at T_j (default T_j_default), R = v(100 A)/100 A here
    assert d.linear_on_state
    assert d.E_cond_T(1.0, 1.0) == pytest.approx(1.8 / 100.0)
    assert d.E_cond_T(1.0, 1.0, T_j=25.0) == pytest.approx(1.5 / 100.0)
    assert d.E_cond_D(2.0, 3.0, T_j=75.0) == pytest.approx(3.0 * 1.65 / 100.0)
    d0 = TableDevice("T0", tab, tab, tab, ons, ons)  # no T_j_default: no temperature to take
    assert not d0.linear_on_state
    with pytest.raises(ParameterError, match="table vT .*depends on temperature: give T_j, or the device's T_j_default"):
        d0.E_cond_T(1.0, 1.0)
    assert d0.E_cond_T(1.0, 1.0, T_j=25.0) == pytest.approx(1.5 / 100.0)
    knee = OnStateTable([0.0, 10.0, 100.0], [[0.0, 0.0], [0.9, 1.0], [1.5, 1.8]], T=[25.0, 125.0], name="kneeT")
    with pytest.raises(DeviceDataError, match="kneeT .* not affine in current at T_j = 125 °C"):
        TableDevice("TK", tab, tab, tab, knee, ons, T_j_default=125.0).E_cond_T(1.0, 1.0)


def test_table_nonlinear_on_state_refuses_integrals():
    ons = OnStateTable([0.0, 10.0, 100.0], [0.0, 0.9, 1.5], name="knee")
    lin = OnStateTable([0.0, 100.0], [1.0, 1.5], name="lin")
    tab = EnergyTable([0.0, 1.0], [1.0], [[0.0], [1.0]], name="e")
    d = TableDevice("NL", tab, tab, tab, ons, lin)
    assert not d.linear_on_state
    with pytest.raises(DeviceDataError, match="knee"):
        d.E_cond_T(1.0, 1.0)
    assert d.E_cond_D(2.0, 4.0) == pytest.approx(1.0 * 2.0 + 0.005 * 4.0)
    assert d.v_T(55.0) == pytest.approx(0.9 + 0.6 * 0.5)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(i=[0.0, 2.0, 1.0], v=[1.0], E=[[0], [1], [2]]), "current axis"),
        (dict(i=[0.0, 1.0], v=[2.0, 2.0], E=[[0, 0], [1, 1]]), "voltage axis"),
        (dict(i=[0.0, 1.0], v=[1.0], E=[[0], [1], [2]]), "shape"),
        (dict(i=[0.0, 1.0], v=[1.0], E=[[0], [-1]]), ">= 0"),
        (dict(i=[0.0, np.nan], v=[1.0], E=[[0], [1]]), "non-finite"),
        (dict(i=[-1.0, 1.0], v=[1.0], E=[[0], [1]]), "current axis"),
        (dict(i=[0.0, 1.0], v=[1.0], E=[[[0]], [[1]]], T=[25.0, 20.0]), "temperature axis"),
    ],
)
def test_table_validation_names_table(kwargs, fragment):
    with pytest.raises(DeviceDataError, match="MYTAB") as exc:
        EnergyTable(name="MYTAB", **kwargs)
    assert fragment in str(exc.value)


def test_onstate_validation_and_device_types():
    with pytest.raises(DeviceDataError, match="VON.*strictly"):
        OnStateTable([0.0, 0.0], [1.0, 1.0], name="VON")
    with pytest.raises(DeviceDataError, match="E_on_table"):
        TableDevice("X", "not a table", None, None, None, None)


# ----------------------------------------------------------------- PLECS XML
NS = 'xmlns="http://www.plexim.com/xml/semiconductors/" version="1.1"'


def _row(vals):
    return " ".join(repr(float(x)) for x in vals)


def _energy_block(tag, i_ax, v_ax, T_ax, fn, scale=1e-3):
    """A switching-loss element; fn(i, v, T) returns energy [J]; written in units of `scale`."""
    temps = "".join(
        "<Temperature>" + "".join(f"<Voltage>{_row([fn(i, v, T) / scale for i in i_ax])}</Voltage>" for v in v_ax)
        + "</Temperature>"
        for T in T_ax
    )
    return (f"<{tag}><ComputationMethod>Table only</ComputationMethod><CurrentAxis>{_row(i_ax)}</CurrentAxis>"
            f"<VoltageAxis>{_row(v_ax)}</VoltageAxis><TemperatureAxis>{_row(T_ax)}</TemperatureAxis>"
            f'<Energy scale="{scale}">{temps}</Energy></{tag}>')


def _cond_block(i_ax, T_ax, fn):
    rows = "".join(f"<Temperature>{_row([fn(i, T) for i in i_ax])}</Temperature>" for T in T_ax)
    return (f"<ConductionLoss><ComputationMethod>Table only</ComputationMethod><CurrentAxis>{_row(i_ax)}"
            f"</CurrentAxis><TemperatureAxis>{_row(T_ax)}</TemperatureAxis>"
            f'<VoltageDrop scale="1">{rows}</VoltageDrop></ConductionLoss>')


def _pkg(cls, part, body, wrap=True):
    pkg = (f'<Package class="{cls}" vendor="Test" partnumber="{part}"><Variables/>'
           f'<SemiconductorData type="{cls}">{body}</SemiconductorData><ThermalModel><Branch type="Foster">'
           f'<RTauElement R="0.1" Tau="0.01"/></Branch></ThermalModel></Package>')
    head = '<?xml version="1.0" encoding="ISO-8859-1"?>\n'
    return head + (f"<SemiconductorLibrary {NS}>{pkg}</SemiconductorLibrary>" if wrap else pkg)


# temperature factor k(T): 1 at 25 °C, 1.4 at 125 °C (so the tests see the T axis)
def _k(T):
    return 1.0 + 0.4 * (T - 25.0) / 100.0


REF = _dev(name="REF")
I_AX = [0.0, 100.0, 300.0, 600.0]
V_AX = [0.0, 300.0, 600.0]
T_AX = [25.0, 125.0]


def _igbt_xml(wrap=True):
    body = (_energy_block("TurnOnLoss", I_AX, V_AX, T_AX, lambda i, v, T: float(REF.E_on(i, v)) * _k(T))
            + _energy_block("TurnOffLoss", I_AX, V_AX, T_AX, lambda i, v, T: float(REF.E_off(i, v)) * _k(T))
            + _cond_block(I_AX, T_AX, lambda i, T: (0.0 if i == 0 else float(REF.v_T(i))) * _k(T)))
    return _pkg("IGBT", "TESTIGBT", body, wrap)


def _diode_xml():
    v_neg = [-600.0, -300.0, 0.0]  # PLECS: diode switching losses at negative voltage
    body = (_energy_block("TurnOnLoss", [0.0], [0.0], [25.0], lambda i, v, T: 0.0)
            + _energy_block("TurnOffLoss", I_AX, v_neg, T_AX, lambda i, v, T: float(REF.E_rr(i, -v)) * _k(T))
            + _cond_block(I_AX, T_AX, lambda i, T: (0.0 if i == 0 else float(REF.v_D(i))) * _k(T)))
    return _pkg("Diode", "TESTDIODE", body)


def _check_against_ref(dev):
    i = np.array([50.0, 100.0, 250.0, 450.0, 600.0])
    v = np.array([150.0, 300.0, 450.0, 500.0, 600.0])
    for T in (25.0, 75.0, 125.0):
        k = _k(T)
        assert dev.E_on(i, v, T) == pytest.approx(REF.E_on(i, v) * k, rel=1e-12)
        assert dev.E_off(i, v, T) == pytest.approx(REF.E_off(i, v) * k, rel=1e-12)
        assert dev.E_rr(i, v, T) == pytest.approx(REF.E_rr(i, v) * k, rel=1e-12)
        ii = np.array([100.0, 200.0, 500.0])  # on-state grid is affine between 100 and 600 A
        assert dev.v_T(ii, T) == pytest.approx(REF.v_T(ii) * k, rel=1e-12)
        assert dev.v_D(ii, T) == pytest.approx(REF.v_D(ii) * k, rel=1e-12)


def test_plecs_igbt_plus_diode_files(tmp_path):
    pi, pd = tmp_path / "igbt.xml", tmp_path / "diode.xml"
    pi.write_text(_igbt_xml(), encoding="latin-1")
    pd.write_text(_diode_xml(), encoding="latin-1")
    dev = load_plecs_xml(pi, diode=pd)
    assert isinstance(dev, TableDevice) and dev.name == "TESTIGBT" and isinstance(dev, LossModel)
    _check_against_ref(dev)
    # the same from strings, bare <Package> root
    dev2 = load_plecs_xml(_igbt_xml(wrap=False), diode=_diode_xml().encode(), name="N", T_j_default=125.0)
    assert dev2.name == "N" and dev2.E_on(300.0, 500.0) == pytest.approx(0.0165 * 1.4)


def test_plecs_igbt_with_diode(tmp_path):
    i_sym = [-600.0, -300.0, -100.0, 0.0, 100.0, 300.0, 600.0]

    def e_off(i, v, T):  # IGBT turn-off at i > 0, diode recovery at i < 0
        return float(REF.E_off(i, v) if i >= 0 else REF.E_rr(-i, v)) * _k(T)

    def drop(i, T):
        if i == 0:
            return 0.0
        return (float(REF.v_T(i)) if i > 0 else -float(REF.v_D(-i))) * _k(T)

    body = (_energy_block("TurnOnLoss", i_sym, V_AX, T_AX, lambda i, v, T: float(REF.E_on(max(i, 0), v)) * _k(T))
            + _energy_block("TurnOffLoss", i_sym, V_AX, T_AX, e_off)
            + _cond_block(i_sym, T_AX, drop))
    p = tmp_path / "combo.xml"
    p.write_text(_pkg("IGBT with Diode", "COMBO", body))
    _check_against_ref(load_plecs_xml(p))
    with pytest.raises(DeviceDataError, match="diode"):
        load_plecs_xml(p, diode=_diode_xml())


def test_plecs_scale_element_and_single_temperature():
    body = (_energy_block("TurnOnLoss", [0.0, 100.0], [300.0], [25.0], lambda i, v, T: i * 1e-5)
            + _energy_block("TurnOffLoss", [0.0, 100.0], [300.0], [25.0], lambda i, v, T: i * 2e-5)
            + _cond_block([0.0, 100.0], [25.0], lambda i, T: 0.01 * i))
    xml = _pkg("IGBT", "S", body)
    # rewrite the scale attribute of TurnOnLoss as a <Scale> child element (alternative form)
    xml2 = xml.replace('<Energy scale="0.001">', "<Energy><Scale>0.001</Scale>", 1)
    diode = _pkg("Diode", "D", _energy_block("TurnOffLoss", [0.0, 100.0], [300.0], [25.0], lambda i, v, T: i * 3e-5)
                 + _cond_block([0.0, 100.0], [25.0], lambda i, T: 0.02 * i))
    for x in (xml, xml2):
        d = load_plecs_xml(x, diode=diode)
        assert d.E_on(50.0, 600.0) == pytest.approx(50 * 1e-5 * 2)  # no T_j needed: single temperature
        assert d.E_off(100.0, 300.0) == pytest.approx(2e-3)
        assert d.E_rr(100.0, 150.0) == pytest.approx(1.5e-3)  # diode file with a non-negative voltage axis
        assert d.v_D(50.0) == pytest.approx(1.0)


def _break(xml, old, new):
    assert old in xml
    return xml.replace(old, new, 1)


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda x: _break(x, "<CurrentAxis>", "<CurrentAxisX>").replace("</CurrentAxis>", "</CurrentAxisX>", 1),
         "<CurrentAxis> is missing"),
        (lambda x: _break(x, "<VoltageAxis>0.0 300.0 600.0</VoltageAxis>", ""), "<VoltageAxis> is missing"),
        (lambda x: _break(x, "<TemperatureAxis>25.0 125.0</TemperatureAxis>", "<TemperatureAxis>25.0</TemperatureAxis>"),
         "2 <Temperature> blocks"),
        (lambda x: _break(x, "<Voltage>0.0 0.0 0.0 0.0</Voltage>", "<Voltage>0.0 0.0 0.0</Voltage>"),
         "Voltage[0]"),
        (lambda x: _break(x, "<Voltage>0.0 0.0 0.0 0.0</Voltage>", ""), "Temperature[0]: 2 <Voltage> rows"),
        (lambda x: _break(x, "<Voltage>0.0 0.0 0.0 0.0</Voltage>", "<Voltage>0.0 zero 0.0 0.0</Voltage>"),
         "Voltage[0]"),
        (lambda x: _break(x, "<CurrentAxis>0.0 100.0 300.0 600.0</CurrentAxis>",
                          "<CurrentAxis>0.0 300.0 100.0 600.0</CurrentAxis>"), "CurrentAxis: axis is not strictly"),
        (lambda x: _break(x, "Table only", "Formula only"), "ComputationMethod"),
        (lambda x: _break(x, 'scale="0.001"', 'scale="milli"'), "TurnOnLoss/Energy: scale"),
        (lambda x: _break(x, '<VoltageDrop scale="1">', '<VoltageDropX scale="1">').replace(
            "</VoltageDrop>", "</VoltageDropX>"), "<VoltageDrop> is missing"),
        (lambda x: _break(x, "<TurnOffLoss>", "<TurnOffLossX>").replace("</TurnOffLoss>", "</TurnOffLossX>"),
         "<TurnOffLoss> is missing"),
        (lambda x: _break(x, "</SemiconductorLibrary>", ""), "not a well-formed XML"),
        (lambda x: "this is not XML at all", "not a well-formed XML"),
        (lambda x: _break(x, 'class="IGBT"', 'class="Thyristor"'), "Package: class 'thyristor'"),
        (lambda x: _break(x, "<SemiconductorData", "<SemiconductorDataX").replace(
            "</SemiconductorData>", "</SemiconductorDataX>"), "<SemiconductorData> is missing"),
    ],
)
def test_plecs_malformed_names_element(tmp_path, mutate, fragment):
    p = tmp_path / "bad.xml"
    p.write_text(mutate(_igbt_xml()))
    with pytest.raises(DeviceDataError) as exc:
        load_plecs_xml(p, diode=_diode_xml())
    assert fragment in str(exc.value)


def test_plecs_diode_errors(tmp_path):
    with pytest.raises(DeviceDataError, match="diode"):
        load_plecs_xml(_igbt_xml())
    with pytest.raises(DeviceDataError, match="Diode"):
        load_plecs_xml(_igbt_xml(), diode=_igbt_xml())
    with pytest.raises(DeviceDataError, match="class"):
        load_plecs_xml(_diode_xml(), diode=_diode_xml())
    with pytest.raises(DeviceDataError, match="cannot read"):
        load_plecs_xml(tmp_path / "missing.xml", diode=_diode_xml())


def test_load_device_plecs_model(tmp_path):
    (tmp_path / "i.xml").write_text(_igbt_xml())
    (tmp_path / "d.xml").write_text(_diode_xml())
    (tmp_path / "dev.toml").write_text('model = "plecs_xml"\nxml = "i.xml"\ndiode_xml = "d.xml"\nT_j_default = 25.0\n')
    d = load_device(tmp_path / "dev.toml")
    assert d.E_on(300.0, 500.0) == pytest.approx(0.0165, rel=1e-12)


def test_plecs_on_state_voltage_against_the_current_is_refused():
    """A conducting device absorbs power: negative on-state voltages at positive currents
    (a sign error in the file) were folded to positive by abs()."""
    body = (_energy_block("TurnOnLoss", I_AX, V_AX, T_AX, lambda i, v, T: float(REF.E_on(i, v)))
            + _energy_block("TurnOffLoss", I_AX, V_AX, T_AX, lambda i, v, T: float(REF.E_off(i, v)))
            + _cond_block(I_AX, T_AX, lambda i, T: -(0.0 if i == 0 else float(REF.v_T(i)))))
    with pytest.raises(DeviceDataError, match="opposite sign to the positive currents"):
        load_plecs_xml(_pkg("IGBT", "NEGV", body), diode=_diode_xml())


@pytest.mark.parametrize("body, key", [('xml = 5', "xml"), ('xml = ["i.xml"]', "xml"), ('xml = ""', "xml"),
                                       ('xml = "i.xml"\ndiode_xml = 5', "diode_xml"),
                                       ('xml = "i.xml"\ndiode_xml = true', "diode_xml")])
def test_load_device_plecs_paths_must_be_strings(tmp_path, body, key):
    """xml = 5 raised a TypeError (Path / int) from the loader."""
    (tmp_path / "i.xml").write_text(_igbt_xml())
    p = tmp_path / "dev.toml"
    p.write_text(f'model = "plecs_xml"\n{body}\n')
    with pytest.raises(DeviceDataError, match=rf"device file {re.escape(str(p))}: key {key} must be the path"):
        load_device(p)
