"""TOML circuit files: the same model as the Python API, and every bad input named."""

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import buck
from pwlsim import CircuitError, PwlsimError, simulate
from pwlsim.circuit import load_circuit, loads_circuit
from pwlsim.control import PWM

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUCK = os.path.join(ROOT, "circuits", "buck.toml")

MINIMAL = """
name = "rc"
probes = ["V(out)"]

[[components]]
type = "V"
name = "V1"
nodes = ["in", "0"]
value = 1.0

[[components]]
type = "resistor"
name = "R1"
nodes = ["in", "out"]
R = 1e3

[[components]]
type = "capacitor"
name = "C1"
nodes = ["out", "0"]
C = 1e-6
"""


def test_buck_file_equals_python_api():
    cf = load_circuit(BUCK)
    assert cf.circuit.name == "buck"
    assert cf.simulation == {"t_end": 0.02, "dt": 1e-6}
    assert cf.controls == [PWM("g", 20e3, 0.5)]
    # the same circuit built in Python (values copied from the file)
    py = buck(Vin=48.0, L=100e-6, C=470e-6, R=5.0, R_L=0.01, R_esr=0.005)
    a = simulate(cf.circuit, t_end=2e-3, dt=1e-6, controls=cf.controls)
    b = simulate(py, t_end=2e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.5)], probes=["V(out)", "I(L1)", "V(sw)"])
    assert a.signal_names == ["V(out)", "I(L1)", "V(sw)"]
    assert np.array_equal(a.signals, b.signals)


def test_minimal_and_aliases():
    cf = loads_circuit(MINIMAL)
    assert cf.circuit.probes == ["V(out)"] and cf.controls == []
    r = simulate(cf.circuit, t_end=5e-3, dt=5e-5)
    assert r["V(out)"][-1] == pytest.approx(1 - math.exp(-5), rel=1e-9)


def _err(text):
    with pytest.raises(CircuitError) as exc:
        loads_circuit(text)
    return str(exc.value)


@pytest.mark.parametrize("text, line", [
    ('name = "x"\n[[components]]\ntype = "R"\nname = = 3\n', 4),
    ('name = "x"\n\n\n[[components]\ntype = "R"\n', 4),
    ('name = "x\n', 1),
    ('name = "x"\nname = "y"\n', 2),
])
def test_malformed_toml_names_the_line(text, line):
    msg = _err(text)
    assert "malformed TOML" in msg and f"line {line}" in msg


def test_unknown_keys():
    assert "unknown top-level key 'componets'" in _err(MINIMAL.replace("[[components]]", "[[componets]]", 1))
    msg = _err(MINIMAL.replace("R = 1e3", "R = 1e3\nresistance = 3"))
    assert "component 'R1'" in msg and "unknown key 'resistance'" in msg
    msg = _err(MINIMAL + "\n[simulation]\nt_end = 1.0\nstep = 1e-6\n")
    assert "[simulation] unknown key 'step'" in msg
    msg = _err(MINIMAL + '\n[[controls]]\ntype = "pwm"\ngate = "g"\nf_sw = 1e3\nduty = 0.5\nphase = 1\n')
    assert "control #1" in msg and "unknown key 'phase'" in msg


@pytest.mark.parametrize("old, new, expect", [
    ('type = "resistor"', 'type = "resistr"', "unknown type 'resistr'"),
    ('R = 1e3', 'R = -1e3', "component 'R1'"),
    ('R = 1e3', 'R = nan', "parameter R must be finite"),
    ('R = 1e3', 'R = "big"', "parameter R must be a number"),
    ('R = 1e3', '', "missing parameter(s) ['R']"),
    ('nodes = ["in", "out"]', 'nodes = ["in"]', "'nodes' must list 2 nodes"),
    ('nodes = ["in", "out"]', 'nodes = "in"', "'nodes' must list 2 nodes"),
    ('nodes = ["out", "0"]\nC = 1e-6', 'nodes = ["outx", "0"]\nC = 1e-6', "node 'out'"),
    ('probes = ["V(out)"]', 'probes = ["V(nowhere)"]', "unknown node 'nowhere'"),
    ('probes = ["V(out)"]', 'probes = "V(out)"', "'probes' must be a list of strings"),
    ('name = "rc"', 'name = 3', "'name' and 'ground' must be strings"),
])
def test_bad_values_name_the_culprit(old, new, expect):
    assert old in MINIMAL
    assert expect in _err(MINIMAL.replace(old, new, 1))


