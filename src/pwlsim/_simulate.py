"""``simulate``: validate and allocate in Python, then run the numba kernel."""

from __future__ import annotations

import inspect
import math
import os
import signal
import threading
import time
import warnings
import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from . import __version__
from ._errors import AccuracyWarning, CircuitError, Interrupted, ParameterError, SimulationError
from .circuit import Circuit, Netlist
from .control._pwm import ControlBlock
from .kernel import _kernel as K
from .kernel._compiler import check_disjoint
from .kernel._kernel import config_slot, run_kernel
from .result import Result, ResultWriter
from .statespace import DEV_SW, StateSpaceModel
from .statespace import _compile as _compile_mod

__all__ = ["simulate", "SimSettings"]


@dataclass(frozen=True)
class SimSettings:
    """Numerical settings of a run.

    Parameters
    ----------
    dt : float
        Fixed step h [s] (> 0). Switching instants inside a step are located
        exactly, so h sets the recording grid and the root-finding bracket, not the
        accuracy of the switching instants.
    t_end : float
        End time [s] (> 0).
    decimation : int
        Record every ``decimation``-th grid point (>= 1).
    i_tol : float
        Current tolerance [A] of the consistency checks (a conducting device
        with current below ``-i_tol`` turns off).
    v_tol : float
        Voltage tolerance [V] (a blocking device whose voltage exceeds its
        threshold by ``v_tol`` turns on).
    max_iter : int
        Bound of the consistency iteration at one instant.
    buffer : int
        Rows the kernel writes into its probe and event buffers between returns
        to Python (where an interrupt is acted on and the progress bar moves) and
        flushes (to ``out``, to ``event_sink``, or into chunks of the result). A
        run kept in memory without ``out`` does not flush its record, nor its
        events unless ``event_sink`` takes them: they are written into stores
        that grow, sized from the rate so far (the record's at the whole run's
        rows from the start where they fit in 64 MB and sub-steps are not
        recorded), so that every row is written once, where the result holds it.
    max_substeps : int
        Bound on the sub-steps (intervals between discrete instants: gate edges,
        sampling instants, located crossings) inside one fixed step; exceeding it
        stops the run with a :class:`SimulationError` naming the time and the
        configuration instead of creeping forward forever. 0 (default): 1000, or
        100 per microsecond of step for steps longer than 10 us.
    fast_path : bool
        Use the kernel's fast paths (precomputed full-step matrices per
        configuration, only the device checks and integral rows that can change
        in a configuration). ``False`` runs the general path everywhere -- the
        reference the fast paths are tested against; results agree to rounding.
    record_substeps : bool
        Also record at the end of every sub-step (gate edges, located crossings)
        and after the events of an instant (a second row at the same time), not
        only at the (decimated) grid points. The record then holds every
        breakpoint of the piecewise-smooth waveforms, so a step much coarser than
        the ripple (e.g. a carrier half period) still gives exact-breakpoint
        samples for ripple and RMS measurements. ``t`` is then non-uniform.
    integrals : bool
        Accumulate the conduction integrals (∫i, ∫i² of every device, ∫i² of every
        resistance, source energy) -- needed by the loss extraction and the energy
        audit. ``False`` skips them (about 45 % of the kernel time of a waveform
        run such as issue 7's R1); ``Result.integrals`` is then empty and
        ``Result.energy`` says the audit was not computed.
    specialise : bool
        Run a kernel compiled for this circuit's structure (its sizes and its device
        and input tables as constants; :mod:`pwlsim.kernel._specialise`) instead of
        the general one. Results are bit-identical; R1 of issue 7 takes 22 % less time,
        a drive cycle 11-18 % less. The first run of a structure compiles for 25-40 s; the compiled code is
        cached beside the configuration cache (``PWLSIM_CACHE_DIR``), so later
        processes load it. Worth it for long runs (drive cycles), not for one short
        waveform.
    """

    dt: float
    t_end: float
    decimation: int = 1
    i_tol: float = 1e-9
    v_tol: float = 1e-6
    max_iter: int = 0
    buffer: int = 65536
    max_substeps: int = 0
    fast_path: bool = True
    record_substeps: bool = False
    integrals: bool = True
    specialise: bool = False

    def __post_init__(self):
        for p in ("dt", "t_end", "i_tol", "v_tol"):
            v = getattr(self, p)
            if isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf":
                v = v.item()
            ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
            ok = ok and math.isfinite(float(v)) and float(v) > 0
            if not ok:
                raise ParameterError(f"simulation setting {p} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, p, float(v))  # (a numpy scalar would compile another kernel)
        for p, lo in (("decimation", 1), ("max_iter", 0), ("buffer", 16), ("max_substeps", 0)):
            v = getattr(self, p)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"simulation setting {p} must be an integer >= {lo}, got {v!r}")
            object.__setattr__(self, p, int(v))
        for p in ("fast_path", "record_substeps", "integrals", "specialise"):
            v = getattr(self, p)
            if not isinstance(v, (bool, np.bool_)):
                raise ParameterError(f"simulation setting {p} must be True or False, got {v!r}")
            object.__setattr__(self, p, bool(v))
        if self.dt > self.t_end:
            raise ParameterError(f"simulation setting dt = {self.dt} exceeds t_end = {self.t_end}")
        if self.t_end / self.dt > 2e12:
            raise ParameterError("simulation setting t_end/dt is too large (more than 2e12 steps)")


