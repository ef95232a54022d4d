"""Device files (TOML): bundled Table 1 modules and user files.

A device file is a flat TOML document.  Common keys: ``model`` (``"scalar"``,
``"table"`` or ``"plecs_xml"``), optional metadata ``name``, ``role``,
``source`` and ``notes`` (strings).  Any other key is an error, so a typo
cannot be silently ignored.

``model = "scalar"`` — every :class:`ScalarDevice` field in SI units::

    V_ces, V_nom, I_nom, V_ce0, V_D0, R_on, R_D, E_on_nom, E_off_nom, E_rec_nom

``model = "table"`` — sub-tables ``[E_on]``, ``[E_off]``, ``[E_rr]`` with
keys ``i`` [A], ``v`` [V], ``E`` [J] (nested list, shape n_i × n_v or
n_i × n_v × n_T) and optional ``T`` [°C]; ``[v_T]``, ``[v_D]`` with ``i``,
``v_on`` [V] and optional ``T``; optional top-level ``T_j_default`` [°C].

``model = "plecs_xml"`` — ``xml`` (path of the transistor or combined PLECS
description, relative to the TOML file), optional ``diode_xml`` and
``T_j_default``.

The bundled files live in the package (``pwlsim/data/devices/``); identical
human-facing copies are in the repository's ``circuits/devices/``.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from .._paths import _resources
from .._errors import DeviceDataError, ParameterError
from ._plecs import load_plecs_xml
from ._scalar import ScalarDevice
from ._table import EnergyTable, OnStateTable, TableDevice

__all__ = ["load_device", "available_devices", "device_from_dict"]

_META = {"model", "name", "role", "source", "notes"}
_SCALAR_KEYS = ("V_ces", "V_nom", "I_nom", "V_ce0", "V_D0", "R_on", "R_D", "E_on_nom", "E_off_nom", "E_rec_nom")


def _bundled_dir():
    return _resources().files("pwlsim").joinpath("data", "devices")


def available_devices() -> list[str]:
    """Names of the bundled device files (without ``.toml``), sorted."""
    return sorted(p.name[:-5] for p in _bundled_dir().iterdir() if p.name.endswith(".toml"))


def _check_keys(doc: dict, allowed: set, where: str) -> None:
    extra = sorted(set(doc) - allowed)
    if extra:
        raise DeviceDataError(f"device file {where}: unknown key(s) {extra}; allowed: {sorted(allowed)}")


def device_from_dict(doc: dict, *, where: str = "<dict>", base_dir: Path | None = None):
    """Build a device from a parsed device-file mapping (see module docstring)."""
    model = doc.get("model", "scalar")
    name = doc.get("name")
    for key in _META:
        if key in doc and not isinstance(doc[key], str):
            raise DeviceDataError(f"device file {where}: key {key} must be a string")
    if model == "scalar":
        _check_keys(doc, _META | set(_SCALAR_KEYS), where)
        missing = [k for k in _SCALAR_KEYS if k not in doc]
        if missing:
            raise DeviceDataError(f"device file {where}: missing key(s) {missing}")
        if name is None:
            raise DeviceDataError(f"device file {where}: missing key 'name'")
        try:
            return ScalarDevice(name=name, **{k: doc[k] for k in _SCALAR_KEYS})
        except ParameterError as exc:
            raise DeviceDataError(f"device file {where}: {exc}") from None
    if model == "table":
        tabs = ("E_on", "E_off", "E_rr", "v_T", "v_D")
        _check_keys(doc, _META | set(tabs) | {"T_j_default"}, where)
        if name is None:
            raise DeviceDataError(f"device file {where}: missing key 'name'")
        built = {}
        for t in tabs:
            sub = doc.get(t)
            if not isinstance(sub, dict):
                raise DeviceDataError(f"device file {where}: missing table [{t}]")
            energy = t.startswith("E_")
            need = ("i", "v", "E") if energy else ("i", "v_on")
            _check_keys(sub, set(need) | {"T"}, f"{where} [{t}]")
            if any(k not in sub for k in need):
                raise DeviceDataError(f"device file {where}: table [{t}] needs keys {list(need)}")
            label = f"{name} {t}"
            if energy:
                built[t] = EnergyTable(sub["i"], sub["v"], sub["E"], T=sub.get("T"), name=label)
            else:
                built[t] = OnStateTable(sub["i"], sub["v_on"], T=sub.get("T"), name=label)
        return TableDevice(name, built["E_on"], built["E_off"], built["E_rr"], built["v_T"], built["v_D"],
                           T_j_default=doc.get("T_j_default"))
    if model == "plecs_xml":
        _check_keys(doc, _META | {"xml", "diode_xml", "T_j_default"}, where)
        if "xml" not in doc:
            raise DeviceDataError(f"device file {where}: missing key 'xml'")
        for key in ("xml", "diode_xml"):
            if key in doc and (not isinstance(doc[key], str) or not doc[key].strip()):
                raise DeviceDataError(f"device file {where}: key {key} must be the path of a PLECS XML file "
                                      f"(a non-empty string), got {doc[key]!r}")
        base = base_dir or Path.cwd()
        diode = doc.get("diode_xml")
        return load_plecs_xml(base / doc["xml"], diode=None if diode is None else base / diode, name=name,
                              T_j_default=doc.get("T_j_default"))
    raise DeviceDataError(f"device file {where}: model {model!r} is not one of 'scalar', 'table', 'plecs_xml'")


def load_device(name_or_path):
    """Load a device by bundled name (e.g. ``"FS400R12A2T4"``) or from a TOML file.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A bundled device name (see :func:`available_devices`), or the path of a
        device TOML file (anything ending in ``.toml`` or that exists on disk).

    Returns
    -------
    ScalarDevice or TableDevice

    Raises
    ------
    DeviceDataError
        Unknown name, unreadable file, TOML syntax error, unknown or missing
        key, invalid value (the message names the file and the key).
    """
    if isinstance(name_or_path, os.PathLike) or str(name_or_path).endswith(".toml") or os.sep in str(name_or_path):
        path = Path(name_or_path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise DeviceDataError(f"device file {path}: cannot read ({exc.strerror})") from None
        where, base = str(path), path.parent
    else:
        name = str(name_or_path)
        res = _bundled_dir().joinpath(f"{name}.toml")
        if not res.is_file():
            raise DeviceDataError(f"device {name!r} is not bundled; available: {available_devices()}")
        raw, where, base = res.read_bytes(), f"{name}.toml (bundled)", None
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DeviceDataError(f"device file {where}: invalid TOML ({exc})") from None
    return device_from_dict(doc, where=where, base_dir=base)
