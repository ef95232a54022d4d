"""Closed-loop drive control blocks (Python parameter records -> kernel blocks).

* :class:`FOC` — dq current control of a star-connected PMSM fed by a two-level
  inverter, regular-sampled SPWM (kernel: ``foc_sample``).
* :class:`BoostCurrentControl` — FC (inductor) current control of the boost stage,
  with the current reference from a constant or from a power reference on the bus.
* :class:`DualInverterControl` — open-winding dual inverter: FOC of the winding
  voltage, split between the FC inverter (in phase with the current, delivering the
  FC power reference) and the battery inverter (the rest), paper eqs. 4–5.
* :class:`FuelCellThevenin` — updates the PEM stack's Thevenin source at control rate.

PI gains default to internal-model tuning for a bandwidth ``alpha_c`` [rad/s]:
``k_p = alpha_c L``, ``k_i = alpha_c R_s`` plus a small extra integral action
``alpha_c^2 L / 20`` so steady-state errors from voltage drops vanish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._errors import CircuitError, ParameterError
from ..kernel._blocks import BLK_BOOST, BLK_DUAL, BLK_FC, BLK_FOC, BLK_PROFILE, BLK_SPEED, BLK_SUPERVISOR
from ._pwm import _ZERO_SEQ, ControlBlock, _choice, _gate, _inverter_gates, _last_start, _num, _phase

__all__ = ["FOC", "BoostCurrentControl", "DualInverterControl", "FuelCellThevenin", "SupervisorBlock", "SpeedProfile",
           "MechanicalLoad", "SignalProfile"]

_SAMPLING = {"regular_symmetric": 1, "regular_asymmetric": 2}


def _bus(bus, name):
    if bus is None:
        return -1
    if name not in bus:
        bus.append(name)
    return bus.index(name)


def _row(probes, name):
    if probes is None or name not in probes:
        raise ParameterError(f"measurement {name!r} is not available")
    return probes.index(name)


def _speed_bus(bus, machine):
    """Bus indices (omega_e, theta, t) of the machine's speed block, or -1s at constant speed."""
    sig = getattr(machine, "speed_signal", "")
    if not sig:
        return [-1.0, -1.0, -1.0]
    return [_bus(bus, sig), _bus(bus, f"{sig}.theta"), _bus(bus, f"{sig}.t")]


def _first_carrier_minimum(t_c0, f_c):
    """The last carrier minimum at or before t = 0, given any carrier minimum t_c0 [s]."""
    T = 1.0 / f_c
    return t_c0 + math.floor((0.0 - t_c0) / T) * T


def _ref_bus(bus, iq_sig, id_sig):
    """Bus indices of current-reference signals (-1: the block's constant references)."""
    out = []
    for sig in (iq_sig, id_sig):
        if not sig:
            out.append(-1.0)
        elif bus is None or sig not in bus:
            raise ParameterError(f"current reference signal {sig!r} is not on the bus (list its SignalProfile first)")
        else:
            out.append(float(bus.index(sig)))
    return out


def _inv_gates(net, owner, inv):
    return [_gate(net, owner, f"{inv}.{ph}.{s}") for ph in "abc" for s in ("hi", "lo")]


def _pi_gains(motor, alpha_c):
    kp_d = alpha_c * motor.L_d
    kp_q = alpha_c * motor.L_q
    ki_d = alpha_c * motor.R_s + alpha_c**2 * motor.L_d / 20
    ki_q = alpha_c * motor.R_s + alpha_c**2 * motor.L_q / 20
    return kp_d, ki_d, kp_q, ki_q


def _motor_group(machine, alpha_c, i_d_ref, i_q_ref):
    m = machine.motor
    return [m.R_s, m.L_d, m.L_q, m.psi_m, *_pi_gains(m, alpha_c), i_d_ref, i_q_ref]


