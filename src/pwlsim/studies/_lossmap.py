r"""Issue 5 tier (b): loss maps of both drivetrains from the switching simulator.

:func:`run_loss_map` simulates the closed-loop drivetrains of :mod:`._systems` over a
regular grid of operating points (motor speed × torque × FC stack power), extracts
every converter's losses from the event record (:func:`pwlsim.losses.extract_losses`)
and the copper losses from the simulated currents, and returns a :class:`LossMap`
that interpolates them. :func:`run_table4_loss_map` (``run_table4(...,
tier="loss_map")``) puts the map under the drive cycles: the per-step operating
points (speed, torque, FC power) come from the analytic tier
(:func:`~pwlsim.studies.run_cycle`), the drivetrain losses from the map.

One point (one system at one grid node)
---------------------------------------
*Plan* (analytic, in the client, before any simulation; :func:`plan_point`): the
simulated controllers get ``i_q_ref`` from the torque and ``i_d_ref`` from
:func:`pwlsim.machines.steady_state_point` at ``v_margin`` (0.95) of the voltage
limit — 0 below base speed, the field-weakening current above it (the analytic
tier's operating point, with a margin so the PWM controllers are not at their limit).

* conventional: limit ``m_max V_bat/2``; the boost delivers the node's FC power.
* dual inverter: limit ``m_max (V_fc + V_bat)/2``.  The simulated controller
  (``DualInverterControl``) splits the winding voltage by the analytic tier's chord
  rule: in the frame of the current, ``v_fc = (c, s)`` with ``c = 2 P_fc/(3|i|)``,
  ``c`` within the extent of the lens where the FC inverter
  (``|v_fc| <= v_margin m_max V_fc(P_fc)/2``) and the battery inverter
  (``|v - v_fc| <= v_margin m_max V_bat/2``) both stay linear, and ``c >= 0`` (the
  stack cannot absorb); ``s`` is the point of that chord closest to 0, so the FC
  vector is in phase with the current unless the battery inverter's limit needs it
  turned.  That fixes the FC powers the simulated drive can run at.  The node's FC
  power is curtailed to the largest (status ``fc_limited``: the node then holds the
  curtailed point — what the scenario's default policy ``"curtail"`` does on the
  cycles; no d-axis injection) or raised to the smallest (``fc_forced``).
* not simulated, flagged: ``voltage_limit`` (torque beyond the voltage limit even
  with full field weakening) and, dual, ``split_limit`` (no FC power >= 0 keeps both
  inverters linear: braking at high speed, where only an FC-absorbing split would
  do).  Until session 4 the plan (and the controller) kept the FC vector in phase
  with the current, which also flagged light load above ~4300–5000 rpm.

*Simulation* (:func:`simulate_point`): closed loop from the planned steady state
(phase currents, stack voltage on its PWL curve, boost current) for ``t_settle``
(5 ms; measured windows after 5 and after 25 ms agree to ~0.2 %), then a
measurement window of a whole number of sixths of the electrical period, at least
``t_window`` (4 ms).  Over a sixth of a period each converter's three-phase loss, the
copper loss and the DC quantities of a symmetric drive repeat (each leg's loss has
period T_e/2, the legs are shifted by T_e/3), so the window need not be a whole
period — this makes 300 rpm (T_e = 40 ms) affordable.  Measured: mean torque, i_d,
i_q, FC stack power; losses per converter (``T_cond``, ``D_cond``, ``T_sw``,
``D_rec``, PLECS conventions) with the scenario's Table 1 devices; boost inductor
``R_boost ∫i²``; motor copper ``R_s Σ ∫i_k²`` — the components of eqs. (10)/(11).
Two work-arounds of the drive models, both inside this module: the stack's sampled
Thevenin update is unstable on a PWL segment steeper than twice its series
resistance (a point at or just below a breakpoint — 3.5 kW is one — limit-cycles and
lifts the stack voltage), so the circuit is built with the segment of a 10 % lower
current; and the boost's sampled current control is exact only in CCM (at 3.5 kW,
deep DCM, it delivers +27 %), so its current reference is trimmed by up to three
re-runs (secant) until the stack power is within 1 % (``runs`` in the record).
A simulated point whose mean torque misses the reference by more than
``max(3 %, 1.5 N m)`` (conventional: also FC power off by ``max(5 %, 300 W)``) is
``not_reached``; one whose simulation raised is ``failed`` (with the message).
Only ``ok``, ``fc_limited`` and ``fc_forced`` points are *usable*.

Trade-off of the default grid (:data:`DEFAULT_GRID`)
----------------------------------------------------
6 speeds (300, 1500, 3000, 4300, 5100, 6100 rpm; the cycles reach 6080) × 8 torques
(−90, −40, 0, 10, 25, 45, 80, 125 N m; braking to −86, coasting, highway cruise at
20–50, urban peaks to 120) × 3 FC powers (3.5 kW = ``P_min``, 12 kW, 28.5 kW: the
cycles' range) = 144 nodes, 288 points, ~70 of them flagged without simulation;
~220 simulations of 9–12 ms at 1 µs: about 2 min on 2 idle cores (longer when the
machine is shared).  The price is resolution: losses are linear between nodes while
the copper loss is quadratic in torque (50 N m spacing: up to ~50 W too high), so the
table also reports the *grid check* (the analytic node values through the same
interpolation, against tier (a): the interpolation error alone, −0.1…−0.3 pp here)
and the *residual method* (analytic loss + the interpolated simulated−analytic node
difference, which removes most of it).  Cost is linear in the number of nodes; the
cache makes refining cheap (existing nodes are reused).

Cache
-----
One JSON file per point, ``<system>-n<rpm>-T<Nm>-P<W>-<key>.json``, written
atomically (``.tmp-PID`` then :func:`os.replace`) by the client as each point
finishes.  The key hashes :data:`MAP_VERSION`, the system, the node, the settings
and the scenario's simulation-relevant sections (all but ``name``,
``description``, ``readings``, ``cycles``, ``vehicle``, ``supervisor`` and the
Fig. 6 ``operating_point``, which do not enter a point).  An interrupted sweep
resumes: existing points are read, only missing ones are computed. Code changes
that alter results must bump :data:`MAP_VERSION`.

Interpolation (:meth:`LossMap.interpolate`)
-------------------------------------------
Trilinear on the regular grid in (speed [rpm], torque [N m], FC power [W]).
Coordinates outside the grid are **clamped** to its edges (no extrapolation; the
``clamped`` mask of :meth:`LossMap.lookup` says where).  An axis with one value is
constant along it.  The result is NaN (``usable`` False) wherever a grid corner with
non-zero weight is not usable: no value is invented across an unreachable node.

Cycle tier (:func:`run_table4_loss_map`)
----------------------------------------
Per 1 Hz step the analytic tier's speed, torque and FC power (conventional: the
supervisor's stack power into the boost; dual: the delivered stack power) are looked
up.  Steps below the grid's lowest speed (standstill and creeping) and steps whose
cell has an unusable corner use the **analytic** loss instead (flagged
``below_grid`` / ``map_unusable``; the table gives their count and share of the loss
energy).  Eq. (18) ``P_dc = P_ac + P_loss`` and eq. (19) then follow with the map's
total and copper loss in the scenario's eq. (19) readings; the operating points are
not re-iterated (ideal batteries: the losses do not move them).  The loss readings
``m_cos_phi``, ``boost_ripple`` and ``motor_current`` do not apply to the map (the
simulation resolves them physically).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._atomic import write_json_atomic, write_text_atomic
from .._errors import ParameterError
from ..scenario import Scenario, load_scenario, scenario_from_dict

__all__ = [
    "MAP_VERSION",
    "DEFAULT_GRID",
    "LossMapGrid",
    "LossMapSettings",
    "LossMap",
    "run_loss_map",
    "plan_point",
    "analytic_node_losses",
    "simulate_point",
    "cycle_losses_from_map",
    "run_table4_loss_map",
]

#: Bump when a change alters the cached point results.
MAP_VERSION = 2  # 2: the dual plan with the chord split (session 4)
SYSTEMS = ("dual_inverter", "conventional")
#: Default grid (module docstring: trade-off).
DEFAULT_GRID = {"speed_rpm": (300.0, 1500.0, 3000.0, 4300.0, 5100.0, 6100.0),
                "torque": (-90.0, -40.0, 0.0, 10.0, 25.0, 45.0, 80.0, 125.0), "p_fc": (3500.0, 12000.0, 28500.0)}
COMPONENTS = {"conventional": ("inverter", "boost", "motor"),
              "dual_inverter": ("inverter_fc", "inverter_bat", "motor")}
STATUSES = ("ok", "fc_limited", "fc_forced", "voltage_limit", "split_limit", "not_reached", "failed")
USABLE = frozenset({"ok", "fc_limited", "fc_forced"})
_NOT_SIMULATED = ("name", "description", "readings", "cycles", "vehicle", "supervisor", "operating_point")
_CONVERTERS = {"conventional": {"inv": "inverter", "boost": "boost"},
               "dual_inverter": {"invf": "inverter_fc", "invb": "inverter_bat"}}
_DEVICE_ROLE = {"inv": "conventional_inverter", "boost": "boost", "invf": "dual_inverter", "invb": "dual_inverter"}


# ---------------------------------------------------------------- grid and settings
def _axis(name, values, lo=None, lo_open=False, hi=None):
    where = f"loss map grid: {name}"
    if isinstance(values, (str, bytes)) or np.ndim(values) > 1:
        raise ParameterError(f"{where}: expected a sequence of numbers, got {values!r}")
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: expected a sequence of numbers, got {values!r}") from None
    if arr.size == 0:
        raise ParameterError(f"{where}: needs at least one value")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{where}: values must be finite, got {values!r}")
    if arr.size > 1 and not np.all(np.diff(arr) > 0):
        raise ParameterError(f"{where}: values must be strictly increasing, got {arr.tolist()}")
    if lo is not None and (arr[0] <= lo if lo_open else arr[0] < lo):
        raise ParameterError(f"{where}: values must be {'>' if lo_open else '>='} {lo:g}, got {arr[0]:g}")
    if hi is not None and arr[-1] > hi:
        raise ParameterError(f"{where}: values must be <= {hi:g}, got {arr[-1]:g}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class LossMapGrid:
    """Regular grid of operating points: speed [rpm] × torque [N m] × FC stack power [W]."""

    speed_rpm: tuple
    torque: tuple
    p_fc: tuple

    @classmethod
    def from_any(cls, grid, p_fc_max=None) -> "LossMapGrid":
        """A grid from a :class:`LossMapGrid` or a mapping with keys ``speed_rpm``, ``torque``, ``p_fc``.

        Raises :class:`~pwlsim.ParameterError` naming the parameter (unknown or missing
        key, empty, non-finite, not strictly increasing, speed <= 0, FC power < 0 or
        above `p_fc_max`).
        """
        if grid is None:
            grid = DEFAULT_GRID
        if isinstance(grid, LossMapGrid):
            grid = dataclasses.asdict(grid)
        if not isinstance(grid, dict):
            raise ParameterError(f"loss map grid: expected a mapping with keys speed_rpm, torque, p_fc, got "
                                 f"{type(grid).__name__}")
        keys = ("speed_rpm", "torque", "p_fc")
        extra = sorted(set(grid) - set(keys))
        if extra:
            raise ParameterError(f"loss map grid: {extra[0]}: unknown key (keys: {', '.join(keys)})")
        for k in keys:
            if k not in grid:
                raise ParameterError(f"loss map grid: {k}: missing")
        return cls(speed_rpm=_axis("speed_rpm", grid["speed_rpm"], lo=0.0, lo_open=True),
                   torque=_axis("torque", grid["torque"]),
                   p_fc=_axis("p_fc", grid["p_fc"], lo=0.0, hi=p_fc_max))

    @property
    def shape(self):
        return (len(self.speed_rpm), len(self.torque), len(self.p_fc))

    def nodes(self):
        """``[(i, j, k, speed, torque, p_fc)]`` in C order."""
        return [(i, j, k, s, t, p) for i, s in enumerate(self.speed_rpm) for j, t in enumerate(self.torque)
                for k, p in enumerate(self.p_fc)]

    def to_dict(self):
        return {"speed_rpm": list(self.speed_rpm), "torque": list(self.torque), "p_fc": list(self.p_fc)}


@dataclass(frozen=True)
class LossMapSettings:
    """Simulation settings of one point (module docstring).

    Attributes
    ----------
    dt : float
        Fixed step [s] (1 µs).
    t_settle : float
        Closed-loop settling time before the window [s].
    t_window : float
        Least measurement window [s]; rounded up to whole sixths of the electrical period.
    v_margin : float
        Fraction of the voltage limits the planned operating point may use (0, 1].
    torque_tol_rel, torque_tol_abs : float
        A point is ``not_reached`` if ``|T - T_ref| > max(rel |T_ref|, abs)``.
    p_fc_tol_rel, p_fc_tol_abs : float
        Conventional: ``not_reached`` if ``|P_fc - P_ref| > max(rel P_ref, abs)``.
    """

    dt: float = 1e-6
    t_settle: float = 5e-3
    t_window: float = 4e-3
    v_margin: float = 0.95
    torque_tol_rel: float = 0.03
    torque_tol_abs: float = 1.5
    p_fc_tol_rel: float = 0.05
    p_fc_tol_abs: float = 300.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"loss map settings: {f.name}: must be a finite number > 0, got {v!r}")
        if self.v_margin > 1.0:
            raise ParameterError(f"loss map settings: v_margin: must be in (0, 1], got {self.v_margin!r}")
        if self.t_settle < 2 * self.dt or self.t_window < 2 * self.dt:
            raise ParameterError("loss map settings: t_settle/t_window: must be at least two steps dt")

    @classmethod
    def from_any(cls, s) -> "LossMapSettings":
        if s is None:
            return cls()
        if isinstance(s, cls):
            return s
        if isinstance(s, dict):
            names = {f.name for f in dataclasses.fields(cls)}
            extra = sorted(set(s) - names)
            if extra:
                raise ParameterError(f"loss map settings: {extra[0]}: unknown setting (settings: {sorted(names)})")
            return cls(**s)
        raise ParameterError(f"loss map settings: expected LossMapSettings or a dict, got {type(s).__name__}")


# ---------------------------------------------------------------- plan (analytic, client side)
def _omega_m(rpm):
    return np.asarray(rpm, dtype=float) * (2.0 * math.pi / 60.0)


def _fc_vi(sc, P):
    from ._cycle import _fc_voltage

    V, I = _fc_voltage(sc.fuel_cell, np.asarray(P, dtype=float))
    return V, I


def plan_point(sc: Scenario, system: str, speed_rpm: float, torque: float, p_fc: float, v_margin: float = 0.95):
    """Analytic plan of one point: ``{"status", "i_d_ref", "i_q_ref", "p_fc_ref", ...}`` (module docstring)."""
    from ..machines import steady_state_point

    m, mm = sc.motor, sc.converters.m_max
    w = _omega_m(speed_rpm)
    i_q = float(torque) / (1.5 * m.p * m.psi_m)
    if system == "conventional":
        V_bat = sc.battery.conventional.V_oc
        mp = steady_state_point(m, w, torque, v_margin * mm * 0.5 * V_bat)
        ok = bool(mp.feasible)
        return {"status": "ok" if ok else "voltage_limit", "i_d_ref": float(mp.i_d), "i_q_ref": i_q,
                "p_fc_ref": float(p_fc), "m_planned": float(mp.V_pk / (0.5 * V_bat)),
                "note": "" if ok else "torque beyond the voltage limit (with field weakening) at this speed"}
    V_bat = sc.battery.dual.V_oc
    P_req = float(p_fc)
    r_b = 0.5 * v_margin * mm * V_bat

    def r_a_at(P):  # FC inverter voltage range at the stack voltage of power P
        return 0.5 * v_margin * mm * float(_fc_vi(sc, P)[0])

    # field weakening (i_d) at the total limit with the stack voltage of the node's FC
    # power, as the analytic tier (at the open-circuit voltage the lens of splits would
    # vanish at every FC power > 0 wherever field weakening is active). Where that leaves
    # no linear split at any FC power >= 0, the weakest field weakening that does, found
    # between it and the one at the stack's rated power (the FC inverter's smallest range)
    def plan_at(P_fw):
        mp = steady_state_point(m, w, torque, r_a_at(P_fw) + r_b)
        if not bool(mp.feasible):
            return None
        return _dual_plan(sc, m, w, float(mp.i_d), i_q, P_req, r_b, r_a_at, V_bat)

    plan = plan_at(P_req)
    if plan is not None and plan["status"] != "split_limit":
        return plan
    P_hi = max(float(sc.fuel_cell.P_rated), P_req)
    top = plan_at(P_hi)
    if top is not None and top["status"] != "split_limit":
        P_lo = P_req
        for _ in range(12):  # (P_rated - P_req) / 4096: ~20 W
            P_mid = 0.5 * (P_lo + P_hi)
            p_mid = plan_at(P_mid)
            if p_mid is not None and p_mid["status"] != "split_limit":
                P_hi, top = P_mid, p_mid
            else:
                P_lo = P_mid
        return top
    if plan is not None or top is not None:
        return plan if plan is not None else top
    # reachable, if at all, only at the open-circuit voltage: no FC power can pass
    p0 = plan_at(0.0)
    note = ("torque beyond the voltage limit at this speed" if p0 is None else
            "torque reachable only at the stack's open-circuit voltage, where no FC power can pass")
    return {"status": "voltage_limit", "i_d_ref": p0["i_d_ref"] if p0 else 0.0, "i_q_ref": i_q,
            "p_fc_ref": P_req, "note": note}


def _dual_plan(sc, m, w, i_d, i_q, P_req, r_b, r_a_at, V_bat):
    """The dual drive's split at one field-weakening current (plan_point)."""
    from ._drivetrain import chord_bounds, chord_point, motor_voltage

    fail = {"i_d_ref": i_d, "i_q_ref": i_q, "p_fc_ref": P_req}
    v_d, v_q = motor_voltage(m, w, i_d, i_q)
    I = math.hypot(i_d, i_q)
    V_fc0 = float(_fc_vi(sc, 0.0)[0])
    if I < 1e-9:
        # no current: no power can pass whatever the split; the controller puts both
        # vectors along v with equal modulation (its zero-current split)
        r_a0 = r_a_at(0.0)
        v = math.hypot(v_d, v_q)
        status, note = ("fc_limited", "no current: no FC power") if P_req > 0.0 else ("ok", "")
        return {"status": status, "i_d_ref": i_d, "i_q_ref": i_q, "p_fc_ref": 0.0, "V_fc_planned": V_fc0,
                "m_fc_planned": v * r_a0 / (r_a0 + r_b) / (0.5 * V_fc0),
                "m_bat_planned": v * r_b / (r_a0 + r_b) / (0.5 * V_bat), "note": note}
    # The simulated controller's split (DualInverterControl, the analytic tier's chord
    # rule): in the frame of the current, v_fc = (c, s) with P_fc = 3/2 c I; c within the
    # extent [c_lo, c_hi] of the lens A ∩ B (A: |v_fc| <= r_a(V_fc(P_fc)), B: the battery
    # inverter's |v - v_fc| <= r_b) and c >= 0 (the stack cannot absorb); s the point of
    # the chord closest to 0 (in phase with the current where the battery allows it).
    v_i = (v_d * i_d + v_q * i_q) / I
    v_j = (-v_d * i_q + v_q * i_d) / I

    def bounds(c):  # lens extent with the FC inverter's range at the power of c
        lo, hi = chord_bounds(v_i, v_j, r_a_at(1.5 * c * I), r_b)
        return float(lo), float(hi)

    lo0, hi0 = bounds(0.0)
    c_min = max(0.0, lo0)
    for _ in range(30):  # smallest c >= 0 inside its own lens (r_a shrinks as c grows)
        c_new = max(0.0, bounds(c_min)[0])
        if abs(c_new - c_min) <= 1e-12 * max(1.0, c_min):
            break
        c_min = c_new
    lo_min, hi_min = bounds(c_min)
    if not (hi0 >= c_min and lo_min <= c_min * (1.0 + 1e-9) + 1e-12 and hi_min >= c_min * (1.0 - 1e-12)):
        return {"status": "split_limit", **fail,
                "note": "no FC power >= 0 keeps both inverters linear (braking at high speed: only an "
                        "FC-absorbing split would)"}
    c_lo, c_hi = c_min, max(c_min, hi0)  # largest c with c <= c_hi(c): c_hi decreases with c
    for _ in range(60):
        mid = 0.5 * (c_lo + c_hi)
        c_lo, c_hi = (mid, c_hi) if mid <= bounds(mid)[1] else (c_lo, mid)
    c_star = c_lo
    c_req = 2.0 * P_req / (3.0 * I)
    c = min(max(c_req, c_min), c_star)
    P_ref = P_req if c == c_req else 1.5 * c * I
    if c < c_req * (1.0 - 1e-9):
        status, note = "fc_limited", f"FC power curtailed to {P_ref:.0f} W (the lens of linear splits)"
    elif c > c_req * (1.0 + 1e-9) + 1e-12:
        status, note = "fc_forced", f"FC power raised to {P_ref:.0f} W (battery inverter limit)"
    else:
        status, note = "ok", ""
    V_fc = float(_fc_vi(sc, P_ref)[0])
    s_fc = float(chord_point(v_i, v_j, r_a_at(P_ref), r_b, c))
    m_bat = math.hypot(v_i - c, v_j - s_fc) / (0.5 * V_bat)
    return {"status": status, "i_d_ref": i_d, "i_q_ref": i_q, "p_fc_ref": P_ref, "V_fc_planned": V_fc,
            "m_fc_planned": math.hypot(c, s_fc) / (0.5 * V_fc), "m_bat_planned": m_bat,
            "fc_angle_planned_rad": math.atan2(s_fc, c), "note": note}


