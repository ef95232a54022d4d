"""One benchmark task in a fresh process: ``python _worker.py '<json task>'``.

Prints one line ``@@RESULT@@ <json>`` (a row, or a list of rows). Peak RSS is that
of this process (``ru_maxrss``), so each task's memory is its own.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time

T_PROC0 = time.perf_counter()
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import _common as C  # noqa: E402

REF_GRID = 1e-7  # [s] common recording grid of the references


def _row(case, tool, settings, sim_s, wall_s, st_=None, **extra):
    r = {
        "case": case, "tool": tool, "settings": settings, "sim_s": sim_s, "wall_s": wall_s,
        "sim_s_per_wall_s": (sim_s / wall_s) if wall_s else None,
        "steps_per_s": (st_["steps"] / wall_s) if st_ and wall_s else None,
        "events_per_s": (st_["events"] / wall_s) if st_ and wall_s else None,
        "i1_rel_err": None, "ripple_rel_err": None, "peak_rss_MB": C.peak_rss_mb(),
    }
    r.update(extra)
    return r


def _variant(case):
    """Benchmark case name -> (circuit family, builder kwargs)."""
    kw = {}
    base = case
    if case.endswith("-match"):  # R_on = R_D = 1 mohm: the circuit ngspice gets
        kw["r_on"] = 1e-3
        base = case[: -len("-match")]
    if base == "R1-cdc":
        kw["extra"] = "cdc"
    elif base == "R1-cdc+lc":
        kw["extra"] = "cdc+lc"
    elif base == "R1-regasym":  # the modulator motulator implements
        kw.update(sampling="regular_asymmetric", t_c0=0.5 / C.F_C)
    fam = "HB" if base.startswith("HB") else "R1"
    return fam, kw


_BUILD = [0.0, 0]  # configuration build time [s] and count of the last simulate()


def _timed_config_cache():
    """Time _ConfigCache.add (Python-side configuration build) without changing it."""
    import pwlsim._simulate as S

    if getattr(S._ConfigCache.add, "_bench_timed", False):
        return
    orig = S._ConfigCache.add

    def add(self, mask):
        t0 = time.perf_counter()
        try:
            return orig(self, mask)
        finally:
            _BUILD[0] += time.perf_counter() - t0
            _BUILD[1] += 1

    add._bench_timed = True
    S._ConfigCache.add = add


def _simulate(case, t_end, dt, decimation=1, probes=None, integrals=True, specialise=False,
              record_substeps=False):
    from pwlsim import simulate

    _timed_config_cache()
    _BUILD[0], _BUILD[1] = 0.0, 0

    fam, kw = _variant(case)
    c, ctl, pr, x0, f1 = C.build(fam, **kw)
    pr = probes or pr
    t0 = time.perf_counter()
    r = simulate(c, t_end=t_end, dt=dt, controls=ctl, probes=pr, x0=x0, decimation=decimation,
                 settings={"integrals": integrals, "specialise": specialise, "record_substeps": record_substeps})
    return r, time.perf_counter() - t0, f1


# ------------------------------------------------------------------ accuracy helpers
def _load_ref(path):
    z = np.load(path)
    return {k: z[k] for k in z.files}


def _ref_at(ref, t):
    """Reference values at instants t (which must lie on the reference grid)."""
    idx = np.rint((t - ref["t"][0]) / REF_GRID).astype(np.int64)
    ok = (idx >= 0) & (idx < len(ref["t"]))
    if not np.all(ok) or np.max(np.abs(ref["t"][idx] - t)) > 1e-12:
        raise ValueError("sample instants are not on the reference grid")
    return ref["y"][idx]


def accuracy_same_instants(t, y, ref):
    """Errors of samples (t, y) against the reference at the same instants, and dense."""
    ta, tb, f1 = float(ref["ta"]), float(ref["tb"]), float(ref["f1"])
    sel = (t >= ta - 1.5e-4) & (t <= tb + 1e-12)
    t, y = t[sel], y[sel]
    A, R = C.window_metrics(t, y, ta, tb, f1)
    Ar, Rr = C.window_metrics(t, _ref_at(ref, t), ta, tb, f1)
    Ad, Rd = float(ref["A1"]), float(ref["rip"])
    yr = _ref_at(ref, t)
    w = (t >= ta) & (t <= tb)
    return {
        "i1_rel_err": C.rel(A, Ar), "ripple_rel_err": C.rel(R, Rr),
        "i1_rel_err_dense": C.rel(A, Ad), "ripple_rel_err_dense": C.rel(R, Rd),
        "max_abs_err_A": float(np.max(np.abs(y[w] - yr[w]))),
        "i1_A": A, "ripple_rms_A": R,
    }


def accuracy_dense(t, y, ref):
    """Errors of a peer's output, linearly interpolated onto the reference grid."""
    ta, tb, f1 = float(ref["ta"]), float(ref["tb"]), float(ref["f1"])
    tr = ref["t"]
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or not np.all(np.diff(t) >= 0.0):
        raise ValueError("accuracy_dense: t must be 1-D, non-decreasing and as long as y")
    if not (t[0] <= ta and t[-1] >= tb - 1e-9):
        raise ValueError(f"accuracy_dense: the record [{t[0]:g}, {t[-1]:g}] s does not cover the "
                         f"window [{ta:g}, {tb:g}] s")
    # at a repeated instant (a switching event) np.interp takes the later sample; the
    # probes measured here are inductor currents, continuous there, so both agree
    yi = np.interp(tr, t, y)
    A, R = C.window_metrics(tr, yi, ta, tb, f1)
    w = (tr >= ta) & (tr <= tb)
    return {
        "i1_rel_err": C.rel(A, float(ref["A1"])), "ripple_rel_err": C.rel(R, float(ref["rip"])),
        "max_abs_err_A": float(np.max(np.abs(yi[w] - ref["y"][w]))),
        "i1_A": A, "ripple_rms_A": R,
    }


