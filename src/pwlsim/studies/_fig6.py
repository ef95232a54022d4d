r"""Fig. 6: analytic vs simulated losses of both drivetrains at 50 kW FC power.

Both systems (:mod:`pwlsim.studies._systems`) are simulated in closed loop at the
scenario's operating point; after the controllers have settled, losses are measured
over a whole number of electrical periods:

* converters — :func:`pwlsim.losses.extract_losses` (PLECS conventions on the event
  record, exact conduction integrals) with the Table 1 modules: conventional
  ``inverter`` (FS400R12A2T4) and ``boost`` (FF450R12KT4P), dual ``inverter_fc`` and
  ``inverter_bat`` (FS400R07A3E3_H6); categories ``T_cond``, ``D_cond``, ``T_sw``,
  ``D_rec``;
* boost inductor ``L_cu`` = ``R_boost ∫i_L² dt / T``;
* motor ``copper`` = ``R_s Σ_x ∫i_x² dt / T``.

Analytic losses (eqs. 6–14) are evaluated in the reading that is *consistent with
the simulated quantities*: each inverter's own modulation index and displacement
factor, measured from the simulation as the positive-sequence fundamental of its pole
voltages (reconstructed exactly from the event record) against that of its output
current (``m = |u_1| / (V̄_dc/2)``, ``cos φ = cos∠(u_1, i_1)``); ``I_pk`` = the measured
fundamental of the phase current, copper loss ``3 R_s (I_pk/√2)²`` (``I_s`` read as
RMS); each converter's own measured mean DC voltage in eqs. 8–9; the boost at the
measured mean inductor current and FC voltage with the triangular ripple ("exact").
This is :data:`pwlsim.scenario.PHYSICAL_READINGS` (per-inverter ``m cos φ``, RMS
current, exact ripple) fed with measured operating quantities.  The paper's printed
reading at the scenario's nominal point (:func:`analytic_point_losses`) is given as an
extra column.

Every difference is decomposed with numbers taken from the same simulation:

* **conduction** — the inverter's realised switching pattern (leg states from the
  event record) carrying only the sinusoidal fundamental current (exact integrals):
  ``simulated − ripple-free`` is the effect of current ripple and harmonics,
  ``ripple-free − analytic`` that of the realised pattern (regular sampling, DC-link
  voltage ripple, etc.) against the ideal sinusoidal duty of eqs. 6–7;
* **switching / recovery** — every commutation re-evaluated at the fundamental
  current at its instant, first with the DC voltage at the instant, then with its
  mean: ``current ripple at the edge``, ``DC-voltage ripple at the edge`` and
  ``edge sampling`` (discrete edges vs the 1/π average of eqs. 8–9);
* **motor copper** — ``3 R_s I_h²`` with ``I_h`` the RMS of everything but the
  fundamental (closes exactly);
* **boost** — measured duty, ripple and edge currents against the ideal-boost formulas.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np

from .._atomic import atomic_path, savefig_atomic, write_json_atomic, write_text_atomic
from .._errors import ParameterError
from .._simulate import simulate
from ..losses import boost_losses, extract_losses, inverter_losses
from ..machines import dq_transform, pmsm_torque
from ..scenario import load_scenario
from ._fig6_analytic import PAPER_FIG6_RATIO, analytic_point_losses, ratio_sweep
from ._systems import build_conventional, build_dual_inverter

__all__ = ["run_fig6", "fig6_point", "simulate_point", "SYSTEM_COMPONENTS"]

#: component → categories, per system (order of the figure and the CSV)
SYSTEM_COMPONENTS = {
    "conventional": {"inverter": ("T_cond", "D_cond", "T_sw", "D_rec"),
                     "boost": ("T_cond", "D_cond", "T_sw", "D_rec", "L_cu"),
                     "motor": ("copper",)},
    "dual_inverter": {"inverter_fc": ("T_cond", "D_cond", "T_sw", "D_rec"),
                      "inverter_bat": ("T_cond", "D_cond", "T_sw", "D_rec"),
                      "motor": ("copper",)},
}

# inverter component → (device prefix, DC voltage probe (p, n), sign of the leg current vs the winding current)
_INVERTERS = {
    "conventional": {"inverter": ("inv", "V(p)", +1)},
    "dual_inverter": {"inverter_fc": ("invf", "V(pf)", +1), "inverter_bat": ("invb", "V(pb,nb)", -1)},
}
_DEVICE_ROLE = {"inverter": "conventional_inverter", "inverter_fc": "dual_inverter",
                "inverter_bat": "dual_inverter", "boost": "boost"}
_V_FC = {"conventional": "V(fc)", "dual_inverter": "V(pf)"}
_ALPHA = np.exp(2j * np.pi / 3)
_LEGS = ("a", "b", "c")


# ---------------------------------------------------------------- helpers
def _flat(d):
    """{component: {category: W}} -> {"component.category": W}."""
    return {f"{c}.{k}": float(v) for c, cats in d.items() for k, v in cats.items()}


def whole_periods(f_e, dt, n_min, n_max=64):
    """Smallest n >= n_min electrical periods of frequency f_e [Hz] that span a whole number of steps dt."""
    for n in range(int(n_min), int(n_max) + 1):
        k = n / f_e / dt
        if abs(k - round(k)) < 1e-6:  # in steps (a tolerance growing with k let 77,647.06 steps pass)
            return n
    raise ParameterError(f"fig6: no whole number of electrical periods ({1 / f_e:.6g} s) in {n_min}..{n_max} spans a "
                         f"whole number of steps dt = {dt:g} s; choose another dt or speed")


def _window(t, f_e, n_periods):
    """Indices (k0, k1) of a window of n whole electrical periods ending at the last sample."""
    T = n_periods / f_e
    dt = t[1] - t[0]
    k1 = len(t) - 1
    k0 = int(round((t[k1] - T - t[0]) / dt))
    if k0 < 0:
        raise ParameterError(f"fig6: the run ({t[-1]:.4g} s) is shorter than {n_periods} electrical periods")
    if abs((t[k1] - t[k0]) - T) > 1e-3 * dt + 1e-12:
        raise ParameterError(f"fig6: {n_periods} electrical periods ({T:.6g} s) are not a whole number of steps "
                             f"dt = {dt:g} s; choose n_periods or dt so that they are")
    return k0, k1


def _leg_changes(result, prefix, leg):
    """Times at which the leg's upper side (hi.T or hi.D) starts/stops conducting, and the state after."""
    names = result.device_names
    ids = (names.index(f"{prefix}.{leg}.hi.T"), names.index(f"{prefix}.{leg}.hi.D"))
    ev = result.events
    e = ev[(ev[:, 1] == ids[0]) | (ev[:, 1] == ids[1])]
    st = [0, 0]
    times, vals = [], []
    for row in e:
        st[0 if int(row[1]) == ids[0] else 1] = 1 if int(row[2]) == 1 else 0
        v = st[0] | st[1]
        if times and row[0] == times[-1]:
            vals[-1] = v
        else:
            times.append(float(row[0]))
            vals.append(v)
    times, vals = np.asarray(times), np.asarray(vals, dtype=int)
    # keep only real changes
    keep = np.ones(len(vals), bool)
    keep[1:] = vals[1:] != vals[:-1]
    return times[keep], vals[keep]


def _state_at(times, vals, t):
    k = np.searchsorted(times, t, side="right") - 1
    return np.where(k >= 0, vals[np.maximum(k, 0)], 0)