@dataclass(frozen=True)
class FOC(ControlBlock):
    """dq current control of a star PMSM through a two-level inverter.

    Parameters
    ----------
    inverter : str
        Name of the :class:`~pwlsim.circuit.ThreePhaseInverter`.
    machine : PMSM
        The machine component (its speed and rotor angle are imposed).
    i_d_ref, i_q_ref : float
        Current references [A] (peak, amplitude-invariant dq).
    f_c : float
        Carrier frequency [Hz].
    u_dc : float
        Nominal DC-link voltage [V] (used when ``u_dc_probe`` is empty).
    u_dc_probe : str, optional
        Measured DC-link voltage, a voltage probe, e.g. ``"V(p,0)"``.
    sampling : {"regular_symmetric", "regular_asymmetric"}
        Sampling at the carrier minimum only, or at minimum and maximum.
    delay : int
        Computation delay in samples, 0 or 1 (not a bool).
    alpha_c : float
        Current-control bandwidth [rad/s], >= 0; 0: the default 2π·f_c/20.
    m_max : float
        Voltage limit as a modulation index (1: SPWM linear range; up to 2/sqrt(3)
        with ``zero_sequence="minmax"``).
    zero_sequence : {"none", "minmax"}
        Zero-sequence injection into the references (none: plain SPWM, the paper's).
    k_fw : float
        Field-weakening integrator gain [A/(V s)] (0: i_d stays at i_d_ref).
    t_c0 : float
        An instant of carrier minimum [s] (the carrier's phase), at most 1e9 periods
        from t = 0.
    dead_time : float
        [s], in [0, 0.25 / f_c].

    Notes
    -----
    The references are normalised by the measured DC-link voltage (``u_dc_probe``), and
    the voltage limit is ``m_max u_dc / 2``. A link measured at or below 1e-6 u_dc
    (uncharged, or reversed) counts as 1e-6 u_dc (``kernel._drive.U_DC_MIN_REL``): the
    limit is then about zero and the references saturate at ``m_max`` (an inverter makes
    no voltage from an empty link, and the current integrators stop), instead of a
    division by zero; the controller takes over as the link charges.
    """

    inverter: str
    machine: object
    i_d_ref: float
    i_q_ref: float
    f_c: float
    u_dc: float
    u_dc_probe: str = ""
    sampling: str = "regular_asymmetric"
    delay: int = 1
    alpha_c: float = 0.0
    m_max: float = 1.0
    k_fw: float = 0.0
    t_c0: float = 0.0
    dead_time: float = 0.0
    zero_sequence: str = "none"
    i_q_ref_signal: str = ""
    i_d_ref_signal: str = ""
    pulse_inhibit: bool = False

    def __post_init__(self):
        _pmsm("FOC", self.machine)
        _choice("FOC", "zero_sequence", self.zero_sequence, _ZERO_SEQ)
        if not isinstance(self.pulse_inhibit, (bool, np.bool_)):
            raise ParameterError(f"FOC: pulse_inhibit must be True or False, got {self.pulse_inhibit!r}")
        _num("FOC", "f_c", self.f_c, 0.0, None, lo_open=True)
        _num("FOC", "u_dc", self.u_dc, 0.0, None, lo_open=True)
        _num("FOC", "i_d_ref", self.i_d_ref)
        _num("FOC", "i_q_ref", self.i_q_ref)
        _num("FOC", "m_max", self.m_max, 0.0, 1.2, lo_open=True)
        _num("FOC", "alpha_c", self.alpha_c, 0.0)
        _num("FOC", "k_fw", self.k_fw, 0.0)
        _num("FOC", "dead_time", self.dead_time, 0.0, 0.25 / self.f_c)
        _phase("FOC", "t_c0", self.t_c0, self.f_c)
        _choice("FOC", "sampling", self.sampling, _SAMPLING)
        _delay("FOC", self.delay)
        _opt_probe("FOC", "u_dc_probe", self.u_dc_probe, "V")

    def _phase_probes(self):
        return [f"I({self.machine.name}.L{ph})" for ph in "abc"]

    def required_probes(self, net):
        return self._phase_probes() + ([self.u_dc_probe] if self.u_dc_probe else [])

    def bus_reads(self):
        return tuple(s for s in (self.i_q_ref_signal, self.i_d_ref_signal) if s)

    def bus_writes(self):
        return tuple(f"{self.inverter}.{q}" for q in ("i_d", "i_q", "v_d", "v_q", "P_e"))

    def gates(self):
        return _inverter_gates(self.inverter)

    def compile(self, netlist, bus=None, probes=None):
        rows = [_row(probes, p) for p in self._phase_probes()]
        u_row = _row(probes, self.u_dc_probe) if self.u_dc_probe else -1
        alpha = self.alpha_c or 2 * math.pi * self.f_c / 20
        tc0 = _first_carrier_minimum(self.t_c0, self.f_c)
        n = self.inverter
        par = [self.f_c, tc0, _SAMPLING[self.sampling], self.dead_time, *_inv_gates(netlist, f"FOC({n})", n), *rows, u_row,
               self.u_dc, self.machine.omega_e, float(self.machine.theta0),
               *_motor_group(self.machine, alpha, self.i_d_ref, self.i_q_ref), float(self.delay), self.m_max, self.k_fw,
               _bus(bus, f"{n}.i_d"), _bus(bus, f"{n}.i_q"), _bus(bus, f"{n}.v_d"), _bus(bus, f"{n}.v_q"),
               _bus(bus, f"{n}.P_e"), _ZERO_SEQ[self.zero_sequence], *_speed_bus(bus, self.machine),
               *_ref_bus(bus, self.i_q_ref_signal, self.i_d_ref_signal), float(self.pulse_inhibit)]
        return BLK_FOC, np.array(par, float), 9, tc0