def analytic_node_losses(sc: Scenario, system: str, speed_rpm, torque, p_fc, readings=None) -> dict:
    """Analytic losses (eqs. 6–14, the cycle tier's functions and readings) at grid nodes.

    Returns ``{component: array [W]}`` (component totals) — the analytic counterpart of
    the map, used for the grid check and the residual method.
    """
    from ._drivetrain import component_totals, conventional_losses_at, conventional_op, dual_losses, dual_split

    rd = sc.readings if readings is None else readings
    w = _omega_m(speed_rpm)
    T = np.asarray(torque, dtype=float)
    P = np.asarray(p_fc, dtype=float)
    cv = sc.converters
    if system == "conventional":
        V_bat = np.full(np.broadcast(w, T, P).shape, sc.battery.conventional.V_oc)
        op = conventional_op(sc.motor, w, T, V_bat, cv.m_max)
        V_fc, I_fc = _fc_vi(sc, P)
        losses = conventional_losses_at(sc.device("conventional_inverter"), sc.device("boost"), op, V_bat,
                                        cv.f_sw_conventional, I_fc, V_fc, cv.f_sw_boost, cv.L_boost, cv.R_boost,
                                        sc.motor.R_s, rd)
    else:
        V_bat = np.full(np.broadcast(w, T, P).shape, sc.battery.dual.V_oc)
        V_fc, _ = _fc_vi(sc, P)
        L_fc = np.zeros(V_bat.shape)
        for _ in range(4):  # as the cycle tier: the FC inverter passes P minus its own loss
            split = dual_split(sc.motor, w, T, np.maximum(P - L_fc, 0.0), V_fc, V_bat, cv.m_max,
                               "curtail")
            losses = dual_losses(sc.device("dual_inverter"), split, V_fc, V_bat, cv.f_sw_dual, sc.motor.R_s, rd)
            L_fc = component_totals(losses)["inverter_fc"]
            V_fc, _ = _fc_vi(sc, split.P_fc_ac + L_fc)
    tot = component_totals(losses)
    return {k: np.asarray(v, dtype=float) for k, v in tot.items()}


