"""R2 / R3 of issue 7: the paper's two drivetrains in closed loop at the 50 kW point,
loss integrals on; prints JSON rows (simulated seconds per wall second).

    python benchmarks/closed_loop.py [--case R2|R3] [--t-end 0.2] [--specialise] [--json OUT.json]

Each row's wall is the median of timed runs after a warm-up, repeated until there are
>= 3 and they add up to >= 1 s (``_common.timed_repeats``); ``walls_s`` lists them.
Each row's ``peak_rss_MB`` is the process's peak so far (the rows before it included);
without ``--case`` both cases run in this one process (the peak RSS is then that of both).
Each row has its own untimed warm-up run at its step (its configurations built).

With ``--specialise`` each case also runs at dt = 25 us with the kernel specialised to
its structure (``settings={"specialise": True}``); ``compile_s`` is that kernel's first
call (its compilation: the configuration cache is off, so it is not kept on disk).
"""

import os

# a first run, as in the sessions before the on-disk configuration cache: every
# configuration built (set PWLSIM_CACHE_DIR to use the cache)
os.environ.setdefault("PWLSIM_CACHE_DIR", "off")

import argparse
import json
import resource
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

from pwlsim import simulate
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional, build_dual_inverter


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=("R2", "R3"), default=None, help="one case only (default: both)")
    ap.add_argument("--t-end", type=float, default=0.2)
    ap.add_argument("--specialise", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    sc = load_scenario()
    rows = []
    for case, build in (("R2", build_conventional), ("R3", build_dual_inverter)):
        if a.case not in (None, case):
            continue
        s = build(sc)
        simulate(s.circuit, t_end=0.01, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe])  # JIT warm-up
        for dt, spec in [(1e-6, False), (25e-6, False)] + ([(25e-6, True)] if a.specialise else []):
            extra = {}
            if spec:
                t0 = time.perf_counter()
                simulate(s.circuit, t_end=0.01, dt=dt, controls=s.controls, probes=[s.v_phase_probe],
                         settings={"specialise": True})
                extra = {"compile_s": time.perf_counter() - t0}
            def run():
                return simulate(s.circuit, t_end=a.t_end, dt=dt, controls=s.controls, probes=[s.v_phase_probe],
                                decimation=10 if dt < 5e-6 else 1, settings={"specialise": spec})

            run()  # warm-up at this row's step: its configurations built, not timed
            walls, r = C.timed_repeats(run)
            w = statistics.median(walls)
            extra.update(walls_s=walls, repeats=len(walls), wall_min_s=min(walls),
                         wall_first3_median_s=statistics.median(walls[:3]))
            rows.append({"case": case, "tool": "pwlsim (specialised)" if spec else "pwlsim", **extra,
                         "settings": {"system": s.name, "dt": dt, "losses": "integrals on"},
                         "sim_s": a.t_end, "wall_s": w, "sim_s_per_wall_s": a.t_end / w,
                         "events": r.stats["events"], "substeps": r.stats["substeps"],
                         "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
    text = json.dumps(rows, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