class _Sine:
    """x(t) = Re(X e^{jωt}) = A cos(ωt + ψ) with exact integrals of |x| and x² over intervals."""

    def __init__(self, X, w):
        self.A, self.psi, self.w = abs(X), float(np.angle(X)), w

    def __call__(self, t):
        return self.A * np.cos(self.w * np.asarray(t) + self.psi)

    def zeros(self, t0, t1):
        # w t + psi = pi/2 + k pi
        k0 = math.ceil((self.w * t0 + self.psi - math.pi / 2) / math.pi)
        k1 = math.floor((self.w * t1 + self.psi - math.pi / 2) / math.pi)
        return (math.pi / 2 + np.arange(k0, k1 + 1) * math.pi - self.psi) / self.w

    def int_abs(self, a, b):
        return np.abs(self.A / self.w * (np.sin(self.w * b + self.psi) - np.sin(self.w * a + self.psi)))

    def int_sq(self, a, b):
        w, p = self.w, self.psi
        return self.A**2 / 2 * ((b - a) + (np.sin(2 * (w * b + p)) - np.sin(2 * (w * a + p))) / (2 * w))


# ---------------------------------------------------------------- one simulation
def simulate_point(system, dt, t_settle, n_periods):
    """Simulate a :class:`DriveSystem` for ``t_settle`` + ``n_periods`` electrical periods.

    Returns (result, (k0, k1)) with the measurement window's sample indices.
    """
    f_e = system.machine.omega_e / (2 * np.pi)
    n_periods = whole_periods(f_e, dt, n_periods)
    T = n_periods / f_e
    t_end = round((t_settle + T) / dt) * dt
    probes = ["I(Dfc)", _V_FC[system.name]] + [f"I({system.machine.name}.L{x})" for x in _LEGS]
    probes += [p for (_, p, _) in _INVERTERS[system.name].values()]
    if system.name == "conventional":
        probes.append("I(Lb)")
    r = simulate(system.circuit, t_end=t_end, dt=dt, controls=system.controls, probes=list(dict.fromkeys(probes)))
    return r, _window(r.t, f_e, n_periods)


def _measure_inverter(r, sl, w, prefix, vprobe, sign, dev, i_phase):
    """Fundamentals, m, cos φ and the ripple-free decomposition of one inverter."""
    k0, k1 = sl
    t = r.t
    t0, t1 = t[k0], t[k1]
    T = t1 - t0
    tt = t[k0 + 1:k1 + 1]
    vdc_s = r[vprobe]
    V_dc = float(np.mean(vdc_s[k0 + 1:k1 + 1]))
    # leg output currents: positive-sequence fundamental from the samples (half-open window)
    rot = np.exp(-1j * w * tt)
    c_i = [sign * np.mean(i_phase[x][k0 + 1:k1 + 1] * rot) for x in _LEGS]
    I1 = (2 / 3) * (c_i[0] + _ALPHA * c_i[1] + _ALPHA**2 * c_i[2])
    # pole voltages (vs the inverter's negative rail) from the leg states: exact intervals
    c_u = []
    legs = {}
    for x in _LEGS:
        times, vals = _leg_changes(r, prefix, x)
        inside = (times > t0) & (times < t1)
        edges = np.concatenate(([t0], times[inside], [t1]))
        s = _state_at(times, vals, 0.5 * (edges[:-1] + edges[1:]))
        mid = 0.5 * (edges[:-1] + edges[1:])
        vmid = np.interp(mid, t, vdc_s)
        ints = (np.exp(-1j * w * edges[:-1]) - np.exp(-1j * w * edges[1:])) / (1j * w)
        c_u.append(np.sum(s * vmid * ints) / T)
        legs[x] = (times, vals, times[inside], vals[inside])
    U1 = (2 / 3) * (c_u[0] + _ALPHA * c_u[1] + _ALPHA**2 * c_u[2])
    I_pk = abs(I1)
    m = abs(U1) / (V_dc / 2)
    cos_phi = float(np.cos(np.angle(U1) - np.angle(I1)))
    # ripple-free: the realised leg states carrying only the fundamental current
    cond = {"T_int": 0.0, "T_int2": 0.0, "D_int": 0.0, "D_int2": 0.0}
    E = {"T_sw_v": 0.0, "D_rec_v": 0.0, "T_sw_V": 0.0, "D_rec_V": 0.0}
    n_edges = 0
    for k, x in enumerate(_LEGS):
        sine = _Sine(I1 * _ALPHA ** (-k), w)
        all_t, all_v, ch_t, ch_v = legs[x]
        b = np.union1d(np.concatenate(([t0], ch_t, [t1])), sine.zeros(t0, t1))
        a_, b_ = b[:-1], b[1:]
        mid = 0.5 * (a_ + b_)
        hi = _state_at(all_t, all_v, mid)
        pos = sine(mid) > 0
        ia, i2 = sine.int_abs(a_, b_), sine.int_sq(a_, b_)
        T_on = (hi == 1) & pos | (hi == 0) & ~pos  # hi.T (i > 0) or lo.T (i < 0)
        cond["T_int"] += float(np.sum(ia[T_on]))
        cond["T_int2"] += float(np.sum(i2[T_on]))
        cond["D_int"] += float(np.sum(ia[~T_on]))
        cond["D_int2"] += float(np.sum(i2[~T_on]))
        # commutations: a change of the upper side's state; the transistor that takes or gives up
        # the current switches, and a diode recovers when a transistor takes the current over
        i_e = np.abs(sine(ch_t))
        v_e = np.interp(ch_t, t, vdc_s)
        up = ch_v == 1
        turn_on = up == (sine(ch_t) > 0)  # i>0: hi.T on at up; i<0: lo.T on at down
        for key, vv in (("v", v_e), ("V", np.full_like(v_e, V_dc))):
            E[f"T_sw_{key}"] += float(np.sum(np.where(turn_on, dev.E_on(i_e, vv), dev.E_off(i_e, vv))))
            E[f"D_rec_{key}"] += float(np.sum(np.where(turn_on, dev.E_rr(i_e, vv), 0.0)))
        n_edges += len(ch_t)
    rf = {"T_cond": float(dev.E_cond_T(cond["T_int"], cond["T_int2"])) / T,
          "D_cond": float(dev.E_cond_D(cond["D_int"], cond["D_int2"])) / T,
          "T_sw": E["T_sw_v"] / T, "D_rec": E["D_rec_v"] / T}
    rf_V = {"T_sw": E["T_sw_V"] / T, "D_rec": E["D_rec_V"] / T}
    # current ripple at the simulated edges: |i(edge)| - |i_1(edge)| [A], by kind of edge
    names = r.device_names
    ev = r.events[(r.events[:, 0] >= t0) & (r.events[:, 0] < t1)]
    rip = {"turn_on": [], "turn_off": [], "recovery": []}
    for k, x in enumerate(_LEGS):
        sine = _Sine(I1 * _ALPHA ** (-k), w)
        for side in ("hi", "lo"):
            for dv in ("T", "D"):
                e = ev[ev[:, 1] == names.index(f"{prefix}.{x}.{side}.{dv}")]
                if dv == "T":
                    on, off = e[e[:, 2] == 1], e[e[:, 2] == 2]
                    on = on[np.abs(on[:, 4]) > 1e-3]
                    off = off[np.abs(off[:, 3]) > 1e-3]
                    rip["turn_on"].append(np.abs(on[:, 4]) - np.abs(sine(on[:, 0])))
                    rip["turn_off"].append(np.abs(off[:, 3]) - np.abs(sine(off[:, 0])))
                else:
                    off = e[(e[:, 2] == 2) & (np.abs(e[:, 3]) > 1e-3)]
                    rip["recovery"].append(np.abs(off[:, 3]) - np.abs(sine(off[:, 0])))
    rip = {k: np.concatenate(v) for k, v in rip.items()}
    v_win = vdc_s[k0 + 1:k1 + 1]
    return {
        "edge_ripple_mean_A": {k: float(np.mean(v)) if len(v) else 0.0 for k, v in rip.items()},
        "edges_counted": {k: int(len(v)) for k, v in rip.items()},
        "phi_deg": float(np.degrees(np.angle(U1 / I1))),
        "I_pk_A": float(I_pk), "m": float(m), "cos_phi": cos_phi, "V_dc_V": V_dc,
        "V_dc_ripple_pp_V": float(np.ptp(v_win)), "V_dc_ripple_rms_V": float(np.std(v_win)),
        "commutations_per_period_per_leg": float(n_edges / 3 / (T * w / (2 * np.pi))),
    }, rf, rf_V