# ---------------------------------------------------------------- one point (worker side)
_SCENARIO_CACHE: dict = {}


def _scenario_from_doc(doc, h):
    sc = _SCENARIO_CACHE.get(h)
    if sc is None:
        sc = scenario_from_dict(doc, where="loss map scenario", check_operating_point=False)
        _SCENARIO_CACHE.clear()
        _SCENARIO_CACHE[h] = sc
    return sc


def _mean(t, x):
    return float(np.trapezoid(x, t) / (t[-1] - t[0]))


def _measure(sc: Scenario, task: dict) -> dict:
    from .._simulate import simulate
    from ..control import FOC, BoostCurrentControl, DualInverterControl
    from ..losses import extract_losses
    from ..machines import dq_transform, pmsm_torque
    from ._systems import build_conventional, build_dual_inverter

    st, plan, system = task["settings"], task["plan"], task["system"]
    n, T = float(task["speed_rpm"]), float(task["torque"])
    p_ref = float(plan["p_fc_ref"])
    fc = sc.fuel_cell
    pwl = fc.pwl(sc.switching_model.fc_pwl_segments)
    i_fc = float(fc.I_for_power(p_ref)) if p_ref > 0.0 else 0.0
    # The stack's Thevenin update (FuelCellThevenin) is a sampled loop, stable only where the
    # PWL slope of the operating segment is at most twice the fixed series resistance; the
    # builders take that resistance from the segment at P_fc, so a point at or just below a
    # breakpoint (3.5 kW is one) limit-cycles and lifts the stack voltage.  Build with the
    # segment of a 10 % lower current (larger resistance: stable) and set the references.
    p_build = float(fc.P_fc(0.9 * i_fc)) if i_fc > 0.0 else 0.0
    op = dataclasses.replace(sc.operating_point, speed_rpm=n, torque=T, P_fc=max(p_build, 1.0))
    sc_pt = dataclasses.replace(sc, operating_point=op)
    ds = (build_conventional if system == "conventional" else build_dual_inverter)(sc_pt, p_fc=p_build)
    def controls_for(i_ref):
        out = []
        for c in ds.controls:
            if isinstance(c, FOC):
                c = dataclasses.replace(c, i_d_ref=float(plan["i_d_ref"]))
            elif isinstance(c, DualInverterControl):
                c = dataclasses.replace(c, i_d_ref=float(plan["i_d_ref"]), P_fc_ref=p_ref)
            elif isinstance(c, BoostCurrentControl):
                c = dataclasses.replace(c, i_ref=i_ref)
            out.append(c)
        return out

    dt = float(st["dt"])
    f_e = ds.machine.omega_e / (2.0 * math.pi)
    T6 = 1.0 / (6.0 * f_e)
    n6 = max(1, math.ceil(float(st["t_window"]) / T6 - 1e-9))
    k_win = max(2, int(round(n6 * T6 / dt)))
    k_settle = int(math.ceil(float(st["t_settle"]) / dt - 1e-9))
    t_end = (k_settle + k_win) * dt
    v_fc = "V(fc)" if system == "conventional" else "V(pf)"
    mname = ds.machine.name
    probes = [f"I({mname}.L{x})" for x in "abc"] + ["I(Dfc)", v_fc] + (["I(Lb)"] if system == "conventional" else [])
    # start at the planned steady state (phase currents, stack voltage on its PWL curve, boost
    # current): from rest, a dual drive above ~3000 rpm cannot hold its current while the FC
    # vector has no direction, and the stack's RC settles slowly at light load
    start = {f"I({mname}.L{x})": v for x, v in zip("abc", ds.machine.steady_phase_currents(
        float(plan["i_d_ref"]), float(plan["i_q_ref"]), 0.0))}
    start.update({"V(Cfc)": float(pwl.V(i_fc)), "I(Lb)": i_fc})
    x0 = [start.get(name, 0.0) for name in ds.circuit.compile().state_names()]
    tol_P = max(float(st["p_fc_tol_rel"]) * p_ref, float(st["p_fc_tol_abs"]))
    i_ref, hist = i_fc, []
    for attempt in range(4):
        r = simulate(ds.circuit, t_end=t_end, dt=dt, controls=controls_for(i_ref), probes=probes, x0=x0)
        t = r.t
        k1 = len(t) - 1
        k0 = int(np.searchsorted(t, t[k1] - k_win * dt - 0.5 * dt))
        sel = slice(k0, k1 + 1)
        tw = t[sel]
        p_fc = _mean(tw, np.asarray(r[v_fc][sel]) * np.asarray(r["I(Dfc)"][sel]))
        # the boost regulates its DCM average through a model of the ripple (its L and v_out); what
        # that model misses at light load (3.5 kW is deep DCM) is trimmed as an outer power loop would
        if system != "conventional" or abs(p_fc - p_ref) <= 0.2 * tol_P or p_fc <= 0.0 or attempt == 3:
            break
        hist.append((i_ref, p_fc))
        if len(hist) >= 2 and hist[-1][1] != hist[-2][1]:  # secant on P(i_ref)
            (i0, p0), (i1, p1) = hist[-2], hist[-1]
            i_ref = max(i1 + (p_ref - p1) * (i1 - i0) / (p1 - p0), 0.2 * i1)
        else:
            i_ref *= p_ref / p_fc
    devices = {p: sc.device(_DEVICE_ROLE[p]) for p in _CONVERTERS[system]}
    ext = extract_losses(r, devices, t[k0], t[k1])
    losses = {}
    for prefix, comp in _CONVERTERS[system].items():
        losses[comp] = {k: float(v) for k, v in ext["converters"][prefix].items()}
    ia, ib, ic = (np.asarray(r[f"I({mname}.L{x})"][sel], dtype=float) for x in "abc")
    losses["motor"] = {"copper": sc.motor.R_s * _mean(tw, ia**2 + ib**2 + ic**2)}
    if system == "conventional":
        losses["boost"]["L_cu"] = sc.converters.R_boost * _mean(tw, np.asarray(r["I(Lb)"][sel]) ** 2)
    i_d, i_q = dq_transform(ds.machine.theta(tw), ia, ib, ic)
    torque = _mean(tw, pmsm_torque(sc.motor, i_d, i_q))
    status, notes = plan["status"], [plan["note"]] if plan.get("note") else []
    tol_T = max(float(st["torque_tol_rel"]) * abs(T), float(st["torque_tol_abs"]))
    if abs(torque - T) > tol_T:
        status = "not_reached"
        notes.append(f"mean torque {torque:.2f} N m, reference {T:.2f} N m (tolerance {tol_T:.2f})")
    if abs(p_fc - p_ref) > tol_P:
        if system == "conventional":
            status = "not_reached"
        notes.append(f"FC power {p_fc:.0f} W, reference {p_ref:.0f} W")
    comp_tot = {k: float(sum(v.values())) for k, v in losses.items()}
    return {
        "status": status, "usable": status in USABLE, "notes": notes, "losses": losses, "components_W": comp_tot,
        "total_W": float(sum(comp_tot.values())),
        "measured": {"torque_Nm": torque, "i_d_A": _mean(tw, i_d), "i_q_A": _mean(tw, i_q), "p_fc_W": p_fc,
                     "p_fc_ref_W": p_ref, "boost_i_ref_A": i_ref if system == "conventional" else None,
                     "runs": attempt + 1},
        "window_s": [float(t[k0]), float(t[k1])], "sixths_of_period": n6, "t_end_s": t_end,
        "sim": {"steps": int(r.stats.get("steps", 0)), "events": int(r.stats.get("events", 0)),
                "configurations": int(r.stats.get("configurations", 0)),
                "wall_s": float(r.stats.get("wall_time_s", 0.0)),
                "energy_residual": float(r.energy.get("relative_residual", float("nan")))},
    }