class _ConfigCache:
    """Configuration matrices in flat arrays for the kernel, grown on demand.

    Besides the matrices of every configuration it holds what the kernel's fast
    paths use: the devices whose checked quantity can change inside a sub-step
    (``nw``, ``w``: a conducting device's current / a blocking device's voltage
    row depends on the state or on a sinusoidal input), the integral channels
    that can be nonzero (``ni``, ``ia``), and the per-configuration full-step
    matrices the kernel fills in lazily (``f_*``, valid for one step h and one
    set of group frequencies).
    """

    def __init__(self, ss: StateSpaceModel, cap=64):
        self.ss = ss
        self.cap = 0
        self.count = 0
        self.masks = []
        self.data = []
        self.modes = []  # per configuration (eps max|lambda|, min|lambda|) of its computed modes
        self.hs = 4096  # a power of two, as config_hash needs (the rehash multiplies it by 4)
        self.hkeys = np.full(self.hs, -1, np.int64)
        self.hvals = np.full(self.hs, -1, np.int64)
        self.ch = _integral_channels(ss)
        self.ch_key = tuple((kind, row, col) for kind, row, col, _name in self.ch)
        self.in_group = np.array([d["group"] for d in ss.inputs], np.int64)
        self._alloc(cap)

    def _alloc(self, cap):
        ss = self.ss
        n, m, no, nd = ss.n, ss.m, ss.n_out, ss.nd
        mc = ss.max_nc
        ngrp = len(ss.group_omega)
        ni = len(self.ch)
        old = None if self.cap == 0 else self.arrays()
        self.flags = np.zeros((cap, 4 + mc), np.int64)
        self.loop = np.zeros(cap, np.int64)
        self.lam = np.zeros((cap, n), np.complex128)
        self.V = np.zeros((cap, n, n), np.complex128)
        self.Vinv = np.zeros((cap, n, n), np.complex128)
        # 1 where V, V^-1, lam and W are real (exactly: zero imaginary parts), 0 otherwise
        self.real = np.zeros(cap, np.int64)
        self.W = np.zeros((cap, n, m), np.complex128)
        # the output rows in sparse form for the kernel: per row the counts of
        # nonzero state and input coefficients, their indices and values
        self.sn = np.zeros((cap, no, 2), np.int64)
        self.si = np.zeros((cap, no, n + m), np.int64)
        self.sv = np.zeros((cap, no, n + m))
        self.P = np.zeros((cap, n, n))
        self.Kx = np.zeros((cap, mc, n))
        self.Ku = np.zeros((cap, mc, m))
        self.cand = np.zeros((cap, mc, nd), np.int64)
        self.nw = np.zeros(cap, np.int64)
        self.w = np.zeros((cap, max(nd, 1)), np.int64)
        # per device, the fastest rate [1/s] in its checked row (the largest |lambda| of the
        # modes the row sees): the in-sub-step check samples a sub-step longer than 1 / rate
        # at intervals of at most 1 / rate (kernel: _scan); the last column the largest of
        # them (one test per sub-step where no device's is reached)
        self.wr = np.zeros((cap, max(nd, 1) + 1))
        self.ni = np.zeros(cap, np.int64)
        self.ia = np.zeros((cap, max(ni, 1)), np.int64)
        # the integrand rows of those channels, packed (fast path): channel a's row is
        # packed row ip[i, a] (-1: a state square); np rows; IC[i, j, p] the coefficient
        # of z_j, z = (x, u), in packed row p; nz columns zc with any nonzero coefficient
        self.ip = np.zeros((cap, max(ni, 1)), np.int64)
        self.np_ = np.zeros(cap, np.int64)
        self.nz = np.zeros(cap, np.int64)
        self.zc = np.zeros((cap, n + m), np.int64)
        n_rows = len({row for kind, row, _col, _name in self.ch if kind != 3})
        self.IC = np.zeros((cap, n + m, max(n_rows, 1)))
        # the complementarity check's rows, packed (fast path): the quantity the
        # consistency iteration checks of device d in this configuration (its current
        # if it conducts, its voltage if it blocks; zero for ideal switches) is
        # sum_jj KC[i, jj, d] z_kc[i, jj] over the kn[i] columns kc with any nonzero
        # coefficient, evaluated for all devices at once (loops over d that vectorise)
        self.kn = np.zeros(cap, np.int64)
        self.kc = np.zeros((cap, n + m), np.int64)
        self.KC = np.zeros((cap, n + m, K.check_lanes(nd)))  # (the padding stays zero)
        self.f_ok = np.zeros(cap, np.int64)
        self.f_h = np.zeros(cap)
        self.f_om = np.zeros((cap, ngrp))
        self.f_Phi = np.zeros((cap, n, n))
        self.f_Gam = np.zeros((cap, n, m), np.complex128)
        if old is not None:
            for new, o in zip(self.arrays(), old):
                new[: self.count] = o[: self.count]
        self.cap = cap

    def arrays(self):
        return (self.flags, self.loop, self.lam, self.V, self.Vinv, self.real, self.W, self.sn, self.si, self.sv, self.P, self.Kx,
                self.Ku,
                self.cand, self.nw, self.w, self.wr, self.ni, self.ia, self.ip, self.np_, self.nz, self.zc, self.IC,
                self.kn, self.kc, self.KC,
                self.f_ok, self.f_h, self.f_om, self.f_Phi, self.f_Gam)

    def add(self, mask):
        cfg = self.ss.build(mask)
        if self.count >= self.cap:
            self._alloc(2 * self.cap)
        if self.count * 2 >= self.hs:
            self._rehash(self.hs * 4)
        i = self.count
        nc = cfg.Kx.shape[0]
        self.flags[i, :4] = [int(cfg.invalid), int(cfg.constrained), int(cfg.fallback), nc]
        # flags[i, 4 + c]: constraint c is a cutset of current sources only
        self.flags[i, 4:4 + nc] = [int(not np.any(cfg.Kx[c] != 0.0)) for c in range(nc)]
        self.loop[i] = cfg.loop_mask
        self.lam[i], self.V[i], self.Vinv[i], self.W[i] = cfg.lam, cfg.V, cfg.Vinv, cfg.W
        self.real[i] = int(not (np.any(cfg.lam.imag != 0.0) or np.any(cfg.V.imag != 0.0)
                               or np.any(cfg.Vinv.imag != 0.0) or np.any(cfg.W.imag != 0.0)))
        self.P[i] = cfg.P
        self.sn[i], self.si[i], self.sv[i] = _sparse_rows(cfg)
        self.Kx[i, :nc], self.Ku[i, :nc], self.cand[i, :nc] = cfg.Kx, cfg.Ku, cfg.cand
        self._fast_lists(i, mask, cfg)
        self.wr[i] = _row_rates(self.ss, mask, cfg, self.wr.shape[1])
        self.f_ok[i] = 0
        self.masks.append(mask)
        self.data.append(cfg)
        self.modes.append(_mode_spread(cfg))
        self._insert(mask, i)
        self.count += 1
        return cfg

    def _fast_lists(self, i, mask, cfg):
        """Devices to watch inside sub-steps and integral channels that can be nonzero."""
        if cfg.kernel_lists is None or cfg.kernel_lists[0] != self.ch_key:
            cfg.kernel_lists = (self.ch_key, self._make_lists(mask, cfg))
        watch, act = cfg.kernel_lists[1]
        self.nw[i] = len(watch)
        self.w[i, : len(watch)] = watch
        self.ni[i] = len(act)
        self.ia[i, : len(act)] = act
        rows = []
        for a, q in enumerate(act):
            kind, row = self.ch[q][0], self.ch[q][1]
            if kind == 3:
                self.ip[i, a] = -1
                continue
            if row not in rows:
                rows.append(row)
            self.ip[i, a] = rows.index(row)
        M = np.concatenate((cfg.C[rows], cfg.D[rows]), axis=1)  # (np, n + m)
        cols = np.flatnonzero(np.any(M != 0.0, axis=0))
        self.np_[i] = len(rows)
        self.nz[i] = len(cols)
        self.zc[i, : len(cols)] = cols
        self.IC[i, :, :] = 0.0
        self.IC[i, :, : len(rows)] = M.T
        ss = self.ss
        dev = np.arange(ss.nd)
        on = (np.int64(mask) >> dev) & 1 == 1
        kr = np.where(on, ss.row_dev_i, ss.row_dev_v) + dev
        Mk = np.concatenate((cfg.C[kr], cfg.D[kr]), axis=1)  # (nd, n + m)
        Mk[np.asarray(ss.dev_kind) == DEV_SW] = 0.0  # (an ideal switch is not checked)
        kcols = np.flatnonzero(np.any(Mk != 0.0, axis=0))
        self.kn[i] = len(kcols)
        self.kc[i, : len(kcols)] = kcols
        self.KC[i, :, :] = 0.0
        self.KC[i, : len(kcols), : ss.nd] = Mk[:, kcols].T

    def _make_lists(self, mask, cfg):
        ss = self.ss
        sine = self.in_group > 0  # inputs that vary between discrete instants
        # per output row: any nonzero state / input / sinusoidal-input coefficient
        # (whole-matrix reductions: per-row np.any calls were 40 % of a build)
        nz_c = np.any(cfg.C != 0.0, axis=1)
        nz_d = np.any(cfg.D != 0.0, axis=1)
        varies = nz_c | np.any(cfg.D[:, sine] != 0.0, axis=1)
        watch = []
        for d in range(ss.nd):
            if ss.dev_kind[d] == DEV_SW:
                continue
            on = (mask >> d) & 1
            if varies[(ss.row_dev_i if on else ss.row_dev_v) + d]:
                watch.append(d)
        act = [q for q, (kind, row, col, _name) in enumerate(self.ch) if kind == 3 or nz_c[row] or nz_d[row]]
        return np.array(watch, np.int64), np.array(act, np.int64)

    def _insert(self, mask, i):
        h = config_slot(mask, self.hs)
        while self.hkeys[h] != -1:
            h = (h + 1) & (self.hs - 1)
        self.hkeys[h] = mask
        self.hvals[h] = i

    def _rehash(self, hs):
        self.hs = hs
        self.hkeys = np.full(hs, -1, np.int64)
        self.hvals = np.full(hs, -1, np.int64)
        for i, mk in enumerate(self.masks):
            self._insert(mk, i)


