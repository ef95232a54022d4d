r"""Analytical loss models of the paper, eqs. 6–14.

All functions are vectorised over numpy arrays (inputs broadcast; a scalar
input gives a ``numpy.float64``), take SI units and return power [W].

References
----------
.. [8] Ref. [8] of Wang, Pathmanathan, Lehn, "Loss Comparison of Electric
   Vehicle Fuel Cell Integration Methods": the standard loss derivation for
   a two-level inverter leg under sinusoidal PWM with sinusoidal current
   (the same result as D. Graovac, M. Pürschel, "IGBT Power Losses
   Calculation Using the Data-Sheet Parameters", Infineon application note,
   2009).  Assumptions: phase current ``i(θ) = I_pk sin θ``, duty cycle of the
   upper transistor ``d(θ) = (1 + m sin(θ + φ))/2`` with ``φ`` the angle by
   which the modulating voltage leads the current, linear on-state models
   ``V_0 + R i``, switching energies linear in current and voltage, ripple
   and dead time neglected.

Sign conventions
----------------
``cos_phi`` is the displacement factor between an inverter's fundamental
(pole) voltage and its output current: positive when the inverter delivers
active power to the machine, negative when it absorbs it (regeneration).
"""

from __future__ import annotations

import numpy as np

from .._errors import ParameterError

__all__ = [
    "p_cond_igbt",
    "p_cond_diode",
    "p_sw_igbt",
    "p_rec_diode",
    "inverter_losses",
    "boost_losses",
    "motor_copper_loss",
    "dual_inverter_losses",
    "conventional_losses",
]

_M_MAX = 1.2


# ---------------------------------------------------------------- validation
def _arr(name: str, x, *, lo: float | None = 0.0, hi: float | None = None, strict: bool = False) -> np.ndarray:
    """``x`` as a float array, checked finite and in [lo, hi] (``lo`` exclusive if strict)."""
    if isinstance(x, (str, bytes)) or x is None:
        raise ParameterError(f"parameter {name} must be a real number or array, got {x!r}")
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {name} must be a real number or array, got {x!r}") from None
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"parameter {name} must be finite, got {x!r}")
    if lo is not None and (np.any(a <= lo) if strict else np.any(a < lo)):
        raise ParameterError(f"parameter {name} must be {'>' if strict else '>='} {lo}, got {x!r}")
    if hi is not None and np.any(a > hi):
        raise ParameterError(f"parameter {name} must be <= {hi}, got {x!r}")
    return a


def _m(x) -> np.ndarray:
    return _arr("m", x, lo=0.0, hi=_M_MAX)


def _cos(x, name="cos_phi") -> np.ndarray:
    return _arr(name, x, lo=-1.0, hi=1.0)


def _out(x):
    x = np.asarray(x, dtype=float)
    return x[()] if x.ndim == 0 else x


def _attr(dev, name: str, *, strict: bool = False) -> float:
    try:
        val = getattr(dev, name)
    except AttributeError:
        raise ParameterError(f"device {getattr(dev, 'name', dev)!r} has no attribute {name} (the analytic loss "
                             "equations take a scalar device's parameters, as in Table 1: a ScalarDevice, not a "
                             "table device)") from None
    return _arr(f"device.{name}", val, lo=0.0, strict=strict)


def _choice(name: str, value, options) -> str:
    if value not in options:
        raise ParameterError(f"parameter {name} must be one of {list(options)}, got {value!r}")
    return value


