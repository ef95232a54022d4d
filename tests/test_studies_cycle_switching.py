"""Drive cycle at switching level (issue 7, R4): a short stretch of the HWFET."""

import numpy as np
import pytest

from pwlsim import ParameterError, PwlsimError
from pwlsim.scenario import load_scenario
from pwlsim.studies._cycle_switching import cycle_references, run_cycle_switching


@pytest.fixture(scope="module")
def sc():
    return load_scenario()


@pytest.fixture(scope="module")
def hwy6(sc):
    return run_cycle_switching(sc, "highway", dt=25e-6, t_end=6.0)


def test_the_run_tracks_the_schedule(hwy6):
    s = hwy6["_series"]
    late = s["t"] > 4.0  # after the launch from rest (1 Hz references, PI settling)
    assert np.allclose(s["P_ac"][late], s["P_ref"][late], rtol=0.02, atol=200.0)
    e = hwy6["energy_J"]
    assert e["mechanical"] == pytest.approx(e["schedule_mechanical"], rel=0.05)


def test_energy_bookkeeping_closes(hwy6):
    e = hwy6["energy_J"]
    assert abs(hwy6["energy_audit_relative_residual"]) < 1e-8
    for k in ("inv.T_cond", "inv.D_cond", "inv.T_sw", "inv.D_rec", "boost.T_cond", "boost.D_cond", "copper"):
        assert e[k] > 0.0, k
    # ideal switches: the sources deliver the shaft power and the resistive losses (the
    # device losses are computed from the waveforms); the rest is stored energy (~20 J
    # in the windings at 6 s, the DC-link capacitor starts at its operating voltage)
    lhs = e["fc_source"] + e["battery_source"]
    resistive = e["copper"] + e["boost_inductor"] + e["dc_link_esr"] + e["stack_series_R"]
    assert lhs == pytest.approx(e["mechanical"] + resistive, rel=5e-4)
    assert 0.5 < hwy6["eta_eq19"]["eta"] < 1.0
    assert hwy6["events"] == hwy6["stats"]["events"] > 100000


@pytest.fixture(scope="module")
def hwy6_dual(sc):
    return run_cycle_switching(sc, "highway", dt=25e-6, t_end=6.0, system="dual_inverter")


def test_dual_inverter_stretch(hwy6, hwy6_dual):
    d, c = hwy6_dual, hwy6
    assert d["system"] == "dual_inverter" and d["pulse_inhibit"] is False
    s = d["_series"]
    late = s["t"] > 4.0
    assert np.allclose(s["P_ac"][late], s["P_ref"][late], rtol=0.02, atol=200.0)
    # the same machine, speed and torque references as the conventional run
    assert d["energy_J"]["mechanical"] == pytest.approx(c["energy_J"]["mechanical"], rel=1e-3)
    e = d["energy_J"]
    for k in ("invf.T_cond", "invf.D_cond", "invf.T_sw", "invb.T_cond", "invb.D_cond", "invb.T_sw", "copper"):
        assert e[k] > 0.0, k
    assert e["boost_inductor"] == 0.0
    lhs = e["fc_source"] + e["battery_source"]
    resistive = e["copper"] + e["dc_link_esr"] + e["stack_series_R"] + e["battery_internal_R"]
    # (the DC-link capacitor starts at the stack's open-circuit voltage: ~20 J released)
    assert lhs == pytest.approx(e["mechanical"] + resistive + e["stored_change"], rel=1e-6)
    assert abs(e["stored_change"]) < 100.0
    assert abs(d["energy_audit_relative_residual"]) < 1e-8
    # the stack delivers at most what the plan asks of it (plus the trim's few per cent)
    assert 0.0 < d["fc_split"]["fc_terminal_J"] <= 1.05 * d["fc_split"]["requested_fc_ac_J"]
    assert 0.5 < d["eta_eq19"]["eta"] < 1.0


def test_references_and_validation(sc):
    cyc, t, rpm, T, P, i_d, i_q = cycle_references(sc, "highway")
    assert len(t) == len(rpm) == len(i_q) and np.all(rpm >= 0)
    moving = rpm > 0
    # the dq references give the schedule's torque: T = 1.5 p psi_m i_q (non-salient)
    m = sc.motor
    assert np.allclose(1.5 * m.p * m.psi_m * i_q[moving], T[moving], rtol=1e-9, atol=1e-9)
    with pytest.raises(PwlsimError, match="t_end"):
        run_cycle_switching(sc, "highway", t_end=1e6)
    with pytest.raises(PwlsimError, match="bin"):
        run_cycle_switching(sc, "highway", t_end=0.01)
    with pytest.raises(PwlsimError, match="system"):
        run_cycle_switching(sc, "highway", t_end=1.0, system="trolleybus")