@dataclass(frozen=True)
class BoostCurrentControl(ControlBlock):
    """Inductor (FC) current control of a boost converter.

    Parameters
    ----------
    gate : str
        Gate of the boost transistor.
    inductor : str
        Boost inductor name (its current is measured).
    v_in_probe : str
        Input (FC terminal) voltage probe, e.g. ``"V(fc,0)"``.
    f_sw : float
        Switching frequency [Hz].
    L : float
        Inductance [H] (for the PI gains, and to tell discontinuous conduction, where
        the controller regulates the period-average current computed from the sample).
    v_out : float
        Nominal output voltage [V] (``v_out_probe`` empty).
    i_ref : float, optional
        Constant current reference [A].
    p_ref_signal : str, optional
        Bus signal with the FC power reference [W]; the current reference is then
        P_ref / v_in.
    alpha_c : float
        Bandwidth [rad/s], >= 0; 0: the default 2π f_sw / 20.
    d_max : float
        Duty-cycle limit.
    t0 : float
        A carrier minimum [s] (the centre of an on-interval), as :class:`PWM`'s ``t0``:
        t0 >= 0 is the first, the controller's first sample (the gate is off before
        it); t0 < 0 is a phase shift, the controller starting at the last carrier
        minimum at or before t = 0. At most 1e9 periods from t = 0.
    """

    gate: str
    inductor: str
    v_in_probe: str
    f_sw: float
    L: float
    v_out: float
    v_out_probe: str = ""
    i_ref: float = 0.0
    p_ref_signal: str = ""
    alpha_c: float = 0.0
    d_max: float = 0.95
    t0: float = 0.0

    def __post_init__(self):
        _num("BoostCurrentControl", "f_sw", self.f_sw, 0.0, None, lo_open=True)
        _num("BoostCurrentControl", "L", self.L, 0.0, None, lo_open=True)
        _num("BoostCurrentControl", "v_out", self.v_out, 0.0, None, lo_open=True)
        _num("BoostCurrentControl", "i_ref", self.i_ref, 0.0)
        if self.p_ref_signal and self.i_ref != 0.0:
            raise ParameterError("BoostCurrentControl: give either i_ref (a constant current reference) or "
                                 f"p_ref_signal (a power reference on the bus), not both (i_ref = {self.i_ref!r}, "
                                 f"p_ref_signal = {self.p_ref_signal!r})")
        _num("BoostCurrentControl", "d_max", self.d_max, 0.0, 1.0, lo_open=True)
        _num("BoostCurrentControl", "alpha_c", self.alpha_c, 0.0)
        _phase("BoostCurrentControl", "t0", self.t0, self.f_sw)
        _probe_kind("BoostCurrentControl", "v_in_probe", self.v_in_probe, "V")
        _opt_probe("BoostCurrentControl", "v_out_probe", self.v_out_probe, "V")

    def required_probes(self, net):
        k = net.prim_by_name(self.inductor) if isinstance(self.inductor, str) else -1
        if k < 0 or net.prims[k].kind != "L":
            kind = net.prims[k].kind if k >= 0 else None
            raise ParameterError(f"BoostCurrentControl: inductor {self.inductor!r} is "
                                 + (f"a {_KIND_NAMES.get(kind, kind)}, not an inductor" if kind else "no element of the circuit"))
        return [f"I({self.inductor})", self.v_in_probe] + ([self.v_out_probe] if self.v_out_probe else [])

    def bus_reads(self):
        return (self.p_ref_signal,) if self.p_ref_signal else ()

    def bus_writes(self):
        return (f"{self.gate}.duty", f"{self.gate}.i_ref")

    def gates(self):
        return (self.gate,)

    def compile(self, netlist, bus=None, probes=None):
        alpha = self.alpha_c or 2 * math.pi * self.f_sw / 20
        kp = alpha * self.L
        ki = alpha**2 * self.L / 10
        p_bus = _bus(bus, self.p_ref_signal) if self.p_ref_signal else -1
        t0 = _last_start(self.t0, self.f_sw)  # (t0 < 0: a phase shift)
        par = [self.f_sw, t0, _gate(netlist, "BoostCurrentControl", self.gate), _row(probes, f"I({self.inductor})"),
               _row(probes, self.v_in_probe), _row(probes, self.v_out_probe) if self.v_out_probe else -1, self.v_out,
               kp, ki, self.i_ref, p_bus, _bus(bus, f"{self.gate}.duty"), _bus(bus, f"{self.gate}.i_ref"), self.d_max,
               self.L]
        return BLK_BOOST, np.array(par, float), 3, t0


