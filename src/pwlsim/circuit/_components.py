"""Circuit components: frozen parameter records, validated on construction.

Every component names its nodes by string. Two-terminal elements follow the SPICE
sign convention: the branch current is positive when it flows from the first node
through the element to the second node, and the branch voltage is ``v(n1) - v(n2)``.

Multi-terminal blocks (:class:`Transistor`, :class:`HalfBridge`,
:class:`ThreePhaseInverter`) expand into primitive elements
(:meth:`Component.primitives`), so a three-phase inverter is one line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._errors import CircuitError

__all__ = [
    "Component",
    "Resistor",
    "Inductor",
    "Capacitor",
    "VoltageSource",
    "CurrentSource",
    "Switch",
    "Diode",
    "Transistor",
    "HalfBridge",
    "ThreePhaseInverter",
    "PRIMITIVE_KINDS",
]

#: Kinds of primitive element the state-space compiler understands.
PRIMITIVE_KINDS = ("R", "L", "C", "V", "I", "SW", "T", "D")


#: characters a name may not contain: the probe syntax ``V(a,b)``, ``I(R1)`` (a node
#: named like a component's internal node, ``C1:esr``, is refused by the netlist)
_RESERVED = "(),"


def _check_name(name):
    if not isinstance(name, str) or not name or any(c.isspace() or c in _RESERVED for c in name):
        raise CircuitError(f"component name {name!r} must be a non-empty string without spaces or any of {_RESERVED!r}")


def _check_node(comp, node):
    if not isinstance(node, str) or not node or any(c.isspace() or c in _RESERVED for c in node):
        raise CircuitError(f"{comp}: node name {node!r} must be a non-empty string without spaces or any of "
                           f"{_RESERVED!r}")


def _number(comp, pname, value):
    """float(value) for a real number (not a bool or a string, which float() would take)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise CircuitError(f"{comp}: parameter {pname} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise CircuitError(f"{comp}: parameter {pname} must be a number, got {value!r}") from None


def _positive(comp, pname, value, allow_zero=False):
    """Validate a physical parameter: finite, > 0 (or >= 0)."""
    v = _number(comp, pname, value)
    if not math.isfinite(v) or (v < 0 or (v == 0 and not allow_zero)):
        bound = ">= 0" if allow_zero else "> 0"
        raise CircuitError(f"{comp}: parameter {pname} must be finite and {bound}, got {value!r}")
    return v


def _finite(comp, pname, value):
    v = _number(comp, pname, value)
    if not math.isfinite(v):
        raise CircuitError(f"{comp}: parameter {pname} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Primitive:
    """One primitive element after expansion (internal).

    Attributes
    ----------
    kind : str
        One of :data:`PRIMITIVE_KINDS`.
    name : str
        Unique element name (dotted for expanded blocks, e.g. ``"inv.a.T_hi"``).
    n1, n2 : str
        Nodes (anode/collector first for switching devices).
    value : float
        R [Ω], L [H], C [F]; the DC value [V] or [A] of a source; unused otherwise.
    R_s : float
        Series resistance of an inductor, on-resistance of a switching device [Ω].
    V_f : float
        Forward threshold voltage of a switching device [V].
    gate : str
        Gate signal of a controlled switching device ("" for a diode).
    waveform : str
        Sources: "dc", "sine" or "signal".
    amplitude, frequency, phase : float
        Sine sources: value = amplitude * sin(2π f t + phase) [V or A], [Hz], [rad].
    signal : str
        Sources driven by a control signal: the signal's name.
    speed_signal : str
        Speed-driven sine sources (back-EMF): the bus signal giving the angular
        frequency [rad/s]; the amplitude is ``amplitude`` times that signal.
    parent : str
        Name of the user-level component this primitive came from.
    """

    kind: str
    name: str
    n1: str
    n2: str
    value: float = 0.0
    R_s: float = 0.0
    V_f: float = 0.0
    gate: str = ""
    waveform: str = "dc"
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    signal: str = ""
    parent: str = ""
    speed_signal: str = ""


class Component:
    """Base class of user-level components."""

    name: str

    def nodes(self):  # pragma: no cover - overridden
        raise NotImplementedError

    def primitives(self):  # pragma: no cover - overridden
        raise NotImplementedError

    def _validate_nodes(self):
        _check_name(self.name)
        ns = self.nodes()
        for n in ns:
            _check_node(self.name, n)


@dataclass(frozen=True)
class Resistor(Component):
    """Linear resistor.

    Parameters
    ----------
    name : str
    n1, n2 : str
        Nodes.
    R : float
        Resistance [Ω], > 0.
    """

    name: str
    n1: str
    n2: str
    R: float

    def __post_init__(self):
        self._validate_nodes()
        object.__setattr__(self, "R", _positive(self.name, "R", self.R))

    def nodes(self):
        return (self.n1, self.n2)

    def primitives(self):
        return [Primitive("R", self.name, self.n1, self.n2, value=self.R, parent=self.name)]


@dataclass(frozen=True)
class Inductor(Component):
    """Inductor with optional series resistance; its current is a state.

    Parameters
    ----------
    name : str
    n1, n2 : str
        Nodes; the current is positive from n1 to n2.
    L : float
        Inductance [H], > 0.
    R : float, optional
        Series resistance (winding, ESR) [Ω], >= 0. Default 0.
    """

    name: str
    n1: str
    n2: str
    L: float
    R: float = 0.0

    def __post_init__(self):
        self._validate_nodes()
        object.__setattr__(self, "L", _positive(self.name, "L", self.L))
        object.__setattr__(self, "R", _positive(self.name, "R", self.R, allow_zero=True))

    def nodes(self):
        return (self.n1, self.n2)

    def primitives(self):
        return [Primitive("L", self.name, self.n1, self.n2, value=self.L, R_s=self.R, parent=self.name)]


@dataclass(frozen=True)
class Capacitor(Component):
    """Capacitor with optional ESR; its voltage is a state.

    Parameters
    ----------
    name : str
    n1, n2 : str
        Nodes; the voltage state is v(n1) - v(n2).
    C : float
        Capacitance [F], > 0.
    R_esr : float, optional
        Equivalent series resistance [Ω], >= 0. Default 0. With ESR > 0 the
        capacitor expands into a resistor ``NAME.esr`` and an ideal capacitor in
        series through an internal node ``NAME:esr``.
    """

    name: str
    n1: str
    n2: str
    C: float
    R_esr: float = 0.0

    def __post_init__(self):
        self._validate_nodes()
        object.__setattr__(self, "C", _positive(self.name, "C", self.C))
        object.__setattr__(self, "R_esr", _positive(self.name, "R_esr", self.R_esr, allow_zero=True))

    def nodes(self):
        return (self.n1, self.n2)

    def primitives(self):
        if self.R_esr > 0:
            mid = f"{self.name}:esr"
            return [
                Primitive("R", f"{self.name}.esr", self.n1, mid, value=self.R_esr, parent=self.name),
                Primitive("C", self.name, mid, self.n2, value=self.C, parent=self.name),
            ]
        return [Primitive("C", self.name, self.n1, self.n2, value=self.C, parent=self.name)]


_WAVEFORMS = ("dc", "sine", "signal")


def _source_fields(comp):
    if comp.waveform not in _WAVEFORMS:
        raise CircuitError(f"{comp.name}: waveform must be one of {_WAVEFORMS}, got {comp.waveform!r}")
    object.__setattr__(comp, "value", _finite(comp.name, "value", comp.value))
    object.__setattr__(comp, "amplitude", _finite(comp.name, "amplitude", comp.amplitude))
    object.__setattr__(comp, "phase", _finite(comp.name, "phase", comp.phase))
    if comp.speed_signal and comp.waveform != "sine":
        raise CircuitError(f"{comp.name}: speed_signal needs waveform 'sine'")
    if comp.waveform == "sine":
        object.__setattr__(comp, "frequency", _positive(comp.name, "frequency", comp.frequency,
                                                        allow_zero=bool(comp.speed_signal)))
    else:
        object.__setattr__(comp, "frequency", _finite(comp.name, "frequency", comp.frequency))
    if comp.waveform == "signal" and (not isinstance(comp.signal, str) or not comp.signal):
        raise CircuitError(f"{comp.name}: a source with waveform 'signal' needs a signal name")
    # parameters the waveform does not use are refused, not ignored (a forgotten
    # waveform = "sine" would otherwise give a DC source without a word)
    unused = [p for p in ("amplitude", "frequency", "phase") if comp.waveform != "sine" and getattr(comp, p) != 0.0]
    if comp.waveform != "signal" and comp.signal:
        unused.append("signal")
    if unused:
        raise CircuitError(f"{comp.name}: {', '.join(unused)} given, but waveform {comp.waveform!r} does not use "
                           f"{'it' if len(unused) == 1 else 'them'} (waveform 'sine' takes amplitude, frequency and "
                           "phase; 'signal' takes signal)")


def _source_primitives(comp, kind):
    base = dict(n1=comp.n1, n2=comp.n2, parent=comp.name)
    if comp.waveform == "dc":
        return [Primitive(kind, comp.name, value=comp.value, waveform="dc", **base)]
    if comp.waveform == "signal":
        return [Primitive(kind, comp.name, value=comp.value, waveform="signal", signal=comp.signal, **base)]
    return [
        Primitive(
            kind,
            comp.name,
            value=comp.value,
            waveform="sine",
            amplitude=comp.amplitude,
            frequency=comp.frequency,
            phase=comp.phase,
            speed_signal=comp.speed_signal,
            **base,
        )
    ]


@dataclass(frozen=True)
class VoltageSource(Component):
    """Independent voltage source, v(n1) - v(n2) = value.

    Parameters
    ----------
    name : str
    n1, n2 : str
        Positive and negative node.
    value : float
        DC value [V]; for a sine source the DC offset; for a signal source the
        initial value before the first control sample.
    waveform : {"dc", "sine", "signal"}
        ``"sine"``: value + amplitude·sin(2π·frequency·t + phase), represented
        exactly (no discretization error). ``"signal"``: held constant between
        control samples at the value of the named control signal.
    amplitude : float
        Sine amplitude [V].
    frequency : float
        Sine frequency [Hz].
    phase : float
        Sine phase [rad].
    signal : str
        Control signal name for ``waveform="signal"``.
    speed_signal : str
        A sine whose angular frequency [rad/s] is this bus signal and whose
        amplitude is ``amplitude`` times it (a back-EMF ``psi omega sin(theta)``),
        both held between the signal's updates, the phase continuous; ``frequency``
        [Hz] is then the initial value.
    """

    name: str
    n1: str
    n2: str
    value: float = 0.0
    waveform: str = "dc"
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    signal: str = ""
    speed_signal: str = ""

    def __post_init__(self):
        self._validate_nodes()
        _source_fields(self)

    def nodes(self):
        return (self.n1, self.n2)

    def primitives(self):
        return _source_primitives(self, "V")


@dataclass(frozen=True)
class CurrentSource(VoltageSource):
    """Independent current source; the current flows from n1 through the source to n2.

    Parameters are those of :class:`VoltageSource`, in [A].
    """

    def primitives(self):
        return _source_primitives(self, "I")


def _gate_name(comp, gate):
    if not isinstance(gate, str) or not gate or any(c.isspace() for c in gate):
        raise CircuitError(f"{comp}: gate signal name {gate!r} must be a non-empty string without spaces")
    return gate


@dataclass(frozen=True)
class Switch(Component):
    """Ideal bidirectional switch, conducting while its gate signal is high.

    Parameters
    ----------
    name : str
    n1, n2 : str
        Nodes.
    gate : str
        Gate signal name.
    R_on : float, optional
        On-resistance [Ω], >= 0 (0: ideal short). Off: open circuit.
    """

    name: str
    n1: str
    n2: str
    gate: str
    R_on: float = 0.0

    def __post_init__(self):
        self._validate_nodes()
        _gate_name(self.name, self.gate)
        object.__setattr__(self, "R_on", _positive(self.name, "R_on", self.R_on, allow_zero=True))

    def nodes(self):
        return (self.n1, self.n2)

    def primitives(self):
        return [Primitive("SW", self.name, self.n1, self.n2, R_s=self.R_on, gate=self.gate, parent=self.name)]


@dataclass(frozen=True)
class Diode(Component):
    """Diode: ideal, or piecewise linear (forward voltage V_f in series with R_on).

    It conducts while its current (anode to cathode) is positive and blocks while
    its voltage is below V_f.

    Parameters
    ----------
    name : str
    anode, cathode : str
        Nodes.
    V_f : float, optional
        Forward threshold voltage [V], >= 0. Default 0 (ideal).
    R_on : float, optional
        Forward (on-state) resistance [Ω], >= 0. Default 0.
    """

    name: str
    anode: str
    cathode: str
    V_f: float = 0.0
    R_on: float = 0.0

    def __post_init__(self):
        self._validate_nodes()
        object.__setattr__(self, "V_f", _positive(self.name, "V_f", self.V_f, allow_zero=True))
        object.__setattr__(self, "R_on", _positive(self.name, "R_on", self.R_on, allow_zero=True))

    def nodes(self):
        return (self.anode, self.cathode)

    def primitives(self):
        return [Primitive("D", self.name, self.anode, self.cathode, R_s=self.R_on, V_f=self.V_f, parent=self.name)]


def _check_device(name, device):
    """A component's ``device``: "" (none) or a module :func:`pwlsim.devices.load_device` loads."""
    if not isinstance(device, str):
        raise CircuitError(f"{name}: parameter device must be a power-module name (a string), got {device!r}")
    if device:
        from ..devices import load_device
        from .._errors import DeviceDataError

        try:
            load_device(device)
        except DeviceDataError as exc:
            raise CircuitError(f"{name}: parameter device = {device!r}: {exc}") from None


@dataclass(frozen=True)
class Transistor(Component):
    """Unidirectional transistor (IGBT or MOSFET without reverse conduction), with an
    optional anti-parallel diode.

    The transistor ``NAME.T`` conducts collector→emitter while its gate is high and
    its current is positive; the diode ``NAME.D`` (anode at the emitter) carries
    the reverse current. Conduction losses are therefore attributed exactly to
    the device that carries the current.

    Parameters
    ----------
    name : str
    collector, emitter : str
        Nodes.
    gate : str
        Gate signal name.
    V_ce0, R_on : float, optional
        Transistor on-state threshold [V] and resistance [Ω] in the electrical
        model (0: ideal). Default 0.
    V_f, R_D : float, optional
        Anti-parallel diode threshold [V] and resistance [Ω]. Default 0.
    antiparallel : bool, optional
        Include the anti-parallel diode. Default True.
    device : str, optional
        Power module whose loss data apply: a bundled name or a device file
        (:func:`pwlsim.devices.load_device`); :func:`pwlsim.losses.extract_losses`
        uses it where no ``devices`` mapping is given.
    """

    name: str
    collector: str
    emitter: str
    gate: str
    V_ce0: float = 0.0
    R_on: float = 0.0
    V_f: float = 0.0
    R_D: float = 0.0
    antiparallel: bool = True
    device: str = ""

    def __post_init__(self):
        self._validate_nodes()
        _gate_name(self.name, self.gate)
        for p in ("V_ce0", "R_on", "V_f", "R_D"):
            object.__setattr__(self, p, _positive(self.name, p, getattr(self, p), allow_zero=True))
        _check_device(self.name, self.device)
        if not isinstance(self.antiparallel, (bool, np.bool_)):
            raise CircuitError(f"{self.name}: parameter antiparallel must be true or false, got {self.antiparallel!r}")

    def nodes(self):
        return (self.collector, self.emitter)

    def primitives(self):
        out = [
            Primitive(
                "T",
                f"{self.name}.T",
                self.collector,
                self.emitter,
                R_s=self.R_on,
                V_f=self.V_ce0,
                gate=self.gate,
                parent=self.name,
            )
        ]
        if self.antiparallel:
            out.append(
                Primitive("D", f"{self.name}.D", self.emitter, self.collector, R_s=self.R_D, V_f=self.V_f, parent=self.name)
            )
        return out


@dataclass(frozen=True)
class HalfBridge(Component):
    """Half-bridge leg: two transistors with anti-parallel diodes.

    Expands into ``NAME.hi`` (collector at ``dc_pos``, emitter at ``out``) and
    ``NAME.lo`` (collector at ``out``, emitter at ``dc_neg``).

    Parameters
    ----------
    name : str
    dc_pos, dc_neg, out : str
        Nodes.
    gate_hi, gate_lo : str, optional
        Gate signals; default ``NAME.hi`` and ``NAME.lo``.
    V_ce0, R_on, V_f, R_D : float, optional
        Electrical on-state model of every transistor and diode (0: ideal).
    device : str, optional
        Power module of its devices (as :class:`Transistor`'s ``device``): the loss
        model :func:`pwlsim.losses.extract_losses` uses where no ``devices`` is given.
    """

    name: str
    dc_pos: str
    dc_neg: str
    out: str
    gate_hi: str = ""
    gate_lo: str = ""
    V_ce0: float = 0.0
    R_on: float = 0.0
    V_f: float = 0.0
    R_D: float = 0.0
    device: str = ""

    def __post_init__(self):
        self._validate_nodes()
        for g, default in (("gate_hi", f"{self.name}.hi"), ("gate_lo", f"{self.name}.lo")):
            if getattr(self, g) == "":
                object.__setattr__(self, g, default)
            elif not isinstance(getattr(self, g), str):
                raise CircuitError(f"{self.name}: parameter {g} must be a gate name (a string; \"\" for the "
                                   f"default {default!r}), got {getattr(self, g)!r}")
        _gate_name(self.name, self.gate_hi)
        _gate_name(self.name, self.gate_lo)
        for p in ("V_ce0", "R_on", "V_f", "R_D"):
            object.__setattr__(self, p, _positive(self.name, p, getattr(self, p), allow_zero=True))
        _check_device(self.name, self.device)

    def nodes(self):
        return (self.dc_pos, self.dc_neg, self.out)

    def transistors(self):
        kw = dict(V_ce0=self.V_ce0, R_on=self.R_on, V_f=self.V_f, R_D=self.R_D, device=self.device)
        return [
            Transistor(f"{self.name}.hi", self.dc_pos, self.out, self.gate_hi, **kw),
            Transistor(f"{self.name}.lo", self.out, self.dc_neg, self.gate_lo, **kw),
        ]

    def primitives(self):
        out = []
        for t in self.transistors():
            for p in t.primitives():
                out.append(Primitive(**{**p.__dict__, "parent": self.name}))
        return out


@dataclass(frozen=True)
class ThreePhaseInverter(Component):
    """Three-phase two-level inverter: three :class:`HalfBridge` legs ``NAME.a/b/c``.

    Gate signals are ``NAME.a.hi``, ``NAME.a.lo``, ... (six in all).

    Parameters
    ----------
    name : str
    dc_pos, dc_neg : str
        DC-link nodes.
    a, b, c : str
        Phase output nodes.
    V_ce0, R_on, V_f, R_D : float, optional
        Electrical on-state model of every device (0: ideal).
    device : str, optional
        Power module of its devices (as :class:`Transistor`'s ``device``): the loss
        model :func:`pwlsim.losses.extract_losses` uses where no ``devices`` is given.
    """

    name: str
    dc_pos: str
    dc_neg: str
    a: str
    b: str
    c: str
    V_ce0: float = 0.0
    R_on: float = 0.0
    V_f: float = 0.0
    R_D: float = 0.0
    device: str = ""

    def __post_init__(self):
        self._validate_nodes()
        for p in ("V_ce0", "R_on", "V_f", "R_D"):
            object.__setattr__(self, p, _positive(self.name, p, getattr(self, p), allow_zero=True))
        _check_device(self.name, self.device)

    def nodes(self):
        return (self.dc_pos, self.dc_neg, self.a, self.b, self.c)

    def legs(self):
        kw = dict(V_ce0=self.V_ce0, R_on=self.R_on, V_f=self.V_f, R_D=self.R_D, device=self.device)
        return [HalfBridge(f"{self.name}.{ph}", self.dc_pos, self.dc_neg, n, **kw) for ph, n in zip("abc", (self.a, self.b, self.c))]

    def gates(self):
        return [g for leg in self.legs() for g in (leg.gate_hi, leg.gate_lo)]

    def primitives(self):
        out = []
        for leg in self.legs():
            for p in leg.primitives():
                out.append(Primitive(**{**p.__dict__, "parent": self.name}))
        return out
