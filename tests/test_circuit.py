"""Circuit description: components, topology checks and bad input.

Every bad input must raise the package's own exception (a PwlsimError subclass)
with the culprit named in the message.
"""

import math

import numpy as np
import pytest

from pwlsim import CircuitError, ParameterError, PwlsimError, simulate
from pwlsim.circuit import (
    Capacitor,
    Circuit,
    CurrentSource,
    Diode,
    HalfBridge,
    Inductor,
    Resistor,
    Switch,
    ThreePhaseInverter,
    Transistor,
    VoltageSource,
    parse_probe,
)
from pwlsim.control import PWM, GateSchedule


def _rc():
    return Circuit("rc").add(VoltageSource("V1", "in", "0", value=1.0)).add(Resistor("R1", "in", "out", R=1.0)).add(
        Capacitor("C1", "out", "0", C=1e-6))


# ------------------------------------------------------------ expansion and indexing
def test_blocks_expand_into_named_primitives():
    c = Circuit("inv").add(VoltageSource("Vdc", "p", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for ph in "abc":
        c.add(Resistor("R" + ph, ph, "n", R=1.0))
    net = c.compile()
    names = [net.prims[k].name for k in net.devices]
    assert names[:4] == ["inv.a.hi.T", "inv.a.hi.D", "inv.a.lo.T", "inv.a.lo.D"]
    assert len(names) == 12
    assert net.gates == ["inv.a.hi", "inv.a.lo", "inv.b.hi", "inv.b.lo", "inv.c.hi", "inv.c.lo"]
    # the anti-parallel diode's anode is the emitter
    d = net.prims[net.prim_by_name("inv.b.lo.D")]
    assert (d.n1, d.n2) == ("0", "b")
    assert net.nodes[0] == "0"


def test_capacitor_esr_and_inductor_resistance():
    c = Circuit("x").add(VoltageSource("V1", "in", "0", value=1.0))
    c.add(Capacitor("C1", "in", "0", C=1e-6, R_esr=0.1)).add(Inductor("L1", "in", "0", L=1e-3, R=0.2))
    net = c.compile()
    assert [net.prims[k].name for k in net.resistors] == ["C1.esr"]
    assert "C1:esr" in net.nodes
    assert net.state_names() == ["I(L1)", "V(C1)"]
    assert net.prims[net.inductors[0]].R_s == 0.2


def test_half_bridge_default_gate_names():
    hb = HalfBridge("leg", "p", "n", "o")
    assert (hb.gate_hi, hb.gate_lo) == ("leg.hi", "leg.lo")


def test_parse_probe():
    assert parse_probe("V(a)") == ("V", ("a",))
    assert parse_probe(" v( a , b ) ") == ("V", ("a", "b"))
    assert parse_probe("I(L1)") == ("I", ("L1",))


# ------------------------------------------------------------ names
def test_duplicate_component_name():
    c = _rc().add(Resistor("R1", "out", "0", R=2.0))
    with pytest.raises(CircuitError, match="duplicate component name 'R1'"):
        c.compile()


def test_duplicate_name_after_expansion():
    # Transistor "S" expands to "S.T" and "S.D": a resistor called "S.T" collides
    c = _rc().add(Transistor("S", "in", "out", gate="g")).add(Resistor("S.T", "out", "0", R=1.0))
    with pytest.raises(CircuitError, match=r"duplicate element name 'S\.T'"):
        c.compile()


@pytest.mark.parametrize("bad", ["", "a b", 3, None, "R(1)", "a,b"])
def test_bad_component_and_node_names(bad):
    # (parentheses and commas broke probe parsing)
    with pytest.raises(CircuitError, match="name"):
        Resistor(bad, "a", "b", R=1.0)
    with pytest.raises(CircuitError, match="R9"):
        Resistor("R9", bad, "b", R=1.0)


def test_unknown_gate_in_control():
    with pytest.raises(ParameterError, match="unknown gate signal 'gx'"):
        simulate(_rc().add(Switch("S1", "out", "0", gate="g")), t_end=1e-3, dt=1e-5, controls=[PWM("gx", 1e3, 0.5)])
    with pytest.raises(ParameterError, match="unknown gate signal 'nope'"):
        simulate(_rc().add(Switch("S1", "out", "0", gate="g")), t_end=1e-3, dt=1e-5,
                 controls=[GateSchedule(((1e-4, "nope", 1),))])


def test_not_a_component_or_control():
    with pytest.raises(CircuitError, match="not a pwlsim component"):
        Circuit("x").add("R1")
    with pytest.raises(ParameterError, match="'foo' is not a pwlsim control block"):
        simulate(_rc(), t_end=1e-3, dt=1e-5, controls=["foo"])
    with pytest.raises(ParameterError, match=r"unknown keyword argument\(s\) \['tend'\]"):
        simulate(_rc(), t_end=1e-3, dt=1e-5, tend=3)
    with pytest.raises(ParameterError, match="unknown setting"):
        simulate(_rc(), t_end=1e-3, dt=1e-5, settings={"itol": 1e-9})
    with pytest.raises(CircuitError, match="expected a Circuit or Netlist"):
        simulate("rc.toml", t_end=1e-3, dt=1e-5)


# ------------------------------------------------------------ topology
def test_node_with_single_connection():
    c = _rc().add(Resistor("Rdangling", "out", "nowhere", R=1.0))
    with pytest.raises(CircuitError, match="node 'nowhere' has a single connection.*Rdangling"):
        c.compile()


def test_part_not_connected_to_ground():
    c = _rc().add(Resistor("Rx", "x", "y", R=1.0)).add(Capacitor("Cx", "x", "y", C=1e-6))
    with pytest.raises(CircuitError, match=r"nodes \['x', 'y'\] are not connected to ground"):
        c.compile()


def test_no_ground_node():
    c = Circuit("g").add(VoltageSource("V1", "a", "b", value=1.0)).add(Resistor("R1", "a", "b", R=1.0))
    with pytest.raises(CircuitError, match="no ground node '0'"):
        c.compile()
    # another reference node is fine
    assert Circuit("g", components=c.components, ground="b").compile().nodes[0] == "b"


def test_element_shorted_on_itself():
    with pytest.raises(CircuitError, match="R2.*both terminals on node 'out'"):
        _rc().add(Resistor("R2", "out", "out", R=1.0)).compile()


def test_loop_of_voltage_sources():
    c = Circuit("vv").add(VoltageSource("Va", "a", "0", value=1.0)).add(VoltageSource("Vb", "a", "0", value=2.0))
    c.add(Resistor("R1", "a", "0", R=1.0))
    with pytest.raises(CircuitError, match="loop of voltage sources/capacitors: Va, Vb"):
        c.compile()


def test_loop_of_voltage_source_and_capacitors():
    c = Circuit("vc").add(VoltageSource("Vs", "a", "0", value=1.0)).add(Capacitor("C1", "a", "b", C=1e-6))
    c.add(Capacitor("C2", "b", "0", C=1e-6)).add(Resistor("R1", "b", "0", R=1.0))
    with pytest.raises(CircuitError, match="loop of voltage sources/capacitors") as exc:
        c.compile()
    assert all(n in str(exc.value) for n in ("Vs", "C1", "C2"))
    # with ESR the loop has a resistance and is legal
    c2 = Circuit("vc").add(VoltageSource("Vs", "a", "0", value=1.0)).add(Capacitor("C1", "a", "0", C=1e-6, R_esr=0.01))
    c2.add(Resistor("R1", "a", "0", R=1.0))
    c2.compile()


def test_cutset_of_current_sources():
    c = Circuit("ii").add(CurrentSource("Ia", "0", "a", value=1.0)).add(CurrentSource("Ib", "a", "0", value=2.0))
    c.add(Resistor("R1", "b", "0", R=1.0)).add(Resistor("R2", "b", "0", R=1.0))
    with pytest.raises(CircuitError, match=r"current source Ia is in a cutset.*\['a'\]"):
        c.compile()


def test_cutset_of_current_source_and_inductor():
    c = Circuit("il").add(CurrentSource("Is", "0", "a", value=1.0)).add(Inductor("L1", "a", "b", L=1e-3))
    c.add(Resistor("R1", "b", "0", R=1.0))
    with pytest.raises(CircuitError, match=r"current source Is is in a cutset of current sources/inductors.*\['a'\]"):
        c.compile()


def test_inductor_only_cutset_is_legal():
    # star point of three windings: no source involved -> compiles, 3 states
    c = Circuit("star")
    for ph in "abc":
        c.add(VoltageSource("V" + ph, ph, "0", value=1.0)).add(Inductor("L" + ph, ph, "n", L=1e-3, R=1.0))
    assert c.compile().n_states == 3


# ------------------------------------------------------------ parameters
BAD_VALUES = [0.0, -1.0, math.nan, math.inf, -math.inf, "x", None]


@pytest.mark.parametrize("value", BAD_VALUES)
@pytest.mark.parametrize(
    "make, pname",
    [
        (lambda v: Resistor("Rbad", "a", "0", R=v), "R"),
        (lambda v: Inductor("Lbad", "a", "0", L=v), "L"),
        (lambda v: Capacitor("Cbad", "a", "0", C=v), "C"),
    ],
    ids=["R", "L", "C"],
)
def test_non_positive_or_non_finite_RLC(make, pname, value):
    with pytest.raises(CircuitError) as exc:
        make(value)
    msg = str(exc.value)
    assert f"{pname}bad" in msg and f"parameter {pname}" in msg


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf, "x"])
@pytest.mark.parametrize(
    "make, pname",
    [
        (lambda v: Inductor("Lr", "a", "0", L=1e-3, R=v), "R"),
        (lambda v: Capacitor("Cr", "a", "0", C=1e-6, R_esr=v), "R_esr"),
        (lambda v: Diode("Dr", "a", "0", V_f=v), "V_f"),
        (lambda v: Switch("Sr", "a", "0", gate="g", R_on=v), "R_on"),
        (lambda v: Transistor("Tr", "a", "0", gate="g", V_ce0=v), "V_ce0"),
        (lambda v: HalfBridge("Hr", "p", "0", "a", R_D=v), "R_D"),
        (lambda v: VoltageSource("Vr", "a", "0", value=v), "value"),
        (lambda v: VoltageSource("Vr", "a", "0", waveform="sine", amplitude=1.0, frequency=v), "frequency"),
    ],
    ids=["L.R", "C.R_esr", "D.V_f", "SW.R_on", "T.V_ce0", "HB.R_D", "V.value", "V.frequency"],
)
def test_bad_secondary_parameters(make, pname, value):
    if pname == "value" and value == -1.0:
        make(value)  # a negative source value is fine
        return
    with pytest.raises(CircuitError, match=pname):
        make(value)