def fig6_point(scenario=None, *, dt=1e-6, t_settle=None, n_periods=2, interleave=None):
    """Simulate both systems at the scenario's operating point and compare with eqs. 6–14.

    Parameters
    ----------
    scenario : Scenario, optional
        Default: the bundled paper scenario; its ``operating_point`` is simulated.
    dt : float
        Fixed step [s].
    t_settle : dict or float, optional
        Settling time [s] before the window, per system (``{"conventional": ...,
        "dual_inverter": ...}``) or one value; default 0.03 s / 0.10 s (the dual
        drive's FC-power trim settles with a ~20 ms time constant).
    n_periods : int
        Electrical periods in the window (a whole number of steps).
    interleave : bool, optional
        Dual drive: battery carrier shifted by half a period; default the scenario's
        ``switching_model.interleave``.

    Returns
    -------
    dict
        Per system: ``simulated_W``, ``analytic_W`` (consistent reading),
        ``analytic_printed_W``, totals, ``measured`` (operating quantities), ``decomposition``.
    """
    sc = load_scenario() if scenario is None else scenario
    interleave = sc.switching_model.interleave if interleave is None else bool(interleave)
    if isinstance(t_settle, dict) or t_settle is None:
        ts = {"conventional": 0.03, "dual_inverter": 0.10}
        ts.update(t_settle or {})
    else:
        ts = {"conventional": float(t_settle), "dual_inverter": float(t_settle)}
    printed = analytic_point_losses(sc, "printed")
    cv, motor = sc.converters, sc.motor
    out = {}
    for system in (build_conventional(sc), build_dual_inverter(sc, interleave=interleave)):
        r, (k0, k1) = simulate_point(system, dt, ts[system.name], n_periods)
        n_per = int(round((r.t[k1] - r.t[k0]) * system.machine.omega_e / (2 * np.pi)))
        t = r.t
        t0, t1 = float(t[k0]), float(t[k1])
        T = t1 - t0
        w = system.machine.omega_e
        win = slice(k0 + 1, k1 + 1)
        devs = {_INVERTERS[system.name][c][0]: sc.device(_DEVICE_ROLE[c]) for c in _INVERTERS[system.name]}
        if system.name == "conventional":
            devs["boost"] = sc.device("boost")
        ex = extract_losses(r, devs, t0, t1)
        sim, ana, dec, meas = {}, {}, {}, {}
        i_ph = {x: r[f"I({system.machine.name}.L{x})"] for x in _LEGS}
        for comp, (prefix, vprobe, sign) in _INVERTERS[system.name].items():
            dev = sc.device(_DEVICE_ROLE[comp])
            mi, rf, rf_V = _measure_inverter(r, (k0, k1), w, prefix, vprobe, sign, dev, i_ph)
            sim[comp] = dict(ex["converters"][prefix])
            ana[comp] = {k: float(v) for k, v in inverter_losses(dev, mi["I_pk_A"], min(mi["m"], 1.2),
                                                                   float(np.clip(mi["cos_phi"], -1, 1)),
                                                                   system.f_sw, mi["V_dc_V"]).items()}
            meas[comp] = mi
            dec[comp] = {"ripple_free_W": rf, "ripple_free_mean_Vdc_W": rf_V}
        # motor copper
        sq = [r.integral(f"int_i2({system.machine.name}.L{x})") for x in _LEGS]
        ms = sum(float(q[k1] - q[k0]) for q in sq) / T / 3  # mean square phase current
        I1 = meas[next(iter(meas))]["I_pk_A"]
        sim["motor"] = {"copper": 3 * motor.R_s * ms}
        ana["motor"] = {"copper": 3 * motor.R_s * (I1 / np.sqrt(2)) ** 2}
        I_h = math.sqrt(max(ms - I1**2 / 2, 0.0))
        dec["motor"] = {"I_s_rms_A": math.sqrt(ms), "I_fundamental_rms_A": I1 / math.sqrt(2),
                        "I_nonfundamental_rms_A": I_h, "copper_of_nonfundamental_W": 3 * motor.R_s * I_h**2}
        # operating quantities
        i_fc = r["I(Dfc)"][win]
        v_fc = r[_V_FC[system.name]][win]
        i_d, i_q = dq_transform(system.machine.theta(t[win]), i_ph["a"][win], i_ph["b"][win], i_ph["c"][win])
        op = {"speed_rpm": system.machine.n_rpm, "torque_Nm": float(np.mean(pmsm_torque(motor, i_d, i_q))),
              "torque_ref_Nm": sc.operating_point.torque, "i_d_A": float(np.mean(i_d)), "i_q_A": float(np.mean(i_q)),
              "V_fc_V": float(np.mean(v_fc)), "I_fc_A": float(np.mean(i_fc)), "P_fc_W": float(np.mean(v_fc * i_fc)),
              "P_fc_ref_W": system.p_fc_ref, "I_pk_A": I1, "I_s_rms_A": math.sqrt(ms),
              "modulation_index": {c: meas[c]["m"] for c in meas}, "cos_phi": {c: meas[c]["cos_phi"] for c in meas},
              "V_dc_V": {c: meas[c]["V_dc_V"] for c in meas}, "inverters": meas,
              "window_s": [t0, t1], "periods": n_per, "dt_s": dt,
              "energy_audit_relative_residual": float(r.energy.get("relative_residual", float("nan")))}
        if system.name == "conventional":
            iL = r["I(Lb)"][win]
            I_L = float(np.mean(iL))
            V_out = float(np.mean(r["V(p)"][win]))  # the battery / DC-link voltage
            sim["boost"] = dict(ex["converters"]["boost"])
            qL = r.integral("int_i2(Lb)")
            msL = float(qL[k1] - qL[k0]) / T
            sim["boost"]["L_cu"] = cv.R_boost * msL
            ana["boost"] = {k: float(v) for k, v in boost_losses(sc.device("boost"), I_L, op["V_fc_V"], V_out,
                                                                 cv.f_sw_boost, cv.L_boost, cv.R_boost,
                                                                 ripple="exact").items()}
            dec["boost"] = _boost_decomposition(r, (k0, k1), sc, I_L, op["V_fc_V"], V_out, msL, v_fc)
            op["boost"] = {"I_L_A": I_L, "V_out_V": V_out, "duty_ideal": 1 - op["V_fc_V"] / V_out,
                           "duty_measured": dec["boost"]["duty_measured"]}
        comp_p = printed[system.name]["components"]
        order = SYSTEM_COMPONENTS[system.name]
        sim = {c: {k: float(sim[c][k]) for k in order[c]} for c in order}
        ana = {c: {k: float(ana[c][k]) for k in order[c]} for c in order}
        prn = {c: {k: float(comp_p[c][k]) for k in order[c]} for c in order}
        out[system.name] = {
            "simulated_W": sim, "analytic_W": ana, "analytic_printed_W": prn,
            "total_simulated_W": sum(_flat(sim).values()), "total_analytic_W": sum(_flat(ana).values()),
            "total_analytic_printed_W": sum(_flat(prn).values()),
            "measured": op, "decomposition": dec,
        }
    out["printed_reading_point"] = printed["operating_point"]
    return out


def _intervals_on(result, name, t0, t1):
    """Total conduction time [s] of a device inside [t0, t1] from its events."""
    d = result.device_names.index(name)
    e = result.events[result.events[:, 1] == d]
    times, on = e[:, 0], (e[:, 2] == 1).astype(int)
    edges = np.concatenate(([t0], times[(times > t0) & (times < t1)], [t1]))
    mid = 0.5 * (edges[:-1] + edges[1:])
    s = _state_at(times, on, mid)
    return float(np.sum(s * np.diff(edges)))


