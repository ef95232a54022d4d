#!/usr/bin/env python
"""Bit-for-bit A/B of two checkouts: every array of short R1 / R2 / R3 runs.

    PYTHONPATH=<checkout A>/src python benchmarks/identity.py dump A.npz [--specialise]
    PYTHONPATH=<checkout B>/src python benchmarks/identity.py dump B.npz [--specialise]
    python benchmarks/identity.py compare A.npz B.npz [--ignore-zero-integrals]

``dump`` runs R1 (0.02 s at 50 us without the integrals and at 1 us with them), R2 and
R3 (the closed-loop drivetrains at the 50 kW point, 0.05 s at 25 us, loss integrals on),
with the general kernel and, with ``--specialise``, with the kernel specialised to each
structure too, and saves every array of each result (samples, events, their
configurations, integrals, final state) and every number of its ``stats`` and
``energy`` (but the wall time) to one ``.npz``. ``compare`` prints the entries that
differ in shape, type or any bit, and exits non-zero if one does.

``--ignore-zero-integrals`` compares the integrals without their channels that are zero
throughout, for a change that removes such channels (session 16: a sine source without
a DC offset lost its DC input column, whose power channel ``int_p(src)#col`` was zero);
every other channel, in order, and every other array must still be equal bit for bit.

A kernel change meant to change no result (issue 7's speed work) is checked with it
before its instruction counts are worth anything. Give each checkout its own
``NUMBA_CACHE_DIR``; ``PWLSIM_CACHE_DIR=off`` builds every configuration in the run.
"""

from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402


def _arrays(tag, r, out):
    for k in ("t", "signals", "integrals", "events", "event_config", "final_state"):
        v = getattr(r, k, None)
        if isinstance(v, np.ndarray):
            out[f"{tag}.{k}"] = v
    for d in ("stats", "energy"):
        for k, v in (getattr(r, d, None) or {}).items():
            if k == "wall_time_s":
                continue
            if isinstance(v, (int, float, np.integer, np.floating)) or isinstance(v, np.ndarray):
                out[f"{tag}.{d}.{k}"] = np.asarray(v)


def dump(path, specialise):
    import _common as C
    from pwlsim import simulate
    from pwlsim.scenario import load_scenario
    from pwlsim.studies import build_conventional, build_dual_inverter

    out = {}
    sc = load_scenario()
    for spec in ([False, True] if specialise else [False]):
        c, ctl, pr, x0, _f1 = C.build("R1")
        for dt, integ in ((5e-5, False), (1e-6, True)):
            r = simulate(c, t_end=0.02, dt=dt, controls=ctl, probes=pr, x0=x0,
                         settings={"integrals": integ, "specialise": spec})
            _arrays(f"R1.dt={dt}.integrals={integ}.specialise={spec}", r, out)
        for name, build in (("R2", build_conventional), ("R3", build_dual_inverter)):
            s = build(sc)
            r = simulate(s.circuit, t_end=0.05, dt=25e-6, controls=s.controls, probes=[s.v_phase_probe],
                         settings={"specialise": spec})
            _arrays(f"{name}.specialise={spec}", r, out)
    np.savez(path, **out)
    print(f"{len(out)} entries -> {path}")


def _nonzero_columns(v):
    """The integral columns (channels) that are not zero throughout, and how many were."""
    keep = np.any(v != 0.0, axis=0)
    return v[:, keep], int(np.count_nonzero(~keep))


def compare(pa, pb, ignore_zero_integrals=False):
    a, b = np.load(pa), np.load(pb)
    ka, kb = set(a.files), set(b.files)
    bad = sorted(ka ^ kb)
    for k in bad:
        print(f"only in {'A' if k in ka else 'B'}: {k}")
    for k in sorted(ka & kb):
        x, y = a[k], b[k]
        if ignore_zero_integrals and k.endswith(".integrals") and x.ndim == 2 and y.ndim == 2:
            # a change that removes channels zero throughout (the DC input of a sine
            # source without offset): the other channels must be equal, bit for bit
            (x, zx), (y, zy) = _nonzero_columns(x), _nonzero_columns(y)
            if zx != zy:
                print(f"zero channels: {k} {zx} / {zy}")
        if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
            bad.append(k)
            print(f"differs: {k} {x.dtype}{x.shape} / {y.dtype}{y.shape}")
    print(f"{len(ka & kb)} entries compared, {len(bad)} differ")
    return 1 if bad else 0


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("out")
    d.add_argument("--specialise", action="store_true")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--ignore-zero-integrals", action="store_true",
                   help="compare the integrals without their channels that are zero throughout")
    a = ap.parse_args()
    if a.cmd == "dump":
        dump(a.out, a.specialise)
        return 0
    return compare(a.a, a.b, a.ignore_zero_integrals)


if __name__ == "__main__":
    sys.exit(main())
