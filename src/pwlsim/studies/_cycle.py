r"""Drive-cycle analytic tier: section 4 of the paper (eqs. 15–19), both drivetrains.

Per sample of a 1 Hz EPA schedule, vectorised over the whole cycle:

1. road load, eqs. (15)–(17), with ``dv/dt`` per ``readings.acceleration``;
   motor speed and torque through the single-speed gear;
2. supervisor (section 2B): the one implementation
   :func:`pwlsim.control.run_supervisor` filters the demand
   (``supervisor.demand``: the motor's electrical input ``P_ac + 3/2 R_s I_pk^2`` of
   the torque current, or ``P_ac``) into the FC *stack* power reference; the same
   supervisor feeds both systems, each from its own motor demand;
3. operating point: i_d = 0 below base speed, field weakening above it (voltage
   limit ``m_max V_bat/2`` conventional, ``m_max (V_fc + V_bat)/2`` dual);
   dual-inverter voltage split and FC-inverter limit per ``supervisor.fc_limited``
   (:mod:`._drivetrain`);
4. losses by eqs. (6)–(14) in the chosen readings; regenerative braking by
   eq. (18), ``P_dc = P_ac + P_loss``: while braking ``P_ac < 0`` and the drivetrain
   loss is subtracted from the power returned to the sources;
5. sources: conventional — stack power ``P_fc`` into the boost, battery
   ``P_bat = P_dc - P_fc``; dual — the FC inverter passes ``P_fc`` minus its own
   loss to the winding, the battery inverter the rest;
   battery voltage ``V_oc - R_int I`` (fixed-point iteration where ``R_int > 0``).

Efficiency, eq. (19)::

    eta_E = ∫p_out / (∫p_out + ∫p_loss,inv + ∫p_loss,motor)

with ``p_out = p_ac`` while accelerating (``p_ac >= 0``) and the DC-link power while
braking (``readings.braking_output``: ``"signed"`` = ``p_dc`` (< 0, printed),
``"recovered"`` = ``-p_dc``), ``p_loss,inv`` the total of eq. (10)/(11) (which
contains the copper loss) and ``p_loss,motor`` the copper loss again
(``readings.copper_in_eq19 = "twice"``, printed) or 0 (``"once"``).

Integrals are trapezoidal over the sample instants.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .._errors import AccuracyWarning, ParameterError, ScenarioError
from ..control import run_supervisor
from ..scenario import READING_OPTIONS, Readings, Scenario
from ..vehicle import DriveCycle, acceleration, load_cycle, motor_speed_torque, road_load
from ._drivetrain import (
    component_totals,
    conventional_losses_at,
    conventional_op,
    dual_losses,
    dual_split,
)

__all__ = ["CycleResult", "SystemCycle", "run_cycle", "eq19_efficiency", "time_weights", "SYSTEMS"]

SYSTEMS = ("dual_inverter", "conventional")
#: at most this many passes of the battery / FC-voltage fixed point (the scenario's
#: cycles converge in 9-11: the change of the total loss falls ~10x per pass)
_N_ITER = 40
#: the loop stops when no second's total loss changed by more than _TOL_W [W] in a pass
_TOL_W = 1e-6
#: after _N_ITER passes it warns where a second's loss still changed by more than
#: ``_TOL_W + _TOL_REL |loss|``. Where the FC inverter's power cap sits at the motor's
#: voltage limit it grows as sqrt(V_fc - V_0), so the plain update can cycle for ever
#: about the fixed point (the HWFET with rho_air = 1.29: two values 1.1 mW apart at
#: 317 W, 3.5e-6 of it); 10 ppm of each second's loss is far below what Table 4 resolves.
_TOL_REL = 1e-5


def _loss_change(total, last):
    """(largest change of a second's total loss [W], whether all are within the warning bound)."""
    if last is None:
        return float("inf"), False
    d = np.abs(total - last)
    return float(np.max(d, initial=0.0)), bool(np.all(d <= _TOL_W + _TOL_REL * np.abs(total)))


def _check_converged(system: str, residual: float, within: bool) -> None:
    """AccuracyWarning when the fixed point ended unconverged (names the system)."""
    if not within:
        warnings.warn(f"pwlsim: the {system} drive cycle's battery / FC-voltage fixed point did not converge "
                      f"in {_N_ITER} passes (a second's total loss still changed by {residual:.3g} W, more than "
                      f"{_TOL_W:g} W + {_TOL_REL:g} of it): its losses and voltages are not self-consistent",
                      AccuracyWarning, stacklevel=3)


def time_weights(t) -> np.ndarray:
    """Trapezoidal quadrature weights [s] of the sample instants `t`."""
    t = np.asarray(t, dtype=float)
    d = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def _supervisor_dt(t) -> np.ndarray:
    d = np.diff(np.asarray(t, dtype=float))
    return np.concatenate((d[:1], d))


def eq19_efficiency(P_ac, P_dc, P_loss_inv, P_cu, weights, copper_in_eq19="twice", braking_output="signed"):
    """Eq. (19) energy efficiency of one system over one cycle.

    Parameters
    ----------
    P_ac : array_like
        Motor shaft power [W] (< 0 braking).
    P_dc : array_like
        DC power into the drivetrain, eq. (18) ``P_ac + P_loss`` [W].
    P_loss_inv : array_like
        Drivetrain loss of eq. (10)/(11) [W] (contains the copper loss).
    P_cu : array_like
        Motor copper loss, eq. (14) [W].
    weights : array_like
        Quadrature weights [s] (:func:`time_weights`).
    copper_in_eq19 : {"twice", "once"}
    braking_output : {"signed", "recovered"}

    Returns
    -------
    dict
        ``eta`` [-] and the energies [J]: ``E_out``, ``E_traction`` (∫p_ac, p_ac >= 0),
        ``E_braking_dc`` (∫p_dc while braking, signed), ``E_loss_inv``, ``E_loss_motor``.
    """
    if copper_in_eq19 not in READING_OPTIONS["copper_in_eq19"]:
        raise ScenarioError(f"readings.copper_in_eq19: unknown value {copper_in_eq19!r}")
    if braking_output not in READING_OPTIONS["braking_output"]:
        raise ScenarioError(f"readings.braking_output: unknown value {braking_output!r}")
    P_ac, P_dc, P_loss_inv, P_cu, w = (np.asarray(x, dtype=float) for x in (P_ac, P_dc, P_loss_inv, P_cu, weights))
    braking = P_ac < 0.0
    E_trac = float(np.sum(w * np.where(braking, 0.0, P_ac)))
    E_brake_dc = float(np.sum(w * np.where(braking, P_dc, 0.0)))
    E_out = E_trac + (E_brake_dc if braking_output == "signed" else -E_brake_dc)
    E_inv = float(np.sum(w * P_loss_inv))
    E_mot = float(np.sum(w * P_cu)) if copper_in_eq19 == "twice" else 0.0
    den = E_out + E_inv + E_mot
    return {"eta": E_out / den if den != 0.0 else float("nan"), "E_out": E_out, "E_traction": E_trac,
            "E_braking_dc": E_brake_dc, "E_loss_inv": E_inv, "E_loss_motor": E_mot}


@dataclass(frozen=True, eq=False)
class SystemCycle:
    """One drivetrain over one cycle (arrays per sample, SI units).

    Attributes
    ----------
    system : str
        ``"dual_inverter"`` or ``"conventional"``.
    P_demand, p_fc_ref : ndarray
        Supervisor input and output (stack power reference) [W].
    P_fc, V_fc, I_fc : ndarray
        Delivered stack power [W], voltage [V], current [A].
    P_bat, V_bat, I_bat : ndarray
        Battery terminal power [W] (> 0 discharging), voltage [V], current [A].
    P_bat_internal : ndarray
        ``R_int I_bat^2`` [W] (not part of eq. 19).
    losses : dict
        ``{component: {category: array [W]}}`` of eq. (10) or (11).
    P_loss, P_cu, P_dc : ndarray
        Total of eq. (10)/(11), copper loss (eq. 14), eq. (18) [W].
    I_pk : ndarray
        Peak phase current [A] (incl. d-axis injection in the dual drive).
    modulation : dict
        ``m`` and ``cos_phi`` arrays per inverter; dual also ``m_motor``, ``v_fc``, ``v_bat`` [V].
    flags : dict
        Boolean arrays: ``motor_infeasible``, ``overmodulated``, and for the dual drive
        ``fc_limited``, ``injected``, ``fc_undeliverable``, ``fc_forced``; for both
        ``fc_below_min`` and ``fc_ramp_violation`` (delivered stack power).
    residual : float
        Largest change of a second's total loss [W] in the fixed point's last pass (the
        loop stops below 1e-6 W; it warned ``AccuracyWarning`` if after its passes a
        second still changed by more than 1e-6 W + 1e-5 of its loss).
    """

    system: str
    P_demand: np.ndarray
    p_fc_ref: np.ndarray
    P_fc: np.ndarray
    V_fc: np.ndarray
    I_fc: np.ndarray
    P_bat: np.ndarray
    V_bat: np.ndarray
    I_bat: np.ndarray
    P_bat_internal: np.ndarray
    losses: dict
    P_loss: np.ndarray
    P_cu: np.ndarray
    P_dc: np.ndarray
    I_pk: np.ndarray
    modulation: dict
    flags: dict
    residual: float
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class CycleResult:
    """Both drivetrains over one drive cycle (:func:`run_cycle`)."""

    cycle: DriveCycle
    readings: Readings
    scenario_name: str
    t: np.ndarray
    v: np.ndarray
    a: np.ndarray
    weights: np.ndarray
    P_car: np.ndarray
    P_loss_mech: np.ndarray
    P_ac: np.ndarray
    omega_m: np.ndarray
    rpm: np.ndarray
    T: np.ndarray
    systems: dict

    @property
    def distance_km(self) -> float:
        return self.cycle.distance / 1e3

    def __getitem__(self, system) -> SystemCycle:
        return self.systems[system]

    def integral(self, x) -> float:
        """Trapezoidal ∫x dt [unit·s]."""
        return float(np.sum(self.weights * np.asarray(x, dtype=float)))

    def efficiency(self, system, copper_in_eq19=None, braking_output=None) -> dict:
        """Eq. (19) for `system` (readings default to the result's)."""
        s = self.systems[system]
        return eq19_efficiency(self.P_ac, s.P_dc, s.P_loss, s.P_cu, self.weights,
                               copper_in_eq19 or self.readings.copper_in_eq19,
                               braking_output or self.readings.braking_output)

    def energies(self, system) -> dict:
        """Energy bookkeeping of `system` [J] and per km [Wh/km]."""
        s = self.systems[system]
        E = {
            "E_fc": self.integral(s.P_fc), "E_bat": self.integral(s.P_bat), "E_ac": self.integral(self.P_ac),
            "E_loss": self.integral(s.P_loss), "E_cu": self.integral(s.P_cu), "E_dc": self.integral(s.P_dc),
            "E_bat_internal": self.integral(s.P_bat_internal),
        }
        for comp, d in s.losses.items():
            E[f"E_loss_{comp}"] = self.integral(sum(d.values()))
        E["balance_error"] = E["E_fc"] + E["E_bat"] - E["E_ac"] - E["E_loss"]
        km = self.distance_km
        E["per_km_Wh"] = {
            "dc_input": E["E_dc"] / 3600.0 / km, "fuel_cell": E["E_fc"] / 3600.0 / km,
            "battery": E["E_bat"] / 3600.0 / km, "shaft": E["E_ac"] / 3600.0 / km,
            "loss": E["E_loss"] / 3600.0 / km,
        }
        return E

    def flag_summary(self, system) -> dict:
        """Per flag: number of samples and the share of |P_ac| energy they carry."""
        s = self.systems[system]
        Eabs = self.integral(np.abs(self.P_ac))
        return {k: {"samples": int(np.sum(f)),
                    "energy_share": self.integral(np.abs(self.P_ac) * f) / Eabs if Eabs > 0 else 0.0}
                for k, f in s.flags.items()}

    def summary(self) -> dict:
        """JSON-able digest: efficiencies, energies per km, flags."""
        out = {"cycle": self.cycle.name, "distance_km": self.distance_km, "duration_s": self.cycle.duration,
               "readings": self.readings.to_dict(), "systems": {}}
        for name in self.systems:
            eff = self.efficiency(name)
            out["systems"][name] = {"eta_percent": 100.0 * eff["eta"], "eq19": eff,
                                    "energies": self.energies(name), "flags": self.flag_summary(name),
                                    "residual_W": self.systems[name].residual}
        return out


# ---------------------------------------------------------------- helpers
@lru_cache(maxsize=64)
def _fc_table(fc):
    """Dense (P, I) table of the stack curve on [0, I_rated] for fast inversion."""
    I = np.linspace(0.0, fc.I_rated, 4001)
    return np.asarray(fc.P_fc(I), dtype=float), I


def _fc_voltage(fc, P):
    """Stack voltage [V] and current [A] delivering `P` [W] (table + two Newton steps, ~1e-9 A)."""
    P = np.clip(np.asarray(P, dtype=float), 0.0, fc.P_rated)
    P_tab, I_tab = _fc_table(fc)
    I = np.interp(P, P_tab, I_tab)
    h = 1e-4
    for _ in range(2):
        f = fc.P_fc(I) - P
        dfdI = (fc.P_fc(np.minimum(I + h, fc.I_rated)) - fc.P_fc(np.maximum(I - h, 0.0))) / (
            np.minimum(I + h, fc.I_rated) - np.maximum(I - h, 0.0))
        I = np.clip(I - f / dfdI, 0.0, fc.I_rated)
    I = np.where(P > 0.0, I, 0.0)
    return np.asarray(fc.V_fc(I), dtype=float), I


def _battery(bat, P):
    I = np.asarray(bat.I_for_power(P), dtype=float)
    return bat.V_oc - bat.R_int * I, I


def _ramp_violation(P, dt, dP_max):
    viol = np.zeros(P.shape, dtype=bool)
    viol[1:] = np.abs(np.diff(P)) > dP_max * dt[1:] * (1.0 + 1e-9) + 1e-6
    return viol


def _demand(scenario, P_ac, P_e, P_cap=None):
    d = scenario.supervisor.demand
    if d == "mechanical":
        return P_ac
    if d == "fc_capability" and P_cap is not None:
        return np.minimum(P_e, P_cap)
    return P_e


# ---------------------------------------------------------------- systems
def _run_conventional(sc: Scenario, rd: Readings, P_ac, omega_m, T, dt):
    cv, bat, fc = sc.converters, sc.battery.conventional, sc.fuel_cell
    sup = sc.supervisor_params
    inv_dev, boost_dev = sc.device("conventional_inverter"), sc.device("boost")
    V_bat = np.full(P_ac.shape, bat.V_oc)
    last, residual, within = None, float("nan"), True
    for _ in range(_N_ITER):
        op = conventional_op(sc.motor, omega_m, T, V_bat, cv.m_max)
        demand = _demand(sc, P_ac, op.P_e)
        p_ref, _ = run_supervisor(sup, demand, dt)
        V_fc, I_fc = _fc_voltage(fc, p_ref)
        losses = conventional_losses_at(inv_dev, boost_dev, op, V_bat, cv.f_sw_conventional, I_fc, V_fc,
                                        cv.f_sw_boost, cv.L_boost, cv.R_boost, sc.motor.R_s, rd)
        tot = component_totals(losses)
        P_dc = P_ac + tot["total"]
        P_bat = P_dc - p_ref
        V_bat_new, I_bat = _battery(bat, P_bat)
        residual, within = _loss_change(tot["total"], last)
        last = tot["total"]
        if bat.R_int == 0.0 or residual <= _TOL_W:
            break
        V_bat = V_bat_new
    if bat.R_int != 0.0:
        _check_converged("conventional", residual, within)
    flags = {
        "motor_infeasible": ~op.motor_feasible,
        "overmodulated": op.overmodulated,
        "fc_below_min": p_ref < sup.P_min * (1.0 - 1e-9),
        "fc_ramp_violation": _ramp_violation(p_ref, dt, sup.dP_max),
    }
    return SystemCycle(
        system="conventional", P_demand=demand, p_fc_ref=p_ref, P_fc=p_ref, V_fc=V_fc, I_fc=I_fc,
        P_bat=P_bat, V_bat=V_bat, I_bat=I_bat, P_bat_internal=bat.R_int * I_bat**2, losses=losses,
        P_loss=tot["total"], P_cu=tot["motor"], P_dc=P_dc, I_pk=op.I_pk,
        modulation={"inverter": {"m": op.m, "cos_phi": op.cos_phi}}, flags=flags,
        residual=0.0 if bat.R_int == 0.0 else residual,
    )


def _run_dual(sc: Scenario, rd: Readings, P_ac, omega_m, T, dt):
    cv, bat, fc = sc.converters, sc.battery.dual, sc.fuel_cell
    sup = sc.supervisor_params
    dev = sc.device("dual_inverter")
    policy = sc.supervisor.fc_limited
    V_bat = np.full(P_ac.shape, bat.V_oc)
    p0, _ = run_supervisor(sup, P_ac, dt)  # first guess of the stack power for V_fc
    P_stack = p0
    V_fc, I_fc = _fc_voltage(fc, P_stack)
    L_fc = np.zeros(P_ac.shape)
    last, residual, within = None, float("inf"), False
    for _ in range(_N_ITER):
        # demand: motor electrical input of the torque current (no injection) at this u_max
        torque_pt = dual_split(sc.motor, omega_m, T, 0.0, V_fc, V_bat, cv.m_max, "curtail")
        demand = _demand(sc, P_ac, torque_pt.P_e, torque_pt.P_fc_cap + L_fc)
        p_ref, _ = run_supervisor(sup, demand, dt)
        P_req_ac = np.maximum(p_ref - L_fc, 0.0)
        split = dual_split(sc.motor, omega_m, T, P_req_ac, V_fc, V_bat, cv.m_max, policy)
        losses = dual_losses(dev, split, V_fc, V_bat, cv.f_sw_dual, sc.motor.R_s, rd)
        tot = component_totals(losses)
        L_fc = tot["inverter_fc"]
        P_stack = split.P_fc_ac + L_fc  # the FC inverter's DC input: AC output + its own loss
        P_dc = P_ac + tot["total"]
        P_bat = P_dc - P_stack
        residual, within = _loss_change(tot["total"], last)
        last = tot["total"]
        V_fc, I_fc = _fc_voltage(fc, P_stack)
        V_bat, I_bat = _battery(bat, P_bat)
        if residual <= _TOL_W:
            break
    _check_converged("dual_inverter", residual, within)
    mod = {
        "inverter_fc": {"m": split.m_fc, "cos_phi": split.cos_phi_fc,
                        "v": np.hypot(split.v_d_fc, split.v_q_fc)},
        "inverter_bat": {"m": split.m_bat, "cos_phi": split.cos_phi_bat,
                         "v": np.hypot(split.v_d_bat, split.v_q_bat)},
        "motor": {"m": split.m_motor, "cos_phi": split.cos_phi_motor, "v": np.hypot(split.v_d, split.v_q)},
    }
    mm = cv.m_max * (1.0 + 1e-6)
    flags = {
        "motor_infeasible": ~split.motor_feasible,
        "overmodulated": split.split_infeasible | (split.m_fc > mm) | (split.m_bat > mm),
        "fc_limited": split.fc_limited,
        "injected": split.injected,
        "fc_undeliverable": split.fc_undeliverable,
        "fc_forced": split.fc_forced,
        "fc_below_min": P_stack < sup.P_min * (1.0 - 1e-9),
        "fc_ramp_violation": _ramp_violation(P_stack, dt, sup.dP_max),
    }
    return SystemCycle(
        system="dual_inverter", P_demand=demand, p_fc_ref=p_ref, P_fc=P_stack, V_fc=V_fc, I_fc=I_fc,
        P_bat=P_bat, V_bat=V_bat, I_bat=I_bat, P_bat_internal=bat.R_int * I_bat**2, losses=losses,
        P_loss=tot["total"], P_cu=tot["motor"], P_dc=P_dc, I_pk=split.I_pk, modulation=mod, flags=flags,
        residual=residual, extra={"split": split, "P_fc_ac": split.P_fc_ac, "P_bat_ac": split.P_bat_ac,
                                  "I_pk_torque": split.I_pk_torque},
    )


def _check_road_load(cycle, a, rl, ms) -> None:
    """Eqs. 15-17 must give finite powers and speeds; name the scenario keys otherwise.

    Finite but extreme inputs (a 1e300 kg car, a 1e200 m/s cycle) overflow here; the
    message names the keys of the term that overflowed instead of failing later in
    the supervisor with an anonymous "must be finite"."""
    terms = [
        (a, "the cycle's acceleration dv/dt", "cycles.* (the speed schedule)"),
        (rl.P_car, "P_car = M_car v a (eq. 16)", "vehicle.M_car or cycles.* (speeds)"),
        (rl.P_loss_mech, "P_loss_mech (eq. 17)",
         "vehicle.rho_air, vehicle.C_d, vehicle.A_f, vehicle.C_r, vehicle.M_car, vehicle.g or cycles.* (speeds)"),
        (rl.P_ac, "P_ac (eq. 15)", "vehicle.M_car or cycles.* (speeds)"),
        (ms.omega_m, "the motor speed gear_ratio v / r_tire", "vehicle.gear_ratio, vehicle.r_tire or cycles.*"),
        (ms.T, "the motor torque P_ac / omega_m", "vehicle.* or cycles.*"),
    ]
    for arr, what, keys in terms:
        arr = np.asarray(arr)
        if not np.all(np.isfinite(arr)):
            raise ScenarioError(f"run_cycle ({cycle.name}): {what} overflows (not finite); check {keys} "
                                "for physically absurd values")


def run_cycle(scenario: Scenario, cycle, readings: Readings | None = None) -> CycleResult:
    """Both drivetrains over a drive cycle (module docstring).

    Parameters
    ----------
    scenario : Scenario
    cycle : str or DriveCycle
        ``"highway"``/``"urban"`` (the scenario's cycles), a :func:`~pwlsim.vehicle.load_cycle`
        name or path, or a :class:`~pwlsim.vehicle.DriveCycle`.
    readings : Readings, optional
        Default: ``scenario.readings`` (the printed reading).

    Returns
    -------
    CycleResult
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"run_cycle: scenario must be a Scenario, got {type(scenario).__name__}")
    rd = scenario.readings if readings is None else readings
    if not isinstance(rd, Readings):
        raise ScenarioError(f"run_cycle: readings must be Readings, got {type(rd).__name__}")
    if isinstance(cycle, str):
        cycle = scenario.cycle(cycle) if cycle in ("highway", "urban") else load_cycle(cycle)
    if not isinstance(cycle, DriveCycle):
        raise ScenarioError(f"run_cycle: cycle must be a name or DriveCycle, got {type(cycle).__name__}")
    t = np.asarray(cycle.t, dtype=float)
    v = np.asarray(cycle.v, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        a = acceleration(cycle, rd.acceleration)
        rl = road_load(scenario.vehicle, v, a)  # eqs. 15-17
        ms = motor_speed_torque(scenario.vehicle, v, rl.P_ac)
    _check_road_load(cycle, a, rl, ms)
    dt = _supervisor_dt(t)
    P_ac = np.asarray(rl.P_ac, dtype=float)
    systems = {}
    for name, fn in (("dual_inverter", _run_dual), ("conventional", _run_conventional)):
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                systems[name] = fn(scenario, rd, P_ac, ms.omega_m, ms.T, dt)
            except ParameterError as exc:
                raise ScenarioError(f"run_cycle ({cycle.name}, {name}): the drivetrain model failed on this "
                                    f"scenario ({exc}); check devices.*, converters.* (switching frequencies), "
                                    f"motor.*, vehicle.* (gear_ratio, r_tire) and battery.* for absurd values") from None
        bad = ~np.isfinite(systems[name].P_loss)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise ScenarioError(f"run_cycle ({cycle.name}, {name}): non-finite loss at t = {t[k]:g} s "
                                f"(P_ac = {P_ac[k]:g} W, {ms.rpm[k]:g} rpm); check converters.*, motor.*, "
                                f"vehicle.* and battery.* for physically absurd values")
    res = CycleResult(cycle=cycle, readings=rd, scenario_name=scenario.name, t=t, v=v, a=a,
                      weights=time_weights(t), P_car=rl.P_car, P_loss_mech=rl.P_loss_mech, P_ac=P_ac,
                      omega_m=ms.omega_m, rpm=ms.rpm, T=ms.T, systems=systems)
    _check_eq19_defined(res)
    return res


def _check_eq19_defined(res: CycleResult) -> None:
    """Eq. 19 and the per-km energies need a cycle that moves and delivers energy."""
    name = res.cycle.name
    if not res.cycle.distance > 0.0:
        raise ScenarioError(f"run_cycle ({name}): the cycle covers no distance (the vehicle never moves): "
                            "eq. 19 and the energies per km are undefined")
    for system in res.systems:
        e = res.efficiency(system)
        if not (e["E_out"] > 0.0 and 0.0 < e["eta"] <= 1.0):
            why = (" (readings.braking_output = 'signed' subtracts the braking energy from the traction "
                   "energy: the cycle brakes more than it drives)" if res.readings.braking_output == "signed" else "")
            raise ScenarioError(f"run_cycle ({name}, {system}): eq. 19 is undefined for this cycle: its output "
                                f"energy E_out = {e['E_out'] / 3600.0:.4g} Wh" + (f" is not positive{why}" if not e["E_out"] > 0.0
                                                                 else f" gives eta = {e['eta']:.4g}"))
