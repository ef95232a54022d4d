"""Scalar (datasheet-nominal) device model: Table 1 of the paper."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Real

import numpy as np

from .._errors import ParameterError
from ._protocol import operating_point

__all__ = ["ScalarDevice"]


def _mag(x) -> np.ndarray:
    """Input as float array with negative entries clamped to 0 (already checked finite)."""
    return np.maximum(x, 0.0)


@dataclass(frozen=True)
class ScalarDevice:
    """A power module described by the paper's Table 1 scalars.

    Switching energies scale linearly with the commutated current and the
    blocking voltage (the usual datasheet scaling, ref. [8] of the paper):
    ``E_x(i, v) = E_x_nom · (i / I_nom) · (v / V_nom)``.  The on-state model is
    affine, ``v_T(i) = V_ce0 + R_on·i`` and ``v_D(i) = V_D0 + R_D·i``.  The
    junction temperature is accepted and ignored (the scalars are taken at one
    temperature).  Satisfies :class:`~pwlsim.devices.LossModel`.

    Parameters
    ----------
    name : str
        Part number.
    V_ces : float
        Collector-emitter (blocking) voltage rating [V].
    V_nom : float
        Voltage at which the nominal switching energies are given [V].
    I_nom : float
        Current at which the nominal switching energies are given [A].
    V_ce0 : float
        IGBT threshold (knee) voltage [V].
    V_D0 : float
        Diode threshold voltage [V].
    R_on : float
        IGBT on-state slope resistance [Ω].
    R_D : float
        Diode slope resistance [Ω].
    E_on_nom, E_off_nom, E_rec_nom : float
        IGBT turn-on, IGBT turn-off and diode reverse-recovery energy at
        ``(I_nom, V_nom)`` [J].

    Raises
    ------
    ParameterError
        A value is not a finite real number, a rating (``V_ces``, ``V_nom``,
        ``I_nom``) is not positive, another value is negative, or
        ``V_nom > V_ces``.  The message names the parameter and the device.
    """

    name: str
    V_ces: float
    V_nom: float
    I_nom: float
    V_ce0: float
    V_D0: float
    R_on: float
    R_D: float
    E_on_nom: float
    E_off_nom: float
    E_rec_nom: float

    _POSITIVE = ("V_ces", "V_nom", "I_nom")

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError(f"ScalarDevice: name must be a non-empty string, got {self.name!r}")
        for f in fields(self):
            if f.name == "name":
                continue
            val = getattr(self, f.name)
            if isinstance(val, bool) or not isinstance(val, Real) or not math.isfinite(val):
                raise ParameterError(
                    f"ScalarDevice {self.name!r}: parameter {f.name} must be a finite real number, got {val!r}"
                )
            if f.name in self._POSITIVE and val <= 0:
                raise ParameterError(f"ScalarDevice {self.name!r}: parameter {f.name} must be > 0, got {val!r}")
            if val < 0:
                raise ParameterError(f"ScalarDevice {self.name!r}: parameter {f.name} must be >= 0, got {val!r}")
            object.__setattr__(self, f.name, float(val))
        if self.V_nom > self.V_ces:
            raise ParameterError(
                f"ScalarDevice {self.name!r}: parameter V_nom ({self.V_nom} V) exceeds V_ces ({self.V_ces} V)"
            )

    # -- switching energies -------------------------------------------------
    def _op(self, arg, x):
        return operating_point(f"ScalarDevice {self.name!r}", arg, x)

    def _scaled(self, E_nom, i, v):
        return E_nom * (_mag(self._op("i", i)) / self.I_nom) * (_mag(self._op("v", v)) / self.V_nom)

    def E_on(self, i, v, T_j=None):
        """IGBT turn-on energy [J]: ``E_on_nom·(i/I_nom)·(v/V_nom)``; ``T_j`` ignored."""
        return self._scaled(self.E_on_nom, i, v)

    def E_off(self, i, v, T_j=None):
        """IGBT turn-off energy [J]: ``E_off_nom·(i/I_nom)·(v/V_nom)``; ``T_j`` ignored."""
        return self._scaled(self.E_off_nom, i, v)

    def E_rr(self, i, v, T_j=None):
        """Diode reverse-recovery energy [J]: ``E_rec_nom·(i/I_nom)·(v/V_nom)``; ``T_j`` ignored."""
        return self._scaled(self.E_rec_nom, i, v)

    # -- conduction ---------------------------------------------------------
    def v_T(self, i, T_j=None):
        """IGBT on-state voltage [V]: ``V_ce0 + R_on·i`` (``i`` clamped at 0)."""
        return self.V_ce0 + self.R_on * _mag(self._op("i", i))

    def v_D(self, i, T_j=None):
        """Diode forward voltage [V]: ``V_D0 + R_D·i`` (``i`` clamped at 0)."""
        return self.V_D0 + self.R_D * _mag(self._op("i", i))

    @property
    def linear_on_state(self) -> bool:
        """Always True: the on-state model is affine."""
        return True

    def E_cond_T(self, int_i, int_i2, T_j=None):
        """IGBT conduction energy [J] = ``V_ce0·∫i dt + R_on·∫i² dt`` (inputs [A·s], [A²·s])."""
        return self.V_ce0 * self._op("int_i", int_i) + self.R_on * self._op("int_i2", int_i2)

    def E_cond_D(self, int_i, int_i2, T_j=None):
        """Diode conduction energy [J] = ``V_D0·∫i dt + R_D·∫i² dt`` (inputs [A·s], [A²·s])."""
        return self.V_D0 * self._op("int_i", int_i) + self.R_D * self._op("int_i2", int_i2)
