"""The loss-model protocol every device model satisfies.

Conventions (shared by :class:`~pwlsim.devices.ScalarDevice`,
:class:`~pwlsim.devices.TableDevice` and whatever the PLECS importer returns):

* SI units everywhere: current [A], voltage [V], energy [J], resistance [Ω].
  The junction temperature ``T_j`` is in [°C], as in datasheets and PLECS
  thermal descriptions.
* Currents and voltages are magnitudes. Negative inputs are clamped to 0
  before evaluation, so a loss energy is never negative.
* A NaN, infinite or non-numeric input raises :class:`~pwlsim.ParameterError`
  naming the model (or table) and the argument: a loss is never NaN.
* All methods are vectorised: ``i``, ``v`` and ``T_j`` broadcast against each
  other with numpy rules; a 0-d input gives a 0-d ``numpy.float64``.
* Switching events follow the PLECS convention: ``E_on`` of the transistor at
  the current after and the blocking voltage before the edge, ``E_off`` at the
  current before and the voltage after it, ``E_rr`` of the diode (reverse
  recovery, PLECS "diode turn-off loss") at the diode current just before it
  commutates and the reverse voltage it then blocks.

Conduction from integrals
-------------------------
For a *linear* on-state model ``v_on(i) = V_0 + R·i`` the conduction energy
over an interval follows exactly from the integrals of the device current,
``E_cond = V_0·∫i dt + R·∫i² dt``.  Every model exposes ``linear_on_state``
(bool) and the helpers ``E_cond_T(int_i, int_i2)`` / ``E_cond_D(int_i,
int_i2)``; these raise :class:`~pwlsim.DeviceDataError` when the on-state
model is not linear (then integrate ``v_T(i)·i`` over samples instead).
:class:`~pwlsim.devices.ScalarDevice` is always linear and also has the plain
attributes ``V_ce0, R_on, V_D0, R_D``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .._errors import ParameterError

__all__ = ["LossModel"]


def operating_point(owner: str, arg: str, x) -> np.ndarray:
    """``x`` as a float array, or :class:`~pwlsim.ParameterError` naming ``owner`` and
    ``arg`` where it is not numeric or holds a NaN or an infinity."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}: {arg} must be a real number or array, got {x!r}") from None
    ok = np.isfinite(a)
    if not ok.all():
        k = int(np.argmin(ok.ravel()))
        at = f" at index {tuple(int(j) for j in np.unravel_index(k, a.shape))}" if a.ndim else ""
        raise ParameterError(f"{owner}: {arg} must be finite, got {float(a.ravel()[k])}{at}")
    return a


@runtime_checkable
class LossModel(Protocol):
    """Protocol of a power-module loss model (one transistor + its diode)."""

    name: str

    def E_on(self, i, v, T_j=None) -> np.ndarray:
        """Transistor turn-on energy [J] for current ``i`` [A], voltage ``v`` [V]."""

    def E_off(self, i, v, T_j=None) -> np.ndarray:
        """Transistor turn-off energy [J] for current ``i`` [A], voltage ``v`` [V]."""

    def E_rr(self, i, v, T_j=None) -> np.ndarray:
        """Diode reverse-recovery energy [J] for current ``i`` [A], voltage ``v`` [V]."""

    def v_T(self, i, T_j=None) -> np.ndarray:
        """Transistor on-state voltage [V] at current ``i`` [A]."""

    def v_D(self, i, T_j=None) -> np.ndarray:
        """Diode forward voltage [V] at current ``i`` [A]."""

    @property
    def linear_on_state(self) -> bool:
        """True when ``v_T`` and ``v_D`` are affine in the current."""

    def E_cond_T(self, int_i, int_i2, T_j=None) -> np.ndarray:
        """Transistor conduction energy [J] from ∫i dt [A·s] and ∫i² dt [A²·s]."""

    def E_cond_D(self, int_i, int_i2, T_j=None) -> np.ndarray:
        """Diode conduction energy [J] from ∫i dt [A·s] and ∫i² dt [A²·s]."""