def _row_rates(ss, mask, cfg, size):
    """Per device, the largest |lambda_i| [1/s] over the modes its checked row sees, and
    in the last of the ``size`` entries the largest over the devices.

    The checked row is the device's current where it conducts in configuration
    ``mask``, its voltage where it blocks; mode i is seen where (C_r V)_i is nonzero
    (above 1e-12 of the row's largest entry: rounding). Zero for an ideal switch and for
    a configuration without a decomposition (invalid, or the fallback).
    """
    rates = np.zeros(size)
    if cfg.invalid or cfg.fallback or cfg.lam.size == 0:
        return rates
    lam = np.abs(cfg.lam)
    for d in range(ss.nd):
        if ss.dev_kind[d] == DEV_SW:
            continue
        r = (ss.row_dev_i if (mask >> d) & 1 else ss.row_dev_v) + d
        cv = np.abs(cfg.C[r] @ cfg.V)
        top = cv.max(initial=0.0)
        if top > 0.0:
            rates[d] = float(lam[cv > 1e-12 * top].max())
    rates[-1] = rates[: ss.nd].max(initial=0.0)
    return rates


def _mode_spread(cfg):
    """(eps max|lambda|, min|Re lambda|) over a configuration's computed eigenvalues.

    Double precision gives every eigenvalue of a configuration an absolute error of
    about eps max|lambda| (any eigen-solver: the fastest mode's size sets the rounding),
    so a mode lambda_i is off by about eps max|lambda| min(t, 1/|Re lambda_i|)
    relatively after a time t. (The constraint directions' appended zeros are exact,
    not computed, and so is a zero the structure makes exact.)
    """
    if cfg.invalid or cfg.fallback:
        return 0.0, 0.0
    T, A = getattr(cfg, "T", None), getattr(cfg, "A", None)
    lam = cfg.lam[: T.shape[1]] if T is not None else cfg.lam
    # a zero eigenvalue that the structure makes exact is no computed mode: a state that
    # nothing drives or that drives nothing (a zero row or column of the projected
    # matrix: an integrator LAPACK returns as an exact 0). Other exact zeros are rounding
    # (a slow mode lost beside a fast one) and count.
    if T is not None and A is not None and lam.size:
        Ar = T.T @ A @ T
        n_struct = max(int(np.sum(~np.any(Ar != 0.0, axis=1))), int(np.sum(~np.any(Ar != 0.0, axis=0))))
        zeros = np.flatnonzero(lam == 0.0)[:n_struct]
        lam = np.delete(lam, zeros)
    if lam.size == 0:
        return 0.0, 0.0
    # a mode's error grows with time until the mode decays: over 1/|Re lambda| (an
    # undamped oscillation: the whole run)
    return float(np.finfo(float).eps * np.abs(lam).max()), float(np.abs(lam.real).min())


def _mode_error(cache, t_span):
    """The largest estimated relative error of a mode of the known configurations over
    a run of ``t_span`` [s] (see :func:`_mode_spread`); 0 for none."""
    if not cache.modes:
        return 0.0
    # (the configurations only grow: the last answer holds while their count and the
    # span are the same, as for the repeated runs of one circuit)
    key = (len(cache.modes), t_span)
    memo = getattr(cache, "_mode_error_memo", None)
    if memo is not None and memo[0] == key:
        return memo[1]
    d, lmin = np.array(cache.modes).T
    with np.errstate(divide="ignore"):
        reach = np.minimum(t_span, 1.0 / lmin)
    err = float(np.max(d * reach))
    cache._mode_error_memo = (key, err)
    return err


def _value_extremes(net):
    """The smallest C and L and the smallest and largest nonzero R of a netlist (text)."""
    out = []
    for kind, unit, pick in (("C", "F", min), ("L", "H", min), ("R", "ohm", min), ("R", "ohm", max)):
        vals = [(abs(p.value), p.name) for p in net.prims if p.kind == kind and p.value]
        if kind == "R":
            vals += [(abs(p.R_s), p.name + " R_s") for p in net.prims if getattr(p, "R_s", 0.0)]
        if vals:
            v, name = pick(vals)
            out.append(f"{'smallest' if pick is min else 'largest'} {kind} {name} = {v:g} {unit}")
    return ", ".join(out) or "none"


#: estimated relative error of a run's slowest modes (:func:`_mode_error`) above which it
#: warns (AccuracyWarning): element values so far apart that double precision cannot
#: hold the slow dynamics beside the fast ones (a 1e-20 F capacitor beside a 1 mH
#: inductor: 0.2, and its states 3 % off; 1e-15 F: 2e-6, states to 5e-11); the energy
#: audit does not see it (the wrong dynamics balance their own energy). An estimate from
#: above: a slow mode that a conservation law keeps exact (an integrator coupled to a
#: femtosecond snubber over 10 s: exact to 1e-12) is warned about too
MODE_ERROR_WARN = 1e-3


#: the kernel-side configuration tables of recently simulated models, by fingerprint
#: (netlist and probes): a repeated run of a circuit starts with every configuration
#: it visited before, instead of returning to Python for each (~90 returns per R1 run)
_CACHES: OrderedDict = OrderedDict()
_CACHES_MAX = 16
#: |relative residual| of the energy audit above which a run warns (AccuracyWarning):
#: the studies' runs reach 1e-13 to 1e-9 (the largest in benchmarks/results: 4e-9);
#: time constants shorter than the step leave Simpson's rule of the loss integrals
#: errors of 1e-5 to 3e-4 (the random circuits of tests/test_kernel.py); a balance off by
#: more than 0.1 % means losses (or states) that are not to be used
ENERGY_AUDIT_WARN = 1e-3
#: run_kernel's parameter names (the messages of check_disjoint)
_KERNEL_PARAMS = tuple(inspect.signature(getattr(run_kernel, "py_func", run_kernel)).parameters)
_compile_mod._clear_hooks.append(_CACHES.clear)


def _config_cache(ss):
    c = _CACHES.get(ss.fingerprint)
    if c is None:
        c = _CACHES[ss.fingerprint] = _ConfigCache(ss)
        while len(_CACHES) > _CACHES_MAX:
            _CACHES.popitem(last=False)
    else:
        _CACHES.move_to_end(ss.fingerprint)
    return c


def _grown_size(cap, used, need, t, t_end, most=None):
    """Rows of a grown store: room for ``need`` rows, sized for the rest of the run.

    The rate so far (``used`` rows up to the simulated time ``t``) with a quarter in
    reserve, at least twice and at most 16 times the present ``cap``, and at most
    ``most`` (the run's rows, where they are known). ``np.empty`` only reserves the
    memory: the rows never written are never touched.
    """
    est = int(1.25 * used * (t_end / t)) if t > 0 else 0
    new = max(2 * cap, min(est, 16 * cap))
    if most is not None:
        new = min(new, most)
    return max(new, need)