@dataclass(frozen=True)
class DualInverterControl(ControlBlock):
    """Open-winding dual inverter: FOC with the FC/battery voltage split (eqs. 4–5).

    Parameters
    ----------
    inv_fc, inv_bat : str
        The FC-side and battery-side :class:`~pwlsim.circuit.ThreePhaseInverter`.
    machine : PMSM
        Open-winding machine (terminals a1 b1 c1 on ``inv_fc``, a2 b2 c2 on ``inv_bat``).
    i_d_ref, i_q_ref : float
        [A].
    P_fc_ref : float
        FC power reference [W] (or ``p_ref_signal`` on the bus).
    f_c : float
        Carrier frequency of both inverters [Hz].
    u_fc_probe, u_bat_probe : str
        DC-link voltages of the two inverters, voltage probes (e.g. ``"V(pf,0)"``,
        ``"V(pb,nb)"``).
    i_fc_probe : str
        FC current probe, a current probe (for the measured FC power), e.g. ``"I(Dfc)"``.
    u_fc, u_bat : float
        Nominal DC voltages [V] (used before the first sample and when a probe is empty).
    interleave : bool
        Battery inverter's carrier shifted by half a period (True) or in phase (False).
    sampling : {"regular_symmetric", "regular_asymmetric"}
        As :class:`FOC`'s.
    delay : int
        Computation delay in samples, 0 or 1 (not a bool).
    alpha_c : float
        Current-control bandwidth [rad/s], >= 0; 0: the default 2π·f_c/20.
    m_max : float
        Voltage limit of each inverter as a modulation index, in (0, 1.2].
    ki_p : float
        Integral gain of the FC-power trim [V/(W s)], finite; negative (the default, -1):
        1 / (0.02 · 1.5 · 300 A), a ~20 ms loop at ~300 A. Used only with ``i_fc_probe``.
    t_c0 : float
        An instant of carrier minimum [s] of the FC inverter, at most 1e9 periods from
        t = 0.
    dead_time : float
        [s], in [0, 0.25 / f_c].
    k_fw : float
        Field-weakening integrator gain [A/(V s)], 0 off: negative d-current while the
        voltage demand exceeds ``fw_margin`` of the combined limit, or while no split with
        the FC inverter delivering power keeps both inverters linear (braking at high
        speed); bounded by i_d = -psi_m / L_d.
    fw_margin : float
        Fraction of the combined voltage limit (m_max/2)(u_fc + u_bat) above which the
        field weakening acts [-] (1.0: only when the demand exceeds the limit, e.g. when
        the current references already contain the field weakening).
    i_q_ref_signal, i_d_ref_signal : str
        Bus signals replacing the constant current references (e.g. a cycle's plan).

    Notes
    -----
    The split (in the kernel, ``dual_sample``) is the analytic tier's chord rule
    (:mod:`pwlsim.studies._drivetrain`): the FC vector in phase with the current, turned
    off it only as far as the battery inverter's limit needs, and the FC power clipped
    to what the lens of linear splits allows.

    A DC link measured at or below 1e-6 of its nominal voltage (an uncharged FC-side
    capacitor, say) counts as 1e-6 of it, as in :class:`FOC`: that inverter's voltage
    limit is about zero and its references saturate, so the other inverter supplies
    what it can, instead of a division by zero.
    """

    inv_fc: str
    inv_bat: str
    machine: object
    i_d_ref: float
    i_q_ref: float
    P_fc_ref: float
    f_c: float
    u_fc: float
    u_bat: float
    u_fc_probe: str = ""
    u_bat_probe: str = ""
    i_fc_probe: str = ""
    p_ref_signal: str = ""
    interleave: bool = False
    sampling: str = "regular_asymmetric"
    delay: int = 1
    alpha_c: float = 0.0
    m_max: float = 1.0
    k_fw: float = 0.0
    ki_p: float = -1.0
    t_c0: float = 0.0
    fw_margin: float = 0.95
    dead_time: float = 0.0
    zero_sequence: str = "none"
    i_q_ref_signal: str = ""
    i_d_ref_signal: str = ""

    def __post_init__(self):
        _pmsm("DualInverterControl", self.machine)
        _choice("DualInverterControl", "zero_sequence", self.zero_sequence, _ZERO_SEQ)
        for p in ("f_c", "u_fc", "u_bat"):
            _num("DualInverterControl", p, getattr(self, p), 0.0, None, lo_open=True)
        _num("DualInverterControl", "P_fc_ref", self.P_fc_ref, 0.0)
        _num("DualInverterControl", "m_max", self.m_max, 0.0, 1.2, lo_open=True)
        _num("DualInverterControl", "k_fw", self.k_fw, 0.0)
        _num("DualInverterControl", "fw_margin", self.fw_margin, 0.0, 1.0, lo_open=True)
        _num("DualInverterControl", "alpha_c", self.alpha_c, 0.0)
        _num("DualInverterControl", "ki_p", self.ki_p)
        _num("DualInverterControl", "dead_time", self.dead_time, 0.0, 0.25 / self.f_c)
        _phase("DualInverterControl", "t_c0", self.t_c0, self.f_c)
        if not isinstance(self.interleave, (bool, np.bool_)):
            raise ParameterError(f"DualInverterControl: interleave must be True or False, got {self.interleave!r}")
        _choice("DualInverterControl", "sampling", self.sampling, _SAMPLING)
        _delay("DualInverterControl", self.delay)
        _opt_probe("DualInverterControl", "u_fc_probe", self.u_fc_probe, "V")
        _opt_probe("DualInverterControl", "u_bat_probe", self.u_bat_probe, "V")
        _opt_probe("DualInverterControl", "i_fc_probe", self.i_fc_probe, "I")
        if not getattr(self.machine, "open_winding", False):
            raise ParameterError("DualInverterControl: machine must be an open-winding PMSM (six terminals)")

    def _phase_probes(self):
        return [f"I({self.machine.name}.L{ph})" for ph in "abc"]

    def required_probes(self, net):
        extra = [p for p in (self.u_fc_probe, self.u_bat_probe, self.i_fc_probe) if p]
        return self._phase_probes() + extra

    def bus_reads(self):
        return tuple(s for s in (self.p_ref_signal, self.i_q_ref_signal, self.i_d_ref_signal) if s)

    def bus_writes(self):
        return tuple(f"dual.{q}" for q in ("i_d", "i_q", "P_fc", "m_fc", "m_bat", "P_e"))

    def gates(self):
        return _inverter_gates(self.inv_fc) + _inverter_gates(self.inv_bat)

    def compile(self, netlist, bus=None, probes=None):
        rows = [_row(probes, p) for p in self._phase_probes()]
        r_ufc = _row(probes, self.u_fc_probe) if self.u_fc_probe else -1
        r_ubat = _row(probes, self.u_bat_probe) if self.u_bat_probe else -1
        r_ifc = _row(probes, self.i_fc_probe) if self.i_fc_probe else -1
        alpha = self.alpha_c or 2 * math.pi * self.f_c / 20
        tc0 = _first_carrier_minimum(self.t_c0, self.f_c)
        # FC power trim: |v_fc| changes P by 1.5 |i| per volt; a ~20 ms loop at ~300 A
        ki_p = self.ki_p if self.ki_p >= 0 else 1.0 / (0.02 * 1.5 * 300.0)
        p_bus = _bus(bus, self.p_ref_signal) if self.p_ref_signal else -1
        own = "DualInverterControl"
        par = [self.f_c, tc0, 1.0 if self.interleave else 0.0, _SAMPLING[self.sampling], self.dead_time,
               *_inv_gates(netlist, own, self.inv_fc), *_inv_gates(netlist, own, self.inv_bat), *rows, r_ufc, r_ubat,
               self.u_fc, self.u_bat, self.machine.omega_e, float(self.machine.theta0),
               *_motor_group(self.machine, alpha, self.i_d_ref, self.i_q_ref), float(self.delay), self.m_max,
               self.P_fc_ref, p_bus, r_ifc, ki_p if r_ifc >= 0 else 0.0, self.k_fw,
               _bus(bus, "dual.i_d"), _bus(bus, "dual.i_q"), _bus(bus, "dual.P_fc"), _bus(bus, "dual.m_fc"),
               _bus(bus, "dual.m_bat"), _bus(bus, "dual.P_e"), _ZERO_SEQ[self.zero_sequence],
               *_speed_bus(bus, self.machine), *_ref_bus(bus, self.i_q_ref_signal, self.i_d_ref_signal),
               self.fw_margin]
        return BLK_DUAL, np.array(par, float), 12, tc0


