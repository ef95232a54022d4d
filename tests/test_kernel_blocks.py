"""The SPWM3 block's gate edges (``pwlsim.kernel._blocks``) against the comparator they
implement, evaluated independently: upper switch on while the reference exceeds the
triangular carrier (natural sampling), or the reference sampled at the carrier minimum
(regular symmetric) or at its minimum and maximum (regular asymmetric); with a dead
time, each switch turns on ``dead_time`` after its complement turned off."""

import math

import numpy as np
import pytest

from pwlsim.kernel._blocks import BLK_SPWM3, SPWM_NATURAL, SPWM_REGULAR_ASYM, SPWM_REGULAR_SYM, block_sample

F_C, F_E, TH0 = 10e3, 170.0, 0.3
HALF = 0.5 / F_C
N_PERIODS = 60  # 0.35 fundamental periods of 170 Hz: every leg crosses both polarities


def _edges(sampling, m, dead):
    """Run the block from t = 0 for N_PERIODS carrier periods; returns its edges
    [(t, order pushed, gate, value)] and its sampling instants."""
    par = np.array([F_C, 0.0, m, F_E, TH0, sampling, dead, 0, 1, 2, 3, 4, 5, -1.0, -1.0, -1.0, 0.0])
    st = np.zeros(5)
    eq = np.zeros((257, 3))
    y, bus = np.zeros(1), np.zeros(1)
    edges, instants = [], []
    t = 0.0
    while t < N_PERIODS * 2 * HALF - 1e-12:
        instants.append(t)
        eq[0, 0] = 0
        nxt = block_sample(BLK_SPWM3, par, st, t, y, bus, eq)
        assert nxt > t
        for k in range(1, int(eq[0, 0]) + 1):
            edges.append((eq[k, 0], len(edges), int(eq[k, 1]), int(eq[k, 2])))
        t = nxt
    return sorted(edges), instants


def _levels(edges, times):
    """Gate values at ``times`` (edges applied in time order, ties in push order)."""
    out = np.zeros((len(times), 6), int)
    gate = np.full(6, -1)
    i = 0
    for j, t in enumerate(times):
        while i < len(edges) and edges[i][0] <= t:
            gate[edges[i][2]] = edges[i][3]
            i += 1
        out[j] = gate
    return out


def _comparator(sampling, m, t):
    """Upper switch of each leg on at the instants t (independent of the kernel)."""
    k = np.floor(t / HALF)
    frac = t / HALF - k
    rising = (k % 2) == 0
    carrier = np.where(rising, -1.0 + 2.0 * frac, 1.0 - 2.0 * frac)
    if sampling == SPWM_NATURAL:
        ts = t
    elif sampling == SPWM_REGULAR_SYM:
        ts = 2 * HALF * np.floor(t / (2 * HALF))
    else:
        ts = k * HALF
    ref = [np.clip(m * np.cos(2 * math.pi * F_E * ts + TH0 - ph * 2 * math.pi / 3), -1, 1) for ph in range(3)]
    return np.stack([r > carrier for r in ref], axis=1)


@pytest.mark.parametrize(("sampling", "m", "dead"), [
    (SPWM_NATURAL, 0.8, 0.0), (SPWM_NATURAL, 1.3, 0.0), (SPWM_NATURAL, 0.9, 1e-6),
    (SPWM_REGULAR_SYM, 0.8, 0.0), (SPWM_REGULAR_SYM, 0.9, 1e-6),
    (SPWM_REGULAR_ASYM, 1.3, 0.0), (SPWM_REGULAR_ASYM, 0.9, 1e-6),
])
def test_spwm3_edges_follow_the_comparator(sampling, m, dead):
    edges, instants = _edges(sampling, m, dead)
    # one sampling instant per carrier period: at t = 0, then at the latest edge of the
    # period just pushed, where it pushes the next one (the references are known
    # functions of time, so the kernel need not stop at the carrier's minimum or maximum)
    assert instants[0] == 0.0
    edge_t = {e[0] for e in edges}
    for i, ti in enumerate(instants[1:]):
        assert (i * 2 * HALF < ti < (i + 1) * 2 * HALF and ti in edge_t) or ti == (i + 1) * 2 * HALF, (i, ti)
        assert ti == max(e[0] for e in edges if e[0] < (i + 1) * 2 * HALF)
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0.0, N_PERIODS * 2 * HALF, 40000))
    c = _comparator(sampling, m, t)
    c_late = _comparator(sampling, m, np.maximum(t - dead, 0.0))
    # comparator transitions: skip the instants within 1 ns of one (root location)
    tt = np.linspace(0.0, N_PERIODS * 2 * HALF, 2_000_001)
    ct = _comparator(sampling, m, tt)
    flips = tt[1:][np.any(ct[1:] != ct[:-1], axis=1)]
    near = np.zeros(len(t), bool)
    for tf in (flips, flips + dead):
        idx = np.searchsorted(tf, t)
        d_lo = np.abs(t - tf[np.clip(idx - 1, 0, len(tf) - 1)])
        d_hi = np.abs(tf[np.clip(idx, 0, len(tf) - 1)] - t)
        near |= np.minimum(d_lo, d_hi) < 2 * (tt[1] - tt[0])
    g = _levels(edges, t)
    keep = ~near & (t > dead)
    assert keep.sum() > 30000
    for ph in range(3):
        hi, lo = g[keep, 2 * ph], g[keep, 2 * ph + 1]
        assert np.array_equal(hi == 1, c[keep, ph] & c_late[keep, ph]), ph
        assert np.array_equal(lo == 1, ~c[keep, ph] & ~c_late[keep, ph]), ph
        assert not np.any((hi == 1) & (lo == 1))