def _moved(store, used, rows):
    """A new store of ``rows`` rows holding the first ``used`` rows of ``store``."""
    out = np.empty((rows,) + store.shape[1:], store.dtype)
    out[:used] = store[:used]
    return out


def _joined(chunks, tail, store_rows, first_rows):
    """The flushed chunks and the rows still in the buffer, as one array.

    No copy where there is one piece, unless it is a view of a store that grew
    (from ``first_rows`` to ``store_rows``) and uses less than half of it -- a store
    grown on a burst of early rows: then a copy of its own.
    """
    if chunks:
        return np.concatenate(chunks + [tail])
    return tail.copy() if store_rows > first_rows and 2 * tail.shape[0] < store_rows else tail


def _sparse_rows(cfg):
    """(counts, indices, values) of the nonzero terms of every output row of ``[C D]``.

    Per row: the nonzero state coefficients first, then the input ones, each in
    ascending index order (the dense summation order, so the kernel's sums round
    the same). Memoised on the configuration.
    """
    sp = getattr(cfg, "_sparse", None)
    if sp is None:
        n = cfg.C.shape[1]
        M = np.concatenate((cfg.C, cfg.D), axis=1)
        nz = M != 0.0
        order = np.argsort(~nz, axis=1, kind="stable")
        vals = np.take_along_axis(M, order, axis=1)
        idx = np.where(order >= n, order - n, order)
        counts = np.stack((nz[:, :n].sum(axis=1), nz[:, n:].sum(axis=1)), axis=1)
        sp = (counts, idx, vals)
        cfg._sparse = sp
    return sp


def _integral_channels(ss: StateSpaceModel):
    """(kind, output row, input column, name) of every accumulated integral."""
    net = ss.net
    ch = []
    for d, name in enumerate(ss.dev_names):
        ch.append((0, ss.row_dev_i + d, 0, f"int_i({name})"))
        ch.append((1, ss.row_dev_i + d, 0, f"int_i2({name})"))
    for j, k in enumerate(net.resistors):
        ch.append((1, ss.row_res + j, 0, f"int_i2({net.prims[k].name})"))
    for j, k in enumerate(net.inductors):
        if net.prims[k].R_s > 0:
            ch.append((3, j, 0, f"int_i2({net.prims[k].name})"))
    for j, k in enumerate(net.sources):
        for col in ss.src_cols[k]:
            ch.append((2, ss.row_src + j, col, f"int_p({net.prims[k].name})#{col}"))
    return ch


class _DeferredSignals:
    """SIGINT and SIGTERM noted while the kernel runs, raised between its calls.

    Python runs a signal handler between bytecodes, which during a run is often
    inside h5py's or numpy's callbacks, where an exception is printed and dropped
    (the interrupt was then lost and the run finished). Here the handler only notes
    the signal; :meth:`check` raises :class:`~pwlsim._errors.Interrupted` at the
    next return of the kernel, and the run cleans up as for any error. Only
    default handlers (or the CLI's, marked ``_pwlsim_raise``) are replaced, and
    only in the main thread, and restored afterwards unless a callback (an event
    sink, a progress hook) installed a handler of its own meanwhile, which then stays.
    After cleanup, a SIGTERM whose handler was the default one is delivered again, so
    the process ends as it would have.
    """

    def __init__(self):
        self.got = None
        self.old = {}
        self.outer = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
                cur = signal.getsignal(sig)
                if isinstance(getattr(cur, "__self__", None), _DeferredSignals):
                    self.outer = cur.__self__  # a run inside a run (e.g. from an event sink): its flag
                elif cur is default or getattr(cur, "_pwlsim_raise", False):
                    self.old[sig] = cur
                    signal.signal(sig, self._note)
        return self

    def _note(self, signum, frame):
        if self.got is None:
            self.got = signum

    def check(self):
        got = self.got if self.got is not None else (self.outer.got if self.outer is not None else None)
        if got is not None:
            raise Interrupted(got)

    def __exit__(self, exc_type, exc, tb):
        for sig, h in self.old.items():
            if signal.getsignal(sig) == self._note:  # (a handler a callback installed meanwhile stays)
                signal.signal(sig, h)
        if self.got == signal.SIGTERM and self.old.get(signal.SIGTERM) is signal.SIG_DFL:
            os.kill(os.getpid(), signal.SIGTERM)  # (default action: the process ends)
        return False


