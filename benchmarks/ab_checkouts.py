#!/usr/bin/env python
"""Wall time of two checkouts' ``src`` on one case, interleaved run by run.

    python benchmarks/ab_checkouts.py A_SRC B_SRC [--case R1|R2|R3] [--runs 200] [--json OUT.json]

The benchmark rows of two sessions are minutes or days apart, and this host's speed
drifts by up to ~35 % between phases, some only a minute long (benchmarks/README.md):
even processes of A and B alternating minute by minute differ by -15 to +16 % pair to
pair (session 28). So here two worker processes, one with checkout A's ``src`` on
``PYTHONPATH`` and one with B's, each warmed up (numba's cache loaded, the
configurations built, the specialised kernel compiled), take turns: A runs one
``simulate()`` of the case while B waits, then B one while A waits, ``--runs`` times
each (A first in even rounds, B first in odd ones), so both see the same host phases.
The case, specialised:

- R1: 0.1 s at dt = 50 us, integrals off, every sub-step end recorded (the best accurate
  R1 row of ``run.py``);
- R2 / R3: the closed-loop drivetrains at the 50 kW point, 0.2 s at 25 us, integrals on.

Each checkout gets its own ``NUMBA_CACHE_DIR`` and ``PWLSIM_CACHE_DIR`` (below a
temporary directory of this run, or ``--cache DIR``, kept for the next call). Two
processes of the same checkout differ too (R2: 5.6 %, R1: 2.7 %, each its own
compiled code and arrays at other addresses), so a verdict takes several calls. Prints JSON: both walls of every round, their
medians, the median of the rounds' ratios B / A and its spread (quartiles).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))

_CHILD = r"""
import json, sys, time
sys.path.insert(0, {here!r})
case = {case!r}
from pwlsim import simulate
if case == "R1":
    import _common as C
    c, ctl, pr, x0, _f1 = C.build("R1")
    kw = dict(t_end=0.1, dt=50e-6, controls=ctl, probes=pr, x0=x0,
              settings={{"integrals": False, "specialise": True, "record_substeps": True}})
else:
    from pwlsim.scenario import load_scenario
    from pwlsim.studies import build_conventional, build_dual_inverter
    s = (build_conventional if case == "R2" else build_dual_inverter)(load_scenario())
    c = s.circuit
    kw = dict(t_end=0.2, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe],
              settings={{"specialise": True}})
for _ in range(3):
    r = simulate(c, **kw)
print(json.dumps({{"ready": True, "events": r.stats["events"], "substeps": r.stats["substeps"]}}), flush=True)
for line in sys.stdin:
    if line.strip() != "run":
        break
    t0 = time.perf_counter()
    simulate(c, **kw)
    print(json.dumps({{"wall_s": time.perf_counter() - t0}}), flush=True)
"""


def _quartiles(v):
    v = sorted(v)
    q = statistics.quantiles(v, n=4) if len(v) > 1 else [v[0]] * 3
    return q[0], statistics.median(v), q[2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a_src")
    ap.add_argument("b_src")
    ap.add_argument("--case", choices=("R1", "R2", "R3"), default="R1")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--json")
    ap.add_argument("--cache", help="directory for both checkouts' caches, kept (default: a new temporary one); "
                                    "repeated calls then load the compiled kernels instead of compiling them")
    a = ap.parse_args(argv)
    tmp = a.cache or tempfile.mkdtemp(prefix="pwlsim-abc-")
    srcs = {"A": os.path.abspath(a.a_src), "B": os.path.abspath(a.b_src)}
    code = _CHILD.format(here=HERE, case=a.case)
    procs, info = {}, {}
    try:
        for tag in "AB":  # (one after the other: the first compiles alone)
            env = dict(os.environ, PYTHONPATH=srcs[tag], NUMBA_CACHE_DIR=os.path.join(tmp, tag, "numba"),
                       PWLSIM_CACHE_DIR=os.path.join(tmp, tag, "pwlsim"))
            procs[tag] = subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, text=True)
            info[tag] = json.loads(procs[tag].stdout.readline())
        walls = {"A": [], "B": []}
        for k in range(a.runs):
            for tag in ("AB" if k % 2 == 0 else "BA"):
                procs[tag].stdin.write("run\n")
                procs[tag].stdin.flush()
                walls[tag].append(json.loads(procs[tag].stdout.readline())["wall_s"])
    finally:
        for p in procs.values():
            if p.stdin:
                p.stdin.close()
            p.wait()
    ratios = [b / x for x, b in zip(walls["A"], walls["B"])]
    q1, med, q3 = _quartiles(ratios)
    res = {"case": a.case, "a_src": srcs["A"], "b_src": srcs["B"], "runs": a.runs,
           "events": {t: info[t]["events"] for t in info}, "substeps": {t: info[t]["substeps"] for t in info},
           "median_wall_s": {t: statistics.median(walls[t]) for t in walls},
           "min_wall_s": {t: min(walls[t]) for t in walls},
           "ratio_b_over_a_median": med, "ratio_b_over_a_quartiles": [q1, q3], "walls_s": walls}
    text = json.dumps(res, indent=1)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")
    print(json.dumps({k: v for k, v in res.items() if k != "walls_s"}, indent=1))


if __name__ == "__main__":
    main()