# ---------------------------------------------------------------- eqs. 6-9
def p_cond_igbt(I_pk, m, cos_phi, V_ce0, R_on):
    r"""Conduction loss of one IGBT of a two-level SPWM leg, eq. (6) [8].

    .. math::
        P = \tfrac12\Big(V_{ce0}\frac{I_{pk}}{\pi} + R_{on}\frac{I_{pk}^2}{4}\Big)
          + m\cos\varphi\Big(V_{ce0}\frac{I_{pk}}{8} + R_{on}\frac{I_{pk}^2}{3\pi}\Big)

    Parameters
    ----------
    I_pk : array_like
        Peak of the sinusoidal phase current [A], ≥ 0.
    m : array_like
        Modulation index (peak phase voltage / (V_dc/2)) [-], in [0, 1.2].
    cos_phi : array_like
        Displacement factor between pole voltage and current [-], |·| ≤ 1.
    V_ce0 : array_like
        IGBT threshold voltage [V], ≥ 0.
    R_on : array_like
        IGBT slope resistance [Ω], ≥ 0.

    Returns
    -------
    numpy.float64 or numpy.ndarray
        Average conduction loss of one IGBT [W].
    """
    I = _arr("I_pk", I_pk)
    mc = _m(m) * _cos(cos_phi)
    V0, R = _arr("V_ce0", V_ce0), _arr("R_on", R_on)
    return _out(0.5 * (V0 * I / np.pi + R * I**2 / 4.0) + mc * (V0 * I / 8.0 + R * I**2 / (3.0 * np.pi)))


def p_cond_diode(I_pk, m, cos_phi, V_D0, R_D):
    r"""Conduction loss of one diode of a two-level SPWM leg, eq. (7) [8].

    .. math::
        P = \tfrac12\Big(V_{D0}\frac{I_{pk}}{\pi} + R_D\frac{I_{pk}^2}{4}\Big)
          - m\cos\varphi\Big(V_{D0}\frac{I_{pk}}{8} + R_D\frac{I_{pk}^2}{3\pi}\Big)

    Parameters
    ----------
    I_pk : array_like
        Peak phase current [A], ≥ 0.
    m : array_like
        Modulation index [-], in [0, 1.2].
    cos_phi : array_like
        Displacement factor [-], |·| ≤ 1.
    V_D0 : array_like
        Diode threshold voltage [V], ≥ 0.
    R_D : array_like
        Diode slope resistance [Ω], ≥ 0.

    Returns
    -------
    numpy.float64 or numpy.ndarray
        Average conduction loss of one diode [W].
    """
    I = _arr("I_pk", I_pk)
    mc = _m(m) * _cos(cos_phi)
    V0, R = _arr("V_D0", V_D0), _arr("R_D", R_D)
    return _out(0.5 * (V0 * I / np.pi + R * I**2 / 4.0) - mc * (V0 * I / 8.0 + R * I**2 / (3.0 * np.pi)))


def p_sw_igbt(I_pk, f_sw, V_dc, E_on_nom, E_off_nom, I_nom, V_nom):
    r"""Switching (turn-on + turn-off) loss of one IGBT, eq. (8) [8].

    .. math::
        P = \frac{[E_{on}(I_{pk}) + E_{off}(I_{pk})]\, f_{sw} V_{dc}}{\pi V_{nom}},
        \qquad E(I) = E_{nom}\,I/I_{nom}

    i.e. the average over a whole period of ``E(max(i(t), 0))·f_sw``: the IGBT
    switches only in the half period in which it carries current (the mean of
    ``max(sin θ, 0)`` over a period is ``1/π``), with the energy scaled linearly
    to the DC-link voltage.

    Parameters
    ----------
    I_pk : array_like
        Peak phase current [A], ≥ 0.
    f_sw : array_like
        Switching (carrier) frequency [Hz], ≥ 0.
    V_dc : array_like
        DC-link voltage blocked by the leg [V], ≥ 0.
    E_on_nom, E_off_nom : array_like
        Turn-on / turn-off energy at (I_nom, V_nom) [J], ≥ 0.
    I_nom, V_nom : array_like
        Test current [A] and voltage [V] of the nominal energies, > 0.

    Returns
    -------
    numpy.float64 or numpy.ndarray
        Average switching loss of one IGBT [W].
    """
    I, f, V = _arr("I_pk", I_pk), _arr("f_sw", f_sw), _arr("V_dc", V_dc)
    Eon, Eoff = _arr("E_on_nom", E_on_nom), _arr("E_off_nom", E_off_nom)
    In, Vn = _arr("I_nom", I_nom, strict=True), _arr("V_nom", V_nom, strict=True)
    return _out((Eon + Eoff) * (I / In) * f * V / (np.pi * Vn))