def _num_seq(owner, pname, v):
    """``v`` as a 1-D float array, or a :class:`ParameterError` naming ``owner`` and ``pname``.

    A sequence of numbers (not a string; no strings or bools among its items, which
    ``float()`` would take; no int beyond the float range); finiteness and shape are
    the caller's to check.
    """
    if isinstance(v, np.ndarray) and v.dtype.kind in "iuf":
        return v.astype(float)
    bad = isinstance(v, (str, bytes)) or not hasattr(v, "__iter__")
    if not bad:
        items = list(v)
        bad = any(isinstance(x, (bool, np.bool_, str, bytes)) for x in items)
    if not bad:
        try:
            return np.asarray(items, float)
        except (TypeError, ValueError, OverflowError):
            pass
    text = repr(v)
    raise ParameterError(f"{owner}: {pname} must be a sequence of numbers, got "
                         + (text if len(text) <= 80 else text[:77] + "..."))


def _pmsm(owner, machine):
    """The ``machine`` of a block must be a PMSM component (the object, not its name)."""
    from ..machines import PMSM

    if not isinstance(machine, PMSM):
        hint = " (the PMSM component itself, not its name)" if isinstance(machine, str) else ""
        raise ParameterError(f"{owner}: machine must be a PMSM{hint}, got {machine!r}")


