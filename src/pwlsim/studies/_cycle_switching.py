r"""Drive cycles at switching level (issue 7, R4): the conventional drivetrain in closed loop.

The whole EPA schedule is simulated by the PWL kernel with every switching event:

* the vehicle model of the analytic tier (eqs. 15–17, the scenario's
  ``readings.acceleration``) gives the motor speed and torque at the 1 Hz samples;
  the machine's speed follows them (:class:`~pwlsim.control.SpeedProfile`, linear
  between samples, updated at ``f_profile``);
* the current references are the steady-state dq point of that torque and speed
  under the DC-link voltage limit (i_d = 0 below base speed, field weakening
  above: :func:`~pwlsim.machines.steady_state_point`, the analytic tier's plan),
  as :class:`~pwlsim.control.SignalProfile` signals read by the FOC;
* the inverter's pulses are inhibited while the vehicle stands still with zero
  torque (``pulse_inhibit``);
* the in-kernel supervisor filters the FOC's motor power estimate into the FC
  power reference (the analytic tier's ``supervisor_step``), which the boost
  current controller follows; the battery takes the rest (and the regenerated
  power).

The devices are ideal switches in the circuit (as in PLECS, their electrical
model and their loss model are separate), so the sources deliver the shaft power
plus the resistive losses only; the device losses are computed from the
simulated currents, voltages and switching events and added as in the analytic
tier (``P_dc = P_ac + P_loss``). Losses come from the run itself: conduction from the kernel's exact integrals,
switching and recovery energies from the event record, accumulated per chunk
(:func:`~pwlsim.simulate`'s ``event_sink``) so memory stays flat, and copper and
inductor losses from the winding and boost-inductor ∫i² (and the DC-link
capacitor's ESR, which the analytic tier neglects: well below 0.01 % of the
losses). They are averaged over
bins of ``t_bin`` and put through the same eq. (19) as the analytic tier
(:func:`~pwlsim.studies.eq19_efficiency`), with the mechanical power the
machine's back-EMFs absorb as ``P_ac``.

The dual-inverter drivetrain (``system="dual_inverter"``) runs the same way, with
the plan of the analytic tier's dual run (:func:`~pwlsim.studies.run_cycle`): its
dq current references (field weakening at the combined voltage limit) and the AC
power its supervisor asks of the FC inverter (the stack power reference less the
FC inverter's loss), as 1 Hz signals. The in-kernel controller splits the winding
voltage between the inverters by the analytic tier's chord rule (the FC vector in
phase with the current, turned where the battery inverter's limit needs it) and
delivers what the lens of linear splits allows: where the torque current cannot
carry the requested FC power the battery takes the shortfall (the scenario's
``supervisor.fc_limited = "curtail"``). The supervisor does not run in the kernel
here: the plan's current references and its FC request belong together. There is
no pulse inhibit: the analytic plan keeps the stack at its idle power, which the
FC inverter cannot pass without current, so the inverters switch at standstill
with zero references (losses at zero current are zero).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from .._errors import ParameterError, ScenarioError
from .._simulate import SimSettings, simulate
from ..circuit import Capacitor, Circuit, Diode, HalfBridge, Inductor, Resistor, ThreePhaseInverter, VoltageSource
from ..control import FOC, BoostCurrentControl, DualInverterControl, FuelCellThevenin, SignalProfile, SpeedProfile
from ..losses import CATEGORIES
from ..losses._extract import ZERO_CURRENT_TOLS, _check_kind, _energy
from ..machines import PMSM, steady_state_point
from ..vehicle import acceleration, load_cycle, motor_speed_torque, road_load
from ._cycle import eq19_efficiency
from ._systems import _battery, _supervisor

__all__ = ["run_cycle_switching", "cycle_references", "dual_plan"]

AUTO_SPECIALISE_T_END = 600.0
"""Simulated time [s] from which :func:`run_cycle_switching` runs the kernel specialised
to the drivetrain's structure by default (``specialise=None``; compared with the
``t_end`` asked for, or the cycle's length). Reasoning, from issue 7's measurements
(benchmarks/README.md): on the first 60 s of the HWFET, general and specialised
alternating in one sitting (session 9), the specialised kernel saved 0.041-0.064 s of
wall time per simulated second (11-18 %); it compiles once per structure for 25-41 s,
after which a process loads it from the on-disk cache in ~0.6 s. At 600 s a first run
therefore gains -16 to +13 s net and every later run 25-38 s; the whole HWFET (765 s)
and UDDS (1369 s) qualify, the short runs of the tests and the notebooks do not.
Session 10 confirmed it on whole cycles, general beside specialised (conventional /
dual): HWFET -11.3 % / -13.3 %, UDDS -12.7 % / -8.8 %; conventional HWFET alone 321 ->
284 s. With
the cache off (``PWLSIM_CACHE_DIR=off``, or a directory others may write) every run
compiles again, and the compiler's memory shows in the process's peak RSS. Effect on
results: none (bit-identical, ``tests/test_kernel_specialise.py``)."""

K_FW_DUAL = 25.0
"""Field-weakening integrator gain of the dual drive in the cycle run [A/(V s)]: the
d-current it adds where braking at high speed leaves no linear split with P_fc >= 0
(about 2 V/A of winding reactance at 4500 rpm: a loop of ~50 rad/s, well below the
current loops). Measured on the first 150 s of the HWFET (one such braking onset):
eta 96.685 / 96.684 / 96.682 % and rms mechanical-power error 98 / 130 / 184 W for
25 / 50 / 100 A/(V s) (a faster loop overshoots into regeneration at the onset). The plan's current references already hold the field weakening of the
voltage limit, so the controller's own voltage criterion is set at the limit itself
(``fw_margin=1.0``: it acts only in transients that ask for more)."""


def cycle_references(sc, cycle):
    """Per 1 Hz sample: t [s], motor speed [rpm], torque [N m], P_ac [W], i_d, i_q [A]."""
    cyc = sc.cycle(cycle) if cycle in ("highway", "urban") else load_cycle(cycle)
    t = np.asarray(cyc.t, float)
    v = np.asarray(cyc.v, float)
    a = acceleration(cyc, sc.readings.acceleration)
    rl = road_load(sc.vehicle, v, a)
    ms = motor_speed_torque(sc.vehicle, v, rl.P_ac)
    u_max = 0.5 * sc.converters.m_max * sc.battery.conventional.V_oc
    sp = steady_state_point(sc.motor, np.maximum(ms.omega_m, 1e-9), ms.T, u_max)
    i_d = np.where(ms.omega_m > 0, sp.i_d, 0.0)
    i_q = np.where(ms.omega_m > 0, sp.i_q, 0.0)
    return cyc, t, np.asarray(ms.rpm, float), np.asarray(ms.T, float), np.asarray(rl.P_ac, float), i_d, i_q


def _build(sc, t, rpm, i_d, i_q, f_profile, pulse_inhibit):
    cv, bat, fc, sm = sc.converters, sc.battery.conventional, sc.fuel_cell, sc.switching_model
    pwl = fc.pwl(sm.fc_pwl_segments)
    c = Circuit("conventional-cycle")
    # stack: Thevenin source updated at control rate behind an ideal diode; the series
    # resistance is the steepest PWL slope (the sampled update is stable on every
    # segment the supervisor can visit; at steady state the terminal voltage is on the
    # curve whatever the choice)
    R_s = float(np.max(pwl.R))
    seg = int(np.argmax(pwl.R))
    c.add(VoltageSource("Efc", "fc_e", "0", waveform="signal", signal="fc.E", value=float(pwl.E[seg])))
    c.add(Resistor("Rfc", "fc_e", "fc_r", R=R_s))
    c.add(Diode("Dfc", "fc_r", "fc"))
    c.add(Capacitor("Cfc", "fc", "0", C=sc.dc_link.C_fc, R_esr=sc.dc_link.R_esr_fc))
    c.add(Inductor("Lb", "fc", "sw", L=cv.L_boost, R=cv.R_boost))
    c.add(HalfBridge("boost", "p", "0", "sw"))
    _battery(c, sc, bat, sc.dc_link.C_bat_conventional, "p", "0", "pb")
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    M = PMSM("M", ("a", "b", "c"), sc.motor, float(rpm[0]), speed_signal="M.w_e")
    c.add(M)
    sup = sc.supervisor
    p_min = sup.P_min
    ctl = [
        SpeedProfile(M, tuple(t), tuple(rpm), f_s=f_profile),
        SignalProfile("id_ref", tuple(t), tuple(i_d), f_s=f_profile),
        SignalProfile("iq_ref", tuple(t), tuple(i_q), f_s=f_profile),
        FuelCellThevenin("fc.E", "I(Dfc)", pwl, R_s, f_s=sm.f_fc_update),
        FOC("inv", M, 0.0, 0.0, cv.f_sw_conventional, bat.V_oc, m_max=cv.m_max,
            i_d_ref_signal="id_ref", i_q_ref_signal="iq_ref", pulse_inhibit=pulse_inhibit,
            **sm.control_options(cv.f_sw_conventional)),
        _supervisor(sc, "inv.P_e", p_min),
        BoostCurrentControl("boost.lo", "Lb", "V(fc)", cv.f_sw_boost, cv.L_boost, bat.V_oc,
                            p_ref_signal="sup.P_fc_ref", alpha_c=sm.alpha_c(cv.f_sw_boost)),
    ]
    i_fc0 = float(fc.I_for_power(p_min)) if p_min > 0 else 0.0
    start = {"V(Cfc)": float(pwl.V(i_fc0)), "I(Lb)": i_fc0}
    x0 = [start.get(nm, 0.0) for nm in c.compile().state_names()]
    return c, ctl, M, x0


def dual_plan(sc, cycle):
    """The analytic tier's dual-inverter plan per 1 Hz sample: i_d, i_q [A] and the AC
    power asked of the FC inverter [W] (stack power reference less its loss, >= 0)."""
    from ._cycle import run_cycle

    r = run_cycle(sc, cycle)
    s = r["dual_inverter"]
    sp = s.extra["split"]
    L_fc = s.P_fc - s.extra["P_fc_ac"]  # the FC inverter's loss of the analytic tier
    P_req = np.maximum(s.p_fc_ref - L_fc, 0.0)
    return np.asarray(sp.i_d, float), np.asarray(sp.i_q, float), P_req


def _build_dual(sc, cyc, t, rpm, f_profile):
    cv, bat, fc, sm = sc.converters, sc.battery.dual, sc.fuel_cell, sc.switching_model
    pwl = fc.pwl(sm.fc_pwl_segments)
    i_d, i_q, P_req = dual_plan(sc, cyc)
    c = Circuit("dual-inverter-cycle")
    R_s = float(np.max(pwl.R))  # as in _build
    seg = int(np.argmax(pwl.R))
    c.add(VoltageSource("Efc", "fc_e", "0", waveform="signal", signal="fc.E", value=float(pwl.E[seg])))
    c.add(Resistor("Rfc", "fc_e", "fc_r", R=R_s))
    c.add(Diode("Dfc", "fc_r", "pf"))
    c.add(Capacitor("Cfc", "pf", "0", C=sc.dc_link.C_fc, R_esr=sc.dc_link.R_esr_fc))
    _battery(c, sc, bat, sc.dc_link.C_bat_dual, "pb", "nb", "pb0")
    c.add(ThreePhaseInverter("invf", "pf", "0", "a1", "b1", "c1"))
    c.add(ThreePhaseInverter("invb", "pb", "nb", "a2", "b2", "c2"))
    M = PMSM("M", ("a1", "b1", "c1", "a2", "b2", "c2"), sc.motor, float(rpm[0]), speed_signal="M.w_e")
    c.add(M)
    p0 = float(P_req[0])
    v_fc0 = float(pwl.V(fc.I_for_power(p0))) if p0 > 0 else float(pwl.V(0.0))
    ctl = [
        SpeedProfile(M, tuple(t), tuple(rpm), f_s=f_profile),
        SignalProfile("id_ref", tuple(t), tuple(i_d), f_s=f_profile),
        SignalProfile("iq_ref", tuple(t), tuple(i_q), f_s=f_profile),
        SignalProfile("pfc_ref", tuple(t), tuple(P_req), f_s=f_profile),
        FuelCellThevenin("fc.E", "I(Dfc)", pwl, R_s, f_s=sm.f_fc_update),
        DualInverterControl("invf", "invb", M, 0.0, 0.0, p0, cv.f_sw_dual, v_fc0, bat.V_oc,
                            u_fc_probe="V(pf)", u_bat_probe="V(pb,nb)", i_fc_probe="I(Dfc)",
                            interleave=sm.interleave, m_max=cv.m_max, p_ref_signal="pfc_ref",
                            **sm.control_options(cv.f_sw_dual),
                            i_d_ref_signal="id_ref", i_q_ref_signal="iq_ref", k_fw=K_FW_DUAL, fw_margin=1.0),
    ]
    start = {"V(Cfc)": float(pwl.V(0.0))}  # no current at rest: the stack's open-circuit end of the curve
    x0 = [start.get(nm, 0.0) for nm in c.compile().state_names()]
    return c, ctl, M, x0, P_req


class _SwitchingEnergy:
    """Event sink: switching and recovery energies per converter, category and bin.

    The energies are those of :func:`pwlsim.losses.extract_losses` for the same events:
    device kinds from the compiled netlist (``"T"``, ``"D"``; a bidirectional Switch
    is refused), and no switching or recovery energy for an event within
    ``ZERO_CURRENT_TOLS * i_tol`` of zero current (a natural commutation, which a loss
    table extrapolated below its first current point would otherwise charge).
    """

    def __init__(self, device_names, device_kinds, models, t_bin, n_bins, i_zero):
        self.t_bin, self.n, self.i_zero = t_bin, n_bins, float(i_zero)
        # device index -> class (converter, transistor or diode); 0: not a loss device
        self.classes = []
        self.cls = np.zeros(len(device_names), np.int64)
        for d, name in enumerate(device_names):
            prefix = name.split(".")[0]
            if prefix in models:
                _check_kind(name, device_kinds[d])
                key = (prefix, device_kinds[d] == "T")
                if key not in self.classes:
                    self.classes.append(key)
                self.cls[d] = 1 + self.classes.index(key)
        self.models = models
        self.E = {(p, k): np.zeros(n_bins) for (p, _) in self.classes for k in ("T_sw", "D_rec")}
        self.count = 0

    def __call__(self, ev, _cfg):
        self.count += len(ev)
        # one compiled pass sorts the chunk into (class, on/off) groups of contiguous
        # (|i|, |v|, bin) columns; the loss models then run vectorised on each group
        n_cls = len(self.classes)
        off, ia, va, kb = _group_events(np.ascontiguousarray(ev), self.cls, n_cls, self.t_bin, self.n)
        for c, (prefix, is_T) in enumerate(self.classes):
            model = self.models[prefix]
            for on in (True, False) if is_T else (False,):
                g = 2 * c + (1 if on else 0)
                a, b = off[g], off[g + 1]
                if a == b:
                    continue
                i, v, k = ia[a:b], va[a:b], kb[a:b]
                if is_T:
                    E = _energy(model.E_on if on else model.E_off, i, v, self.i_zero)
                    key = (prefix, "T_sw")
                else:
                    E = _energy(model.E_rr, i, v, self.i_zero)
                    key = (prefix, "D_rec")
                self.E[key] += np.bincount(k, weights=E, minlength=self.n)


@njit(cache=True, _nrt=False)  # no reference counting per call (see pwlsim.kernel)
def _event_group(ev, e, cls):
    """Group of event e (see _group_events), -1 if it has none."""
    c = cls[int(ev[e, 1])]
    if c == 0:
        return -1
    kind = ev[e, 2]
    if kind == 1.0:
        return 2 * (c - 1) + 1
    if kind == 2.0:
        return 2 * (c - 1)
    return -1


@njit(cache=True)
def _group_events(ev, cls, n_cls, t_bin, n_bins):
    """Group a chunk of events by device class and kind for the switching energies.

    Group ``2 c + 1``: turn-on events of class c + 1 (|i| after, |v| before the event:
    the transistor's commutation); group ``2 c``: turn-off events (|i| before, |v|
    after). Events of devices of no class (0) are dropped. The bin of an event is
    that of ``[edge_k, edge_k+1)``; an event on an edge (to rounding) opens the later
    bin, as in :func:`~pwlsim.losses.loss_series`. Returns the group offsets
    ``off`` (group g is ``[off[g], off[g+1])``) and the (|i|, |v|, bin) columns.
    """
    n = ev.shape[0]
    ng = 2 * n_cls
    off = np.zeros(ng + 1, np.int64)
    for e in range(n):
        g = _event_group(ev, e, cls)
        if g >= 0:
            off[g + 1] += 1
    for g in range(ng):
        off[g + 1] += off[g]
    pos = off[:ng].copy()
    m = off[ng]
    ia = np.empty(m)
    va = np.empty(m)
    kb = np.empty(m, np.int64)
    for e in range(n):
        g = _event_group(ev, e, cls)
        if g < 0:
            continue
        if g % 2 == 1:
            i, v = abs(ev[e, 4]), abs(ev[e, 5])
        else:
            i, v = abs(ev[e, 3]), abs(ev[e, 6])
        k = int(np.floor(ev[e, 0] / t_bin + 1e-9))
        j = pos[g]
        ia[j] = i
        va[j] = v
        kb[j] = min(max(k, 0), n_bins - 1)
        pos[g] = j + 1
    return off, ia, va, kb


def run_cycle_switching(sc, cycle="highway", dt=25e-6, t_end=None, t_bin=0.1, f_profile=1e3, pulse_inhibit=None,
                        progress=False, system="conventional", specialise=None):
    """One drivetrain over a drive cycle at switching level.

    Parameters
    ----------
    sc : Scenario
    cycle : str
        ``"highway"``, ``"urban"`` or a cycle name/path for :func:`~pwlsim.vehicle.load_cycle`.
    dt : float
        Kernel step [s] (switching instants are exact at any step).
    t_end : float, optional
        Simulate only the first ``t_end`` seconds (default: the whole cycle).
    t_bin : float
        Averaging bin of the loss and power series [s] (a multiple of ``dt``).
    f_profile : float
        Update rate of the speed and current-reference profiles [Hz].
    pulse_inhibit : bool, optional
        Default: the scenario's ``switching_model.pulse_inhibit`` (an assumption).
        Gates off while the vehicle stands still with zero torque demanded (a
        drive's pulse block; 19 % of the UDDS). The analytic tier has no loss
        there either (P_ac = 0); without it the inverter switches the current
        ripple around zero (see ``benchmarks/README.md`` for the effect).
        Conventional drivetrain only (module docstring).
    system : {"conventional", "dual_inverter"}
    specialise : bool, optional
        Run the kernel specialised to the drivetrain's structure
        (:class:`~pwlsim.SimSettings` ``specialise``): bit-identical results, compiled
        once per structure (25-40 s, cached with the configuration cache). Default
        (None): specialised when ``t_end`` (or the cycle's length) >=
        :data:`AUTO_SPECIALISE_T_END` (whole cycles), general otherwise. The choice is
        returned as ``"specialise"``.

    Returns
    -------
    dict
        Efficiency by eq. (19) (the scenario's readings; ``eta_eq19["eta"]`` is None
        where eq. 19 is 0 / 0 over the window, as before the vehicle moves with no
        loss), energies [J] by converter and category, tracking errors, kernel
        statistics, wall time.
    """
    pulse_inhibit = sc.switching_model.pulse_inhibit if pulse_inhibit is None else bool(pulse_inhibit)
    cyc, t, rpm, T, P_ac_cycle, i_d, i_q = cycle_references(sc, cycle)
    T_cyc = float(t[-1])
    t_end = T_cyc if t_end is None else float(t_end)
    if not 0 < t_end <= T_cyc:
        raise ScenarioError(f"run_cycle_switching: t_end must be in (0, {T_cyc}] s, got {t_end}")
    if specialise is None:  # (on the time asked for, before it is rounded to whole bins)
        specialise = t_end >= AUTO_SPECIALISE_T_END
    elif not isinstance(specialise, (bool, np.bool_)):
        raise ParameterError(f"run_cycle_switching: specialise must be True, False or None, got {specialise!r}")
    specialise = bool(specialise)
    dec = max(1, int(round(t_bin / dt)))
    t_bin = dec * dt
    n_bins = int(round(t_end / t_bin))
    if n_bins * t_bin > T_cyc * (1.0 + 1e-12):  # (bins that do not divide the cycle: not past its end)
        n_bins -= 1
    if n_bins < 1:
        raise ScenarioError(f"run_cycle_switching: t_end = {t_end} s is shorter than one averaging bin t_bin = {t_bin} s")
    t_end = n_bins * t_bin
    if system == "conventional":
        c, ctl, M, x0 = _build(sc, t, rpm, i_d, i_q, f_profile, pulse_inhibit)
        models = {"inv": sc.device("conventional_inverter"), "boost": sc.device("boost")}
        bat = sc.battery.conventional
    elif system == "dual_inverter":
        c, ctl, M, x0, P_req = _build_dual(sc, cyc, t, rpm, f_profile)
        models = {"invf": sc.device("dual_inverter"), "invb": sc.device("dual_inverter")}
        bat = sc.battery.dual
    else:
        raise ScenarioError(f"run_cycle_switching: system must be 'conventional' or 'dual_inverter', got {system!r}")
    # the device names (event record columns) of the compiled netlist
    from ..statespace import StateSpaceModel

    net = c.compile()
    ssm = StateSpaceModel(net, [])
    kinds = [net.prims[k].kind for k in ssm.devs]
    kind_of = dict(zip(ssm.dev_names, kinds))
    sink = _SwitchingEnergy(ssm.dev_names, kinds, models, t_bin, n_bins,
                            ZERO_CURRENT_TOLS * SimSettings(dt=dt, t_end=t_end).i_tol)
    wall0 = time.perf_counter()
    r = simulate(c, t_end=t_end, dt=dt, controls=ctl, probes=[], x0=x0, decimation=dec, event_sink=sink,
                 progress=progress, settings={"buffer": 1 << 18, "specialise": specialise})
    wall = time.perf_counter() - wall0
    tt = r.t
    k = np.searchsorted(tt, t_bin * np.arange(n_bins + 1) - 0.5 * dt)
    if len(tt) < n_bins + 1 or np.max(np.abs(tt[k] - t_bin * np.arange(n_bins + 1))) > 1e-9:
        raise ScenarioError("run_cycle_switching: the record does not hold every bin edge")

    def d(name):
        if name not in r.integral_names:  # an element with zero resistance has no i^2 channel
            return np.zeros(n_bins)
        return np.diff(r.integral(name)[k])

    # conduction per converter and category [J per bin]
    E = {}
    for prefix, model in models.items():
        cat = {kk: np.zeros(n_bins) for kk in CATEGORIES}
        for name in r.device_names:
            if name.split(".")[0] != prefix:
                continue
            di, di2 = d(f"int_i({name})"), d(f"int_i2({name})")
            if kind_of[name] == "T":
                cat["T_cond"] += model.E_cond_T(di, di2)
            else:
                cat["D_cond"] += model.E_cond_D(di, di2)
        cat["T_sw"] = sink.E[(prefix, "T_sw")]
        cat["D_rec"] = sink.E[(prefix, "D_rec")]
        E[prefix] = cat
    R_s = sc.motor.R_s
    E_cu = R_s * sum(d(f"int_i2(M.L{x})") for x in "abc")
    E_Lb = sc.converters.R_boost * d("int_i2(Lb)")  # (zero without a boost)
    # FC DC link and (when dc_link.C_bat_* > 0) the battery-side capacitor, same ESR
    E_esr = sc.dc_link.R_esr_fc * (d("int_i2(Cfc.esr)") + d("int_i2(Cbat.esr)"))
    E_stack_R = float(np.max(sc.fuel_cell.pwl(sc.switching_model.fc_pwl_segments).R)) * d("int_i2(Rfc)")
    if system == "dual_inverter":  # the FC inverter's AC request of the plan (linear in time) over [0, t_end]
        tq = np.union1d(t[t < t_end], [t_end])
        pq = np.interp(tq, t, P_req)
        plan_req = float(np.sum(0.5 * (pq[1:] + pq[:-1]) * np.diff(tq)))
    E_bat_R = bat.R_int * d("int_i2(Rbat)")  # inside the battery: not a drivetrain loss
    # int_p(source) is the power a source absorbs: the back-EMFs absorb the mechanical
    # power, the stack and the battery deliver theirs
    E_mech = sum(d(nm) for nm in r.integral_names if nm.startswith("int_p(M.e"))
    E_fc = -sum(d(nm) for nm in r.integral_names if nm.startswith("int_p(Efc)"))
    E_bat = -sum(d(nm) for nm in r.integral_names if nm.startswith("int_p(Vbat)"))
    E_loss = sum(sum(v for v in cat.values()) for cat in E.values()) + E_cu + E_Lb + E_esr
    w = np.full(n_bins, t_bin)
    P_ac, P_loss, P_cu = E_mech / t_bin, E_loss / t_bin, E_cu / t_bin
    eta = eq19_efficiency(P_ac, P_ac + P_loss, P_loss, P_cu, w, sc.readings.copper_in_eq19,
                          sc.readings.braking_output)
    if not np.isfinite(eta["eta"]):  # 0 / 0: nothing delivered and nothing lost over the window
        eta["eta"] = None
    # tracking: mechanical power of the run vs the schedule's (1 Hz, interpolated to bin centres)
    tc = t_bin * (np.arange(n_bins) + 0.5)
    P_ref = np.interp(tc, t, P_ac_cycle)
    out = {
        "cycle": cyc.name, "system": system, "t_end_s": t_end, "dt_s": dt, "t_bin_s": t_bin,
        "pulse_inhibit": bool(pulse_inhibit) and system == "conventional",
        "specialise": specialise,
        "wall_s": wall, "sim_s_per_wall_s": t_end / wall,
        "eta_eq19": eta,
        "energy_J": {
            "mechanical": float(np.sum(E_mech)),
            "mechanical_motoring": float(np.sum(np.maximum(E_mech, 0.0))),
            "mechanical_braking": float(np.sum(np.minimum(E_mech, 0.0))),
            "schedule_mechanical": float(np.sum(P_ref) * t_bin),
            "fc_source": float(np.sum(E_fc)), "battery_source": float(np.sum(E_bat)),  # EMF of the stack model
            "copper": float(np.sum(E_cu)), "boost_inductor": float(np.sum(E_Lb)), "dc_link_esr": float(np.sum(E_esr)),
            "stack_series_R": float(np.sum(E_stack_R)),
            "fc_terminal": float(np.sum(E_fc - E_stack_R)),
            "battery_internal_R": float(np.sum(E_bat_R)),
            **{f"{p}.{kk}": float(np.sum(v)) for p, cat in E.items() for kk, v in cat.items()},
            "losses_total": float(np.sum(E_loss)),
            "stored_change": float(r.energy["stored_change_J"]),  # inductors and capacitors, end - start
        },
        "tracking": {
            "P_mech_rms_error_W": float(np.sqrt(np.mean((P_ac - P_ref) ** 2))),
            "P_mech_max_abs_error_W": float(np.max(np.abs(P_ac - P_ref))),
        },
        "events": int(sink.count),
        **({"fc_split": {"requested_fc_ac_J": float(plan_req), "fc_terminal_J": float(np.sum(E_fc - E_stack_R))}}
           if system == "dual_inverter" else {}),
        "stats": r.stats,
        "energy_audit_relative_residual": float(r.energy["relative_residual"]),
    }
    out["_series"] = {"t": tc, "P_ac": P_ac, "P_ref": P_ref, "P_loss": P_loss}
    return out
