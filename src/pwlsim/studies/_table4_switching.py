r"""Table 4 at switching level: both drivetrains over both EPA cycles, in parallel.

:func:`run_table4_switching` runs :func:`~pwlsim.studies.run_cycle_switching` for the
four (cycle, drivetrain) pairs of the paper's Table 4 — every switching event, closed
loop, losses from the run — as independent processes (a dask ``LocalCluster`` of two
single-threaded workers by default, as the loss-map tier; ``"synchronous"`` runs them
one after the other in this process), and writes ``table4_switching.json`` and
``table4_switching.md``: the eq. (19) efficiency at switching level beside the analytic
tier's over the same window of the schedule (:func:`analytic_over`) and the paper's.

Each run is a pure function of its task (the scenario as a dict, the cycle, the
drivetrain, the step, the window), so the results do not depend on the scheduler or
on which worker ran what: they equal those of ``pwlsim cycle-switching`` bit for bit.
The longest runs are submitted first (the UDDS before the HWFET), so on two workers
the four whole cycles take about the time of the two longest pairs rather than
their sum.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

from .._atomic import check_output_file, write_json_atomic, write_text_atomic
from .._errors import ParameterError, ScenarioError, SimulationError
from ..scenario import Scenario, load_scenario
from ._cycle import SYSTEMS

__all__ = ["run_table4_switching", "check_options", "analytic_over", "CYCLES_SWITCHING"]

#: The cycles of Table 4, in the order the runs are submitted (longest first).
CYCLES_SWITCHING = ("urban", "highway")


def analytic_over(sc: Scenario, cycle: str, system: str, t_end: float):
    """Eq. (19) of the analytic tier over ``[0, t_end]`` of the cycle.

    The window a switching-level run covered (the whole cycle's value beside a part of
    it would compare unlike things). The analytic tier runs over the whole cycle, as the
    switching run's references come from the whole cycle (the accelerations at the
    window's end are those of the whole schedule, and the supervisor is causal), and
    eq. (19) integrates its per-sample powers over the window: the schedule's samples
    before ``t_end`` and the powers interpolated linearly at ``t_end`` (the trapezoidal
    weights of the tier, on that grid). At the cycle's end it is the whole cycle's value.

    The tier's quadrature is its own: the trapezoid rule on the 1 Hz powers, where the
    run's shaft power is the product of its linear speed and torque ramps. Over whole
    cycles and windows of tens of seconds the difference is small (+0.08 % of the
    mechanical energy over the HWFET's first 20 s), but over a window of a few seconds
    after a launch it dominates (+50 % over the HWFET's first 3 s: 37.0 against 42.2 %),
    so such windows do not compare the models.

    Returns
    -------
    (float or None, [float, float])
        The efficiency (None where eq. 19 is 0 / 0 over the window, nothing delivered and
        nothing lost, or where the analytic tier cannot run the cycle: one that never
        moves) and the window [s] it covers.
    """
    import numpy as np

    from ._cycle import eq19_efficiency, run_cycle, time_weights

    cyc = sc.cycle(cycle)
    t = np.asarray(cyc.t, dtype=float)
    t_end = float(min(t_end, t[-1]))
    try:
        r = run_cycle(sc, cyc)
    except ScenarioError:  # (a cycle that never moves)
        return None, [float(t[0]), t_end]
    S = r.systems[system]
    powers = (r.P_ac, S.P_dc, S.P_loss, S.P_cu)
    if t_end >= t[-1]:
        tw, pw = t, powers
    else:
        keep = t < t_end
        tw = np.append(t[keep], t_end)
        pw = tuple(np.append(np.asarray(p, dtype=float)[keep], np.interp(t_end, t, p)) for p in powers)
    eta = eq19_efficiency(*pw, time_weights(tw), r.readings.copper_in_eq19, r.readings.braking_output)["eta"]
    return (float(eta) if math.isfinite(eta) else None), [float(t[0]), t_end]


def cycle_task(task: dict) -> dict:
    """One (cycle, drivetrain) run at switching level: a pure function of its picklable
    `task` ``{"scenario_doc", "scenario_hash", "cycle", "system", "dt", "t_end",
    "specialise"}``, run on a dask worker. Returns :func:`run_cycle_switching`'s dict
    without its series, plus ``worker_pid`` and ``task_wall_s`` (set-up and kernel
    loading included)."""
    from ._cycle_switching import run_cycle_switching
    from ._lossmap import _scenario_from_doc

    t0 = time.perf_counter()
    sc = _scenario_from_doc(task["scenario_doc"], task["scenario_hash"])
    res = run_cycle_switching(sc, task["cycle"], dt=task["dt"], t_end=task["t_end"], system=task["system"],
                              specialise=task["specialise"])
    res.pop("_series")
    res["worker_pid"] = os.getpid()
    res["task_wall_s"] = time.perf_counter() - t0
    return res


def check_options(sc, t_end=None, dt=25e-6, scheduler=None, specialise=None, systems=SYSTEMS):
    """Validate :func:`run_table4_switching`'s options before anything is run or written.

    Returns ``(t_end, dt, systems)`` normalised (floats, a tuple).

    Raises
    ------
    ParameterError
        Naming the option: `t_end` outside (0, the shorter cycle] or below one 0.1 s
        averaging bin, `dt`, `systems`, `specialise`, or a `scheduler` that is not None,
        ``"synchronous"``, a well-formed address or a ``distributed.Client``.
    """
    where = "run_table4_switching"
    if not isinstance(sc, Scenario):
        raise ParameterError(f"{where}: scenario must be a Scenario, got {type(sc).__name__}")
    if isinstance(systems, str):
        systems = (systems,)
    try:
        systems = tuple(systems)
    except TypeError:
        raise ParameterError(f"{where}: systems must be a sequence of names from {list(SYSTEMS)}, "
                             f"got {systems!r}") from None
    if not systems or any(s not in SYSTEMS for s in systems) or len(set(systems)) != len(systems):
        raise ParameterError(f"{where}: systems must be distinct names from {list(SYSTEMS)}, got {systems!r}")
    import numpy as np

    if isinstance(dt, (bool, np.bool_)):
        raise ParameterError(f"{where}: dt must be a step in seconds, got {dt!r}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: dt must be a step in seconds, got {dt!r}") from None
    if not 0.0 < dt < 1e-2:
        raise ParameterError(f"{where}: dt must be in (0, 10 ms) s, got {dt!r}")
    shortest = min(float(sc.cycle(c).t[-1]) for c in CYCLES_SWITCHING)
    if t_end is not None:
        if isinstance(t_end, (bool, np.bool_)):
            raise ParameterError(f"{where}: t_end must be a number of seconds, got {t_end!r}")
        try:
            t_end = float(t_end)
        except (TypeError, ValueError):
            raise ParameterError(f"{where}: t_end must be a number of seconds, got {t_end!r}") from None
        t_bin = max(1, int(round(0.1 / dt))) * dt  # (run_cycle_switching's averaging bin)
        if not 0.0 < t_end <= shortest:
            raise ParameterError(f"{where}: t_end must be in (0, {shortest:g}] s (the shorter cycle), got {t_end!r}")
        if int(round(t_end / t_bin)) < 1:
            raise ParameterError(f"{where}: t_end = {t_end:g} s is shorter than one averaging bin ({t_bin:g} s)")
    if specialise is not None and not isinstance(specialise, (bool, np.bool_)):
        raise ParameterError(f"{where}: specialise must be True, False or None, got {specialise!r}")
    from ._lossmap import check_scheduler

    check_scheduler(scheduler, where)
    return t_end, dt, systems


def run_table4_switching(out_dir, scenario: Scenario | None = None, *, t_end=None, dt=25e-6, scheduler=None,
                         specialise=None, systems=SYSTEMS, progress=False) -> dict:
    """Table 4 at switching level; writes ``table4_switching.json`` and ``.md`` into `out_dir`.

    Parameters
    ----------
    out_dir : path-like
        Output folder (created).
    scenario : Scenario, optional
        Default: the bundled paper scenario.
    t_end : float, optional
        Simulate only the first ``t_end`` seconds of each cycle [s] (default: the whole
        cycles; at most the shorter cycle's length, 765 s for the HWFET). The analytic
        tier beside it covers the same window.
    dt : float
        Kernel step [s] (switching instants are exact at any step).
    scheduler : None, str or distributed.Client
        None: a ``LocalCluster(n_workers=2, threads_per_worker=1, processes=True)`` for
        this call; ``"synchronous"``: in this process, one run after the other; an
        address ``"tcp://host:port"`` (or ``"host:port"``) or a ``Client``: an existing dask cluster (its
        workers need pwlsim installed).
    specialise : bool, optional
        As :func:`~pwlsim.studies.run_cycle_switching` (default: specialised from
        600 s of simulated time on, so for whole cycles).
    systems : sequence of str
        Subset of ``("dual_inverter", "conventional")``.
    progress : bool
        tqdm progress bar over the runs.

    Returns
    -------
    dict
        The content of ``table4_switching.json``: ``highway``/``urban`` →
        ``{system: eta [%]}`` at switching level, ``analytic_tier`` (the same layout,
        over the same windows), ``paper``, ``runs`` (each run's result without its
        series), ``improvement_pp`` (dual − conventional, both tiers, where both
        systems ran), ``t_end_s``, ``dt_s``, ``scheduler``, ``wall_s`` (the whole
        call) and ``sum_of_run_walls_s``.

    Raises
    ------
    ParameterError
        Bad `t_end`, `dt`, `systems`, `specialise` or `scheduler` (naming it).
    SimulationError
        A run failed (naming the cycle and drivetrain); nothing is written.
    """
    from ._lossmap import _open_client, _scenario_doc_and_hash
    from ._table4 import PAPER_TABLE4

    t_start = time.perf_counter()
    sc = load_scenario() if scenario is None else scenario
    t_end, dt, systems = check_options(sc, t_end=t_end, dt=dt, scheduler=scheduler, specialise=specialise,
                                       systems=systems)
    lengths = {c: float(sc.cycle(c).t[-1]) for c in CYCLES_SWITCHING}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = out / "table4_switching.json", out / "table4_switching.md"
    for path in paths:  # (before minutes of runs, not after them)
        check_output_file(path)

    doc, sc_hash = _scenario_doc_and_hash(sc)
    tasks = [{"scenario_doc": doc, "scenario_hash": sc_hash, "cycle": c, "system": s, "dt": dt, "t_end": t_end,
              "specialise": specialise}
             for c in CYCLES_SWITCHING for s in sorted(systems, key=lambda s: s != "conventional")]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(tasks), desc="table 4, switching level", unit="run")
    runs = {}

    def done(task, res=None, exc=None):
        if exc is not None:
            raise SimulationError(f"run_table4_switching: the {task['cycle']} cycle, {task['system']} drivetrain: "
                                  f"{type(exc).__name__}: {' '.join(str(exc).split())}") from exc
        runs[(task["cycle"], task["system"])] = res
        if bar is not None:
            bar.update(1)

    try:
        if scheduler == "synchronous":
            sched_label = "synchronous"
            for task in tasks:
                try:
                    res = cycle_task(task)
                except Exception as exc:  # noqa: BLE001 - reported naming the run
                    done(task, exc=exc)
                done(task, res)
        else:
            from distributed import as_completed

            sched_label = "LocalCluster(2x1, processes)" if scheduler is None else str(scheduler)
            client, close = _open_client(scheduler)
            try:
                futs = {client.submit(cycle_task, task, key=f"pwlsim-table4-sw-{task['cycle']}-{task['system']}-"
                                                            f"{sc_hash[:12]}-{time.time_ns()}", pure=False,
                                      priority=len(tasks) - i): task
                        for i, task in enumerate(tasks)}
                for f in as_completed(list(futs)):
                    try:
                        res = f.result()
                    except Exception as exc:  # noqa: BLE001 - reported naming the run
                        done(futs[f], exc=exc)
                    done(futs[f], res)
            finally:
                close()
    finally:
        if bar is not None:
            bar.close()

    eta_sw, eta_an, windows = {}, {}, {}
    for c in ("highway", "urban"):
        eta_sw[c], eta_an[c], windows[c] = {}, {}, {}
        for s in systems:
            r = runs[(c, s)]
            e = r["eta_eq19"]["eta"]  # (None where eq. 19 is 0 / 0: nothing driven)
            eta_sw[c][s] = None if e is None else 100.0 * e
            e, w = analytic_over(sc, c, s, r["t_end_s"])
            eta_an[c][s] = None if e is None else 100.0 * e
            windows[c][s] = w
    both = set(systems) == set(SYSTEMS)
    improvement = {c: {"switching_level": (None if None in (eta_sw[c]["dual_inverter"], eta_sw[c]["conventional"])
                                           else eta_sw[c]["dual_inverter"] - eta_sw[c]["conventional"]),
                       "analytic_tier": (None if None in (eta_an[c]["dual_inverter"], eta_an[c]["conventional"])
                                         else eta_an[c]["dual_inverter"] - eta_an[c]["conventional"]),
                       "paper": round(PAPER_TABLE4[c]["dual_inverter"] - PAPER_TABLE4[c]["conventional"], 2)}
                   for c in ("highway", "urban")} if both else None
    result = {
        "tier": "switching_level",
        "highway": eta_sw["highway"], "urban": eta_sw["urban"],
        "analytic_tier": eta_an, "analytic_tier_window_s": windows, "paper": PAPER_TABLE4,
        "improvement_pp": improvement,
        # the window simulated: t_end rounded to whole averaging bins (run_cycle_switching)
        "t_end_s": None if t_end is None else runs[(CYCLES_SWITCHING[0], systems[0])]["t_end_s"],
        "t_end_requested_s": t_end, "whole_cycles": t_end is None, "cycle_length_s": lengths, "dt_s": dt,
        "simulated_s": {c: runs[(c, systems[0])]["t_end_s"] for c in ("highway", "urban")},
        "scheduler": sched_label, "wall_s": time.perf_counter() - t_start,
        "sum_of_run_walls_s": sum(r["task_wall_s"] for r in runs.values()),
        # (JSON has no NaN: eq. 19 over a window with nothing driven is None, as above)
        "runs": {f"{c}/{s}": _finite_or_none(runs[(c, s)]) for c in ("highway", "urban") for s in systems},
        "assumptions": sc.assumptions(),
    }
    text = _markdown(result, systems)  # (both rendered before either is written)
    write_json_atomic(paths[0], result, indent=1, default=float)
    write_text_atomic(paths[1], text)
    return result


def _finite_or_none(o):
    """`o` with every non-finite float replaced by None (recursively through dicts and lists)."""
    if isinstance(o, dict):
        return {k: _finite_or_none(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_or_none(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _pct(x):
    return "–" if x is None else f"{x:.2f}"


def _markdown(res, systems) -> str:
    sim = res["simulated_s"]
    short = {c: x for c, x in sim.items() if res["whole_cycles"] and x < res["cycle_length_s"][c] - 1e-9}
    win = ("the whole cycles" + (" (to whole 0.1 s averaging bins: " + ", ".join(f"{c} {x:.10g} s" for c, x in
                                                                                   short.items()) + ")" if short else "")
           if res["whole_cycles"]
           else f"the first {res['t_end_s']:.10g} s of each cycle (the analytic tier over the same window; "
                "not the paper's whole-cycle numbers; over a few seconds after a launch the two tiers differ by the "
                "analytic tier's trapezoid rule on 1 Hz powers, not by their models)")
    lines = [
        "# Table 4 at switching level",
        "",
        f"Eq. (19) efficiency [%] from simulations with every switching event (closed loop, losses from the run, "
        f"dt = {res['dt_s']:g} s) over {win}, beside the analytic tier and the paper.",
        "",
        "| cycle | drivetrain | paper | analytic tier | switching level | switching − analytic [pp] | events | run wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in ("highway", "urban"):
        for s in systems:
            r = res["runs"][f"{c}/{s}"]
            an, sw = res["analytic_tier"][c][s], res[c][s]
            diff = "–" if None in (an, sw) else f"{sw - an:+.2f}"
            lines.append(f"| {c} | {s} | {res['paper'][c][s]:.2f} | {_pct(an)} | {_pct(sw)} | {diff} | "
                         f"{r['events']:,} | {r['wall_s']:.1f} |")
    if res["improvement_pp"] is not None:
        lines += ["", "| cycle | improvement dual − conventional [pp]: paper | analytic tier | switching level |",
                  "|---|---|---|---|"]
        for c in ("highway", "urban"):
            im = res["improvement_pp"][c]
            lines.append(f"| {c} | {im['paper']:.2f} | {_pct(im['analytic_tier'])} | {_pct(im['switching_level'])} |")
    if any(v is None for c in ("highway", "urban") for v in list(res[c].values()) + list(res["analytic_tier"][c].values())):
        lines += ["", "–: eq. (19) is 0 / 0 over the window (nothing delivered to the wheels and nothing lost: the "
                      "vehicle has not moved yet). Where the vehicle stands but a converter loses energy (the FC "
                      "charging the battery through the boost), eq. (19) is 0 %."]
    lines += ["", f"Scheduler: {res['scheduler']}; the call took {res['wall_s']:.0f} s, the runs "
                  f"{res['sum_of_run_walls_s']:.0f} s together (a run's wall above is its simulation, including "
                  "the kernel's compilation where its worker compiled it first; the workers' start and set-up "
                  "are in the call's time).", ""]
    return "\n".join(lines)
