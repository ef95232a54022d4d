"""Issue 5 tier (b): loss maps from the switching simulator (dask sweep, cache, resume, interpolation)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from pwlsim import ParameterError
from pwlsim.cli import main as cli_main
from pwlsim.scenario import load_scenario
from pwlsim.studies import run_table4
from pwlsim.studies._lossmap import (
    COMPONENTS,
    USABLE,
    LossMap,
    LossMapGrid,
    analytic_node_losses,
    plan_point,
    run_loss_map,
)

#: short windows: a point simulates ~1.7 ms (3000 rpm: a sixth of the period is 0.67 ms)
SHORT = {"t_settle": 1e-3, "t_window": 5e-4}


@pytest.fixture(scope="module")
def sc():
    return load_scenario()


def _points(cache_dir):
    return sorted(p for p in os.listdir(cache_dir) if p.endswith(".json"))


def test_tiny_grid_computes_caches_and_second_call_recomputes_nothing(tmp_path, sc):
    grid = {"speed_rpm": [3000.0], "torque": [40.0], "p_fc": [12000.0]}
    lm = run_loss_map(sc, grid, tmp_path, progress=False, settings=SHORT)  # LocalCluster, 2 processes
    assert lm.info["computed"] == 2 and lm.info["cached"] == 0
    files = _points(tmp_path)
    assert len(files) == 2 and not [p for p in os.listdir(tmp_path) if ".tmp-" in p]
    mtimes = {f: os.stat(tmp_path / f).st_mtime_ns for f in files}
    for s in ("conventional", "dual_inverter"):
        assert lm.status[s].shape == (1, 1, 1)
        assert lm.status[s][0, 0, 0] in USABLE, lm.records
        rec = json.loads((tmp_path / next(f for f in files if f.startswith(s))).read_text())
        assert rec["system"] == s and rec["status"] in USABLE
        assert rec["measured"]["torque_Nm"] == pytest.approx(40.0, rel=0.03)
        assert set(rec["components_W"]) == set(COMPONENTS[s])
        # the switching model and the analytic eqs. 6-14 agree to a few per cent at this point
        # (conventional -3.5 %, dual -2.0 %)
        assert lm.total[s][0, 0, 0] == pytest.approx(lm.analytic[s]["total"][0, 0, 0], rel=0.05)
        assert lm.interpolate(3000.0, 40.0, 12000.0, s) == pytest.approx(lm.total[s][0, 0, 0])
    again = run_loss_map(sc, grid, tmp_path, progress=False, settings=SHORT)
    assert again.info["computed"] == 0 and again.info["cached"] == 2
    assert again.info["scheduler"].startswith("none")  # no cluster started
    assert {f: os.stat(tmp_path / f).st_mtime_ns for f in _points(tmp_path)} == mtimes
    for s in lm.systems:
        assert again.total[s][0, 0, 0] == lm.total[s][0, 0, 0]
    # other settings are other points
    third = run_loss_map(sc, grid, tmp_path, scheduler="synchronous", progress=False,
                         settings={**SHORT, "t_window": 6e-4}, systems=("dual_inverter",))
    assert third.info["computed"] == 1 and len(_points(tmp_path)) == 3


_SCRIPT = """
import sys
from pwlsim.scenario import load_scenario
from pwlsim.studies._lossmap import run_loss_map
GRID = {grid!r}
SETTINGS = {settings!r}
if __name__ == "__main__":
    run_loss_map(load_scenario(), GRID, sys.argv[1], progress=False, settings=SETTINGS)