def _boost_decomposition(r, sl, sc, I_L, V_fc, V_out, msL, v_fc):
    k0, k1 = sl
    t0, t1 = float(r.t[k0]), float(r.t[k1])
    T = t1 - t0
    cv = sc.converters
    dev = sc.device("boost")
    D_meas = _intervals_on(r, "boost.lo.T", t0, t1) / T
    d = r.device_names.index("boost.lo.T")
    e = r.events[(r.events[:, 1] == d) & (r.events[:, 0] >= t0) & (r.events[:, 0] < t1)]
    on = e[e[:, 2] == 1]
    off = e[e[:, 2] == 2]
    D = 1 - V_fc / V_out
    dI = V_fc * D / (cv.L_boost * cv.f_sw_boost)
    I_on_m, I_off_m = float(np.mean(np.abs(on[:, 4]))), float(np.mean(np.abs(off[:, 3])))
    # conduction with the measured duty: the ideal-boost formula with D -> D_meas
    I2 = I_L**2 + dI**2 / 12
    return {
        "duty_ideal": D, "duty_measured": D_meas,
        "ripple_pp_formula_A": dI, "ripple_pp_measured_A": I_off_m - I_on_m,
        "I_turn_on_formula_A": I_L - dI / 2, "I_turn_on_measured_A": I_on_m,
        "I_turn_off_formula_A": I_L + dI / 2, "I_turn_off_measured_A": I_off_m,
        "turn_ons": int(len(on)), "turn_ons_formula": float(cv.f_sw_boost * T),
        "mean_square_formula_A2": I2, "mean_square_measured_A2": msL,
        "V_fc_ripple_pp_V": float(np.ptp(v_fc)),
        "T_cond_at_measured_duty_W": D_meas * (dev.V_ce0 * I_L + dev.R_on * I2),
        "D_cond_at_measured_duty_W": (1 - D_meas) * (dev.V_D0 * I_L + dev.R_D * I2),
        "T_sw_at_measured_edges_W": float(cv.f_sw_boost * (dev.E_on_nom * I_on_m + dev.E_off_nom * I_off_m)
                                          / dev.I_nom * V_out / dev.V_nom),
        "D_rec_at_measured_edges_W": float(cv.f_sw_boost * dev.E_rec_nom * I_on_m / dev.I_nom * V_out / dev.V_nom),
    }


# ---------------------------------------------------------------- explanations
def _pct(a, b):
    """Difference of a from b [%]: 0 where both are 0, NaN where only b is."""
    if b:
        return 100.0 * (a / b - 1.0)
    return 0.0 if a == 0 else float("nan")


def _edge_density(m, phi_deg, f_e, f_c):
    """Relative change of a turn-on-edge sum by pulse-position modulation of the edges, ε [-].

    With a carrier of period ``T_c`` the up/down edges of a leg sit at ``k T_c ∓ d T_c/2``;
    the duty ``d = (1 + m sin(θ + φ))/2`` moves them, so their density is
    ``(1 ± d' T_c/2)/T_c``.  Summing ``|i| = I |sin θ|`` over the edges at which a
    transistor takes the current over (up edges for i > 0, down edges for i < 0) gives
    ``1 − ε`` times the uniform sum of eqs. 8–9, ``ε = π m ω_e T_c sin φ / 16``; the
    turn-off edges get ``1 + ε``.
    """
    return math.pi * m * 2 * math.pi * f_e / f_c * math.sin(math.radians(phi_deg)) / 16


def _explain(res, sc):
    """Per system and category: the difference and its decomposition [W] and [%]."""
    out = {}
    for name, R in res.items():
        if name not in SYSTEM_COMPONENTS:
            continue
        sim, ana, dec, meas = R["simulated_W"], R["analytic_W"], R["decomposition"], R["measured"]
        ex = {}
        f_e = meas["speed_rpm"] / 60 * sc.motor.p
        for comp, cats in SYSTEM_COMPONENTS[name].items():
            for cat in cats:
                a, si = ana[comp][cat], sim[comp][cat]
                e = {"analytic_W": a, "simulated_W": si, "difference_W": si - a, "difference_pct": _pct(si, a)}
                if comp in _INVERTERS[name]:
                    mi = meas["inverters"][comp]
                    rf = dec[comp]["ripple_free_W"][cat]
                    dev = sc.device(_DEVICE_ROLE[comp])
                    f_c = sc.converters.f_sw_conventional if name == "conventional" else sc.converters.f_sw_dual
                    if cat in ("T_cond", "D_cond"):
                        e["ripple_free_W"] = rf
                        e["current_ripple_and_harmonics_W"] = si - rf
                        e["switching_pattern_W"] = rf - a
                        e["text"] = (f"same switching pattern with the fundamental current only: {rf:.2f} W; current "
                                     f"ripple/harmonics {si - rf:+.2f} W ({_pct(si, rf):+.3f} %), realised pattern vs "
                                     f"sinusoidal duty {rf - a:+.2f} W ({_pct(rf, a):+.3f} %)")
                    else:
                        rfV = dec[comp]["ripple_free_mean_Vdc_W"][cat]
                        eps = _edge_density(mi["m"], mi["phi_deg"], f_e, f_c)
                        asym = (dev.E_off_nom - dev.E_on_nom) / (dev.E_on_nom + dev.E_off_nom)
                        pred = -eps if cat == "D_rec" else eps * asym
                        # ripple at the edges, linear energies: relative change = mean ripple / mean |i_1| at the edges
                        rip = mi["edge_ripple_mean_A"]
                        i_mean = 2 * mi["I_pk_A"] / math.pi
                        if cat == "D_rec":
                            pred_rip = rip["recovery"] / i_mean
                        else:
                            pred_rip = ((dev.E_on_nom * rip["turn_on"] + dev.E_off_nom * rip["turn_off"])
                                        / ((dev.E_on_nom + dev.E_off_nom) * i_mean))
                        e.update({"ripple_free_W": rf, "ripple_free_mean_Vdc_W": rfV,
                                  "current_ripple_at_edges_predicted_pct": 100 * pred_rip,
                                  "current_ripple_at_edges_W": si - rf, "dc_voltage_ripple_at_edges_W": rf - rfV,
                                  "edge_position_W": rfV - a, "edge_position_pct": _pct(rfV, a),
                                  "edge_position_predicted_pct": 100 * pred, "epsilon": eps,
                                  "m": mi["m"], "phi_deg": mi["phi_deg"], "f_c_Hz": f_c,
                                  "E_off_over_E_on": dev.E_off_nom / dev.E_on_nom,
                                  "mean_current_ripple_at_edges_A": mi["edge_ripple_mean_A"],
                                  "V_dc_ripple_pp_V": mi["V_dc_ripple_pp_V"]})
                        e["text"] = (
                            f"current ripple at the edges {si - rf:+.2f} W ({_pct(si, rf):+.3f} %, mean ripple / "
                            f"(2 I_pk/π) = {100 * pred_rip:+.3f} %; mean |i|-|i1| at "
                            f"turn-on {mi['edge_ripple_mean_A']['turn_on']:+.2f} A, turn-off "
                            f"{mi['edge_ripple_mean_A']['turn_off']:+.2f} A, recovery "
                            f"{mi['edge_ripple_mean_A']['recovery']:+.2f} A); DC-voltage ripple at the edges "
                            f"{rf - rfV:+.2f} W ({_pct(rf, rfV):+.3f} %, {mi['V_dc_ripple_pp_V']:.2f} V pk-pk); edge "
                            f"positions (pulse-position modulation of the edges by the duty, m = {mi['m']:.3f}, "
                            f"φ = {mi['phi_deg']:.1f}°, ω_e T_c = {2 * math.pi * f_e / f_c:.4f}) {rfV - a:+.2f} W "
                            f"({_pct(rfV, a):+.3f} %; closed form {100 * pred:+.3f} %)")
                elif comp == "motor":
                    d = dec["motor"]
                    e.update({"I_nonfundamental_rms_A": d["I_nonfundamental_rms_A"],
                              "copper_of_nonfundamental_W": d["copper_of_nonfundamental_W"]})
                    e["text"] = (f"3 R_s I_h² of the non-fundamental current "
                                 f"(I_h = {d['I_nonfundamental_rms_A']:.3f} A RMS): "
                                 f"{d['copper_of_nonfundamental_W']:+.3f} W")
                else:  # boost
                    d = dec["boost"]
                    if cat in ("T_cond", "D_cond"):
                        at = d[f"{cat}_at_measured_duty_W"]
                        e.update({"at_measured_duty_W": at, "duty_measured": d["duty_measured"],
                                  "duty_ideal": d["duty_ideal"]})
                        e["text"] = (f"duty {d['duty_measured']:.5f} measured vs 1 - V_fc/V_out = "
                                     f"{d['duty_ideal']:.5f} "
                                     f"(the R_boost I_L drop needs a longer on-time; the switches are ideal in the "
                                     f"circuit); formula at the measured duty "
                                     f"{at:.2f} W ({_pct(si, at):+.3f} % left)")
                    elif cat in ("T_sw", "D_rec"):
                        at = d[f"{cat}_at_measured_edges_W"]
                        e.update({"at_measured_edge_currents_W": at})
                        e["text"] = (f"edge currents measured {d['I_turn_on_measured_A']:.3f} / "
                                     f"{d['I_turn_off_measured_A']:.3f} A vs I ∓ ΔI/2 = "
                                     f"{d['I_turn_on_formula_A']:.3f} / {d['I_turn_off_formula_A']:.3f} A; formula at "
                                     f"the measured edge currents {at:.2f} W")
                    else:
                        e["text"] = (f"mean square of i_L measured {d['mean_square_measured_A2']:.1f} A² vs "
                                     f"I² + ΔI²/12 = {d['mean_square_formula_A2']:.1f} A²")
                e["above_1pct"] = bool(abs(e["difference_pct"]) > 1.0)
                ex[f"{comp}.{cat}"] = e
        out[name] = ex
    return out