# ------------------------------------------------------------------ tasks
def task_pwlsim(a):
    """Timed pwlsim runs: one warm-up (cold_wall_s), then >= `repeats` adding up to
    >= `min_timed_s` (``_common.timed_repeats``); the row's wall is their median."""
    case, t_end, dt, rep = a["case"], a["t_end"], a["dt"], a.get("repeats", 3)
    t_imp = time.perf_counter()
    import pwlsim  # noqa: F401

    t_imp = time.perf_counter() - t_imp
    load0 = os.getloadavg()[0]
    integ = a.get("integrals", True)
    spec = a.get("specialise", False)
    sub = a.get("record_substeps", False)
    r, cold, f1 = _simulate(case, t_end, dt, integrals=integ, specialise=spec, record_substeps=sub)
    del r  # the warm-up's result is not kept through the timed runs (their peak RSS)
    kern, cpus, builds = [], [], []

    def one():
        c0 = time.process_time()
        r, w, f1 = _simulate(case, t_end, dt, integrals=integ, specialise=spec, record_substeps=sub)
        cpus.append(time.process_time() - c0)
        builds.append(_BUILD[0])
        kern.append(r.stats["wall_time_s"] - _BUILD[0])
        return w, r

    # the stopping rule sums the same simulate() walls that the row reports
    walls, r = C.timed_repeats(one, rep, a.get("min_timed_s", C.MIN_TIMED_S), inner_wall=True)
    wall = statistics.median(walls)
    n = len(walls)
    st = dict(r.stats)
    tool = "pwlsim" if integ else "pwlsim (integrals off)"
    if spec:
        tool = tool[:-1] + ", specialised)" if tool.endswith(")") else tool + " (specialised)"
    if sub:
        tool = tool[:-1] + ", sub-step record)" if tool.endswith(")") else tool + " (sub-step record)"
    row = _row(case, tool,
               f"dt={dt:g} s, t_end={t_end:g} s, median of {n} (after 1 warm-up; repeated until "
               f">= {rep} runs and >= {a.get('min_timed_s', C.MIN_TIMED_S):g} s), "
               "simulate() wall incl. configuration build and result assembly"
               + ("" if integ else "; conduction integrals off (waveforms only)")
               + ("; kernel specialised to the circuit's structure (settings specialise=True; cold_wall_s "
                  "includes its compilation)" if spec else "")
               + ("; every sub-step end recorded (settings record_substeps=True: each switching instant "
                  "and located crossing, besides the grid points)" if sub else ""), t_end, wall, st,
               cold_wall_s=cold, import_s=t_imp, walls_s=walls, repeats=n, wall_min_s=min(walls),
               wall_first3_median_s=statistics.median(walls[:3]),
               kernel_wall_s=statistics.median(kern), kernel_wall_min_s=min(kern),
               config_build_s=statistics.median(builds), configs_built=_BUILD[1],
               cpu_s=statistics.median(cpus), sim_s_per_cpu_s=t_end / statistics.median(cpus),
               loadavg_1min=[load0, os.getloadavg()[0]],
               dt=dt, n_states=None, stats=st)
    try:
        from pwlsim._simulate import StateSpaceModel  # noqa: F401

        fam, kw = _variant(case)
        c = C.build(fam, **kw)[0]
        row["n_states"] = len(c.compile().state_names())
    except Exception:  # pragma: no cover
        pass
    row["kernel_us_per_substep"] = statistics.median(kern) / max(1, st["substeps"]) * 1e6
    if a.get("ref") and sub:
        # the record's instants are the kernel's own (switching instants, not on the
        # reference grid): measured as the peers are, the record linearly interpolated
        # onto the dense reference grid; the simulation error and the interpolation's
        # together, so both pairs of fields hold these (dense) errors
        ref = _load_ref(a["ref"])
        acc = accuracy_dense(r.t, r[ref["probe"].item()], ref)
        row.update(acc)
        row["i1_rel_err_dense"], row["ripple_rel_err_dense"] = acc["i1_rel_err"], acc["ripple_rel_err"]
        row["record_rows"] = int(len(r.t))
        row["settings"] += (f"; accuracy of {ref['probe'].item()} over [{float(ref['ta']):.6g}, {float(ref['tb']):.6g}] s "
                            f"({int(ref['K'])} whole periods): the record ({len(r.t)} rows) linearly interpolated onto "
                            f"the {REF_GRID:g} s grid of {ref['label'].item()}, as the peers are measured")
    elif a.get("ref"):
        ref = _load_ref(a["ref"])
        row.update(accuracy_same_instants(r.t, r[ref["probe"].item()], ref))
        row["settings"] += (f"; accuracy of {ref['probe'].item()} over [{float(ref['ta']):.6g}, {float(ref['tb']):.6g}] s "
                            f"({int(ref['K'])} whole periods) vs {ref['label'].item()} at the same instants")
    return row


