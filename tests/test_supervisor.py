"""Tests of the power-sharing supervisor (section 2B)."""

import math

import numpy as np
import pytest
from numba import njit

from pwlsim import ParameterError
from pwlsim.control import (
    SUPERVISOR_STATE_SIZE,
    SupervisorParams,
    run_supervisor,
    supervisor_step,
)

P_RATED, P_MIN = 70e3, 5e3


def _params(tau_f=5.0, dP_max=10e3):
    return SupervisorParams(P_rated=P_RATED, P_min=P_MIN, tau_f=tau_f, dP_max=dP_max)


def _check_invariants(params, p_demand, p_fc, p_bat, dt):
    assert np.all(p_fc >= params.P_min)
    assert np.all(p_fc >= 0.0)
    assert np.all(p_fc <= params.P_rated)
    np.testing.assert_array_equal(p_bat, p_demand - p_fc)
    if math.isfinite(params.dP_max):
        assert np.all(np.abs(np.diff(p_fc)) <= params.dP_max * dt * (1 + 1e-12))


def test_params_validation_and_array_layout():
    p = _params()
    np.testing.assert_array_equal(p.to_array(), [70e3, 5e3, 5.0, 10e3])
    assert p.to_array().dtype == np.float64
    for kw, name in [
        (dict(P_min=80e3), "P_min"),
        (dict(P_min=-1.0), "P_min"),
        (dict(P_rated=0.0), "P_rated"),
        (dict(tau_f=-1.0), "tau_f"),
        (dict(dP_max=0.0), "dP_max"),
        (dict(tau_f=float("nan")), "tau_f"),
    ]:
        args = dict(P_rated=P_RATED, P_min=P_MIN, tau_f=5.0, dP_max=10e3)
        args.update(kw)
        with pytest.raises(ParameterError, match=name):
            SupervisorParams(**args)


def test_step_response_matches_closed_form():
    # filter at rest at 10 kW, demand steps to 40 kW; no ramp limit, clamps inactive.
    tau, dt, n = 4.0, 0.1, 200
    p = _params(tau_f=tau, dP_max=math.inf)
    state = p.initial_state(x_lp=10e3)
    p_fc, _ = run_supervisor(p, np.full(n, 40e3), dt, state=state)
    k = np.arange(1, n + 1)
    expected = 40e3 - 30e3 * np.exp(-k * dt / tau)
    np.testing.assert_allclose(p_fc, expected, rtol=1e-12)
    # the caller's state is not modified by run_supervisor
    np.testing.assert_array_equal(state, [10e3, 10e3])


def test_ramp_limit_sequence_by_hand():
    # no filter (tau_f = 0): the FC follows the demand at 10 kW/s from 5 kW to 40 kW,
    # then down at 10 kW/s to P_min when the demand turns to regeneration.
    p = _params(tau_f=0.0, dP_max=10e3)
    dt = 0.5
    demand = np.r_[np.full(10, 40e3), np.full(10, -20e3)]
    p_fc, p_bat = run_supervisor(p, demand, dt, state=p.initial_state(0.0))
    up = [10e3, 15e3, 20e3, 25e3, 30e3, 35e3, 40e3, 40e3, 40e3, 40e3]
    down = [35e3, 30e3, 25e3, 20e3, 15e3, 10e3, 5e3, 5e3, 5e3, 5e3]
    np.testing.assert_array_equal(p_fc, up + down)
    np.testing.assert_array_equal(p_bat[-1], -25e3)  # battery absorbs regen + FC minimum
    _check_invariants(p, demand, p_fc, p_bat, dt)


def test_clamps_above_rating_and_below_minimum():
    p = _params(tau_f=1.0, dP_max=math.inf)
    demand = np.r_[np.full(50, 150e3), np.full(50, -60e3), np.full(50, 1e3)]
    p_fc, p_bat = run_supervisor(p, demand, 1.0)
    _check_invariants(p, demand, p_fc, p_bat, 1.0)
    assert p_fc[49] == P_RATED
    assert p_fc[99] == P_MIN and p_fc[-1] == P_MIN
    assert p_bat[49] == 80e3 and p_bat[99] == -65e3


def test_spikes_are_left_to_the_battery():
    p = _params(tau_f=5.0, dP_max=10e3)
    dt = 0.01
    demand = np.full(1000, 20e3)
    demand[300:305] = 120e3  # 50 ms spike far above rating
    demand[600:603] = -90e3  # regen spike
    p_fc, p_bat = run_supervisor(p, demand, dt, state=p.initial_state(20e3))
    _check_invariants(p, demand, p_fc, p_bat, dt)
    # a 50 ms, 100 kW excursion moves the filter by < 100 kW * (1-exp(-0.05/5)) ~ 1 kW
    assert np.max(np.abs(p_fc - 20e3)) < 1.0e3
    assert np.all(p_bat[300:305] > 99e3)