# ---------------------------------------------------------------- speed sweep
def _reached(R, rel_T=5e-3, rel_P=1e-2):
    m = R["measured"]
    return bool(abs(m["torque_Nm"] / m["torque_ref_Nm"] - 1) < rel_T and abs(m["P_fc_W"] / m["P_fc_ref_W"] - 1) < rel_P)


def _sim_sweep(sc, speeds, point, dt, t_settle, n_periods, interleave):
    """Simulated conventional/dual total-loss ratio at a few speeds (torque: motor input = P_fc)."""
    an = ratio_sweep(sc, speeds, "physical")
    rows = []
    for n, T in zip(an["speed_rpm"], an["torque_Nm"]):
        op = sc.operating_point
        if point is not None and n == op.speed_rpm and abs(T / op.torque - 1) < 5e-4:
            R, reused = point, True
        else:
            s2 = sc.with_overrides({"operating_point.speed_rpm": n, "operating_point.torque": T})
            R, reused = fig6_point(s2, dt=dt, t_settle=t_settle, n_periods=n_periods, interleave=interleave), False
        c, d = R["conventional"], R["dual_inverter"]
        ok = _reached(c) and _reached(d)
        rows.append({
            "speed_rpm": n, "torque_Nm": T, "reached": ok, "reused_operating_point": reused,
            "torque_measured_Nm": {"conventional": c["measured"]["torque_Nm"],
                                   "dual_inverter": d["measured"]["torque_Nm"]},
            "P_fc_measured_W": {"conventional": c["measured"]["P_fc_W"], "dual_inverter": d["measured"]["P_fc_W"]},
            "total_simulated_W": {"conventional": c["total_simulated_W"], "dual_inverter": d["total_simulated_W"]},
            "total_analytic_W": {"conventional": c["total_analytic_W"], "dual_inverter": d["total_analytic_W"]},
            "ratio_simulated": c["total_simulated_W"] / d["total_simulated_W"],
            "ratio_analytic_consistent": c["total_analytic_W"] / d["total_analytic_W"],
            "modulation_index": {"conventional.inverter": c["measured"]["modulation_index"]["inverter"],
                                 **{f"dual_inverter.{k}": v for k, v in d["measured"]["modulation_index"].items()}},
        })
    return rows


def _sweep_json(sw):
    keep = ("P_fc_W", "speed_rpm", "torque_Nm", "ratio", "total_conventional_W", "total_dual_W", "m_fc", "m_bat",
            "m_conventional", "reachable", "readings", "paper_ratio_speeds_rpm", "max_reachable_rpm")
    return {k: sw[k] for k in keep}


# ---------------------------------------------------------------- outputs
def _figure(path, out, sc):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(15, 9.5), gridspec_kw={"width_ratios": [1.15, 1]})
    cols = (("analytic (consistent reading)", "C0", "analytic_W"), ("simulated", "C3", "simulated_W"),
            ("analytic (printed reading, nominal point)", "C7", "analytic_printed_W"))
    for j, name in enumerate(("conventional", "dual_inverter")):
        a = ax[0, j]
        keys = list(out[name]["simulated_W"])
        x = np.arange(len(keys))
        for k, (lab, col, key) in enumerate(cols):
            src = out[name] if key != "analytic_printed_W" else out["printed_reading"][name]
            vals = [src["analytic_W" if key == "analytic_printed_W" else key][q] for q in keys]
            a.bar(x + (k - 1) * 0.27, vals, 0.27, color=col, label=lab)
        a.set_yscale("log")
        a.set_xticks(x, [q.replace("inverter_", "inv ").replace("inverter", "inv").replace(".", "\n") for q in keys],
                     fontsize=8)
        a.set_ylabel("loss [W] (log scale)")
        tot_a, tot_s = out[name]["total_analytic_W"], out[name]["total_simulated_W"]
        a.set_title(f"{name.replace('_', ' ')}: total analytic {tot_a:.0f} W, simulated {tot_s:.0f} W "
                    f"({_pct(tot_s, tot_a):+.2f} %)", fontsize=10)
        a.grid(alpha=0.3, axis="y", which="both")
        a.legend(fontsize=8, loc="upper left")
    # component totals
    a = ax[1, 0]
    labels, va, vs, vp = [], [], [], []
    for name in ("conventional", "dual_inverter"):
        for comp, cats in SYSTEM_COMPONENTS[name].items():
            labels.append(f"{'conv' if name == 'conventional' else 'dual'}\n{comp}")
            va.append(sum(out[name]["analytic_W"][f"{comp}.{c}"] for c in cats))
            vs.append(sum(out[name]["simulated_W"][f"{comp}.{c}"] for c in cats))
            vp.append(sum(out["printed_reading"][name]["analytic_W"][f"{comp}.{c}"] for c in cats))
        labels.append(f"{'conv' if name == 'conventional' else 'dual'}\nTOTAL")
        va.append(out[name]["total_analytic_W"])
        vs.append(out[name]["total_simulated_W"])
        vp.append(out["printed_reading"][name]["total_analytic_W"])
    x = np.arange(len(labels))
    for k, (vals, (lab, col, _)) in enumerate(zip((va, vs, vp), cols)):
        a.bar(x + (k - 1) * 0.27, np.asarray(vals) / 1e3, 0.27, color=col, label=lab)
    a.set_xticks(x, labels, fontsize=8)
    a.set_ylabel("loss [kW]")
    tr = out["total_ratio"]
    a.set_title(f"component totals; conventional/dual = {tr['analytic']:.4f} analytic, {tr['simulated']:.4f} "
                f"simulated, {out['printed_reading']['total_ratio']:.4f} printed;\npaper: boosted system "
                f"45.93 % above the dual drive (ratio {PAPER_FIG6_RATIO})", fontsize=10)
    a.grid(alpha=0.3, axis="y")
    a.legend(fontsize=8)
    # sweep
    a = ax[1, 1]
    sw = out["sweep"]
    for key, lab, st in (("analytic_printed", "analytic, printed reading", "-"),
                         ("analytic_physical", "analytic, physical reading", "--")):
        n = np.asarray(sw[key]["speed_rpm"])
        rr = np.asarray(sw[key]["ratio"])
        reach = np.asarray(sw[key]["reachable"])
        a.plot(n, rr, st, color="C0", alpha=0.35, lw=1)
        a.plot(n[reach], rr[reach], st, color="C0", lw=2, label=lab + " (bold: dual reaches the point)")
    sim = [r for r in sw["simulated"] if r["reached"]]
    a.plot([r["speed_rpm"] for r in sim], [r["ratio_simulated"] for r in sim], "o", color="C3", ms=8,
           label="simulated")
    a.plot([r["speed_rpm"] for r in sim], [r["ratio_analytic_consistent"] for r in sim], "x", color="k", ms=8,
           label="analytic, consistent reading at the simulated points")
    a.axhline(PAPER_FIG6_RATIO, color="C2", ls=":", label="paper: 1.4593 (+45.93 %)")
    a.axvline(sc.operating_point.speed_rpm, color="0.6", lw=0.8)
    a.set_xlabel("motor speed [rpm]")
    a.set_ylabel("total loss conventional / dual [-]")
    a.set_title(f"ratio vs speed at P_fc = {sc.operating_point.P_fc / 1e3:.0f} kW (torque: motor input = P_fc)",
                fontsize=10)
    a.grid(alpha=0.3)
    a.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Fig. 6: analytic (eqs. 6–14) vs simulated losses at {sc.operating_point.P_fc / 1e3:.0f} kW FC "
                 f"power, "
                 f"{sc.operating_point.speed_rpm:.0f} rpm, {sc.operating_point.torque:.1f} N·m")
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)


