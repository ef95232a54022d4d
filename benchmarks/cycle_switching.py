"""R4 of issue 7: a whole EPA cycle at switching level, closed loop, either drivetrain;
prints one JSON row (wall time, peak RSS, eq. (19) efficiency beside the analytic tier).

    python benchmarks/cycle_switching.py highway [--system dual_inverter] [--t-end S] [--dt 25e-6]
        [--specialise | --no-specialise] [--json OUT.json]

``--specialise``: the kernel specialised to the drivetrain's structure; its compilation
falls into the warm-up call (``warm_up_call_s``), not into ``wall_s``. Default: the
library's (specialised from ``AUTO_SPECIALISE_T_END`` = 600 s of simulated time on, so
for whole cycles); the row's ``settings.specialise`` says which kernel ran.
"""

import os

# a first run, as in the sessions before the on-disk configuration cache: every
# configuration built (set PWLSIM_CACHE_DIR to use the cache)
os.environ.setdefault("PWLSIM_CACHE_DIR", "off")

import argparse
import json
import resource
import time

from pwlsim.scenario import load_scenario
from pwlsim.cli import _analytic_over
from pwlsim.studies._cycle_switching import AUTO_SPECIALISE_T_END, cycle_references, run_cycle_switching

from _worker import task_yardstick  # the host's speed before and after (see _worker.py)
from _common import float_environment  # the host's CPU and OpenBLAS kernels (results' last bits)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cycle", choices=["highway", "urban"])
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--dt", type=float, default=25e-6)
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-pulse-inhibit", action="store_true", help="keep switching at standstill")
    ap.add_argument("--system", choices=["conventional", "dual_inverter"], default="conventional")
    sp = ap.add_mutually_exclusive_group()
    sp.add_argument("--specialise", dest="specialise", action="store_true", help="kernel specialised to the circuit's structure")
    sp.add_argument("--no-specialise", dest="specialise", action="store_false", help="the general kernel")
    ap.set_defaults(specialise=None)
    a = ap.parse_args()
    sc = load_scenario()
    if a.specialise is None:  # the library's default, resolved here so that the warm-up compiles the same kernel
        t_run = a.t_end if a.t_end is not None else float(cycle_references(sc, a.cycle)[1][-1])
        a.specialise = t_run >= AUTO_SPECIALISE_T_END
    yard = [task_yardstick({"when": "before"})]
    t0 = time.perf_counter()
    run_cycle_switching(sc, a.cycle, dt=a.dt, t_end=0.2, system=a.system,
                        specialise=a.specialise)  # JIT warm-up (cache load or compile)
    warm = time.perf_counter() - t0
    o = run_cycle_switching(sc, a.cycle, dt=a.dt, t_end=a.t_end, pulse_inhibit=not a.no_pulse_inhibit, system=a.system,
                            specialise=a.specialise)
    o.pop("_series")
    yard.append(task_yardstick({"when": "after"}))
    # the analytic tier over the window the run covered (the whole cycle's beside a part of it
    # compared unlike things)
    eta_analytic, analytic_window = _analytic_over(sc, a.cycle, a.system, o["t_end_s"])
    row = {"case": "R4", "tool": "pwlsim (specialised)" if o["specialise"] else "pwlsim", "settings": {"cycle": a.cycle, "system": a.system, "dt": a.dt,
                                                         "losses": "extracted (event sink, integrals)",
                                                         "whole_cycle": a.t_end is None,
                                                         "pulse_inhibit": o["pulse_inhibit"],
                                                         "specialise": o["specialise"]},
           "sim_s": o["t_end_s"], "wall_s": o["wall_s"], "sim_s_per_wall_s": o["sim_s_per_wall_s"],
           "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "warm_up_call_s": warm,
           "eta_switching_level": o["eta_eq19"]["eta"], "eta_analytic_tier": eta_analytic, "analytic_tier_window_s": analytic_window,
           "host_yardstick": yard, "float_environment": float_environment(), "detail": o}
    text = json.dumps(row, indent=1, default=float)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