def task_reference(a):
    """Converged pwlsim reference on the 100 ns grid; saves the window to an npz."""
    case, t_end, dt, span = a["case"], a["t_end"], a["dt"], a["span"]
    dec = int(round(REF_GRID / dt))
    assert abs(dec * dt - REF_GRID) < 1e-18
    fam, _ = _variant(case)
    probe = "I(L)" if fam == "HB" else "I(M.La)"
    r, wall, f1 = _simulate(case, t_end, dt, decimation=dec, probes=[probe])
    ta, tb, K = C.whole_period_window(t_end, f1, span)
    sel = r.t >= ta - 2e-4
    t, y = r.t[sel].copy(), r[probe][sel].copy()
    A, R = C.window_metrics(t, y, ta, tb, f1)
    label = f"pwlsim dt={dt:g} s"
    np.savez(a["out"], t=t, y=y, ta=ta, tb=tb, K=K, f1=f1, A1=A, rip=R, probe=probe, label=label)
    row = _row(case, "pwlsim-reference", f"dt={dt:g} s, t_end={t_end:g} s, recorded every {REF_GRID:g} s, single run",
               t_end, wall, r.stats, i1_A=A, ripple_rms_A=R, window=[ta, tb], periods=K, stats=r.stats)
    if a.get("compare"):
        ref = _load_ref(a["compare"])
        acc = accuracy_same_instants(t, y, ref)
        row["convergence_vs"] = ref["label"].item()
        row.update({k: acc[k] for k in ("i1_rel_err", "ripple_rel_err", "max_abs_err_A")})
    return row