_KIND_NAMES = {"R": "resistor", "L": "inductor", "C": "capacitor", "V": "voltage source", "I": "current source",
               "SW": "switch", "T": "transistor", "D": "diode"}


def _delay(owner, delay):
    """A computation delay must be 0 or 1 samples (an int or a float; a bool is no number)."""
    if (isinstance(delay, (bool, np.bool_)) or not isinstance(delay, (int, float, np.integer, np.floating))
            or delay not in (0, 1)):
        raise ParameterError(f"{owner}: delay must be 0 or 1, got {delay!r}")


def _opt_probe(owner, pname, probe, kind):
    """An optional probe parameter: empty (``""`` or None: none) or a probe of ``kind``."""
    if probe is None or (isinstance(probe, str) and probe == ""):
        return
    _probe_kind(owner, pname, probe, kind)


def _probe_kind(owner, pname, probe, kind):
    """A probe parameter must measure a voltage ``V(...)`` or a current ``I(...)``."""
    from ..circuit._netlist import parse_probe  # (the syntax simulate() accepts: v(a), I (x) too)

    what = {"V": "a voltage, V(node) or V(a,b)", "I": "a current, I(element)"}[kind]
    try:
        ok = isinstance(probe, str) and parse_probe(probe)[0] == kind
    except CircuitError:
        ok = False
    if not ok:
        raise ParameterError(f"{owner}: {pname} must be {what}, got {probe!r}")


@dataclass(frozen=True)
class FuelCellThevenin(ControlBlock):
    """Thevenin update of a PEM stack modelled as ``VoltageSource(signal=...)`` + R + diode.

    Parameters
    ----------
    signal : str
        Bus signal driving the stack's source voltage E.
    current_probe : str
        The stack current, e.g. ``"I(Dfc)"``.
    pwl : FuelCellPWL
        Piecewise-linear polarization curve (``FuelCellParams.pwl()``).
    R_series : float
        The fixed series resistance placed in the circuit [Ω].
    f_s : float
        Update rate [Hz].
    """

    signal: str
    current_probe: str
    pwl: object
    R_series: float
    f_s: float

    def __post_init__(self):
        from ..sources import FuelCellPWL

        if not isinstance(self.signal, str) or not self.signal:
            raise ParameterError(f"FuelCellThevenin: signal must be a bus signal name (a non-empty string), "
                                 f"got {self.signal!r}")
        if not isinstance(self.pwl, FuelCellPWL):
            raise ParameterError(f"FuelCellThevenin: pwl must be a FuelCellPWL (FuelCellParams(...).pwl()), "
                                 f"got {type(self.pwl).__name__} {self.pwl!r:.60}")
        _num("FuelCellThevenin", "R_series", self.R_series, 0.0)
        _num("FuelCellThevenin", "f_s", self.f_s, 0.0, None, lo_open=True)
        _probe_kind("FuelCellThevenin", "current_probe", self.current_probe, "I")

    def required_probes(self, net):
        return [self.current_probe]

    def initial_bus(self):
        return {self.signal: float(self.pwl.E[0])}

    def compile(self, netlist, bus=None, probes=None):
        if bus is None or self.signal not in bus:
            raise ParameterError(f"FuelCellThevenin: no source is driven by signal {self.signal!r}")
        n = len(self.pwl.E)
        par = [self.f_s, _row(probes, self.current_probe), bus.index(self.signal), self.R_series, n,
               *np.asarray(self.pwl.I_break, float), *np.asarray(self.pwl.E, float), *np.asarray(self.pwl.R, float)]
        return BLK_FC, np.array(par, float), 1, 0.0


