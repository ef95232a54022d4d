import os, resource, sys, time, json
from pwlsim import simulate
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional
s = build_conventional(load_scenario())
simulate(s.circuit, t_end=0.002, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe])  # general kernel (cached)
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t0 = time.perf_counter()
simulate(s.circuit, t_end=0.002, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe], settings={"specialise": True})
print(json.dumps({"src": sys.argv[1], "rss_before_MB": r0, "peak_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "compile_s": time.perf_counter() - t0}))