def task_ngspice(a):
    """ngspice on the matched circuit; accuracy vs the pwlsim reference of the same window."""
    import _ngspice as NG

    case, t_end, dt_max = a["case"], a["t_end"], a["dt_max"]
    fam, kw = _variant(case)
    c, ctl, pr, x0, f1 = C.build(fam, **kw)
    ref = _load_ref(a["ref"])
    probe = ref["probe"].item()
    out = wall = info = None
    err = None
    writer = ""
    if a.get("use_pwlsim_spice"):
        try:
            from pwlsim.spice import export_spice, run_ngspice

            txt = export_spice(c, ctl, t_end, dt_max, probes=[probe], x0=x0)
            t0 = time.perf_counter()
            o = run_ngspice(txt, [probe], timeout=a.get("timeout", 1800))
            wall = time.perf_counter() - t0
            tt, yy = o[probe]
            if tt[-1] < t_end * (1 - 1e-9):
                raise RuntimeError(f"ngspice stopped at t = {tt[-1]:.4g} s")
            out, info = {probe: (tt, yy)}, {"points": int(len(tt))}
            writer = "pwlsim.spice.export_spice/run_ngspice"
        except Exception as exc:  # fall back to the private writer, and say so
            err = f"pwlsim.spice failed: {str(exc).splitlines()[0][:160]}"
            out = None
            if a.get("no_fallback"):
                raise RuntimeError(err) from None
    if out is None:
        out, wall, info = NG.run(c, ctl, t_end, dt_max, [probe], x0, timeout=a.get("timeout", 1800))
        writer = "private writer benchmarks/_ngspice.py, gates: " + (
            "PWL with the exact natural-sampling edges" if fam == "R1" else "PULSE with the exact PWM edges")
    t, y = out[probe]
    row = _row(case, "ngspice", f"ngspice-39 batch, max step {dt_max:g} s, t_end={t_end:g} s (instead of the "
               f"benchmark's full length; per-second figures are wall / t_end, and the ngspice-timing rows show "
               f"them growing with t_end), netlist: {writer}"
               + (f" [{err}]" if err else "") + "; METHOD=gear MAXORD=2 RELTOL=1e-4; wall = whole ngspice process "
               f"(parse + analysis + wrdata); accuracy of {probe} over [{float(ref['ta']):.6g}, {float(ref['tb']):.6g}] s "
               f"({int(ref['K'])} periods), output interpolated onto the {REF_GRID:g} s grid, vs {ref['label'].item()}",
               t_end, wall, None, dt_max=dt_max, ngspice_info=info)
    row["steps_per_s"] = info["points"] / wall
    row["us_per_time_point"] = wall / info["points"] * 1e6
    if a.get("no_accuracy"):
        row["settings"] = row["settings"].split("; accuracy")[0] + "; timing only"
    else:
        row.update(accuracy_dense(t, y, ref))
    return row


