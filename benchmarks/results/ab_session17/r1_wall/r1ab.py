# R1, 0.1 s at 50 us, integrals off, specialised: the kernel wall (stats) and simulate() wall of
# repeated runs in one process, after warm-ups; prints JSON with the minimum and the median
import json, sys, time, statistics
tree = sys.argv[1]
sys.path.insert(0, tree + "/benchmarks")
import _worker as W
for _ in range(3):
    W._simulate("R1", 0.1, 5e-5, integrals=False, specialise=True)
ks, ws = [], []
t0 = time.perf_counter()
while time.perf_counter() - t0 < 8.0:
    r, wall, _ = W._simulate("R1", 0.1, 5e-5, integrals=False, specialise=True)
    ks.append(r.stats["wall_time_s"] * 1e3); ws.append(wall * 1e3)
print(json.dumps({"tree": tree, "runs": len(ks), "kernel_min_ms": min(ks), "kernel_median_ms": statistics.median(ks),
                  "simulate_min_ms": min(ws), "simulate_median_ms": statistics.median(ws)}))