def simulate_point(task: dict) -> dict:
    """Simulate one point (a pure function of its picklable `task`; run on a dask worker).

    `task`: ``{"key", "system", "speed_rpm", "torque", "p_fc", "plan", "settings",
    "scenario_doc", "scenario_hash"}`` as built by :func:`run_loss_map`.  Returns the
    point's record (JSON-able).  A simulation error is returned as status ``failed``.
    """
    t0 = time.perf_counter()
    rec = {k: task[k] for k in ("key", "system", "speed_rpm", "torque", "p_fc", "plan", "settings")}
    rec["map_version"] = MAP_VERSION
    try:
        sc = _scenario_from_doc(task["scenario_doc"], task["scenario_hash"])
        rec.update(_measure(sc, task))
    except Exception as exc:  # noqa: BLE001 - a failed point is data, not a crash of the sweep
        rec.update(status="failed", usable=False, notes=[f"{type(exc).__name__}: {' '.join(str(exc).split())}"],
                   losses=None, components_W=None, total_W=None)
    rec["wall_s"] = time.perf_counter() - t0
    rec["worker_pid"] = os.getpid()
    rec["computed_at"] = time.time()
    return rec


# ---------------------------------------------------------------- cache
def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=_json_default).encode()).hexdigest()


def _write_atomic(path: Path, rec: dict) -> None:
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(rec, f, indent=1, default=_json_default)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _read_record(path: Path, key: str):
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != key or rec.get("map_version") != MAP_VERSION:
        return None
    return rec


