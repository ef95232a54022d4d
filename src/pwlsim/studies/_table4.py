r"""Table 4 of the paper (drive-cycle energy efficiency, eq. 19), analytic tier.

:func:`run_table4` writes ``table4.json`` and ``table4.md``: the scenario's default
table (printed reading) beside the paper's, a table over the named readings, the
full factorial of readings × FC-limit policy, a sensitivity table over every
assumption, diagnostics (loss scale needed, one non-printed hypothesis), and a plain
statement for each of the four numbers.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from .._atomic import write_json_atomic, write_text_atomic
from .._errors import ParameterError
from ..scenario import PHYSICAL_READINGS, READING_OPTIONS, Readings, Scenario, load_scenario
from ._cycle import SYSTEMS, CycleResult, eq19_efficiency, run_cycle

__all__ = ["PAPER_TABLE4", "run_table4", "table4_numbers", "SENSITIVITY"]

#: Table 4 of the paper [%].
PAPER_TABLE4 = {"highway": {"dual_inverter": 94.62, "conventional": 89.35},
                "urban": {"dual_inverter": 83.44, "conventional": 73.31}}
CYCLES = ("highway", "urban")
_LOSS_READINGS = ("motor_current", "m_cos_phi", "boost_ripple", "acceleration")
_EQ19_READINGS = ("copper_in_eq19", "braking_output")
_LABEL = {"dual_inverter": "dual", "conventional": "conv."}

#: Sensitivity ranges: label → (list of (value label, overrides)).
SENSITIVITY = {
    "supervisor.P_min [kW]": [(f"{v / 1e3:g}", {"supervisor.P_min": v}) for v in (0.0, 1750.0, 3500.0, 7000.0, 10500.0)],
    "supervisor.tau_f [s]": [(f"{v:g}", {"supervisor.tau_f": v}) for v in (1.0, 2.0, 5.0, 10.0, 20.0)],
    "supervisor.dP_max [kW/s]": [(f"{v / 1e3:g}", {"supervisor.dP_max": v}) for v in (2e3, 5e3, 10e3, 20e3, 70e3)],
    "FC curve scale (N_cell/400)": [(f"{n / 400:.3g}", {"fuel_cell.N_cell": n}) for n in (340, 370, 400, 430, 460)],
    "battery R_int dual/conv. [Ohm]": [(f"{a:g}/{b:g}", {"battery.R_int_dual": a, "battery.R_int_conventional": b})
                                       for a, b in ((0.0, 0.0), (0.05, 0.1), (0.1, 0.2), (0.2, 0.4))],
    "supervisor.demand": [(v, {"supervisor.demand": v}) for v in ("motor_electrical", "mechanical", "fc_capability")],
    "supervisor.fc_limited": [(v, {"supervisor.fc_limited": v}) for v in ("curtail", "inject")],
    "FC-constrained operation": [("curtail (default)", {}),
                                 ("inject + fc_capability", {"supervisor.fc_limited": "inject",
                                                             "supervisor.demand": "fc_capability"}),
                                 ("inject + motor_electrical", {"supervisor.fc_limited": "inject",
                                                                "supervisor.demand": "motor_electrical"})],
    "converters.m_max": [(f"{v:g}", {"converters.m_max": v}) for v in (1.0, 1.15)],
    "vehicle.rho_air [kg/m^3]": [(f"{v:g}", {"vehicle.rho_air": v}) for v in (1.18, 1.225, 1.29)],
}


def _eta_table(results: dict, copper=None, braking=None) -> dict:
    return {c: {s: 100.0 * results[c].efficiency(s, copper, braking)["eta"] for s in SYSTEMS} for c in CYCLES}


def table4_numbers(scenario: Scenario | None = None, readings: Readings | None = None) -> dict:
    """The four Table 4 efficiencies [%] for a scenario and readings (default: the scenario's)."""
    sc = load_scenario() if scenario is None else scenario
    res = {c: run_cycle(sc, c, readings) for c in CYCLES}
    return _eta_table(res)


def _diff(tab):
    return {c: {s: tab[c][s] - PAPER_TABLE4[c][s] for s in SYSTEMS} for c in CYCLES}


def _fmt(x, nd=2):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def _scaled_eta(r: CycleResult, system: str, scale: dict) -> float:
    """Eq. 19 with loss categories scaled (post hoc: the operating point is kept).

    ``scale`` maps a category (``"T_sw"``: every component's) or a ``(component,
    category)`` pair (that component's only; it takes precedence) to its factor.
    """
    S = r[system]
    P_loss = sum(scale.get((comp, q), scale.get(q, 1.0)) * v for comp, d in S.losses.items() for q, v in d.items())
    P_cu = scale.get("copper", 1.0) * S.P_cu
    return 100.0 * eq19_efficiency(r.P_ac, r.P_ac + P_loss, P_loss, P_cu, r.weights,
                                   r.readings.copper_in_eq19, r.readings.braking_output)["eta"]


def _no_pi_scale(S) -> dict:
    """Factors that drop the 1/pi of eqs. 8-9: pi on the inverters' T_sw and D_rec only
    (the boost's switching terms are no sinusoidal average and have no 1/pi)."""
    return {(comp, q): math.pi for comp in S.losses if comp.startswith("inverter") for q in ("T_sw", "D_rec")}


def _scale_needed(r: CycleResult, system: str, categories, eta_target: float, k_max: float = 100.0):
    """The factor on the loss categories (and "copper") that gives eq. 19 ``eta_target`` [%]
    (None if no factor in [0, k_max] does): :func:`_scaled_eta` solved for it."""
    from scipy.optimize import brentq

    def f(k):
        return _scaled_eta(r, system, dict.fromkeys(categories, k)) - eta_target

    lo, hi = f(0.0), f(k_max)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo * hi > 0.0:
        return None
    return float(brentq(f, 0.0, k_max, xtol=1e-12, rtol=1e-12))


def _reading_label(rd: Readings, policy: str, default: Readings, default_policy: str) -> str:
    parts = [f"{k}={v}" for k, v in rd.to_dict().items() if v != getattr(default, k)]
    if policy != default_policy:
        parts.append(f"fc_limited={policy}")
    return ", ".join(parts) if parts else "printed (default)"


def run_table4(out_dir, scenario: Scenario | None = None, tier: str = "analytic", **loss_map_options) -> dict:
    """Compute Table 4 and write ``table4.json`` and ``table4.md`` into `out_dir`.

    Parameters
    ----------
    out_dir : path-like
        Output folder (created).
    scenario : Scenario, optional
        Default: the bundled paper scenario.
    tier : {"analytic", "loss_map", "switching"}
        ``"loss_map"``: tier (b), drivetrain losses from simulated loss maps beside the
        analytic tier (:func:`pwlsim.studies._lossmap.run_table4_loss_map`, which
        takes the `loss_map_options`: ``loss_map``, ``grid``, ``cache_dir``,
        ``scheduler``, ``progress``, ``settings``; its return value is documented there).
        ``"switching"``: both drivetrains over both cycles at switching level, in
        parallel, beside the analytic tier over the same windows
        (:func:`pwlsim.studies._table4_switching.run_table4_switching`, which takes
        ``t_end``, ``dt``, ``scheduler``, ``specialise``, ``systems``, ``progress``,
        and writes ``table4_switching.json`` / ``.md``; its return value is documented
        there).

    Returns
    -------
    dict
        The content of ``table4.json``: ``highway``/``urban`` → ``{"dual_inverter",
        "conventional"}`` [%], ``paper``, ``tier``, ``assumptions``,
        ``energy_per_km_Wh``, and ``readings``, ``readings_table``, ``factorial`` (loss
        readings × dv/dt method × eq. 19 readings × FC-limit policy),
        ``sensitivity``, ``diagnostics``, ``flags``, ``statements``.
    """
    if tier == "loss_map":
        from ._lossmap import run_table4_loss_map

        return run_table4_loss_map(out_dir, load_scenario() if scenario is None else scenario, **loss_map_options)
    if tier == "switching":
        from ._table4_switching import run_table4_switching

        bad = sorted(set(loss_map_options) - {"t_end", "dt", "scheduler", "specialise", "systems", "progress"})
        if bad:
            raise ParameterError(f"run_table4: {bad[0]!r} is not an option of tier='switching' (t_end, dt, "
                                 "scheduler, specialise, systems, progress)")
        return run_table4_switching(out_dir, scenario, **loss_map_options)
    if tier != "analytic":
        raise ParameterError(f"run_table4: tier must be 'analytic', 'loss_map' or 'switching', got {tier!r}")
    if loss_map_options:
        raise ParameterError(f"run_table4: {sorted(loss_map_options)[0]!r} applies only to tier='loss_map' "
                             "or 'switching'")
    sc = load_scenario() if scenario is None else scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    default_rd = sc.readings
    default_policy = sc.supervisor.fc_limited
    other_policy = "inject" if default_policy == "curtail" else "curtail"
    scenarios = {default_policy: sc, other_policy: sc.with_overrides({"supervisor.fc_limited": other_policy})}

    # ---------------------------------------------------------------- factorial (loss readings x policy)
    cache: dict = {}

    def results(policy, rd):
        key = (policy, tuple(rd.to_dict().items()))
        if key not in cache:
            cache[key] = {c: run_cycle(scenarios[policy], c, rd) for c in CYCLES}
        return cache[key]

    base = results(default_policy, default_rd)
    default_tab = _eta_table(base)
    factorial = []
    for policy in (default_policy, other_policy):
        for combo in itertools.product(*(READING_OPTIONS[k] for k in _LOSS_READINGS)):
            rd_loss = default_rd.replace(**dict(zip(_LOSS_READINGS, combo)))
            res = results(policy, rd_loss)
            for cu, bo in itertools.product(*(READING_OPTIONS[k] for k in _EQ19_READINGS)):
                rd = rd_loss.replace(copper_in_eq19=cu, braking_output=bo)
                factorial.append({"fc_limited": policy, "readings": rd.to_dict(),
                                  "label": _reading_label(rd, policy, default_rd, default_policy),
                                  "eta": _eta_table(res, cu, bo)})

    # ---------------------------------------------------------------- named readings table
    rows = [("printed (default)", default_rd, default_policy)]
    for k, opts in READING_OPTIONS.items():
        for o in opts:
            if o != getattr(default_rd, k):
                rows.append((f"{k}={o}", default_rd.replace(**{k: o}), default_policy))
    rows.append(("physical (all physical readings)", PHYSICAL_READINGS, default_policy))
    rows.append((f"physical + fc_limited={other_policy}", PHYSICAL_READINGS, other_policy))
    readings_table = []
    for label, rd, policy in rows:
        res = results(policy, rd.replace(copper_in_eq19=default_rd.copper_in_eq19,
                                         braking_output=default_rd.braking_output))
        tab = _eta_table(res, rd.copper_in_eq19, rd.braking_output)
        readings_table.append({"label": label, "readings": rd.to_dict(), "fc_limited": policy, "eta": tab,
                               "delta_vs_default": {c: {s: tab[c][s] - default_tab[c][s] for s in SYSTEMS}
                                                    for c in CYCLES}})

    # ---------------------------------------------------------------- sensitivity
    sensitivity = []
    for name, values in SENSITIVITY.items():
        for vlabel, ov in values:
            if all(sc._lookup(k) == v for k, v in ov.items()):
                tab = default_tab  # the default value: no re-run
            else:
                sc_v = sc.with_overrides(ov, check_operating_point=False)
                tab = _eta_table({c: run_cycle(sc_v, c, default_rd) for c in CYCLES})
            sensitivity.append({"assumption": name, "value": vlabel, "overrides": ov, "eta": tab,
                                "delta_vs_default": {c: {s: tab[c][s] - default_tab[c][s] for s in SYSTEMS}
                                                     for c in CYCLES}})

    # ---------------------------------------------------------------- diagnostics
    diag = {"loss_scale_needed": {}, "switching_scale_needed": {}, "no_pi_in_eqs_8_9": {}}
    for c in CYCLES:
        diag["loss_scale_needed"][c], diag["switching_scale_needed"][c], diag["no_pi_in_eqs_8_9"][c] = {}, {}, {}
        for s in SYSTEMS:
            e = base[c].efficiency(s)
            L = e["E_loss_inv"] + e["E_loss_motor"]
            cats = {q for d in base[c][s].losses.values() for q in d}
            # the factors solved on eq. 19 itself: under the printed braking reading its
            # output holds the braking power P_ac + P_loss, which the scaled losses change too
            k = _scale_needed(base[c], s, cats | {"copper"}, PAPER_TABLE4[c][s])
            diag["loss_scale_needed"][c][s] = k
            diag["switching_scale_needed"][c][s] = _scale_needed(base[c], s, {"T_sw", "D_rec"}, PAPER_TABLE4[c][s])
            diag["no_pi_in_eqs_8_9"][c][s] = _scaled_eta(base[c], s, _no_pi_scale(base[c][s]))
            diag.setdefault("extra_loss_needed_Wh", {}).setdefault(c, {})[s] = (
                (k - 1.0) * L / 3600.0 if k is not None else None)
    diag["loss_energy_Wh"] = {c: {s: {k[7:] if k.startswith("E_loss_") else k: v / 3600.0
                                      for k, v in base[c].energies(s).items()
                                      if k.startswith("E_loss_") or k in ("E_cu",)}
                                  for s in SYSTEMS} for c in CYCLES}
    # where the energy came from: eq. 19 counts FC and battery energy alike, and the two
    # drivetrains end the cycle at different battery charge
    diag["source_energy_Wh"] = {c: {s: {k: base[c].energies(s)[k] / 3600.0 for k in ("E_fc", "E_bat")}
                                    for s in SYSTEMS} for c in CYCLES}
    diag["eq19_energies_Wh"] = {c: {s: {k: v / 3600.0 for k, v in base[c].efficiency(s).items() if k != "eta"}
                                    for s in SYSTEMS} for c in CYCLES}

    # ---------------------------------------------------------------- statements
    statements = _statements(default_tab, factorial, readings_table, sensitivity, diag)

    energy = {c: {s: base[c].energies(s)["per_km_Wh"] for s in SYSTEMS} for c in CYCLES}
    flags = {c: {s: base[c].flag_summary(s) for s in SYSTEMS} for c in CYCLES}
    doc = {
        "highway": default_tab["highway"], "urban": default_tab["urban"], "paper": PAPER_TABLE4,
        "tier": "analytic", "assumptions": sc.assumptions(), "energy_per_km_Wh": energy,
        "scenario": sc.to_dict(), "readings": default_rd.to_dict(), "fc_limited": default_policy,
        "difference_pp": _diff(default_tab),
        "improvement_pp": {c: default_tab[c]["dual_inverter"] - default_tab[c]["conventional"] for c in CYCLES},
        "paper_improvement_pp": {c: PAPER_TABLE4[c]["dual_inverter"] - PAPER_TABLE4[c]["conventional"]
                                 for c in CYCLES},
        "readings_table": readings_table, "factorial": factorial, "sensitivity": sensitivity,
        "diagnostics": diag, "flags": flags, "statements": statements,
        "residual_W": {c: {s: base[c][s].residual for s in SYSTEMS} for c in CYCLES},
    }
    write_json_atomic(out / "table4.json", doc, indent=2, default=_json_default)
    write_text_atomic(out / "table4.md", _markdown(doc, sc))
    return doc


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _statements(default_tab, factorial, readings_table, sensitivity, diag) -> dict:
    out = {}
    single = {r["label"]: r for r in readings_table}
    for c in CYCLES:
        out[c] = {}
        for s in SYSTEMS:
            paper = PAPER_TABLE4[c][s]
            ours = default_tab[c][s]
            d = ours - paper
            within = [f for f in factorial if abs(f["eta"][c][s] - paper) <= 1.0]
            best = min(factorial, key=lambda f: abs(f["eta"][c][s] - paper))
            lo = min(f["eta"][c][s] for f in factorial)
            hi = max(f["eta"][c][s] for f in factorial)
            effects = sorted(((r["label"], r["delta_vs_default"][c][s]) for r in readings_table
                              if r["label"] != "printed (default)"), key=lambda x: x[1])
            eff_txt = "; ".join(f"{lab} {dv:+.2f} pp" for lab, dv in effects if abs(dv) >= 0.05)
            sens = [r for r in sensitivity if "fc_limited" not in r["assumption"]
                    and "FC-constrained" not in r["assumption"]]
            s_max = max(sens, key=lambda r: abs(r["delta_vs_default"][c][s]))
            sens_txt = (f"The assumptions of the sensitivity table (other than the FC-limit policy) move it by "
                        f"at most {s_max['delta_vs_default'][c][s]:+.2f} pp ({s_max['assumption']} = "
                        f"{s_max['value']}).")
            txt = [f"Paper {paper:.2f} %, analytic {ours:.2f} % under the printed reading "
                   f"(difference {d:+.2f} pp)."]
            if abs(d) <= 1.0:
                txt.append("Reproduced within 1 pp under the printed reading.")
            if within:
                labs = []
                for f in sorted(within, key=lambda f: abs(f["eta"][c][s] - paper)):  # closest first
                    if f["label"] not in labs:
                        labs.append(f["label"])
                shown = "; ".join(labs[:6]) + (f"; … ({len(labs)} in all)" if len(labs) > 6 else "")
                txt.append(f"Within 1 pp under {len(labs)} of {len(factorial)} reading/policy combinations "
                           f"(closest first, with its value): {best['label']} {best['eta'][c][s]:.2f} %; {shown}.")
            else:
                txt.append(f"No reading of the printed equations reaches it: over all {len(factorial)} "
                           f"reading/policy combinations the analytic value spans {lo:.2f}–{hi:.2f} %, the "
                           f"closest ({best['label']}) is {best['eta'][c][s]:.2f} % "
                           f"({best['eta'][c][s] - paper:+.2f} pp). The printed equations cannot give the "
                           f"printed number with this scenario.")
            txt.append(f"Readings changed one at a time from the printed one ('physical' = all at once): "
                       f"{eff_txt or 'none moves it by 0.05 pp'}.")
            txt.append(sens_txt)
            k = diag["loss_scale_needed"][c][s]
            ksw = diag["switching_scale_needed"][c][s]
            extra = diag["extra_loss_needed_Wh"][c][s]
            if k is None:
                txt.append("No factor on the losses (0-100) gives the paper's value.")
            else:
                txt.append(f"The paper's value needs {extra:+.0f} Wh of loss over the cycle, i.e. all losses x{k:.2f}"
                           + (f" or switching losses x{ksw:.2f}" if ksw is not None and ksw > 0 else "") + ".")
            srcs = diag.get("source_energy_Wh", {}).get(c, {})
            src = srcs.get(s)
            if src:
                e_bat, e_fc = src["E_bat"], src["E_fc"]
                others = [srcs[o]["E_bat"] for o in SYSTEMS if o != s and o in srcs]
                same = all(abs(e - e_bat) <= 0.5 + 1e-3 * max(abs(e), abs(e_bat)) for e in others)
                txt.append(f"Sources over the cycle: FC {e_fc:.0f} Wh, battery {e_bat:+.0f} Wh net "
                           + ("(discharged" if e_bat > 0 else "(charged") + f" by {abs(e_bat):.0f} Wh); eq. 19 counts "
                           "both alike"
                           + ("" if not others else
                              ", and the two drivetrains end the cycle at the same battery charge." if same else
                              ", and the two drivetrains do not end the cycle at the same battery charge ("
                              + ", ".join(f"{e:+.0f} Wh" for e in others) + " for the other)."))
            npi = diag["no_pi_in_eqs_8_9"][c][s]
            txt.append(f"Diagnostic (not a reading of the printed eqs.): switching energy at the peak current "
                       f"every period (eqs. 8-9 without 1/pi, i.e. the inverters' switching x pi) gives {npi:.2f} % "
                       f"({npi - paper:+.2f} pp).")
            out[c][s] = {"paper": paper, "analytic": ours, "difference_pp": d,
                         "within_1pp_printed": abs(d) <= 1.0, "within_1pp_any": bool(within),
                         "n_within_1pp": len(within), "n_combinations": len(factorial),
                         "max_assumption_shift_pp": s_max["delta_vs_default"][c][s], "closest": {"label": best["label"],
                                                                   "eta": best["eta"][c][s]},
                         "range_over_readings": [lo, hi], "text": " ".join(txt)}
    return out


def _markdown(doc, sc: Scenario) -> str:
    P = PAPER_TABLE4
    L = []
    L.append("# Table 4 — drive-cycle energy efficiency (eq. 19), analytic tier\n")
    L.append(f"Scenario `{sc.name}`; FC-limit policy `{doc['fc_limited']}`; readings (printed): "
             + ", ".join(f"`{k}={v}`" for k, v in doc["readings"].items()) + ".\n")
    L.append("## Default (printed reading) beside the paper\n")
    L.append("| Drive cycle | Dual inverter | Paper | Δ | Conventional | Paper | Δ | Dual − conv. | Paper |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for c in CYCLES:
        d, v = doc[c]["dual_inverter"], doc[c]["conventional"]
        L.append(f"| {c} | {d:.2f} % | {P[c]['dual_inverter']:.2f} % | {d - P[c]['dual_inverter']:+.2f} | "
                 f"{v:.2f} % | {P[c]['conventional']:.2f} % | {v - P[c]['conventional']:+.2f} | "
                 f"{d - v:+.2f} pp | {P[c]['dual_inverter'] - P[c]['conventional']:+.2f} pp |")
    L.append("")
    L.append("Energy per km (default) [Wh/km]:\n")
    L.append("| Cycle | System | DC input (eq. 18) | from FC | from battery | shaft | drivetrain loss |")
    L.append("|---|---|---|---|---|---|---|")
    for c in CYCLES:
        for s in SYSTEMS:
            e = doc["energy_per_km_Wh"][c][s]
            L.append(f"| {c} | {_LABEL[s]} | {e['dc_input']:.1f} | {e['fuel_cell']:.1f} | {e['battery']:.1f} | "
                     f"{e['shaft']:.1f} | {e['loss']:.1f} |")
    L.append("")
    L.append("## Statements, one per Table 4 number\n")
    for c in CYCLES:
        for s in SYSTEMS:
            L.append(f"- **{c}, {s.replace('_', ' ')}**: {doc['statements'][c][s]['text']}")
    L.append("")
    L.append("## Named readings (one changed at a time from the printed reading)\n")
    L.append("| Reading | hwy dual | hwy conv. | urban dual | urban conv. |")
    L.append("|---|---|---|---|---|")
    L.append(f"| paper | {P['highway']['dual_inverter']:.2f} | {P['highway']['conventional']:.2f} | "
             f"{P['urban']['dual_inverter']:.2f} | {P['urban']['conventional']:.2f} |")
    for r in doc["readings_table"]:
        e = r["eta"]
        L.append(f"| {r['label']} | {e['highway']['dual_inverter']:.2f} | {e['highway']['conventional']:.2f} | "
                 f"{e['urban']['dual_inverter']:.2f} | {e['urban']['conventional']:.2f} |")
    L.append("")
    L.append("## Sensitivity to the assumptions (printed reading), efficiencies [%]\n")
    L.append("| Assumption | Value | hwy dual | hwy conv. | urban dual | urban conv. |")
    L.append("|---|---|---|---|---|---|")
    for r in doc["sensitivity"]:
        e = r["eta"]
        L.append(f"| {r['assumption']} | {r['value']} | {e['highway']['dual_inverter']:.2f} | "
                 f"{e['highway']['conventional']:.2f} | {e['urban']['dual_inverter']:.2f} | "
                 f"{e['urban']['conventional']:.2f} |")
    L.append("")
    L.append("## Diagnostics\n")
    L.append("| | hwy dual | hwy conv. | urban dual | urban conv. |")
    L.append("|---|---|---|---|---|")
    dg = doc["diagnostics"]
    for key, label in (("loss_scale_needed", "all-loss factor needed for the paper's value"),
                       ("switching_scale_needed", "switching-loss factor needed"),
                       ("extra_loss_needed_Wh", "extra loss energy needed [Wh]"),
                       ("no_pi_in_eqs_8_9", "η with eqs. 8-9 without 1/π [%] (hypothesis)")):
        L.append(f"| {label} | " + " | ".join(_fmt(dg[key][c][s]) for c in CYCLES for s in SYSTEMS) + " |")
    L.append("")
    L.append("Loss energy per component, default [Wh]:\n")
    for c in CYCLES:
        for s in SYSTEMS:
            parts = ", ".join(f"{k} {v:.1f}" for k, v in dg["loss_energy_Wh"][c][s].items())
            q = dg["eq19_energies_Wh"][c][s]
            L.append(f"- {c} {_LABEL[s]}: {parts}; eq. 19: E_out {q['E_out']:.0f}, traction {q['E_traction']:.0f}, "
                     f"braking p_dc {q['E_braking_dc']:.0f}")
    L.append("")
    L.append("## Flags (default; samples / share of |P_ac| energy)\n")
    for c in CYCLES:
        for s in SYSTEMS:
            fl = ", ".join(f"{k} {v['samples']} ({100 * v['energy_share']:.1f} %)"
                           for k, v in doc["flags"][c][s].items())
            L.append(f"- {c} {_LABEL[s]}: {fl}")
    L.append("")
    L.append("## Assumptions (values the paper does not give)\n")
    for k, v in doc["assumptions"].items():
        L.append(f"- `{k}` = {v['value']!r}: {v['note']}")
    L.append("")
    return "\n".join(L)
