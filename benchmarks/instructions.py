"""Instruction counts of one R1 ``simulate()``: a measure the host's speed drift cannot move.

    python benchmarks/instructions.py [--case R1|R2|R3|R4U] [--t-end 0.02] [--dt 5e-5] [--integrals] [--bound]
        [--specialise] [--cache-sim] [--json OUT.json]

Runs R1 under ``valgrind --tool=callgrind`` with collection switched on only around one
``simulate()`` (after a warm-up run in the same process, so the numba cache load and the
configuration builds are outside it), through valgrind's client requests in a tiny C
helper compiled here with ``cc``. Prints JSON: the instructions of the kernel
(``Dispatcher_call``, inclusive: the numba code and the libm it calls) and of the whole
measured region (which includes the benchmark's circuit build in ``_worker._simulate``).
Needs valgrind (with its headers) and a C compiler. The kernel is compiled outside
valgrind, for the CPU valgrind presents (``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES``),
into a private numba cache the run inside valgrind loads: about 3 min for the default
0.02 s, 4 min for R2 (``--compile-in-valgrind``, the method of sessions 8-14, compiles
inside valgrind: 14 and 8-20 min; its counts are 0.5-1.2 % higher for the same code).
Set ``PYTHONPATH`` to measure another checkout's ``src``. With ``--bound`` the measured
region runs the hand-written R1 kernel of ``bound_r1.py`` instead (the floor a generated
kernel could approach; integrals do not apply). ``--case R2``/``R3``: the closed-loop
drivetrains at the 50 kW point (integrals on, dt as given; use ``--dt 25e-6 --t-end 0.05``).
``--case R4U``: the first ``--t-end`` seconds of R4's UDDS, conventional drivetrain (its
light load: the boost in discontinuous conduction, pulse inhibit at standstill; use
``--dt 25e-6 --t-end 40``, about 8 min).
``--specialise``: ``settings={"specialise": True}``, compiled (and cached in a private
``PWLSIM_CACHE_DIR``) by a run outside valgrind first. ``--cache-sim``: callgrind's
cache and branch-predictor simulation too (``--cache-sim=yes --branch-sim=yes``; the
row then has the kernel's first-level instruction and data cache misses and its
mispredicted conditional and indirect branches, as valgrind models them -- this host
has no hardware counters; about twice as slow).
"""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))

_C = r"""
#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_stop(void) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS_AT("measured"); }
"""

_RUN = r"""
import ctypes, sys
sys.path.insert(0, {here!r})
lib = ctypes.CDLL({lib!r})
import _worker as W
import bound_r1 as B
T, dt, integ, bound, case, spec = {t_end!r}, {dt!r}, {integ!r}, {bound!r}, {case!r}, {spec!r}
if case in ("R2", "R3"):
    from pwlsim import simulate
    from pwlsim.scenario import load_scenario
    from pwlsim.studies import build_conventional, build_dual_inverter
    s = (build_conventional if case == "R2" else build_dual_inverter)(load_scenario())
    run = lambda t: simulate(s.circuit, t_end=t, dt=dt, controls=s.controls, probes=[s.v_phase_probe],
                             settings={{"specialise": spec}})
elif case == "R4U":
    from pwlsim.scenario import load_scenario
    from pwlsim.studies import run_cycle_switching
    sc = load_scenario()
    run = lambda t: run_cycle_switching(sc, "urban", dt=dt, t_end=max(t, 0.2), specialise=spec)
elif bound:
    run = lambda t: B.run_bound(t, dt)
else:
    run = lambda t: W._simulate("R1", t, dt, integrals=integ, specialise=spec)
if len(sys.argv) > 1:  # outside valgrind: compile (and cache) the kernel
    run({warm!r})
    sys.exit(0)
run({warm!r})  # warm-up: the cached kernel and the configurations
lib.cg_start()
run(T)
lib.cg_stop()
"""


_CPU = ("import llvmlite.binding as ll; ll.initialize_native_target(); "
        "print(ll.get_host_cpu_name(), ll.get_host_cpu_features().flatten())")


