#!/usr/bin/env python
"""Wall time of two checkouts' ``src`` on one case, in alternating processes.

    python benchmarks/ab_checkouts.py A_SRC B_SRC [--case R1|R2|R3] [--pairs 3] [--runs 30]
        [--json OUT.json]

The benchmark rows of two sessions are minutes or days apart, and this host's speed
drifts by up to ~35 % between phases (benchmarks/README.md), so a kernel change smaller
than that is measured here instead: a process with checkout A's ``src`` on ``PYTHONPATH``,
then one with B's, alternating for ``--pairs`` pairs (A first in even pairs, B first in
odd ones). Each process warms up (numba's cache loaded, the configurations built, the
specialised kernel compiled on the first pair) and then times ``--runs`` calls of
``simulate()`` of the case, specialised:

- R1: 0.1 s at dt = 50 us, integrals off, every sub-step end recorded (the best accurate
  R1 row of ``run.py``);
- R2 / R3: the closed-loop drivetrains at the 50 kW point, 0.2 s at 25 us, integrals on.

Each checkout gets its own ``NUMBA_CACHE_DIR`` and ``PWLSIM_CACHE_DIR`` (below a
temporary directory of this run). Prints JSON: every process's median and minimum, and
the ratio of the medians of the process medians (B / A).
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
case, runs = {case!r}, {runs}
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
    c, x0 = s.circuit, None
    kw = dict(t_end=0.2, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe],
              settings={{"specialise": True}})
simulate(c, **kw)
simulate(c, **kw)
w = []
for _ in range(runs):
    t0 = time.perf_counter()
    r = simulate(c, **kw)
    w.append(time.perf_counter() - t0)
print(json.dumps({{"walls_s": w, "events": r.stats["events"], "substeps": r.stats["substeps"]}}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a_src")
    ap.add_argument("b_src")
    ap.add_argument("--case", choices=("R1", "R2", "R3"), default="R1")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="pwlsim-abc-")
    srcs = {"A": os.path.abspath(a.a_src), "B": os.path.abspath(a.b_src)}
    code = _CHILD.format(here=HERE, case=a.case, runs=a.runs)
    rows = {"A": [], "B": []}
    for p in range(a.pairs):
        for tag in ("AB" if p % 2 == 0 else "BA"):
            env = dict(os.environ, PYTHONPATH=srcs[tag], NUMBA_CACHE_DIR=os.path.join(tmp, tag, "numba"),
                       PWLSIM_CACHE_DIR=os.path.join(tmp, tag, "pwlsim"))
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            rows[tag].append({"pair": p, "median_s": statistics.median(r["walls_s"]), "min_s": min(r["walls_s"]),
                              "events": r["events"], "substeps": r["substeps"]})
            print(f"pair {p} {tag}: median {1e3 * rows[tag][-1]['median_s']:.3f} ms, "
                  f"min {1e3 * rows[tag][-1]['min_s']:.3f} ms", file=sys.stderr)
    med = {t: statistics.median(x["median_s"] for x in rows[t]) for t in rows}
    res = {"case": a.case, "a_src": srcs["A"], "b_src": srcs["B"], "pairs": a.pairs, "runs": a.runs,
           "rows": rows, "median_of_medians_s": med, "ratio_b_over_a": med["B"] / med["A"]}
    text = json.dumps(res, indent=1)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
