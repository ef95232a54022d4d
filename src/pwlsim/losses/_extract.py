"""Per-device loss extraction from a simulation's event record and conduction integrals.

Conventions (those of PLECS' thermal library):

* transistor turn-on: ``E_on(|i_after|, |v_before|)`` — the current it takes over and
  the voltage it blocked before;
* transistor turn-off: ``E_off(|i_before|, |v_after|)``;
* diode turn-off (reverse recovery): ``E_rr(|i_before|, |v_after|)``;
* every switching energy is zero for an event at zero current (within
  :data:`ZERO_CURRENT_TOLS` times the run's ``i_tol``): a natural commutation, which a
  loss table extrapolated below its first current point would otherwise charge;
* a bidirectional ``Switch`` has no loss model (a ``ParameterError`` names it);
* conduction: ``V_0 ∫|i| dt + R ∫i² dt`` per device, from the kernel's exact
  integrals (Simpson's rule on the exact solution at the ends and middle of every
  sub-step). A device conducts in one direction only (a transistor's reverse current
  is its anti-parallel diode's), so ∫i = ∫|i|.

The electrical model of the devices (ideal or V_f + R_on) and their loss model are
separate, as in PLECS: losses follow from the simulated currents and voltages.
"""

from __future__ import annotations

import numpy as np

from .._errors import DeviceDataError, ParameterError

__all__ = ["extract_losses", "loss_series", "CATEGORIES"]

#: category names of converter losses
CATEGORIES = ("T_cond", "D_cond", "T_sw", "D_rec")


#: a switching event at a current within this many kernel current tolerances (``i_tol``,
#: :class:`~pwlsim.SimSettings`) of zero is a zero-current one: no switching or recovery
#: energy (a natural commutation; a loss table extrapolated below its first current
#: point would otherwise charge it)
ZERO_CURRENT_TOLS = 10.0


#: ``loss_series`` accepts a span that leaves the record by at most this fraction of
#: ``max(1 s, |t|)``: rounding, not a window outside the record
WINDOW_RTOL = 1e-12


def _zero_current(result):
    return ZERO_CURRENT_TOLS * float(result.meta.get("i_tol", 1e-9))


def _kinds(result):
    """Device kind per device ("T", "D" or "SW"): from the record's meta, or for files
    written before it was stored, from the names (a transistor's primitive ends in ".T")."""
    kinds = result.meta.get("device_kinds")
    if kinds is None or len(kinds) != len(result.device_names):
        # a Switch or Diode component's one primitive has the component's name: its repr
        # in the record's meta says which (a Switch must not be booked as a diode)
        comp = {}
        for r in result.meta.get("components") or ():
            head, _, rest = str(r).partition("(name=")
            if rest and rest[0] in "'\"":
                comp[rest[1:].split(rest[0])[0]] = head
        kinds = ["T" if n.endswith(".T") else "SW" if comp.get(n) == "Switch" else "D" for n in result.device_names]
    return kinds


def _check_kind(name, kind):
    if kind == "SW":
        raise ParameterError(f"extract_losses: device {name!r} is a bidirectional Switch, which has no loss model here "
                             "(its conduction loss needs the integral of |i|, a transistor or diode's is that of i): "
                             "model it as a Transistor with its anti-parallel Diode")


def _energy(fn, i, v, i_zero):
    """Switching energy per event, zero at zero current."""
    i = np.abs(i)
    E = np.asarray(fn(i, np.abs(v)), float) if len(i) else np.zeros(0)
    return np.where(i > i_zero, E, 0.0)


#: what ``devices`` maps each converter prefix to: the methods extraction calls
_MODEL_METHODS = ("E_on", "E_off", "E_rr", "E_cond_T", "E_cond_D")


