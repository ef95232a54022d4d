"""Fig. 6 (issue 4): simulated losses of both drivetrains at the 50 kW point vs eqs. 6–14.

The analytic side is evaluated in the reading consistent with the simulated quantities
(per-inverter m and cos φ measured from the simulation, I_s RMS, exact boost ripple,
each converter's own measured DC voltage).
"""

import csv
import json

import pytest

from pwlsim.scenario import load_scenario
from pwlsim.studies import fig6_point, run_fig6

SYSTEMS = ("conventional", "dual_inverter")
# relative bound of |simulated / analytic - 1|: every category agrees within 0.2 %
# (bound 0.5 %) except three whose gaps of 1.2-2.1 % (bounds 2-3 %) fig6.md explains
# by the current ripple and the edge positions (checked in closed form below)
BOUND = 0.005
EXPLAINED = {("conventional", "inverter.D_rec"): 0.02, ("dual_inverter", "inverter_bat.T_sw"): 0.02,
             ("dual_inverter", "inverter_bat.D_rec"): 0.03}


@pytest.fixture(scope="module")
def fig6(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig6")
    # the scenario's own speed only: the sweep point reuses the main simulation (runtime)
    res = run_fig6(out, load_scenario(), dt=1e-6, sweep_speeds_rpm=(1500.0,))
    return out, res


def _cases():
    return [(s, k) for s in SYSTEMS for k in (
        ["inverter.T_cond", "inverter.D_cond", "inverter.T_sw", "inverter.D_rec", "boost.T_cond", "boost.D_cond",
         "boost.T_sw", "boost.D_rec", "boost.L_cu", "motor.copper"] if s == "conventional" else
        [f"{c}.{k}" for c in ("inverter_fc", "inverter_bat") for k in ("T_cond", "D_cond", "T_sw", "D_rec")]
        + ["motor.copper"])]


@pytest.mark.parametrize("system,key", _cases())
def test_category_matches_analytic(fig6, system, key):
    _, res = fig6
    a, s = res[system]["analytic_W"][key], res[system]["simulated_W"][key]
    assert a > 0 and s > 0
    assert abs(s / a - 1) <= EXPLAINED.get((system, key), BOUND), (system, key, s, a)


@pytest.mark.parametrize("system", SYSTEMS)
def test_converter_totals_within_2pct(fig6, system):
    _, res = fig6
    sim, ana = res[system]["simulated_W"], res[system]["analytic_W"]
    comps = {k.split(".")[0] for k in sim if not k.startswith("motor.")}
    assert comps == ({"inverter", "boost"} if system == "conventional" else {"inverter_fc", "inverter_bat"})
    for c in comps:
        ts = sum(v for k, v in sim.items() if k.startswith(c + "."))
        ta = sum(v for k, v in ana.items() if k.startswith(c + "."))
        assert ts == pytest.approx(ta, rel=0.02), c
    assert res[system]["total_simulated_W"] == pytest.approx(res[system]["total_analytic_W"], rel=0.02)


def test_operating_point_reached(fig6):
    _, res = fig6
    op = res["operating_point"]
    assert op["speed_rpm"] == 1500.0
    for s in SYSTEMS:
        assert op[s]["torque_Nm"] == pytest.approx(op["torque_Nm"], rel=1e-3)
        assert op[s]["P_fc_W"] == pytest.approx(op["P_fc_W"], rel=5e-3)
        assert op[s]["V_fc_V"] * op[s]["I_fc_A"] == pytest.approx(op[s]["P_fc_W"], rel=1e-3)
    m = op["modulation_index"]
    assert set(m) == {"conventional.inverter", "dual_inverter.inverter_fc", "dual_inverter.inverter_bat"}
    assert all(0.3 < v <= 1.0 for v in m.values())
    # conventional: m = |u_1| / (V_dc/2) of the steady-state point (0.5616 at 800 V)
    assert m["conventional.inverter"] == pytest.approx(res["printed_reading"]["operating_point"]["conventional"]["m"],
                                                       rel=2e-3)


def test_edge_position_effect_matches_closed_form(fig6):
    """Switching-energy sums over the edges: pulse-position modulation, ε = π m ω_e T_c sin φ / 16."""
    _, res = fig6
    checked = 0
    for s in SYSTEMS:
        for key, e in res["explanations"][s].items():
            if key.split(".")[1] in ("T_sw", "D_rec") and not key.startswith("boost"):
                # edge positions against the closed form: 2 % of the effect, or 0.012 % of
                # the loss where the effect is nil (the FC inverter at cos(phi) = 1)
                assert e["edge_position_pct"] == pytest.approx(e["edge_position_predicted_pct"], rel=0.02, abs=0.012), (s, key)
                # current ripple at the edges against its first-order estimate from the mean
                # ripple (which ignores how the ripple is distributed over the edges)
                assert e["current_ripple_at_edges_W"] / e["ripple_free_W"] * 100 == pytest.approx(
                    e["current_ripple_at_edges_predicted_pct"], rel=0.2, abs=0.01), (s, key)
                checked += 1
    assert checked == 6  # the inverter's two, and two each of the dual drive's inverters


def test_fig6_json_csv_md_png(fig6):
    out, res = fig6
    data = json.loads((out / "fig6.json").read_text())
    for s in SYSTEMS:
        d = data[s]
        assert {"analytic_W", "simulated_W", "total_analytic_W", "total_simulated_W"} <= set(d)
        assert set(d["analytic_W"]) == set(d["simulated_W"])
        assert d["total_simulated_W"] == pytest.approx(sum(d["simulated_W"].values()))
        assert d["total_analytic_W"] == pytest.approx(sum(d["analytic_W"].values()))
        assert [k for k in d["analytic_W"] if "rec" in k]
        # every difference above 1 % carries an explanation
        for k, v in d["simulated_W"].items():
            e = data["explanations"][s][k]
            assert e["above_1pct"] == (abs(v / d["analytic_W"][k] - 1) > 0.01) and e["text"]
    tr = data["total_ratio"]
    assert set(tr) == {"analytic", "simulated", "paper"} and tr["paper"] == 1.4593
    assert tr["simulated"] == pytest.approx(
        data["conventional"]["total_simulated_W"] / data["dual_inverter"]["total_simulated_W"])
    op = data["operating_point"]
    for k in ("speed_rpm", "torque_Nm", "modulation_index"):
        assert k in op
    for s in SYSTEMS:
        assert {"V_fc_V", "I_fc_A", "torque_Nm"} <= set(op[s])
    sw = data["sweep"]
    assert sw["simulated"][0]["speed_rpm"] == 1500.0 and sw["simulated"][0]["reached"]
    assert sw["simulated"][0]["ratio_simulated"] == pytest.approx(tr["simulated"])
    assert len(sw["analytic_printed"]["ratio"]) == len(sw["analytic_printed"]["speed_rpm"]) > 10
    rows = list(csv.DictReader((out / "fig6.csv").open()))
    assert len(rows) == sum(len(data[s]["simulated_W"]) + 1 for s in SYSTEMS)
    assert (out / "fig6.png").stat().st_size > 20_000
    assert "45.93" in (out / "fig6.md").read_text() or "1.4593" in (out / "fig6.md").read_text()
    # the conclusion is this run's: its totals and ratio agree within 2 % and it says
    # so, with its numbers
    ag = data["agreement"]
    assert ag["agree"] and abs(ag["ratio_pct"]) < 2.0
    for s in SYSTEMS:
        assert ag[s]["total_pct"] == pytest.approx(
            100 * (data[s]["total_simulated_W"] / data[s]["total_analytic_W"] - 1))
    assert "agree within" in data["explanations"]["total_ratio"]["text"]
    assert "agree within" in (out / "fig6.md").read_text()
    assert f"{ag['conventional']['total_pct']:+.2f} %" in (out / "fig6.md").read_text()


def _doc(sim_scale=1.0, ratio=None, crossings=(2000.0,), max_reach=1625.0):
    """A Fig. 6 document of made-up numbers (the fields conclusion() reads)."""
    sim = {"inverter.T_sw": 100.0 * sim_scale, "motor.copper": 200.0}
    ana = {"inverter.T_sw": 100.0, "motor.copper": 200.0}
    out = {s: {"simulated_W": dict(sim), "analytic_W": dict(ana), "total_simulated_W": sum(sim.values()),
               "total_analytic_W": sum(ana.values())} for s in SYSTEMS}
    out["dual_inverter"]["simulated_W"] = dict(ana)
    out["dual_inverter"]["total_simulated_W"] = sum(ana.values())
    r_sim = out["conventional"]["total_simulated_W"] / out["dual_inverter"]["total_simulated_W"]
    out["total_ratio"] = {"simulated": r_sim, "analytic": 1.0, "paper": 1.4593}
    out["sweep"] = {"analytic_printed": {"P_fc_W": 50e3, "speed_rpm": [1000.0, 2000.0, 3000.0],
                                         "ratio": [1.2, 1.45, 1.6] if ratio is None else ratio,
                                         "paper_ratio_speeds_rpm": list(crossings), "max_reachable_rpm": max_reach}}
    return out


def test_conclusion_says_agree_only_where_the_numbers_do():
    from pwlsim.studies._fig6 import agreement, conclusion

    ok = _doc(1.01)  # a 1 % category gap: 0.33 % on the total
    assert agreement(ok)["agree"]
    txt = conclusion(ok)
    assert "ratio agree within ±2 %" in txt and "NOT" not in txt
    assert "+0.33 %" in txt and "every category within ±1.00 %" in txt
    # a category beyond the bound is named, even where the totals agree
    big = _doc(1.05)
    big["conventional"]["simulated_W"]["motor.copper"] = 190.0
    big["conventional"]["total_simulated_W"] = 295.0
    big["total_ratio"]["simulated"] = 295.0 / 300.0
    assert agreement(big)["agree"] and "inverter.T_sw +5.00 %" in conclusion(big)
    assert "rises with speed" in txt and "near 2000 rpm" in txt and "beyond the 1625 rpm up to which both drives" in txt
    bad = _doc(1.3)  # the simulated switching loss 30 % above eqs. 6-14: 10 % on the total
    assert not agreement(bad)["agree"]
    txt = conclusion(bad)
    assert "do NOT agree" in txt and "+10.00 %" in txt and "not a model error" not in txt
    assert "inverter.T_sw +30.00 %" in txt
    # the sweep's own findings: no crossing, a crossing within the reachable range, a falling ratio
    assert "does not meet the paper's 1.4593 anywhere" in conclusion(_doc(crossings=()))
    assert "beyond" not in conclusion(_doc(max_reach=3000.0))
    assert "rises" not in conclusion(_doc(ratio=[1.6, 1.45, 1.2]))
    one = _doc()
    one["sweep"]["analytic_printed"].update(speed_rpm=[1500.0], ratio=[1.34], paper_ratio_speeds_rpm=[])
    assert conclusion(one).endswith("not a model error.")
    from pwlsim.studies._fig6 import _sweep_note
    assert _sweep_note([], one["sweep"]["analytic_printed"], 1.0).startswith("No simulated sweep was run")


def test_report_words_fig6_from_its_result():
    """REPORT.md's Fig. 6 paragraph follows the run's numbers (a disagreeing result is
    not reported as agreeing), and its Fig. 5 levels sentence follows the counts."""
    from pwlsim.studies._reproduce import _report

    sc = load_scenario()
    sysd = dict(voltage_levels=5, p_fc_W=5e4, torque_Nm=280.9, i_ripple_rms_A=1.0, f_sw_Hz=2e4)
    f5 = {"conventional": sysd, "dual_inverter": dict(sysd, voltage_levels=23), "ripple_ratio": 1.0,
          "carrier_arrangement": "x"}
    t4 = {"paper": {c: {s: 90.0 for s in SYSTEMS} for c in ("highway", "urban")},
          "highway": {s: 95.0 for s in SYSTEMS}, "urban": {s: 85.0 for s in SYSTEMS}, "statements": {}, "readings": {}}

    def report(f6, f5=f5):
        return _report(sc, {"fig5": f5, "fig6": f6, "table4": t4}, {"fig5": 1.0}, None, True)

    assert "do NOT agree" in report(_doc(1.3)) and "agree within" not in report(_doc(1.3))
    assert "agree within" in report(_doc(1.01))
    txt = report(_doc(1.01))
    assert "as in the paper" in txt and "(the paper: 9)" in txt and f"({sc.battery.dual.V_oc:.0f} V)" in txt
    txt = report(_doc(1.01), dict(f5, conventional=dict(sysd, voltage_levels=4)))
    assert "takes 4 levels (the paper" in txt
    # which system loses more follows the ratio's side of 1
    assert "loses 0.3 % more than the dual one" in report(_doc(1.01))
    assert "loses 3.3 % less than the dual one" in report(_doc(0.9))


def test_a_category_zero_in_both_columns_is_no_gap():
    from pwlsim.studies._fig6 import agreement, conclusion

    d = _doc(1.01)
    for s in SYSTEMS:
        d[s]["simulated_W"]["boost.D_rec"] = d[s]["analytic_W"]["boost.D_rec"] = 0.0
    ag = agreement(d)
    assert ag["conventional"]["max_category"] == "inverter.T_sw" and ag["dual_inverter"]["max_category_pct"] == 0.0
    assert "nan" not in conclusion(d)
    d["conventional"]["simulated_W"]["boost.D_rec"] = 1.0  # the analytic model gives 0, the run does not
    assert agreement(d)["conventional"]["max_category"] == "boost.D_rec"
    for s in SYSTEMS:  # ... on either side: the conclusion names it, never "every category within"
        e = _doc(1.01)
        e[s]["simulated_W"]["boost.D_rec"], e[s]["analytic_W"]["boost.D_rec"] = 1.0, 0.0
        e.pop("agreement", None)
        assert "every category within" not in conclusion(e) and "boost.D_rec" in conclusion(e)


def test_fig6_md_words_the_sweep_from_its_numbers(fig6, tmp_path):
    """fig6.md's sweep paragraph: the FC power of the run, the trend and the crossing the
    analytic sweep finds, and no crash where no speed is reachable."""
    from pwlsim.studies._fig6 import _write_md

    out, _ = fig6
    data = json.loads((out / "fig6.json").read_text())
    data["operating_point"]["P_fc_W"] = 40e3
    ap = data["sweep"]["analytic_printed"]
    ap["ratio"] = sorted(ap["ratio"], reverse=True)
    ap["paper_ratio_speeds_rpm"], ap["max_reachable_rpm"] = [], None
    _write_md(tmp_path / "fig6.md", data)
    md = (tmp_path / "fig6.md").read_text()
    assert "## Speed sweep at 40 kW FC power" in md and "50 kW" not in md.split("## Speed sweep")[1]
    assert "the ratio falls with speed and does not cross the paper's 1.4593 in the sweep" in md
    assert "at no speed of the sweep do both drives reach P_fc = 40 kW in the linear range" in md


def test_step_halving_changes_no_category():
    """dt 1 µs -> 0.5 µs: every simulated category within 0.5 % (short run, same window)."""
    sc = load_scenario()
    kw = dict(t_settle=0.016, n_periods=1)
    a = fig6_point(sc, dt=1e-6, **kw)
    b = fig6_point(sc, dt=0.5e-6, **kw)
    for s in SYSTEMS:
        for comp, cats in a[s]["simulated_W"].items():
            for k, v in cats.items():
                assert b[s]["simulated_W"][comp][k] == pytest.approx(v, rel=5e-3), (s, comp, k)


def test_whole_periods_are_whole_steps():
    """At 1700 rpm (f_e = 141.67 Hz) 11 periods are 77,647.06 steps of 1 us: the tolerance
    grew with the step count and let them pass (the window check then failed). 17 periods
    are 120,000 steps."""
    from pwlsim.studies._fig6 import whole_periods

    for rpm, n in ((1700, 17), (1900, 19), (1500, 2)):
        f_e = rpm / 60 * 5
        got = whole_periods(f_e, 1e-6, 2)
        k = got / f_e / 1e-6
        assert got == n and abs(k - round(k)) < 1e-6, (rpm, got, k)