def test_bad_controls():
    sw = MINIMAL + '\n[[components]]\ntype = "switch"\nname = "S1"\nnodes = ["out", "0"]\ngate = "g"\n'
    assert loads_circuit(sw + '\n[[controls]]\ntype = "pwm"\ngate = "g"\nf_sw = 1e3\nduty = 0.5\n').controls
    assert "unknown control type 'pwn'" in _err(sw + '\n[[controls]]\ntype = "pwn"\ngate = "g"\n')
    assert "unknown gate signal 'h'" in _err(sw + '\n[[controls]]\ntype = "pwm"\ngate = "h"\nf_sw = 1e3\nduty = 0.5\n')
    assert "duty" in _err(sw + '\n[[controls]]\ntype = "pwm"\ngate = "g"\nf_sw = 1e3\nduty = 2\n')
    ok = loads_circuit(sw + '\n[[controls]]\ntype = "schedule"\nedges = [[1e-3, "g", 1], [2e-3, "g", 0]]\n')
    assert ok.controls[0].edges == ((1e-3, "g", 1), (2e-3, "g", 0))
    assert "edge" in _err(sw + '\n[[controls]]\ntype = "schedule"\nedges = [[1e-3, "g"]]\n')


def test_topology_errors_from_file():
    msg = _err(MINIMAL + '\n[[components]]\ntype = "V"\nname = "V2"\nnodes = ["in", "0"]\nvalue = 2.0\n')
    assert "loop of voltage sources" in msg and "V1" in msg and "V2" in msg


def test_file_errors(tmp_path):
    with pytest.raises(CircuitError, match="cannot read circuit file"):
        load_circuit(tmp_path / "missing.toml")
    p = tmp_path / "latin1.toml"
    p.write_bytes('name = "r\xe9sistance"\n'.encode("latin-1"))
    with pytest.raises(CircuitError, match="not UTF-8"):
        load_circuit(p)
    q = tmp_path / "bad.toml"
    q.write_text('name = "x"\n[[components]]\ntype = "R"\nname = = 3\n')
    with pytest.raises(CircuitError, match=r"bad\.toml: malformed TOML.*line 4"):
        load_circuit(q)
    # the file name is the default circuit name
    r = tmp_path / "my_rc.toml"
    r.write_text(MINIMAL.replace('name = "rc"', ""))
    assert load_circuit(r).circuit.name == "my_rc"


# ------------------------------------------------------------ property tests
def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


_TYPES = ["resistor", "R", "inductor", "capacitor", "C", "voltage_source", "current_source", "switch", "diode",
          "transistor", "igbt", "half_bridge", "inverter3", "bogus", 3, True]
_KEYS = ["name", "nodes", "R", "L", "C", "value", "R_esr", "waveform", "amplitude", "frequency", "phase", "signal",
         "gate", "R_on", "V_f", "V_ce0", "anode", "cathode", "n1", "n2", "antiparallel", "device", "color"]
_CKEYS = ["gate", "f_sw", "duty", "t0", "gate_comp", "dead_time", "edges", "inverter", "f_c", "m", "f_e", "sampling"]
_scalar = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.booleans(),
                    st.sampled_from(["in", "out", "0", "g", "sine", "dc", "", "x y"]), st.text(max_size=3))