def task_profile(a):
    """Where the time goes in one R1 sub-step (see README, 'Profile')."""
    import numba
    from numba import njit

    import pwlsim._simulate as S
    from pwlsim.kernel._propagate import input_values, output_row, propagate

    case, t_end, dt = a.get("case", "R1"), a.get("t_end", 0.1), a.get("dt", 1e-6)
    res = {}
    # 1) baseline
    _simulate(case, t_end, dt)
    base, bld = [], []
    for _ in range(3):
        r, w, _f = _simulate(case, t_end, dt)
        base.append(r.stats["wall_time_s"] - _BUILD[0])
        bld.append(_BUILD[0])
    res["config_build_s_per_call"] = statistics.median(bld)
    res["kernel_wall_min_s"] = min(base)
    st = r.stats
    res["kernel_wall_s"] = statistics.median(base)
    res["stats"] = st
    res["kernel_us_per_substep"] = res["kernel_wall_s"] / st["substeps"] * 1e6
    res["kernel_min_us_per_substep"] = res["kernel_wall_min_s"] / st["substeps"] * 1e6
    res["kernel_us_per_step"] = res["kernel_wall_s"] / st["steps"] * 1e6
    # 2) ablation: no conduction integrals (no Simpson mid-point propagation, no
    #    integral output rows) -- monkeypatched here, not a proposed user setting
    orig_ch, orig_en = S._integral_channels, S._energy_audit
    S._integral_channels = lambda ss: []
    S._energy_audit = lambda *args: {}
    try:
        _simulate(case, t_end, dt)
        noint = []
        for _ in range(3):
            r2, w2, _f = _simulate(case, t_end, dt)
            noint.append(r2.stats["wall_time_s"] - _BUILD[0])
    finally:
        S._integral_channels, S._energy_audit = orig_ch, orig_en
    res["kernel_wall_s_without_integrals"] = statistics.median(noint)
    res["kernel_wall_min_s_without_integrals"] = min(noint)
    # 3) one probe instead of three
    _simulate(case, t_end, dt, probes=["I(M.La)"])
    one = []
    for _ in range(3):
        r3, w3, _f = _simulate(case, t_end, dt, probes=["I(M.La)"])
        one.append(r3.stats["wall_time_s"] - _BUILD[0])
    res["kernel_wall_s_one_probe"] = statistics.median(one)
    res["kernel_wall_min_s_one_probe"] = min(one)
    # 4) micro-benchmarks of the kernel pieces with a real R1 configuration
    from pwlsim.statespace import StateSpaceModel

    fam, kw = _variant(case)
    c, ctl, pr, x0, f1 = C.build(fam, **kw)
    net = c.compile()
    ss = StateSpaceModel(net, pr)
    cache = S._ConfigCache(ss)
    # the configuration the run visited most often (from the event record)
    from collections import Counter

    cnt = Counter(int(mk) for mk in r.event_config)
    cache_all = S._ConfigCache(ss)
    t0 = time.perf_counter()
    for mk in cnt:
        cache_all.add(mk)
    res["config_build_ms_each"] = (time.perf_counter() - t0) / max(1, len(cnt)) * 1e3
    res["configs_in_event_record"] = len(cnt)
    for mk, _n in cnt.most_common(10):
        cfg = cache.add(mk)
        if not cfg.invalid and not cfg.fallback:
            break
    i = cache.count - 1
    lam, V, Vi, W = cache.lam[i], cache.V[i], cache.Vinv[i], cache.W[i]
    Cc, Dc = cfg.C, cfg.D  # dense rows of the configuration (the kernel uses the sparse form)
    n, m = ss.n, ss.m
    ngrp = len(ss.group_omega)
    in_group = np.array([d["group"] for d in ss.inputs], np.int64)
    omega = np.array(ss.group_omega, float)
    U = np.zeros(m, np.complex128)
    for k, d in enumerate(ss.inputs):
        U[k] = d["value"] if d["kind"] != "sine" else d["amp"] * np.exp(1j * d["phase"])
        if d["kind"] == "one":
            U[k] = 1.0
    x = np.array(x0[:n] if len(x0) >= n else np.zeros(n), float)
    x = np.ascontiguousarray(np.resize(x, n))
    work_c = np.zeros(n, np.complex128)
    work_g = np.zeros((ngrp, n), np.complex128)
    x1 = np.zeros(n)
    u1 = np.zeros(m)

    @njit
    def bench_prop(N, lam, V, Vi, W, x, U, in_group, omega, tau, work_c, work_g, x1):
        s = 0.0
        for k in range(N):
            propagate(lam, V, Vi, W, x, U, in_group, omega, tau * (1.0 + 1e-9 * k), work_c, work_g, x1)
            s += x1[0]
        return s

    @njit
    def bench_inputs(N, U, in_group, omega, tau, u1):
        s = 0.0
        for k in range(N):
            input_values(U, in_group, omega, tau * (1.0 + 1e-9 * k), u1)
            s += u1[0]
        return s

    @njit
    def bench_row(N, C, D, x, u):
        s = 0.0
        nr = C.shape[0]
        for k in range(N):
            s += output_row(C, D, k % nr, x, u)
        return s

    @njit
    def bench_fast(N, Phi, Gam, x, u, x1):
        # the proposed fast path: precomputed real Phi(h), Gamma(h) (DC inputs; the
        # sine inputs would add two real columns per frequency via an oscillator state)
        s = 0.0
        n = x.shape[0]
        m = u.shape[0]
        for k in range(N):
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Phi[i, j] * x[j]
                for j in range(m):
                    acc += Gam[i, j] * u[j]
                x1[i] = acc
            s += x1[0]
        return s

    NN = 2_000_000
    for fn, args in ((bench_prop, (lam, V, Vi, W, x, U, in_group, omega, dt, work_c, work_g, x1)),
                     (bench_inputs, (U, in_group, omega, dt, u1)),
                     (bench_row, (Cc, Dc, x, u1))):
        fn(10, *args)
        t0 = time.perf_counter()
        fn(NN, *args)
        res[f"{fn.__name__}_ns"] = (time.perf_counter() - t0) / NN * 1e9
    Phi = np.ascontiguousarray(np.real(V @ np.diag(np.exp(lam * dt)) @ Vi))
    Gam = np.ascontiguousarray(np.random.rand(n, m))
    bench_fast(10, Phi, Gam, x, u1, x1)
    t0 = time.perf_counter()
    bench_fast(NN, Phi, Gam, x, u1, x1)
    res["bench_fast_fullstep_ns"] = (time.perf_counter() - t0) / NN * 1e9
    ni = len(orig_ch(ss))
    res["sizes"] = {"n_states": n, "n_inputs": m, "n_groups": ngrp, "n_outputs": int(ss.n_out),
                    "n_devices": int(ss.nd), "n_integrals": ni, "n_probes": len(pr),
                    "configurations_visited": st["configurations"]}
    # per-sub-step operation counts of the kernel (from _kernel.py)
    sub = st["substeps"]
    ops = {
        "propagate_per_substep": 2.0 + 60.0 * 0 + (st["located_crossings"] * 8.0) / sub,  # end + Simpson mid (+root finding)
        "input_values_per_substep": 3.0,  # u0, u1, um
        "output_rows_per_substep": 3 * ni + ss.nd + (len(pr) * st["steps"]) / sub,
    }
    res["ops"] = ops
    est = {
        "propagate_us": ops["propagate_per_substep"] * res["bench_prop_ns"] / 1e3,
        "input_values_us": ops["input_values_per_substep"] * res["bench_inputs_ns"] / 1e3,
        "output_rows_us": ops["output_rows_per_substep"] * res["bench_row_ns"] / 1e3,
    }
    est["sum_us"] = sum(est.values())
    res["estimate_per_substep"] = est
    res["numba"] = numba.__version__
    row = _row(case, "pwlsim-profile", f"dt={dt:g} s, t_end={t_end:g} s; kernel wall = stats wall minus the "
               "configuration build, medians (and minima) of 3; "
               "micro-benchmarks of the kernel's numba functions on a visited R1 configuration", t_end,
               res["kernel_wall_s"], st, profile=res)
    return row


