"""Table 4 at switching level (issue 7, R4): the four runs in parallel, beside the analytic tier."""

import json

import numpy as np
import pytest

from pwlsim import ParameterError, PwlsimError, SimulationError
from pwlsim.scenario import load_scenario
from pwlsim.studies import run_table4
from pwlsim.studies._cycle_switching import run_cycle_switching
from pwlsim.studies._table4_switching import analytic_over, run_table4_switching

T_END = 12.0  # [s]: the HWFET moves from 1 s on, the UDDS from 20 s on (undefined there)


@pytest.fixture(scope="module")
def sc():
    return load_scenario()


@pytest.fixture(scope="module")
def sync(sc, tmp_path_factory):
    out = tmp_path_factory.mktemp("t4sw")
    return out, run_table4_switching(out, sc, t_end=T_END, scheduler="synchronous")


def test_each_run_is_the_cycle_switching_run_and_the_analytic_tier_its_window(sc, sync):
    out, res = sync
    direct = run_cycle_switching(sc, "highway", dt=25e-6, t_end=T_END, system="dual_inverter")
    run = res["runs"]["highway/dual_inverter"]
    assert run["eta_eq19"] == direct["eta_eq19"] and run["events"] == direct["events"]
    assert run["energy_J"] == direct["energy_J"]
    assert res["highway"]["dual_inverter"] == 100.0 * direct["eta_eq19"]["eta"]
    for s in ("dual_inverter", "conventional"):
        eta, window = analytic_over(sc, "highway", s, T_END)
        assert res["analytic_tier"]["highway"][s] == 100.0 * eta and res["analytic_tier_window_s"]["highway"][s] == window
        # the first 12 s of the HWFET: the two tiers within 1 pp (whole cycles: 0.1-0.4 pp)
        assert abs(res["highway"][s] - res["analytic_tier"]["highway"][s]) < 1.0
    im = res["improvement_pp"]["highway"]
    assert im["switching_level"] == res["highway"]["dual_inverter"] - res["highway"]["conventional"]
    assert im["paper"] == pytest.approx(94.62 - 89.35)


def test_a_window_where_eq19_is_undefined_says_so_instead_of_nan(sync):
    out, res = sync
    # the UDDS idles for its first 20 s: no energy to the wheels, eq. 19 is 0/0 for the dual
    assert res["urban"]["dual_inverter"] is None and res["analytic_tier"]["urban"]["dual_inverter"] is None
    assert res["improvement_pp"]["urban"]["switching_level"] is None
    text = (out / "table4_switching.json").read_text()
    assert "NaN" not in text and json.loads(text)["urban"]["dual_inverter"] is None
    md = (out / "table4_switching.md").read_text()
    assert "| urban | dual_inverter | 83.44 | – | – | – |" in md and "is 0 / 0 over the window" in md
    # the conventional drive stands too, but its boost charges the battery: 0 % in both tiers
    assert res["urban"]["conventional"] == 0.0 and res["analytic_tier"]["urban"]["conventional"] == 0.0
    assert f"over the first {T_END:g} s of each cycle" in md and "| highway | conventional | 89.35 |" in md


def test_the_dask_cluster_gives_the_same_numbers(sc, sync, tmp_path):
    _, res = sync
    par = run_table4(tmp_path, sc, tier="switching", t_end=T_END, systems=("conventional",))
    assert par["scheduler"].startswith("LocalCluster")
    for c in ("highway", "urban"):
        assert par[c]["conventional"] == res[c]["conventional"]
        assert par["runs"][f"{c}/conventional"]["events"] == res["runs"][f"{c}/conventional"]["events"]
    assert set(par["highway"]) == {"conventional"} and par["improvement_pp"] is None
    assert (tmp_path / "table4_switching.md").exists()


def test_a_window_between_schedule_samples_has_the_analytic_tier_over_the_run(sc, tmp_path):
    """Session 27's review: t_end 5.55 s ran 5.5 s (whole 0.1 s bins) beside the analytic
    tier over [0, 5] s, 3.1-3.5 pp apart (over 5 s: -0.04 / +0.07 pp)."""
    res = run_table4_switching(tmp_path, sc, t_end=5.55, scheduler="synchronous")
    assert res["t_end_s"] == pytest.approx(5.5, abs=1e-12) and res["t_end_requested_s"] == 5.55
    for s in ("conventional", "dual_inverter"):
        assert res["analytic_tier_window_s"]["highway"][s] == [0.0, res["t_end_s"]]
        assert abs(res["highway"][s] - res["analytic_tier"]["highway"][s]) < 0.5
    assert "over the first 5.5 s of each cycle" in (tmp_path / "table4_switching.md").read_text()