_value = st.one_of(_scalar, st.lists(_scalar, max_size=4), st.lists(st.lists(_scalar, max_size=3), max_size=3))
_component = st.fixed_dictionaries({"type": st.sampled_from(_TYPES)}, optional={k: _value for k in _KEYS})
_control = st.fixed_dictionaries({"type": st.sampled_from(["pwm", "schedule", "spwm3", "x"])},
                                 optional={k: _value for k in _CKEYS})


def _document(top, comps, ctls):
    out = [f"{k} = {_toml_value(v)}" for k, v in top.items()]
    for sec, tables in (("components", comps), ("controls", ctls)):
        for t in tables:
            out.append(f"[[{sec}]]")
            out += [f"{k} = {_toml_value(v)}" for k, v in t.items()]
    return "\n".join(out)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.fixed_dictionaries({}, optional={"name": _scalar, "ground": _scalar, "probes": _value, "other": _scalar}),
       st.lists(_component, max_size=6), st.lists(_control, max_size=2))
def test_arbitrary_component_tables_load_or_raise_pwlsim_errors(top, comps, ctls):
    text = _document(top, comps, ctls)
    try:
        loads_circuit(text)
    except PwlsimError:
        pass


_BUCK_TEXT = open(BUCK).read()


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(_KEYS + _CKEYS + ["type", "t_end", "dt", "decimation"]), _value),
                min_size=1, max_size=3),
       st.integers(0, 7))
def test_mutated_valid_file_loads_or_raises_pwlsim_errors(mutations, where):
    # One valid file, a few keys of one table overwritten by arbitrary values: this
    # reaches the parameter validation of every component type and control.
    import tomllib

    doc = tomllib.loads(_BUCK_TEXT)
    tables = doc["components"] + doc["controls"] + [doc["simulation"]]
    target = tables[where % len(tables)]
    for k, v in mutations:
        target[k] = v
    comps, ctls = doc.pop("components"), doc.pop("controls")
    sim = doc.pop("simulation")
    text = _document(doc, comps, ctls) + "\n[simulation]\n" + "\n".join(f"{k} = {_toml_value(v)}" for k, v in sim.items())
    try:
        loads_circuit(text)
    except PwlsimError:
        pass


_TOKENS = list('[]{}="\'.,#\n abcRLC0123456789e-+_') + ["nan", "inf", "true", "type", "components", "name",
                                                           "[[components]]\n", 'type = "R"\n', "nodes = "]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from(_TOKENS), max_size=60).map("".join))
def test_arbitrary_text_loads_or_raises_pwlsim_errors(text):
    try:
        loads_circuit(text)
    except PwlsimError:
        pass


@pytest.mark.parametrize("extra, expect", [
    ("controls = 5\n", "'controls' must be an array of tables"),
    ('\n[[controls]]\ntype = "schedule"\nedges = 5\n', "edges must be a list of [t, gate, state] triples"),
])
def test_wrong_toml_structure_is_a_one_line_error(extra, expect):
    sw = MINIMAL + '\n[[components]]\ntype = "switch"\nname = "S1"\nnodes = ["out", "0"]\ngate = "g"\n'
    text = extra + sw if extra.startswith("controls") else sw + extra
    assert expect in _err(text)


def test_pmsm_terminals_must_be_a_list():
    text = ('[[components]]\ntype = "voltage_source"\nname = "V"\nnodes = ["a", "0"]\nvalue = 1.0\n'
            '[[components]]\ntype = "pmsm"\nname = "M"\nterminals = "abc"\nn_rpm = 1000.0\n')
    assert "terminals must be a list of node names" in _err(text)


def test_nodes_given_twice_are_refused():
    """'nodes' and n1/n2 in one entry: refused (which one won depended on key order)."""
    text = open(BUCK).read().replace('name = "RL"\nnodes = ["out", "0"]', 'name = "RL"\nnodes = ["out", "0"]\nn1 = "sw"')
    assert 'n1 = "sw"' in text
    with pytest.raises(CircuitError, match="RL.*either as 'nodes' or as \\['n1', 'n2'\\], not both"):
        loads_circuit(text)