def simulate(circuit, t_end, dt, controls=(), probes=None, x0=None, decimation=1, out=None,
             keep=True, progress=False, settings=None, event_sink=None, **kwargs):
    """Simulate a switched circuit with the fixed-step PWL kernel.

    Parameters
    ----------
    circuit : Circuit or Netlist
    t_end : float
        End time [s].
    dt : float
        Fixed step [s].
    controls : sequence of ControlBlock
        Modulators/controllers run inside the kernel (:mod:`pwlsim.control`).
    probes : sequence of str, optional
        Quantities to record; default the circuit's probes, or every state.
    x0 : array_like, optional
        Initial state ``[i_L..., v_C...]`` [A, V] (projected onto the initial
        configuration's constraints). Default zeros.
    decimation : int
        Record every n-th grid point.
    out : path, optional
        Stream the result to this HDF5 file (written atomically).
    keep : bool
        Keep the recorded arrays in memory (set False for very long streamed runs).
    progress : bool
        Show a progress bar.
    event_sink : callable, optional
        ``event_sink(events, event_config)`` receives every flushed chunk of the
        event record (arrays as in :class:`Result`; valid during the call only);
        the events are then not kept in memory, so a long run's memory stays flat
        (e.g. switching losses accumulated per chunk over a drive cycle).
    settings : dict, optional
        Further :class:`SimSettings` fields (``i_tol``, ``v_tol``, ``max_iter``,
        ``buffer``, ``max_substeps``, ``fast_path``, ``record_substeps``, ``integrals``,
        ``specialise``).

    Returns
    -------
    Result

    Raises
    ------
    CircuitError, ParameterError
        Bad input, naming the culprit.
    SimulationError
        Physically inconsistent situation at run time (time and devices named).
    """
    if kwargs:
        raise ParameterError(f"simulate(): unknown keyword argument(s) {sorted(kwargs)}")
    if event_sink is not None and not callable(event_sink):
        raise ParameterError(f"simulate(): event_sink must be callable, got {event_sink!r}")
    if out is not None and not isinstance(out, (str, os.PathLike)):
        raise ParameterError(f"simulate(): out must be a file path, got {out!r}")
    if settings is not None and not isinstance(settings, dict):
        raise ParameterError(f"simulate(): settings must be a dict of SimSettings fields, got {settings!r}")
    settings = dict(settings or {})
    allowed = {"i_tol", "v_tol", "max_iter", "buffer", "max_substeps", "fast_path", "record_substeps", "integrals",
               "specialise"}
    if set(settings) - allowed:
        raise ParameterError(f"simulate(): unknown setting(s) {sorted(set(settings) - allowed)} (allowed: {sorted(allowed)})")
    st = SimSettings(dt=dt, t_end=t_end, decimation=decimation, **settings)
    if isinstance(circuit, Circuit):
        net = circuit.compile()
    elif isinstance(circuit, Netlist):
        net = circuit
    else:
        raise CircuitError(f"simulate(): expected a Circuit or Netlist, got {type(circuit).__name__}")
    if probes is None:
        probes = list(net.probes) or _state_probes(net)
    if isinstance(probes, str) or not all(isinstance(p, str) for p in probes):
        raise CircuitError(f"simulate(): probes must be a sequence of strings such as ['V(out)', 'I(L1)'], got {probes!r}")
    probes = list(probes)
    for p in probes:
        net.check_probe(p)
    if controls is None:
        controls = []
    if isinstance(controls, ControlBlock):
        controls = [controls]
    try:
        controls = list(controls)
    except TypeError:
        raise ParameterError(f"simulate(): controls must be a sequence of control blocks, got {controls!r}") from None
    for c in controls:
        if not isinstance(c, ControlBlock):
            raise ParameterError(f"simulate(): control {c!r} is not a pwlsim control block (PWM, GateSchedule, SPWM3, ...)")
    for c in controls:
        for p in getattr(c, "required_probes", lambda net: ())(net):
            if p not in probes:
                net.check_probe(p)
                probes.append(p)
    ss = StateSpaceModel(net, probes)
    n, m, nd = ss.n, ss.m, ss.nd

    # ---- control blocks
    nb = len(controls)
    bus_names = list(net.signals)
    blk = [_compile_block(c, net, bus_names, probes) for c in controls]
    driver = {}
    for c in controls:
        for g in c.gates():
            if g in driver and driver[g] is not c:
                raise ParameterError(f"gate {g!r} is driven by two control blocks: {type(driver[g]).__name__} and "
                                     f"{type(c).__name__} (their edges would interleave)")
            driver[g] = c
    # every bus signal a block reads must be written by a source's signal, another
    # block or a block's initial value (a misspelt name would otherwise read 0)
    written = set()
    for c in controls:
        written.update(c.bus_writes())
        written.update(getattr(c, "initial_bus", lambda: {})())
    for c in controls:
        for name in c.bus_reads():
            if name not in written and name not in net.signals:
                raise ParameterError(f"{type(c).__name__}: bus signal {name!r} is written by no block and no source "
                                     f"(written: {sorted(written | set(net.signals))[:12]})")
    # and so must the signal of a source with waveform "signal": unwritten, it would hold
    # its initial value for the whole run without a word (a misspelt name). (A speed
    # signal nothing writes is the machine's constant speed: that is a use, not a slip.)
    for p in net.prims:
        if p.kind in "VI" and p.waveform == "signal" and p.signal not in written:
            raise ParameterError(f"{p.name}: signal {p.signal!r} is written by no control block"
                                 + (f" (written: {sorted(written)[:12]})" if written else " (no block writes the bus)"))
    npar = max([len(b[1]) for b in blk] + [1])
    nst = max([b[2] for b in blk] + [1])
    blk_kind = np.array([b[0] for b in blk], np.int64)
    blk_par = np.zeros((nb, npar))
    for i, b in enumerate(blk):
        blk_par[i, : len(b[1])] = b[1]
    blk_st = np.zeros((nb, nst))
    blk_next = np.array([b[3] for b in blk], float)
    if not bus_names:
        bus_names = ["_unused"]
    bus = np.zeros(len(bus_names))
    for c, b in zip(controls, blk):
        for name, value in getattr(c, "initial_bus", lambda: {})().items():
            bus[bus_names.index(name)] = value

    # ---- inputs
    inp = ss.inputs
    kind_code = {"one": 0, "dc": 1, "sine": 2, "signal": 3, "speed_sine": 4}
    in_group = np.array([d["group"] for d in inp], np.int64)
    in_kind = np.array([kind_code[d["kind"]] for d in inp], np.int64)
    in_amp = np.array([d["amp"] for d in inp], float)
    in_phase = np.array([d["phase"] for d in inp], float)
    in_value = np.array([d["value"] for d in inp], float)
    in_signal = np.array([d.get("signal", 0) for d in inp], np.int64)
    for d in inp:
        if d["kind"] == "signal":
            bus[d["signal"]] = d["value"]
        elif d["kind"] == "speed_sine":
            bus[d["signal"]] = d["omega"]  # initial angular frequency [rad/s]
    omega = np.array(ss.group_omega, float)
    theta = np.zeros(len(omega))

    # ---- integrals and records
    ch = _integral_channels(ss) if st.integrals else []
    int_kind = np.array([c[0] for c in ch], np.int64)
    int_row = np.array([c[1] for c in ch], np.int64)
    int_in = np.array([c[2] for c in ch], np.int64)
    int_names = [c[3] for c in ch]
    rec_rows = np.arange(len(probes), dtype=np.int64)
    nbuf = int(st.buffer)
    sig_names = list(probes) + [f"bus:{b}" for b in bus_names if b != "_unused"]
    nsig = 1 + len(probes) + len(bus)
    n_rows = nbuf
    if not st.record_substeps:
        # a short run needs fewer rows than the buffer: do not allocate (and zero) them
        n_rows = int(st.t_end / (st.dt * st.decimation)) + 16
        if not keep or out is not None or n_rows * (nsig + len(ch)) > 2**23:
            n_rows = min(nbuf, n_rows)
    rec_store = np.empty((n_rows, nsig + len(ch)))
    nev = max(nbuf, 2 * nd + 16)  # the kernel needs room for one instant's events (nd)
    # (the kernel only writes these, and Python reads only the rows it wrote: no zeroing,
    # which for a 3.7 MB buffer cost ~0.4 ms of every run, 2 % of a 20 ms R1)
    ev_store = np.empty((nev, K.N_EVCOL))
    evm_store = np.empty(nev, np.int64)
    # kept in memory and not streamed: the stores grow instead of being flushed (each
    # row written once, where the result holds it; fresh memory is what costs here:
    # flushed chunks and their concatenation touched and copied every row twice more).
    # The kernel writes into windows of at most nbuf rows past the rows written, so it
    # still returns every nbuf rows (an interrupt, the progress bar) and a return
    # copies nothing unless the store itself is full.
    grow_rec = keep and out is None
    grow_ev = grow_rec and event_sink is None
    rows_most = None if st.record_substeps else int(st.t_end / (st.dt * st.decimation)) + 16
    rec = rec_store[:min(n_rows, nbuf)] if grow_rec else rec_store
    ev, ev_mask = ev_store, evm_store

    # ---- state
    try:
        if isinstance(x0, (str, bytes)) or (x0 is not None and any(
                isinstance(v, (str, bytes, bool, np.bool_)) for v in np.asarray(x0, dtype=object).ravel())):
            raise TypeError  # "1", [True]: no initial state (numpy takes them as numbers)
        x = np.zeros(n) if x0 is None else np.array(x0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"x0 must be {n} finite values {ss.net.state_names()}, got {x0!r}") from None
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        raise ParameterError(f"x0 must be {n} finite values {ss.net.state_names()}, got shape {x.shape}")
    x_given = x.copy()  # (for the message of an initial state with no path at t = 0)
    fst = np.zeros(K.N_FST)
    ist = np.zeros(K.N_IST, np.int64)
    ist[K.I_PENDING] = 1
    gate = np.zeros(max(1, len(net.gates)), np.int64)
    acc = np.zeros(len(ch))
    xub = np.zeros(n + m)  # state and inputs before the present instant's changes
    eq = np.zeros((K.EDGE_QUEUE, 3))  # gate-edge queue (kernel._blocks.push_edge)
    max_iter = st.max_iter or (2 * nd + 8)
    max_sub = st.max_substeps or max(1000, int(1e8 * st.dt))

    cache = _config_cache(ss)
    n_cfg0 = cache.count
    built0, loaded0 = ss.build_counts()
    nf, nc, nw, gshape = K.scratch_sizes(n, m, nd, ss.n_out, len(omega), len(ch), max_iter, len(bus))
    wf = np.zeros(nf)
    wc = np.zeros(nc, np.complex128)
    wi = np.zeros(nw, np.int64)
    wg = np.zeros(gshape, np.complex128)
    meta = {
        "circuit": net.name,
        "pwlsim_version": __version__,
        "dt": st.dt,
        "t_end": st.t_end,
        "decimation": st.decimation,
        "states": net.state_names(),
        "controls": [repr(c) for c in controls],
        "components": _component_reprs(net),
        "device_kinds": [net.prims[k].kind for k in ss.devs],
        # the power module each switching component names (its `device`): extract_losses' default
        "device_modules": {c.name: c.device for c in net.components if getattr(c, "device", "")},
        "i_tol": st.i_tol,
    }
    chunks_rec, chunks_ev, chunks_evm = [], [], []
    bar = None
    x_init = None
    signals = _DeferredSignals()
    writer = None
    n_samples = 0
    try:
        signals.__enter__()  # (before h5py creates the file: an interrupt there was dropped too)
        writer = ResultWriter(out, sig_names, int_names, ss.dev_names, meta) if out is not None else None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=st.t_end, unit="s sim", unit_scale=True, leave=False)
        kernel = run_kernel
        if st.specialise:
            from .kernel._specialise import specialised_kernel  # (ast, inspect: not at import)

            kernel = specialised_kernel(dict(
                dev_kind=ss.dev_kind, dev_gate=ss.dev_gate, in_group=in_group, in_kind=in_kind, in_signal=in_signal,
                rec_rows=rec_rows, int_kind=int_kind, int_row=int_row, int_in=int_in, blk_kind=blk_kind,
                row_dev_i=ss.row_dev_i, row_dev_v=ss.row_dev_v, fast=int(st.fast_path),
                rec_sub=int(st.record_substeps), n=n, n_out=ss.n_out, ngrp=len(omega)))
        wall0 = time.perf_counter()
        signals.check()
        checked = ()  # the array arguments last found disjoint (kept: their ids stay theirs)
        while True:
            args = (
                ss.dev_kind, ss.dev_gate, ss.dev_Vf, in_group, in_kind, in_amp, in_phase, in_value, in_signal,
                ss.row_dev_i, ss.row_dev_v, rec_rows, int_kind, int_row, int_in,
                cache.hkeys, cache.hvals, *cache.arrays(),
                blk_kind, blk_par, blk_st, blk_next, bus,
                st.dt, st.t_end, st.decimation, st.i_tol, st.v_tol, max_iter, max_sub, int(st.fast_path),
                int(st.record_substeps),
                fst, ist, x, gate, theta, omega, acc, xub, eq,
                rec, ev, ev_mask,
                wf, wc, wi, wg,
            )
            # the kernel's array arguments are noalias (kernel._compiler): checked again
            # whenever one of them is another array (a grown store, a moved window)
            arrays = [a for a in args if isinstance(a, np.ndarray)]
            if len(checked) != len(arrays) or any(a is not b for a, b in zip(arrays, checked)):
                check_disjoint(arrays, [k for k, a in zip(_KERNEL_PARAMS, args) if isinstance(a, np.ndarray)])
                checked = arrays
            status = kernel(*args)
            signals.check()
            if status == K.ST_INIT:
                x_init = x.copy()
                continue
            if status == K.ST_NEED_CONFIG:
                try:
                    cache.add(int(ist[K.I_NEED]))
                except SimulationError as exc:
                    raise SimulationError(f"t = {fst[K.F_T]:.9g} s: {exc}") from None
                continue
            if status in (K.ST_REC_FULL, K.ST_EV_FULL, K.ST_DONE):
                r_n, e_n = int(ist[K.I_REC_N]), int(ist[K.I_EV_N])
                if writer is not None:
                    writer.append_samples(rec[:r_n, 0], rec[:r_n, 1:1 + len(sig_names)], rec[:r_n, nsig:])
                    writer.append_events(ev[:e_n], ev_mask[:e_n])
                if event_sink is not None and e_n > 0:
                    event_sink(ev[:e_n], ev_mask[:e_n])
                if bar is not None:
                    bar.update(fst[K.F_T] - bar.n)
                if status == K.ST_DONE:
                    n_samples += r_n
                    break
                # a run kept in memory only: the window that filled up moves on (the
                # kernel goes on writing after its rows), its store grown if it is full
                if grow_rec and status == K.ST_REC_FULL:
                    if r_n + 1 > rec_store.shape[0]:
                        rec_store = _moved(rec_store, r_n, _grown_size(rec_store.shape[0], r_n, r_n + 1, fst[K.F_T],
                                                                        st.t_end, rows_most))
                    rec = rec_store[:min(rec_store.shape[0], r_n + nbuf)]
                if grow_ev and status == K.ST_EV_FULL:
                    if e_n + nd + 16 > ev_store.shape[0]:
                        rows = _grown_size(ev_store.shape[0], e_n, e_n + nd + 16, fst[K.F_T], st.t_end)
                        ev_store, evm_store = _moved(ev_store, e_n, rows), _moved(evm_store, e_n, rows)
                    w = min(ev_store.shape[0], e_n + nev)  # (>= e_n + nd: room for one instant)
                    ev, ev_mask = ev_store[:w], evm_store[:w]
                if not grow_rec:
                    n_samples += r_n
                    if keep:
                        chunks_rec.append(rec[:r_n].copy())
                    ist[K.I_REC_N] = 0
                if not grow_ev:
                    if keep and event_sink is None:
                        chunks_ev.append(ev[:e_n].copy())
                        chunks_evm.append(ev_mask[:e_n].copy())
                    ist[K.I_EV_N] = 0
                continue
            _raise_kernel_error(status, ss, cache, fst, ist, net, controls, x_given)
        wall = time.perf_counter() - wall0
        bad = [name for name, v in zip(int_names, acc) if not math.isfinite(v)]
        if bad:
            raise SimulationError(f"the conduction integrals {', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''} "
                                  "overflowed (beyond the float range): the circuit's voltages or currents are "
                                  "too large; scale its values")
        x_end = x.copy()
        if x_init is None:
            x_init = x_end
        mode_err = _mode_error(cache, float(st.t_end))
        if mode_err > MODE_ERROR_WARN:
            warnings.warn(f"pwlsim: this circuit's time constants are too far apart for double precision (its "
                          f"slowest modes may be off by up to about {mode_err:.1e} relatively over the run, bound "
                          f"{MODE_ERROR_WARN:g}): its states are not to be trusted; the extremes: {_value_extremes(net)}",
                          AccuracyWarning, stacklevel=2)
        n_cap = int(ist[K.I_NSCAP])
        if n_cap:
            warnings.warn(f"pwlsim: {n_cap} device check(s) of a sub-step spanned more than {K.SCAN_PANELS} of the "
                          "device's fastest time scales (1 / |lambda| of its ringing, 1 / omega of a source) and "
                          f"were checked in {K.SCAN_PANELS} panels and one for the rest: a conduction inside that rest "
                          f"may have been missed; a dt below {K.SCAN_PANELS / (2 * math.pi):.0f} periods of the "
                          "fastest ringing or source checks every one", AccuracyWarning, stacklevel=2)
        if st.integrals:
            energy = _energy_audit(ss, net, int_names, acc, x_init, x_end)
            if abs(energy.get("relative_residual", 0.0)) > ENERGY_AUDIT_WARN:
                warnings.warn(f"pwlsim: the energy audit of this run does not balance (relative residual "
                              f"{energy['relative_residual']:.2e}, bound {ENERGY_AUDIT_WARN:g}): its loss integrals "
                              "are not to be trusted, and if a smaller dt does not cure it, its states neither; usual "
                              "causes: sub-steps not short against the circuit's time constants or periods (Simpson's "
                              "rule per sub-step; a smaller dt), or values many orders of magnitude apart (extreme R, L "
                              "or C)", AccuracyWarning, stacklevel=2)
        else:
            energy = {"computed": False, "reason": "simulate(settings={'integrals': False})"}
        stats = {
            "steps": int(ist[K.I_NSTEPS]),
            "samples": n_samples,  # recorded rows
            "substeps": int(ist[K.I_NSUB]),
            "events": int(ist[K.I_NEVT]),
            "configurations": int(cache.count),  # known for this model (this and earlier runs)
            # added to the kernel's tables during this run (each one a return to Python)...
            "configurations_added": int(cache.count - n_cfg0),
            # ... of which new to this process: built, or read from the on-disk cache
            "configurations_built": int(ss.build_counts()[0] - built0),
            "configurations_loaded": int(ss.build_counts()[1] - loaded0),
            "consistency_iterations": int(ist[K.I_NITER]),
            "max_iterations_at_an_instant": int(ist[K.I_MAXITER]),
            "located_crossings": int(ist[K.I_NROOT]),
            # device checks of a sub-step longer than the row's time scales, in panels
            # (kernel._scan): the panels sampled, and the checks that reached SCAN_PANELS
            "scan_panels": int(ist[K.I_NPANEL]),
            "scan_capped_substeps": int(ist[K.I_NSCAP]),
            "wall_time_s": wall,
            "constrained_configurations": int(sum(1 for c in cache.data if c.constrained)),
        }
        signals.check()  # (an interrupt noted after the kernel's last return: nothing written)
        if writer is not None:
            writer.finish(stats, energy, x_end, net.state_names())
            writer = None
        # the next process starts with the configurations this one built (statespace._diskcache)
        ss.save_configurations()
        signals.check()  # (the file is complete; the interrupt still stops the caller)
    except BaseException as exc:
        if writer is not None:
            writer.abort()
        if isinstance(exc, Exception):
            ss.save_configurations()  # the configurations built are valid all the same
        raise
    finally:
        if bar is not None:
            bar.close()
        signals.__exit__(None, None, None)
    if keep:
        # the rows of the last kernel call, after those flushed before (if any)
        r_n, e_n = int(ist[K.I_REC_N]), int(ist[K.I_EV_N])
        R = _joined(chunks_rec, rec[:r_n], rec_store.shape[0], n_rows)
        E, EM = (_joined(chunks_ev, ev[:e_n], ev_store.shape[0], nev),
                 _joined(chunks_evm, ev_mask[:e_n], ev_store.shape[0], nev)) if event_sink is None else (
            np.zeros((0, K.N_EVCOL)), np.zeros(0, np.int64))
    else:
        R = np.zeros((0, rec.shape[1]))
        E = np.zeros((0, K.N_EVCOL))
        EM = np.zeros(0, np.int64)
    return Result(
        t=R[:, 0],
        signals=R[:, 1:1 + len(sig_names)],
        signal_names=sig_names,
        integrals=R[:, nsig:],
        integral_names=int_names,
        events=E,
        event_config=EM,
        device_names=list(ss.dev_names),
        stats=stats,
        energy=energy,
        meta=meta,
        final_state=x_end,
        state_names=net.state_names(),
        path=None if out is None else str(out),
    )


