"""State-space compiler: netlist + switch configuration -> dx/dt = A x + B u, y = C x + D u.

Method (per configuration, built lazily and cached by the kernel's request):

1. States ``x = [i_L; v_C]``. The resistive network is formed with every inductor
   replaced by a current source ``i_L`` and every capacitor by a voltage source
   ``v_C``; a conducting device is its on-state model (``V_f`` in series with
   ``R_on``: a Norton stamp, or a voltage branch when ``R_on = 0``); a blocking
   device is an open circuit. Modified nodal analysis gives node voltages and
   voltage-branch currents as linear functions of ``x`` and ``u``.
2. **Floating parts.** Node groups joined to the rest only through inductors (the
   star point of windings, the battery side of the open-winding dual inverter, a
   switch node whose devices all block) have no resistive path to ground. Their
   KCL sum is a constraint on the inductor currents, ``K^T i_L = 0``; their
   potential ``phi`` is whatever keeps that constraint true at all times,
   ``K^T L^-1 v_L = 0``, solved exactly. The constrained directions of the state
   are projected out (``P``, an orthogonal projector onto ``null(K^T)``), so the
   independent states are ``P x``; the result names the constraints per
   configuration.
3. **Inconsistent configurations.** A configuration whose constraints the present
   state violates (a switch opening on an inductor current) is resolved by the
   kernel by turning on the devices that the interrupted current forward-biases
   (``cand``); with none, the run stops with an error naming the inductors. A
   configuration that closes a loop of voltage branches (capacitors, sources and
   ideal conducting devices) is marked invalid with the devices of the loop; the
   kernel turns off the diodes in it, or stops with a shoot-through error.
4. **Exact propagation.** ``A`` is diagonalised once, ``A = V diag(lam) V^-1``;
   every input is a complex exponential ``Re(U e^{s t})`` (DC: s = 0, sine:
   s = j*omega), for which the response over any sub-step tau is closed-form:
   ``x(tau) = Re V [e^{lam tau} V^-1 x0 + sum_k g(lam, s_k, tau) (V^-1 B)_k U_k]``,
   ``g = (e^{s tau} - e^{lam tau})/(s - lam)``. Sinusoidal sources thus cost no
   accuracy at any step. A configuration whose eigenvector matrix is
   ill-conditioned (a defective A, e.g. exactly critically damped) is flagged, and
   the kernel stops with an error naming it (perturb a component value): there is
   no matrix-exponential fallback.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from .._errors import CircuitError, SimulationError
from ..circuit._netlist import Netlist, parse_probe
from . import _diskcache

__all__ = ["StateSpaceModel", "ConfigData", "DEV_SW", "DEV_T", "DEV_D", "clear_build_cache"]

DEV_SW, DEV_T, DEV_D = 0, 1, 2
_DEV_KIND = {"SW": DEV_SW, "T": DEV_T, "D": DEV_D}

#: eigenvector condition number above which a configuration is refused as defective
COND_MAX = 1e9


#: built configurations of recently compiled models, by model fingerprint (netlist and
#: probes): a configuration is a pure function of them, so repeated runs of one
#: circuit (benchmarks, sweeps, drive cycles) build each configuration once per process
_MEMO_MODELS = 16
_MEMO_CONFIGS = 8192
_memo: OrderedDict = OrderedDict()
#: per model: configurations read from the on-disk cache (:mod:`._diskcache`) and not
#: yet requested, and the counts {"built", "loaded", "unsaved"} of this process
_disk: dict = {}
_counts: dict = {}


#: callables run by clear_build_cache (caches derived from built configurations)
_clear_hooks: list = []


def clear_build_cache():
    """Forget the configurations this process holds (built or read from disk).

    They are obtained again on demand: read from the on-disk cache when it has them
    (:mod:`pwlsim.statespace._diskcache`; ``PWLSIM_CACHE_DIR=off`` disables it), else
    built.
    """
    _memo.clear()
    _disk.clear()
    _counts.clear()
    for hook in _clear_hooks:
        hook()


# numpy's LAPACK for the small dense problems of a configuration build: scipy's
# bundled OpenBLAS was seen to take ~10 ms (instead of ~10 us) per tiny solve on a
# loaded machine (its thread pool), which made configuration builds dominate runs.
def _null_space(A):
    """Orthonormal basis of null(A) (as scipy.linalg.null_space, default rcond)."""
    A = np.atleast_2d(A)
    u, s, vh = np.linalg.svd(A, full_matrices=True)
    M, N = A.shape
    tol = (s.max() if s.size else 0.0) * max(M, N) * np.finfo(float).eps
    rank = int(np.sum(s > tol))
    return vh[rank:, :].conj().T


def _orth(A):
    """Orthonormal basis of range(A) (as scipy.linalg.orth, default rcond)."""
    u, s, vh = np.linalg.svd(A, full_matrices=False)
    M, N = A.shape
    tol = (s.max() if s.size else 0.0) * max(M, N) * np.finfo(float).eps
    rank = int(np.sum(s > tol))
    return u[:, :rank]


class ConfigData:
    """Matrices of one switch configuration (internal)."""

    __slots__ = (
        "mask", "A", "B", "C", "D", "P", "constrained", "Kx", "Ku", "cand", "invalid", "loop_mask",
        "loop_text", "lam", "V", "Vinv", "W", "fallback", "cutset_text", "cutset_names", "T",
        "kernel_lists",
        "_sparse",
    )

    # pickled (the on-disk configuration cache) without the memoised sparse output rows:
    # most of the bytes, and rebuilt on demand
    def __getstate__(self):
        return {k: getattr(self, k) for k in self.__slots__ if k != "_sparse" and hasattr(self, k)}

    def __setstate__(self, state):
        for k, v in state.items():
            setattr(self, k, v)
        self._sparse = None


class StateSpaceModel:
    """Compiles a :class:`~pwlsim.circuit.Netlist` into per-configuration state spaces.

    Parameters
    ----------
    netlist : Netlist
    probes : sequence of str
        Probe expressions; they become the first output rows.

    Attributes
    ----------
    n : int
        Number of states (inductor currents, then capacitor voltages).
    inputs : list of dict
        One entry per input column of ``B``: ``{"kind": "one"|"dc"|"sine"|"signal",
        "prim": index or -1, "group": frequency group, ...}``. Input 0 is the
        constant 1 that carries the devices' forward voltages.
    out_names : list of str
        Names of the output rows: probes, ``I(dev)`` for every device, ``V(dev)``
        for every device, ``I(res)`` for every resistor, then the source rows.
    """

    def __init__(self, netlist: Netlist, probes=()):
        self.net = netlist
        net = netlist
        self.nL = len(net.inductors)
        self.nC = len(net.capacitors)
        self.n = self.nL + self.nC
        self.nN = len(net.nodes)
        self.devs = list(net.devices)
        self.nd = len(self.devs)
        pr = net.prims
        self.dev_kind = np.array([_DEV_KIND[pr[k].kind] for k in self.devs], dtype=np.int64)
        self.dev_gate = np.array([net.gates.index(pr[k].gate) if pr[k].gate else -1 for k in self.devs], dtype=np.int64)
        self.dev_Vf = np.array([pr[k].V_f for k in self.devs], dtype=np.float64)
        self.dev_Ron = np.array([pr[k].R_s for k in self.devs], dtype=np.float64)
        self.dev_names = [pr[k].name for k in self.devs]
        self.L_vals = np.array([pr[k].value for k in net.inductors])
        self.L_R = np.array([pr[k].R_s for k in net.inductors])
        self.C_vals = np.array([pr[k].value for k in net.capacitors])

        # ---- inputs: constant 1, then per source one DC/signal column, plus one
        # column per sine source (same B column, a complex exponential input).
        self.inputs = [{"kind": "one", "prim": -1, "group": 0, "value": 1.0, "amp": 0.0, "omega": 0.0, "phase": 0.0}]
        self.src_cols = {}
        omegas = []
        for k in net.sources:
            p = pr[k]
            cols = []
            if p.waveform == "signal":
                cols.append(len(self.inputs))
                self.inputs.append({"kind": "signal", "prim": k, "group": 0, "value": p.value, "signal": net.signals.index(p.signal),
                                    "amp": 0.0, "omega": 0.0, "phase": 0.0})
            elif p.waveform != "sine" or p.value != 0.0:
                # (a sine without a DC offset has no DC column: an input that is zero
                # throughout would cost every loop over the inputs, for terms that are 0)
                cols.append(len(self.inputs))
                self.inputs.append({"kind": "dc", "prim": k, "group": 0, "value": p.value, "amp": 0.0, "omega": 0.0, "phase": 0.0})
            if p.waveform == "sine" and p.speed_signal:
                # speed-driven sine (back-EMF): one frequency group per speed signal
                w = 2 * np.pi * p.frequency
                key = ("speed", p.speed_signal)
                if key not in omegas:
                    omegas.append(key)
                cols.append(len(self.inputs))
                self.inputs.append({"kind": "speed_sine", "prim": k, "group": 1 + omegas.index(key), "value": 0.0,
                                    "amp": p.amplitude, "omega": w, "phase": p.phase,
                                    "signal": net.signals.index(p.speed_signal)})
            elif p.waveform == "sine":
                w = 2 * np.pi * p.frequency
                if w not in omegas:
                    omegas.append(w)
                cols.append(len(self.inputs))
                self.inputs.append({"kind": "sine", "prim": k, "group": 1 + omegas.index(w), "value": 0.0,
                                    "amp": p.amplitude, "omega": w, "phase": p.phase})
            self.src_cols[k] = cols
        self.m = len(self.inputs)
        self.group_omega = [0.0] + [w if not isinstance(w, tuple) else 0.0 for w in omegas]
        for d in self.inputs:
            if d["kind"] == "speed_sine":
                self.group_omega[d["group"]] = d["omega"]

        # ---- output rows
        self.probes = list(probes)
        self.out_names = list(self.probes)
        self.row_dev_i = len(self.out_names)
        self.out_names += [f"I({n})" for n in self.dev_names]
        self.row_dev_v = len(self.out_names)
        self.out_names += [f"V({n})" for n in self.dev_names]
        self.row_res = len(self.out_names)
        self.out_names += [f"I({pr[k].name})" for k in net.resistors]
        self.row_src = len(self.out_names)
        # for V sources: branch current; for I sources: voltage across
        self.out_names += [(f"I({pr[k].name})" if pr[k].kind == "V" else f"V({pr[k].name})") for k in net.sources]
        self.n_out = len(self.out_names)
        self._probe_parsed = [parse_probe(p) for p in self.probes]
        self.max_nc = max(1, self.nN)  # bound on floating constraints
        h = hashlib.sha256()
        for item in (net.ground, net.nodes, net.prims, net.gates, net.signals, self.probes):
            h.update(repr(item).encode())
            h.update(b"\0")
        #: identifies the model: configurations of equal fingerprints are equal
        self.fingerprint = h.hexdigest()

    # ------------------------------------------------------------------ build
    def build(self, mask: int) -> ConfigData:
        """The matrices of configuration ``mask`` (bit d set: device d conducts).

        Built on first request and kept for the process (see :func:`clear_build_cache`);
        the returned object must not be modified.
        """
        fp = self.fingerprint
        memo = _memo.get(fp)
        if memo is None:
            memo = _memo[fp] = {}
            _disk[fp] = _diskcache.load(fp)
            _counts[fp] = {"built": 0, "loaded": 0, "unsaved": 0}
            while len(_memo) > _MEMO_MODELS:
                old, _ = _memo.popitem(last=False)
                _disk.pop(old, None)
                _counts.pop(old, None)
        else:
            _memo.move_to_end(fp)
        mask = int(mask)
        cfg = memo.get(mask)
        if cfg is None:
            disk = _disk[fp]
            cfg = disk.get(mask)
            if cfg is not None:
                _counts[fp]["loaded"] += 1
                if len(memo) < _MEMO_CONFIGS:
                    memo[mask] = cfg
                    del disk[mask]
            else:
                # (overflow in the matrices of absurd component values is reported by the
                # finiteness check in _diagonalize, naming them, not as numpy warnings)
                with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                    cfg = self._build(mask)
                _counts[fp]["built"] += 1
                _counts[fp]["unsaved"] += 1
                if len(memo) < _MEMO_CONFIGS:
                    memo[mask] = cfg
        return cfg

    def build_counts(self):
        """``(built, loaded)``: configurations of this model built, and read from the
        on-disk cache, by this process so far (since :func:`clear_build_cache`)."""
        c = _counts.get(self.fingerprint)
        return (0, 0) if c is None else (c["built"], c["loaded"])

    def save_configurations(self):
        """Write this model's configurations to the on-disk cache if this process built
        any since the last write (:mod:`pwlsim.statespace._diskcache`); True if written."""
        fp = self.fingerprint
        c = _counts.get(fp)
        if c is None or c["unsaved"] == 0:
            return False
        configs = dict(_disk.get(fp, {}))
        configs.update(_memo.get(fp, {}))
        ok = _diskcache.save(fp, configs)
        if ok:
            c["unsaved"] = 0
        return ok

    def _build(self, mask: int) -> ConfigData:
        net, pr = self.net, self.net.prims
        nN, n, m, nL = self.nN, self.n, self.m, self.nL
        idx = net.node_index
        cfg = ConfigData()
        cfg.mask = int(mask)
        cfg.kernel_lists = None
        cfg._sparse = None
        on = [(mask >> d) & 1 == 1 for d in range(self.nd)]

        # --- union-find over resistive branches to find floating groups,
        #     and over voltage branches to find loops
        parent = list(range(nN))

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        vparent = list(range(nN))

        def vfind(a):
            while vparent[a] != a:
                vparent[a] = vparent[vparent[a]]
                a = vparent[a]
            return a

        vadj = {}
        vbranches = []  # (prim index, n1, n2, kind, dev index or -1)
        cfg.invalid = False
        cfg.loop_mask = 0
        cfg.loop_text = ""
        dev_of = {k: d for d, k in enumerate(self.devs)}
        for k, p in enumerate(pr):
            a, b = idx[p.n1], idx[p.n2]
            conducting = p.kind in ("R", "C", "V") or (p.kind in ("SW", "T", "D") and on[dev_of[k]])
            if conducting:
                ra, rb = find(a), find(b)
                if ra != rb:
                    parent[ra] = rb
            is_vb = p.kind in ("C", "V") or (p.kind in ("SW", "T", "D") and on[dev_of[k]] and p.R_s == 0.0)
            if is_vb:
                ra, rb = vfind(a), vfind(b)
                if ra == rb and not cfg.invalid:
                    names = Netlist._path(vadj, a, b) + [p.name]
                    cfg.invalid = True
                    cfg.loop_text = ", ".join(names)
                    for nm in names:
                        kk = net.prim_by_name(nm)
                        if kk in dev_of:
                            cfg.loop_mask |= 1 << dev_of[kk]
                    if k in dev_of:
                        cfg.loop_mask |= 1 << dev_of[k]
                else:
                    vparent[ra] = rb
                    vadj.setdefault(a, []).append((b, p.name))
                    vadj.setdefault(b, []).append((a, p.name))
                    vbranches.append((k, a, b, p.kind, dev_of.get(k, -1)))
        cfg.cutset_text = ""
        cfg.cutset_names = []
        if cfg.invalid:
            self._empty(cfg)
            return cfg

        groups = {}
        for i in range(nN):
            groups.setdefault(find(i), []).append(i)
        g0 = find(0)
        floating = [nodes for r, nodes in groups.items() if r != g0]
        floating.sort(key=lambda g: g[0])
        nF = len(floating)
        S = np.zeros((nN, nF))
        for c, nodes in enumerate(floating):
            S[nodes, c] = 1.0
        refs = {nodes[0]: c for c, nodes in enumerate(floating)}

        # --- MNA: unknowns = node voltages 1..nN-1, voltage-branch currents
        nvb = len(vbranches)
        nw = (nN - 1) + nvb
        M = np.zeros((nw, nw))
        Nx = np.zeros((nw, n))
        Qu = np.zeros((nw, m))

        def row(node):
            return node - 1  # ground has no row

        def stamp_g(a, b, G):
            if a:
                M[row(a), row(a)] += G
            if b:
                M[row(b), row(b)] += G
            if a and b:
                M[row(a), row(b)] -= G
                M[row(b), row(a)] -= G

        # inductor and current-source injections (leaving n1, entering n2)
        for j, k in enumerate(net.inductors):
            a, b = idx[pr[k].n1], idx[pr[k].n2]
            if a:
                Nx[row(a), j] -= 1.0
            if b:
                Nx[row(b), j] += 1.0
        for k in net.sources:
            p = pr[k]
            if p.kind != "I":
                continue
            a, b = idx[p.n1], idx[p.n2]
            for col in self.src_cols[k]:
                if a:
                    Qu[row(a), col] -= 1.0
                if b:
                    Qu[row(b), col] += 1.0
        for k, p in enumerate(pr):
            a, b = idx[p.n1], idx[p.n2]
            if p.kind == "R":
                stamp_g(a, b, 1.0 / p.value)
            elif p.kind in ("SW", "T", "D") and on[dev_of[k]] and p.R_s > 0.0:
                G = 1.0 / p.R_s
                stamp_g(a, b, G)
                if a:
                    Qu[row(a), 0] += G * p.V_f
                if b:
                    Qu[row(b), 0] -= G * p.V_f
        for jb, (k, a, b, kind, d) in enumerate(vbranches):
            col = (nN - 1) + jb
            if a:
                M[row(a), col] += 1.0
                M[col, row(a)] = 1.0
            if b:
                M[row(b), col] -= 1.0
                M[col, row(b)] = -1.0
            if kind == "V":
                for c in self.src_cols[k]:
                    Qu[col, c] = 1.0
            elif kind == "C":
                Nx[col, nL + net.capacitors.index(k)] = 1.0
            else:
                Qu[col, 0] = pr[k].V_f
        # floating groups: the reference node's KCL row becomes v_ref = 0
        for ref in refs:
            r = row(ref)
            M[r, :] = 0.0
            M[r, r] = 1.0
            Nx[r, :] = 0.0
            Qu[r, :] = 0.0
        try:
            if not np.all(np.isfinite(M)):
                raise ValueError("non-finite network matrix")
            sol = np.linalg.solve(M, np.hstack([Nx, Qu]))
            Wx, Wu = sol[:, :n], sol[:, n:]
        except (ValueError, np.linalg.LinAlgError) as exc:  # pragma: no cover
            raise SimulationError(f"configuration {self.describe(mask)}: singular network ({exc})") from None
        if not (np.all(np.isfinite(Wx)) and np.all(np.isfinite(Wu))) or np.linalg.cond(M) > 1e14:
            raise SimulationError(f"configuration {self.describe(mask)}: singular network equations"
                                  f"{self._resistance_span()}")

        # node voltages (ground row 0) as linear maps
        V0x = np.zeros((nN, n))
        V0u = np.zeros((nN, m))
        V0x[1:] = Wx[: nN - 1]
        V0u[1:] = Wu[: nN - 1]

        # --- inductor-cutset constraints and floating potentials
        AL = np.zeros((nN, nL))
        for j, k in enumerate(net.inductors):
            AL[idx[pr[k].n1], j] += 1.0
            AL[idx[pr[k].n2], j] -= 1.0
        AI = np.zeros((nN, m))
        for k in net.sources:
            p = pr[k]
            if p.kind == "I":
                for col in self.src_cols[k]:
                    AI[idx[p.n1], col] += 1.0
                    AI[idx[p.n2], col] -= 1.0
        K = AL.T @ S  # nL x nF
        KI = AI.T @ S  # m x nF
        active = [c for c in range(nF) if np.any(K[:, c] != 0) or np.any(KI[:, c] != 0)]
        Linv = 1.0 / self.L_vals if nL else np.zeros(0)
        Rmat = np.zeros((nL, n))
        Rmat[np.arange(nL), np.arange(nL)] = self.L_R
        Vx, Vu = V0x.copy(), V0u.copy()
        if active:
            Ka = K[:, active]
            KIa = KI[:, active]
            for ci, c in enumerate(active):
                if np.any(KIa[:, ci] != 0) and np.any(Ka[:, ci] != 0):
                    srcs = [pr[k].name for k in net.sources if pr[k].kind == "I"]
                    raise SimulationError(
                        f"configuration {self.describe(mask)}: current source(s) {srcs} in a cutset with inductors"
                    )
            Z = Ka.T @ (Linv[:, None] * Ka)
            Zp = np.linalg.pinv(Z)
            vLx = AL.T @ V0x - Rmat
            vLu = AL.T @ V0u
            phix = -Zp @ (Ka.T @ (Linv[:, None] * vLx))
            phiu = -Zp @ (Ka.T @ (Linv[:, None] * vLu))
            Sa = S[:, active]
            Vx = V0x + Sa @ phix
            Vu = V0u + Sa @ phiu
            nc = len(active)
            cfg.Kx = np.zeros((nc, n))
            cfg.Kx[:, :nL] = Ka.T
            cfg.Ku = KIa.T.copy()
            cand = np.zeros((nc, self.nd), dtype=np.int64)
            for ci, c in enumerate(active):
                inside = set(floating[c])
                for d, k in enumerate(self.devs):
                    p = pr[k]
                    if on[d]:
                        continue
                    a_in, b_in = idx[p.n1] in inside, idx[p.n2] in inside
                    if b_in and not a_in:
                        cand[ci, d] = 1  # residual > 0 (current leaving): cathode inside turns on
                    elif a_in and not b_in:
                        cand[ci, d] = -1
            cfg.cand = cand
            names = [pr[net.inductors[j]].name for j in range(nL) if np.any(Ka[j] != 0)]
            cfg.cutset_text = ", ".join(names)
            isrc = [k for k in net.sources if pr[k].kind == "I"]
            cfg.cutset_names = []
            for ci in range(nc):
                el = [pr[net.inductors[j]].name for j in range(nL) if Ka[j, ci] != 0]
                el += [pr[k].name for k in isrc if np.any(KIa[self.src_cols[k], ci] != 0)]
                cfg.cutset_names.append(el)
        else:
            cfg.Kx = np.zeros((0, n))
            cfg.Ku = np.zeros((0, m))
            cfg.cand = np.zeros((0, self.nd), dtype=np.int64)
            cfg.cutset_names = []

        # --- dynamics
        A = np.zeros((n, n))
        B = np.zeros((n, m))
        if nL:
            A[:nL] = Linv[:, None] * (AL.T @ Vx - Rmat)
            B[:nL] = Linv[:, None] * (AL.T @ Vu)
        vb_col = {k: (nN - 1) + jb for jb, (k, a, b, kind, d) in enumerate(vbranches)}
        for jc, k in enumerate(net.capacitors):
            A[nL + jc] = Wx[vb_col[k]] / self.C_vals[jc]
            B[nL + jc] = Wu[vb_col[k]] / self.C_vals[jc]
        if cfg.Kx.shape[0]:
            T = _null_space(cfg.Kx)
            P = T @ T.T
            cfg.constrained = True
        else:
            T = np.eye(n)
            P = np.eye(n)
            cfg.constrained = False
        A = A @ P
        cfg.T = T
        cfg.A, cfg.B, cfg.P = A, B, P

        # --- outputs
        C = np.zeros((self.n_out, n))
        D = np.zeros((self.n_out, m))

        def vdiff(a, b):
            return Vx[a] - Vx[b], Vu[a] - Vu[b]

        def branch_current(k):
            """Current of primitive k (n1 -> n2) as (cx, du)."""
            p = pr[k]
            a, b = idx[p.n1], idx[p.n2]
            if p.kind == "L":
                cx = np.zeros(n)
                cx[net.inductors.index(k)] = 1.0
                return cx, np.zeros(m)
            if p.kind == "R":
                vx, vu = vdiff(a, b)
                return vx / p.value, vu / p.value
            if p.kind == "I":
                cx = np.zeros(n)
                du = np.zeros(m)
                du[self.src_cols[k]] = 1.0
                return cx, du
            if k in vb_col:
                return Wx[vb_col[k]].copy(), Wu[vb_col[k]].copy()
            if p.kind in ("SW", "T", "D"):
                d = dev_of[k]
                if not on[d]:
                    return np.zeros(n), np.zeros(m)
                vx, vu = vdiff(a, b)
                G = 1.0 / p.R_s
                du = vu * G
                du[0] -= G * p.V_f
                return vx * G, du
            raise AssertionError(p.kind)  # pragma: no cover

        for r, (kind, args) in enumerate(self._probe_parsed):
            if kind == "V":
                a = idx[args[0]]
                b = idx[args[1]] if len(args) > 1 else 0
                C[r], D[r] = vdiff(a, b)
            else:
                C[r], D[r] = branch_current(net.resolve_element(args[0]))
        for d, k in enumerate(self.devs):
            C[self.row_dev_i + d], D[self.row_dev_i + d] = branch_current(k)
            a, b = idx[pr[k].n1], idx[pr[k].n2]
            C[self.row_dev_v + d], D[self.row_dev_v + d] = vdiff(a, b)
        for j, k in enumerate(net.resistors):
            C[self.row_res + j], D[self.row_res + j] = branch_current(k)
        for j, k in enumerate(net.sources):
            p = pr[k]
            if p.kind == "V":
                C[self.row_src + j], D[self.row_src + j] = branch_current(k)
            else:
                C[self.row_src + j], D[self.row_src + j] = vdiff(idx[p.n1], idx[p.n2])
        # outputs are evaluated on projected states
        cfg.C = C @ P
        cfg.D = D
        self._diagonalize(cfg)
        return cfg

    def _empty(self, cfg):
        n, m = self.n, self.m
        cfg.T = np.eye(n)
        cfg.A = np.zeros((n, n))
        cfg.B = np.zeros((n, m))
        cfg.P = np.eye(n)
        cfg.C = np.zeros((self.n_out, n))
        cfg.D = np.zeros((self.n_out, m))
        cfg.constrained = False
        cfg.Kx = np.zeros((0, n))
        cfg.Ku = np.zeros((0, m))
        cfg.cand = np.zeros((0, self.nd), dtype=np.int64)
        cfg.lam = np.zeros(n, complex)
        cfg.V = np.eye(n, dtype=complex)
        cfg.Vinv = np.eye(n, dtype=complex)
        cfg.W = np.zeros((n, m), complex)
        cfg.fallback = False

    def _diagonalize(self, cfg):
        """Eigendecomposition used by the kernel's exact propagator.

        In a constrained configuration (inductor cutsets) the decomposition is done
        in the independent coordinates ``z = T^T x`` (``T`` an orthonormal basis of
        ``null(Kx)``), and the constrained directions ``N`` (orthonormal basis of
        ``range(Kx^T)``) are appended with eigenvalue 0 and no input. Diagonalising
        the projected ``A P`` directly instead gives a multiple eigenvalue 0 (one
        per constraint) whose computed eigenvectors can coincide -- e.g. a star-
        connected RL load with one leg blocking -- and the configuration would be
        rejected as defective although it is not.
        """
        n = self.n
        if n == 0:
            cfg.lam = np.zeros(0, complex)
            cfg.V = np.zeros((0, 0), complex)
            cfg.Vinv = np.zeros((0, 0), complex)
            cfg.W = np.zeros((0, self.m), complex)
            cfg.fallback = False
            return
        if cfg.constrained:
            T = _null_space(cfg.Kx)
            N = _orth(cfg.Kx.T)
        else:
            T = np.eye(n)
            N = np.zeros((n, 0))
        r = T.shape[1]
        if not (np.all(np.isfinite(cfg.A)) and np.all(np.isfinite(cfg.B))):
            raise CircuitError(f"configuration {self.describe(cfg.mask)}: the state equations are not finite in double "
                               f"precision; component values out of range: {self._extreme_values() or 'none found'}")
        lam_r, V_r = np.linalg.eig(T.T @ cfg.A @ T) if r else (np.zeros(0), np.zeros((0, 0)))
        cond = np.linalg.cond(V_r) if r else 1.0
        cfg.fallback = not np.isfinite(cond) or cond > COND_MAX or T.shape[1] + N.shape[1] != n
        if cfg.fallback:
            cfg.lam = np.zeros(n, complex)
            cfg.V = np.eye(n, dtype=complex)
            cfg.Vinv = np.eye(n, dtype=complex)
            cfg.W = np.zeros((n, self.m), complex)
            return
        Vinv_r = np.linalg.inv(V_r) if r else np.zeros((0, 0))
        cfg.lam = np.concatenate([lam_r, np.zeros(n - r)]).astype(complex)
        cfg.V = np.hstack([T @ V_r, N]).astype(complex)
        cfg.Vinv = np.vstack([Vinv_r @ T.T, N.T]).astype(complex)
        W = np.zeros((n, self.m), complex)
        W[:r] = Vinv_r @ (T.T @ cfg.B)
        cfg.W = W

    def _extreme_values(self):
        """The elements whose R, L, C or series resistance lie outside [1e-100, 1e100] (zero excepted)."""
        out = []
        for p in self.net.prims:
            for attr, unit in (("value", {"R": "ohm", "L": "H", "C": "F"}.get(p.kind)), ("R_s", "ohm")):
                v = getattr(p, attr, 0.0)
                if unit and v and not (1e-100 <= abs(v) <= 1e100):
                    out.append(f"{p.name} {attr if attr == 'R_s' else p.kind} = {v:g} {unit}")
        return ", ".join(out)

    def _resistance_span(self) -> str:
        """The extreme resistances (resistors, ESR, on-resistances) for a singular network's message."""
        vals = []
        for p in self.net.prims:
            if p.kind == "R":
                vals.append((p.value, p.name))
            elif p.R_s > 0.0:
                vals.append((p.R_s, f"{p.name} (series / on-resistance)"))
        if len(vals) < 1:
            return ""
        (r_lo, n_lo), (r_hi, n_hi) = min(vals), max(vals)
        if r_hi <= 1e12 * r_lo and r_lo >= 1e-9:
            return " (a loop of zero-ohm branches, or values too far apart for double precision)"
        return (f": the resistances span {n_lo} = {r_lo:g} Ohm to {n_hi} = {r_hi:g} Ohm, too far apart for "
                "double precision")

    def describe(self, mask):
        on = [self.dev_names[d] for d in range(self.nd) if (mask >> d) & 1]
        return "{" + ", ".join(on) + "}" if on else "{all devices blocking}"