def test_source_waveform_checks():
    with pytest.raises(CircuitError, match="V1: waveform must be one of"):
        VoltageSource("V1", "a", "0", waveform="square")
    with pytest.raises(CircuitError, match="V1: parameter frequency must be finite and > 0"):
        VoltageSource("V1", "a", "0", waveform="sine", amplitude=1.0)
    with pytest.raises(CircuitError, match="V1: a source with waveform 'signal' needs a signal name"):
        VoltageSource("V1", "a", "0", waveform="signal")


@pytest.mark.parametrize("dt, t_end, culprit", [
    (0.0, 1e-3, "dt"), (-1e-6, 1e-3, "dt"), (math.nan, 1e-3, "dt"), (math.inf, 1e-3, "dt"), ("1u", 1e-3, "dt"),
    (1e-6, 0.0, "t_end"), (1e-6, -1.0, "t_end"), (1e-6, math.nan, "t_end"), (1e-6, math.inf, "t_end"),
    (1e-2, 1e-3, "exceeds t_end"),
])
def test_bad_step_or_end_time(dt, t_end, culprit):
    with pytest.raises(ParameterError, match=culprit):
        simulate(_rc(), t_end=t_end, dt=dt)


@pytest.mark.parametrize("kw, culprit", [
    ({"decimation": 0}, "decimation"), ({"decimation": 2.0}, "decimation"),
    ({"settings": {"buffer": 0}}, "buffer"), ({"settings": {"max_iter": -1}}, "max_iter"),
    ({"x0": [1.0, 2.0]}, "x0"), ({"x0": [math.nan]}, "x0"),
])
def test_bad_run_options(kw, culprit):
    with pytest.raises(ParameterError, match=culprit):
        simulate(_rc(), t_end=1e-3, dt=1e-5, **kw)