@pytest.mark.parametrize("old, new, match", [
    ('inductor = "Lb"', 'inductor = "Cfc"', "inductor 'Cfc' is a capacitor, not an inductor"),
    ('v_in_probe = "V(fc)"', 'v_in_probe = "I(Lb)"', "v_in_probe must be a voltage"),
    ('current_probe = "I(Dfc)"', 'current_probe = "V(fc)"', "current_probe must be a current"),
])
def test_control_references_of_the_wrong_kind_are_refused(old, new, match):
    text = open(os.path.join(ROOT, "circuits", "conventional.toml")).read()
    assert old in text
    with pytest.raises(PwlsimError, match=match):
        cf = loads_circuit(text.replace(old, new))
        simulate(cf.circuit, controls=cf.controls, t_end=1e-6, dt=1e-6)


@pytest.mark.parametrize("old, new", [
    ('current_probe = "I(Dfc)"', 'current_probe = "i(Dfc)"'),
    ('v_in_probe = "V(fc)"', 'v_in_probe = "v (fc)"'),
])
def test_control_probes_in_any_syntax_simulate_accepts(old, new):
    """A block's probe is checked with the probe parser simulate() uses (lower case and
    spaces are valid probes there, and were refused by a prefix test)."""
    text = open(os.path.join(ROOT, "circuits", "conventional.toml")).read()
    assert old in text
    cf = loads_circuit(text.replace(old, new))
    r = simulate(cf.circuit, controls=cf.controls, t_end=2e-6, dt=1e-6)
    assert len(r.t) == 3


@pytest.mark.parametrize("old, new, match", [
    ('description = "48 V to 24 V buck converter, 20 kHz, CCM at 5 ohm"', "description = 5", "'description' must be a string"),
    ('antiparallel = false', 'antiparallel = false\ndevice = 5', "device must be a power-module name"),
])
def test_labels_must_be_strings(old, new, match):
    text = open(BUCK).read()
    assert old in text
    with pytest.raises(CircuitError, match=match):
        loads_circuit(text.replace(old, new, 1))


@pytest.mark.parametrize("entry, expect", [
    ('t_end = "0.02"', "[simulation] t_end must be a positive number"),
    ("dt = -1e-6", "[simulation] dt must be a positive number"),
    ("dt = nan", "[simulation] dt must be a positive number"),
    ("decimation = 0", "[simulation] decimation must be an integer >= 1"),
    ("decimation = true", "[simulation] decimation must be an integer >= 1"),
])
def test_simulation_values_are_checked_with_the_file_named(entry, expect):
    """[simulation] values are checked when the file is read (a bad t_end was ignored
    where --t-end overrode it, and otherwise named no file)."""
    msg = _err(MINIMAL + f"\n[simulation]\n{entry}\n")
    assert msg.startswith("<string>: ") and expect in msg, msg  # (loads_circuit's source name)


def test_a_relative_device_file_is_found_beside_the_circuit_file(tmp_path, monkeypatch):
    """device = "mods/x.toml" resolves against the circuit file's directory (it resolved
    against the working directory once the name was checked, so the file loaded only from
    its own folder; review)."""
    import shutil
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "circuits" / "devices" / "FS400R12A2T4.toml"
    proj = tmp_path / "proj"
    (proj / "mods").mkdir(parents=True)
    shutil.copy(src, proj / "mods" / "x.toml")
    text = MINIMAL + '\n[[components]]\ntype = "half_bridge"\nname = "hb"\nnodes = ["in", "0", "sw"]\n' \
                     'device = "mods/x.toml"\n\n[[components]]\ntype = "resistor"\nname = "Rsw"\n' \
                     'nodes = ["sw", "0"]\nR = 10.0\n'
    (proj / "c.toml").write_text(text)
    monkeypatch.chdir(tmp_path)  # not the circuit file's folder
    cf = load_circuit(proj / "c.toml")
    dev = [c for c in cf.circuit.components if c.name == "hb"][0].device
    assert Path(dev) == proj / "mods" / "x.toml"
