"""Drive cycles: speed schedules v(t) and their loader.

A drive cycle is a strictly increasing time grid ``t`` [s] with the vehicle speed
``v`` [m/s] at each instant.  The EPA urban (UDDS) and highway (HWFET) schedules used
in section 4A of the paper ship as package data (see
``pwlsim/data/drive_cycles/PROVENANCE.md``); any other cycle can be read from a CSV
file with a header row.

CSV format
----------
One header row, then one row per sample, comma separated.  Blank lines and lines
starting with ``#`` are ignored (before and after the header).  Recognised columns
(case-insensitive; extra columns are ignored):

==================  ======================================
``time_s``          time [s], strictly increasing
``speed_m_per_s``   speed [m/s]
``speed_kmh``       speed [km/h], converted by 1/3.6
``speed_mph``       speed [mph], converted by 0.44704 (exact)
==================  ======================================

Exactly one speed column must be present.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._paths import _resources
from .._errors import DriveCycleError

__all__ = ["DriveCycle", "load_cycle", "BUILTIN_CYCLES"]

#: Built-in cycle aliases → package-data file name.
BUILTIN_CYCLES: dict[str, str] = {
    "udds": "udds.csv",
    "urban": "udds.csv",
    "hwfet": "hwfet.csv",
    "highway": "hwfet.csv",
}

_TIME_COLUMN = "time_s"
#: speed column name → factor converting it to [m/s]
_SPEED_COLUMNS: dict[str, float] = {
    "speed_m_per_s": 1.0,
    "speed_kmh": 1.0 / 3.6,
    "speed_mph": 0.44704,  # 1 mi = 1609.344 m exactly, 1 h = 3600 s
}


@dataclass(frozen=True, eq=False)
class DriveCycle:
    """A vehicle speed schedule.

    Parameters
    ----------
    name : str
        Name of the cycle (e.g. ``"udds"``, or the file stem of a user CSV).
    t : array_like
        Sample instants [s], 1-D, finite, strictly increasing, at least 2 samples.
    v : array_like
        Vehicle speed at each instant [m/s], same shape as `t`, finite, >= 0.

    Notes
    -----
    The arrays are copied to read-only ``float64`` arrays, so a cycle is immutable.

    Raises
    ------
    DriveCycleError
        If the arrays violate the conditions above (the message names the cycle and
        the offending sample index).
    """

    name: str
    t: np.ndarray
    v: np.ndarray

    def __post_init__(self) -> None:
        name = str(self.name)
        try:
            t = np.array(self.t, dtype=np.float64, copy=True)
            v = np.array(self.v, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as exc:
            raise DriveCycleError(f"drive cycle {name!r}: t and v must be numeric arrays ({exc})") from None
        if t.ndim != 1 or v.ndim != 1:
            raise DriveCycleError(f"drive cycle {name!r}: t and v must be 1-D arrays")
        if t.shape != v.shape:
            raise DriveCycleError(
                f"drive cycle {name!r}: t and v differ in length ({t.size} vs {v.size})"
            )
        if t.size < 2:
            raise DriveCycleError(f"drive cycle {name!r}: fewer than 2 samples ({t.size})")
        for label, arr in (("t", t), ("v", v)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DriveCycleError(f"drive cycle {name!r}: {label}[{bad[0]}] is not finite")
        bad = np.flatnonzero(np.diff(t) <= 0.0)
        if bad.size:
            k = bad[0] + 1
            raise DriveCycleError(
                f"drive cycle {name!r}: time not strictly increasing at sample {k} "
                f"(t={t[k]!r} after t={t[k - 1]!r})"
            )
        bad = np.flatnonzero(v < 0.0)
        if bad.size:
            raise DriveCycleError(
                f"drive cycle {name!r}: negative speed v[{bad[0]}]={v[bad[0]]!r} m/s"
            )
        t.flags.writeable = False
        v.flags.writeable = False
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "v", v)

    @property
    def duration(self) -> float:
        """Duration ``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def distance(self) -> float:
        """Distance driven, trapezoidal integral of v over t [m]."""
        return float(0.5 * np.sum((self.v[1:] + self.v[:-1]) * np.diff(self.t)))

    @property
    def v_max(self) -> float:
        """Maximum speed [m/s]."""
        return float(self.v.max())

    def __repr__(self) -> str:
        return (
            f"DriveCycle(name={self.name!r}, samples={self.t.size}, "
            f"duration={self.duration:g} s, distance={self.distance:.1f} m)"
        )