def _named_modules(result, fn):
    """``{component: loss model}`` of the components that name their module (``device=``)."""
    from ..devices import load_device

    mods = result.meta.get("device_modules") or {}
    if not mods:
        raise ParameterError(f"{fn}: no devices given, and no component of the run names its power module "
                             "(e.g. ThreePhaseInverter(..., device='FS400R12A2T4')): give devices={prefix: loss "
                             "model}, e.g. {'inv': load_device('FS400R12A2T4')}")
    # the extraction works per converter prefix (a device name's first dotted part): a
    # component whose name has a dot ("leg.1") shares its prefix ("leg") with others
    groups = {}
    for comp, name in mods.items():
        groups.setdefault(comp.split(".")[0], {})[comp] = name
    out = {}
    for prefix, comps in groups.items():
        names = set(comps.values())
        if len(names) > 1:
            raise ParameterError(f"{fn}: components {', '.join(map(repr, comps))} share the prefix {prefix!r} but "
                                 f"name different modules ({', '.join(sorted(names))}): give devices explicitly")
        orphans = [d for d in result.device_names if d.split(".")[0] == prefix
                   and not any(d == c or d.startswith(c + ".") for c in comps)]
        if orphans:
            raise ParameterError(f"{fn}: devices {', '.join(orphans[:3])} share the prefix {prefix!r} with "
                                 f"{', '.join(map(repr, comps))} but belong to no component that names a module: "
                                 "give devices explicitly")
        comp, name = next(iter(comps.items()))
        try:
            out[prefix] = load_device(name)
        except DeviceDataError as exc:
            raise ParameterError(f"{fn}: component {comp!r} names device {name!r}: {exc}") from None
    return out


def _check_devices(result, devices, fn):
    """``devices`` is a mapping of converter prefixes, each of a device in the record, to loss models.

    Returns the set of prefixes of the record's devices. A prefix that matches no
    device (a typo would read as zero losses), a value that is not a loss model, or a
    ``devices`` that is not a mapping is a :class:`~pwlsim.ParameterError`.
    """
    from collections.abc import Mapping

    if not isinstance(devices, Mapping):
        raise ParameterError(f"{fn}: devices must be a dict mapping converter prefixes to loss models, e.g. "
                             f"{{'inv': load_device('FS400R12A2T4')}}, got {type(devices).__name__} {devices!r:.80}")
    present = {}
    for name in result.device_names:
        present.setdefault(name.split(".")[0], []).append(name)
    unmatched = [p for p in devices if p not in present]
    if unmatched:
        shown = ", ".join(f"{p!r} ({len(n)} devices: {', '.join(n[:3])}{', ...' if len(n) > 3 else ''})"
                          for p, n in present.items()) or "none"
        raise ParameterError(f"{fn}: devices prefix {', '.join(map(repr, unmatched))} matches no device of the result; "
                             f"its prefixes: {shown}")
    for p, model in devices.items():
        missing = [m for m in _MODEL_METHODS if not callable(getattr(model, m, None))]
        if missing:
            raise ParameterError(f"{fn}: devices[{p!r}] must be a loss model (ScalarDevice, TableDevice, "
                                 f"load_device(...): with {', '.join(_MODEL_METHODS)}), got "
                                 f"{type(model).__name__} {model!r:.60}")
    return present


def _check_integrals(result, name, fn):
    """The run's conduction integrals of device ``name`` (a run with integrals off has none)."""
    for col in (f"int_i({name})", f"int_i2({name})"):
        if col not in result.integral_names:
            raise ParameterError(f"{fn}: the result has no conduction integral {col!r}: conduction losses need the "
                                 "run's conduction integrals (re-run with the integrals on, "
                                 "settings={'integrals': True}, the default)")


def _time(value, default, name, fn):
    """A window limit as a finite float [s] (``default`` for None)."""
    if value is None:
        return float(default)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{fn}: {name} must be a number of seconds, got {value!r}") from None
    if not np.isfinite(v):
        raise ParameterError(f"{fn}: {name} must be finite, got {value!r}")
    return v


def _window_index(t, t0, name):
    k = int(np.searchsorted(t, t0 - 1e-12 * max(1.0, abs(t0))))
    if k >= len(t) or abs(t[k] - t0) > 1e-9 * max(1.0, abs(t0)) + 1e-15:
        raise ParameterError(f"extract_losses: {name} = {t0!r} s is not a recorded instant (record with decimation 1 "
                             "or choose a window on the record grid)")
    return k