def test_cli_writes_the_json_and_refuses_bad_input(tmp_path, capsys):
    import json

    from pwlsim.cli import main

    out = tmp_path / "cs"
    assert main(["cycle-switching", "highway", "--t-end", "1.0", "--out", str(out)]) == 0
    res = json.loads((out / "cycle_switching_highway.json").read_text())
    assert res["t_end_s"] == pytest.approx(1.0) and res["system"] == "conventional"
    # HWFET's first second does not move, but the boost charges the battery: eq. 19 is 0 in
    # both tiers over [0, 1] s (it printed the whole cycle's value beside the window's)
    assert "0.00 % analytic tier over [0, 1] s" in capsys.readouterr().out and res["eta_analytic_tier"] == 0.0
    assert main(["cycle-switching", "highway", "--t-end", "99999", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "t_end" in err[0]
    assert main(["cycle-switching", "highway", "--system", "dual_inverter", "--t-end", "0.5", "--out", str(out)]) == 0
    text = (out / "cycle_switching_highway_dual_inverter.json").read_text()
    res = json.loads(text)
    line = capsys.readouterr().out
    assert res["system"] == "dual_inverter" and "(dual_inverter)" in line
    # the first half second drives nothing and loses nothing: eq. 19 is 0 / 0, said so (was NaN)
    assert res["eta_eq19"]["eta"] is None and "NaN" not in text and "eta (eq. 19) undefined (0 / 0" in line
    with pytest.raises(SystemExit) as e:
        main(["cycle-switching", "moon"])
    assert e.value.code == 2


@pytest.mark.parametrize("flag, expected", [([], None), (["--specialise"], True), (["--no-specialise"], False)])
def test_cli_passes_the_specialise_setting(tmp_path, monkeypatch, flag, expected):
    import pwlsim.studies._cycle_switching as CS
    from pwlsim.cli import main

    seen = {}
    real = CS.run_cycle_switching

    def spy(*args, specialise="unset", **kw):
        seen["specialise"] = specialise
        return real(*args, **kw)  # (the general kernel: no compilation here)

    monkeypatch.setattr(CS, "run_cycle_switching", spy)
    assert main(["cycle-switching", "highway", "--t-end", "0.2", "--out", str(tmp_path)] + flag) == 0
    assert seen["specialise"] is expected


def test_long_runs_specialise_by_default_and_say_so(monkeypatch):
    # specialise=None: the specialised kernel from AUTO_SPECIALISE_T_END of simulated
    # time on (whole cycles), the general one below; an explicit choice wins. The
    # threshold is lowered so that the rule is checked on 0.2 s; the spy runs the
    # general kernel (no compilation here: the specialised kernel's own tests check
    # that it gives the same results).
    import pwlsim.studies._cycle_switching as CS

    sc = load_scenario()
    seen = []
    real = CS.simulate

    def spy(*args, settings=None, **kw):
        seen.append(settings["specialise"])
        return real(*args, settings=dict(settings, specialise=False), **kw)

    monkeypatch.setattr(CS, "simulate", spy)
    monkeypatch.setattr(CS, "AUTO_SPECIALISE_T_END", 0.15)
    assert CS.run_cycle_switching(sc, "highway", t_end=0.2)["specialise"] is True
    assert CS.run_cycle_switching(sc, "highway", t_end=0.1)["specialise"] is False
    assert CS.run_cycle_switching(sc, "highway", t_end=0.2, specialise=False)["specialise"] is False
    assert CS.run_cycle_switching(sc, "highway", t_end=0.1, specialise=True)["specialise"] is True
    assert seen == [True, False, False, True]
    with pytest.raises(ParameterError, match="specialise must be True, False or None"):
        CS.run_cycle_switching(sc, "highway", t_end=0.1, specialise="yes")
    monkeypatch.undo()
    for cycle in ("highway", "urban"):  # whole cycles qualify with the shipped threshold
        assert cycle_references(sc, cycle)[1][-1] >= CS.AUTO_SPECIALISE_T_END


def test_switching_sink_books_as_extract_losses_does():
    """The cycle study's event sink charges what extract_losses charges for the same
    events: nothing at zero current (a table extrapolated below its first point would
    charge its E(0)), the table's energy at a real current, transistor or diode by
    the device's kind (not its name); a bidirectional Switch is refused."""
    from pwlsim.devices import TableDevice
    from pwlsim.devices._table import EnergyTable, OnStateTable
    from pwlsim.losses._extract import _energy
    from pwlsim.studies._cycle_switching import _SwitchingEnergy

    E = EnergyTable([10.0, 100.0], [300.0], [[1e-3], [5e-3]], name="E")  # E(0) extrapolates to 5.6e-4 J
    v = OnStateTable([0.0, 100.0], [0.9, 1.0])
    dev = TableDevice("dev", E, E, E, v, v)
    names, kinds = ["inv.a.hi.X", "inv.a.hi.Y"], ["T", "D"]  # names that say nothing of the kind
    sink = _SwitchingEnergy(names, kinds, {"inv": dev}, 1e-3, 2, 1e-8)
    # columns t, device, kind (1 on, 2 off), i_before, i_after, v_before, v_after
    ev = np.array([[1e-4, 1, 2.0, 1e-12, 0.0, 0.0, -300.0],   # diode's natural turn-off
                   [2e-4, 0, 1.0, 0.0, 1e-12, 300.0, 0.0],    # transistor on at zero current
                   [1.2e-3, 0, 1.0, 0.0, 50.0, 300.0, 0.0],   # a hard turn-on, 50 A
                   [1.4e-3, 1, 2.0, -50.0, 0.0, 0.0, -300.0]])  # the diode's recovery, 50 A
    sink(ev, np.zeros(4, np.int64))
    E50 = float(_energy(dev.E_on, np.array([50.0]), np.array([300.0]), 1e-8)[0])
    assert E50 == pytest.approx(1e-3 + 4e-3 * 40 / 90)
    assert sink.E[("inv", "T_sw")] == pytest.approx([0.0, E50], abs=1e-15)
    assert sink.E[("inv", "D_rec")] == pytest.approx([0.0, E50], abs=1e-15)
    with pytest.raises(ParameterError, match="'inv.s' is a bidirectional Switch"):
        _SwitchingEnergy(["inv.s"], ["SW"], {"inv": dev}, 1e-3, 1, 1e-8)


def test_the_analytic_tier_beside_a_partial_run_covers_the_same_window():
    """cycle-switching --t-end 120 put the whole HWFET's analytic eq. 19 (94.93 %) beside
    the first 120 s of the switching run (94.03 %); over the same 120 s it is 93.86 %.
    Session 27's review: a run of 5.5 s (t_end 5.55, whole 0.1 s bins) had the analytic
    tier over [0, 5] beside it (3.5 pp apart); now the window is the run's."""
    from pwlsim.cli import _analytic_over
    from pwlsim.studies import run_cycle
    from pwlsim.studies._cycle import eq19_efficiency, time_weights
    from pwlsim.vehicle import DriveCycle

    sc = load_scenario()
    cyc = sc.cycle("highway")
    whole_run = run_cycle(sc, "highway")
    whole = whole_run.efficiency("conventional")["eta"]
    assert _analytic_over(sc, "highway", "conventional", float(cyc.t[-1])) == (whole, [0.0, float(cyc.t[-1])])
    eta, win = _analytic_over(sc, "highway", "conventional", 120.0)
    S, k = whole_run.systems["conventional"], cyc.t <= 120.0
    ref = eq19_efficiency(whole_run.P_ac[k], S.P_dc[k], S.P_loss[k], S.P_cu[k], time_weights(cyc.t[k]),
                          sc.readings.copper_in_eq19, sc.readings.braking_output)["eta"]
    assert win == [0.0, 120.0] and eta == ref and abs(eta - whole) > 5e-3
    # the schedule cut at 120 s and run again (the previous method: the last sample's
    # acceleration one-sided) differs by the end effect only
    cut = run_cycle(sc, DriveCycle("part", cyc.t[k], cyc.v[k])).efficiency("conventional")["eta"]
    assert abs(eta - cut) < 2e-4
    # between two samples: the window ends where the run ends, not at the sample before
    e55, w55 = _analytic_over(sc, "highway", "conventional", 5.5)
    e5, e6 = (_analytic_over(sc, "highway", "conventional", x)[0] for x in (5.0, 6.0))
    assert w55 == [0.0, 5.5] and min(e5, e6) < e55 < max(e5, e6)


def test_the_analytic_window_text_names_the_span():
    """--t-end 20.5 printed 'over the same 20 s' (review); a window with nothing delivered
    and nothing lost says so."""
    from pwlsim.cli import _analytic_over, _analytic_text

    sc = load_scenario()
    eta, win = _analytic_over(sc, "highway", "dual_inverter", 0.5)
    assert eta is None and win == [0.0, 0.5]
    assert _analytic_text(eta, win, 0.5) == "no analytic tier over [0, 0.5] s (eq. 19 is 0 / 0 there: nothing delivered or lost)"
    assert _analytic_text(0.9386, [0.0, 20.5], 20.5) == "93.86 % analytic tier over [0, 20.5] s"


def test_averaging_bins_that_do_not_divide_the_cycle_stop_before_its_end(sc, tmp_path):
    """Session 27's review: n_bins = round(T / t_bin) ran past the schedule where the bins do
    not divide it (dt = 3e-5 s: the HWFET to 765.02 s). A 10 s cycle at dt = 1.3 ms
    (bins of 77 steps, 0.1001 s): 99 bins, 9.9099 s, not 100 (10.01 s)."""
    p = tmp_path / "ten.csv"
    p.write_text("time_s,speed_kmh\n" + "".join(f"{k},{min(k, 5) * 4.0}\n" for k in range(11)))
    r = run_cycle_switching(sc, str(p), dt=1.3e-3)
    assert r["t_end_s"] == pytest.approx(99 * 77 * 1.3e-3, rel=1e-12) and r["t_end_s"] <= 10.0