def p_rec_diode(I_pk, f_sw, V_dc, E_rec_nom, I_nom, V_nom):
    r"""Reverse-recovery loss of one diode, eq. (9) [8].

    .. math::
        P = \frac{E_{rec}(I_{pk})\, f_{sw} V_{dc}}{\pi V_{nom}},
        \qquad E_{rec}(I) = E_{rec,nom}\,I/I_{nom}

    Parameters
    ----------
    I_pk : array_like
        Peak phase current [A], ≥ 0.
    f_sw : array_like
        Switching frequency [Hz], ≥ 0.
    V_dc : array_like
        DC-link voltage [V], ≥ 0.
    E_rec_nom : array_like
        Recovery energy at (I_nom, V_nom) [J], ≥ 0.
    I_nom, V_nom : array_like
        Test current [A] and voltage [V], > 0.

    Returns
    -------
    numpy.float64 or numpy.ndarray
        Average recovery loss of one diode [W].
    """
    I, f, V = _arr("I_pk", I_pk), _arr("f_sw", f_sw), _arr("V_dc", V_dc)
    Erec = _arr("E_rec_nom", E_rec_nom)
    In, Vn = _arr("I_nom", I_nom, strict=True), _arr("V_nom", V_nom, strict=True)
    return _out(Erec * (I / In) * f * V / (np.pi * Vn))


# ---------------------------------------------------------------- eq. 12
def inverter_losses(device, I_pk, m, cos_phi, f_sw, V_dc):
    r"""Losses of a three-phase two-level SPWM inverter, eq. (12): 6 × (eqs. 6–9).

    Parameters
    ----------
    device : ScalarDevice or object
        Anything with the attributes ``V_ce0`` [V], ``R_on`` [Ω], ``V_D0``
        [V], ``R_D`` [Ω], ``E_on_nom``, ``E_off_nom``, ``E_rec_nom`` [J],
        ``I_nom`` [A], ``V_nom`` [V].
    I_pk : array_like
        Peak phase current [A], ≥ 0.
    m : array_like
        Modulation index of this inverter [-], in [0, 1.2].
    cos_phi : array_like
        Displacement factor of this inverter's voltage vs. its current [-].
    f_sw : array_like
        Switching frequency [Hz], ≥ 0.
    V_dc : array_like
        This inverter's own DC-link voltage [V], ≥ 0.

    Returns
    -------
    dict
        ``{"T_cond", "D_cond", "T_sw", "D_rec"}`` → loss of all six
        IGBTs / diodes [W].
    """
    V_ce0, R_on = _attr(device, "V_ce0"), _attr(device, "R_on")
    V_D0, R_D = _attr(device, "V_D0"), _attr(device, "R_D")
    E_on, E_off, E_rec = _attr(device, "E_on_nom"), _attr(device, "E_off_nom"), _attr(device, "E_rec_nom")
    I_nom, V_nom = _attr(device, "I_nom", strict=True), _attr(device, "V_nom", strict=True)
    return {
        "T_cond": _out(6.0 * p_cond_igbt(I_pk, m, cos_phi, V_ce0, R_on)),
        "D_cond": _out(6.0 * p_cond_diode(I_pk, m, cos_phi, V_D0, R_D)),
        "T_sw": _out(6.0 * p_sw_igbt(I_pk, f_sw, V_dc, E_on, E_off, I_nom, V_nom)),
        "D_rec": _out(6.0 * p_rec_diode(I_pk, f_sw, V_dc, E_rec, I_nom, V_nom)),
    }


