r"""Fig. 6, analytic half: losses at the 50 kW fuel-cell operating point.

The paper (section 3C) compares analytic (eqs. 6–14) and simulated losses "for a
case where 50 kW power was requested from the fuel cell" and reports that the
boosted system's total is 45.93 % above the dual drive's (ratio 1.4593).  It gives
no speed or torque; the scenario's ``[operating_point]`` chooses one both drives can
reach (see :class:`pwlsim.scenario.OperatingPoint`).

At the point
------------
* the FC stack delivers ``P_fc`` (50 kW) in both systems;
* conventional: the boost carries ``P_fc`` from the stack (``I_fc`` on the FC curve)
  to the 800 V link; the inverter drives the motor at (speed, torque);
* dual: the FC inverter passes ``P_fc`` minus its own loss to the winding (fixed
  point), the battery inverter supplies the remainder and the reactive voltage; the
  split is that of :mod:`._drivetrain` (FC vector in phase with the current).

Functions return plain dicts (JSON-able) so that the simulated half and the figure
can reuse them: :func:`analytic_point_losses`, :func:`ratio_sweep`,
:func:`fig6_analytic`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._atomic import write_json_atomic
from .._errors import ScenarioError
from ..machines import steady_state_point
from ..scenario import PHYSICAL_READINGS, PRINTED_READINGS, Readings, Scenario, load_scenario
from ._drivetrain import (
    component_totals,
    conventional_losses_at,
    conventional_op,
    dual_losses,
    dual_split,
)

__all__ = ["PAPER_FIG6_RATIO", "analytic_point_losses", "ratio_sweep", "fig6_analytic", "resolve_readings"]

#: Section 3C: "The total losses for the boosted system are 45.93% greater".
PAPER_FIG6_RATIO = 1.4593

_CATEGORY = {"T_cond": "conduction", "D_cond": "conduction", "T_sw": "switching", "D_rec": "switching",
             "L_cu": "copper", "copper": "copper"}


def resolve_readings(scenario: Scenario, reading) -> Readings:
    """``"printed"`` / ``"physical"`` / ``"scenario"`` / a :class:`Readings` → Readings."""
    if isinstance(reading, Readings):
        return reading
    if reading == "printed":
        return PRINTED_READINGS
    if reading == "physical":
        return PHYSICAL_READINGS
    if reading == "scenario":
        return scenario.readings
    raise ScenarioError(f"reading: must be 'printed', 'physical', 'scenario' or Readings, got {reading!r}")


def _f(x):
    return float(np.asarray(x))


def _tree(d):
    return {k: (_tree(v) if isinstance(v, dict) else _f(v)) for k, v in d.items()}


def _by_category(losses):
    out = {"conduction": 0.0, "switching": 0.0, "copper": 0.0}
    for comp in losses.values():
        for cat, val in comp.items():
            out[_CATEGORY[cat]] += _f(val)
    return out


def _evaluate(sc: Scenario, rd: Readings, omega_m, T, P_fc, policy="curtail", n_iter=12):
    """Both systems at (omega_m, T) with the stack delivering P_fc (arrays)."""
    cv, fc, motor = sc.converters, sc.fuel_cell, sc.motor
    omega_m, T, P_fc = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (omega_m, T, P_fc)))
    I_fc = np.asarray(fc.I_for_power(P_fc), dtype=float)
    V_fc = np.asarray(fc.V_fc(I_fc), dtype=float)
    # conventional
    bat_c = sc.battery.conventional
    V_c = np.full(omega_m.shape, bat_c.V_oc)
    for _ in range(n_iter):
        op = conventional_op(motor, omega_m, T, V_c, cv.m_max)
        Lc = conventional_losses_at(sc.device("conventional_inverter"), sc.device("boost"), op, V_c,
                                    cv.f_sw_conventional, I_fc, V_fc, cv.f_sw_boost, cv.L_boost, cv.R_boost,
                                    motor.R_s, rd)
        tc = component_totals(Lc)
        P_bat_c = op.P_e + tc["inverter"] + tc["boost"] - P_fc
        V_c_new = bat_c.V_oc - bat_c.R_int * np.asarray(bat_c.I_for_power(P_bat_c))
        if bat_c.R_int == 0.0:
            break
        V_c = V_c_new
    # dual
    bat_d = sc.battery.dual
    V_d = np.full(omega_m.shape, bat_d.V_oc)
    L_fc = np.zeros(omega_m.shape)
    for _ in range(n_iter):
        sp = dual_split(motor, omega_m, T, np.maximum(P_fc - L_fc, 0.0), V_fc, V_d, cv.m_max, policy)
        Ld = dual_losses(sc.device("dual_inverter"), sp, V_fc, V_d, cv.f_sw_dual, motor.R_s, rd)
        td = component_totals(Ld)
        L_fc = td["inverter_fc"]
        P_bat_d = sp.P_bat_ac + td["inverter_bat"]
        if bat_d.R_int > 0.0:
            V_d = bat_d.V_oc - bat_d.R_int * np.asarray(bat_d.I_for_power(P_bat_d))
    return dict(op=op, Lc=Lc, tc=tc, P_bat_c=P_bat_c, V_c=V_c, sp=sp, Ld=Ld, td=td, P_bat_d=P_bat_d, V_d=V_d,
                V_fc=V_fc, I_fc=I_fc)


def analytic_point_losses(scenario: Scenario | None = None, reading="printed", *, speed_rpm=None, torque=None,
                          P_fc=None) -> dict:
    """Analytic losses (eqs. 6–14) of both systems at the Fig. 6 operating point.

    Parameters
    ----------
    scenario : Scenario, optional
        Default: the bundled paper scenario.
    reading : {"printed", "physical", "scenario"} or Readings
        Loss readings (motor current, m cos φ, boost ripple; the eq. 19 readings do
        not apply here).
    speed_rpm, torque, P_fc : float, optional
        Override the scenario's point [rpm], [N·m], [W].

    Returns
    -------
    dict
        ``operating_point`` (currents, voltages, modulation, powers, flags),
        ``readings``, per system ``{"components": {component: {category: W}},
        "component_totals": {...}, "by_category": {"conduction", "switching",
        "copper"}, "total": W}``, ``ratio`` (conventional/dual total),
        ``paper_ratio`` (1.4593) and ``ratio_error`` (ratio − paper).
    """
    sc = load_scenario() if scenario is None else scenario
    rd = resolve_readings(sc, reading)
    op = sc.operating_point
    n = op.speed_rpm if speed_rpm is None else float(speed_rpm)
    T = op.torque if torque is None else float(torque)
    P = op.P_fc if P_fc is None else float(P_fc)
    if P > sc.fuel_cell.P_rated:
        raise ScenarioError(f"operating_point.P_fc: {P:g} W above the stack rating {sc.fuel_cell.P_rated:g} W")
    r = _evaluate(sc, rd, n * np.pi / 30.0, T, P, policy=sc.supervisor.fc_limited)
    sp, cop = r["sp"], r["op"]
    mm = sc.converters.m_max * (1.0 + 1e-6)
    point = {
        "speed_rpm": n, "torque_Nm": T, "P_fc_W": P, "P_shaft_W": T * n * np.pi / 30.0,
        "V_fc_V": _f(r["V_fc"]), "I_fc_A": _f(r["I_fc"]),
        "dual_inverter": {
            "I_pk_A": _f(sp.I_pk), "i_d_A": _f(sp.i_d), "i_q_A": _f(sp.i_q), "P_e_W": _f(sp.P_e),
            "P_fc_ac_W": _f(sp.P_fc_ac), "P_bat_ac_W": _f(sp.P_bat_ac), "P_bat_dc_W": _f(r["P_bat_d"]),
            "V_bat_V": _f(r["V_d"]),
            "m_fc": _f(sp.m_fc), "cos_phi_fc": _f(sp.cos_phi_fc), "m_bat": _f(sp.m_bat),
            "cos_phi_bat": _f(sp.cos_phi_bat), "m_motor": _f(sp.m_motor), "cos_phi_motor": _f(sp.cos_phi_motor),
            "reachable": bool(sp.motor_feasible & ~sp.fc_limited & ~sp.split_infeasible
                              & (sp.m_fc <= mm) & (sp.m_bat <= mm)),
            "fc_limited": bool(sp.fc_limited), "injected": bool(sp.injected),
        },
        "conventional": {
            "I_pk_A": _f(cop.I_pk), "P_e_W": _f(cop.P_e), "m": _f(cop.m), "cos_phi": _f(cop.cos_phi),
            "V_bat_V": _f(r["V_c"]), "P_bat_W": _f(r["P_bat_c"]),
            "reachable": bool(cop.motor_feasible & ~cop.overmodulated),
        },
    }
    out = {"operating_point": point, "readings": rd.to_dict()}
    for name, L, tot in (("dual_inverter", r["Ld"], r["td"]), ("conventional", r["Lc"], r["tc"])):
        out[name] = {"components": _tree(L), "component_totals": {k: _f(v) for k, v in tot.items() if k != "total"},
                     "by_category": _by_category(L), "total": _f(tot["total"])}
    out["ratio"] = out["conventional"]["total"] / out["dual_inverter"]["total"]
    out["paper_ratio"] = PAPER_FIG6_RATIO
    out["ratio_error"] = out["ratio"] - PAPER_FIG6_RATIO
    return out


def _torque_for_power(sc: Scenario, omega_m, P_e, V_fc, n_iter=80):
    """Torque at which the dual drive's motor takes electrical power `P_e` (fixed point)."""
    u_max = 0.5 * sc.converters.m_max * (V_fc + sc.battery.dual.V_oc)
    T = P_e / omega_m
    for _ in range(n_iter):
        mp = steady_state_point(sc.motor, omega_m, T, u_max)
        T = T * P_e / np.where(mp.P_e > 0.0, mp.P_e, P_e)
    return T