def load_cycle(name_or_path: str | os.PathLike) -> DriveCycle:
    """Load a built-in drive cycle or a user CSV file.

    Parameters
    ----------
    name_or_path : str or path-like
        ``"udds"``/``"urban"`` or ``"hwfet"``/``"highway"`` (case-insensitive) for the
        EPA schedules shipped as package data, otherwise the path of a CSV file in the
        format described in the module docstring.

    Returns
    -------
    DriveCycle
        Named ``"udds"``/``"hwfet"`` for built-ins, the file stem otherwise.

    Raises
    ------
    DriveCycleError
        Unknown name / missing file, empty file, missing or ambiguous columns,
        non-numeric or non-finite values, non-monotonic time, negative speed, fewer
        than 2 data rows.  The message names the file and, where it applies, the line.
    """
    if isinstance(name_or_path, str) and name_or_path.strip().lower() in BUILTIN_CYCLES:
        fname = BUILTIN_CYCLES[name_or_path.strip().lower()]
        text = (
            _resources().files("pwlsim")
            .joinpath("data", "drive_cycles", fname)
            .read_text(encoding="utf-8")
        )
        return _parse_csv(text, source=f"{fname} (package data)", name=Path(fname).stem)
    path = Path(os.fspath(name_or_path))
    if not path.is_file():
        raise DriveCycleError(
            f"{str(path)!r}: not a built-in cycle ({', '.join(sorted(BUILTIN_CYCLES))}) "
            "and no such file"
        )
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DriveCycleError(f"{path}: cannot read drive-cycle file ({exc})") from None
    return _parse_csv(text, source=str(path), name=path.stem)


def _parse_csv(text: str, *, source: str, name: str) -> DriveCycle:
    """Parse drive-cycle CSV text; errors name `source` and the 1-based line."""
    rows = [
        (lineno, row)
        for lineno, row in enumerate(csv.reader(io.StringIO(text)), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        raise DriveCycleError(f"{source}: empty drive-cycle file (no header, no data)")
    header_line, header = rows[0]
    cols = [c.strip().lower() for c in header]
    if _TIME_COLUMN not in cols:
        raise DriveCycleError(
            f"{source}, line {header_line}: missing time column {_TIME_COLUMN!r} "
            f"in header {header!r}"
        )
    speed_cols = [c for c in cols if c in _SPEED_COLUMNS]
    if not speed_cols:
        raise DriveCycleError(
            f"{source}, line {header_line}: missing speed column (one of "
            f"{', '.join(_SPEED_COLUMNS)}) in header {header!r}"
        )
    if len(speed_cols) > 1:
        raise DriveCycleError(
            f"{source}, line {header_line}: ambiguous speed columns {speed_cols!r}; give exactly one"
        )
    i_t = cols.index(_TIME_COLUMN)
    i_v = cols.index(speed_cols[0])
    scale = _SPEED_COLUMNS[speed_cols[0]]
    data = rows[1:]
    if len(data) < 2:
        raise DriveCycleError(f"{source}: fewer than 2 data rows ({len(data)})")
    t = np.empty(len(data))
    v = np.empty(len(data))
    for k, (lineno, row) in enumerate(data):
        if len(row) != len(cols):
            raise DriveCycleError(
                f"{source}, line {lineno}: {len(row)} fields, header has {len(cols)}"
            )
        for col, idx, out in ((_TIME_COLUMN, i_t, t), (speed_cols[0], i_v, v)):
            field = row[idx].strip()
            try:
                val = float(field)
            except ValueError:
                raise DriveCycleError(
                    f"{source}, line {lineno}: non-numeric value {field!r} in column {col!r}"
                ) from None
            if not np.isfinite(val):
                raise DriveCycleError(
                    f"{source}, line {lineno}: non-finite value {field!r} in column {col!r}"
                )
            out[k] = val
        if k > 0 and t[k] <= t[k - 1]:
            raise DriveCycleError(
                f"{source}, line {lineno}: time not strictly increasing "
                f"({t[k]!r} s after {t[k - 1]!r} s)"
            )
        if v[k] < 0.0:
            raise DriveCycleError(
                f"{source}, line {lineno}: negative speed {row[i_v].strip()!r} "
                f"in column {speed_cols[0]!r}"
            )
        v[k] *= scale
    return DriveCycle(name=name, t=t, v=v)
