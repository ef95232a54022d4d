"""Fuel-cell / battery power-sharing supervisor (section 2B of the paper).

The fuel-cell power reference is the motor electrical power demand passed through a
first-order low-pass filter (as suggested by the paper's ref. [3]), then

1. clamped to ``[P_min, P_rated]``: the stack must not fall below its minimum power
   (it would shut down), never goes negative (a fuel cell cannot absorb power) and
   never exceeds its rating;
2. rate limited to ``|dP_fc/dt| <= dP_max`` in both directions (fast load changes
   damage the stack).

The battery takes the rest, ``p_bat = p_demand - p_fc``: the high-frequency part of
the demand and all regenerative-braking power.

One scalar ``@njit`` function, :func:`supervisor_step`, implements the per-sample
update.  The simulator's numba kernel calls it at control rate and
:func:`run_supervisor` calls it in a loop over a drive cycle, so both use the same
code.

Discretisation
--------------
The filter ``tau_f dx/dt = u - x`` is discretised exactly for an input held
constant over the step: ``x_k = x_{k-1} + alpha (u_k - x_{k-1})`` with
``alpha = 1 - exp(-dt/tau_f)``.  The demand sample ``u_k`` passed to a call is taken as
the input over the step that *ends* at that call, and the call returns the filter
value at the end of the step (no pure one-sample delay).  For a step of height U at
the first call from ``x = 0`` the k-th call (k = 1, 2, ...) returns
``U (1 - exp(-k dt / tau_f))`` exactly, as long as neither clamp nor ramp limit binds.
``tau_f = 0`` means no filtering (``alpha = 1``).

State layout (``float64`` array of length :data:`SUPERVISOR_STATE_SIZE`)
-----------------------------------------------------------------------
======  =========  ======================================================
index   name       meaning
======  =========  ======================================================
0       ``x_lp``   low-pass filter output [W] (unclamped, may be negative)
1       ``p_fc``   last fuel-cell power reference issued [W]
======  =========  ======================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .._errors import ParameterError

__all__ = [
    "SupervisorParams",
    "supervisor_step",
    "run_supervisor",
    "SUPERVISOR_STATE_SIZE",
    "SUP_P_RATED",
    "SUP_P_MIN",
    "SUP_TAU_F",
    "SUP_DP_MAX",
    "SUP_X_LP",
    "SUP_P_FC",
]

# Layout of SupervisorParams.to_array()
SUP_P_RATED = 0
SUP_P_MIN = 1
SUP_TAU_F = 2
SUP_DP_MAX = 3
# Layout of the state array
SUP_X_LP = 0
SUP_P_FC = 1
SUPERVISOR_STATE_SIZE = 2


@dataclass(frozen=True)
class SupervisorParams:
    """Parameters of the power-sharing supervisor.

    The paper states the three requirements (minimum power, unidirectional flow, slow
    rate of change) but gives no values for `P_min`, `tau_f` and `dP_max`; the values
    are chosen in a scenario.  Reasonable values for the 70 kW PEM stack:

    * ``P_min`` ≈ 5-10 % of the rating (3.5-7 kW): a PEM stack's balance of plant
      (air compressor, pumps) draws a few kW, and below roughly that net power the
      system idles or shuts down; cell voltages near open circuit also accelerate
      catalyst degradation.
    * ``tau_f`` of a few seconds (e.g. 5 s): slow enough that the battery covers the
      acceleration transients of a 1 Hz drive cycle, fast enough that the stack still
      follows the cruise power, so the battery state of charge stays bounded.
    * ``dP_max`` ≈ 10 kW/s: PEM systems are usually limited to roughly 10-20 %/s of
      rating by compressor dynamics and oxygen-starvation risk.

    Parameters
    ----------
    P_rated : float
        Fuel-cell rated (maximum) power [W], > 0.
    P_min : float
        Minimum fuel-cell power [W], 0 <= P_min <= P_rated.
    tau_f : float
        Low-pass filter time constant [s], >= 0 (0 disables the filter).
    dP_max : float
        Ramp limit [W/s], > 0, applied in both directions; ``inf`` disables it.

    Raises
    ------
    ParameterError
        If a parameter is out of range (the message names it).
    """

    P_rated: float
    P_min: float
    tau_f: float
    dP_max: float

    def __post_init__(self) -> None:
        for name in ("P_rated", "P_min", "tau_f", "dP_max"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)):
                raise ParameterError(f"SupervisorParams.{name}: expected a number, got {val!r}")
            if math.isnan(val):
                raise ParameterError(f"SupervisorParams.{name}: is NaN")
            object.__setattr__(self, name, float(val))
        if not (math.isfinite(self.P_rated) and self.P_rated > 0.0):
            raise ParameterError(f"SupervisorParams.P_rated: must be finite and > 0, got {self.P_rated!r}")
        if not (math.isfinite(self.P_min) and 0.0 <= self.P_min <= self.P_rated):
            raise ParameterError(
                f"SupervisorParams.P_min: must satisfy 0 <= P_min <= P_rated={self.P_rated!r}, "
                f"got {self.P_min!r}"
            )
        if not (math.isfinite(self.tau_f) and self.tau_f >= 0.0):
            raise ParameterError(f"SupervisorParams.tau_f: must be finite and >= 0, got {self.tau_f!r}")
        if not self.dP_max > 0.0:
            raise ParameterError(f"SupervisorParams.dP_max: must be > 0 (inf allowed), got {self.dP_max!r}")

    def to_array(self) -> np.ndarray:
        """Flat ``float64`` array ``[P_rated, P_min, tau_f, dP_max]`` for the kernels."""
        out = np.empty(4, dtype=np.float64)
        out[SUP_P_RATED] = self.P_rated
        out[SUP_P_MIN] = self.P_min
        out[SUP_TAU_F] = self.tau_f
        out[SUP_DP_MAX] = self.dP_max
        return out

    def initial_state(self, x_lp: float = 0.0, p_fc: float | None = None) -> np.ndarray:
        """A state array (layout in the module docstring).

        Parameters
        ----------
        x_lp : float
            Initial filter output [W] (e.g. the initial demand, for a filter at rest).
        p_fc : float, optional
            Initial fuel-cell reference [W] in ``[P_min, P_rated]``; default
            ``clip(x_lp, P_min, P_rated)`` — the stack is running at t = 0 (no start-up
            sequence is modelled).

        Raises
        ------
        ParameterError
            If `x_lp` is not finite or `p_fc` is outside ``[P_min, P_rated]``.
        """
        x_lp = float(x_lp)
        if not math.isfinite(x_lp):
            raise ParameterError(f"initial_state: x_lp must be finite, got {x_lp!r}")
        if p_fc is None:
            p_fc = min(max(x_lp, self.P_min), self.P_rated)
        p_fc = float(p_fc)
        if not (self.P_min <= p_fc <= self.P_rated):
            raise ParameterError(
                f"initial_state: p_fc must lie in [P_min, P_rated]=[{self.P_min}, {self.P_rated}], got {p_fc!r}"
            )
        state = np.empty(SUPERVISOR_STATE_SIZE, dtype=np.float64)
        state[SUP_X_LP] = x_lp
        state[SUP_P_FC] = p_fc
        return state


@njit(cache=True, _nrt=False)
def supervisor_step(params, state, p_demand, dt):
    """Advance the supervisor by one sample; return the fuel-cell power reference.

    Parameters
    ----------
    params : numpy.ndarray
        ``SupervisorParams.to_array()``.
    state : numpy.ndarray
        State array (module docstring), updated in place.
    p_demand : float
        Motor electrical power demand over the step [W] (negative when regenerating).
    dt : float
        Step length [s], > 0.

    Returns
    -------
    float
        Fuel-cell power reference p_fc [W], in ``[P_min, P_rated]`` whenever the state's
        previous reference is; the battery share is ``p_demand - p_fc``.
    """
    P_rated = params[SUP_P_RATED]
    P_min = params[SUP_P_MIN]
    tau_f = params[SUP_TAU_F]
    dP_max = params[SUP_DP_MAX]
    # exact ZOH discretisation of tau_f dx/dt = u - x
    if tau_f > 0.0:
        alpha = 1.0 - math.exp(-dt / tau_f)
    else:
        alpha = 1.0
    x = state[SUP_X_LP] + alpha * (p_demand - state[SUP_X_LP])
    state[SUP_X_LP] = x
    # (i) minimum power, (ii) unidirectional (P_min >= 0), rating
    target = min(max(x, P_min), P_rated)
    # (iii) ramp limit, both directions
    p_prev = state[SUP_P_FC]
    step = dP_max * dt
    p_fc = min(max(target, p_prev - step), p_prev + step)
    state[SUP_P_FC] = p_fc
    return p_fc


@njit(cache=True)
def _run_supervisor_kernel(params, state, p_demand, dt, p_fc):
    for k in range(p_demand.shape[0]):
        p_fc[k] = supervisor_step(params, state, p_demand[k], dt[k])


def run_supervisor(params: SupervisorParams, p_demand, dt, state=None):
    """Run the supervisor over a demand profile (e.g. a drive cycle).

    Parameters
    ----------
    params : SupervisorParams
    p_demand : array_like
        Motor electrical power demand [W], 1-D, finite; sample k is the demand over the
        step ending at sample k (module docstring).
    dt : float or array_like
        Step length [s], > 0: a scalar, or one value per sample.
    state : numpy.ndarray, optional
        Initial state (``params.initial_state(...)``); default
        ``params.initial_state(x_lp=p_demand[0])``, i.e. filter at rest at the first
        demand.  It is copied, not modified.

    Returns
    -------
    p_fc, p_bat : numpy.ndarray
        Fuel-cell and battery power [W]; ``p_bat = p_demand - p_fc`` exactly.

    Raises
    ------
    ParameterError
        On non-finite demand, non-positive `dt`, mismatched lengths or a bad state.
    """
    if not isinstance(params, SupervisorParams):
        raise ParameterError(f"run_supervisor: params must be SupervisorParams, got {type(params).__name__}")
    p_demand = np.ascontiguousarray(p_demand, dtype=np.float64)
    if p_demand.ndim != 1:
        raise ParameterError("run_supervisor: p_demand must be 1-D")
    if not np.all(np.isfinite(p_demand)):
        raise ParameterError("run_supervisor: p_demand must be finite")
    dt_arr = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64), p_demand.shape))
    if not (np.all(np.isfinite(dt_arr)) and np.all(dt_arr > 0.0)):
        raise ParameterError("run_supervisor: dt must be finite and > 0")
    if state is None:
        state = params.initial_state(x_lp=p_demand[0] if p_demand.size else 0.0)
    else:
        state = np.array(state, dtype=np.float64, copy=True)
        if state.shape != (SUPERVISOR_STATE_SIZE,) or not np.all(np.isfinite(state)):
            raise ParameterError(
                f"run_supervisor: state must be a finite array of length {SUPERVISOR_STATE_SIZE}"
            )
        if not (params.P_min <= state[SUP_P_FC] <= params.P_rated):
            raise ParameterError("run_supervisor: state p_fc outside [P_min, P_rated]")
    p_fc = np.empty_like(p_demand)
    _run_supervisor_kernel(params.to_array(), state, p_demand, dt_arr, p_fc)
    return p_fc, p_demand - p_fc