def _component_reprs(net):
    """repr() of the netlist's components, once per netlist (Circuit.compile remembers
    its netlist: repeated runs of one circuit spared ~0.2 ms each)."""
    r = net.__dict__.get("_component_reprs")
    if r is None:
        r = net._component_reprs = [repr(c) for c in net.components]
    return list(r)


#: per compile function of a control block: does it take the bus and the probes?
_TAKES_BUS = weakref.WeakKeyDictionary()


def _compile_block(c, net, bus_names, probes):
    """Compile a control block; blocks that use the signal bus or measurements take them."""
    f = getattr(c.compile, "__func__", c.compile)
    try:
        takes = _TAKES_BUS.get(f)
    except TypeError:  # (not weakly referable)
        takes = None
    if takes is None:
        takes = "bus" in inspect.signature(c.compile).parameters
        try:
            _TAKES_BUS[f] = takes
        except TypeError:
            pass
    if takes:
        return c.compile(net, bus=bus_names, probes=probes)
    return c.compile(net)


def _state_probes(net):
    """Probe expressions of the states: I(inductor), V(n1,n2) across each capacitor.

    (``net.state_names()`` spells a capacitor state ``V(C1)``, which is not a probe:
    ``V()`` takes nodes.)
    """
    out = [f"I({net.prims[k].name})" for k in net.inductors]
    for k in net.capacitors:
        p = net.prims[k]
        out.append(f"V({p.n1})" if p.n2 == net.ground else f"V({p.n1},{p.n2})")
    return out


