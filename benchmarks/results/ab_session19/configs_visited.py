"""Sessions 18-19 record: configurations visited by R2 / R3 at the 50 kW point.

    python benchmarks/results/ab_session19/configs_visited.py > configs_visited.txt

0.2 s at 25 us after a 0.05 s warm-up run; counts the configuration after each event
instant from 0.05 s on, and the share of those instants in the most visited ones.
"""
import numpy as np, sys
from pwlsim import simulate
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional, build_dual_inverter
sc = load_scenario()
for name, build in (("R2", build_conventional), ("R3", build_dual_inverter)):
    s = build(sc)
    simulate(s.circuit, t_end=0.05, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe])
    r = simulate(s.circuit, t_end=0.2, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe])
    ev, cfg = r.events, r.event_config
    print(name, "events", ev.shape, "event_config", cfg.shape, cfg.dtype, "stats", {k: r.stats[k] for k in ("substeps", "events", "configurations", "consistency_iterations") if k in r.stats})
    # configuration sequence at each event instant (after the event): time-weighted residency
    t = ev[:, 0]
    c = cfg if cfg.ndim == 1 else cfg[:, 0]
    # collapse events at the same instant to the last configuration
    last = np.r_[np.diff(t) > 0, True]
    tt, cc = t[last], c[last]
    dur = np.diff(np.r_[tt, 0.2])
    sel = tt >= 0.05
    u, inv = np.unique(cc[sel], return_inverse=True)
    res = np.bincount(inv, weights=dur[sel]); cnt = np.bincount(inv)
    order = np.argsort(-cnt)
    cum = np.cumsum(cnt[order]) / cnt.sum()
    print(name, "distinct configurations after 0.05 s:", len(u), "instants:", cnt.sum(),
          "share of instants in top 8/16/32/64:", [round(float(cum[min(k, len(cum)) - 1]), 4) for k in (8, 16, 32, 64)])