def _remove_stale_tmp(cache_dir: Path) -> None:
    for p in cache_dir.glob("*.json.tmp-*"):
        try:
            pid = int(p.name.rsplit("-", 1)[1])
        except ValueError:
            continue
        try:
            os.kill(pid, 0)
            alive = pid != os.getpid()
        except (ProcessLookupError, PermissionError, OSError):
            alive = False
        if not alive:
            try:
                p.unlink()
            except OSError:
                pass


def _fmt_num(x):
    return f"{x:g}".replace("+", "")


def _point_path(cache_dir: Path, system, n, T, P, key):
    return cache_dir / f"{system}-n{_fmt_num(n)}-T{_fmt_num(T)}-P{_fmt_num(P)}-{key[:16]}.json"


# ---------------------------------------------------------------- the map
@dataclass(eq=False)
class LossMap:
    """Simulated drivetrain losses on a regular grid (module docstring).

    Attributes
    ----------
    grid : LossMapGrid
    systems : tuple of str
    total : dict
        ``{system: ndarray (n_speed, n_torque, n_p_fc)}`` total drivetrain loss [W]
        (eq. 10/11 components), NaN where the point is not usable.
    components : dict
        ``{system: {component: ndarray}}`` [W].
    status : dict
        ``{system: ndarray of str}`` (:data:`STATUSES`).
    analytic : dict
        ``{system: {component or "total": ndarray}}`` analytic losses at the nodes [W].
    records : list
        The per-point records (as cached).
    info : dict
        ``computed``, ``cached``, ``not_simulated``, ``wall_s``, ``cache_dir``, ``scheduler``.
    """

    grid: LossMapGrid
    systems: tuple
    total: dict
    components: dict
    status: dict
    analytic: dict = field(default_factory=dict)
    records: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, grid, total: dict, usable: dict | None = None, components: dict | None = None,
                    analytic: dict | None = None) -> "LossMap":
        """A map from arrays (synthetic maps, tests): ``total[system]`` of the grid's shape."""
        g = LossMapGrid.from_any(grid)
        tot, stat, comps = {}, {}, {}
        for s, v in total.items():
            a = np.array(v, dtype=float)
            if a.shape != g.shape:
                raise ParameterError(f"LossMap.from_arrays: total[{s!r}] has shape {a.shape}, grid {g.shape}")
            u = np.ones(g.shape, bool) if usable is None or s not in usable else np.asarray(usable[s], bool)
            tot[s] = np.where(u, a, np.nan)
            stat[s] = np.where(u, "ok", "voltage_limit").astype(object)
            comps[s] = {k: np.where(u, np.asarray(x, float), np.nan) for k, x in (components or {}).get(s, {}).items()}
        return cls(grid=g, systems=tuple(total), total=tot, components=comps, status=stat, analytic=analytic or {})

    def usable(self, system) -> np.ndarray:
        """Boolean array of the grid's shape: usable points of `system`."""
        return np.isfinite(self._sys(system, self.total))

    def _sys(self, system, table):
        if system not in table:
            raise ParameterError(f"LossMap: system must be one of {sorted(table)}, got {system!r}")
        return table[system]

    def lookup(self, speed, torque, p_fc, system, source="simulated") -> dict:
        """Interpolate every component of `system` (module docstring: the rule).

        Parameters
        ----------
        speed, torque, p_fc : array_like
            Motor speed [rpm], torque [N m], FC stack power [W] (broadcast together).
        system : str
        source : {"simulated", "analytic"}
            The simulated map or the analytic node values (with the simulated map's
            usable mask, so both cover the same steps).

        Returns
        -------
        dict
            ``total`` and ``components`` (``{component: array}``) [W], NaN where not
            usable; ``usable`` and ``clamped`` boolean arrays.
        """
        if source not in ("simulated", "analytic"):
            raise ParameterError(f"LossMap.lookup: source must be 'simulated' or 'analytic', got {source!r}")
        x = [np.asarray(v, dtype=float) for v in (speed, torque, p_fc)]
        for name, v in zip(("speed", "torque", "p_fc"), x):
            if not np.all(np.isfinite(v)):
                raise ParameterError(f"LossMap.interpolate: {name} must be finite")
        x = np.broadcast_arrays(*x)
        shape = x[0].shape
        x = [v.reshape(-1) for v in x]
        ok_nodes = self.usable(system)
        if source == "simulated":
            tables = {"total": self.total[system], **self.components.get(system, {})}
        else:
            if system not in self.analytic:
                raise ParameterError(f"LossMap.lookup: no analytic node values for {system!r}")
            tables = dict(self.analytic[system])
        idx, wts, clamped = [], [], np.zeros(x[0].shape, bool)
        for axis, v in zip((self.grid.speed_rpm, self.grid.torque, self.grid.p_fc), x):
            a = np.asarray(axis)
            vc = np.clip(v, a[0], a[-1])
            clamped |= (v < a[0]) | (v > a[-1])
            if len(a) == 1:
                idx.append(np.zeros(v.shape, int))
                wts.append(np.zeros(v.shape))
                continue
            i0 = np.clip(np.searchsorted(a, vc, side="right") - 1, 0, len(a) - 2)
            idx.append(i0)
            wts.append((vc - a[i0]) / (a[i0 + 1] - a[i0]))
        out = {k: np.zeros(x[0].shape) for k in tables}
        bad = np.zeros(x[0].shape, bool)
        shp = self.grid.shape
        for ds in (0, 1):
            for dtq in (0, 1):
                for dp in (0, 1):
                    w = np.ones(x[0].shape)
                    ii = []
                    for d, i0, wt, nax in zip((ds, dtq, dp), idx, wts, shp):
                        w = w * (wt if d else 1.0 - wt)
                        ii.append(np.minimum(i0 + d, nax - 1))
                    if not np.any(w > 0.0):
                        continue
                    ii = tuple(ii)
                    nz = w > 0.0
                    bad |= nz & ~ok_nodes[ii]
                    for k, tab in tables.items():
                        out[k] += np.where(nz, w * np.nan_to_num(tab[ii]), 0.0)
        for k in out:
            out[k] = np.where(bad, np.nan, out[k]).reshape(shape)
        total = out.pop("total")
        return {"total": total, "components": out, "usable": (~bad).reshape(shape), "clamped": clamped.reshape(shape)}

    def interpolate(self, speed, torque, p_fc, system=None, component="total"):
        """Interpolated loss power [W] at (speed [rpm], torque [N m], FC power [W]).

        Trilinear; coordinates clamped to the grid; NaN where a corner with non-zero
        weight is not usable (module docstring).  With `system` None: ``{system:
        array}`` for every system of the map.
        """
        if system is None:
            return {s: self.interpolate(speed, torque, p_fc, s, component) for s in self.systems}
        r = self.lookup(speed, torque, p_fc, system)
        if component == "total":
            return r["total"]
        if component not in r["components"]:
            raise ParameterError(f"LossMap.interpolate: component must be 'total' or one of "
                                 f"{sorted(r['components'])}, got {component!r}")
        return r["components"][component]

    def summary(self) -> dict:
        """JSON-able digest: grid, status counts, per-point table, run info."""
        counts = {s: {k: int(np.sum(self.status[s] == k)) for k in STATUSES} for s in self.systems}
        pts = []
        for rec in self.records:
            m = rec.get("measured") or {}
            pts.append({"system": rec["system"], "speed_rpm": rec["speed_rpm"], "torque_Nm": rec["torque"],
                        "p_fc_W": rec["p_fc"], "status": rec["status"], "total_W": rec.get("total_W"),
                        "analytic_total_W": rec.get("analytic_total_W"), "components_W": rec.get("components_W"),
                        "p_fc_delivered_W": m.get("p_fc_W"), "torque_measured_Nm": m.get("torque_Nm"),
                        "i_d_ref_A": rec["plan"].get("i_d_ref"), "notes": rec.get("notes", [])})
        return {"grid": self.grid.to_dict(), "systems": list(self.systems), "status_counts": counts,
                "points": pts, "info": self.info}


