r"""The paper's study as data: scenario file loader and frozen parameter records.

A scenario file (TOML, see ``circuits/paper_scenario.toml``, bundled as
``pwlsim/data/circuits/paper_scenario.toml``) holds every value of the study of
Wang, Pathmanathan, Lehn, "Loss Comparison of Electric Vehicle Fuel Cell
Integration Methods": the paper's Tables 1-3 (by device name and vehicle/motor
parameters) and every value the paper does not give, each as a named assumption
with its reasoning and expected effect (TOML comments, the docstrings below and
:data:`ASSUMPTION_NOTES`).

Validation: every key is required; an unknown key, a wrong type, a non-finite
number, a non-positive inductance (or any other out-of-range value, including a
finite but physically absurd one above the generous bounds of ``_UPPER_BOUNDS``,
e.g. a car above 100 t or a drive cycle above 100 m/s), an unknown
device or option, an FC operating power above the stack rating, or a Fig. 6
operating point the drives cannot reach raises :class:`~pwlsim.ScenarioError`
naming the dotted key (e.g. ``motor.L_s``).

Readings of the paper's ambiguities
-----------------------------------
:class:`Readings` names each; the file's defaults are the *printed* reading
(:data:`PRINTED_READINGS`), :data:`PHYSICAL_READINGS` is the physically
consistent set.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from ._errors import DeviceDataError, DriveCycleError, ParameterError, ScenarioError
from ._paths import bundled_file

__all__ = [
    "Scenario",
    "DeviceNames",
    "ConverterParams",
    "BatterySection",
    "SupervisorSection",
    "OperatingPoint",
    "DCLinkParams",
    "SwitchingModel",
    "CycleNames",
    "Readings",
    "PRINTED_READINGS",
    "PHYSICAL_READINGS",
    "READING_OPTIONS",
    "ASSUMPTION_NOTES",
    "load_scenario",
    "scenario_from_dict",
    "DEFAULT_SCENARIO_FILE",
]

DEFAULT_SCENARIO_FILE = "paper_scenario.toml"
SCHEMA = "pwlsim-scenario-1"

# ---------------------------------------------------------------- options
READING_OPTIONS: dict[str, tuple[str, ...]] = {
    "motor_current": ("rms", "peak"),
    "m_cos_phi": ("motor", "per_inverter"),
    "boost_ripple": ("mean", "exact"),
    "copper_in_eq19": ("twice", "once"),
    "braking_output": ("signed", "recovered"),
    "acceleration": ("central", "backward", "forward"),
}
_DEMAND_OPTIONS = ("motor_electrical", "mechanical", "fc_capability")
_FC_LIMITED_OPTIONS = ("inject", "curtail")
_SAMPLING_OPTIONS = ("regular_asymmetric", "regular_symmetric")

# ---------------------------------------------------------------- schema
# rule: ("float", kind) kind in pos | nonneg | frac | window | mmax | bw ; ("int", "pos" | "ge2" | "delay") ;
# ("bool",) ; ("str",) ; ("choice", options) ; ("device",) ; ("cycle",)
_F = lambda kind: ("float", kind)  # noqa: E731
_SCHEMA: dict[str, dict[str, tuple]] = {
    "": {"schema": ("str",), "name": ("str",), "description": ("str",)},
    "devices": {"dual_inverter": ("device",), "conventional_inverter": ("device",), "boost": ("device",)},
    "vehicle": {k: _F("pos") for k in ("M_car", "A_f", "C_d", "C_r", "gear_ratio", "r_tire", "rho_air", "g")},
    "motor": {"p": ("int", "pos"), "R_s": _F("nonneg"), "L_s": _F("pos"), "psi_m": _F("pos")},
    "converters": {
        "f_sw_conventional": _F("pos"), "f_sw_dual": _F("pos"), "f_sw_boost": _F("pos"),
        "L_boost": _F("pos"), "R_boost": _F("nonneg"), "m_max": _F("mmax"),
    },
    "battery": {"V_dual": _F("pos"), "V_conventional": _F("pos"),
                "R_int_dual": _F("nonneg"), "R_int_conventional": _F("nonneg")},
    "fuel_cell": {
        "P_rated": _F("pos"), "N_cell": ("int", "pos"), "E_0": _F("pos"), "A_tafel": _F("pos"),
        "I_0": _F("pos"), "r_cell": _F("nonneg"), "I_lim": _F("pos"), "B_conc": _F("nonneg"),
        "P_op_min_frac": _F("frac"),
    },
    "supervisor": {"P_min": _F("nonneg"), "tau_f": _F("nonneg"), "dP_max": _F("pos"),
                   "demand": ("choice", _DEMAND_OPTIONS), "fc_limited": ("choice", _FC_LIMITED_OPTIONS)},
    "operating_point": {"P_fc": _F("pos"), "speed_rpm": _F("pos"), "torque": _F("pos")},
    "dc_link": {"C_fc": _F("pos"), "R_esr_fc": _F("nonneg"),
                "C_bat_dual": _F("nonneg"), "C_bat_conventional": _F("nonneg")},
    "switching_model": {
        "interleave": ("bool",), "sampling": ("choice", _SAMPLING_OPTIONS), "delay": ("int", "delay"),
        "dead_time": _F("nonneg"), "bandwidth_divisor": _F("bw"), "f_fc_update": _F("pos"),
        "f_supervisor": _F("pos"), "fc_R_series_window": _F("window"), "fc_pwl_segments": ("int", "ge2"),
        "pulse_inhibit": ("bool",),
    },
    "cycles": {"highway": ("cycle",), "urban": ("cycle",)},
    "readings": {k: ("choice", v) for k, v in READING_OPTIONS.items()},
}

#: Upper bounds of physically meaningful values, with the reason (validation only: a
#: finite but absurd value, e.g. a 1e300 kg car, would otherwise overflow deep inside
#: the drive-cycle model with a message that names no key).  Generous: each is far
#: outside any road vehicle or drive, so no study is restricted.
_UPPER_BOUNDS: dict[str, tuple[float, str]] = {
    "vehicle.M_car": (1e5, "100 t, heavier than any road vehicle"),
    "vehicle.A_f": (100.0, "100 m^2, larger than any road vehicle's frontal area"),
    "vehicle.C_d": (10.0, "drag coefficients of road vehicles are below ~1.5"),
    "vehicle.C_r": (1.0, "a rolling-resistance coefficient above 1 exceeds dry friction"),
    "vehicle.gear_ratio": (1e3, "a reduction above 1000:1 is no traction drive"),
    "vehicle.r_tire": (10.0, "10 m tyre radius"),
    "vehicle.rho_air": (100.0, "100 kg/m^3 (sea-level air is 1.2)"),
    "vehicle.g": (100.0, "100 m/s^2 (Earth: 9.81)"),
    "converters.f_sw_conventional": (1e6, "1 MHz: far above IGBT modules (Table 1: <= ~50 kHz); the "
                                     "per-event loss model then exceeds any drive power"),
    "converters.f_sw_dual": (1e6, "1 MHz: far above IGBT modules (Table 1: <= ~50 kHz)"),
    "converters.f_sw_boost": (1e6, "1 MHz: far above IGBT modules (Table 1: <= ~50 kHz)"),
    "battery.V_dual": (1e4, "10 kV: traction batteries are below ~1 kV, the modules of Table 1 block <= 1.2 kV"),
    "battery.V_conventional": (1e4, "10 kV: traction batteries are below ~1 kV, the modules of Table 1 block "
                               "<= 1.2 kV"),
    "battery.R_int_dual": (100.0, "100 Ohm: traction packs have ~0.05-0.5 Ohm; a 400 V pack behind 100 Ohm "
                           "delivers at most 400 W"),
    "battery.R_int_conventional": (100.0, "100 Ohm: traction packs have ~0.05-0.5 Ohm; an 800 V pack behind "
                                   "100 Ohm delivers at most 1.6 kW"),
}
#: Fastest speed [m/s] of a drive cycle (360 km/h: above any road-vehicle schedule).
_V_CYCLE_MAX = 100.0

#: Dotted key → why the value was chosen and its expected effect on the results.
#: Covers every value the paper does not give (the scenario file marks the same keys
#: "ASSUMPTION"; a test checks the two agree).
ASSUMPTION_NOTES: dict[str, str] = {
    "vehicle.rho_air": "ISA sea-level density (paper: 'air density at sea level'); scales the drag term of eq. 17 only.",
    "vehicle.g": "Standard gravity rounded (paper gives none); scales the rolling term of eq. 17, negligible.",
    "converters.m_max": "SPWM linear range m <= 1 (eqs. 6-9 derived for it); bounds the dual voltage split, "
                        "sets over-modulation flags; losses barely depend on it.",
    "battery.R_int_dual": "Ideal 400 V pack (paper has no battery model or loss); R_int > 0 sags V_dc "
                          "(slightly fewer switching losses) and dissipates I^2R outside eq. 19; < 0.01 pp.",
    "battery.R_int_conventional": "Ideal 800 V pack, as battery.R_int_dual.",
    "fuel_cell.N_cell": "400 cells (OCV 412 V, 251 V at 70 kW): inside the 705 V module's range and below the "
                        "400 V battery from ~30 W on (412 V when the dual drive curtails the stack to 0 W); voltage scale of the stack = V_dc of the FC inverter and boost input. "
                        "Swept as 'FC curve scale'.",
    "fuel_cell.E_0": "Typical PEM cell open-circuit voltage; acts as a voltage scale.",
    "fuel_cell.A_tafel": "~69 mV/decade Tafel slope; shapes V_fc at low power.",
    "fuel_cell.I_0": "Effective exchange current incl. crossover; shapes V_fc at low power.",
    "fuel_cell.r_cell": "~0.1 Ohm cm^2 on ~300 cm^2 cells; slope of V_fc(I) at high power.",
    "fuel_cell.I_lim": "~2 A/cm^2 mass-transport limit; curvature above the rating only.",
    "fuel_cell.B_conc": "Usual concentration-loss coefficient; curvature above the rating only.",
    "fuel_cell.P_op_min_frac": "Lower end of the PWL fit for the simulator (5 %); no effect on the analytic tier.",
    "supervisor.P_min": "5 % of rating (balance-of-plant idle, FC model's lowest point). Raises idle FC energy: "
                        "through the boost (conventional) or pushed through the windings (dual, see fc_limited).",
    "supervisor.tau_f": "5 s low-pass: battery covers 1 Hz-cycle transients, FC follows cruise power. Longer "
                        "tau_f moves energy from FC to battery (less boost throughput, less dual injection).",
    "supervisor.dP_max": "10 kW/s (~14 %/s), typical PEM compressor limit; rarely binds after the 5 s filter.",
    "supervisor.demand": "'motor_electrical' = P_ac + copper loss of the torque current (paper: 'electrical "
                         "power required by the PMSM'); 'mechanical' filters P_ac; 'fc_capability' filters what "
                         "the dual FC inverter can pass with the torque current. < 0.05 pp with 'curtail'.",
    "supervisor.fc_limited": "The dual FC inverter passes at most 3/2 (m_max V_fc/2) I_pk, too little at light "
                             "load. 'curtail' (default, = the printed eq. 10 with the torque current): FC delivers "
                             "what it can (may violate P_min/dP_max, flagged). 'inject': negative d-axis current "
                             "raises I_pk just enough (FC keeps its constraints; dual -3.9 pp highway, -2.4 pp "
                             "urban).",
    "operating_point.speed_rpm": "1500 rpm: FC inverter alone delivers 50 kW with m_fc <= 0.82 and the battery "
                                 "inverter supplies the reactive voltage with m_bat = 0.97 (<= 1 only below "
                                 "~1760 rpm at P_e = 50 kW with the FC voltage in phase with the current, ~1900 rpm "
                                 "with the controller's chord split at m_bat = 1); conventional m = 0.56. Lower speed = more current, "
                                 "more copper loss, ratio conventional/dual closer to 1.",
    "operating_point.torque": "280.9 N m: motor electrical input 50 kW at 1500 rpm (I_pk 295 A, 44.1 kW shaft).",
    "dc_link.C_fc": "1 mF film capacitor at the FC inverter (stack is not stiff); ~2-3 % ripple at 50 kW; "
                    "simulation tier only. Must be > 0: the stack sits behind a diode and cannot carry the "
                    "inverter's pulsed current alone.",
    "dc_link.R_esr_fc": "1 mOhm ESR, typical film capacitor (also used for the battery-side capacitors); "
                        "negligible loss.",
    "dc_link.C_bat_dual": "None (0): the ideal battery clamps its DC link. > 0 adds a capacitor at the battery "
                          "inverter's terminals behind battery.R_int_dual (needs R_int_dual > 0).",
    "dc_link.C_bat_conventional": "None (0), as dc_link.C_bat_dual; the capacitor sits on the 800 V link "
                                  "(boost output, inverter input) behind battery.R_int_conventional.",
    "switching_model.interleave": "Dual drive: battery-inverter carrier shifted half a period (paper silent; its "
                                  "Fig. 5 shows a multilevel winding voltage). Sets the dual/conventional ripple "
                                  "ratio of Fig. 5: 0.98 interleaved, 2.14 in phase (measured, fig5 at 0.04 s).",
    "switching_model.sampling": "Regular asymmetric sampling (at carrier minimum and maximum), usual in DSP "
                                "drives; 'regular_symmetric' samples once per period. Measured (fig5, 0.04 s): "
                                "ripple ratio 0.983 either way, torque within 0.04 %.",
    "switching_model.delay": "One sample of computation delay (a real DSP); 0 is ideal. Current-loop "
                             "dynamics only; expected no effect on steady-state losses (not measured).",
    "switching_model.dead_time": "0 s: the paper's loss equations have none. Measured (fig5, 0.04 s) with 2 us: "
                                 "current ripple +81 % (conventional) / +45 % (dual), ripple ratio 0.98 -> 0.79, "
                                 "dual FC power -1.6 % (49.3 kW).",
    "switching_model.bandwidth_divisor": "Current-loop bandwidth 2 pi f_sw / 20 (FOC, dual control, boost): "
                                         "a usual margin below the sampling rate. Measured (fig5, 0.04 s) with 10: "
                                         "ripple ratio 0.9831 -> 0.9828, torques within 0.01 %.",
    "switching_model.f_fc_update": "20 kHz update of the stack's Thevenin source (well above the FC current's "
                                   "dynamics). Steady state on the curve whatever the rate (not measured).",
    "switching_model.f_supervisor": "1 kHz supervisor sample rate (its filter has a 5 s time constant); "
                                    "expected negligible (not measured).",
    "switching_model.fc_R_series_window": "Series R of the stack's Thevenin source = steepest PWL slope within "
                                          "+-30 % of the operating current (the sampled update is unstable where "
                                          "the local slope exceeds ~2x R); steady state on the curve whatever "
                                          "the choice. Drive-cycle switching runs use the steepest slope of the "
                                          "whole curve.",
    "switching_model.fc_pwl_segments": "8 geometric segments of the polarization curve for the simulator; "
                                       "measured fit error 0.11 % max over the operating range, 0.03 % at 50 kW (4: 0.6 %; "
                                       "16: fig5 unchanged to 0.02 %).",
    "switching_model.pulse_inhibit": "Cycle switching runs (conventional): gates off at standstill with no "
                                     "torque demand, as a drive's pulse block (analytic tier: no loss there). "
                                     "Measured: UDDS efficiency unchanged to 1e-9, 2 % less wall time.",
    "readings.motor_current": "Eq. 14 prints I_s vs I_s,pk in eqs. 6-9: read as RMS (printed = physical); "
                              "'peak' doubles the copper loss.",
    "readings.m_cos_phi": "Eqs. 6-7 print one m cos(phi): the motor's (printed); 'per_inverter' = physical.",
    "readings.boost_ripple": "Eq. 13 at the mean FC current (printed); 'exact' = triangular ripple, CCM/DCM.",
    "readings.copper_in_eq19": "Eq. 19 adds p_loss,motor to p_loss,inv which already holds P_cond,motor: "
                               "'twice' (printed) or 'once' (physical).",
    "readings.braking_output": "Eq. 19 p_out = p_dc while braking, negative by eq. 18: 'signed' (printed, net) or "
                               "'recovered' = -p_dc (physical: outputs over inputs).",
    "readings.acceleration": "dv/dt of eq. 16 from the 1 Hz schedule: 'central' (default), 'backward', 'forward'.",
}

_PAPER_VALUES = {
    "devices.*": "Table 1", "vehicle.M_car": "Table 3", "vehicle.A_f": "Table 3", "vehicle.C_d": "Table 3",
    "vehicle.C_r": "Table 3", "vehicle.gear_ratio": "Table 3", "vehicle.r_tire": "Table 3", "motor.*": "Table 2",
    "converters.f_sw_conventional": "Table 2", "converters.f_sw_dual": "Table 2",
    "converters.f_sw_boost": "section 3A", "converters.L_boost": "Table 2", "converters.R_boost": "Table 2",
    "battery.V_dual": "Table 2", "battery.V_conventional": "Table 2", "fuel_cell.P_rated": "section 3A",
    "operating_point.P_fc": "section 3B", "cycles.*": "section 4A",
}


# ---------------------------------------------------------------- records
@dataclass(frozen=True)
class DeviceNames:
    """Power modules of Table 1, by bundled device name (``pwlsim.devices.load_device``).

    Parameters
    ----------
    dual_inverter : str
        Module of both dual-drive inverters (Table 1: FS400R07A3E3_H6).
    conventional_inverter : str
        Traction inverter of the boosted system (Table 1: FS400R12A2T4).
    boost : str
        FC boost converter module (Table 1: FF450R12KT4P).
    """

    dual_inverter: str
    conventional_inverter: str
    boost: str


@dataclass(frozen=True)
class ConverterParams:
    """Switching frequencies and boost inductor (Table 2, section 3A).

    Parameters
    ----------
    f_sw_conventional : float
        Traction inverter of the boosted system [Hz] (Table 2: 20 kHz).
    f_sw_dual : float
        Both dual-drive inverters [Hz] (Table 2: 10 kHz).
    f_sw_boost : float
        Boost converter [Hz] (section 3A: the inductance is sized for 20 kHz).
    L_boost : float
        Boost inductance [H] (Table 2: 0.3 mH), > 0.
    R_boost : float
        Boost inductor ESR [Ohm] (Table 2: 1.2 mOhm).
    m_max : float
        ASSUMPTION — largest SPWM modulation index [-] (1.0: linear range, for which
        eqs. 6–9 are derived; the paper's Fig. 5 shows no over-modulation).  Effect:
        bounds the dual-inverter voltage split and sets the over-modulation flags; a
        higher value removes flags but barely changes losses.
    """

    f_sw_conventional: float
    f_sw_dual: float
    f_sw_boost: float
    L_boost: float
    R_boost: float
    m_max: float


@dataclass(frozen=True)
class BatterySection:
    """Battery packs (Table 2 voltages), as :class:`~pwlsim.sources.BatteryParams`.

    Parameters
    ----------
    dual : BatteryParams
        400 V pack of the dual-inverter drive (Table 2).
    conventional : BatteryParams
        800 V pack / DC link of the boosted system (Table 2).

    Notes
    -----
    ASSUMPTION ``R_int = 0`` for both (ideal sources): the paper has no battery model
    and counts no battery loss in eqs. 10, 11, 19.  Effect of a real pack (~0.1 Ohm at
    400 V, 0.2–0.4 Ohm at 800 V): its voltage sags under load, lowering ``V_dc`` of
    eqs. 8–9 (slightly fewer switching losses, slightly higher efficiencies) and it
    dissipates ``I^2 R_int``, which eq. 19 does not count (reported separately).
    """

    dual: object
    conventional: object


@dataclass(frozen=True)
class SupervisorSection:
    """Power-sharing supervisor settings (section 2B; the paper gives no values).

    Parameters
    ----------
    P_min : float
        ASSUMPTION — minimum FC power [W] (3.5 kW = 5 % of rating: balance-of-plant
        idle, the FC model's lowest operating point).  Effect: raises idle FC energy,
        which goes through the boost (conventional) or must be pushed through the
        motor windings (dual, see `fc_limited`).
    tau_f : float
        ASSUMPTION — low-pass time constant [s] (5 s: the battery covers 1 Hz-cycle
        transients, the FC follows the cruise power).  Effect: a longer filter moves
        energy from FC to battery (less boost throughput; less dual injection).
    dP_max : float
        ASSUMPTION — FC ramp limit [W/s] (10 kW/s ≈ 14 %/s, a typical PEM
        compressor limit).  Effect: minor, rarely binds after the filter.
    demand : {"motor_electrical", "mechanical", "fc_capability"}
        ASSUMPTION — the filtered signal: the motor's electrical input ``P_ac +``
        copper loss of the torque current (the paper's "electrical power required by
        the PMSM"), ``P_ac``, or (``"fc_capability"``, a capability-aware supervisor)
        the part of the motor input that the dual drive's FC inverter can pass with
        the torque current (the conventional system has no such limit and uses the
        motor input).  Effect: < 0.05 pp with ``fc_limited="curtail"``; large with
        ``"inject"``.
    fc_limited : {"curtail", "inject"}
        ASSUMPTION — the dual drive's FC inverter passes at most
        ``3/2 · (m_max V_fc / 2) · I_pk``, so wherever the winding current is small
        (standstill, coasting, light load — on the EPA cycles most of the time,
        highway cruise included) it cannot deliver the reference.  ``"curtail"``
        (default): the FC delivers only what the inverter passes, the battery the rest;
        the delivered FC power may drop below ``P_min`` and ramp faster than
        ``dP_max`` (flagged).  Why default: the paper's eq. (10) sees only the
        torque-producing current, so this evaluates exactly the printed equations.
        ``"inject"``: a negative d-axis current (torque-free in a non-salient machine)
        raises ``I_pk`` just enough, so the FC keeps the constraints section 2B
        requires; the battery inverter absorbs the surplus.  Effect: extra copper and
        inverter loss in the dual drive (−3.9 pp highway, −2.4 pp urban; −0.4/−1.1 pp
        with ``demand="fc_capability"``).
    """

    P_min: float
    tau_f: float
    dP_max: float
    demand: str
    fc_limited: str

    def params(self, P_rated: float):
        """The :class:`~pwlsim.control.SupervisorParams` for a stack rated `P_rated` [W]."""
        from .control import SupervisorParams

        return SupervisorParams(P_rated=P_rated, P_min=self.P_min, tau_f=self.tau_f, dP_max=self.dP_max)


@dataclass(frozen=True)
class OperatingPoint:
    """The Fig. 6 operating point (section 3B: "50 kW fuel cell output power").

    Parameters
    ----------
    P_fc : float
        FC stack output power [W] (paper: 50 kW), <= the stack rating.
    speed_rpm : float
        ASSUMPTION — motor speed [rpm] (1500).  Why: the FC inverter alone must
        deliver 50 kW in the SPWM linear range (``m_fc <= 1`` needs
        ``I_pk >= 4 P/(3 V_fc) = 243 A``) while the battery inverter supplies the
        reactive voltage ``ω_e L_s I_pk`` with ``m_bat <= 1``; with the motor taking the
        FC power (``P_e = 50 kW``) both hold only below ≈ 1760 rpm with the FC voltage in
        phase with the current (the reachability check), ≈ 1900 rpm with the
        controller's chord split at ``m_bat = 1`` (no margin).  1500 rpm leaves 3 %
        margin on ``m_bat`` (0.971) for ripple and dead time; ``m_fc`` = 0.81–0.82,
        conventional ``m = 0.562``.  Effect: lower speed = more current = more copper
        loss (ratio conventional/dual → 1); the analytic ratio rises with speed.
    torque : float
        ASSUMPTION — motor torque [N·m] (280.9: electrical input 50 kW at 1500 rpm,
        ``I_pk`` = 295 A, 44.1 kW shaft power).
    """

    P_fc: float
    speed_rpm: float
    torque: float

    @property
    def omega_m(self) -> float:
        """Mechanical speed [rad/s]."""
        return self.speed_rpm * math.pi / 30.0


@dataclass(frozen=True)
class DCLinkParams:
    """DC-link capacitors for the circuit-simulation tier (not in the paper's Fig. 1).

    Parameters
    ----------
    C_fc : float
        ASSUMPTION — FC-inverter DC-link capacitance [F] (1 mF), > 0.  Why: the stack is
        not a stiff source; 1 mF keeps the switching ripple near 2–3 % of 275 V at the
        50 kW point.  It cannot be omitted: the stack sits behind a diode and would
        have to carry the inverter's (boost's) pulsed current alone.  Effect: none on
        the analytic tier; sets DC ripple in simulation.
    R_esr_fc : float
        ASSUMPTION — its ESR [Ohm] (1 mOhm, typical film capacitor; negligible loss);
        also the ESR of the battery-side capacitors.
    C_bat_dual, C_bat_conventional : float
        ASSUMPTION — battery-side DC-link capacitors [F] at the battery inverter's
        (boosted system: the 800 V link's) terminals, behind the pack's ``R_int``;
        0 = none, the ideal batteries (``R_int = 0``) clamp their DC links, and a
        capacitor > 0 then needs ``battery.R_int_* > 0`` (across an ideal source it
        would carry no current).  Effect: none while ``R_int = 0``; with a real pack
        it filters the battery current ripple.
    """

    C_fc: float
    R_esr_fc: float
    C_bat_dual: float
    C_bat_conventional: float


@dataclass(frozen=True)
class SwitchingModel:
    """How the circuit-simulation tier models the converters and controls (the paper gives none of it).

    Parameters
    ----------
    interleave : bool
        ASSUMPTION — dual drive: the battery inverter's carrier is shifted by half a
        period (True) against the FC inverter's, or in phase (False).  Why: the
        paper is silent; interleaving is the usual choice and gives the multilevel
        winding voltage of its Fig. 5.  Effect: sets the Fig. 5 current-ripple ratio
        dual/conventional: 0.98 interleaved, 2.14 in phase (dual ripple 0.86 → 1.87 A
        RMS; measured with :func:`~pwlsim.studies.run_fig5` at ``t_end = 0.04`` s, the
        ``reproduce --quick`` setting) and the ripple part of the simulated dual losses.
    sampling : {"regular_asymmetric", "regular_symmetric"}
        ASSUMPTION — current sampling of the FOC and dual controls: at carrier minimum
        and maximum (asymmetric, the usual DSP drive) or at the minimum only.
        Effect: measured (Fig. 5 at 0.04 s) ripple ratio 0.983 either way, torques
        within 0.04 %.
    delay : int
        ASSUMPTION — computation delay [samples], 1 (a real DSP) or 0.  Effect:
        current-loop dynamics only; expected no effect on steady-state losses (not measured).
    dead_time : float
        ASSUMPTION — inverter dead time [s] (0: the paper's loss equations have
        none), at most a quarter of the shortest carrier period.  Effect (measured,
        Fig. 5 at 0.04 s, 2 µs): current ripple +81 % conventional / +45 % dual,
        ripple ratio 0.98 → 0.79, dual FC power −1.6 % (the power trim's voltage
        error).
    bandwidth_divisor : float
        ASSUMPTION — current-loop bandwidth ``α_c = 2π f_sw / bandwidth_divisor``
        [rad/s] of the FOC, the dual control and the boost current control (20: a
        usual margin below the sampling rate), >= 2.  Effect: transients; measured
        (Fig. 5 at 0.04 s) with 10: ripple ratio 0.9831 → 0.9828, torques within 0.01 %.
    f_fc_update : float
        ASSUMPTION — update rate [Hz] of the stack's Thevenin source
        (:class:`~pwlsim.control.FuelCellThevenin`; 20 kHz).  Effect: expected none at
        steady state (the terminal voltage is on the curve; not measured).
    f_supervisor : float
        ASSUMPTION — sample rate [Hz] of the in-kernel supervisor (1 kHz, against its
        5 s filter).  Effect: expected negligible (not measured).
    fc_R_series_window : float
        ASSUMPTION — the Thevenin source's series resistance is the steepest PWL
        segment slope within ``±window`` of the operating current (0.3), in [0, 1).
        Why: the sampled update is unstable where the local slope exceeds about twice
        the series resistance (at light load the activation segment is ~7x steeper
        than the next).  Effect: none at steady state.  Drive-cycle switching runs
        use the steepest slope of the whole curve.
    fc_pwl_segments : int
        ASSUMPTION — segments of the polarization curve's piecewise-linear fit (8,
        geometric breakpoints, :meth:`~pwlsim.sources.FuelCellParams.pwl`), >= 2.
        Effect (measured): fit error of the FC voltage 0.11 % at most over the operating
        range, 0.03 % at 50 kW (4 segments: 0.6 %); 16 segments change the Fig. 5 FC
        powers by < 0.02 %.
    pulse_inhibit : bool
        ASSUMPTION — drive-cycle switching runs (conventional): gates off at
        standstill with no torque demand, as a drive's pulse block.  Effect: the
        analytic tier has no loss there either; without it the inverter switches the
        ripple around zero current: eq. 19 efficiency unchanged to 1e-9 on the UDDS,
        2 % more wall time (measured, ``benchmarks/README.md``).
    """

    interleave: bool
    sampling: str
    delay: int
    dead_time: float
    bandwidth_divisor: float
    f_fc_update: float
    f_supervisor: float
    fc_R_series_window: float
    fc_pwl_segments: int
    pulse_inhibit: bool

    def alpha_c(self, f_sw: float) -> float:
        """Current-loop bandwidth [rad/s] for a converter switching at `f_sw` [Hz]."""
        return 2 * math.pi * f_sw / self.bandwidth_divisor

    def control_options(self, f_sw: float) -> dict:
        """Keyword arguments of :class:`~pwlsim.control.FOC` / ``DualInverterControl``."""
        return {"sampling": self.sampling, "delay": self.delay, "dead_time": self.dead_time,
                "alpha_c": self.alpha_c(f_sw)}


@dataclass(frozen=True)
class CycleNames:
    """Drive cycles of section 4A (``pwlsim.vehicle.load_cycle`` names or CSV paths)."""

    highway: str
    urban: str


@dataclass(frozen=True)
class Readings:
    """Readings of the paper's ambiguous equations (defaults = printed reading).

    Parameters
    ----------
    motor_current : {"rms", "peak"}
        Eq. 14 prints ``I_s`` where eqs. 6–9 print ``I_s,pk``; the distinct symbol is
        read as the RMS phase current (printed = ``"rms"``, also physical).
        ``"peak"`` takes ``I_s = I_s,pk``: copper loss ×2.
    m_cos_phi : {"motor", "per_inverter"}
        Eqs. 6–7 print one ``m cos φ``: the motor's for both dual inverters (printed =
        ``"motor"``); ``"per_inverter"``: each inverter's own (physical).  Conduction
        losses only; small effect.
    boost_ripple : {"mean", "exact"}
        Eq. 13 at the mean FC current (printed = ``"mean"``); ``"exact"``: triangular
        inductor current, continuous or (light load) discontinuous conduction.
    copper_in_eq19 : {"twice", "once"}
        Eq. 19 adds ``p_loss,motor`` to ``p_loss,inv``, which by eqs. 10–11 already
        contains ``P_cond,motor``: copper counted twice (printed) or once (physical).
    braking_output : {"signed", "recovered"}
        Eq. 19's ``p_out = p_dc`` while braking, negative by eq. 18 (printed =
        ``"signed"``: net output); ``"recovered"``: ``-p_dc``, the energy returned to
        the DC link, counts as output (physical: outputs / inputs).
    acceleration : {"central", "backward", "forward"}
        dv/dt of eq. 16 from the 1 Hz schedule (paper silent), see
        :func:`pwlsim.vehicle.acceleration`.  Effect: highway < 0.05 pp, urban up to
        -1.06 pp ("forward") and +0.51 pp ("backward").
    """

    motor_current: str = "rms"
    m_cos_phi: str = "motor"
    boost_ripple: str = "mean"
    copper_in_eq19: str = "twice"
    braking_output: str = "signed"
    acceleration: str = "central"

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if val not in READING_OPTIONS[f.name]:
                raise ScenarioError(
                    f"readings.{f.name}: must be one of {list(READING_OPTIONS[f.name])}, got {val!r}"
                )

    def replace(self, **kw) -> "Readings":
        """A copy with some readings changed (unknown names raise ScenarioError)."""
        bad = sorted(set(kw) - set(READING_OPTIONS))
        if bad:
            raise ScenarioError(f"readings: unknown reading(s) {bad}; known: {sorted(READING_OPTIONS)}")
        return replace(self, **kw)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: The printed reading of every ambiguity (the scenario file's defaults).
PRINTED_READINGS = Readings()
#: The physically consistent reading.
PHYSICAL_READINGS = Readings(motor_current="rms", m_cos_phi="per_inverter", boost_ripple="exact",
                             copper_in_eq19="once", braking_output="recovered", acceleration="central")


@dataclass(frozen=True)
class Scenario:
    """The whole study: Tables 1–3 and every assumption (module docstring).

    Attributes
    ----------
    name, description : str
    devices : DeviceNames
        Table 1 modules by name; :meth:`device` loads them.
    vehicle : pwlsim.vehicle.VehicleParams
        Table 3 (+ ``rho_air``, ``g`` assumptions).
    motor : pwlsim.machines.PMSMParams
        Table 2 (non-salient, ``L_d = L_q = L_s``).
    converters : ConverterParams
    battery : BatterySection
    fuel_cell : pwlsim.sources.FuelCellParams
        Polarisation curve (ASSUMPTION: the FuelCellParams defaults; see its docstring).
    supervisor : SupervisorSection
    operating_point : OperatingPoint
    dc_link : DCLinkParams
    switching_model : SwitchingModel
        Converter/control modelling of the simulation tier (all assumptions).
    cycles : CycleNames
    readings : Readings
        Defaults of the analytic tier (printed reading).
    """

    name: str
    description: str
    devices: DeviceNames
    vehicle: object
    motor: object
    converters: ConverterParams
    battery: BatterySection
    fuel_cell: object
    supervisor: SupervisorSection
    operating_point: OperatingPoint
    dc_link: DCLinkParams
    switching_model: SwitchingModel
    cycles: CycleNames
    readings: Readings
    _raw: dict = field(repr=False, compare=False, default_factory=dict)
    _devices: dict = field(repr=False, compare=False, default_factory=dict)
    _cycles: dict = field(repr=False, compare=False, default_factory=dict)

    # ------------------------------------------------------------ access
    @property
    def supervisor_params(self):
        """:class:`~pwlsim.control.SupervisorParams` (P_rated from the fuel cell)."""
        return self.supervisor.params(self.fuel_cell.P_rated)

    def device(self, role: str):
        """The loaded power module for ``role`` in ``{"dual_inverter", "conventional_inverter", "boost"}``."""
        if role not in self._devices:
            raise ScenarioError(f"devices.{role}: no such device role; roles: {sorted(self._devices)}")
        return self._devices[role]

    def cycle(self, role: str):
        """The loaded :class:`~pwlsim.vehicle.DriveCycle` for ``role`` in ``{"highway", "urban"}``."""
        if role not in self._cycles:
            raise ScenarioError(f"cycles.{role}: no such cycle role; roles: {sorted(self._cycles)}")
        return self._cycles[role]

    def to_dict(self) -> dict:
        """The scenario as a nested JSON-able dict with the file's structure (deep copy)."""
        return copy.deepcopy(self._raw)

    def with_overrides(self, overrides: dict, *, check_operating_point: bool = True) -> "Scenario":
        """A re-validated copy with dotted keys replaced, e.g. ``{"supervisor.P_min": 5e3}``.

        `check_operating_point=False` skips the reachability check of the Fig. 6 point
        (for drive-cycle sensitivity studies that change e.g. the FC voltage).

        Raises
        ------
        ScenarioError
            For an unknown key or an invalid value (naming the key).
        """
        doc = self.to_dict()
        for dotted, val in overrides.items():
            sec, _, key = dotted.rpartition(".")
            if sec not in _SCHEMA or key not in _SCHEMA[sec]:
                raise ScenarioError(f"scenario key {dotted!r}: unknown key")
            (doc.setdefault(sec, {}) if sec else doc)[key] = val
        return scenario_from_dict(doc, where=f"{self.name} (with overrides)",
                                  check_operating_point=check_operating_point)

    def assumptions(self) -> dict:
        """Every value not given by the paper: ``{dotted key: {"value", "note"}}``."""
        return {k: {"value": self._lookup(k), "note": v} for k, v in ASSUMPTION_NOTES.items()}

    def _lookup(self, dotted):
        sec, _, key = dotted.rpartition(".")
        return (self._raw[sec] if sec else self._raw)[key]


# ---------------------------------------------------------------- validation
def _err(where, key, msg):
    return ScenarioError(f"{where}: {key}: {msg}")


def _check_value(where, dotted, rule, val):
    kind = rule[0]
    if kind in ("str", "device", "cycle", "choice"):
        if not isinstance(val, str):
            raise _err(where, dotted, f"expected a string, got {val!r}")
        if kind == "choice" and val not in rule[1]:
            raise _err(where, dotted, f"must be one of {list(rule[1])}, got {val!r}")
        return val
    if kind == "bool":
        if not isinstance(val, bool):
            raise _err(where, dotted, f"expected true or false, got {val!r}")
        return val
    if kind == "int":
        if isinstance(val, bool) or not isinstance(val, int):
            raise _err(where, dotted, f"expected an integer, got {val!r}")
        lo, hi = {"pos": (1, None), "ge2": (2, None), "delay": (0, 1)}[rule[1]]
        if val < lo or (hi is not None and val > hi):
            raise _err(where, dotted, f"must be >= {lo}, got {val!r}" if hi is None
                       else f"must be in [{lo}, {hi}], got {val!r}")
        return val
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise _err(where, dotted, f"expected a number, got {val!r}")
    val = float(val)
    if not math.isfinite(val):
        raise _err(where, dotted, f"must be finite, got {val!r}")
    cond = rule[1]
    if cond == "pos" and not val > 0.0:
        raise _err(where, dotted, f"must be > 0, got {val!r}")
    if cond == "nonneg" and not val >= 0.0:
        raise _err(where, dotted, f"must be >= 0, got {val!r}")
    if cond == "frac" and not 0.0 < val < 1.0:
        raise _err(where, dotted, f"must be in (0, 1), got {val!r}")
    if cond == "window" and not 0.0 <= val < 1.0:
        raise _err(where, dotted, f"must be in [0, 1), got {val!r}")
    if cond == "bw" and not val >= 2.0:
        raise _err(where, dotted, f"must be >= 2 (the current-loop bandwidth 2 pi f_sw / divisor must stay "
                                  f"below half the switching frequency), got {val!r}")
    if cond == "mmax" and not 0.0 < val <= 1.2:
        raise _err(where, dotted, f"must be in (0, 1.2], got {val!r}")
    if dotted in _UPPER_BOUNDS and val > _UPPER_BOUNDS[dotted][0]:
        hi, why = _UPPER_BOUNDS[dotted]
        raise _err(where, dotted, f"must be <= {hi:g} ({why}), got {val!r}")
    return val


def _validated(doc: dict, where: str) -> dict:
    if not isinstance(doc, dict):
        raise ScenarioError(f"{where}: a scenario must be a table of sections")
    out: dict = {}
    for sec, keys in _SCHEMA.items():
        if sec:
            table = doc.get(sec)
            if table is None:
                raise _err(where, sec, "missing section")
            if not isinstance(table, dict):
                raise _err(where, sec, "must be a table")
        else:
            table = doc
        extra = sorted(set(table) - set(keys) - (set(_SCHEMA) - {""} if not sec else set()))
        if extra:
            dotted = f"{sec}.{extra[0]}" if sec else extra[0]
            raise _err(where, dotted, f"unknown key (allowed in [{sec or 'top level'}]: {sorted(keys)})")
        vals = {}
        for key, rule in keys.items():
            dotted = f"{sec}.{key}" if sec else key
            if key not in table:
                raise _err(where, dotted, "missing key")
            vals[key] = _check_value(where, dotted, rule, table[key])
        if sec:
            out[sec] = vals
        else:
            out.update(vals)
    if out["schema"] != SCHEMA:
        raise _err(where, "schema", f"must be {SCHEMA!r}, got {out['schema']!r}")
    return out


@lru_cache(maxsize=16)
def _builtin_cycle(key):
    from .vehicle import load_cycle

    return load_cycle(key)


def _load_cycle_cached(name):
    """Drive cycles are immutable; bundled ones are parsed once per process."""
    from .vehicle import BUILTIN_CYCLES, load_cycle

    key = name.strip().lower()
    return _builtin_cycle(key) if key in BUILTIN_CYCLES else load_cycle(name)


def _build(raw: dict, where: str, check_operating_point: bool = True) -> Scenario:
    from .control import SupervisorParams  # noqa: F401  (import check)
    from .devices import load_device
    from .machines import PMSMParams
    from .sources import BatteryParams, FuelCellParams
    from .vehicle import VehicleParams

    def wrap(sec, fn):
        try:
            return fn()
        except ParameterError as exc:
            raise _err(where, sec, str(exc)) from None

    devices = DeviceNames(**raw["devices"])
    loaded = {}
    for role, name in raw["devices"].items():
        try:
            loaded[role] = load_device(name)
        except DeviceDataError as exc:
            raise _err(where, f"devices.{role}", str(exc)) from None
    cycles = {}
    for role, name in raw["cycles"].items():
        try:
            cycles[role] = _load_cycle_cached(name)
        except DriveCycleError as exc:
            raise _err(where, f"cycles.{role}", str(exc)) from None
        v_max = float(max(cycles[role].v)) if len(cycles[role].v) else 0.0
        if not v_max <= _V_CYCLE_MAX:
            raise _err(where, f"cycles.{role}", f"{name}: speed {v_max:g} m/s above {_V_CYCLE_MAX:g} m/s "
                                                "(360 km/h, faster than any road-vehicle schedule)")
    vehicle = wrap("vehicle", lambda: VehicleParams(**raw["vehicle"]))
    m = raw["motor"]
    motor = wrap("motor", lambda: PMSMParams(p=m["p"], R_s=m["R_s"], L_d=m["L_s"], L_q=m["L_s"], psi_m=m["psi_m"]))
    fc = wrap("fuel_cell", lambda: FuelCellParams(**raw["fuel_cell"]))
    b = raw["battery"]
    battery = BatterySection(
        dual=wrap("battery", lambda: BatteryParams(V_oc=b["V_dual"], R_int=b["R_int_dual"])),
        conventional=wrap("battery", lambda: BatteryParams(V_oc=b["V_conventional"], R_int=b["R_int_conventional"])),
    )
    sup = SupervisorSection(**raw["supervisor"])
    if sup.P_min > fc.P_rated:
        raise _err(where, "supervisor.P_min", f"{sup.P_min:g} W above the stack rating fuel_cell.P_rated={fc.P_rated:g} W")
    wrap("supervisor", lambda: sup.params(fc.P_rated))
    op = OperatingPoint(**raw["operating_point"])
    if op.P_fc > fc.P_rated:
        raise _err(where, "operating_point.P_fc",
                   f"{op.P_fc:g} W above the stack rating fuel_cell.P_rated={fc.P_rated:g} W")
    conv = ConverterParams(**raw["converters"])
    if fc.V_oc >= b["V_conventional"]:
        raise _err(where, "battery.V_conventional",
                   f"{b['V_conventional']:g} V must exceed the FC open-circuit voltage {fc.V_oc:g} V (boost)")
    dcl = DCLinkParams(**raw["dc_link"])
    for which in ("dual", "conventional"):
        if getattr(dcl, f"C_bat_{which}") > 0 and getattr(battery, which).R_int == 0:
            raise _err(where, f"dc_link.C_bat_{which}",
                       f"a capacitor across the ideal battery (battery.R_int_{which} = 0) carries no current; "
                       f"set it to 0 or give battery.R_int_{which} > 0")
    sm = SwitchingModel(**raw["switching_model"])
    t_d_max = 0.25 / max(conv.f_sw_conventional, conv.f_sw_dual)
    if sm.dead_time > t_d_max:
        raise _err(where, "switching_model.dead_time",
                   f"{sm.dead_time:g} s exceeds a quarter of the shortest inverter carrier period ({t_d_max:g} s)")
    sc = Scenario(
        name=raw["name"], description=raw["description"], devices=devices, vehicle=vehicle, motor=motor,
        converters=conv, battery=battery, fuel_cell=fc, supervisor=sup, operating_point=op,
        dc_link=dcl, switching_model=sm, cycles=CycleNames(**raw["cycles"]),
        readings=Readings(**raw["readings"]), _raw=raw, _devices=loaded, _cycles=cycles,
    )
    if check_operating_point:
        _check_operating_point(sc, where)
    return sc


def _check_operating_point(sc: Scenario, where: str) -> None:
    """The Fig. 6 point must be reachable: the FC inverter alone delivers P_fc (AC side,
    an upper bound of what it must pass), both dual inverters and the conventional
    inverter within ``m_max``, the torque reachable within the voltage limits."""
    from .machines import conventional_point, dual_inverter_point

    op, mm = sc.operating_point, sc.converters.m_max
    V_fc = float(sc.fuel_cell.V_fc(sc.fuel_cell.I_for_power(op.P_fc)))
    Vb, Vc = sc.battery.dual.V_oc, sc.battery.conventional.V_oc
    # dual_inverter_point works at m <= 1; scale voltages so that m_max maps to 1
    # (absurd machine values overflow there: reported below as not reachable, not as
    # numpy warnings)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        d = dual_inverter_point(sc.motor, op.omega_m, op.torque, op.P_fc, mm * V_fc, mm * Vb)
        c = conventional_point(sc.motor, op.omega_m, op.torque, mm * Vc)
    problems = []
    if not bool(d.motor.feasible):
        problems.append("dual drive: torque not reachable at this speed")
    if bool(d.fc_limited):
        problems.append(f"FC inverter cannot deliver {op.P_fc:g} W (needs m_fc > {mm:g})")
    if bool(d.bat_overmodulated):
        problems.append(f"battery inverter over-modulated (m_bat = {float(d.m_bat) * mm:.4g} > {mm:g})")
    if bool(c.overmodulated) or not bool(c.motor.feasible):
        problems.append(f"conventional inverter over-modulated (m = {float(c.m) * mm:.4g})")
    if problems:
        raise _err(where, "operating_point", "not reachable: " + "; ".join(problems))


def scenario_from_dict(doc: dict, *, where: str = "<dict>", check_operating_point: bool = True) -> Scenario:
    """Validate a parsed scenario mapping (the file's structure) and build the :class:`Scenario`.

    `check_operating_point=False` skips the Fig. 6 reachability check (see
    :meth:`Scenario.with_overrides`).
    """
    raw = _validated(doc, where)
    return _build(raw, where, check_operating_point)


def load_scenario(path: str | os.PathLike | None = None) -> Scenario:
    """Load a scenario file (default: the bundled ``paper_scenario.toml``).

    Parameters
    ----------
    path : str or path-like, optional
        A TOML file; None for the bundled paper scenario.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unreadable file, TOML syntax error, or any invalid key/value (module docstring);
        the message names the file and the dotted key.
    """
    p = bundled_file(DEFAULT_SCENARIO_FILE) if path is None else Path(os.fspath(path))
    try:
        text = Path(p).read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: scenario file is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: invalid TOML ({exc})") from None
    return scenario_from_dict(doc, where=str(p))