def _write_csv(path, out):
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["system", "component", "category", "analytic_consistent_W", "simulated_W",
                    "analytic_printed_W", "difference_pct"])
        for name in ("conventional", "dual_inverter"):
            for key, si in out[name]["simulated_W"].items():
                comp, cat = key.split(".")
                a = out[name]["analytic_W"][key]
                w.writerow([name, comp, cat, f"{a:.6g}", f"{si:.6g}",
                            f"{out['printed_reading'][name]['analytic_W'][key]:.6g}", f"{_pct(si, a):.4f}"])
            w.writerow([name, "total", "", f"{out[name]['total_analytic_W']:.6g}",
                        f"{out[name]['total_simulated_W']:.6g}",
                        f"{out['printed_reading'][name]['total_analytic_W']:.6g}",
                        f"{_pct(out[name]['total_simulated_W'], out[name]['total_analytic_W']):.4f}"])


def _write_md(path, out):
    L = [f"# Fig. 6: analytic vs simulated losses at {out['operating_point']['P_fc_W'] / 1e3:.0f} kW FC power", "",
         f"Operating point: {out['operating_point']['speed_rpm']:.0f} rpm, "
         f"{out['operating_point']['torque_Nm']:.1f} N·m, "
         f"P_fc = {out['operating_point']['P_fc_W'] / 1e3:.0f} kW (scenario `[operating_point]`).", "",
         "Analytic column: eqs. 6–14 in the reading consistent with the simulated quantities — "
         + out["analytic_reading"]["description"], "",
         "| system | category | analytic [W] | simulated [W] | diff [%] | printed reading [W] |",
         "|---|---|---:|---:|---:|---:|"]
    for name in ("conventional", "dual_inverter"):
        for key, si in out[name]["simulated_W"].items():
            a = out[name]["analytic_W"][key]
            L.append(f"| {name} | {key} | {a:.2f} | {si:.2f} | {_pct(si, a):+.3f} | "
                     f"{out['printed_reading'][name]['analytic_W'][key]:.2f} |")
        a, si = out[name]["total_analytic_W"], out[name]["total_simulated_W"]
        L.append(f"| {name} | **total** | {a:.1f} | {si:.1f} | {_pct(si, a):+.3f} | "
                 f"{out['printed_reading'][name]['total_analytic_W']:.1f} |")
    tr = out["total_ratio"]
    L += ["", f"Total ratio conventional/dual: analytic {tr['analytic']:.4f}, simulated {tr['simulated']:.4f}, "
              f"printed reading {out['printed_reading']['total_ratio']:.4f}; paper {tr['paper']} (+45.93 %).", "",
          conclusion(out), "",
          "## Operating quantities (measured over the window)", ""]
    for name in ("conventional", "dual_inverter"):
        m = out["operating_point"][name]
        L.append(f"* {name}: torque {m['torque_Nm']:.3f} N·m, P_fc {m['P_fc_W']:.1f} W, V_fc {m['V_fc_V']:.2f} V, "
                 f"I_fc {m['I_fc_A']:.2f} A, I_pk {m['I_pk_A']:.2f} A; "
                 + ", ".join(f"{c}: m = {m['modulation_index'][c]:.4f}, cos φ = {m['cos_phi'][c]:.4f}, "
                             f"V_dc = {m['V_dc_V'][c]:.2f} V" for c in m["modulation_index"]))
    L += ["", "## Differences above 1 %, explained", ""]
    for name in ("conventional", "dual_inverter"):
        for key, e in out["explanations"][name].items():
            if e["above_1pct"]:
                L.append(f"* **{name} {key}** ({e['difference_pct']:+.3f} %): {e['text']}.")
    L += ["", "Edge positions: with a carrier of period T_c the up and down edges of a leg sit at "
              "k·T_c ∓ d·T_c/2, so the duty d = (1 + m sin(θ+φ))/2 modulates their density by ±d'·T_c/2. "
              "Summing |i| over the edges where a transistor takes the current over (the edges that also "
              "recover the opposite diode) gives (1 − ε) times the uniform sum of eqs. 8–9, "
              "ε = π·m·ω_e·T_c·sin φ/16; turn-off edges get (1 + ε). Hence D_rec changes by −ε and "
              "T_sw by ε·(E_off − E_on)/(E_on + E_off)" + _largest_edge_effect(out) + ".", "",
          "## Every category (decomposition)", ""]
    for name in ("conventional", "dual_inverter"):
        for key, e in out["explanations"][name].items():
            L.append(f"* {name} {key} ({e['difference_pct']:+.3f} %): {e['text']}.")
    sw = out["sweep"]
    p_fc_kW = out["operating_point"]["P_fc_W"] / 1e3
    L += ["", f"## Speed sweep at {p_fc_kW:.0f} kW FC power", "",
          "| speed [rpm] | torque [N·m] | reached | ratio simulated | ratio analytic (consistent) |",
          "|---:|---:|---|---:|---:|"]
    for r in sw["simulated"]:
        L.append(f"| {r['speed_rpm']:.0f} | {r['torque_Nm']:.1f} | {r['reached']} | {r['ratio_simulated']:.4f} | "
                 f"{r['ratio_analytic_consistent']:.4f} |")
    ap = sw["analytic_printed"]
    ra = np.asarray(ap.get("ratio", []), float)
    trend = ("rises with speed" if len(ra) > 1 and np.all(np.diff(ra) > 0) else
             "falls with speed" if len(ra) > 1 and np.all(np.diff(ra) < 0) else "varies with speed")
    xs, mr = ap.get("paper_ratio_speeds_rpm") or [], ap.get("max_reachable_rpm")
    cross = (f"crosses the paper's {tr['paper']} at {', '.join(f'{x:.0f}' for x in xs)} rpm" if xs else
             f"does not cross the paper's {tr['paper']} in the sweep")
    reach = (f"the dual drive reaches P_fc = {p_fc_kW:.0f} kW with both inverters in the linear range only up to "
             f"{mr:.0f} rpm" if mr is not None else
             f"at no speed of the sweep do both drives reach P_fc = {p_fc_kW:.0f} kW in the linear range")
    L += ["", f"Analytic (printed reading): the ratio {trend} and {cross}; {reach} (analytic). {sw['note']}", ""]
    write_text_atomic(path, "\n".join(L))