"""


def test_killed_sweep_resumes_and_computes_only_the_missing_points(tmp_path, sc):
    grid = {"speed_rpm": [3000.0], "torque": [40.0], "p_fc": [6000.0, 9000.0, 12000.0, 15000.0]}
    n_points = 8
    cache = tmp_path / "cache"
    script = tmp_path / "sweep.py"
    script.write_text(textwrap.dedent(_SCRIPT.format(grid=grid, settings=SHORT)))
    proc = subprocess.Popen([sys.executable, str(script), str(cache)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 150.0
        while time.monotonic() < deadline and proc.poll() is None:
            if cache.is_dir() and _points(cache):
                break
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its dask workers (its own session)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL, f"the sweep ended by itself before the kill: {err.decode()[-2000:]}"
    done = _points(cache)
    assert 1 <= len(done) < n_points
    before = {f: (os.stat(cache / f).st_mtime_ns, (cache / f).read_text()) for f in done}
    lm = run_loss_map(sc, grid, cache, scheduler="synchronous", progress=False, settings=SHORT)
    assert lm.info["cached"] == len(done)
    assert lm.info["computed"] == n_points - len(done)
    assert len(_points(cache)) == n_points
    assert {f: (os.stat(cache / f).st_mtime_ns, (cache / f).read_text()) for f in done} == before
    assert not [p for p in os.listdir(cache) if ".tmp-" in p]  # stale temporaries of the killed run removed
    assert all(lm.status[s][0, 0, k] in USABLE for s in lm.systems for k in range(4)), lm.summary()["points"]


def _f(s, T, P):
    return 100.0 + 0.1 * s + 2.0 * T + 0.01 * P + 0.001 * s * T - 1e-6 * T * P


def test_interpolation_against_hand_values_on_a_synthetic_map():
    g = LossMapGrid.from_any({"speed_rpm": [1000, 2000, 4000], "torque": [-50, 0, 50], "p_fc": [0, 10000]})
    S, T, P = np.meshgrid(g.speed_rpm, g.torque, g.p_fc, indexing="ij")
    lm = LossMap.from_arrays(g, {"conventional": _f(S, T, P)}, components={"conventional": {"motor": 0.5 * T**2}})
    # multilinear functions are reproduced exactly
    s, t, p = np.array([1500.0, 3000.0, 1000.0]), np.array([-20.0, 35.0, 0.0]), np.array([2500.0, 10000.0, 7000.0])
    assert lm.interpolate(s, t, p, "conventional") == pytest.approx(_f(s, t, p), rel=1e-12)
    # hand values: cell centre = mean of its 8 corners; a node is its own value
    corners = [_f(a, b, c) for a in (1000, 2000) for b in (0, 50) for c in (0, 10000)]
    assert float(lm.interpolate(1500, 25, 5000, "conventional")) == pytest.approx(sum(corners) / 8)
    assert float(lm.interpolate(2000, 0, 0, "conventional")) == pytest.approx(_f(2000, 0, 0))
    # copper 0.5 T^2 at T = 25 between nodes 0 and 50: linear, 0.5 * (0 + 1250) = 625 (not 312.5)
    assert float(lm.interpolate(1200, 25, 300, "conventional", component="motor")) == pytest.approx(625.0)
    # clamping at the edges (no extrapolation), reported by lookup()
    assert float(lm.interpolate(9000, 80, -5, "conventional")) == pytest.approx(_f(4000, 50, 0))
    r = lm.lookup([500, 1500], [0, 0], [0, 0], "conventional")
    assert r["clamped"].tolist() == [True, False] and r["usable"].all()
    assert lm.interpolate(1500, 0, 0) == {"conventional": pytest.approx(_f(1500, 0, 0))}


def test_interpolation_is_nan_next_to_an_unusable_node_only():
    g = LossMapGrid.from_any({"speed_rpm": [1000, 2000], "torque": [0, 50, 100], "p_fc": [5000]})
    tot = np.arange(6, dtype=float).reshape(2, 3, 1) + 10.0
    ok = np.ones((2, 3, 1), bool)
    ok[1, 2, 0] = False  # (2000 rpm, 100 N m) unreachable
    lm = LossMap.from_arrays(g, {"dual_inverter": tot}, usable={"dual_inverter": ok})
    v = lm.interpolate([1500, 1500, 1000, 2000, 1999], [75, 25, 100, 50, 99], 5000, "dual_inverter")
    assert np.isnan(v[0]) and np.isnan(v[4])  # cells touching the unusable node
    assert v[1] == pytest.approx(np.mean([10, 11, 13, 14]))  # the other cell
    assert v[2] == pytest.approx(12.0) and v[3] == pytest.approx(14.0)  # nodes: zero weight on the bad one
    assert lm.usable("dual_inverter").sum() == 5


@pytest.mark.parametrize("grid, name", [
    ({"speed_rpm": [2000, 1000], "torque": [10], "p_fc": [5000]}, "speed_rpm"),
    ({"speed_rpm": [0, 1000], "torque": [10], "p_fc": [5000]}, "speed_rpm"),
    ({"speed_rpm": [1000], "torque": [], "p_fc": [5000]}, "torque"),
    ({"speed_rpm": [1000], "torque": [10, float("nan")], "p_fc": [5000]}, "torque"),
    ({"speed_rpm": [1000], "torque": [10], "p_fc": [-1.0]}, "p_fc"),
    ({"speed_rpm": [1000], "torque": [10], "p_fc": [1e6]}, "p_fc"),
    ({"speed_rpm": [1000], "torque": [10], "p_fc": "5000"}, "p_fc"),
    ({"speed_rpm": [1000], "torque": [10]}, "p_fc"),
    ({"speed": [1000], "speed_rpm": [1000], "torque": [10], "p_fc": [5000]}, "speed"),
])
def test_bad_grid_raises_parameter_error_naming_the_parameter(tmp_path, sc, grid, name):
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        run_loss_map(sc, grid, tmp_path, progress=False)
    assert not _points(tmp_path)


def test_bad_settings_systems_and_scheduler(tmp_path, sc):
    g = {"speed_rpm": [3000], "torque": [40], "p_fc": [12000]}
    with pytest.raises(ParameterError, match="t_settle"):
        run_loss_map(sc, g, tmp_path, settings={"t_settle": 0.0})
    with pytest.raises(ParameterError, match="v_margin"):
        run_loss_map(sc, g, tmp_path, settings={"v_margin": 1.5})
    with pytest.raises(ParameterError, match="t_end"):
        run_loss_map(sc, g, tmp_path, settings={"t_end": 1.0})
    with pytest.raises(ParameterError, match="systems"):
        run_loss_map(sc, g, tmp_path, systems=("boosted",))
    with pytest.raises(ParameterError, match="scheduler"):
        run_loss_map(sc, g, tmp_path, scheduler=42, progress=False, settings=SHORT)


@pytest.mark.parametrize("bad", [42, "bogus", "tcp://host", "foo://bar", "tls://h:1", "tcp://127.0.0.1:99999",
                                 "inproc://x"])
def test_a_bad_scheduler_is_refused_before_any_point_or_directory(tmp_path, sc, bad):
    """As the switching tier (check_scheduler): a malformed address never reaches
    distributed.Client (a traceback there), and nothing is planned or written."""
    g = {"speed_rpm": [3000], "torque": [40], "p_fc": [12000]}
    cache = tmp_path / "cache"
    with pytest.raises(ParameterError, match="scheduler"):
        run_loss_map(sc, g, cache, scheduler=bad, progress=False, settings=SHORT)
    assert not cache.exists()


def test_check_scheduler_takes_an_address_as_distributed_reads_it():
    """tcp://host:port and host:port (distributed's default scheme: tcp) pass, before any
    connection is tried; no port, a port out of range or another scheme do not."""
    from pwlsim.studies._lossmap import check_scheduler

    for ok in (None, "synchronous", "tcp://127.0.0.1:8786", "localhost:8786", "[::1]:8786"):
        check_scheduler(ok, "here")
    for bad in ("localhost", "host:", "tcp://h:0", "h:65536", "ws://h:1"):
        with pytest.raises(ParameterError, match="here: scheduler"):
            check_scheduler(bad, "here")


def test_plan_flags_points_the_drives_cannot_reach(sc):
    assert plan_point(sc, "dual_inverter", 6100, 125, 12000)["status"] in ("voltage_limit", "split_limit")
    assert plan_point(sc, "dual_inverter", 4300, -90, 12000)["status"] == "split_limit"  # FC cannot absorb
    p = plan_point(sc, "dual_inverter", 1500, 10, 28500)  # the FC inverter passes ~2.6 kW at 10 N m
    assert p["status"] == "fc_limited" and 2000 < p["p_fc_ref"] < 3500
    c = plan_point(sc, "conventional", 6100, 40, 12000)
    assert c["status"] == "ok" and c["i_d_ref"] < 0  # field weakening above base speed
    assert plan_point(sc, "conventional", 2000, 40, 12000)["i_d_ref"] == 0.0


def test_dual_plan_keeps_both_inverters_within_the_margin_and_flags_only_braking_at_speed(sc):
    """Every planned dual node (the chord split) keeps both inverters within v_margin of
    their limits; only braking at high speed (no split with P_fc >= 0) and the voltage
    limit are flagged. The simulated controller splits by the same rule at its own, full
    limits, so it runs the planned FC power with a vector no more turned than planned."""
    from pwlsim.studies._lossmap import DEFAULT_GRID

    g = LossMapGrid.from_any(DEFAULT_GRID)
    lim = 0.95 * sc.converters.m_max
    split, volt = set(), set()
    for (_, _, _, n, T, P) in g.nodes():
        p = plan_point(sc, "dual_inverter", n, T, P)
        if p["status"] == "split_limit":
            split.add((n, T))
            continue
        if p["status"] == "voltage_limit":
            volt.add((n, T))
            continue
        assert p["m_fc_planned"] <= lim * (1 + 1e-9) and p["m_bat_planned"] <= lim * (1 + 1e-9), (n, T, P, p)
        assert p["p_fc_ref"] >= 0.0
        if p["status"] == "ok":
            assert p["p_fc_ref"] == P
        elif p["status"] == "fc_limited":
            assert p["p_fc_ref"] < P
        else:
            assert p["status"] == "fc_forced" and p["p_fc_ref"] > P
    assert split and all(T < 0 and n >= 3000 for (n, T) in split), split
    assert volt <= {(6100.0, 125.0)}, volt
    # light load at high speed: the FC vector turned off the current axis (flagged before
    # the chord split), with no more field weakening than at the node's own FC power
    p = plan_point(sc, "dual_inverter", 6100, 10, 3500)
    assert p["status"] in USABLE and p["fc_angle_planned_rad"] < -0.5 and p["p_fc_ref"] > 3000


def test_dual_point_with_a_turned_fc_vector_reaches_its_torque_and_fc_power(tmp_path, sc):
    grid = {"speed_rpm": [6100.0], "torque": [10.0], "p_fc": [3500.0]}
    lm = run_loss_map(sc, grid, tmp_path, scheduler="synchronous", progress=False, settings=SHORT,
                      systems=("dual_inverter",))
    (rec,) = [r for r in lm.records if r["system"] == "dual_inverter"]
    assert lm.status["dual_inverter"][0, 0, 0] in USABLE, rec
    assert rec["measured"]["torque_Nm"] == pytest.approx(10.0, abs=1.5)
    assert rec["measured"]["p_fc_W"] == pytest.approx(rec["measured"]["p_fc_ref_W"], rel=0.05)


def _analytic_as_simulated(sc, grid):
    """A map whose 'simulated' values are the analytic ones (usable where the plan says)."""
    g = LossMapGrid.from_any(grid)
    nodes = g.nodes()
    S, T, P = (np.array([nd[q] for nd in nodes]) for q in (3, 4, 5))
    tot, ok, comps, ana = {}, {}, {}, {}
    for s in ("dual_inverter", "conventional"):
        a = analytic_node_losses(sc, s, S, T, P)
        ana[s] = {k: v.reshape(g.shape) for k, v in a.items()}
        ok[s] = np.array([plan_point(sc, s, n, t, p)["status"] in USABLE
                          for (_, _, _, n, t, p) in nodes]).reshape(g.shape)
        tot[s] = ana[s]["total"]
        comps[s] = {c: ana[s][c] for c in COMPONENTS[s]}
    return LossMap.from_arrays(g, tot, ok, comps, ana)


def test_table4_loss_map_tier_with_a_map_equal_to_the_analytic_model(tmp_path, sc):
    grid = {"speed_rpm": [300, 1500, 3000, 4300, 6100], "torque": [-90, -40, 0, 10, 40, 125],
            "p_fc": [3500, 28500]}
    lm = _analytic_as_simulated(sc, grid)
    d = run_table4(tmp_path, sc, tier="loss_map", loss_map=lm)
    j = json.loads((tmp_path / "table4.json").read_text())
    assert j["tier"] == d["tier"] == "loss_map"
    for c in ("highway", "urban"):
        for s in ("dual_inverter", "conventional"):
            a, b = d["analytic"][c][s], d[c][s]
            # a map equal to the analytic model: (b) is the analytic model through the grid ...
            assert b == pytest.approx(d["grid_check"]["analytic_through_grid"][c][s], abs=1e-9)
            # ... and the residual method returns tier (a) exactly
            assert d["residual_method"][c][s] == pytest.approx(a, abs=1e-9)
            assert abs(b - a) < 1.5
            cov = d["coverage"][c][s]
            assert cov["from_map"] + cov["below_grid"] + cov["map_unusable"] == cov["steps"]
            assert cov["from_map"] > 0
        assert j[c]["dual_inverter"] == pytest.approx(d[c]["dual_inverter"])
    assert d["coverage"]["highway"]["conventional"]["loss_energy_share_from_map"] > 0.9
    md = (tmp_path / "table4.md").read_text()
    assert "(a) analytic" in md and "(b) loss map" in md and "Coverage" in md


def test_run_table4_tier_arguments(tmp_path, sc):
    with pytest.raises(ParameterError, match="tier"):
        run_table4(tmp_path, sc, tier="simulated")
    with pytest.raises(ParameterError, match="loss_map"):
        run_table4(tmp_path, sc, tier="analytic", grid={"speed_rpm": [1000]})
    with pytest.raises(ParameterError, match="loss_map"):
        run_table4(tmp_path, sc, tier="loss_map", loss_map={"not": "a map"})


def test_cli_table4_tier_options(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli_main(["table4", "--out", str(tmp_path), "--tier", "bogus"])
    assert e.value.code == 2 and "tier" in capsys.readouterr().err
    assert cli_main(["table4", "--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    assert not (tmp_path / "table4.json").exists()
