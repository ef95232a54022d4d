"""Gate-signal generators (modulators) that run inside the kernel.

Each is a frozen parameter record that compiles, against a netlist, into one
kernel block (an integer kind and a row of float parameters); see
:mod:`pwlsim.kernel._blocks` for the in-kernel behaviour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._errors import ParameterError
from ..kernel._blocks import BLK_PWM, BLK_SCHEDULE, BLK_SPWM3

__all__ = ["PWM", "GateSchedule", "SPWM3", "ControlBlock"]


class ControlBlock:
    """Protocol of in-kernel blocks: ``compile(netlist) -> (kind, params, n_state, t_first)``.

    Blocks that use the signal bus say which signals they read and write
    (:meth:`bus_reads`, :meth:`bus_writes`), so that :func:`pwlsim.simulate` can
    refuse a read of a signal nothing writes (a misspelt name would read 0).
    """

    def compile(self, netlist):  # pragma: no cover - protocol
        raise NotImplementedError

    def bus_reads(self):
        """Bus signals this block reads (names); checked against the writers."""
        return ()

    def bus_writes(self):
        """Bus signals this block writes (names); by default those it initialises."""
        init = getattr(self, "initial_bus", None)
        return tuple(init()) if init is not None else ()

    def gates(self):
        """Gate signals this block drives; two blocks may not drive one gate."""
        return ()


def _inverter_gates(inv):
    return tuple(f"{inv}.{ph}.{s}" for ph in "abc" for s in ("hi", "lo"))


def _gate(netlist, owner, name):
    if name not in netlist.gates:
        raise ParameterError(f"{owner}: unknown gate signal {name!r} (circuit gates: {netlist.gates[:12]})")
    return netlist.gates.index(name)


def _num(owner, pname, v, lo=None, hi=None, lo_open=False):
    """``v`` as a float, or a :class:`ParameterError` naming ``owner`` and ``pname``.

    Refuses what is not a number (strings and bools too, which ``float()`` would
    take), a Python integer beyond the float range, a non-finite value, and one
    outside ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``; ``None``: unbounded).
    """
    if isinstance(v, (bool, np.bool_, str, bytes)):  # (float() would take them)
        raise ParameterError(f"{owner}: {pname} must be a number, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}: {pname} must be a number, got {v!r}") from None
    except OverflowError:  # (an int beyond 1.8e308; its repr may be hundreds of digits)
        raise ParameterError(f"{owner}: {pname} is beyond the float range (|{pname}| > 1.8e308)") from None
    rng = f"{'(' if lo_open else '['}{lo}, {hi}]"
    if not math.isfinite(f):
        raise ParameterError(f"{owner}: {pname} = {v!r} must be a finite number"
                             + (f" in {rng}" if lo is not None or hi is not None else ""))
    if (lo is not None and (f < lo or (lo_open and f == lo))) or (hi is not None and f > hi):
        raise ParameterError(f"{owner}: {pname} = {v!r} is outside {rng}")
    return f


#: the farthest a carrier phase (PWM's t0, the t_c0 of the three-phase blocks) may lie
#: from t = 0, in periods: beyond it the period is lost in the phase's rounding
#: (ulp(t0) > 2e-7 of a period), and a t0 of 1e300 s left a block that never ran
PHASE_PERIODS_MAX = 1e9


def _phase(owner, pname, v, f):
    """A carrier phase or start instant ``v`` [s] of a block at frequency ``f`` [Hz], checked.

    A finite number (see :func:`_num`) at most :data:`PHASE_PERIODS_MAX` periods
    from t = 0; ``f`` must have been checked (finite, > 0).
    """
    t = _num(owner, pname, v)
    if abs(t) * float(f) > PHASE_PERIODS_MAX:
        raise ParameterError(f"{owner}: {pname} = {v!r} s is more than {PHASE_PERIODS_MAX:.0e} periods of {f!r} Hz "
                             "from t = 0: the period would be lost in its rounding (give the phase within a period)")
    return t


def _last_start(t0, f):
    """Period starts ``t0 + k/f``: for ``t0 < 0`` the last at or before t = 0, else ``t0``.

    A negative start is a phase shift: the periods before the last one would only
    queue edges that are over before the run starts.
    """
    if t0 < 0.0:
        T = 1.0 / f
        t0 = t0 + math.floor(-t0 / T) * T
        if t0 > 0.0:  # (rounding)
            t0 -= T
    return t0


def _choice(owner, pname, v, options):
    """``v`` if it is one of the names ``options`` (a mapping's keys), else a :class:`ParameterError`.

    (A list or other unhashable value would raise ``TypeError`` from ``in``.)
    """
    if not isinstance(v, str) or v not in options:
        raise ParameterError(f"{owner}: {pname} must be one of {list(options)}, got {v!r}")
    return v


@dataclass(frozen=True)
class PWM(ControlBlock):
    """Fixed-frequency, fixed-duty PWM.

    Parameters
    ----------
    gate : str
        Gate signal switched on at the start of each period.
    f_sw : float
        Switching frequency [Hz].
    duty : float
        Duty cycle in [0, 1].
    t0 : float, optional
        Start of the first period [s] (phase shift). Default 0.
    gate_comp : str, optional
        Complementary gate (on while ``gate`` is off, apart from dead time).
    dead_time : float, optional
        Delay [s] before a gate turns on after its complement turned off.
    """

    gate: str
    f_sw: float
    duty: float
    t0: float = 0.0
    gate_comp: str = ""
    dead_time: float = 0.0

    def __post_init__(self):
        _num("PWM", "f_sw", self.f_sw, 0.0, None, lo_open=True)
        _num("PWM", "duty", self.duty, 0.0, 1.0)
        _phase("PWM", "t0", self.t0, self.f_sw)
        dt = _num("PWM", "dead_time", self.dead_time, 0.0)
        T = 1.0 / self.f_sw
        if 0.0 < self.duty < 1.0 and (self.duty * T + dt >= T or dt >= self.duty * T):
            raise ParameterError(f"PWM: dead_time ({dt:g} s) must be shorter than both the on ({self.duty * T:g} s) "
                                 f"and the off ({(1.0 - self.duty) * T:g} s) intervals")
        if dt >= T:
            # (at duty 0 or 1 the dead time only delays the gate that is on throughout; a
            # delay of a period or more is not a dead time)
            raise ParameterError(f"PWM: dead_time ({dt:g} s) must be shorter than the period 1/f_sw ({T:g} s)")
        if not isinstance(self.gate, str) or not self.gate:
            raise ParameterError(f"PWM: gate must be a gate name, got {self.gate!r}")
        if self.gate_comp is None:  # (None: no complementary gate, as "")
            object.__setattr__(self, "gate_comp", "")
        if not isinstance(self.gate_comp, str):
            raise ParameterError(f"PWM: gate_comp must be a gate name (empty: none), got {self.gate_comp!r}")
        if self.gate_comp == self.gate:
            raise ParameterError(f"PWM: gate_comp must differ from gate (both {self.gate!r}): the complementary "
                                 "gate is driven with the inverted signal")

    def gates(self):
        return (self.gate, self.gate_comp) if self.gate_comp else (self.gate,)

    def compile(self, netlist):
        g = _gate(netlist, "PWM", self.gate)
        gc = _gate(netlist, "PWM", self.gate_comp) if self.gate_comp else -1
        t0 = _last_start(self.t0, self.f_sw)  # (t0 < 0: a phase shift)
        par = np.array([self.f_sw, self.duty, t0, g, gc, self.dead_time], float)
        return BLK_PWM, par, 1, t0


@dataclass(frozen=True)
class GateSchedule(ControlBlock):
    """Gate edges at given instants: ``edges = [(t [s], gate, state 0/1), ...]``.

    Edges may fall anywhere inside a step: the kernel splits the step there.
    """

    edges: tuple

    def __post_init__(self):
        ed = []
        if isinstance(self.edges, (str, bytes)) or not hasattr(self.edges, "__iter__"):
            raise ParameterError(f"GateSchedule: edges must be a sequence of (t, gate, state), got {self.edges!r}")
        for e in self.edges:
            if isinstance(e, (str, bytes)) or not hasattr(e, "__len__") or len(e) != 3:
                raise ParameterError(f"GateSchedule: edge {e!r} must be (t, gate, state)")
            if not isinstance(e[1], str) or not e[1]:
                raise ParameterError(f"GateSchedule: gate of edge {e!r} must be a gate name")
            t = _num("GateSchedule", "t", e[0], 0.0)
            if e[2] not in (0, 1, True, False):
                raise ParameterError(f"GateSchedule: state of edge {e!r} must be 0 or 1")
            ed.append((t, str(e[1]), int(e[2])))
        ed.sort(key=lambda e: e[0])
        seen = {}
        for t, g, v in ed:
            if seen.get((t, g), v) != v:
                raise ParameterError(f"GateSchedule: gate {g!r} has edges to both 0 and 1 at t = {t!r} s")
            seen[(t, g)] = v
        object.__setattr__(self, "edges", tuple(ed))

    def gates(self):
        return tuple(dict.fromkeys(g for _, g, _ in self.edges))

    def compile(self, netlist):
        par = [float(len(self.edges))]
        for t, g, v in self.edges:
            par += [t, float(_gate(netlist, "GateSchedule", g)), float(v)]
        par.append(np.inf)
        t_first = self.edges[0][0] if self.edges else np.inf
        return BLK_SCHEDULE, np.array(par, float), 1, t_first


_SAMPLING = {"natural": 0, "regular_symmetric": 1, "regular_asymmetric": 2}
#: zero-sequence injection: none (plain SPWM, the paper's) or min-max (SVPWM-equivalent)
_ZERO_SEQ = {"none": 0.0, "minmax": 1.0}


@dataclass(frozen=True)
class SPWM3(ControlBlock):
    """Three-phase sinusoidal PWM with a triangular carrier, open loop.

    Reference of phase x (x = 0, 1, 2 for a, b, c), normalised to u_dc/2:
    ``r_x = m cos(2 pi f_e t + theta0 - x 2 pi/3)``; the upper switch of a leg is on
    while the reference exceeds the carrier (-1..1, minimum at ``t_c0``).

    Parameters
    ----------
    inverter : str
        Name of a :class:`~pwlsim.circuit.ThreePhaseInverter` (gates
        ``NAME.a.hi`` ...).
    f_c : float
        Carrier frequency [Hz].
    m : float
        Modulation index (peak phase reference / (u_dc/2)), in [0, 1.5].
    f_e : float
        Reference frequency [Hz].
    theta0 : float, optional
        Reference phase at t = 0 [rad].
    t_c0 : float, optional
        An instant of carrier minimum [s] (carrier phase; interleaving). Default 0.
    sampling : {"natural", "regular_symmetric", "regular_asymmetric"}
    dead_time : float, optional
        [s]. Default 0.
    zero_sequence : {"none", "minmax"}
        Zero-sequence injection added to the three references: none (plain SPWM,
        the paper's default) or min-max (the carrier-based equivalent of space-vector
        modulation; linear up to m = 2/sqrt(3)).
    """

    inverter: str
    f_c: float
    m: float
    f_e: float
    theta0: float = 0.0
    t_c0: float = 0.0
    sampling: str = "natural"
    dead_time: float = 0.0
    zero_sequence: str = "none"

    def __post_init__(self):
        if not isinstance(self.inverter, str) or not self.inverter:
            raise ParameterError(f"SPWM3: inverter must be the name of a ThreePhaseInverter (a string), got "
                                 f"{self.inverter!r}")
        _num("SPWM3", "f_c", self.f_c, 0.0, None, lo_open=True)
        _num("SPWM3", "m", self.m, 0.0, 1.5)
        _choice("SPWM3", "zero_sequence", self.zero_sequence, _ZERO_SEQ)
        _num("SPWM3", "f_e", self.f_e, 0.0)
        _num("SPWM3", "theta0", self.theta0)
        _phase("SPWM3", "t_c0", self.t_c0, self.f_c)
        _num("SPWM3", "dead_time", self.dead_time, 0.0, 0.25 / self.f_c)
        _choice("SPWM3", "sampling", self.sampling, _SAMPLING)

    def gates(self):
        return _inverter_gates(self.inverter)

    def compile(self, netlist):
        gates = [_gate(netlist, f"SPWM3({self.inverter})", f"{self.inverter}.{ph}.{s}") for ph in "abc" for s in ("hi", "lo")]
        half = 0.5 / self.f_c
        # first half period starting at or before t = 0 at a carrier minimum
        k0 = math.floor((0.0 - self.t_c0) / (2 * half))
        tc0 = self.t_c0 + k0 * 2 * half
        par = np.array([self.f_c, tc0, self.m, self.f_e, self.theta0, _SAMPLING[self.sampling], self.dead_time,
                        *gates, -1.0, -1.0, -1.0, _ZERO_SEQ[self.zero_sequence]], float)
        return BLK_SPWM3, par, 5, tc0