# ---------------------------------------------------------------- eq. 13
def boost_losses(device, I_fc, V_fc, V_out, f_sw, L, R_L, ripple="mean"):
    r"""Losses of the FC boost converter, eq. (13) made explicit.

    Ideal continuous-conduction boost: duty ``D = 1 − V_fc/V_out``; the IGBT
    conducts for ``D·T_sw``, the diode for ``(1 − D)·T_sw``; each switching
    period has one IGBT turn-on (with diode reverse recovery at the same
    instant and current) and one IGBT turn-off, all blocking ``V_out``.

    ``ripple="mean"`` — the paper's printed reading: everything at the DC
    inductor current ``I_fc``::

        T_cond = D (V_ce0 I + R_on I²)            D_cond = (1−D)(V_D0 I + R_D I²)
        T_sw   = f_sw (E_on_nom + E_off_nom) (I/I_nom)(V_out/V_nom)
        D_rec  = f_sw E_rec_nom (I/I_nom)(V_out/V_nom)
        L_cu   = I² R_L

    ``ripple="exact"`` — triangular inductor current with peak-to-peak ripple
    ``ΔI = V_fc D / (L f_sw)`` between ``I_min = I − ΔI/2`` and
    ``I_max = I + ΔI/2``: each device carries a ramp of mean ``I`` and mean
    square ``I² + ΔI²/12`` during its interval, so ``R·I²`` becomes
    ``R (I² + ΔI²/12)`` in both conduction terms and in ``L_cu``; the IGBT
    turns on at ``I_min`` and off at ``I_max``.  The diode's reverse recovery
    happens when the IGBT turns on, i.e. at ``I_min`` (the current the diode
    carries at the end of its interval) — not at ``I_max``.  ``I_min < 0``
    (discontinuous conduction) is refused.

    Parameters
    ----------
    device : ScalarDevice or object
        Boost module (attributes as for :func:`inverter_losses`).
    I_fc : array_like
        Mean fuel-cell (inductor) current [A], ≥ 0.
    V_fc : array_like
        Fuel-cell voltage [V], > 0.
    V_out : array_like
        Output (battery / DC-link) voltage [V], ≥ V_fc.
    f_sw : array_like
        Switching frequency [Hz], > 0.
    L : array_like
        Boost inductance [H], > 0 (used only by ``ripple="exact"``).
    R_L : array_like
        Inductor series resistance [Ω], ≥ 0.
    ripple : {"mean", "exact"}
        Reading of eq. (13), see above.

    Returns
    -------
    dict
        ``{"T_cond", "D_cond", "T_sw", "D_rec", "L_cu"}`` → loss [W].
    """
    _choice("ripple", ripple, ("mean", "exact"))
    I = _arr("I_fc", I_fc)
    Vfc = _arr("V_fc", V_fc, strict=True)
    Vout = _arr("V_out", V_out, strict=True)
    if np.any(Vout < Vfc):
        raise ParameterError(f"parameter V_out must be >= V_fc (boost), got V_out={V_out!r}, V_fc={V_fc!r}")
    f = _arr("f_sw", f_sw, strict=True)
    Lb = _arr("L", L, strict=True)
    RL = _arr("R_L", R_L)
    V_ce0, R_on = _attr(device, "V_ce0"), _attr(device, "R_on")
    V_D0, R_D = _attr(device, "V_D0"), _attr(device, "R_D")
    E_on, E_off, E_rec = _attr(device, "E_on_nom"), _attr(device, "E_off_nom"), _attr(device, "E_rec_nom")
    I_nom, V_nom = _attr(device, "I_nom", strict=True), _attr(device, "V_nom", strict=True)

    D = 1.0 - Vfc / Vout
    if ripple == "mean":
        dI = np.zeros_like(D * I)
    else:
        dI = Vfc * D / (Lb * f)
        if np.any(I - dI / 2.0 < 0):
            raise ParameterError(
                "parameter I_fc: ripple='exact' needs continuous conduction, I_fc >= ΔI/2 = V_fc·D/(2 L f_sw)"
            )
    I_on, I_off = I - dI / 2.0, I + dI / 2.0  # IGBT turn-on (and diode recovery) / IGBT turn-off current
    I2 = I**2 + dI**2 / 12.0  # mean square over each conduction interval (ramp of mean I, span ΔI)
    vs = Vout / V_nom
    return {
        "T_cond": _out(D * (V_ce0 * I + R_on * I2)),
        "D_cond": _out((1.0 - D) * (V_D0 * I + R_D * I2)),
        "T_sw": _out(f * (E_on * I_on + E_off * I_off) / I_nom * vs),
        "D_rec": _out(f * E_rec * I_on / I_nom * vs),
        "L_cu": _out(I2 * RL),
    }


