"""Fig. 5: steady-state motor phase voltage and current of both drivetrains at 50 kW FC power.

Conventional: phase voltage from the inverter switch node to the motor neutral.
Dual inverter: voltage across the phase winding (``v_as`` of the paper's Fig. 1).
Both systems run closed loop (:mod:`pwlsim.studies._systems`); the measurements
are taken over whole electrical periods after the controllers have settled.
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from .._atomic import atomic_path, savefig_atomic, write_json_atomic
from .._simulate import simulate
from ..machines import dq_transform, pmsm_torque
from ..scenario import load_scenario
from ._systems import build_conventional, build_dual_inverter

__all__ = ["run_fig5", "phase_metrics", "count_levels"]

PAPER_LEVELS = {"conventional": 5, "dual_inverter": 9}


def count_levels(v, tol, min_share=2e-3):
    """Distinct levels of a piecewise-constant waveform sampled on a grid.

    Sorted samples are split where consecutive values differ by more than ``tol``
    [V]; clusters holding less than ``min_share`` of the samples (edge transients)
    are ignored. Returns (count, level centres).
    """
    s = np.sort(np.asarray(v))
    cuts = np.flatnonzero(np.diff(s) > tol) + 1
    groups = np.split(s, cuts)
    keep = [g for g in groups if len(g) >= min_share * len(s)]
    return len(keep), [float(np.mean(g)) for g in keep]


def phase_metrics(t, i, f_e):
    """Fundamental peak [A] and ripple RMS [A] of a current over whole periods of f_e."""
    T = 1.0 / f_e
    n_per = int(np.floor((t[-1] - t[0]) / T + 1e-9))
    sel = t >= t[-1] - n_per * T - 1e-12
    tt, ii = t[sel][1:], i[sel][1:]  # half-open window (t_end - nT, t_end]
    w = 2 * np.pi * f_e
    c = 2 * np.mean(ii * np.exp(-1j * w * tt))
    fund = np.real(c * np.exp(1j * w * tt))
    ripple = ii - np.mean(ii) - fund
    return float(abs(c)), float(np.sqrt(np.mean(ripple**2))), n_per


def _run(system, t_end, dt, n_periods):
    r = simulate(system.circuit, t_end=t_end, dt=dt, controls=system.controls,
                 probes=[system.v_phase_probe, "V(fc)" if system.name == "conventional" else "V(pf)"])
    f_e = system.machine.omega_e / (2 * np.pi)
    sel = r.t >= r.t[-1] - n_periods / f_e - 1e-12
    t = r.t[sel]
    v = r[system.v_phase_probe][sel]
    i_a = r[f"I({system.machine.name}.La)"][sel]
    i_b = r[f"I({system.machine.name}.Lb)"][sel]
    i_c = r[f"I({system.machine.name}.Lc)"][sel]
    v_fc = r["V(fc)" if system.name == "conventional" else "V(pf)"][sel]
    i_fc = r["I(Dfc)"][sel]
    i1, irip, nper = phase_metrics(t, i_a, f_e)
    i_d, i_q = dq_transform(system.machine.theta(t), i_a, i_b, i_c)
    torque = float(np.mean(pmsm_torque(system.machine.motor, i_d, i_q)))
    p_fc = float(np.mean(v_fc * i_fc))
    tol = 0.03 * float(np.max(np.abs(v))) / 3
    n_lev, levels = count_levels(v, tol)
    return r, dict(t=t, v=v, i=i_a), {
        "voltage_levels": n_lev,
        "level_values_V": levels,
        "i_fundamental_A": i1,
        "i_ripple_rms_A": irip,
        "p_fc_W": p_fc,
        "f_sw_Hz": system.f_sw,
        "torque_Nm": torque,
        "i_d_A": float(np.mean(i_d)),
        "i_q_A": float(np.mean(i_q)),
        "periods_measured": nper,
        "energy_audit_relative_residual": r.energy["relative_residual"],
        "paper_voltage_levels": PAPER_LEVELS[system.name],
    }


def run_fig5(out_dir, scenario=None, t_end=0.05, dt=1e-6, n_periods=2, interleave=None):
    """Simulate both systems at the 50 kW point and write fig5.png, fig5.h5 and fig5.json.

    `interleave` (dual drive: battery carrier shifted half a period) defaults to the
    scenario's ``switching_model.interleave``.

    Returns the JSON dictionary.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = scenario or load_scenario()
    interleave = sc.switching_model.interleave if interleave is None else bool(interleave)
    os.makedirs(out_dir, exist_ok=True)
    systems = [build_conventional(sc), build_dual_inverter(sc, interleave=interleave)]
    out = {}
    wave = {}
    for s in systems:
        _, wave[s.name], out[s.name] = _run(s, t_end, dt, n_periods)
        out[s.name]["torque_ref_Nm"] = sc.operating_point.torque
    out["ripple_ratio"] = out["dual_inverter"]["i_ripple_rms_A"] / out["conventional"]["i_ripple_rms_A"]
    out["operating_point"] = {"speed_rpm": sc.operating_point.speed_rpm, "torque_Nm": sc.operating_point.torque,
                              "P_fc_W": sc.operating_point.P_fc}
    out["carrier_arrangement"] = "dual: both inverters 10 kHz, battery carrier shifted half a period" if interleave \
        else "dual: both inverters 10 kHz, carriers in phase"
    out["settings"] = {"t_end_s": t_end, "dt_s": dt, "periods_measured": n_periods}
    fig, ax = plt.subplots(2, 2, sharex="col", figsize=(11, 6))
    for j, s in enumerate(systems):
        w = wave[s.name]
        tm = (w["t"] - w["t"][0]) * 1e3
        ax[0, j].plot(tm, w["v"], lw=0.5)
        ax[0, j].set_title(f"{s.name.replace('_', ' ')}: {out[s.name]['voltage_levels']} levels "
                           f"(paper: {PAPER_LEVELS[s.name]})")
        ax[0, j].set_ylabel("phase voltage [V]")
        ax[1, j].plot(tm, w["i"], lw=0.7, color="C1", label="i_a")
        ax[1, j].set_ylabel("phase current [A]")
        ax[1, j].set_xlabel("time [ms]")
        ax[1, j].legend(loc="upper right")
        for a in ax[:, j]:
            a.grid(alpha=0.3)
    fig.suptitle(f"Fig. 5: motor phase voltage and current at {sc.operating_point.P_fc / 1e3:.0f} kW FC power "
                 f"({sc.operating_point.speed_rpm:.0f} rpm); ripple ratio dual/conventional = {out['ripple_ratio']:.2f}")
    fig.tight_layout()
    savefig_atomic(fig, os.path.join(out_dir, "fig5.png"), dpi=120)
    plt.close(fig)
    h5 = os.path.join(out_dir, "fig5.h5")
    with atomic_path(h5) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["description"] = "Fig. 5 waveforms over the measurement window"
        for name, w in wave.items():
            g = f.create_group(name)
            for k, unit in (("t", "s"), ("v", "V"), ("i", "A")):
                g.create_dataset(k, data=w[k], compression="gzip")
                g[k].attrs["unit"] = unit
    write_json_atomic(os.path.join(out_dir, "fig5.json"), out, indent=2)
    return out