def extract_losses(result, devices=None, t0=None, t1=None):
    """Average losses [W] of every device over ``[t0, t1]``, and per-converter category totals.

    Parameters
    ----------
    result : Result
        A simulation result (events, integrals and record times).
    devices : dict, optional
        Maps a converter prefix (the leading dotted part of device names, e.g.
        ``"inv"`` for ``inv.a.hi.T``) to a loss model (``ScalarDevice``,
        ``TableDevice``: anything with ``E_on``, ``E_off``, ``E_rr``, ``E_cond_T``,
        ``E_cond_D``). Every prefix must match a device of the result; devices of
        other prefixes are ignored. Default: the modules the circuit's components
        name (``Transistor``, ``HalfBridge``, ``ThreePhaseInverter`` with
        ``device=``), each through :func:`pwlsim.devices.load_device`.
    t0, t1 : float, optional
        Window [s], recorded instants — choose a whole number of fundamental
        periods. Default: the whole record.

    Returns
    -------
    dict
        ``{"per_device": {name: {"cond": W, "sw": W}}, "converters": {prefix:
        {"T_cond", "D_cond", "T_sw", "D_rec": W}}, "window": [t0, t1],
        "events_used": n}``.

    Raises
    ------
    ParameterError
        If ``devices`` is not a mapping of prefixes to loss models, a prefix matches
        no device (the message lists the result's prefixes), ``t0`` / ``t1`` are not
        finite numbers or not recorded instants with ``t1 > t0``, a device is a
        bidirectional ``Switch``, or the run recorded no conduction integrals
        (``settings={"integrals": False}``).
    """
    t = result.t
    if len(t) < 2:
        raise ParameterError("extract_losses: the result has fewer than two recorded instants")
    if devices is None:
        devices = _named_modules(result, "extract_losses")
    _check_devices(result, devices, "extract_losses")
    t0 = _time(t0, t[0], "t0", "extract_losses")
    t1 = _time(t1, t[-1], "t1", "extract_losses")
    if not t1 > t0:
        raise ParameterError(f"extract_losses: window end t1 = {t1} must exceed t0 = {t0}")
    k0, k1 = _window_index(t, t0, "t0"), _window_index(t, t1, "t1")
    T = t[k1] - t[k0]
    ev = result.events
    sel = (ev[:, 0] >= t[k0]) & (ev[:, 0] < t[k1]) if len(ev) else np.zeros(0, bool)
    ev = ev[sel]
    per_dev = {}
    conv = {}
    used = 0
    kinds, i_zero = _kinds(result), _zero_current(result)
    for d, name in enumerate(result.device_names):
        prefix = name.split(".")[0]
        if prefix not in devices:
            continue
        model = devices[prefix]
        _check_kind(name, kinds[d])
        _check_integrals(result, name, "extract_losses")
        kind_T = kinds[d] == "T"
        e = ev[ev[:, 1] == d]
        used += len(e)
        on = e[e[:, 2] == 1]
        off = e[e[:, 2] == 2]
        int_i = result.integral(f"int_i({name})")
        int_i2 = result.integral(f"int_i2({name})")
        di = int_i[k1] - int_i[k0]
        di2 = int_i2[k1] - int_i2[k0]
        if kind_T:
            E_sw = float(np.sum(_energy(model.E_on, on[:, 4], on[:, 5], i_zero))) + float(
                np.sum(_energy(model.E_off, off[:, 3], off[:, 6], i_zero)))
            E_c = float(model.E_cond_T(di, di2))
        else:
            E_sw = float(np.sum(_energy(model.E_rr, off[:, 3], off[:, 6], i_zero)))
            E_c = float(model.E_cond_D(di, di2))
        per_dev[name] = {"cond": E_c / T, "sw": E_sw / T}
        c = conv.setdefault(prefix, dict.fromkeys(CATEGORIES, 0.0))
        if kind_T:
            c["T_cond"] += E_c / T
            c["T_sw"] += E_sw / T
        else:
            c["D_cond"] += E_c / T
            c["D_rec"] += E_sw / T
    return {"per_device": per_dev, "converters": conv, "window": [float(t[k0]), float(t[k1])], "events_used": int(used)}