_READING = ("each inverter's own m and cos φ (positive-sequence fundamental of its pole voltages, reconstructed "
            "from the event record, against that of its output current) and its own measured mean DC voltage in "
            "eqs. 6–9; I_pk = measured fundamental peak of the phase current, copper loss 3 R_s (I_pk/√2)² "
            "(I_s read as RMS); boost at the measured mean inductor current and FC voltage, V_out = battery "
            "voltage, triangular ripple ('exact'). = PHYSICAL_READINGS (m_cos_phi='per_inverter', "
            "motor_current='rms', boost_ripple='exact') fed with measured quantities.")


#: bound of |simulated / analytic - 1| on each system's total loss and on the total
#: ratio within which the report calls simulation and eqs. 6-14 in agreement (the bound
#: tests/test_studies_fig6.py holds the converter totals to)
AGREE_REL = 0.02


def _largest_edge_effect(out):
    """The sentence end naming the inverter whose T_sw the edge positions move most."""
    best = None
    for name in ("conventional", "dual_inverter"):
        for key, e in out["explanations"].get(name, {}).items():
            if key.endswith(".T_sw") and "edge_position_predicted_pct" in e:
                if best is None or abs(e["edge_position_predicted_pct"]) > abs(best[2]["edge_position_predicted_pct"]):
                    best = (name, key.split(".")[0], e)
    if best is None:
        return ""
    name, comp, e = best
    return (f": largest for {name.replace('_', ' ')} {comp} ({e['f_c_Hz'] / 1e3:.0f} kHz, m = {e['m']:.3f}, "
            f"φ = {e['phi_deg']:.1f}°, E_off/E_on = {e['E_off_over_E_on']:.2f}: "
            f"{e['edge_position_predicted_pct']:+.3f} %)")


def agreement(out):
    """Whether this run's simulated losses agree with eqs. 6-14, from its own numbers.

    Parameters
    ----------
    out : dict
        The Fig. 6 document (:func:`run_fig6`): per system ``simulated_W``,
        ``analytic_W``, ``total_simulated_W``, ``total_analytic_W``, and ``total_ratio``.

    Returns
    -------
    dict
        ``bound_rel`` (:data:`AGREE_REL`); per system the total's difference
        ``total_pct`` and the largest category difference ``max_category_pct`` with its
        ``max_category``; ``ratio_pct`` (simulated against analytic total ratio); and
        ``agree``: every total and the ratio within the bound.
    """
    res = {"bound_rel": AGREE_REL}
    ok = True
    for name in ("conventional", "dual_inverter"):
        d = out[name]
        cats = {k: _pct(v, d["analytic_W"][k]) for k, v in d["simulated_W"].items()}
        # (a category the analytic model gives as 0 but the run does not is the worst)
        worst = max(cats, key=lambda k: math.inf if math.isnan(cats[k]) else abs(cats[k]))
        tot = _pct(d["total_simulated_W"], d["total_analytic_W"])
        res[name] = {"total_pct": tot, "max_category": worst, "max_category_pct": cats[worst]}
        ok &= bool(abs(tot) <= 100 * AGREE_REL)
    tr = out["total_ratio"]
    res["ratio_pct"] = _pct(tr["simulated"], tr["analytic"])
    res["agree"] = bool(ok and abs(res["ratio_pct"]) <= 100 * AGREE_REL)
    return res


def conclusion(out):
    """The Fig. 6 conclusion, worded from this run's numbers (:func:`agreement`, the sweep).

    Says that simulation and eqs. 6-14 agree only where they do; names the speed at
    which the analytic ratio meets the paper's only where the sweep finds one, and says
    the dual drive is beyond its linear range there only where the sweep says so.
    """
    ag = out.get("agreement") or agreement(out)
    tr = out["total_ratio"]
    c, d = ag["conventional"], ag["dual_inverter"]
    bound = 100 * ag["bound_rel"]
    nums = (f"totals {c['total_pct']:+.2f} % (conventional) and {d['total_pct']:+.2f} % (dual), ratio "
            f"{ag['ratio_pct']:+.2f} %")
    worst = max(math.inf if math.isnan(x) else abs(x) for x in (c["max_category_pct"], d["max_category_pct"]))
    cats = (f"every category within ±{worst:.2f} %" if worst <= bound else
            f"the largest category gaps {c['max_category']} {c['max_category_pct']:+.2f} % and {d['max_category']} "
            f"{d['max_category_pct']:+.2f} %, explained in fig6.md")
    if not ag["agree"]:
        return (f"The simulated and analytic totals do NOT agree at this point (bound ±{bound:.0f} %: {nums}; {cats}), "
                f"so the gap to the paper's {tr['paper']} cannot be put down to the operating point alone; look at "
                "the categories in fig6.md.")
    txt = (f"The simulated and analytic totals and their ratio agree within ±{bound:.0f} % ({nums}; {cats}), so the "
           f"gap between the ratio {tr['simulated']:.4f} and the paper's {tr['paper']} is not a model error")
    ap = out.get("sweep", {}).get("analytic_printed")
    if not ap or len(ap.get("ratio", [])) < 2:
        return txt + "."
    ra = np.asarray(ap["ratio"], float)
    rising = bool(np.all(np.diff(ra) > 0.0))
    p_fc = ap.get("P_fc_W", out.get("operating_point", {}).get("P_fc_W"))
    txt += (": the ratio depends on the operating point, which the paper does not give; "
            + ((f"at {p_fc / 1e3:.0f} kW FC power " if p_fc else "at constant FC power ") + "it rises with speed"
               if rising else "it varies with speed at constant FC power"))
    xs, mr = ap.get("paper_ratio_speeds_rpm") or [], ap.get("max_reachable_rpm")
    if xs:
        txt += f" and meets the paper's {tr['paper']} near {', '.join(f'{x:.0f}' for x in xs)} rpm (analytic)"
        if mr is not None and all(x > mr for x in xs):
            txt += (f", beyond the {mr:.0f} rpm up to which both drives deliver the FC power in the linear range "
                    "(m <= m_max)")
        elif mr is None:
            txt += ", and at no speed of the sweep do both drives deliver the FC power in the linear range"
    else:
        txt += f" and does not meet the paper's {tr['paper']} anywhere in the sweep"
    return txt + "."


def _sweep_note(sim_rows, ap, m_max):
    """The sweep's note, from its own rows: which speeds were reached, and the analytic
    linear-range limit of the dual drive."""
    reached = [f"{r['speed_rpm']:.0f}" for r in sim_rows if r["reached"]]
    missed = [f"{r['speed_rpm']:.0f}" for r in sim_rows if not r["reached"]]
    if not sim_rows:
        txt = "No simulated sweep was run (sweep_speeds_rpm empty)."
    else:
        txt = ("Simulated points: closed loop at the given speeds with the torque that makes the motor input equal "
               f"the FC power; reached at {', '.join(reached) or 'none of them'}"
               + (" rpm" if reached else "") + (f", not reached at {', '.join(missed)} rpm" if missed else "") + ".")
    mr = ap.get("max_reachable_rpm")
    if mr is None:
        return txt + (" The analytic sweep finds no speed where both drives deliver the FC power with every "
                      f"inverter within m_max = {m_max:g}.")
    sp = list(ap["speed_rpm"])
    if mr not in sp or not {"m_bat", "m_fc", "m_conventional"} <= set(ap):
        return txt + f" Analytic: both drives deliver the FC power within m_max = {m_max:g} up to {mr:.0f} rpm."
    k = sp.index(mr)
    txt += (f" Analytic: both drives deliver the FC power with every inverter within m_max = {m_max:g} up to "
            f"{mr:.0f} rpm (dual: battery-inverter m {ap['m_bat'][k]:.4f}, FC-inverter m {ap['m_fc'][k]:.4f}; "
            f"conventional m {ap['m_conventional'][k]:.4f} there)")
    if k + 1 < len(sp):
        txt += f"; at {sp[k + 1]:.0f} rpm battery m {ap['m_bat'][k + 1]:.4f}, FC m {ap['m_fc'][k + 1]:.4f}"
    return txt + "."


