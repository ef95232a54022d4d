"""Gate edges near the limits of modulation: no pulse narrower than the dead time, both
switches of a leg never gated on together (regular-sampled SPWM3 and the leg edges of the
FOC / dual-inverter controllers)."""

import numpy as np
import pytest

from pwlsim import simulate
from pwlsim.circuit import Circuit, Inductor, ThreePhaseInverter, VoltageSource
from pwlsim.control import SPWM3
from pwlsim.kernel._drive import leg_edges


def _apply_fifo(eq):
    """Gate states (hi, lo) after every instant of the queued edges, applied in time
    order and, at one instant, in the order pushed (the kernel's rule)."""
    n = int(eq[0, 0])
    rows = [(eq[k, 0], k, int(eq[k, 1]), int(eq[k, 2])) for k in range(1, n + 1)]
    rows.sort(key=lambda r: (r[0], r[1]))
    gate = {0: 0, 1: 1}  # before: lower on (the state any half-period may follow)
    states = []
    i = 0
    while i < len(rows):
        t = rows[i][0]
        while i < len(rows) and rows[i][0] == t:
            gate[rows[i][2]] = rows[i][3]
            i += 1
        states.append((t, gate[0], gate[1]))
    return states


@pytest.mark.parametrize("dead", [0.0, 1e-6])
@pytest.mark.parametrize("rising", [True, False])
def test_leg_edges_never_gate_both_switches(dead, rising):
    half = 50e-6
    for r in np.concatenate([np.linspace(-1.2, 1.2, 97), [-1.0, 1.0, 1 - 1e-9, -1 + 1e-9, 1 - 0.03, -1 + 0.03]]):
        eq = np.zeros((64, 3))
        assert leg_edges(eq, 0.0, half, rising, r, 0, 1, dead)
        states = _apply_fifo(eq)
        assert all(not (hi and lo) for _, hi, lo in states), (r, states)
        t_last, hi, lo = states[-1]
        assert t_last <= half and hi + lo == 1  # complementary at the end, within the half
        # upper on time (pulses narrower than the dead time dropped)
        rc = min(1.0, max(-1.0, r))
        on = (rc + 1) * 0.5 * half
        on_time = 0.0
        for (t0, h0, _), (t1, _, _) in zip(states, states[1:] + [(half, 0, 0)]):
            on_time += h0 * (t1 - t0)
        if rising:
            expect = 0.0 if on <= dead else (half - dead if half - on <= dead else on - dead)
        else:
            lo_w = half - on  # the lower switch's pulse comes first in a falling half
            expect = half - dead if lo_w <= dead else (0.0 if on <= dead else on - dead)
        assert on_time == pytest.approx(expect, abs=1e-15), r


@pytest.mark.parametrize("sampling", ["regular_symmetric", "regular_asymmetric"])
def test_overmodulated_spwm_with_dead_time_runs(sampling):
    """m = 1.3 with 1 us dead time: the references saturate over part of each period,
    where the pulses become narrower than the dead time (a shoot-through before)."""
    c = Circuit("ovm").add(VoltageSource("V", "p", "0", value=400.0))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c"))
    for ph in "abc":
        c.add(Inductor(f"L{ph}", ph, "n", L=1e-3, R=0.5))
    r = simulate(c, t_end=0.04, dt=10e-6, controls=[SPWM3("inv", 10e3, 1.3, 50.0, sampling=sampling, dead_time=1e-6)],
                 probes=["I(La)"])
    masks = np.asarray(r.event_config, np.int64)
    bit = {n: i for i, n in enumerate(r.device_names)}
    for ph in "abc":
        hi, lo = bit[f"inv.{ph}.hi.T"], bit[f"inv.{ph}.lo.T"]
        assert not np.any(((masks >> hi) & 1) & ((masks >> lo) & 1))
    assert abs(r.energy["relative_residual"]) < 1e-9