@pytest.mark.parametrize("kw, culprit", [
    ({"f_sw": 0.0}, "f_sw"), ({"f_sw": math.nan}, "f_sw"), ({"duty": 1.5}, "duty"), ({"duty": -0.1}, "duty"),
    ({"dead_time": -1e-6}, "dead_time"), ({"dead_time": 30e-6}, "dead_time"),
])
def test_bad_pwm_parameters(kw, culprit):
    args = {"gate": "g", "f_sw": 20e3, "duty": 0.5, **kw}
    with pytest.raises(ParameterError, match=culprit):
        PWM(**args)


# ------------------------------------------------------------ probes
@pytest.mark.parametrize("probe, culprit", [
    ("V(nowhere)", "unknown node 'nowhere'"),
    ("V(out,nowhere)", "unknown node 'nowhere'"),
    ("I(R7)", "unknown element 'R7'"),
    ("P(R1)", "expected V(node)"),
    ("V(out", "expected V(node)"),
    ("V()", "expected V(node)"),
    ("I(R1,C1)", "expected V(node)"),
    ("V(a,b,c)", "expected V(node)"),
])
def test_bad_probe(probe, culprit):
    with pytest.raises(CircuitError) as exc:
        simulate(_rc(), t_end=1e-3, dt=1e-5, probes=[probe])
    assert f"probe {probe!r}" in str(exc.value) and culprit in str(exc.value)
    with pytest.raises(CircuitError) as exc:
        _rc().probe(probe).compile()
    assert culprit in str(exc.value)