def test_random_profile_with_regeneration_invariants():
    rng = np.random.default_rng(1234)
    dt = 1e-3
    n = 20000
    demand = np.cumsum(rng.normal(0.0, 2e3, n))  # random walk through +-100 kW
    demand += rng.choice([0.0, 1.5e5, -1.5e5], size=n, p=[0.99, 0.005, 0.005])
    for tau, ramp in [(0.0, 10e3), (3.0, 10e3), (0.5, 1e3), (2.0, math.inf)]:
        p = _params(tau_f=tau, dP_max=ramp)
        p_fc, p_bat = run_supervisor(p, demand, dt)
        _check_invariants(p, demand, p_fc, p_bat, dt)


def test_step_function_updates_state_in_place_and_matches_wrapper():
    p = _params(tau_f=2.0, dP_max=10e3)
    arr = p.to_array()
    state = p.initial_state(0.0)
    assert state.shape == (SUPERVISOR_STATE_SIZE,)
    demand = np.array([30e3, 30e3, -5e3, 80e3, 10e3])
    out = [supervisor_step(arr, state, d, 0.25) for d in demand]
    alpha = 1.0 - math.exp(-0.25 / 2.0)
    x = 0.0
    for d in demand:
        x += alpha * (d - x)
    assert state[0] == pytest.approx(x, rel=1e-14)
    assert state[1] == out[-1]
    p_fc, _ = run_supervisor(p, demand, 0.25, state=p.initial_state(0.0))
    np.testing.assert_array_equal(p_fc, out)


def test_step_is_callable_from_another_njit_kernel_and_as_python():
    @njit
    def kernel(params, state, demand, dt, out):
        for k in range(demand.size):
            out[k] = supervisor_step(params, state, demand[k], dt)

    p = _params(tau_f=1.0, dP_max=5e3)
    demand = np.linspace(-50e3, 120e3, 500)
    out = np.empty_like(demand)
    kernel(p.to_array(), p.initial_state(0.0), demand, 0.01, out)
    ref, _ = run_supervisor(p, demand, 0.01, state=p.initial_state(0.0))
    np.testing.assert_array_equal(out, ref)
    # the un-jitted Python function gives the same numbers (NUMBA_DISABLE_JIT path)
    st = p.initial_state(0.0)
    py_step = getattr(supervisor_step, "py_func", supervisor_step)  # plain under NUMBA_DISABLE_JIT
    py = np.array([py_step(p.to_array(), st, d, 0.01) for d in demand])
    np.testing.assert_allclose(py, ref, rtol=1e-13, atol=1e-9)


def test_per_sample_dt_and_input_validation():
    p = _params()
    demand = np.full(4, 30e3)
    a, _ = run_supervisor(p, demand, np.array([1.0, 1.0, 1.0, 1.0]))
    b, _ = run_supervisor(p, demand, 1.0)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ParameterError, match="dt"):
        run_supervisor(p, demand, 0.0)
    with pytest.raises(ParameterError, match="finite"):
        run_supervisor(p, [1.0, np.nan], 1.0)
    with pytest.raises(ParameterError, match="p_fc"):
        p.initial_state(0.0, p_fc=0.0)  # below P_min
    with pytest.raises(ParameterError, match="p_fc"):
        run_supervisor(p, demand, 1.0, state=np.array([0.0, 1e6]))


def test_supervisor_block_checks_its_params_and_signals_at_construction():
    # params=None gave AttributeError ('NoneType' object has no attribute 'to_array') at compile
    from pwlsim.control import SupervisorBlock

    for bad in (None, {"P_rated": 70e3}, _params().to_array()):
        with pytest.raises(ParameterError, match="SupervisorBlock: params must be a SupervisorParams, got "):
            SupervisorBlock(bad, "inv.P_e", "sup.P_fc_ref", 1e3)
    for kw in ({"demand_signal": 5}, {"out_signal": ""}, {"out_signal": None}):
        args = {"params": _params(), "demand_signal": "inv.P_e", "out_signal": "sup.P_fc_ref", "f_s": 1e3, **kw}
        with pytest.raises(ParameterError, match=f"SupervisorBlock: {next(iter(kw))} must be a bus signal name"):
            SupervisorBlock(**args)
    assert SupervisorBlock(_params(), "inv.P_e", "sup.P_fc_ref", 1e3).bus_reads() == ("inv.P_e",)