def _commit():
    """The commit of the measured pwlsim (the checkout ``PYTHONPATH`` points to, not this
    script's), with ``+dirty`` where its ``src`` has uncommitted changes."""
    try:
        src = subprocess.run([sys.executable, "-c", "import os, pwlsim; print(os.path.dirname(pwlsim.__file__))"],
                             capture_output=True, text=True, check=True).stdout.strip()
        head = subprocess.run(["git", "-C", src, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", src, "status", "--porcelain", "--", "."], capture_output=True, text=True,
                               check=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=0.02)
    ap.add_argument("--dt", type=float, default=5e-5)
    ap.add_argument("--integrals", action="store_true", help="with the conduction integrals (default off)")
    ap.add_argument("--bound", action="store_true", help="the hand-written R1 kernel of bound_r1.py")
    ap.add_argument("--case", choices=("R1", "R2", "R3", "R4U"), default="R1")
    ap.add_argument("--specialise", action="store_true", help="settings specialise=True")
    ap.add_argument("--cache-sim", action="store_true", help="simulate the caches and the branch predictor too")
    ap.add_argument("--compile-in-valgrind", action="store_true",
                    help="let numba compile inside valgrind (sessions 8-14's method; slow)")
    ap.add_argument("--warm-up", type=float, default=0.002,
                    help="simulated seconds of the warm-up run before the measured one (default 0.002, the "
                         "sessions' setting); as long as --t-end, every configuration is built in the warm-up "
                         "and the measured run does not return to Python to add one")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    for tool in ("valgrind", "callgrind_annotate", "cc"):
        if shutil.which(tool) is None:
            sys.exit(f"instructions.py: {tool} is not installed")
    with tempfile.TemporaryDirectory() as d:
        lib = os.path.join(d, "libcgctl.so")
        src = os.path.join(d, "cgctl.c")
        with open(src, "w") as f:
            f.write(_C)
        subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", lib, src], check=True)
        script = os.path.join(d, "run.py")
        with open(script, "w") as f:
            f.write(_RUN.format(here=HERE, lib=lib, t_end=a.t_end, dt=a.dt, integ=a.integrals,
                                bound=a.bound, case=a.case, spec=a.specialise, warm=a.warm_up))
        out = os.path.join(d, "cg.out")
        # compiled outside valgrind for the CPU valgrind presents (no AVX-512), into a
        # private numba cache that the run inside valgrind then loads: the same code as
        # compiled inside valgrind (which detects that CPU), without the hour it takes there
        # (--compile-in-valgrind: the method of sessions 8-14, whose counts are 0.5-1.2 %
        # higher for the same code, cause not traced: benchmarks/README.md, session 15)
        env = dict(os.environ, PWLSIM_CACHE_DIR="off")
        if not a.compile_in_valgrind:
            cpu = subprocess.run(["valgrind", "--tool=none", os.path.realpath(sys.executable), "-c", _CPU],
                                 check=True, capture_output=True, text=True).stdout.split()
            env.update(NUMBA_CACHE_DIR=os.path.join(d, "numba-cache"), NUMBA_CPU_NAME=cpu[0],
                       NUMBA_CPU_FEATURES=cpu[1])
        if a.specialise:
            env["PWLSIM_CACHE_DIR"] = os.path.join(d, "pwlsim-cache")
        if a.specialise or not a.compile_in_valgrind:
            subprocess.run([sys.executable, script, "compile"], check=True, env=env)
        # the interpreter itself (a pyenv shim would be a shell script, which valgrind follows no further)
        sim = ["--cache-sim=yes", "--branch-sim=yes"] if a.cache_sim else []
        subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}", *sim,
                        os.path.realpath(sys.executable), script], check=True, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        dumps = sorted(p for p in os.listdir(d) if p.startswith("cg.out."))
        if not dumps:
            sys.exit("instructions.py: callgrind wrote no measured dump")
        ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", os.path.join(d, dumps[0])], check=True,
                             capture_output=True, text=True).stdout
    total = int(re.search(r"^\s*([\d,]+) \(100\.0%\).*PROGRAM TOTALS", ann, re.M).group(1).replace(",", ""))
    m = re.search(r"^(.*)\s\S*_dispatcher\.cpp:Dispatcher_call", ann, re.M)
    cols = [int(v.replace(",", "")) for v in re.findall(r"([\d,]+) \(\s*[\d.]+%\)", m.group(1))] if m else []
    kernel = cols[0] if cols else None
    events = re.search(r"^Events shown:\s+(.*)$", ann, re.M).group(1).split()
    row = {"method": "compiled inside valgrind" if a.compile_in_valgrind else "compiled outside valgrind for its CPU",
           "case": a.case, "tool": "bound (hand-written R1 kernel, callgrind)" if a.bound else
           ("pwlsim, specialised (callgrind)" if a.specialise else "pwlsim (callgrind)"), "t_end": a.t_end, "dt": a.dt, "warm_up": a.warm_up, "integrals": (a.integrals and not a.bound) or a.case != "R1",
           "commit": _commit(),
           "kernel_instructions": kernel, "measured_region_instructions": total}
    if a.cache_sim:
        row["kernel_events"] = dict(zip(events, cols))  # Ir, I1mr, D1mr, Bcm (mispredicted), Bc, Bim, ...
    text = json.dumps(row, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