def loss_series(result, devices, dt_bin, t0=None, t1=None):
    """Loss power per converter and category averaged over consecutive bins [W].

    Parameters
    ----------
    result : Result
    devices : dict or None
        Converter prefix -> loss model, as for :func:`extract_losses` (None: the
        modules the components name).
    dt_bin : float
        Bin width [s]; a multiple of the record interval makes every bin edge a
        recorded instant, where the cumulative conduction integrals are exact
        (otherwise they are interpolated linearly between recorded instants).
    t0, t1 : float, optional
        Span [s], inside the record; default the whole record.

    Returns
    -------
    dict
        ``{"t": bin centres [s], "edges": bin edges [s], prefix: {category: array [W]}}``.
        Switching and recovery energies are attributed to the bin of their event.

    Raises
    ------
    ParameterError
        As :func:`extract_losses` for ``devices`` and the integrals; if ``dt_bin``,
        ``t0`` or ``t1`` is not a finite number, the span leaves the record (bins
        there would read as zero loss) or holds no whole bin.
    """
    t = result.t
    if len(t) < 2:
        raise ParameterError("loss_series: the result has fewer than two recorded instants")
    try:
        dt_bin = float(dt_bin)
    except (TypeError, ValueError):
        raise ParameterError(f"loss_series: dt_bin must be a number, got {dt_bin!r}") from None
    if not np.isfinite(dt_bin) or dt_bin <= 0:
        raise ParameterError(f"loss_series: dt_bin must be finite and > 0, got {dt_bin!r}")
    if devices is None:
        devices = _named_modules(result, "loss_series")
    _check_devices(result, devices, "loss_series")
    t0 = _time(t0, t[0], "t0", "loss_series")
    t1 = _time(t1, t[-1], "t1", "loss_series")
    # (no padding: outside the record np.interp would hold the integrals constant, i.e. zero loss)
    tol = WINDOW_RTOL * max(1.0, abs(float(t[0])), abs(float(t[-1])))
    if t0 < t[0] - tol:
        raise ParameterError(f"loss_series: t0 = {t0!r} s is before the record, which starts at t = {float(t[0])!r} s")
    if t1 > t[-1] + tol:
        raise ParameterError(f"loss_series: t1 = {t1!r} s is past the end of the record, t = {float(t[-1])!r} s")
    n = int(np.floor((t1 - t0) / dt_bin + 1e-9))
    if n < 1:
        raise ParameterError(f"loss_series: the span [{t0}, {t1}] s holds no whole bin of {dt_bin} s")
    edges = t0 + dt_bin * np.arange(n + 1)
    out = {"t": 0.5 * (edges[1:] + edges[:-1]), "edges": edges}
    ev = result.events
    kinds, i_zero = _kinds(result), _zero_current(result)
    for d, name in enumerate(result.device_names):
        prefix = name.split(".")[0]
        if prefix not in devices:
            continue
        model = devices[prefix]
        _check_kind(name, kinds[d])
        _check_integrals(result, name, "loss_series")
        c = out.setdefault(prefix, {k: np.zeros(n) for k in CATEGORIES})
        ci = np.interp(edges, t, result.integral(f"int_i({name})"))
        ci2 = np.interp(edges, t, result.integral(f"int_i2({name})"))
        is_T = kinds[d] == "T"
        cond = model.E_cond_T(np.diff(ci), np.diff(ci2)) if is_T else model.E_cond_D(np.diff(ci), np.diff(ci2))
        c["T_cond" if is_T else "D_cond"] += np.asarray(cond, float) / dt_bin
        e = ev[ev[:, 1] == d] if len(ev) else np.zeros((0, 7))
        k = np.searchsorted(edges, e[:, 0], side="right") - 1
        ok = (k >= 0) & (k < n)
        if is_T:
            on, off = ok & (e[:, 2] == 1), ok & (e[:, 2] == 2)
            E = np.zeros(len(e))
            E[on] = _energy(model.E_on, e[on, 4], e[on, 5], i_zero)
            E[off] = _energy(model.E_off, e[off, 3], e[off, 6], i_zero)
            c["T_sw"] += np.bincount(k[ok], weights=E[ok], minlength=n)[:n] / dt_bin
        else:
            off = ok & (e[:, 2] == 2)
            E = np.zeros(len(e))
            E[off] = _energy(model.E_rr, e[off, 3], e[off, 6], i_zero)
            c["D_rec"] += np.bincount(k[ok], weights=E[ok], minlength=n)[:n] / dt_bin
    return out