# ---------------------------------------------------------------- eq. 14
def motor_copper_loss(I_s, R_s, current="rms"):
    r"""Stator copper loss of the three-phase machine, eq. (14): ``3 I_s² R_s``.

    Parameters
    ----------
    I_s : array_like
        Phase current [A], ≥ 0; its meaning is set by ``current``.
    R_s : array_like
        Stator resistance per phase [Ω], ≥ 0.
    current : {"rms", "peak"}
        ``"rms"`` (default, physical): ``I_s`` is the RMS phase current and
        the result ``3 I_s² R_s`` is the true copper loss.  ``"peak"``: the
        printed symbol is read as the *peak* phase current and eq. (14) is
        applied literally, ``3 I_pk² R_s`` — twice the physical loss
        ``3 (I_pk/√2)² R_s``.  Provided to reproduce that reading of the
        paper; both branches compute the same formula, the option documents
        and records which quantity ``I_s`` is.

    Returns
    -------
    numpy.float64 or numpy.ndarray
        Copper loss [W].
    """
    _choice("current", current, ("rms", "peak"))
    I, R = _arr("I_s", I_s), _arr("R_s", R_s)
    return _out(3.0 * I**2 * R)


def _motor_current(I_pk, motor_current):
    _choice("motor_current", motor_current, ("rms", "peak"))
    I = _arr("I_pk", I_pk)
    return I / np.sqrt(2.0) if motor_current == "rms" else I


def _total(d):
    return _out(sum(np.asarray(v, dtype=float) for comp in d.values() for v in comp.values()))


# ---------------------------------------------------------------- eqs. 10, 11
def dual_inverter_losses(dev, I_pk, m_fc, cos_phi_fc, V_fc, m_bat, cos_phi_bat, V_bat, f_sw, R_s,
                         reading="per_inverter", *, motor_current="rms"):
    r"""Drivetrain losses of the dual-inverter system, eq. (10).

    Both inverters (same module ``dev``, same ``f_sw``) carry the winding
    current of peak ``I_pk``; each blocks its own DC voltage (``V_fc`` for the
    FC inverter, ``V_bat`` for the battery inverter), which is its ``V_dc`` in
    eqs. (8)–(9).  The winding voltage is the sum of the two inverters'
    voltage vectors, eqs. (4)–(5).

    Parameters
    ----------
    dev : ScalarDevice or object
        Module of both inverters (attributes as for :func:`inverter_losses`).
    I_pk : array_like
        Peak motor phase current [A].
    m_fc, cos_phi_fc : array_like
        Modulation index of the FC inverter w.r.t. ``V_fc`` (peak of its
        phase-voltage fundamental / (V_fc/2)) and cosine of the angle between
        its voltage vector and the winding current.
    V_fc : array_like
        FC inverter DC voltage [V], > 0.
    m_bat, cos_phi_bat : array_like
        The same for the battery inverter w.r.t. ``V_bat``.  (At the far end
        of the open winding both the pole voltage and the leg current change
        sign, so the angle between them is that of ``v_Bat`` vs. ``i``.)
    V_bat : array_like
        Battery inverter DC voltage [V], > 0.
    f_sw : array_like
        Switching frequency of both inverters [Hz].
    R_s : array_like
        Stator resistance per phase [Ω].
    reading : {"per_inverter", "motor"}
        ``"per_inverter"`` (default, physically consistent): each inverter's
        own ``m`` and ``cos φ`` enter its eqs. (6)–(7).  ``"motor"`` (the
        paper's printed reading): the motor's ``m`` and ``cos φ`` are used for
        both inverters.  They are computed from the composite voltage vector
        ``u = u_fc + u_bat`` with ``|u_x| = m_x V_x / 2`` and both vectors on
        the same side of the current (``sin φ_x ≥ 0``, a motoring PMSM):
        ``cos φ_motor = Re(u)/|u|`` and ``m_motor = |u| / ((V_fc + V_bat)/2)``
        (the open-winding drive's total DC voltage).  Eqs. (6)–(7) depend on
        ``m cos φ`` only, which is ``2 Re(u)/(V_fc + V_bat)`` whatever the
        quadrature components, so the ``sin φ_x ≥ 0`` assumption does not
        affect the result.  To use any other composite, compute it and pass it
        as both ``m_fc``/``m_bat`` with ``reading="per_inverter"``.
    motor_current : {"rms", "peak"}, keyword-only
        Reading of eq. (14), see :func:`motor_copper_loss`: ``"rms"`` uses
        ``I_pk/√2`` (physical), ``"peak"`` uses ``I_pk`` literally (2×).

    Returns
    -------
    dict
        ``{"inverter_fc": {...}, "inverter_bat": {...}, "motor": {"copper"},
        "total": float}`` — categories as in :func:`inverter_losses` [W].
    """
    _choice("reading", reading, ("per_inverter", "motor"))
    mf, cf = _arr("m_fc", m_fc, lo=0.0, hi=_M_MAX), _cos(cos_phi_fc, "cos_phi_fc")
    mb, cb = _arr("m_bat", m_bat, lo=0.0, hi=_M_MAX), _cos(cos_phi_bat, "cos_phi_bat")
    Vf, Vb = _arr("V_fc", V_fc, strict=True), _arr("V_bat", V_bat, strict=True)
    if reading == "motor":
        uf, ub = mf * Vf / 2.0, mb * Vb / 2.0
        re = uf * cf + ub * cb
        im = uf * np.sqrt(1.0 - cf**2) + ub * np.sqrt(1.0 - cb**2)
        mag = np.hypot(re, im)
        c_m = np.where(mag > 0, re / np.where(mag > 0, mag, 1.0), 1.0)
        m_m = mag / ((Vf + Vb) / 2.0)  # <= max(m_fc, m_bat) <= 1.2 by the triangle inequality
        mf = mb = m_m
        cf = cb = np.clip(c_m, -1.0, 1.0)
    out = {
        "inverter_fc": inverter_losses(dev, I_pk, mf, cf, f_sw, Vf),
        "inverter_bat": inverter_losses(dev, I_pk, mb, cb, f_sw, Vb),
        "motor": {"copper": motor_copper_loss(_motor_current(I_pk, motor_current), R_s, current=motor_current)},
    }
    out["total"] = _total(out)
    return out


