"""Resident memory of one drive-cycle run over wall time: is it flat in simulated time?

    python benchmarks/rss_curve.py urban 700 [--specialise] > OUT.json

Runs ``run_cycle_switching`` (conventional drivetrain, dt = 25 us) for the first T
simulated seconds of the cycle and samples ``/proc/self/statm`` every 5 s of wall time
from a thread. ``ru_maxrss`` (the ``peak_rss_MB`` of the other scripts) is a peak only:
a process that JIT-compiles the kernel first holds LLVM's memory at that peak, which
says nothing about growth over the cycle. Prints JSON ``{"wall_s", "samples"}`` with
``[wall s, RSS MB]`` pairs. Linux only.
"""

import json
import os
import sys
import threading
import time

os.environ.setdefault("PWLSIM_CACHE_DIR", "off")

from pwlsim.scenario import load_scenario  # noqa: E402
from pwlsim.studies._cycle_switching import run_cycle_switching  # noqa: E402


def main():
    cyc, T = sys.argv[1], float(sys.argv[2])
    spec = "--specialise" in sys.argv[3:]
    sc = load_scenario()
    samples, stop = [], threading.Event()

    def monitor():
        t0 = time.time()
        while not stop.is_set():
            with open("/proc/self/statm") as f:
                rss = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
            samples.append((round(time.time() - t0, 1), round(rss, 1)))
            stop.wait(5.0)

    th = threading.Thread(target=monitor, daemon=True)
    th.start()
    o = run_cycle_switching(sc, cyc, dt=25e-6, t_end=T, specialise=spec)
    stop.set()
    th.join()
    print(json.dumps({"cycle": cyc, "t_end_s": T, "specialise": spec, "wall_s": o["wall_s"], "samples": samples}))


if __name__ == "__main__":
    main()