def ratio_sweep(scenario: Scenario | None = None, speeds_rpm=None, reading="printed", *, P_fc=None) -> dict:
    """Ratio conventional/dual of the analytic losses vs motor speed at constant FC power.

    At each speed the torque is set so that the motor's electrical input equals the
    FC power (battery nearly idle, as at the scenario's point); losses at the torque
    current (no d-axis injection), so the ratio is that of the paper's equations.

    Parameters
    ----------
    scenario : Scenario, optional
    speeds_rpm : array_like, optional
        Motor speeds [rpm], > 0; default 250–6000 rpm in 250 rpm steps.
    reading : see :func:`analytic_point_losses`
    P_fc : float, optional
        FC power [W]; default the scenario's (50 kW).

    Returns
    -------
    dict
        Lists over the speeds: ``speed_rpm``, ``torque_Nm``, ``I_pk_A``, ``total_dual_W``,
        ``total_conventional_W``, ``ratio``, ``m_fc``, ``m_bat``, ``m_conventional``,
        ``reachable`` (FC inverter alone delivers P_fc, both dual inverters and the
        conventional inverter within m_max); and ``paper_ratio``,
        ``paper_ratio_speeds_rpm`` (interpolated crossings of 1.4593),
        ``paper_ratio_reachable`` (whether any crossing lies in the reachable range),
        ``max_reachable_rpm``, ``ratio_at_max_reachable``.
    """
    sc = load_scenario() if scenario is None else scenario
    rd = resolve_readings(sc, reading)
    P = sc.operating_point.P_fc if P_fc is None else float(P_fc)
    n = np.arange(250.0, 6000.0 + 1e-9, 250.0) if speeds_rpm is None else np.asarray(speeds_rpm, dtype=float)
    if n.ndim != 1 or n.size == 0 or not np.all(np.isfinite(n)) or np.any(n <= 0.0):
        raise ScenarioError("ratio_sweep: speeds_rpm must be a non-empty 1-D array of finite speeds > 0")
    w = n * np.pi / 30.0
    V_fc = float(sc.fuel_cell.V_fc(sc.fuel_cell.I_for_power(P)))
    T = _torque_for_power(sc, w, P, V_fc)
    r = _evaluate(sc, rd, w, T, np.full(n.shape, P), policy="curtail")
    sp, cop = r["sp"], r["op"]
    ratio = r["tc"]["total"] / r["td"]["total"]
    mm = sc.converters.m_max * (1.0 + 1e-6)
    reach = (sp.motor_feasible & ~sp.fc_limited & ~sp.split_infeasible & (sp.m_fc <= mm) & (sp.m_bat <= mm)
             & cop.motor_feasible & ~cop.overmodulated)
    crossings = []
    d = ratio - PAPER_FIG6_RATIO
    for k in range(n.size - 1):
        if d[k] == 0.0:
            crossings.append(float(n[k]))
        elif d[k] * d[k + 1] < 0.0:
            crossings.append(float(n[k] + (n[k + 1] - n[k]) * d[k] / (d[k] - d[k + 1])))
    if d[-1] == 0.0:
        crossings.append(float(n[-1]))
    max_reach = float(n[reach].max()) if np.any(reach) else None

    def reachable_at(x):
        k = int(np.searchsorted(n, x))
        lo, hi = max(k - 1, 0), min(k, n.size - 1)
        return bool(reach[lo] and reach[hi])

    return {
        "P_fc_W": P, "readings": rd.to_dict(),
        "speed_rpm": n.tolist(), "torque_Nm": np.asarray(T).tolist(), "I_pk_A": np.asarray(sp.I_pk).tolist(),
        "total_dual_W": np.asarray(r["td"]["total"]).tolist(),
        "total_conventional_W": np.asarray(r["tc"]["total"]).tolist(),
        "ratio": np.asarray(ratio).tolist(),
        "m_fc": np.asarray(sp.m_fc).tolist(), "m_bat": np.asarray(sp.m_bat).tolist(),
        "m_conventional": np.asarray(cop.m).tolist(), "reachable": np.asarray(reach).tolist(),
        "paper_ratio": PAPER_FIG6_RATIO, "paper_ratio_speeds_rpm": crossings,
        "paper_ratio_reachable": any(reachable_at(x) for x in crossings),
        "max_reachable_rpm": max_reach,
        "ratio_at_max_reachable": float(ratio[n == max_reach][0]) if max_reach is not None else None,
    }


def fig6_analytic(scenario: Scenario | None = None, out_dir=None, speeds_rpm=None) -> dict:
    """Analytic half of Fig. 6: the point in the printed and physical readings, plus the sweeps.

    Writes ``fig6_analytic.json`` into `out_dir` if given.  Returns
    ``{"printed": ..., "physical": ..., "sweep_printed": ..., "sweep_physical": ...}``.
    """
    sc = load_scenario() if scenario is None else scenario
    res = {
        "printed": analytic_point_losses(sc, "printed"),
        "physical": analytic_point_losses(sc, "physical"),
        "sweep_printed": ratio_sweep(sc, speeds_rpm, "printed"),
        "sweep_physical": ratio_sweep(sc, speeds_rpm, "physical"),
        "paper_ratio": PAPER_FIG6_RATIO,
    }
    if out_dir is not None:
        p = Path(out_dir)
        p.mkdir(parents=True, exist_ok=True)
        write_json_atomic(p / "fig6_analytic.json", res, indent=2)
    return res
