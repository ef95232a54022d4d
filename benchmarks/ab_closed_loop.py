"""R2 / R3 in one process: the general and the specialised kernel alternating.

    python benchmarks/ab_closed_loop.py [--pairs 5] [--t-end 1.0] [--dt 25e-6] [--json OUT.json]

The benchmark rows of ``closed_loop.py`` are medians of three runs of each kernel one
after the other, so a drift of the host between them reads as a difference of the
kernels. Here both run in one process, in alternating order (general first in even
pairs, specialised first in odd ones), after a warm-up of each; the configurations are
built in the warm-up, the specialised kernels compiled there (and cached in a private
``PWLSIM_CACHE_DIR`` of this run). Prints JSON: every wall time, and the ratio of the
medians (specialised / general).
"""

import os
import tempfile

_TMP = tempfile.mkdtemp(prefix="pwlsim-ab-")
os.environ["PWLSIM_CACHE_DIR"] = _TMP  # private: compiled once here, no one else's cache

import argparse
import json
import statistics
import time

from pwlsim import simulate
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional, build_dual_inverter

from _worker import task_yardstick  # the host's speed before and after (see _worker.py)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=25e-6)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    sc = load_scenario()
    rows = []
    yard = [task_yardstick({"when": "before"})]
    for case, build in (("R2", build_conventional), ("R3", build_dual_inverter)):
        s = build(sc)

        def run(spec, t):
            return simulate(s.circuit, t_end=t, dt=a.dt, controls=s.controls, probes=[s.v_phase_probe],
                            settings={"specialise": spec})

        for spec in (False, True):
            run(spec, 0.05)  # warm-up: kernel load or compilation, configurations
        walls = {False: [], True: []}
        for p in range(a.pairs):
            for spec in ((False, True) if p % 2 == 0 else (True, False)):
                t0 = time.perf_counter()
                r = run(spec, a.t_end)
                walls[spec].append(time.perf_counter() - t0)
        g, sp = statistics.median(walls[False]), statistics.median(walls[True])
        rows.append({"case": case, "tool": "pwlsim general vs specialised, alternating in one process",
                     "settings": {"system": s.name, "dt": a.dt, "losses": "integrals on", "pairs": a.pairs},
                     "sim_s": a.t_end, "general_walls_s": walls[False], "specialised_walls_s": walls[True],
                     "general_sim_s_per_wall_s": a.t_end / g, "specialised_sim_s_per_wall_s": a.t_end / sp,
                     "median_ratio_specialised_to_general": sp / g, "events": r.stats["events"],
                     "configurations_built_in_last_run": r.stats["configurations_built"]})
    yard.append(task_yardstick({"when": "after"}))
    for r in rows:
        r["host_yardstick"] = yard
    text = json.dumps(rows, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