@pytest.mark.parametrize("probes", ["V(out)", [3], [None]])
def test_probes_must_be_a_list_of_strings(probes):
    with pytest.raises(CircuitError, match="probes must be a sequence of strings"):
        simulate(_rc(), t_end=1e-3, dt=1e-5, probes=probes)


def test_default_probes_are_the_states():
    # Regression: the default probes were net.state_names() -> 'V(C1)', not a valid
    # probe (V() takes nodes), so this failed with "unknown node 'C1'".
    c = Circuit("d").add(VoltageSource("V1", "in", "0", value=2.0)).add(Inductor("L1", "in", "x", L=1e-3, R=1.0))
    c.add(Capacitor("C1", "x", "0", C=1e-6)).add(Capacitor("C2", "x", "y", C=1e-6)).add(Resistor("R2", "y", "0", R=1.0))
    r = simulate(c, t_end=1e-4, dt=1e-6)
    assert r.signal_names == ["I(L1)", "V(x)", "V(x,y)"]
    np.testing.assert_allclose(r.signals[-1], r.final_state, rtol=1e-12)


def test_all_errors_share_the_base_class():
    for cls in (CircuitError, ParameterError):
        assert issubclass(cls, PwlsimError) and issubclass(cls, ValueError)


@pytest.mark.parametrize("kw, unused", [
    ({"amplitude": 10.0, "frequency": 50.0}, "amplitude, frequency"), ({"phase": 0.3}, "phase"),
    ({"signal": "vref"}, "signal"),
])
def test_source_parameters_its_waveform_does_not_use_are_refused(kw, unused):
    # a forgotten waveform = "sine" gave a DC source without a word
    with pytest.raises(CircuitError, match=f"V1: {unused} given, but waveform 'dc'"):
        VoltageSource("V1", "a", "0", value=1.0, **kw)
    with pytest.raises(CircuitError, match="I1: .* given, but waveform 'dc'"):
        CurrentSource("I1", "a", "0", value=1.0, **kw)


@pytest.mark.parametrize("make, pname", [
    (lambda v: Resistor("R1", "a", "0", R=v), "R"), (lambda v: Inductor("L1", "a", "0", L=v), "L"),
    (lambda v: VoltageSource("V1", "a", "0", value=v), "value"),
])
@pytest.mark.parametrize("value", [True, "5"])
def test_bools_and_strings_are_not_numbers(make, pname, value):
    with pytest.raises(CircuitError, match=f"parameter {pname} must be a number"):
        make(value)


def test_antiparallel_must_be_a_bool():
    with pytest.raises(CircuitError, match="antiparallel must be true or false"):
        Transistor("T1", "a", "0", gate="g", antiparallel="false")


@pytest.mark.parametrize("kw, culprit", [
    ({"t_end": True}, "t_end"), ({"decimation": True}, "decimation"), ({"settings": 5}, "settings"),
    ({"x0": "a"}, "x0"), ({"out": 5}, "out"), ({"controls": 5}, "controls"),
])
def test_bad_argument_types_are_parameter_errors(kw, culprit):
    args = {"t_end": 1e-3, "dt": 1e-5, **kw}
    with pytest.raises(ParameterError, match=culprit):
        simulate(_rc(), **args)


@pytest.mark.filterwarnings("ignore::pwlsim.AccuracyWarning")  # (tau = 1 us beside dt = 10 us: the
# loss integrals' Simpson rule is off, which this test of argument types does not read)
def test_zero_dimensional_arrays_are_numbers():
    r = simulate(_rc(), t_end=np.array(1e-3), dt=np.array(1e-5))
    assert r.stats["steps"] == 100