def test_spwm3_pushes_no_edge_at_a_carrier_extreme():
    # natural sampling within the linear range: every half period has one crossing per
    # leg, and the state at a carrier maximum or minimum is the one the half before it
    # left, so no edge (which would cost the kernel a sub-step) lies there -- but at
    # t = 0, where the block sets every gate
    edges, instants = _edges(SPWM_NATURAL, 0.8, 0.0)
    t = np.array([e[0] for e in edges])
    k = np.round(t / HALF)
    at_extreme = (np.abs(t - k * HALF) < 1e-15) & (t > 0.0)
    assert not np.any(at_extreme)
    assert np.count_nonzero(t == 0.0) == 6
    # and each leg's two gates change exactly at its crossings: 2 edges per half period
    # and leg (the block pushed one period beyond the last instant's)
    assert len(edges) == 6 + len(instants) * 3 * 2 * 2


def test_spwm3_open_loop_costs_no_sub_step_at_a_carrier_minimum():
    """Open-loop SPWM on a grid coarser than the carrier: the kernel's instants are the
    edges, the grid points and the located crossings only -- at 2 ms the carrier minima
    off the grid are gone -- and the result is that of the 50 us grid (whose points
    include every minimum) to rounding."""
    from pwlsim import simulate
    from pwlsim.circuit import Circuit, Inductor, Resistor, ThreePhaseInverter, VoltageSource
    from pwlsim.control import SPWM3

    def run(dt):
        c = Circuit("spwm_rl")
        c.add(VoltageSource("Vdc", "p", "0", value=400.0))
        c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
        for ph in "abc":
            c.add(Resistor(f"R{ph}", ph, f"m{ph}", R=0.5))
            c.add(Inductor(f"L{ph}", f"m{ph}", "n", L=2e-3))
        return simulate(c, t_end=0.02, dt=dt, controls=[SPWM3("inv", F_C, 0.8, 50.0)],
                        probes=["I(La)", "I(Lb)"], settings={"record_substeps": True})

    fine, coarse = run(2 * HALF), run(2e-3)
    n_min = round(0.02 / (2 * HALF))  # carrier minima in [0, t_end)
    assert fine.stats["events"] == coarse.stats["events"] > 0
    assert fine.stats["located_crossings"] == coarse.stats["located_crossings"] > 0
    assert coarse.stats["substeps"] == fine.stats["substeps"] - (n_min - 10)
    # the same events (instants, devices, currents and voltages) and, at the coarse grid's
    # points, the same currents; the located crossings' instants differ in their last
    # bits (their sub-steps start elsewhere)
    scale = np.max(np.abs(fine.signals))
    assert scale > 10.0
    ef, ec = fine.events, coarse.events
    assert ef.shape == ec.shape and np.array_equal(ef[:, 1:3], ec[:, 1:3])
    np.testing.assert_allclose(ec[:, 0], ef[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ec[:, 3:], ef[:, 3:], rtol=0, atol=1e-9 * scale)
    for tg in 2e-3 * np.arange(11):
        i_f = np.flatnonzero(np.abs(fine.t - tg) < 1e-15)[-1]
        i_c = np.flatnonzero(np.abs(coarse.t - tg) < 1e-15)[-1]
        np.testing.assert_allclose(coarse.signals[i_c], fine.signals[i_f], rtol=0, atol=1e-9 * scale)


def test_the_edge_queue_stays_in_time_order_and_in_push_order_at_one_time():
    """push_edge keeps the queue sorted (the kernel reads the next edge and the due
    ones at the front): a stable sort by time, a time that is not a number last, and a
    full queue refused without a change."""
    from pwlsim.kernel._blocks import push_edge

    rng = np.random.default_rng(12)
    for _ in range(50):
        eq = np.zeros((41, 3))
        pushed = []
        for k in range(40):
            t = float(rng.choice([0.5, 1.0, 1.5, np.nan])) if rng.random() < 0.5 else float(rng.uniform(0, 2))
            assert push_edge(eq, t, k, k % 2)
            pushed.append((t, k, k % 2))
        assert not push_edge(eq, 0.0, 99, 1) and eq[0, 0] == 40
        want = sorted(pushed, key=lambda r: (np.isnan(r[0]), 0.0 if np.isnan(r[0]) else r[0]))  # (stable)
        got = [(eq[i, 0], int(eq[i, 1]), int(eq[i, 2])) for i in range(1, 41)]
        assert [(g, v) for _, g, v in got] == [(g, v) for _, g, v in want]
        np.testing.assert_array_equal([t for t, _, _ in got], [t for t, _, _ in want])


@pytest.mark.parametrize(("tc0", "m", "f_e"), [(0.0, 0.8, F_E), (2.0, 1.1, F_E), (37.5, 0.3, F_E), (0.5, 0.9, 1500.0)])
def test_spwm3_natural_edges_are_the_comparator_roots(tc0, m, f_e):
    """Each natural-sampling edge is the instant where the reference meets the carrier,
    to a few units in the last place of t: against bisection on the comparator written
    here (each phase's cosine evaluated directly), from t = 0 and far from it (the
    block's Newton rotates the half period's start angle by a Taylor series, and its
    endpoints are the three phases from one cos/sin pair); at 1500 Hz the reference
    turns by 0.47 rad in a half period, beyond the series' 0.1 rad, so libm is called
    there too."""
    par = np.array([F_C, tc0, m, f_e, TH0, SPWM_NATURAL, 0.0, 0, 1, 2, 3, 4, 5, -1.0, -1.0, -1.0, 0.0])
    st = np.zeros(5)
    eq = np.zeros((257, 3))
    y, bus = np.zeros(1), np.zeros(1)
    edges = []
    t = tc0
    while t < tc0 + 40 * 2 * HALF:
        eq[0, 0] = 0
        t = block_sample(BLK_SPWM3, par, st, t, y, bus, eq)
        edges += [(eq[k, 0], int(eq[k, 1]), int(eq[k, 2])) for k in range(1, int(eq[0, 0]) + 1)]
    n = 0
    for tx, g, v in edges:
        k = math.floor((tx - tc0) / HALF + 1e-9)
        ta, tb = tc0 + k * HALF, tc0 + (k + 1) * HALF
        if tx <= ta + 1e-12 * max(1.0, ta):  # the gates set at a half's start, not a crossing
            continue
        ph, rising = g // 2, k % 2 == 0

        def f(s):
            c = -1 + 2 * (s - ta) / HALF if rising else 1 - 2 * (s - ta) / HALF
            return m * math.cos(2 * math.pi * f_e * s + TH0 - ph * 2 * math.pi / 3) - c

        lo, hi = ta, tb
        assert (f(lo) > 0) != (f(hi) > 0)
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if (f(mid) > 0) == (f(lo) > 0):
                lo = mid
            else:
                hi = mid
        assert tx == pytest.approx(0.5 * (lo + hi), abs=4e-15 * max(1.0, tx)), (tx, g, v)
        n += 1
    assert n >= 40 * 2 * 3 * 2 * (0.5 if m > 1 else 1)  # (overmodulation: halves without a crossing)
    # and the gates the edges set are the comparator's at every instant (upper on while
    # the reference exceeds the carrier, the lower one its complement), halves without a
    # crossing included; instants within 1 ns of an edge are left out
    ts = np.sort(np.random.default_rng(11).uniform(tc0, tc0 + 40 * 2 * HALF, 20000))
    et = np.array(sorted({e[0] for e in edges}))
    idx = np.searchsorted(et, ts)
    near = np.minimum(np.abs(ts - et[np.clip(idx - 1, 0, len(et) - 1)]), np.abs(et[np.clip(idx, 0, len(et) - 1)] - ts))
    ts = ts[near > 1e-9]
    order = sorted(range(len(edges)), key=lambda i: (edges[i][0], i))  # (time order, ties as pushed)
    gate = np.full(6, -1)
    j = 0
    for t in ts:
        while j < len(order) and edges[order[j]][0] <= t:
            gate[edges[order[j]][1]] = edges[order[j]][2]
            j += 1
        k = math.floor((t - tc0) / HALF)
        frac = (t - tc0) / HALF - k
        carrier = -1 + 2 * frac if k % 2 == 0 else 1 - 2 * frac
        for ph in range(3):
            up = m * math.cos(2 * math.pi * f_e * t + TH0 - ph * 2 * math.pi / 3) > carrier
            assert (gate[2 * ph], gate[2 * ph + 1]) == ((1, 0) if up else (0, 1)), (t, ph, gate)