def _assemble(grid, systems, records_by_node, analytic, info):
    total, comps, status, recs = {}, {}, {}, []
    for s in systems:
        total[s] = np.full(grid.shape, np.nan)
        status[s] = np.full(grid.shape, "failed", dtype=object)
        comps[s] = {c: np.full(grid.shape, np.nan) for c in COMPONENTS[s]}
        for (i, j, k, *_rest) in grid.nodes():
            rec = records_by_node[(s, i, j, k)]
            rec["analytic_total_W"] = float(analytic[s]["total"][i, j, k])
            status[s][i, j, k] = rec["status"]
            if rec.get("usable"):
                total[s][i, j, k] = rec["total_W"]
                for c in COMPONENTS[s]:
                    comps[s][c][i, j, k] = rec["components_W"][c]
            recs.append(rec)
    return LossMap(grid=grid, systems=tuple(systems), total=total, components=comps, status=status,
                   analytic=analytic, records=recs, info=info)


# ---------------------------------------------------------------- the sweep
def _scenario_doc_and_hash(sc):
    doc = sc.to_dict()
    sim_part = {k: v for k, v in doc.items() if k not in _NOT_SIMULATED}
    return doc, _hash(sim_part)


def check_scheduler(scheduler, where):
    """Raise ParameterError (naming `where`) unless `scheduler` is None, "synchronous", an
    address ``tcp://host:port`` or ``host:port`` (as distributed reads it: tcp; port
    1-65535) or a ``distributed.Client``.

    An address of another scheme, or TLS with its security, goes through a Client the
    caller makes; a malformed one would otherwise reach ``Client()`` (a traceback, and a
    second call in the process could hang).
    """
    if scheduler is None or scheduler == "synchronous":
        return
    if isinstance(scheduler, str):
        from distributed.comm.addressing import parse_address, parse_host_port

        try:
            proto, loc = parse_address(scheduler, strict=False)  # (no scheme: tcp)
            if proto != "tcp":
                raise ValueError(f"scheme {proto!r}: give a distributed.Client for it")
            host, port = parse_host_port(loc)
            if not host or not 0 < int(port) < 65536:
                raise ValueError(f"port {port} outside 1-65535" if host else "no host")
        except (ValueError, TypeError) as exc:
            raise ParameterError(f"{where}: scheduler {scheduler!r} is not an address such as "
                                 f"'tcp://host:8786' ({exc})") from None
        return
    from distributed import Client

    if not isinstance(scheduler, Client):
        raise ParameterError(f"{where}: scheduler must be None, 'synchronous', an address such as "
                             f"'tcp://host:8786' or a distributed.Client, got {scheduler!r}")


def _open_client(scheduler):
    """(client, close) for `scheduler`: None → LocalCluster(2 workers × 1 thread, processes)."""
    from distributed import Client, LocalCluster

    if scheduler is None:
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        client = Client(cluster)

        def close():
            client.close()
            cluster.close()

        return client, close
    if isinstance(scheduler, Client):
        return scheduler, lambda: None
    if isinstance(scheduler, str):
        client = Client(scheduler)
        return client, client.close
    raise ParameterError(f"run_loss_map: scheduler must be None, 'synchronous', an address such as "
                         f"'tcp://host:8786' or a distributed.Client, got {scheduler!r}")


def run_loss_map(scenario: Scenario | None, grid=None, cache_dir="loss_map_cache", scheduler=None,
                 progress=True, *, settings=None, systems=SYSTEMS) -> LossMap:
    """Simulate both drivetrains over `grid` and return the :class:`LossMap` (module docstring).

    Parameters
    ----------
    scenario : Scenario or None
        Default: the bundled paper scenario.
    grid : LossMapGrid or dict, optional
        ``{"speed_rpm": [...], "torque": [...], "p_fc": [...]}`` [rpm, N m, W], each
        strictly increasing; default :data:`DEFAULT_GRID`.
    cache_dir : path-like
        One JSON file per point (created); an interrupted sweep resumes from it.
    scheduler : None, str or distributed.Client
        None: a ``LocalCluster(n_workers=2, threads_per_worker=1, processes=True)``
        for this call; ``"tcp://host:port"`` (or ``"host:port"``): an existing dask scheduler (its workers
        need pwlsim installed; the client writes the cache); a ``Client``; or
        ``"synchronous"``: in this process, one point after the other (debugging).
    progress : bool
        tqdm progress bar over the points to compute.
    settings : LossMapSettings or dict, optional
        Settle and window lengths, step, margins, tolerances.
    systems : sequence of str
        Subset of ``("dual_inverter", "conventional")``.

    Returns
    -------
    LossMap
        ``info["computed"]`` counts the points simulated by this call,
        ``info["cached"]`` those read from `cache_dir`.

    Raises
    ------
    ParameterError
        Bad grid, settings, systems or scheduler (naming the parameter).
    """
    t_start = time.perf_counter()
    sc = load_scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise ParameterError(f"run_loss_map: scenario must be a Scenario, got {type(sc).__name__}")
    g = LossMapGrid.from_any(grid, p_fc_max=sc.fuel_cell.P_rated)
    st = LossMapSettings.from_any(settings)
    systems = tuple(systems)
    if not systems or any(s not in SYSTEMS for s in systems) or len(set(systems)) != len(systems):
        raise ParameterError(f"run_loss_map: systems must be distinct names from {list(SYSTEMS)}, got {systems!r}")
    if cache_dir is None:
        raise ParameterError("run_loss_map: cache_dir is required")
    check_scheduler(scheduler, "run_loss_map")
    cdir = Path(cache_dir)
    cdir.mkdir(parents=True, exist_ok=True)
    _remove_stale_tmp(cdir)
    doc, sc_hash = _scenario_doc_and_hash(sc)
    st_dict = dataclasses.asdict(st)

    nodes = g.nodes()
    S, Tq, P = (np.array([nd[q] for nd in nodes]) for q in (3, 4, 5))
    analytic = {}
    for s in systems:
        a = analytic_node_losses(sc, s, S, Tq, P)
        analytic[s] = {k: v.reshape(g.shape) for k, v in a.items()}

    records, todo, n_cached, n_plan_only = {}, [], 0, 0
    for s in systems:
        for (i, j, k, n, T, p) in nodes:
            key = _hash({"v": MAP_VERSION, "scenario": sc_hash, "system": s, "speed_rpm": n, "torque": T,
                         "p_fc": p, "settings": st_dict})
            path = _point_path(cdir, s, n, T, p, key)
            rec = _read_record(path, key)
            if rec is not None:
                records[(s, i, j, k)] = rec
                n_cached += 1
                continue
            plan = plan_point(sc, s, n, T, p, st.v_margin)
            base = {"key": key, "system": s, "speed_rpm": n, "torque": T, "p_fc": p, "plan": plan,
                    "settings": st_dict}
            if plan["status"] in ("voltage_limit", "split_limit"):  # flagged, not simulated
                rec = {**base, "map_version": MAP_VERSION, "status": plan["status"], "usable": False,
                       "notes": [plan["note"]], "losses": None, "components_W": None, "total_W": None,
                       "wall_s": 0.0, "computed_at": time.time()}
                _write_atomic(path, rec)
                records[(s, i, j, k)] = rec
                n_plan_only += 1
                continue
            todo.append(((s, i, j, k), path, {**base, "scenario_doc": doc, "scenario_hash": sc_hash}))

    bar = None
    if progress and todo:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), desc="loss map", unit="pt")
    sched_label = "none (all cached)" if not todo else (
        "synchronous" if scheduler == "synchronous" else
        "LocalCluster(2x1, processes)" if scheduler is None else str(scheduler))
    try:
        if todo and scheduler == "synchronous":
            for nk, path, task in todo:
                rec = simulate_point(task)
                _write_atomic(path, rec)
                records[nk] = rec
                if bar is not None:
                    bar.update(1)
        elif todo:
            from distributed import as_completed

            client, close = _open_client(scheduler)
            try:
                futs = {}
                for nk, path, task in todo:
                    f = client.submit(simulate_point, task, key=f"pwlsim-lossmap-{task['key']}", pure=False)
                    futs[f] = (nk, path)
                for f in as_completed(list(futs)):
                    nk, path = futs[f]
                    rec = f.result()
                    _write_atomic(path, rec)
                    records[nk] = rec
                    if bar is not None:
                        bar.update(1)
            finally:
                close()
    finally:
        if bar is not None:
            bar.close()
    info = {"computed": len(todo), "cached": n_cached, "not_simulated": n_plan_only,
            "wall_s": time.perf_counter() - t_start, "cache_dir": str(cdir), "scheduler": sched_label,
            "settings": st_dict, "map_version": MAP_VERSION, "scenario_hash": sc_hash}
    return _assemble(g, systems, records, analytic, info)