def conventional_losses(inv_dev, boost_dev, I_pk, m, cos_phi, V_bat, f_sw_inv, I_fc, V_fc, f_sw_boost, L, R_L, R_s,
                        ripple="mean", motor_current="rms"):
    r"""Drivetrain losses of the conventional (boosted) system, eq. (11).

    The traction inverter (module ``inv_dev``) blocks the battery / DC-link
    voltage ``V_bat`` (its ``V_dc``); the boost converter (module
    ``boost_dev``) steps ``V_fc`` up to the same ``V_bat``.

    Parameters
    ----------
    inv_dev, boost_dev : ScalarDevice or object
        Inverter and boost modules.
    I_pk : array_like
        Peak motor phase current [A].
    m, cos_phi : array_like
        Inverter modulation index w.r.t. ``V_bat`` and displacement factor.
    V_bat : array_like
        DC-link (battery) voltage [V], > 0.
    f_sw_inv : array_like
        Inverter switching frequency [Hz].
    I_fc, V_fc : array_like
        Fuel-cell current [A] and voltage [V].
    f_sw_boost : array_like
        Boost switching frequency [Hz].
    L, R_L : array_like
        Boost inductance [H] and its series resistance [Ω].
    R_s : array_like
        Stator resistance per phase [Ω].
    ripple : {"mean", "exact"}
        Reading of eq. (13), see :func:`boost_losses`.
    motor_current : {"rms", "peak"}
        Reading of eq. (14): ``"rms"`` uses ``I_pk/√2`` (physical), ``"peak"``
        uses ``I_pk`` literally (2× the physical loss).

    Returns
    -------
    dict
        ``{"inverter": {...}, "boost": {...}, "motor": {"copper"},
        "total": float}`` [W].
    """
    _arr("V_bat", V_bat, strict=True)
    _arr("f_sw_inv", f_sw_inv)
    _arr("f_sw_boost", f_sw_boost, strict=True)
    _arr("R_s", R_s)
    out = {
        "inverter": inverter_losses(inv_dev, I_pk, m, cos_phi, f_sw_inv, V_bat),
        "boost": boost_losses(boost_dev, I_fc, V_fc, V_bat, f_sw_boost, L, R_L, ripple=ripple),
        "motor": {"copper": motor_copper_loss(_motor_current(I_pk, motor_current), R_s, current=motor_current)},
    }
    out["total"] = _total(out)
    return out
