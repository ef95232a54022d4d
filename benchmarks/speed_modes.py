"""How steady is this host? One case run back to back in one process, its kernel walls.

    python benchmarks/speed_modes.py [--case R1|R2|R3] [--seconds 8] [--processes 3] [--specialise]
        [--json OUT.json]

R1: 0.025 s at dt = 1 us (integrals on); R2 / R3: the conventional / dual-inverter
drivetrain, 0.05 s at 25 us, closed loop with loss integrals (``--specialise``: with
``settings={"specialise": True}``, compiled before the first timed run). Set
``PYTHONPATH`` to time another checkout's ``src``; alternate two checkouts' processes
for an A/B comparison. Each of ``--processes`` fresh processes runs the
case for ``--seconds`` of wall time after two warm-up runs and records every run's
kernel wall (``stats["wall_time_s"]``). Prints JSON, one row per process: the count,
minimum, 10/25/50/75/90th percentiles and maximum [ms], and a 12-bin histogram.

Why (session 11): the benchmark's rows are medians of 3 runs in a fresh process, and
the same code on this host gave per-process results 2.2x apart. Run back to back, the
walls are bimodal: a fast mode and a mode 1.6-2.1x slower, switching within seconds and
within one process -- a property of the host (two vCPUs on one core of a shared
machine), not of the code. A median of 3 lands in either mode; an A/B comparison is
only fair where both sides saw the same mode (alternating pairs, or the fast mode's
low percentiles of long runs like these).
"""

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

_CHILD = r"""
import json, os, sys, time
os.environ.setdefault("PWLSIM_CACHE_DIR", "off")
sys.path.insert(0, {here!r})
import numpy as np
case, seconds, spec = {case!r}, {seconds!r}, {spec!r}
if case == "R1":
    import _worker as W
    run = lambda: W._simulate("R1", 0.025, 1e-6, specialise=spec)[0]
    what = "R1, 0.025 s at dt = 1 us, integrals on"
else:
    from pwlsim import simulate
    from pwlsim.scenario import load_scenario
    from pwlsim.studies import build_conventional, build_dual_inverter
    s = (build_conventional if case == "R2" else build_dual_inverter)(load_scenario())
    run = lambda: simulate(s.circuit, t_end=0.05, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe],
                           settings={{"specialise": spec}})
    what = case + (" (conventional" if case == "R2" else " (dual inverter") + ", closed loop, loss integrals), 0.05 s at dt = 25 us"
what += ", specialised" if spec else ""
import pwlsim
run(); run()
ks = []
t0 = time.time()
while time.time() - t0 < seconds:
    ks.append(run().stats["wall_time_s"] * 1e3)
ks = np.array(ks)
h, e = np.histogram(ks, bins=12)
p = np.percentile(ks, [10, 25, 50, 75, 90])
print("@@ROW@@ " + json.dumps({{"case": case, "what": what, "src": os.path.dirname(os.path.dirname(pwlsim.__file__)), "runs": len(ks), "min_ms": ks.min(),
      "p10_ms": p[0], "p25_ms": p[1], "median_ms": p[2], "p75_ms": p[3], "p90_ms": p[4], "max_ms": ks.max(),
      "histogram_ms": [[round(float(a), 2), int(n)] for a, n in zip(e[:-1], h)]}}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=("R1", "R2", "R3"), default="R1")
    ap.add_argument("--specialise", action="store_true")
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--processes", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    rows = []
    for _ in range(a.processes):
        p = subprocess.run([sys.executable, "-c", _CHILD.format(here=HERE, case=a.case, seconds=a.seconds, spec=a.specialise)],
                           capture_output=True, text=True, env=env, timeout=600)
        line = [x for x in p.stdout.splitlines() if x.startswith("@@ROW@@ ")]
        if p.returncode != 0 or not line:
            sys.exit(f"speed_modes.py: the child failed: {(p.stderr or p.stdout).strip().splitlines()[-1:]}")
        rows.append(json.loads(line[0][8:]) | {"ended": time.strftime("%H:%M:%S")})
    text = json.dumps(rows, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