def _x0_cutset_violations(net, x0, rtol=1e-9):
    """Inductors whose x0 currents break a constraint that holds in every configuration.

    With every switching device conducting (the most connected case), the nodes joined
    by resistors, capacitors, voltage sources and devices form supernodes; the inductor
    currents into each must sum to zero in any configuration (series inductors, a star
    point). Supernodes with a current source are skipped (its value decides). Returns
    the names of the inductors of the violated supernodes.
    """
    parent = {}

    def find(a):
        parent.setdefault(a, a)
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for p in net.prims:
        find(p.n1), find(p.n2)
        if p.kind not in ("L", "I"):
            parent[find(p.n1)] = find(p.n2)
    total, members, with_source = {}, {}, set()
    for p in net.prims:
        if p.kind == "I":
            with_source.update((find(p.n1), find(p.n2)))
    for j, k in enumerate(net.inductors):
        p = net.prims[k]
        a, b = find(p.n1), find(p.n2)
        if a == b:
            continue
        for node, sign in ((a, -1.0), (b, 1.0)):  # (the current flows n1 -> n2 through the inductor)
            total[node] = total.get(node, 0.0) + sign * x0[j]
            members.setdefault(node, []).append(p.name)
    scale = max(1.0, float(np.max(np.abs(x0[:len(net.inductors)]), initial=0.0)))
    bad = []
    for node, tot in total.items():
        if node not in with_source and abs(tot) > rtol * scale:
            bad += [m for m in members[node] if m not in bad]
    return bad