@pytest.mark.parametrize("kw, match", [
    ({"t_end": 0.0}, "t_end"), ({"t_end": 800.0}, "t_end"), ({"t_end": "long"}, "t_end"),
    ({"t_end": True}, "t_end"), ({"t_end": 0.04}, "averaging bin"),
    ({"dt": 0.0}, "dt"), ({"dt": "x"}, "dt"), ({"systems": ("tram",)}, "systems"),
    ({"systems": ()}, "systems"), ({"systems": None}, "systems"), ({"systems": 5}, "systems"),
    ({"specialise": "yes"}, "specialise"), ({"scheduler": 42}, "scheduler"), ({"scheduler": "bogus"}, "scheduler"),
    ({"scheduler": "tcp://host"}, "scheduler"), ({"scheduler": "foo://bar"}, "scheduler"),
    ({"scheduler": "tls://h:1"}, "scheduler"), ({"scheduler": "tcp://127.0.0.1:99999"}, "scheduler"),
    ({"scheduler": "inproc://x"}, "scheduler"), ({"t_end": np.True_}, "t_end"),
])
def test_bad_input_names_the_parameter_and_writes_nothing(sc, tmp_path, kw, match):
    out = tmp_path / "out"
    with pytest.raises(ParameterError, match=match):
        run_table4_switching(out, sc, **{"t_end": 1.0, "scheduler": "synchronous", **kw})
    assert not out.exists()


def test_options_of_other_tiers_and_unwritable_outputs_are_refused_before_any_run(sc, tmp_path):
    with pytest.raises(ParameterError, match="'grid' is not an option of tier='switching'"):
        run_table4(tmp_path / "a", sc, tier="switching", grid={})
    out = tmp_path / "b"
    (out / "table4_switching.md").mkdir(parents=True)  # (the review: JSON written, then the .md failed)
    with pytest.raises(PwlsimError, match="table4_switching.md"):
        run_table4_switching(out, sc, t_end=1.0, scheduler="synchronous")
    assert sorted(p.name for p in out.iterdir()) == ["table4_switching.md"]


def test_a_failed_run_names_it_and_writes_no_file(sc, tmp_path, monkeypatch):
    import pwlsim.studies._table4_switching as m

    def fail(task):
        if task["system"] == "dual_inverter":
            raise ValueError("the kernel stalled")
        return real(task)

    real = m.cycle_task
    monkeypatch.setattr(m, "cycle_task", fail)
    with pytest.raises(SimulationError, match="urban cycle, dual_inverter drivetrain: ValueError: the kernel stalled"):
        run_table4_switching(tmp_path, sc, t_end=0.2, scheduler="synchronous")
    assert list(tmp_path.iterdir()) == []


def test_cli(tmp_path, capsys):
    from pwlsim.cli import main

    out = tmp_path / "t4"
    assert main(["table4", "--tier", "switching", "--t-end", "2", "--scheduler", "synchronous", "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "highway conventional:" in line and "urban dual_inverter: undefined" in line and "(first 2 s;" in line
    assert json.loads((out / "table4_switching.json").read_text())["t_end_s"] == 2.0
    for args, word in ((["--t-end", "2"], "--t-end"), (["--dt", "1e-6"], "--dt"),
                       (["--tier", "switching", "--t-end", "800"], "t_end"),
                       (["--tier", "switching", "--dt", "0.02"], "dt"),
                       (["--tier", "switching", "--scheduler", "bogus"], "scheduler")):
        assert main(["table4", *args, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0]
        assert not (tmp_path / "x").exists()  # (refused before the output directory is made)
    with pytest.raises(SystemExit) as e:  # (argparse: not a positive number)
        main(["table4", "--tier", "switching", "--t-end", "0", "--out", str(tmp_path / "y")])
    assert e.value.code == 2 and not (tmp_path / "y").exists()
