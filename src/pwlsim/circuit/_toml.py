"""TOML circuit files: the same model as the Python API, as data.

Layout::

    name = "buck"              # circuit name
    ground = "0"               # optional, default "0"
    probes = ["V(out)", "I(L1)"]

    [[components]]
    type = "voltage_source"    # or V; resistor/R, inductor/L, capacitor/C,
    name = "Vin"               # current_source/I, switch/S, diode/D,
    nodes = ["in", "0"]        # transistor/T, half_bridge, inverter3
    value = 48.0

    [[controls]]
    type = "pwm"               # pwm, schedule, spwm3
    gate = "g"
    f_sw = 20e3
    duty = 0.5

    [simulation]               # optional defaults for the CLI
    t_end = 0.02
    dt = 1e-6

Every key is a parameter of the corresponding Python class (same names, SI
units); ``nodes`` may replace the individual node keys, in their order. An
unknown key, a missing parameter or a bad value raises :class:`CircuitError`
naming the component and the key; a TOML syntax error names the line.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field

from .._errors import CircuitError, ParameterError
from . import _components as comp
from ._netlist import Circuit

__all__ = ["load_circuit", "loads_circuit", "CircuitFile", "COMPONENT_TYPES", "CONTROL_TYPES"]

COMPONENT_TYPES = {
    "resistor": comp.Resistor, "r": comp.Resistor,
    "inductor": comp.Inductor, "l": comp.Inductor,
    "capacitor": comp.Capacitor, "c": comp.Capacitor,
    "voltage_source": comp.VoltageSource, "v": comp.VoltageSource,
    "current_source": comp.CurrentSource, "i": comp.CurrentSource,
    "switch": comp.Switch, "s": comp.Switch,
    "diode": comp.Diode, "d": comp.Diode,
    "transistor": comp.Transistor, "t": comp.Transistor, "igbt": comp.Transistor,
    "half_bridge": comp.HalfBridge,
    "inverter3": comp.ThreePhaseInverter, "three_phase_inverter": comp.ThreePhaseInverter,
}

_NODE_FIELDS = {
    comp.Resistor: ("n1", "n2"), comp.Inductor: ("n1", "n2"), comp.Capacitor: ("n1", "n2"),
    comp.VoltageSource: ("n1", "n2"), comp.CurrentSource: ("n1", "n2"), comp.Switch: ("n1", "n2"),
    comp.Diode: ("anode", "cathode"), comp.Transistor: ("collector", "emitter"),
    comp.HalfBridge: ("dc_pos", "dc_neg", "out"), comp.ThreePhaseInverter: ("dc_pos", "dc_neg", "a", "b", "c"),
}


def _control_types():
    from ..control._drive import FOC, BoostCurrentControl, DualInverterControl, FuelCellThevenin, SupervisorBlock
    from ..control._pwm import PWM, SPWM3, GateSchedule

    return {"pwm": PWM, "schedule": GateSchedule, "spwm3": SPWM3, "foc": FOC, "boost_current": BoostCurrentControl,
            "dual_inverter": DualInverterControl, "fc_thevenin": FuelCellThevenin, "supervisor": SupervisorBlock}


CONTROL_TYPES = ("pwm", "schedule", "spwm3", "foc", "boost_current", "dual_inverter", "fc_thevenin", "supervisor")
_PMSM_KEYS = {"type", "name", "terminals", "p", "R_s", "L_s", "L_d", "L_q", "psi_m", "n_rpm", "theta0"}


def _build_pmsm(where, entry):
    """``type = "pmsm"``: machine parameters inline (L_s, or L_d and L_q), speed [rpm]."""
    from ..machines import PMSM, PMSMParams

    for k in entry:
        if k not in _PMSM_KEYS:
            raise CircuitError(f"{where}: unknown key {k!r} (allowed: {sorted(_PMSM_KEYS)})")
    for k in ("name", "terminals", "n_rpm"):
        if k not in entry:
            raise CircuitError(f"{where}: missing parameter {k!r}")
    kw = {k: entry[k] for k in ("p", "R_s", "L_d", "L_q", "psi_m") if k in entry}
    if "L_s" in entry:
        if "L_d" in entry or "L_q" in entry:
            raise CircuitError(f"{where}: give L_s or L_d/L_q, not both")
        kw["L_d"] = kw["L_q"] = entry["L_s"]
    terms = entry["terminals"]
    if not isinstance(terms, list) or not all(isinstance(t, str) for t in terms):
        raise CircuitError(f"{where}: terminals must be a list of node names, e.g. [\"a\", \"b\", \"c\"], got {terms!r}")
    try:
        motor = PMSMParams(**kw)
        return PMSM(entry["name"], tuple(terms), motor, entry["n_rpm"], entry.get("theta0", 0.0))
    except (CircuitError, ParameterError, TypeError, ValueError) as exc:
        raise CircuitError(f"{where}: {exc}") from None


def _resolve_control_entry(where, typ, entry, circuit):
    """Turn names and inline tables of drive controls into the objects the classes take."""
    entry = dict(entry)
    if "machine" in entry:
        name = entry["machine"]
        found = [c for c in circuit.components if getattr(c, "name", None) == name and hasattr(c, "omega_e")]
        if not found:
            raise CircuitError(f"{where}: machine {name!r} is not a pmsm component of the circuit")
        entry["machine"] = found[0]
    if typ == "fc_thevenin":
        from ..sources import FuelCellParams

        fc = entry.pop("fuel_cell", {})
        nseg = entry.pop("n_segments", 8)
        if not isinstance(fc, dict):
            raise CircuitError(f"{where}: fuel_cell must be a table of FuelCellParams values")
        if isinstance(nseg, bool) or not isinstance(nseg, int) or nseg < 1:
            raise CircuitError(f"{where}: n_segments must be an integer >= 1, got {nseg!r}")
        try:
            entry["pwl"] = FuelCellParams(**fc).pwl(int(nseg))
        except (ParameterError, TypeError, ValueError) as exc:
            raise CircuitError(f"{where}: fuel_cell: {exc}") from None
    if typ == "supervisor":
        from ..control import SupervisorParams

        sp = entry.get("params", {})
        if not isinstance(sp, dict):
            raise CircuitError(f"{where}: params must be a table of SupervisorParams values")
        try:
            entry["params"] = SupervisorParams(**sp)
        except (ParameterError, TypeError, ValueError) as exc:
            raise CircuitError(f"{where}: params: {exc}") from None
    return entry
_SIM_KEYS = {"t_end", "dt", "decimation"}
_TOP_KEYS = {"name", "ground", "probes", "components", "controls", "simulation", "description"}


@dataclass
class CircuitFile:
    """A loaded circuit file: the circuit, its control blocks and simulation defaults."""

    circuit: Circuit
    controls: list = field(default_factory=list)
    simulation: dict = field(default_factory=dict)
    path: str | None = None


def _build(cls, where, entry, skip=("type",)):
    fields = {f.name for f in dataclasses.fields(cls)}
    kw = {}
    for k, v in entry.items():
        if k in skip:
            continue
        if k == "nodes" and cls in _NODE_FIELDS:
            names = _NODE_FIELDS[cls]
            if not isinstance(v, list) or len(v) != len(names):
                raise CircuitError(f"{where}: 'nodes' must list {len(names)} nodes {list(names)}, got {v!r}")
            both = [nm for nm in names if nm in entry]
            if both:
                raise CircuitError(f"{where}: give the nodes either as 'nodes' or as {list(names)}, not both "
                                   f"({both} given twice)")
            kw.update(zip(names, v))
            continue
        if k not in fields:
            raise CircuitError(f"{where}: unknown key {k!r} (allowed: {sorted(fields | {'type', 'nodes'})})")
        kw[k] = v
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in kw
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise CircuitError(f"{where}: missing parameter(s) {missing}")
    try:
        return cls(**kw)
    except (CircuitError, ParameterError) as exc:
        raise CircuitError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise CircuitError(f"{where}: {exc}") from None


def loads_circuit(text, path=None):
    """Parse circuit-file text (see module docstring)."""
    src = path or "<string>"
    if not isinstance(text, str):
        raise CircuitError(f"{src}: circuit file text must be a string")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CircuitError(f"{src}: malformed TOML: {exc}") from None
    for k in doc:
        if k not in _TOP_KEYS:
            raise CircuitError(f"{src}: unknown top-level key {k!r} (allowed: {sorted(_TOP_KEYS)})")
    name = doc.get("name", os.path.splitext(os.path.basename(path))[0] if path else "circuit")
    ground = doc.get("ground", "0")
    if not isinstance(name, str) or not isinstance(ground, str):
        raise CircuitError(f"{src}: 'name' and 'ground' must be strings")
    if not isinstance(doc.get("description", ""), str):
        raise CircuitError(f"{src}: 'description' must be a string, got {doc['description']!r}")
    circuit = Circuit(name, ground=ground)
    comps = doc.get("components", [])
    if not isinstance(comps, list) or not comps:
        raise CircuitError(f"{src}: needs at least one [[components]] table")
    for i, entry in enumerate(comps):
        if not isinstance(entry, dict):
            raise CircuitError(f"{src}: components[{i}] must be a table")
        where = f"{src}: component {entry.get('name', '#' + str(i + 1))!r}"
        typ = entry.get("type")
        if isinstance(typ, str) and typ.lower() == "pmsm":
            circuit.add(_build_pmsm(where, entry))
            continue
        if not isinstance(typ, str) or typ.lower() not in COMPONENT_TYPES:
            raise CircuitError(f"{where}: unknown type {typ!r} (known: {sorted(set(COMPONENT_TYPES) | {'pmsm'})})")
        dev = entry.get("device")
        if path is not None and isinstance(dev, str) and (dev.endswith(".toml") or os.sep in dev) \
                and not os.path.isabs(dev):
            # a device file relative to the circuit file (as a device file's xml is to it)
            entry = {**entry, "device": os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), dev))}
        circuit.add(_build(COMPONENT_TYPES[typ.lower()], where, entry))
    probes = doc.get("probes", [])
    if not isinstance(probes, list) or not all(isinstance(p, str) for p in probes):
        raise CircuitError(f"{src}: 'probes' must be a list of strings")
    circuit.probe(*probes)
    ctypes = _control_types()
    controls = []
    if not isinstance(doc.get("controls", []), list):
        raise CircuitError(f"{src}: 'controls' must be an array of tables ([[controls]])")
    for i, entry in enumerate(doc.get("controls", [])):
        if not isinstance(entry, dict):
            raise CircuitError(f"{src}: controls[{i}] must be a table")
        typ = entry.get("type")
        where = f"{src}: control #{i + 1} ({typ})"
        if not isinstance(typ, str) or typ.lower() not in ctypes:
            raise CircuitError(f"{where}: unknown control type {typ!r} (known: {sorted(ctypes)})")
        cls = ctypes[typ.lower()]
        entry = _resolve_control_entry(where, typ.lower(), entry, circuit)
        if cls.__name__ == "GateSchedule" and "edges" in entry:
            if not isinstance(entry["edges"], list) or not all(isinstance(e, list) for e in entry["edges"]):
                raise CircuitError(f"{where}: edges must be a list of [t, gate, state] triples, got {entry['edges']!r}")
            entry = {**entry, "edges": tuple(tuple(e) for e in entry["edges"])}
        controls.append(_build(cls, where, entry))
    sim = doc.get("simulation", {})
    if not isinstance(sim, dict):
        raise CircuitError(f"{src}: [simulation] must be a table")
    for k, v in sim.items():
        if k not in _SIM_KEYS:
            raise CircuitError(f"{src}: [simulation] unknown key {k!r} (allowed: {sorted(_SIM_KEYS)})")
        # checked here, with the file named, even where the command line overrides it
        if k == "decimation":
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise CircuitError(f"{src}: [simulation] decimation must be an integer >= 1, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise CircuitError(f"{src}: [simulation] {k} must be a positive number [s], got {v!r}")
    net = circuit.compile()  # validate topology now
    bus = list(net.signals)
    probes = list(net.probes)
    for c in controls:
        for p in getattr(c, "required_probes", lambda net: ())(net):
            if p not in probes:
                try:
                    net.check_probe(p)
                except CircuitError as exc:
                    raise CircuitError(f"{src}: {type(c).__name__}: {exc}") from None
                probes.append(p)
    for c in controls:
        try:
            if "bus" in c.compile.__code__.co_varnames:
                c.compile(net, bus=bus, probes=probes)
            else:
                c.compile(net)
        except ParameterError as exc:
            raise CircuitError(f"{src}: {exc}") from None
    return CircuitFile(circuit=circuit, controls=controls, simulation=dict(sim), path=path)


def load_circuit(path):
    """Load a circuit file (see module docstring).

    Raises
    ------
    CircuitError
        Unreadable file, malformed TOML (with its line), unknown keys, bad values,
        invalid topology.
    """
    try:
        p = os.fspath(path)
    except TypeError:
        raise CircuitError(f"load_circuit: path must be a file path, got {path!r}") from None
    try:
        with open(p, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise CircuitError(f"cannot read circuit file {p!r}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CircuitError(f"{p}: circuit file is not UTF-8 text") from None
    return loads_circuit(text, path=p)