def _raise_kernel_error(status, ss, cache, fst, ist, net, controls=(), x0=None):
    t = fst[K.F_ERR_T]
    mask = int(ist[K.I_ERR_MASK])
    where = f"t = {t:.9g} s, configuration {ss.describe(mask)}"
    if status == K.ST_ERR_INTERRUPT:
        i = cache.masks.index(mask) if mask in cache.masks else -1
        c = int(ist[K.I_ERR_DEV])
        cfg = cache.data[i] if i >= 0 else None
        if cfg is not None and 0 <= c < len(cfg.cutset_names):
            el = cfg.cutset_names[c]
        else:
            el = cfg.cutset_text.split(", ") if cfg is not None else ["?"]
        ind = [e for e in el if e in {net.prims[k].name for k in net.inductors}]
        src = [e for e in el if e not in ind]
        what = []
        if ind:
            what.append(f"inductor(s) {', '.join(ind)}")
        if src:
            what.append(f"current source(s) {', '.join(src)}")
        whose = ' and '.join(what) or 'inductor(s) ?'
        if t == 0.0 and int(ist[K.I_STEP]) == 0 and src:  # nothing has switched yet
            raise SimulationError(f"{where}: the current of {whose} has no path at t = 0: the initial "
                                  "configuration is resolved with every gate low, before the controls' first gate "
                                  "edges, so a current source needs a path through diodes or passive elements")
        if t == 0.0 and int(ist[K.I_STEP]) == 0:  # nothing has switched yet
            bad = _x0_cutset_violations(net, x0) if x0 is not None else []
            if bad:  # a constraint of every configuration: the initial state is at fault
                raise ParameterError(f"x0: the initial currents of inductor(s) {', '.join(bad)} break a constraint "
                                     "that holds in every configuration (inductors in series, or on a star point "
                                     "without a return, carry one current between them): give them consistent "
                                     "currents")
            raise SimulationError(f"{where}: the initial current of {whose} has no path: the initial configuration "
                                  "is resolved with every gate low, before the controls' first gate edges, so an "
                                  "initial current must have a path through diodes (or be zero) even where a "
                                  "gate comes on at t = 0")
        raise SimulationError(f"{where}: switching interrupts the current of {whose} with no free-wheeling path")
    if status == K.ST_ERR_SHORT:
        i = cache.masks.index(mask)
        loop = cache.data[i].loop_text
        kinds = {net.prims[k].kind for k in (net.prim_by_name(nm) for nm in loop.split(", ")) if k >= 0}
        if "D" in kinds and not kinds & {"T", "SW"}:  # no gated device: an ideal diode closes the loop
            raise SimulationError(f"{where}: short circuit through {loop}: an ideal diode (R_on = 0) closes a loop "
                                  "of voltage sources / capacitors (e.g. a capacitor charged from a source through "
                                  "it), whose charge impulse pwlsim does not model: give the diode R_on > 0 "
                                  "(e.g. 1 mOhm)")
        raise SimulationError(f"{where}: short circuit (shoot-through) through {loop}")
    if status == K.ST_ERR_CHATTER:
        # a diode that closes a loop of voltage branches (forward-biased across a source or
        # a capacitor, nothing to limit its current) is turned off again and again: a short
        # (the kernel reports that configuration itself; its neighbours may be invalid
        # configurations an ordinary commutation visited, which say nothing here)
        for cand in (mask,):
            if cand in cache.masks:
                cfg = cache.data[cache.masks.index(cand)]
                if getattr(cfg, "invalid", False) and cfg.loop_text:
                    raise SimulationError(f"{where}: short circuit through {cfg.loop_text}: a device forward-biased "
                                          "across a voltage source or capacitor with nothing to limit its current "
                                          "(an ideal diode has R_on = 0)")
        raise SimulationError(f"{where}: diode chatter, no consistent switch configuration found "
                              "(devices keep switching at one instant)")
    if status == K.ST_ERR_FALLBACK:
        raise SimulationError(f"{where}: the configuration's state matrix is not diagonalisable "
                              "(defective: e.g. exactly critically damped); perturb a component value")
    if status == K.ST_ERR_QUEUE:
        b = int(ist[K.I_ERR_DEV])
        who = f"control block {b} ({type(controls[b]).__name__})" if 0 <= b < len(controls) else "a control block"
        raise SimulationError(f"t = {fst[K.F_T]:.9g} s: gate-edge queue overflow: {who} pushed more edges "
                              f"than the queue holds ({K.EDGE_QUEUE - 1}) before they were due")
    if status == K.ST_ERR_NONFINITE:
        raise SimulationError(f"{where}: the state became non-finite")
    if status == K.ST_ERR_STALL:
        d = int(ist[K.I_ERR_DEV])
        dev = f"; the last located crossing was of {ss.dev_names[d]}" if 0 <= d < ss.nd else ""
        # a device whose turn-on closes a loop of voltage branches (an ideal diode between
        # a capacitor and a source) keeps crossing and being refused: a short, said so
        other = mask ^ (1 << d) if 0 <= d < ss.nd else -1
        if other in cache.masks:
            cfg = cache.data[cache.masks.index(other)]
            if getattr(cfg, "invalid", False) and cfg.loop_text:
                raise SimulationError(f"{where}: short circuit through {cfg.loop_text}: {ss.dev_names[d]} turning "
                                      "on closes a loop of voltage sources / capacitors with nothing to limit its "
                                      "current (an ideal diode has R_on = 0): give it R_on > 0 (e.g. 1 mOhm)")
        raise SimulationError(f"{where}: the kernel stalled: more than the bound of sub-steps "
                              f"(settings max_substeps) inside one fixed step{dev}")
    if status == K.ST_ERR_BLOCK:
        raise SimulationError(f"control block {int(ist[K.I_ERR_DEV])} has an unknown kind")
    raise SimulationError(f"kernel returned unknown status {status}")  # pragma: no cover


def _energy_audit(ss, net, int_names, acc, x0, x1):
    """Energy balance: delivered by sources = dissipated + change in stored energy."""
    pr = net.prims
    a = dict(zip(int_names, acc))
    e_src = 0.0
    per_src = {}
    for k in net.sources:
        name = pr[k].name
        absorbed = sum(v for kk, v in a.items() if kk.startswith(f"int_p({name})#"))
        per_src[name] = -absorbed
        e_src += -absorbed
    e_diss = 0.0
    for k in net.resistors:
        e_diss += pr[k].value * a[f"int_i2({pr[k].name})"]
    for d, k in enumerate(ss.devs):
        p = pr[k]
        e_diss += p.R_s * a[f"int_i2({p.name})"] + p.V_f * a[f"int_i({p.name})"]
    # inductor series resistance: int i^2 from the device-independent state (Simpson on states)
    e_diss_L = 0.0
    nL = ss.nL
    e_st0 = 0.5 * np.sum(ss.L_vals * x0[:nL] ** 2) + 0.5 * np.sum(ss.C_vals * x0[nL:] ** 2)
    e_st1 = 0.5 * np.sum(ss.L_vals * x1[:nL] ** 2) + 0.5 * np.sum(ss.C_vals * x1[nL:] ** 2)
    for j, k in enumerate(net.inductors):
        key = f"int_i2({pr[k].name})"
        if key in a:
            e_diss_L += pr[k].R_s * a[key]
    e_diss += e_diss_L
    d_st = e_st1 - e_st0
    # scale: also the gross energy through the sources (a lossless circuit can
    # have source, dissipated and stored energy all near zero)
    gross = sum(abs(v) for v in per_src.values())
    if not all(math.isfinite(v) for v in (e_src, e_diss, d_st, gross)):
        raise SimulationError("the energy audit overflowed (energies beyond the float range): the circuit's "
                              "voltages or currents are too large; scale its values")
    # and the stored energy itself: a lossless tank exchanges its energy between L and C
    # with nothing through the sources (rounding of 1e-20 J was a residual of -1)
    scale = max(abs(e_src), abs(e_diss), abs(d_st), gross, abs(e_st0), abs(e_st1), 1e-30)
    return {
        "source_J": e_src,
        "per_source_J": per_src,
        "dissipated_J": e_diss,
        "stored_change_J": d_st,
        "residual_J": e_src - e_diss - d_st,
        "relative_residual": (e_src - e_diss - d_st) / scale,
    }
