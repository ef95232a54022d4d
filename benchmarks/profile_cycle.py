"""Where an R4 run's wall time goes: the kernel against the Python around it (cProfile).

    python benchmarks/profile_cycle.py [urban|highway] [--system dual_inverter] [--t-end 40]
        [--dt 25e-6] [--no-specialise] [--json OUT.json]

Runs the first ``--t-end`` seconds of a cycle at switching level (as ``cycle_switching.py``
does: closed loop, losses extracted, configuration cache off unless PWLSIM_CACHE_DIR is
set), after a warm-up call that compiles or loads the kernel, under cProfile, and prints
one JSON row: the wall time, the kernel's share (``run_kernel``'s own time), the
configurations' construction (``_ConfigCache.add``), the rest, and the functions with the
largest own time. cProfile's overhead falls on the Python side only (a few hundred calls
per simulated second), so the kernel's share is, if anything, understated.
"""

import os

os.environ.setdefault("PWLSIM_CACHE_DIR", "off")  # as cycle_switching.py: every configuration built

import argparse
import cProfile
import json
import pstats
import time

from pwlsim.scenario import load_scenario
from pwlsim.studies._cycle_switching import run_cycle_switching


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cycle", nargs="?", choices=["highway", "urban"], default="urban")
    ap.add_argument("--system", choices=["conventional", "dual_inverter"], default="conventional")
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--dt", type=float, default=25e-6)
    ap.add_argument("--no-specialise", dest="specialise", action="store_false")
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    if not a.t_end > 0.0:
        ap.error(f"--t-end must be > 0 s, got {a.t_end}")
    sc = load_scenario()
    t0 = time.perf_counter()
    run_cycle_switching(sc, a.cycle, dt=a.dt, t_end=0.2, system=a.system, specialise=a.specialise)
    warm = time.perf_counter() - t0
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    o = run_cycle_switching(sc, a.cycle, dt=a.dt, t_end=a.t_end, system=a.system, specialise=a.specialise)
    pr.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(pr).stats  # {(file, line, name): (cc, nc, tottime, cumtime, callers)}
    kernel = sum(v[2] for k, v in st.items() if k[2] == "run_kernel")
    build = sum(v[3] for k, v in st.items() if k[2] == "add" and k[0].endswith("_simulate.py"))
    top = sorted(st.items(), key=lambda kv: -kv[1][2])[:a.top]
    row = {
        "case": "R4-profile", "cycle": a.cycle, "system": a.system, "t_end_s": a.t_end, "dt": a.dt,
        "specialise": a.specialise, "warm_up_call_s": warm, "wall_s": wall,
        "kernel_s": kernel, "kernel_share": kernel / wall,
        "configurations_built": int(o["stats"]["configurations_built"]),
        "configuration_build_s": build, "configuration_build_share": build / wall,
        "rest_s": wall - kernel - build,
        "top_own_time": [{"function": f"{os.path.basename(k[0])}:{k[1]}({k[2]})", "calls": v[1], "own_s": v[2]}
                         for k, v in top],
    }
    text = json.dumps(row, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
