"""Tests of pwlsim.scenario: the paper's scenario file and its loader."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import pytest

from pwlsim import ScenarioError
from pwlsim import scenario as S
from pwlsim.scenario import (
    ASSUMPTION_NOTES,
    PHYSICAL_READINGS,
    PRINTED_READINGS,
    Readings,
    load_scenario,
    scenario_from_dict,
)

REPO = Path(__file__).resolve().parents[1]
REPO_FILE = REPO / "circuits" / "paper_scenario.toml"
PKG_FILE = REPO / "src" / "pwlsim" / "data" / "circuits" / "paper_scenario.toml"


@pytest.fixture(scope="module")
def doc():
    return tomllib.loads(REPO_FILE.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def sc():
    return load_scenario()


def _with(doc, dotted, value, delete=False):
    d = json.loads(json.dumps(doc))
    sec, _, key = dotted.rpartition(".")
    table = d[sec] if sec else d
    if delete:
        del table[key]
    else:
        table[key] = value
    return d


def test_repo_and_package_copies_identical():
    assert REPO_FILE.read_bytes() == PKG_FILE.read_bytes()


def test_loads_with_paper_values(sc):
    # Table 2
    assert sc.motor.p == 5 and sc.motor.R_s == 0.045 and sc.motor.L_d == sc.motor.L_q == 0.838e-3
    assert sc.motor.psi_m == 0.127
    assert sc.battery.dual.V_oc == 400.0 and sc.battery.conventional.V_oc == 800.0
    assert sc.converters.L_boost == 0.3e-3 and sc.converters.R_boost == 1.2e-3
    assert sc.converters.f_sw_conventional == 20e3 and sc.converters.f_sw_dual == 10e3
    # Table 3
    v = sc.vehicle
    assert (v.M_car, v.A_f, v.C_d, v.C_r, v.gear_ratio, v.r_tire) == (1642.9, 2.1, 0.32, 0.024, 7.82, 0.3289)
    # Table 1 by name
    assert sc.device("dual_inverter").name == "FS400R07A3E3_H6"
    assert sc.device("conventional_inverter").name == "FS400R12A2T4"
    assert sc.device("boost").name == "FF450R12KT4P"
    # section 3: 70 kW stack, 50 kW point
    assert sc.fuel_cell.P_rated == 70e3 and sc.operating_point.P_fc == 50e3
    assert sc.supervisor_params.P_rated == 70e3
    assert sc.readings == PRINTED_READINGS
    assert sc.cycle("highway").name == "hwfet" and sc.cycle("urban").name == "udds"


def test_default_path_is_bundled_file(sc):
    assert load_scenario(REPO_FILE).to_dict() == sc.to_dict()


def test_to_dict_is_json_and_round_trips(sc):
    d = sc.to_dict()
    d2 = json.loads(json.dumps(d))
    sc2 = scenario_from_dict(d2)
    assert sc2.to_dict() == d
    assert sc2.operating_point == sc.operating_point and sc2.readings == sc.readings
    d["motor"]["R_s"] = 1.0  # a copy: the scenario is not changed
    assert sc.to_dict()["motor"]["R_s"] == 0.045


def test_every_value_is_from_the_paper_or_a_documented_assumption(doc):
    paper = S._PAPER_VALUES
    for sec, table in doc.items():
        if not isinstance(table, dict):
            continue
        for key in table:
            dotted = f"{sec}.{key}"
            assert dotted in ASSUMPTION_NOTES or dotted in paper or f"{sec}.*" in paper, dotted
    for dotted in ASSUMPTION_NOTES:
        sec, key = dotted.split(".")
        assert key in doc[sec], dotted


def test_assumptions_marked_in_toml_comments_with_effect():
    lines = REPO_FILE.read_text(encoding="utf-8").splitlines()
    section = ""
    marked = {}
    for i, line in enumerate(lines):
        m = re.match(r"^\[(\w+)\]", line)
        if m:
            section = m.group(1)
            continue
        m = re.match(r"^(\w+)\s*=", line)
        if m and section:
            block = []
            j = i - 1
            while j >= 0 and lines[j].startswith("#"):
                block.insert(0, lines[j])
                j -= 1
            marked[f"{section}.{m.group(1)}"] = "\n".join(block)
    for dotted in ASSUMPTION_NOTES:
        sec = dotted.split(".")[0]
        # the comment block above the key, or the first key of its group, carries the note
        keys_in_sec = [k for k in marked if k.startswith(sec + ".")]
        idx = keys_in_sec.index(dotted)
        block = ""
        for k in reversed(keys_in_sec[: idx + 1]):
            block = marked[k]
            if block:
                break
        assert "ASSUMPTION" in block, dotted
        assert "Effect" in block or "Effect:" in block, dotted


@pytest.mark.parametrize("cls,names", [
    (S.ConverterParams, ["m_max"]),
    (S.SupervisorSection, ["P_min", "tau_f", "dP_max", "demand", "fc_limited"]),
    (S.OperatingPoint, ["speed_rpm", "torque"]),
    (S.DCLinkParams, ["C_fc", "R_esr_fc", "C_bat_dual"]),
    (S.SwitchingModel, [f.name for f in __import__("dataclasses").fields(S.SwitchingModel)]),
    (S.BatterySection, ["R_int"]),
    (S.Readings, list(S.READING_OPTIONS)),
])
def test_assumptions_documented_in_docstrings(cls, names):
    doc = cls.__doc__
    assert "ASSUMPTION" in doc or cls is S.Readings
    for n in names:
        assert n in doc, (cls.__name__, n)
    assert "Effect" in doc or "effect" in doc.lower()


def test_assumptions_dict(sc):
    a = sc.assumptions()
    assert a["supervisor.P_min"]["value"] == 3500.0
    assert a["operating_point.speed_rpm"]["value"] == 1500.0
    assert all(v["note"] for v in a.values())
    json.dumps(a)


# ---------------------------------------------------------------- bad scenarios
@pytest.mark.parametrize("dotted", ["motor.Ls", "supervisor.P_minimum", "readings.copper", "bogus_top"])
def test_unknown_key_names_the_dotted_key(doc, dotted):
    with pytest.raises(ScenarioError, match=re.escape(dotted)):
        scenario_from_dict(_with(doc, dotted, 1.0))


def test_unknown_section(doc):
    d = _with(doc, "extra", {"a": 1})
    with pytest.raises(ScenarioError, match="extra"):
        scenario_from_dict(d)


@pytest.mark.parametrize("dotted", ["motor.L_s", "converters.L_boost", "supervisor.tau_f", "readings.acceleration"])
def test_missing_key_named(doc, dotted):
    with pytest.raises(ScenarioError, match=re.escape(dotted)):
        scenario_from_dict(_with(doc, dotted, None, delete=True))


@pytest.mark.parametrize("dotted", ["motor.L_s", "converters.L_boost"])
@pytest.mark.parametrize("value", [0.0, -1e-3])
def test_nonpositive_inductance_named(doc, dotted, value):
    with pytest.raises(ScenarioError, match=re.escape(dotted)):
        scenario_from_dict(_with(doc, dotted, value))


@pytest.mark.parametrize("dotted", ["motor.R_s", "vehicle.M_car", "fuel_cell.E_0", "supervisor.dP_max",
                                    "operating_point.torque", "battery.R_int_dual", "dc_link.C_fc",
                                    "converters.f_sw_dual"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_named(doc, dotted, value):
    with pytest.raises(ScenarioError, match=re.escape(dotted)):
        scenario_from_dict(_with(doc, dotted, value))


def test_non_finite_in_toml_text_named(tmp_path):
    text = REPO_FILE.read_text(encoding="utf-8").replace("psi_m = 0.127", "psi_m = nan")
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=r"motor\.psi_m"):
        load_scenario(p)


def test_fc_power_above_rating(doc):
    with pytest.raises(ScenarioError, match=r"operating_point\.P_fc"):
        scenario_from_dict(_with(doc, "operating_point.P_fc", 80e3))


def test_p_min_above_rating(doc):
    with pytest.raises(ScenarioError, match=r"supervisor\.P_min"):
        scenario_from_dict(_with(doc, "supervisor.P_min", 80e3))


@pytest.mark.parametrize("dotted,value", [
    ("readings.motor_current", "amplitude"), ("supervisor.fc_limited", "ignore"),
    ("supervisor.demand", "dc"), ("motor.p", 5.5), ("motor.p", 0), ("motor.R_s", "0.045"),
    ("motor.R_s", True), ("vehicle.C_d", -0.3), ("fuel_cell.P_op_min_frac", 1.5), ("converters.m_max", 2.0),
    ("schema", "other"), ("name", 3),
])
def test_bad_values_named(doc, dotted, value):
    with pytest.raises(ScenarioError, match=re.escape(dotted)):
        scenario_from_dict(_with(doc, dotted, value))


def test_unknown_device_and_cycle_named(doc):
    with pytest.raises(ScenarioError, match=r"devices\.boost"):
        scenario_from_dict(_with(doc, "devices.boost", "NOPE123"))
    with pytest.raises(ScenarioError, match=r"cycles\.urban"):
        scenario_from_dict(_with(doc, "cycles.urban", "no_such_cycle.csv"))


def test_unreachable_operating_point_named(doc):
    # 3000 rpm at 50 kW: the FC inverter alone cannot deliver 50 kW in the linear range
    with pytest.raises(ScenarioError, match=r"operating_point.*not reachable"):
        scenario_from_dict(_with(doc, "operating_point.speed_rpm", 3000.0))
    # but the check can be skipped for drive-cycle studies
    sc = scenario_from_dict(_with(doc, "operating_point.speed_rpm", 3000.0), check_operating_point=False)
    assert sc.operating_point.speed_rpm == 3000.0


def test_boost_needs_voltage_step_up(doc):
    with pytest.raises(ScenarioError, match=r"battery\.V_conventional"):
        scenario_from_dict(_with(doc, "battery.V_conventional", 400.0))


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[motor\np = 5")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(p)


def test_with_overrides(sc):
    s2 = sc.with_overrides({"supervisor.P_min": 5e3, "readings.motor_current": "peak"})
    assert s2.supervisor.P_min == 5e3 and s2.readings.motor_current == "peak"
    assert sc.supervisor.P_min == 3500.0
    with pytest.raises(ScenarioError, match=r"supervisor\.nope"):
        sc.with_overrides({"supervisor.nope": 1.0})
    with pytest.raises(ScenarioError, match=r"motor\.L_s"):
        sc.with_overrides({"motor.L_s": -1.0})


def test_readings_records():
    assert PRINTED_READINGS.copper_in_eq19 == "twice" and PRINTED_READINGS.braking_output == "signed"
    assert PHYSICAL_READINGS.copper_in_eq19 == "once" and PHYSICAL_READINGS.m_cos_phi == "per_inverter"
    with pytest.raises(ScenarioError, match=r"readings\.boost_ripple"):
        Readings(boost_ripple="triangle")
    with pytest.raises(ScenarioError, match="unknown reading"):
        PRINTED_READINGS.replace(colour="red")
    assert PRINTED_READINGS.replace(motor_current="peak").motor_current == "peak"


def test_device_and_cycle_roles(sc):
    with pytest.raises(ScenarioError, match="devices.motor"):
        sc.device("motor")
    with pytest.raises(ScenarioError, match="cycles.rural"):
        sc.cycle("rural")


# ---------------------------------------------------------------- review fixes
def test_switching_model_defaults_are_the_control_blocks_defaults(sc):
    """The [switching_model] assumptions reproduce the values the studies hard-coded before."""
    from pwlsim.control import FOC
    from pwlsim.sources import DEFAULT_PWL_SEGMENTS

    sm = sc.switching_model
    assert sm.interleave is True and sm.pulse_inhibit is True
    assert (sm.f_fc_update, sm.f_supervisor, sm.fc_R_series_window) == (20e3, 1e3, 0.3)
    assert sm.fc_pwl_segments == DEFAULT_PWL_SEGMENTS
    foc = {f.name: f.default for f in __import__("dataclasses").fields(FOC)}
    assert (sm.sampling, sm.delay, sm.dead_time) == (foc["sampling"], foc["delay"], foc["dead_time"])
    assert sm.alpha_c(20e3) == 2 * math.pi * 20e3 / 20  # the blocks' default bandwidth, bit for bit


def test_studies_read_the_switching_model(sc):
    from pwlsim.studies import build_conventional, build_dual_inverter

    s2 = sc.with_overrides({"switching_model.interleave": False, "switching_model.f_fc_update": 10e3,
                            "switching_model.dead_time": 1e-6, "switching_model.bandwidth_divisor": 40.0,
                            "switching_model.fc_pwl_segments": 5})
    d = {type(c).__name__: c for c in build_dual_inverter(s2).controls}
    assert d["DualInverterControl"].interleave is False and d["DualInverterControl"].dead_time == 1e-6
    assert d["DualInverterControl"].alpha_c == pytest.approx(2 * math.pi * 10e3 / 40)
    assert d["FuelCellThevenin"].f_s == 10e3 and d["FuelCellThevenin"].pwl.n_segments == 5
    c = {type(x).__name__: x for x in build_conventional(s2).controls}
    assert c["BoostCurrentControl"].alpha_c == pytest.approx(2 * math.pi * 20e3 / 40)
    assert c["FOC"].dead_time == 1e-6


@pytest.mark.parametrize("dotted,value", [
    ("switching_model.interleave", 1), ("switching_model.sampling", "natural"), ("switching_model.delay", 2),
    ("switching_model.dead_time", -1e-6), ("switching_model.dead_time", 1e-4),
    ("switching_model.bandwidth_divisor", 1.0), ("switching_model.fc_pwl_segments", 1),
    ("switching_model.fc_R_series_window", 1.0), ("switching_model.f_supervisor", 0.0),
    ("switching_model.pulse_inhibit", "yes"),
])
def test_bad_switching_model_named(doc, dotted, value):
    with pytest.raises(ScenarioError, match=re.escape(dotted)):
        scenario_from_dict(_with(doc, dotted, value))


def test_c_fc_zero_rejected_naming_the_key(doc):
    with pytest.raises(ScenarioError, match=r"dc_link\.C_fc: must be > 0"):
        scenario_from_dict(_with(doc, "dc_link.C_fc", 0.0))


def test_battery_capacitor_used_and_needs_internal_resistance(doc, sc):
    from pwlsim.studies import build_conventional, build_dual_inverter

    with pytest.raises(ScenarioError, match=r"dc_link\.C_bat_dual.*battery\.R_int_dual"):
        scenario_from_dict(_with(doc, "dc_link.C_bat_dual", 1e-3))
    assert "Cbat" not in {c.name for c in build_dual_inverter(sc).circuit.components}
    s2 = sc.with_overrides({"battery.R_int_dual": 0.05, "dc_link.C_bat_dual": 2e-3,
                            "battery.R_int_conventional": 0.1, "dc_link.C_bat_conventional": 1e-3})
    dual = {c.name: c for c in build_dual_inverter(s2).circuit.components}
    conv = {c.name: c for c in build_conventional(s2).circuit.components}
    assert dual["Cbat"].C == 2e-3 and (dual["Cbat"].n1, dual["Cbat"].n2) == ("pb", "nb")
    assert conv["Cbat"].C == 1e-3 and (conv["Cbat"].n1, conv["Cbat"].n2) == ("p", "0")


def test_non_utf8_file_named(tmp_path):
    p = tmp_path / "utf16.toml"
    p.write_text(REPO_FILE.read_text(encoding="utf-8"), encoding="utf-16")
    with pytest.raises(ScenarioError, match=re.escape(str(p)) + r": scenario file is not UTF-8"):
        load_scenario(p)


@pytest.mark.parametrize("dotted,value", [
    ("vehicle.M_car", 1e300), ("vehicle.rho_air", 1e200), ("converters.f_sw_dual", 1e12),
    ("vehicle.gear_ratio", 1e6),
    # (battery.V_dual = 1e300 raised OverflowError in the drive-cycle model, pwlsim table4 a traceback)
    ("battery.V_dual", 1e300), ("battery.V_conventional", 1e300), ("battery.R_int_dual", 1e300),
    ("battery.R_int_conventional", 1e300),
])
def test_absurd_finite_values_rejected_naming_the_key(doc, dotted, value):
    with pytest.raises(ScenarioError, match=re.escape(dotted) + r": must be <="):
        scenario_from_dict(_with(doc, dotted, value))


def test_absurd_cycle_speed_named(doc, tmp_path):
    csv = tmp_path / "huge.csv"
    csv.write_text("time_s,speed_m_per_s\n0,0\n1,1e200\n2,0\n")
    with pytest.raises(ScenarioError, match=r"cycles\.highway: .*1e\+200 m/s"):
        scenario_from_dict(_with(doc, "cycles.highway", str(csv)))


def test_absurd_machine_values_give_one_line_and_no_warnings(doc):
    """psi_m = 1e300 overflows in the operating-point check: one ScenarioError with
    readable numbers, no numpy RuntimeWarnings before it."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ScenarioError, match=r"operating_point: not reachable.*m_bat = [0-9.]+e\+299") as info:
            scenario_from_dict(_with(doc, "motor.psi_m", 1e300))
    assert len(str(info.value)) < 400
