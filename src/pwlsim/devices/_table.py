"""Tabulated device model: energies over current × voltage (× temperature).

Interpolation and extrapolation rule (one rule for every table)
---------------------------------------------------------------
Inside the grid the tables are interpolated multilinearly (bilinear for
current × voltage, trilinear with a temperature axis).  Outside it:

* **current** — linear extrapolation from the two nearest grid points (the
  last two above the grid, the first two below it).  A single-point current
  axis ``i_0 > 0`` scales proportionally, ``f(i) = f(i_0)·i/i_0``; a single
  point at ``i_0 = 0`` is a constant.
* **voltage** (energy tables only) — proportional scaling from the nearest
  edge of the voltage grid, ``E(i, v) = E(i, v_edge)·v/v_edge``: the datasheet
  rule that a switching energy is linear in the blocking voltage through the
  origin.  A single-point voltage axis ``v_0 > 0`` scales the same way; a
  single point at ``v_0 = 0`` is a constant.
* **temperature** — clamped to the range of the temperature axis (no
  extrapolation).
* the result is clamped at 0 (an energy or an on-state voltage is never
  negative), and negative current / voltage inputs are clamped to 0 first.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .._errors import DeviceDataError, ParameterError
from ._protocol import operating_point

__all__ = ["EnergyTable", "OnStateTable", "TableDevice"]


def _axis(values, table: str, what: str) -> np.ndarray:
    try:
        a = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DeviceDataError(f"table {table}: {what} axis is not numeric ({exc})") from None
    if a.ndim != 1 or a.size == 0:
        raise DeviceDataError(f"table {table}: {what} axis must be a non-empty 1-D sequence, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DeviceDataError(f"table {table}: {what} axis has non-finite values")
    if a.size > 1 and not np.all(np.diff(a) > 0):
        raise DeviceDataError(f"table {table}: {what} axis is not strictly increasing: {a.tolist()}")
    a.setflags(write=False)
    return a


def _values(values, shape, table: str, what: str) -> np.ndarray:
    try:
        a = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DeviceDataError(f"table {table}: {what} values are not numeric ({exc})") from None
    if a.shape != shape:
        raise DeviceDataError(f"table {table}: {what} values have shape {a.shape}, the axes need {shape}")
    if not np.all(np.isfinite(a)):
        raise DeviceDataError(f"table {table}: {what} values are not all finite")
    if np.any(a < 0):
        raise DeviceDataError(f"table {table}: {what} values must be >= 0")
    a.setflags(write=False)
    return a


def _weights(x: np.ndarray, grid: np.ndarray, mode: str):
    """Lower index, weight of the upper neighbour and multiplicative factor.

    mode: "linear" (extrapolate linearly), "proportional" (edge value × x/edge
    outside the grid) or "clamp" (edge value outside the grid).
    """
    n = grid.size
    if n == 1:
        k = np.zeros(x.shape, dtype=np.intp)
        w = np.zeros(x.shape)
        if mode != "clamp" and grid[0] > 0:
            factor = x / grid[0]
        else:
            factor = np.ones(x.shape)
        return k, w, factor
    k = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, n - 2)
    w = (x - grid[k]) / (grid[k + 1] - grid[k])
    factor = np.ones(x.shape)
    if mode == "clamp":
        w = np.clip(w, 0.0, 1.0)
    elif mode == "proportional":
        lo, hi = x < grid[0], x > grid[-1]
        w = np.clip(w, 0.0, 1.0)
        if grid[0] > 0:
            factor = np.where(lo, x / grid[0], factor)
        factor = np.where(hi, x / grid[-1], factor)
    return k, w, factor


def _interp(values: np.ndarray, axes_spec) -> np.ndarray:
    """Multilinear interpolation; axes_spec = [(x, grid, mode), ...] already broadcast."""
    parts = [_weights(x, g, mode) for x, g, mode in axes_spec]
    shape = axes_spec[0][0].shape
    out = np.zeros(shape)
    for corner in itertools.product((0, 1), repeat=len(parts)):
        wt = np.ones(shape)
        idx = []
        for c, (k, w, _f), (_x, g, _m) in zip(corner, parts, axes_spec):
            if g.size == 1:
                if c == 1:
                    wt = None
                    break
                idx.append(k)
            else:
                wt = wt * (w if c else 1.0 - w)
                idx.append(k + c)
        if wt is None:
            continue
        out += wt * values[tuple(idx)]
    for _k, _w, f in parts:
        out *= f
    return np.maximum(out, 0.0)


@dataclass(frozen=True, eq=False)
class EnergyTable:
    """Switching energy [J] tabulated over current [A] × voltage [V] (× T_j [°C]).

    Parameters
    ----------
    i : array_like, shape (n_i,)
        Commutated current axis [A], strictly increasing, ≥ 0.
    v : array_like, shape (n_v,)
        Blocking voltage axis [V], strictly increasing, ≥ 0.
    E : array_like, shape (n_i, n_v) or (n_i, n_v, n_T)
        Energy per event [J], ≥ 0.
    T : array_like, shape (n_T,), optional
        Junction temperature axis [°C]; required iff ``E`` is 3-D.
    name : str
        Table name used in error messages (e.g. ``"FS400R07 E_on"``).

    Raises
    ------
    DeviceDataError
        Non-monotonic or non-finite axis, negative current/voltage axis,
        shape mismatch, negative or non-finite energy; names the table.

    Notes
    -----
    Evaluation follows the module's documented extrapolation rule.
    """

    i: np.ndarray
    v: np.ndarray
    E: np.ndarray
    T: np.ndarray | None = None
    name: str = "energy table"

    def __post_init__(self):
        i = _axis(self.i, self.name, "current")
        v = _axis(self.v, self.name, "voltage")
        if i[0] < 0:
            raise DeviceDataError(f"table {self.name}: current axis must be >= 0 (magnitudes)")
        if v[0] < 0:
            raise DeviceDataError(f"table {self.name}: voltage axis must be >= 0 (magnitudes)")
        T = None if self.T is None else _axis(self.T, self.name, "temperature")
        shape = (i.size, v.size) if T is None else (i.size, v.size, T.size)
        E = _values(self.E, shape, self.name, "energy")
        object.__setattr__(self, "i", i)
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "E", E)

    def __call__(self, i, v, T_j=None) -> np.ndarray:
        """Energy [J] at current ``i`` [A], voltage ``v`` [V], temperature ``T_j`` [°C]."""
        own = f"table {self.name}"
        i = np.maximum(operating_point(own, "i", i), 0.0)
        v = np.maximum(operating_point(own, "v", v), 0.0)
        if self.T is None:
            ib, vb = np.broadcast_arrays(i, v)
            return _interp(self.E, [(ib, self.i, "linear"), (vb, self.v, "proportional")])
        if T_j is None:
            raise ParameterError(f"table {self.name}: T_j is required (the table has a temperature axis)")
        ib, vb, tb = np.broadcast_arrays(i, v, operating_point(own, "T_j", T_j))
        return _interp(self.E, [(ib, self.i, "linear"), (vb, self.v, "proportional"), (tb, self.T, "clamp")])


@dataclass(frozen=True, eq=False)
class OnStateTable:
    """On-state voltage [V] tabulated over current [A] (× T_j [°C]).

    Parameters
    ----------
    i : array_like, shape (n_i,)
        Current axis [A], strictly increasing, ≥ 0.
    v_on : array_like, shape (n_i,) or (n_i, n_T)
        On-state voltage [V], ≥ 0.
    T : array_like, shape (n_T,), optional
        Junction temperature axis [°C]; required iff ``v_on`` is 2-D.
    name : str
        Table name used in error messages.
    """

    i: np.ndarray
    v_on: np.ndarray
    T: np.ndarray | None = None
    name: str = "on-state table"

    def __post_init__(self):
        i = _axis(self.i, self.name, "current")
        if i[0] < 0:
            raise DeviceDataError(f"table {self.name}: current axis must be >= 0 (magnitudes)")
        T = None if self.T is None else _axis(self.T, self.name, "temperature")
        shape = (i.size,) if T is None else (i.size, T.size)
        v_on = _values(self.v_on, shape, self.name, "on-state voltage")
        object.__setattr__(self, "i", i)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "v_on", v_on)

    def __call__(self, i, T_j=None) -> np.ndarray:
        """On-state voltage [V] at current ``i`` [A] and temperature ``T_j`` [°C]."""
        own = f"table {self.name}"
        ib = np.maximum(operating_point(own, "i", i), 0.0)
        if self.T is None:
            return _interp(self.v_on, [(ib, self.i, "linear")])
        if T_j is None:
            raise ParameterError(f"table {self.name}: T_j is required (the table has a temperature axis)")
        ib, tb = np.broadcast_arrays(ib, operating_point(own, "T_j", T_j))
        return _interp(self.v_on, [(ib, self.i, "linear"), (tb, self.T, "clamp")])

    def affine(self, rtol: float = 1e-9, T_j=None):
        """``(V_0, R)`` [V], [Ω] if the table is affine in current, else None.

        A table with a temperature axis is taken at ``T_j`` [°C] (the table's own
        interpolation, clamped to its axis); without ``T_j`` it must not depend on
        temperature.
        """
        vals = self.v_on
        if self.T is not None and T_j is None and not np.allclose(vals, vals[:, :1], rtol=rtol, atol=0.0):
            return None
        if self.T is None:
            col = vals
        elif T_j is None:
            col = vals[:, 0]
        else:
            col = np.asarray(self(self.i, float(T_j)), float)
        if self.i.size == 1:
            return None
        R = (col[1] - col[0]) / (self.i[1] - self.i[0])
        V0 = col[0] - R * self.i[0]
        pred = V0 + R * self.i
        if not np.allclose(pred, col, rtol=rtol, atol=rtol * max(float(np.max(col)), 1e-30)):
            return None
        return float(V0), float(R)


@dataclass(frozen=True, eq=False)
class TableDevice:
    """A power module described by loss tables (datasheet curves or PLECS XML).

    Satisfies :class:`~pwlsim.devices.LossModel`; see the module docstring for
    the interpolation/extrapolation rule.

    Parameters
    ----------
    name : str
        Part number.
    E_on, E_off, E_rr : EnergyTable
        IGBT turn-on, IGBT turn-off and diode reverse-recovery energies [J].
    v_T, v_D : OnStateTable
        IGBT and diode on-state voltage [V].
    T_j_default : float, optional
        Junction temperature [°C] used when a method is called with
        ``T_j=None``; if None, calling a temperature-dependent table without
        ``T_j`` raises :class:`~pwlsim.ParameterError`.
    """

    name: str
    E_on_table: EnergyTable
    E_off_table: EnergyTable
    E_rr_table: EnergyTable
    v_T_table: OnStateTable
    v_D_table: OnStateTable
    T_j_default: float | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError(f"TableDevice: name must be a non-empty string, got {self.name!r}")
        for attr, cls in (("E_on_table", EnergyTable), ("E_off_table", EnergyTable), ("E_rr_table", EnergyTable),
                          ("v_T_table", OnStateTable), ("v_D_table", OnStateTable)):
            if not isinstance(getattr(self, attr), cls):
                raise DeviceDataError(f"TableDevice {self.name!r}: {attr} must be a {cls.__name__}")
        if self.T_j_default is not None:
            t = self.T_j_default
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t):
                raise ParameterError(f"TableDevice {self.name!r}: T_j_default must be a finite number, got {t!r}")
            object.__setattr__(self, "T_j_default", float(t))

    def _T(self, T_j):
        return self.T_j_default if T_j is None else T_j

    def E_on(self, i, v, T_j=None):
        """IGBT turn-on energy [J] at current ``i`` [A], voltage ``v`` [V], ``T_j`` [°C]."""
        return self.E_on_table(i, v, self._T(T_j))

    def E_off(self, i, v, T_j=None):
        """IGBT turn-off energy [J] at current ``i`` [A], voltage ``v`` [V], ``T_j`` [°C]."""
        return self.E_off_table(i, v, self._T(T_j))

    def E_rr(self, i, v, T_j=None):
        """Diode reverse-recovery energy [J] at current ``i`` [A], voltage ``v`` [V], ``T_j`` [°C]."""
        return self.E_rr_table(i, v, self._T(T_j))

    def v_T(self, i, T_j=None):
        """IGBT on-state voltage [V] at current ``i`` [A], ``T_j`` [°C]."""
        return self.v_T_table(i, self._T(T_j))

    def v_D(self, i, T_j=None):
        """Diode forward voltage [V] at current ``i`` [A], ``T_j`` [°C]."""
        return self.v_D_table(i, self._T(T_j))

    @property
    def linear_on_state(self) -> bool:
        """True iff both on-state tables are affine in current at ``T_j_default``."""
        T = self.T_j_default
        return self.v_T_table.affine(T_j=T) is not None and self.v_D_table.affine(T_j=T) is not None

    def _cond(self, table: OnStateTable, int_i, int_i2, which: str, T_j):
        T = self._T(T_j) if table.T is not None else None
        coeff = table.affine(T_j=T)
        if coeff is None and table.T is not None and T is None and not np.allclose(table.v_on, table.v_on[:, :1], rtol=1e-9, atol=0.0):
            raise ParameterError(f"TableDevice {self.name!r}: table {table.name} ({which} on-state) depends on "
                                 "temperature: give T_j, or the device's T_j_default")
        if coeff is None:
            at = f" at T_j = {T:g} °C" if T is not None else ""
            raise DeviceDataError(
                f"TableDevice {self.name!r}: table {table.name} ({which} on-state) is not affine in current{at}; "
                "conduction energy cannot be computed from ∫i dt and ∫i² dt — integrate v(i)·i over samples"
            )
        V0, R = coeff
        own = f"TableDevice {self.name!r}"
        return V0 * operating_point(own, "int_i", int_i) + R * operating_point(own, "int_i2", int_i2)

    def E_cond_T(self, int_i, int_i2, T_j=None):
        """IGBT conduction energy [J] = V_0·∫i dt + R·∫i² dt at ``T_j`` [°C] (default
        ``T_j_default``); only for a table affine in current at that temperature."""
        return self._cond(self.v_T_table, int_i, int_i2, "IGBT", T_j)

    def E_cond_D(self, int_i, int_i2, T_j=None):
        """Diode conduction energy [J] = V_0·∫i dt + R·∫i² dt at ``T_j`` [°C] (default
        ``T_j_default``); only for a table affine in current at that temperature."""
        return self._cond(self.v_D_table, int_i, int_i2, "diode", T_j)