def task_cold(a):
    """First-ever run of R1 in this process (NUMBA_CACHE_DIR empty: JIT compile included)."""
    t_imp = time.perf_counter()
    import pwlsim  # noqa: F401

    t_imp = time.perf_counter() - t_imp
    r, w, f1 = _simulate("R1", a["t_end"], a["dt"])
    total = time.perf_counter() - T_PROC0
    return _row("R1", a.get("tool", "pwlsim-cold"), a["settings"] + f"; import {t_imp:.2f} s, first simulate() {w:.2f} s, "
                "process total excludes interpreter start-up (see total_process_wall_s)", a["t_end"], w, r.stats,
                import_s=t_imp, first_simulate_s=w, in_process_total_s=total,
                configurations_built=r.stats["configurations_built"],
                configurations_loaded=r.stats.get("configurations_loaded", 0),
                configurations_add_s=_BUILD[0])  # building or loading them, and their kernel tables


def task_yardstick(a):
    """The host's speed now, on fixed workloads that do not involve pwlsim.

    The benchmark hosts are shared: identical runs differed by up to 1.7x within
    one session, with no steal time recorded (benchmarks/README.md, session 5). A run records this yardstick at its start, middle and end, so a
    reader can tell a slow host from a slow pwlsim. Minima of ``repeats``.
    """
    from numba import njit

    @njit(cache=False)
    def numba_loop(n):
        # scalar complex arithmetic with a dependency chain, as in the kernel
        z = 0.0j
        s = 0.0
        for i in range(n):
            z = z * (0.999 + 0.001j) + np.exp(-1e-9 * i)
            s += z.real * 1e-9
        return s

    @njit(cache=False)
    def chase(nxt, n):
        # dependent loads through a random cycle: the latency of the cache level the
        # table lives in (a neighbour thrashing the shared L3 shows here, not above)
        j = 0
        for _ in range(n):
            j = nxt[j]
        return j

    def cycle(size, seed):
        p = np.random.default_rng(seed).permutation(size)
        nxt = np.empty(size, np.int64)
        nxt[p[:-1]] = p[1:]
        nxt[p[-1]] = p[0]
        return nxt

    def py_loop(n):
        s = 0
        for i in range(n):
            s += i * i
        return s

    l2, l3 = cycle(1 << 15, 1), cycle(1 << 20, 2)  # 256 KiB, 8 MiB
    numba_loop(10)
    chase(l2, 10)
    rep = a.get("repeats", 5)
    nb, py, c2, c3 = [], [], [], []
    for _ in range(rep):
        t0 = time.perf_counter()
        numba_loop(20_000_000)
        nb.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        py_loop(2_000_000)
        py.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        chase(l2, 5_000_000)
        c2.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        chase(l3, 1_000_000)
        c3.append(time.perf_counter() - t0)
    return {"when": a.get("when"), "numba_loop_ms": 1e3 * min(nb), "numba_loop_max_ms": 1e3 * max(nb),
            "python_loop_ms": 1e3 * min(py), "python_loop_max_ms": 1e3 * max(py),
            "chase_256KiB_ns": 1e9 * min(c2) / 5_000_000, "chase_8MiB_ns": 1e9 * min(c3) / 1_000_000,
            "loadavg_1min": os.getloadavg()[0]}


TASKS = {"pwlsim": task_pwlsim, "reference": task_reference, "ngspice": task_ngspice,
         "profile": task_profile, "cold": task_cold, "yardstick": task_yardstick}

if __name__ == "__main__":
    a = json.loads(sys.argv[1])
    out = TASKS[a["task"]](a)
    print("@@RESULT@@ " + json.dumps(out, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
