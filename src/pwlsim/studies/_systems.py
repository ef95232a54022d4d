"""The paper's two drivetrains as pwlsim circuits with closed-loop control (issue 3).

Built from a :class:`~pwlsim.scenario.Scenario` (Tables 1–3 and the named
assumptions of ``circuits/paper_scenario.toml``):

* **conventional** — PEM stack → boost (``L_boost``, ``R_boost``; a half-bridge
  module whose upper transistor stays off, so its diode is the boost diode) →
  800 V battery DC link → two-level inverter (FOC, regular-sampled SPWM) → star
  PMSM. The boost current controller holds the FC current at the value that gives
  ``P_fc`` on the stack's polarization curve.
* **dual inverter** — PEM stack → DC-link capacitor ``C_fc`` → FC inverter → open
  winding → battery inverter → 400 V battery (floating). One controller: FOC of the
  winding voltage, split between the inverters (FC vector in phase with the
  current, integral trim on the measured FC power).

The stack is a Thevenin source (updated at control rate from the PWL curve,
:class:`~pwlsim.control.FuelCellThevenin`) behind an ideal diode: it never sinks
current. The machine runs at the scenario's imposed speed.  Control rates,
sampling, dead time, loop bandwidths, carrier interleaving and the PWL fit come
from the scenario's ``[switching_model]`` assumptions; a battery-side DC-link
capacitor is added when ``dc_link.C_bat_*`` > 0.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..circuit import Capacitor, Circuit, Diode, HalfBridge, Resistor, ThreePhaseInverter, VoltageSource
from ..control import FOC, BoostCurrentControl, DualInverterControl, FuelCellThevenin, SupervisorBlock, SupervisorParams
from ..machines import PMSM

__all__ = ["DriveSystem", "build_conventional", "build_dual_inverter"]


@dataclass
class DriveSystem:
    """A circuit, its control blocks, the machine component and the measurement names."""

    name: str
    circuit: Circuit
    controls: list
    machine: PMSM
    f_sw: float
    v_phase_probe: str
    p_fc_ref: float
    i_fc_ref: float


def _fc_source(c, sc, node, p_fc):
    """Stack: E (bus 'fc.E') - R_series - ideal diode -> node. Returns the Thevenin block."""
    fc, sm = sc.fuel_cell, sc.switching_model
    pwl = fc.pwl(sm.fc_pwl_segments)
    i_fc = float(fc.I_for_power(p_fc))
    # Series resistance (scenario switching_model.fc_R_series_window): the steepest
    # segment slope within +-window of the operating current. The Thevenin source is
    # updated at control rate from the measured current; with a series resistance
    # below the local slope of the curve the sampled update can run away from the
    # curve (seen at light load, where the activation segment is ~7x steeper than the
    # next one). At steady state the terminal voltage is on the curve whatever the choice.
    w = sm.fc_R_series_window
    segs = {int(pwl.segment(i_fc * f)) for f in (1.0 - w, 1.0, 1.0 + w)}
    R_s = float(max(pwl.R[k] for k in segs))
    seg = max(segs, key=lambda k: pwl.R[k])
    c.add(VoltageSource("Efc", "fc_e", "0", waveform="signal", signal="fc.E", value=float(pwl.E[seg])))
    c.add(Resistor("Rfc", "fc_e", "fc_r", R=R_s))
    c.add(Diode("Dfc", "fc_r", node))
    return FuelCellThevenin("fc.E", "I(Dfc)", pwl, R_s, f_s=sm.f_fc_update), i_fc


def _battery(c, sc, bat, C_bat, pos, neg, inner):
    """Battery V_oc (+ R_int when > 0, inner node `inner`) between `pos` and `neg`, and
    the battery-side DC-link capacitor `C_bat` (scenario dc_link.C_bat_*) when > 0 (the
    scenario requires R_int > 0 then)."""
    if bat.R_int > 0:
        c.add(VoltageSource("Vbat", inner, neg, value=bat.V_oc)).add(Resistor("Rbat", inner, pos, R=bat.R_int))
    else:
        c.add(VoltageSource("Vbat", pos, neg, value=bat.V_oc))
    if C_bat > 0:
        c.add(Capacitor("Cbat", pos, neg, C=C_bat, R_esr=sc.dc_link.R_esr_fc))


def _i_q_ref(sc):
    m = sc.motor
    return sc.operating_point.torque / (1.5 * m.p * m.psi_m)


def _supervisor(sc, demand, p_fc0):
    s = sc.supervisor
    params = SupervisorParams(P_rated=sc.fuel_cell.P_rated, P_min=s.P_min, tau_f=s.tau_f, dP_max=s.dP_max)
    return SupervisorBlock(params, demand, "sup.P_fc_ref", f_s=sc.switching_model.f_supervisor, p_fc0=p_fc0)


def build_conventional(sc, p_fc=None, supervisor=False):
    """The boosted drivetrain at the scenario's operating point.

    With ``supervisor=True`` the FC power reference comes from the in-kernel
    power-sharing supervisor (fed by the FOC's motor power estimate), starting at
    ``p_fc``; otherwise it is held at ``p_fc`` (the paper's 50 kW point).
    """
    p_fc = sc.operating_point.P_fc if p_fc is None else p_fc
    cv = sc.converters
    c = Circuit("conventional")
    fc_blk, i_fc = _fc_source(c, sc, "fc", p_fc)
    c.add(Capacitor("Cfc", "fc", "0", C=sc.dc_link.C_fc, R_esr=sc.dc_link.R_esr_fc))
    from ..circuit import Inductor

    c.add(Inductor("Lb", "fc", "sw", L=cv.L_boost, R=cv.R_boost))
    c.add(HalfBridge("boost", "p", "0", "sw"))
    bat = sc.battery.conventional
    _battery(c, sc, bat, sc.dc_link.C_bat_conventional, "p", "0", "pb")
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    M = PMSM("M", ("a", "b", "c"), sc.motor, sc.operating_point.speed_rpm)
    c.add(M)
    sm = sc.switching_model
    foc = FOC("inv", M, 0.0, _i_q_ref(sc), cv.f_sw_conventional, bat.V_oc, m_max=cv.m_max,
              **sm.control_options(cv.f_sw_conventional))
    a_b = sm.alpha_c(cv.f_sw_boost)
    if supervisor:
        boost = BoostCurrentControl("boost.lo", "Lb", "V(fc)", cv.f_sw_boost, cv.L_boost, bat.V_oc,
                                    p_ref_signal="sup.P_fc_ref", alpha_c=a_b)
        controls = [fc_blk, foc, _supervisor(sc, "inv.P_e", p_fc), boost]
    else:
        boost = BoostCurrentControl("boost.lo", "Lb", "V(fc)", cv.f_sw_boost, cv.L_boost, bat.V_oc, i_ref=i_fc,
                                    alpha_c=a_b)
        controls = [fc_blk, boost, foc]
    return DriveSystem("conventional", c, controls, M, cv.f_sw_conventional, "V(a,M.n)", p_fc, i_fc)


def build_dual_inverter(sc, p_fc=None, interleave=None, supervisor=False):
    """The open-winding dual-inverter drivetrain at the scenario's operating point.

    ``supervisor=True``: FC power reference from the in-kernel supervisor (see
    :func:`build_conventional`).  ``interleave`` (battery carrier shifted half a
    period) defaults to the scenario's ``switching_model.interleave``.
    """
    sm = sc.switching_model
    interleave = sm.interleave if interleave is None else bool(interleave)
    p_fc = sc.operating_point.P_fc if p_fc is None else p_fc
    cv = sc.converters
    c = Circuit("dual_inverter")
    fc_blk, i_fc = _fc_source(c, sc, "pf", p_fc)
    c.add(Capacitor("Cfc", "pf", "0", C=sc.dc_link.C_fc, R_esr=sc.dc_link.R_esr_fc))
    bat = sc.battery.dual
    _battery(c, sc, bat, sc.dc_link.C_bat_dual, "pb", "nb", "pb0")
    c.add(ThreePhaseInverter("invf", "pf", "0", "a1", "b1", "c1"))
    c.add(ThreePhaseInverter("invb", "pb", "nb", "a2", "b2", "c2"))
    M = PMSM("M", ("a1", "b1", "c1", "a2", "b2", "c2"), sc.motor, sc.operating_point.speed_rpm)
    c.add(M)
    v_fc_nom = float(sc.fuel_cell.V_fc(i_fc))
    ctl = DualInverterControl("invf", "invb", M, 0.0, _i_q_ref(sc), p_fc, cv.f_sw_dual, v_fc_nom, bat.V_oc,
                              u_fc_probe="V(pf)", u_bat_probe="V(pb,nb)", i_fc_probe="I(Dfc)",
                              interleave=interleave, m_max=cv.m_max, **sm.control_options(cv.f_sw_dual),
                              p_ref_signal="sup.P_fc_ref" if supervisor else "")
    controls = [fc_blk, ctl] + ([_supervisor(sc, "dual.P_e", p_fc)] if supervisor else [])
    return DriveSystem("dual_inverter", c, controls, M, cv.f_sw_dual, "V(a1,a2)", p_fc, i_fc)
