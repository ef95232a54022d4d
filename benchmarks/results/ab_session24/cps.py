"""Compile peak: one process, fresh caches, run_cycle_switching(highway, t_end=0.2, specialise=True)."""
import json, resource, sys, time
t0 = time.perf_counter()
from pwlsim.scenario import load_scenario
from pwlsim.studies import run_cycle_switching
sc = load_scenario()
r = run_cycle_switching(sc, "highway", t_end=0.2, specialise=True)
print(json.dumps({"tag": sys.argv[1], "wall_s": time.perf_counter() - t0,
                  "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
