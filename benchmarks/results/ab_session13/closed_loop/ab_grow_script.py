import os, sys, time, json, resource
import numpy as np
from pwlsim import simulate
import pwlsim
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional, build_dual_inverter
sc = load_scenario()
out = {"src": pwlsim.__file__}
for case, b in (("R2", build_conventional), ("R3", build_dual_inverter)):
    s = b(sc)
    kw = dict(dt=25e-6, controls=s.controls, probes=[s.v_phase_probe], settings={"specialise": True})
    simulate(s.circuit, t_end=0.2, **kw)
    w = []; fl = []; kw_ = []
    for _ in range(int(os.environ.get("NREP", "11"))):
        f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        t0 = time.perf_counter(); r = simulate(s.circuit, t_end=1.0, **kw); w.append(time.perf_counter() - t0)
        fl.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0); kw_.append(r.stats["wall_time_s"])
    out[case] = {"min": min(w), "median": float(np.median(w)), "loop_wall_min": min(kw_), "minflt_median": float(np.median(fl)), "minflt_first": fl[0], "events": r.stats["events"]}
print(json.dumps(out))
