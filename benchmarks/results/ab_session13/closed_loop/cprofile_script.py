import os, sys, time, cProfile, pstats
os.environ.setdefault("PWLSIM_CACHE_DIR", "off")
from pwlsim import simulate
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional, build_dual_inverter
sc = load_scenario()
case = sys.argv[1] if len(sys.argv) > 1 else "R2"
s = (build_conventional if case == "R2" else build_dual_inverter)(sc)
kw = dict(dt=25e-6, controls=s.controls, probes=[s.v_phase_probe], settings={"specialise": True})
simulate(s.circuit, t_end=0.2, **kw)
t0 = time.perf_counter(); r = simulate(s.circuit, t_end=1.0, **kw); print("wall", time.perf_counter() - t0)
pr = cProfile.Profile(); pr.enable(); r = simulate(s.circuit, t_end=1.0, **kw); pr.disable()
st = pstats.Stats(pr); st.sort_stats("tottime").print_stats(18)