@dataclass(frozen=True)
class SupervisorBlock(ControlBlock):
    """Power-sharing supervisor (section 2B) in the kernel: FC reference from the motor power.

    Reads the motor electrical power estimate from bus signal ``demand_signal``
    (e.g. ``"inv.P_e"`` of :class:`FOC`), writes the FC power reference to
    ``out_signal``; the same :func:`~pwlsim.control.supervisor_step` as the
    drive-cycle model.

    Parameters
    ----------
    params : SupervisorParams
        The supervisor's parameters (P_rated, P_min, tau_f, dP_max).
    demand_signal, out_signal : str
        Bus signals read (the demand [W]) and written (the FC power reference [W]).
    f_s : float
        Sampling rate [Hz].
    p_fc0 : float
        Initial FC reference [W] (state of filter and ramp at t = 0).
    """

    params: object
    demand_signal: str
    out_signal: str
    f_s: float
    p_fc0: float = 0.0

    def __post_init__(self):
        from ._supervisor import SupervisorParams

        if not isinstance(self.params, SupervisorParams):
            raise ParameterError(f"SupervisorBlock: params must be a SupervisorParams, got {self.params!r}")
        for pname in ("demand_signal", "out_signal"):
            sig = getattr(self, pname)
            if not isinstance(sig, str) or not sig:
                raise ParameterError(f"SupervisorBlock: {pname} must be a bus signal name, got {sig!r}")
        _num("SupervisorBlock", "f_s", self.f_s, 0.0, None, lo_open=True)
        _num("SupervisorBlock", "p_fc0", self.p_fc0, 0.0)

    def bus_reads(self):
        return (self.demand_signal,)

    def initial_bus(self):
        return {self.out_signal: self.p_fc0}

    def compile(self, netlist, bus=None, probes=None):
        if bus is None or self.demand_signal not in bus:
            raise ParameterError(f"SupervisorBlock: no block writes bus signal {self.demand_signal!r}")
        arr = self.params.to_array()
        par = [self.f_s, bus.index(self.demand_signal), _bus(bus, self.out_signal), *arr[:4], self.p_fc0]
        return BLK_SUPERVISOR, np.array(par, float), 3, 1.0 / self.f_s


class _SpeedBlock(ControlBlock):
    def _check_machine(self, owner):
        _pmsm(owner, self.machine)
        if not getattr(self.machine, "speed_signal", ""):
            raise ParameterError(f"{owner}: the machine {getattr(self.machine, 'name', '?')!r} has no speed_signal")
        _num(owner, "f_s", self.f_s, 0.0, None, lo_open=True)

    def bus_writes(self):
        sig = self.machine.speed_signal
        return (sig, f"{sig}.theta", f"{sig}.t")

    def _par(self, bus, mode, J, B, T_load, iq_bus, pts_t, pts_w):
        m = self.machine
        sig = m.speed_signal
        return [self.f_s, _bus(bus, sig), _bus(bus, f"{sig}.theta"), _bus(bus, f"{sig}.t"), mode, m.motor.p,
                float(m.theta0), J, B, T_load, iq_bus, m.motor.psi_m, len(pts_t), *pts_t, *pts_w]