def run_fig6(out_dir, scenario=None, *, dt=1e-6, t_settle=None, n_periods=2, interleave=None,
             sweep_speeds_rpm=None, analytic_speeds_rpm=None, quick=False):
    """Fig. 6: simulate both systems at the 50 kW point, compare with eqs. 6–14, write the outputs.

    Writes ``fig6.png``, ``fig6.json``, ``fig6.csv`` and ``fig6.md`` into `out_dir`.

    Parameters
    ----------
    out_dir : path
    scenario : Scenario, optional
        Default: the bundled paper scenario.
    dt : float
        Fixed step [s].
    t_settle : dict or float, optional
        Settling time [s] before the measurement window (see :func:`fig6_point`).
    n_periods : int
        Minimum number of electrical periods measured (raised to the first whole number of steps).
    interleave : bool, optional
        Dual drive carrier arrangement; default the scenario's ``switching_model.interleave``.
    sweep_speeds_rpm : sequence of float, optional
        Speeds [rpm] of the simulated ratio sweep at the scenario's FC power (torque such that the
        motor input equals it); the scenario's own speed reuses the main point.  Empty: no sweep.
        Default 1000/1500/1600 rpm, where the battery inverter keeps a margin: at 1700-1750 rpm
        its analytic modulation index is 0.994-0.999, and from ~1800 rpm the controller's chord
        split holds it at its limit (1.0; in closed loop the drive still reaches the point up to
        ~1875 rpm, torque within 0.02 %, with no margin for transients and the PWM ripple).
    analytic_speeds_rpm : sequence of float, optional
        Speeds [rpm] of the analytic sweep (:func:`ratio_sweep`); default 250–3000 rpm.
    quick : bool
        Shorter settling (0.02 s / 0.05 s unless ``t_settle`` is given) and, unless
        ``sweep_speeds_rpm`` is given, the simulated sweep at the scenario's speed only.

    Returns
    -------
    dict
        The JSON document.
    """
    sc = load_scenario() if scenario is None else scenario
    interleave = sc.switching_model.interleave if interleave is None else bool(interleave)
    os.makedirs(out_dir, exist_ok=True)
    if quick and t_settle is None:
        t_settle = {"conventional": 0.02, "dual_inverter": 0.05}
    if sweep_speeds_rpm is None:
        sweep_speeds_rpm = (sc.operating_point.speed_rpm,) if quick else (1000.0, 1500.0, 1600.0)
    res = fig6_point(sc, dt=dt, t_settle=t_settle, n_periods=n_periods, interleave=interleave)
    out = {}
    for name in ("conventional", "dual_inverter"):
        R = res[name]
        out[name] = {"analytic_W": _flat(R["analytic_W"]), "simulated_W": _flat(R["simulated_W"]),
                     "total_analytic_W": R["total_analytic_W"], "total_simulated_W": R["total_simulated_W"]}
    c, d = out["conventional"], out["dual_inverter"]
    out["total_ratio"] = {"analytic": c["total_analytic_W"] / d["total_analytic_W"],
                          "simulated": c["total_simulated_W"] / d["total_simulated_W"], "paper": PAPER_FIG6_RATIO}
    op = sc.operating_point
    mc, md = res["conventional"]["measured"], res["dual_inverter"]["measured"]
    keep = ("torque_Nm", "V_fc_V", "I_fc_A", "P_fc_W", "I_pk_A", "I_s_rms_A", "i_d_A", "i_q_A", "modulation_index",
            "cos_phi", "V_dc_V", "window_s", "periods", "energy_audit_relative_residual")
    out["operating_point"] = {
        "speed_rpm": op.speed_rpm, "torque_Nm": op.torque, "P_fc_W": op.P_fc,
        "modulation_index": {"conventional.inverter": mc["modulation_index"]["inverter"],
                             "dual_inverter.inverter_fc": md["modulation_index"]["inverter_fc"],
                             "dual_inverter.inverter_bat": md["modulation_index"]["inverter_bat"]},
        "conventional": {**{k: mc[k] for k in keep}, "boost": mc["boost"]},
        "dual_inverter": {k: md[k] for k in keep},
    }
    out["analytic_reading"] = {"name": "consistent", "description": _READING,
                               "readings": {"m_cos_phi": "per_inverter", "motor_current": "rms",
                                            "boost_ripple": "exact"}}
    pr = {}
    for name in ("conventional", "dual_inverter"):
        pr[name] = {"analytic_W": _flat(res[name]["analytic_printed_W"]),
                    "total_analytic_W": res[name]["total_analytic_printed_W"]}
    pr["total_ratio"] = pr["conventional"]["total_analytic_W"] / pr["dual_inverter"]["total_analytic_W"]
    pr["operating_point"] = res["printed_reading_point"]
    pr["description"] = ("eqs. 6-14 as printed (motor m cos φ for both dual inverters, boost at the mean FC current, "
                         "I_s RMS) at the scenario's nominal point (analytic_point_losses(scenario, 'printed'))")
    out["printed_reading"] = pr
    out["explanations"] = _explain(res, sc)
    out["agreement"] = agreement(out)
    out["explanations"]["fc_power"] = {
        "P_fc_measured_W": {"conventional": mc["P_fc_W"], "dual_inverter": md["P_fc_W"]},
        "text": (f"dual drive: the FC-power trim regulates its sampled estimate; the true mean FC power is "
                 f"{md['P_fc_W']:.0f} W ({_pct(md['P_fc_W'], op.P_fc):+.2f} % of {op.P_fc:.0f} W); conventional "
                 f"{mc['P_fc_W']:.0f} W ({_pct(mc['P_fc_W'], op.P_fc):+.3f} %). The analytic column uses the measured "
                 "quantities, so this does not enter the comparison.")}
    an_n = (np.arange(250.0, 3000.0 + 1e-9, 125.0) if analytic_speeds_rpm is None
            else np.asarray(analytic_speeds_rpm, dtype=float))
    sim_rows = _sim_sweep(sc, list(sweep_speeds_rpm), res, dt, t_settle, n_periods, interleave) \
        if len(sweep_speeds_rpm) else []
    out["sweep"] = {
        "P_fc_W": op.P_fc,
        "analytic_printed": _sweep_json(ratio_sweep(sc, an_n, "printed")),
        "analytic_physical": _sweep_json(ratio_sweep(sc, an_n, "physical")),
        "simulated": sim_rows,
        "paper_ratio": PAPER_FIG6_RATIO,
    }
    out["sweep"]["note"] = _sweep_note(sim_rows, out["sweep"]["analytic_printed"], sc.converters.m_max)
    out["explanations"]["total_ratio"] = {
        "text": (f"simulated {out['total_ratio']['simulated']:.4f} vs analytic {out['total_ratio']['analytic']:.4f} "
                 f"(consistent) / {pr['total_ratio']:.4f} (printed). " + conclusion(out))}
    out["settings"] = {"dt_s": dt, "t_settle_s": t_settle if t_settle is not None else {"conventional": 0.03,
                                                                                         "dual_inverter": 0.10},
                       "n_periods_min": n_periods, "interleave": interleave, "quick": quick}
    _figure(os.path.join(out_dir, "fig6.png"), out, sc)
    _write_csv(os.path.join(out_dir, "fig6.csv"), out)
    _write_md(os.path.join(out_dir, "fig6.md"), out)
    write_json_atomic(os.path.join(out_dir, "fig6.json"), out, indent=2)
    return out
