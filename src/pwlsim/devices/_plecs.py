"""Import of PLECS thermal descriptions (``*.xml``) as :class:`TableDevice`.

Format (the PLECS "thermal description" of a single device, schema
``http://www.plexim.com/xml/semiconductors/`` version 1.1, as written by the
PLECS thermal editor and exported by vendor and open-source device
libraries)::

    <SemiconductorLibrary xmlns="http://www.plexim.com/xml/semiconductors/" version="1.1">
      <Package class="IGBT" vendor="..." partnumber="...">
        <Variables/>
        <SemiconductorData type="IGBT">
          <TurnOnLoss>                                   (TurnOffLoss alike)
            <ComputationMethod>Table only</ComputationMethod>
            <CurrentAxis>0 200 400</CurrentAxis>          [A]
            <VoltageAxis>0 300</VoltageAxis>              [V]
            <TemperatureAxis>25 150</TemperatureAxis>     [°C]
            <Energy scale="0.001">                        energy = value × scale [J]
              <Temperature>                               one per TemperatureAxis entry
                <Voltage>0 1.1 2.2</Voltage>              one per VoltageAxis entry,
                <Voltage>...</Voltage>                    one value per CurrentAxis entry
              </Temperature>
            </Energy>
          </TurnOnLoss>
          <ConductionLoss>
            <ComputationMethod>Table only</ComputationMethod>
            <CurrentAxis>0 100 400</CurrentAxis>
            <TemperatureAxis>25 150</TemperatureAxis>
            <VoltageDrop scale="1">                       on-state voltage = value × scale [V]
              <Temperature>0 1.0 1.6</Temperature>        one value per CurrentAxis entry
            </VoltageDrop>
          </ConductionLoss>
        </SemiconductorData>
        <ThermalModel>...</ThermalModel>                  (ignored here)
      </Package>
    </SemiconductorLibrary>

A bare ``<Package>`` root is accepted too.  The scale factor is the ``scale``
attribute (what PLECS writes); a ``<Scale>`` child element holding the
factor is accepted as an alternative (not both).

Mapping onto the loss-model protocol (PLECS sign conventions):

* ``class="IGBT"`` (or ``"MOSFET"``): E_on ← TurnOnLoss, E_off ← TurnOffLoss,
  v_T ← ConductionLoss, all in the v ≥ 0, i ≥ 0 quadrant.  The diode data
  then come from a separate ``class="Diode"`` description (``diode=``).
* ``class="Diode"``: E_rr ← TurnOffLoss (the diode turn-off loss *is* the
  reverse recovery), v_D ← ConductionLoss.  PLECS specifies diode switching
  losses at negative (reverse) voltage: if the voltage axis has negative
  entries, the v ≤ 0 part is used and folded to magnitudes; a file with a
  non-negative voltage axis is read as magnitudes directly.  The diode
  TurnOnLoss (normally zero) is not used.
* ``class="IGBT with Diode"`` (or ``"MOSFET with Diode"``): the transistor as
  above from the i ≥ 0 half; the anti-parallel diode from the i ≤ 0 half:
  E_rr ← TurnOffLoss at v ≥ 0, i ≤ 0 and v_D ← ConductionLoss at i ≤ 0,
  folded to magnitudes.

Only ``ComputationMethod`` "Table only" (or "Lookup table") is read: a
formula is evaluated by PLECS at run time and dropping it silently would
change the vendor's numbers, so it raises :class:`~pwlsim.DeviceDataError`.
A table with a single temperature becomes a temperature-independent table.
Every malformed input raises :class:`~pwlsim.DeviceDataError` naming the
element at fault.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .._errors import DeviceDataError
from ._table import EnergyTable, OnStateTable, TableDevice

__all__ = ["load_plecs_xml"]

_TABLE_METHODS = {"table only", "lookup table", "table"}
_TRANSISTORS = {"igbt", "mosfet"}
_WITH_DIODE = {"igbt with diode", "mosfet with diode"}


def _strip_ns(root: ET.Element) -> ET.Element:
    for el in root.iter():
        if isinstance(el.tag, str) and "}" in el.tag:
            el.tag = el.tag.split("}", 1)[1]
    return root


def _parse(source) -> tuple[ET.Element, str]:
    """Root element (namespaces stripped) and a label for messages."""
    if isinstance(source, bytes):
        text, label = source.decode("utf-8", errors="replace"), "<XML bytes>"
    elif isinstance(source, str) and source.lstrip().startswith("<"):
        text, label = source, "<XML string>"
    elif isinstance(source, (str, os.PathLike)):
        path = Path(source)
        label = str(path)
        try:
            text = path.read_bytes().decode("utf-8", errors="replace")
        except OSError as exc:
            raise DeviceDataError(f"PLECS XML {label}: cannot read file ({exc.strerror})") from None
    else:
        raise DeviceDataError(f"PLECS XML: source must be a path, an XML string or bytes, got {type(source).__name__}")
    # ElementTree refuses str input carrying an encoding declaration only for
    # some encodings; parse bytes to stay uniform.
    try:
        root = ET.fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise DeviceDataError(f"PLECS XML {label}: not a well-formed XML document ({exc})") from None
    return _strip_ns(root), label


def _one(parent: ET.Element, tag: str, where: str) -> ET.Element:
    found = parent.findall(tag)
    if not found:
        raise DeviceDataError(f"PLECS XML {where}: element <{tag}> is missing")
    if len(found) > 1:
        raise DeviceDataError(f"PLECS XML {where}: element <{tag}> appears {len(found)} times, expected once")
    return found[0]


def _numbers(text: str | None, where: str) -> np.ndarray:
    tokens = (text or "").replace(",", " ").split()
    if not tokens:
        raise DeviceDataError(f"PLECS XML {where}: no values")
    try:
        vals = np.array([float(t) for t in tokens])
    except ValueError:
        raise DeviceDataError(f"PLECS XML {where}: non-numeric value in {' '.join(tokens)[:80]!r}") from None
    if not np.all(np.isfinite(vals)):
        raise DeviceDataError(f"PLECS XML {where}: non-finite value")
    return vals


def _axis(parent: ET.Element, tag: str, where: str) -> np.ndarray:
    vals = _numbers(_one(parent, tag, where).text, f"{where}/{tag}")
    if vals.size > 1 and not np.all(np.diff(vals) > 0):
        raise DeviceDataError(f"PLECS XML {where}/{tag}: axis is not strictly increasing: {vals.tolist()}")
    return vals


def _scale(el: ET.Element, where: str) -> float:
    attr = el.get("scale")
    child = el.findall("Scale")
    if attr is not None and child:
        raise DeviceDataError(f"PLECS XML {where}: both a scale attribute and a <Scale> element")
    if len(child) > 1:
        raise DeviceDataError(f"PLECS XML {where}/Scale: appears {len(child)} times, expected once")
    if child:
        vals = _numbers(child[0].text, f"{where}/Scale")
        if vals.size != 1:
            raise DeviceDataError(f"PLECS XML {where}/Scale: expected one number")
        s = float(vals[0])
    elif attr is not None:
        try:
            s = float(attr)
        except ValueError:
            raise DeviceDataError(f"PLECS XML {where}: scale={attr!r} is not a number") from None
    else:
        s = 1.0
    if not np.isfinite(s) or s <= 0:
        raise DeviceDataError(f"PLECS XML {where}: scale must be a positive finite number, got {s}")
    return s


def _method(el: ET.Element, where: str) -> None:
    m = el.findall("ComputationMethod")
    if not m:
        return
    method = (m[0].text or "").strip().lower()
    if method not in _TABLE_METHODS:
        raise DeviceDataError(
            f"PLECS XML {where}/ComputationMethod: {m[0].text!r} is not supported; only 'Table only' tables are "
            "read (formulas are evaluated by PLECS at run time)"
        )


def _children(el: ET.Element, tag: str, where: str, allowed=("Scale",)) -> list[ET.Element]:
    out = []
    for ch in el:
        if ch.tag == tag:
            out.append(ch)
        elif ch.tag not in allowed:
            raise DeviceDataError(f"PLECS XML {where}: unexpected element <{ch.tag}>, expected <{tag}>")
    return out


def _energy_grid(el: ET.Element, where: str):
    """Signed axes (i, v, T) and energy array E[i, v, T] [J] of a switching-loss element."""
    _method(el, where)
    i = _axis(el, "CurrentAxis", where)
    v = _axis(el, "VoltageAxis", where)
    T = _axis(el, "TemperatureAxis", where)
    energy = _one(el, "Energy", where)
    ew = f"{where}/Energy"
    scale = _scale(energy, ew)
    temps = _children(energy, "Temperature", ew)
    if len(temps) != T.size:
        raise DeviceDataError(
            f"PLECS XML {ew}: {len(temps)} <Temperature> blocks, but TemperatureAxis has {T.size} entries"
        )
    E = np.empty((i.size, v.size, T.size))
    for kt, tb in enumerate(temps):
        tw = f"{ew}/Temperature[{kt}]"
        rows = _children(tb, "Voltage", tw, allowed=())
        if len(rows) != v.size:
            raise DeviceDataError(f"PLECS XML {tw}: {len(rows)} <Voltage> rows, but VoltageAxis has {v.size} entries")
        for kv, row in enumerate(rows):
            rw = f"{tw}/Voltage[{kv}]"
            vals = _numbers(row.text, rw)
            if vals.size != i.size:
                raise DeviceDataError(f"PLECS XML {rw}: {vals.size} values, but CurrentAxis has {i.size} entries")
            E[:, kv, kt] = vals * scale
    if np.any(E < 0):
        raise DeviceDataError(f"PLECS XML {ew}: negative energy")
    return i, v, T, E


def _conduction_grid(el: ET.Element, where: str):
    """Signed axes (i, T) and on-state voltage V[i, T] [V]."""
    _method(el, where)
    i = _axis(el, "CurrentAxis", where)
    T = _axis(el, "TemperatureAxis", where)
    drop = _one(el, "VoltageDrop", where)
    dw = f"{where}/VoltageDrop"
    scale = _scale(drop, dw)
    rows = _children(drop, "Temperature", dw)
    if len(rows) != T.size:
        raise DeviceDataError(f"PLECS XML {dw}: {len(rows)} <Temperature> rows, but TemperatureAxis has {T.size} entries")
    V = np.empty((i.size, T.size))
    for kt, row in enumerate(rows):
        rw = f"{dw}/Temperature[{kt}]"
        vals = _numbers(row.text, rw)
        if vals.size != i.size:
            raise DeviceDataError(f"PLECS XML {rw}: {vals.size} values, but CurrentAxis has {i.size} entries")
        V[:, kt] = vals * scale
    return i, T, V


def _half(axis: np.ndarray, sign: int, where: str, what: str):
    """Mask of the sign-half of an axis (zero in both) and its magnitudes, ascending order."""
    mask = axis >= 0 if sign > 0 else axis <= 0
    if not np.any(mask & (axis != 0)):
        raise DeviceDataError(
            f"PLECS XML {where}: {what} axis {axis.tolist()} has no {'positive' if sign > 0 else 'negative'} entries"
        )
    idx = np.nonzero(mask)[0]
    mag = np.abs(axis[idx])
    order = np.argsort(mag)
    return idx[order], mag[order]


def _energy_table(grid, i_sign: int, v_sign: int, where: str, name: str) -> EnergyTable:
    i, v, T, E = grid
    ii, imag = _half(i, i_sign, where, "CurrentAxis")
    vi, vmag = _half(v, v_sign, where, "VoltageAxis")
    sub = E[np.ix_(ii, vi, np.arange(T.size))]
    if T.size == 1:
        return EnergyTable(imag, vmag, sub[:, :, 0], name=name)
    return EnergyTable(imag, vmag, sub, T=T, name=name)


def _onstate_table(grid, i_sign: int, where: str, name: str) -> OnStateTable:
    i, T, V = grid
    ii, imag = _half(i, i_sign, where, "CurrentAxis")
    sub = V[ii, :]
    nz = sub[imag > 0]
    if np.any(nz > 0) and np.any(nz < 0):
        raise DeviceDataError(f"PLECS XML {where}/VoltageDrop: on-state voltages of both signs in one current half")
    if np.any(nz * i_sign < 0):  # a conducting device absorbs power: v has the sign of i
        raise DeviceDataError(f"PLECS XML {where}/VoltageDrop: on-state voltages of the opposite sign to the "
                              f"{'positive' if i_sign > 0 else 'negative'} currents (the device would deliver power)")
    sub = np.abs(sub)
    if T.size == 1:
        return OnStateTable(imag, sub[:, 0], name=name)
    return OnStateTable(imag, sub, T=T, name=name)


def _package(root: ET.Element, label: str):
    if root.tag == "Package":
        pkg = root
    elif root.tag == "SemiconductorLibrary":
        pkg = _one(root, "Package", f"{label} SemiconductorLibrary")
    else:
        raise DeviceDataError(f"PLECS XML {label}: root element <{root.tag}> is neither <SemiconductorLibrary> nor <Package>")
    cls = (pkg.get("class") or "").strip()
    if not cls:
        raise DeviceDataError(f"PLECS XML {label} Package: attribute 'class' is missing")
    part = (pkg.get("partnumber") or "").strip() or Path(label).stem
    data = _one(pkg, "SemiconductorData", f"{label} Package")
    return cls.lower(), part, data


def _read(source):
    root, label = _parse(source)
    cls, part, data = _package(root, label)
    where = f"{label} ({part})"
    return cls, part, data, where


def load_plecs_xml(source, *, diode=None, name: str | None = None, T_j_default: float | None = None) -> TableDevice:
    """Read a PLECS thermal description into a :class:`TableDevice`.

    Parameters
    ----------
    source : str, os.PathLike or bytes
        Path of the transistor's (``class="IGBT"``/``"MOSFET"``) or the
        combined (``class="IGBT with Diode"``) description, or its XML text
        (a string starting with ``<``) or bytes.
    diode : str, os.PathLike or bytes, optional
        The anti-parallel diode's description (``class="Diode"``); required
        for a transistor-only ``source``, refused for a combined one.
    name : str, optional
        Device name; default: the ``partnumber`` attribute of ``source``.
    T_j_default : float, optional
        Junction temperature [°C] used when the device's methods are called
        with ``T_j=None`` (see :class:`TableDevice`).

    Returns
    -------
    TableDevice
        Tables in SI units (energies × ``scale`` [J], voltages [V], currents
        [A]), axes folded to magnitudes per the PLECS sign conventions in the
        module docstring.

    Raises
    ------
    DeviceDataError
        Unreadable or malformed file: not XML, missing or repeated element,
        non-monotonic axis, value count not matching the axes, unsupported
        ComputationMethod, wrong class; the message names the element.
    """
    cls, part, data, where = _read(source)
    if cls not in _TRANSISTORS | _WITH_DIODE:
        raise DeviceDataError(
            f"PLECS XML {where} Package: class {cls!r} is not a transistor description "
            "(expected 'IGBT', 'MOSFET', 'IGBT with Diode' or 'MOSFET with Diode'; pass a 'Diode' file as diode=)"
        )
    label = name or part
    on_w, off_w, cond_w = (f"{where} SemiconductorData/{t}" for t in ("TurnOnLoss", "TurnOffLoss", "ConductionLoss"))
    on = _energy_grid(_one(data, "TurnOnLoss", f"{where} SemiconductorData"), on_w)
    off = _energy_grid(_one(data, "TurnOffLoss", f"{where} SemiconductorData"), off_w)
    cond = _conduction_grid(_one(data, "ConductionLoss", f"{where} SemiconductorData"), cond_w)
    E_on = _energy_table(on, +1, +1, on_w, f"{label} TurnOnLoss")
    E_off = _energy_table(off, +1, +1, off_w, f"{label} TurnOffLoss")
    v_T = _onstate_table(cond, +1, cond_w, f"{label} ConductionLoss")
    if cls in _WITH_DIODE:
        if diode is not None:
            raise DeviceDataError(f"PLECS XML {where} Package: class {cls!r} already holds the diode; do not pass diode=")
        E_rr = _energy_table(off, -1, +1, off_w, f"{label} diode TurnOffLoss")
        v_D = _onstate_table(cond, -1, cond_w, f"{label} diode ConductionLoss")
    else:
        if diode is None:
            raise DeviceDataError(
                f"PLECS XML {where} Package: class {cls!r} has no diode data; pass the diode's description as diode="
            )
        dcls, dpart, ddata, dwhere = _read(diode)
        if dcls != "diode":
            raise DeviceDataError(f"PLECS XML {dwhere} Package: class {dcls!r} given as diode=, expected 'Diode'")
        doff_w = f"{dwhere} SemiconductorData/TurnOffLoss"
        dcond_w = f"{dwhere} SemiconductorData/ConductionLoss"
        doff = _energy_grid(_one(ddata, "TurnOffLoss", f"{dwhere} SemiconductorData"), doff_w)
        dcond = _conduction_grid(_one(ddata, "ConductionLoss", f"{dwhere} SemiconductorData"), dcond_w)
        v_sign = -1 if np.any(doff[1] < 0) else +1
        E_rr = _energy_table(doff, +1, v_sign, doff_w, f"{dpart} TurnOffLoss")
        v_D = _onstate_table(dcond, +1, dcond_w, f"{dpart} ConductionLoss")
    return TableDevice(label, E_on, E_off, E_rr, v_T, v_D, T_j_default=T_j_default)