@dataclass(frozen=True)
class SpeedProfile(_SpeedBlock):
    """Imposed speed trajectory of a PMSM with ``speed_signal`` (linear between points).

    Parameters
    ----------
    machine : PMSM
    t : sequence of float
        Instants [s], increasing.
    n_rpm : sequence of float
        Mechanical speed [rpm] at those instants (held before the first and after
        the last).
    f_s : float
        Update rate [Hz]; between updates the speed is held (the back-EMF and the
        controllers' rotor angle are exact for that piecewise-constant speed).
    """

    machine: object
    t: tuple
    n_rpm: tuple
    f_s: float = 10e3

    def __post_init__(self):
        self._check_machine("SpeedProfile")
        t = _num_seq("SpeedProfile", "t", self.t)
        n = _num_seq("SpeedProfile", "n_rpm", self.n_rpm)
        if t.ndim != 1 or t.shape != n.shape or len(t) < 1 or not np.all(np.isfinite(t)) or not np.all(np.isfinite(n)):
            raise ParameterError("SpeedProfile: t and n_rpm must be equal-length finite sequences")
        if np.any(np.diff(t) <= 0):
            raise ParameterError("SpeedProfile: t must be strictly increasing")
        if np.any(n < 0):
            raise ParameterError("SpeedProfile: n_rpm must be >= 0")
        object.__setattr__(self, "t", tuple(t))
        object.__setattr__(self, "n_rpm", tuple(n))

    def compile(self, netlist, bus=None, probes=None):
        w = [x * 2 * math.pi / 60 for x in self.n_rpm]
        return BLK_SPEED, np.array(self._par(bus, 0.0, 1.0, 0.0, 0.0, -1.0, list(self.t), w), float), 4, 0.0


@dataclass(frozen=True)
class MechanicalLoad(_SpeedBlock):
    """Mechanical model of the drive shaft: J dω_m/dt = T_e − T_load − B ω_m.

    Parameters
    ----------
    machine : PMSM
        With ``speed_signal``; its ``n_rpm`` is the initial speed.
    J : float
        Inertia on the motor shaft [kg m²] (> 0; for a vehicle, M r²/gear² plus the rotor).
    torque_current_signal : str
        Bus signal of the q-axis current [A] (e.g. ``"inv.i_q"`` of :class:`FOC`);
        T_e = 1.5 p ψ_m i_q (non-salient).
    B_visc : float
        Viscous friction [N m s/rad].
    T_load : float
        Load torque [N m].
    f_s : float
        Update rate [Hz] (forward Euler over each period).
    """

    machine: object
    J: float
    torque_current_signal: str
    B_visc: float = 0.0
    T_load: float = 0.0
    f_s: float = 10e3

    def __post_init__(self):
        self._check_machine("MechanicalLoad")
        if not isinstance(self.torque_current_signal, str) or not self.torque_current_signal:
            raise ParameterError(f"MechanicalLoad: torque_current_signal must be a bus signal name (a non-empty "
                                 f"string), got {self.torque_current_signal!r}")
        _num("MechanicalLoad", "J", self.J, 0.0, None, lo_open=True)
        _num("MechanicalLoad", "B_visc", self.B_visc, 0.0)
        _num("MechanicalLoad", "T_load", self.T_load)

    def bus_reads(self):
        return (self.torque_current_signal,)

    def compile(self, netlist, bus=None, probes=None):
        if bus is None or self.torque_current_signal not in bus:
            raise ParameterError(f"MechanicalLoad: no block writes bus signal {self.torque_current_signal!r} "
                                 "(list the current controller before the mechanical model)")
        par = self._par(bus, 1.0, self.J, self.B_visc, self.T_load, bus.index(self.torque_current_signal), [0.0], [0.0])
        return BLK_SPEED, np.array(par, float), 4, 0.0


@dataclass(frozen=True)
class SignalProfile(ControlBlock):
    """A bus signal following a piecewise-linear profile (e.g. a torque-current reference).

    Parameters
    ----------
    signal : str
        Bus signal written (e.g. ``"iq_ref"``, read by :class:`FOC` via ``i_q_ref_signal``).
    t : sequence of float
        Instants [s], strictly increasing.
    values : sequence of float
        Values at those instants (held before the first and after the last).
    f_s : float
        Update rate [Hz]; held between updates.
    """

    signal: str
    t: tuple
    values: tuple
    f_s: float = 10e3

    def __post_init__(self):
        _num("SignalProfile", "f_s", self.f_s, 0.0, None, lo_open=True)
        t = _num_seq("SignalProfile", "t", self.t)
        v = _num_seq("SignalProfile", "values", self.values)
        if t.ndim != 1 or t.shape != v.shape or len(t) < 1 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ParameterError("SignalProfile: t and values must be equal-length finite sequences")
        if np.any(np.diff(t) <= 0):
            raise ParameterError("SignalProfile: t must be strictly increasing")
        object.__setattr__(self, "t", tuple(t))
        object.__setattr__(self, "values", tuple(v))

    def initial_bus(self):
        return {self.signal: self.values[0]}

    def compile(self, netlist, bus=None, probes=None):
        par = [self.f_s, _bus(bus, self.signal), len(self.t), *self.t, *self.values]
        return BLK_PROFILE, np.array(par, float), 1, 0.0