# ---------------------------------------------------------------- the cycle tier
def cycle_losses_from_map(lm: LossMap, r, system: str) -> dict:
    """Per-step losses of `system` over the cycle result `r` with the map (module docstring).

    Returns arrays ``P_loss``, ``P_cu`` (map where usable, else analytic), the grid
    check ``P_loss_grid``/``P_cu_grid`` (analytic node values interpolated), the
    residual method ``P_loss_resid``/``P_cu_resid``, masks ``from_map``,
    ``below_grid``, ``map_unusable``, ``clamped`` and ``components`` (map where usable).
    """
    S = r[system]
    rpm, T, P = np.asarray(r.rpm, float), np.asarray(r.T, float), np.asarray(S.P_fc, float)
    sim = lm.lookup(rpm, T, P, system)
    ana = lm.lookup(rpm, T, P, system, source="analytic")
    below = rpm < lm.grid.speed_rpm[0]
    use = sim["usable"] & ~below
    a_tot, a_cu = np.asarray(S.P_loss, float), np.asarray(S.P_cu, float)
    cu_s, cu_a = sim["components"]["motor"], ana["components"]["motor"]
    comps = {}
    for c in COMPONENTS[system]:
        a_c = sum(np.asarray(v, float) for v in S.losses[c].values())
        comps[c] = np.where(use, sim["components"][c], a_c)
    return {
        "P_loss": np.where(use, sim["total"], a_tot), "P_cu": np.where(use, cu_s, a_cu),
        "P_loss_grid": np.where(use, ana["total"], a_tot), "P_cu_grid": np.where(use, cu_a, a_cu),
        "P_loss_resid": np.where(use, a_tot + sim["total"] - ana["total"], a_tot),
        "P_cu_resid": np.where(use, a_cu + cu_s - cu_a, a_cu),
        "from_map": use, "below_grid": below, "map_unusable": ~sim["usable"] & ~below,
        "clamped": sim["clamped"] & use, "components": comps,
    }


def _eta(r, P_loss, P_cu):
    from ._cycle import eq19_efficiency

    rd = r.readings
    return 100.0 * eq19_efficiency(r.P_ac, r.P_ac + P_loss, P_loss, P_cu, r.weights, rd.copper_in_eq19,
                                   rd.braking_output)["eta"]


def run_table4_loss_map(out_dir, scenario: Scenario | None = None, *, loss_map: LossMap | None = None, grid=None,
                        cache_dir=None, scheduler=None, progress=True, settings=None) -> dict:
    """Table 4, tier (b) beside tier (a): writes ``table4.json`` and ``table4.md`` into `out_dir`.

    Parameters
    ----------
    out_dir : path-like
    scenario : Scenario, optional
    loss_map : LossMap, optional
        A map already computed; otherwise :func:`run_loss_map` with `grid`,
        `cache_dir` (default ``out_dir/loss_map_cache``), `scheduler`, `progress`,
        `settings`.

    Returns
    -------
    dict
        The content of ``table4.json``: ``tier`` = ``"loss_map"``,
        ``highway``/``urban`` → tier (b) efficiencies [%], ``analytic`` (tier a),
        ``difference_b_minus_a_pp``, ``grid_check``, ``residual_method``,
        ``coverage``, ``loss_energy_Wh``, ``map``, ``paper``.
    """
    from ._cycle import run_cycle
    from ._table4 import CYCLES, PAPER_TABLE4

    sc = load_scenario() if scenario is None else scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if loss_map is None:
        loss_map = run_loss_map(sc, grid, out / "loss_map_cache" if cache_dir is None else cache_dir,
                                scheduler=scheduler, progress=progress, settings=settings)
    elif not isinstance(loss_map, LossMap):
        raise ParameterError(f"run_table4: loss_map must be a LossMap, got {type(loss_map).__name__}")
    systems = [s for s in SYSTEMS if s in loss_map.systems]
    tier_a, tier_b, grid_chk, resid, cov, energy = {}, {}, {}, {}, {}, {}
    for c in CYCLES:
        r = run_cycle(sc, c)
        tier_a[c], tier_b[c], grid_chk[c], resid[c], cov[c], energy[c] = {}, {}, {}, {}, {}, {}
        for s in systems:
            m = cycle_losses_from_map(loss_map, r, s)
            tier_a[c][s] = 100.0 * r.efficiency(s)["eta"]
            tier_b[c][s] = _eta(r, m["P_loss"], m["P_cu"])
            grid_chk[c][s] = _eta(r, m["P_loss_grid"], m["P_cu_grid"])
            resid[c][s] = _eta(r, m["P_loss_resid"], m["P_cu_resid"])
            E_a = r.integral(r[s].P_loss)
            cov[c][s] = {
                "steps": int(len(r.t)), "from_map": int(np.sum(m["from_map"])),
                "below_grid": int(np.sum(m["below_grid"])), "map_unusable": int(np.sum(m["map_unusable"])),
                "clamped": int(np.sum(m["clamped"])),
                "loss_energy_share_from_map": r.integral(r[s].P_loss * m["from_map"]) / E_a if E_a > 0 else 0.0,
                "loss_energy_share_below_grid": r.integral(r[s].P_loss * m["below_grid"]) / E_a if E_a > 0 else 0.0,
                "loss_energy_share_unusable": r.integral(r[s].P_loss * m["map_unusable"]) / E_a if E_a > 0 else 0.0,
            }
            energy[c][s] = {comp: {"analytic": r.integral(sum(r[s].losses[comp].values())) / 3600.0,
                                   "loss_map": r.integral(m["components"][comp]) / 3600.0}
                            for comp in COMPONENTS[s]}
            energy[c][s]["total"] = {"analytic": E_a / 3600.0, "loss_map": r.integral(m["P_loss"]) / 3600.0}
    diff = {c: {s: tier_b[c][s] - tier_a[c][s] for s in systems} for c in CYCLES}
    doc = {
        "tier": "loss_map",
        **{c: tier_b[c] for c in CYCLES},
        "analytic": tier_a, "difference_b_minus_a_pp": diff, "paper": PAPER_TABLE4,
        "improvement_pp": {c: (tier_b[c]["dual_inverter"] - tier_b[c]["conventional"]) if len(systems) == 2 else None
                           for c in CYCLES},
        "analytic_improvement_pp": {c: (tier_a[c]["dual_inverter"] - tier_a[c]["conventional"])
                                    if len(systems) == 2 else None for c in CYCLES},
        "grid_check": {"analytic_through_grid": grid_chk,
                       "grid_error_pp": {c: {s: grid_chk[c][s] - tier_a[c][s] for s in systems} for c in CYCLES}},
        "residual_method": resid, "coverage": cov, "loss_energy_Wh": energy,
        "readings": sc.readings.to_dict(), "fc_limited": sc.supervisor.fc_limited,
        "map": loss_map.summary(), "scenario": sc.to_dict(),
        "rules": {
            "interpolation": "trilinear in (speed rpm, torque N m, FC stack power W); clamped to the grid edges; "
                             "NaN where a corner with non-zero weight is not usable",
            "fallback": "steps below the lowest grid speed (standstill, creeping) and steps whose cell has an "
                        "unusable corner use the analytic loss (eqs. 6-14), counted in 'coverage'",
            "operating_points": "per-step speed, torque and FC power from the analytic tier, not re-iterated",
            "simulated_control": "i_d from the analytic steady state at v_margin of the voltage limit (field "
                                 "weakening above base speed); dual FC power curtailed to what the FC inverter "
                                 "passes (policy 'curtail', no d-axis injection)",
        },
    }
    if sc.supervisor.fc_limited != "curtail":
        doc["rules"]["policy_note"] = (f"the scenario's fc_limited = {sc.supervisor.fc_limited!r}: the analytic "
                                       "operating points include d-axis injection, the simulated map does not")
    write_json_atomic(out / "table4.json", doc, indent=2, default=_json_default)
    write_text_atomic(out / "table4.md", _markdown(doc, sc, systems))
    return doc