@pytest.mark.filterwarnings("ignore::pwlsim.AccuracyWarning")  # (tau = 1 us beside dt = 10 us: the
# loss integrals' Simpson rule is off, which this test of argument types does not read)
def test_numpy_scalars_are_converted():
    # (a numpy integer reaching the kernel compiled another specialisation of it)
    a = simulate(_rc(), t_end=np.float64(1e-3), dt=np.float32(1e-5), decimation=np.int32(2), controls=None)
    b = simulate(_rc(), t_end=1e-3, dt=float(np.float32(1e-5)), decimation=2)
    assert np.array_equal(a.signals, b.signals)


def test_a_node_named_like_an_internal_node_is_refused():
    # it merged with the capacitor's internal ESR node without a word
    c = Circuit("esr").add(VoltageSource("V1", "a", "0", value=1.0)).add(Resistor("R1", "a", "b", R=1.0))
    c.add(Capacitor("C1", "b", "0", C=1e-6, R_esr=0.1)).add(Resistor("R2", "C1:esr", "0", R=1.0))
    c.add(Resistor("R3", "b", "C1:esr", R=1.0))
    with pytest.raises(CircuitError, match="node 'C1:esr' of 'R2' is an internal node of component 'C1'"):
        c.compile()


def test_compile_is_remembered_until_the_circuit_changes():
    c = _rc()
    a = c.compile()
    assert c.compile() is a
    c.probe("V(out)")
    b = c.compile()
    assert b is not a and "V(out)" in b.probes
    c.components.append(Resistor("R9", "out", "0", R=5.0))  # the list itself, not add()
    d = c.compile()
    assert d is not b and "R9" in {p.name for p in d.prims}
    c.components[-1] = Resistor("R9", "out", "0", R=7.0)  # an equal-named replacement
    e = c.compile()
    assert e is not d and next(p.value for p in e.prims if p.name == "R9") == 7.0
    c.name = "renamed"
    assert c.compile().name == "renamed"


def test_a_signal_source_nothing_writes_is_refused():
    """waveform="signal" holds its initial value until a block writes the signal; with no
    writer at all (a misspelt name) that is a ParameterError naming the source."""
    c = Circuit("sig")
    c.add(VoltageSource("Vin", "in", "0", value=48.0, waveform="signal", signal="nosuch"))
    c.add(Resistor("R1", "in", "0", R=1.0))
    with pytest.raises(ParameterError, match="Vin: signal 'nosuch' is written by no control block"):
        simulate(c, t_end=1e-5, dt=1e-6)


@pytest.mark.parametrize("make, match", [
    (lambda: PWM("g", 20e3, 0.5, gate_comp="g"), "gate_comp must differ from gate"),
    (lambda: GateSchedule(5), "edges must be a sequence"),
    (lambda: GateSchedule([5]), "must be \\(t, gate, state\\)"),
    (lambda: GateSchedule([(0.0, "g", 1), (0.0, "g", 0)]), "both 0 and 1 at t = 0.0"),
])
def test_bad_gate_blocks_are_parameter_errors(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_pwm_without_complementary_gate_may_say_none():
    """gate_comp=None means no complementary gate, as the default "" does."""
    assert PWM("g", 20e3, 0.5, gate_comp=None).gates() == ("g",) == PWM("g", 20e3, 0.5).gates()


def test_device_name_must_load():
    """``device`` names the module whose loss data apply: a name that is no bundled module
    and no device file is refused by the component (it was accepted and never read)."""
    from pwlsim.circuit import HalfBridge, ThreePhaseInverter, Transistor

    assert HalfBridge("hb", "p", "0", "a", device="FS400R12A2T4").device == "FS400R12A2T4"
    for make in (lambda d: Transistor("S1", "p", "a", "g", device=d),
                 lambda d: HalfBridge("hb", "p", "0", "a", device=d),
                 lambda d: ThreePhaseInverter("inv", "p", "0", "a", "b", "c", device=d)):
        with pytest.raises(CircuitError, match=r"parameter device = 'NOPE'.*not bundled"):
            make("NOPE")
        with pytest.raises(CircuitError, match="parameter device must be a power-module name"):
            make(5)


def test_half_bridge_gate_names_must_be_strings():
    """gate_hi / gate_lo: "" means the default name; 0.0 or None silently meant it too."""
    from pwlsim.circuit import HalfBridge

    assert HalfBridge("hb", "p", "0", "a").gate_hi == "hb.hi"
    assert HalfBridge("hb", "p", "0", "a", gate_lo="g2").gate_lo == "g2"
    for bad in (0.0, None, 1):
        with pytest.raises(CircuitError, match="parameter gate_hi must be a gate name"):
            HalfBridge("hb", "p", "0", "a", gate_hi=bad)