_LABEL = {"dual_inverter": "dual inverter", "conventional": "conventional"}


def _markdown(doc, sc, systems) -> str:
    from ._table4 import CYCLES

    L = ["# Table 4 — drive-cycle energy efficiency (eq. 19), loss-map tier (b) beside the analytic tier (a)\n"]
    m = doc["map"]
    g = m["grid"]
    L.append(f"Scenario `{sc.name}`; readings: " + ", ".join(f"`{k}={v}`" for k, v in doc["readings"].items())
             + f"; FC-limit policy `{doc['fc_limited']}`.\n")
    info = m["info"]
    run = (f"simulated in closed loop (settle {1e3 * info['settings']['t_settle']:g} ms, window ≥ "
           f"{1e3 * info['settings']['t_window']:g} ms in sixths of the electrical period, dt "
           f"{1e6 * info['settings']['dt']:g} µs); {info['computed']} points computed, {info['cached']} from the "
           f"cache, {info['not_simulated']} flagged without simulation (voltage/split limit); {info['wall_s']:.0f} s"
           if "settings" in info else "supplied by the caller")
    L.append(f"Loss map: {len(g['speed_rpm'])} speeds {g['speed_rpm']} rpm × {len(g['torque'])} torques "
             f"{g['torque']} N m × {len(g['p_fc'])} FC powers {g['p_fc']} W, {run}.\n")
    L.append("| Drive cycle | System | (a) analytic | (b) loss map | (b) − (a) | paper |")
    L.append("|---|---|---|---|---|---|")
    for c in CYCLES:
        for s in systems:
            L.append(f"| {c} | {_LABEL[s]} | {doc['analytic'][c][s]:.2f} % | {doc[c][s]:.2f} % | "
                     f"{doc['difference_b_minus_a_pp'][c][s]:+.2f} pp | {doc['paper'][c][s]:.2f} % |")
    if len(systems) == 2:
        L.append("")
        L.append("| Drive cycle | dual − conv. (a) | dual − conv. (b) | paper |")
        L.append("|---|---|---|---|")
        for c in CYCLES:
            P = doc["paper"][c]
            L.append(f"| {c} | {doc['analytic_improvement_pp'][c]:+.2f} pp | {doc['improvement_pp'][c]:+.2f} pp | "
                     f"{P['dual_inverter'] - P['conventional']:+.2f} pp |")
    L.append("")
    L.append("## Grid check and residual method\n")
    L.append("*Analytic through the grid*: the analytic losses at the grid nodes interpolated exactly as the map "
             "(same steps, same fallbacks) — its difference from (a) is the interpolation error of this grid alone. "
             "*Residual method*: analytic loss + interpolated (simulated − analytic) node difference, which removes "
             "most of that error.\n")
    L.append("| Drive cycle | System | (a) | analytic through grid | grid error | (b) | (b) residual method |")
    L.append("|---|---|---|---|---|---|---|")
    gc = doc["grid_check"]
    for c in CYCLES:
        for s in systems:
            L.append(f"| {c} | {_LABEL[s]} | {doc['analytic'][c][s]:.2f} % | "
                     f"{gc['analytic_through_grid'][c][s]:.2f} % | {gc['grid_error_pp'][c][s]:+.2f} pp | "
                     f"{doc[c][s]:.2f} % | {doc['residual_method'][c][s]:.2f} % |")
    L.append("")
    L.append("## Coverage (steps; share of the analytic loss energy)\n")
    L.append("| Drive cycle | System | from the map | below the grid → analytic | unusable cell → analytic | "
             "clamped |")
    L.append("|---|---|---|---|---|---|")
    for c in CYCLES:
        for s in systems:
            v = doc["coverage"][c][s]
            L.append(f"| {c} | {_LABEL[s]} | {v['from_map']}/{v['steps']} "
                     f"({100 * v['loss_energy_share_from_map']:.1f} %) | {v['below_grid']} "
                     f"({100 * v['loss_energy_share_below_grid']:.1f} %) | {v['map_unusable']} "
                     f"({100 * v['loss_energy_share_unusable']:.1f} %) | {v['clamped']} |")
    L.append("")
    L.append("## Loss energy per component [Wh], (a) → (b)\n")
    for c in CYCLES:
        for s in systems:
            e = doc["loss_energy_Wh"][c][s]
            L.append(f"- {c}, {_LABEL[s]}: " + ", ".join(f"{k} {v['analytic']:.1f} → {v['loss_map']:.1f}"
                                                         for k, v in e.items()))
    L.append("")
    L.append("## Map points\n")
    L.append("| System | speed [rpm] | torque [N m] | P_fc [W] | status | P_fc delivered [W] | torque [N m] | "
             "loss simulated [W] | loss analytic [W] | notes |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for p in m["points"]:
        def f(x, nd=0):
            return "—" if x is None else f"{x:.{nd}f}"

        L.append(f"| {_LABEL[p['system']]} | {p['speed_rpm']:g} | {p['torque_Nm']:g} | {p['p_fc_W']:g} | "
                 f"{p['status']} | {f(p['p_fc_delivered_W'])} | {f(p['torque_measured_Nm'], 1)} | "
                 f"{f(p['total_W'])} | {f(p['analytic_total_W'])} | {'; '.join(p['notes'])} |")
    L.append("")
    L.append("## Rules\n")
    for k, v in doc["rules"].items():
        L.append(f"- {k.replace('_', ' ')}: {v}.")
    L.append("")
    return "\n".join(L)
