"""The benchmarks' measuring protocol (benchmarks/_common.py, benchmarks/_worker.py).

The benchmark scripts are not part of the package, but the numbers issue 7 reports rest
on three of their helpers: the repeat rule of the timed rows, the window metrics
(fundamental amplitude and ripple RMS) and the dense accuracy measure used for the peers
and for pwlsim's sub-step records. These tests pin them against closed forms.
"""

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import _common as C  # noqa: E402
import _worker as W  # noqa: E402


def test_timed_repeats_stops_on_the_walls_it_reports():
    calls = []

    def run():
        calls.append(len(calls))
        return 0.3, len(calls) - 1

    walls, last = C.timed_repeats(run, min_repeats=3, min_total_s=1.0, inner_wall=True)
    # 3 x 0.3 s = 0.9 s < 1 s, so a fourth run; then 1.2 s >= 1 s
    assert walls == [0.3, 0.3, 0.3, 0.3]
    assert last == 3 and len(calls) == 4


def test_timed_repeats_keeps_min_repeats_for_long_runs():
    walls, last = C.timed_repeats(lambda: (2.0, "x"), min_repeats=3, min_total_s=1.0, inner_wall=True)
    assert walls == [2.0, 2.0, 2.0] and last == "x"


def test_timed_repeats_times_the_call_itself():
    walls, last = C.timed_repeats(lambda: 7, min_repeats=2, min_total_s=0.0)
    assert len(walls) == 2 and all(w > 0 for w in walls) and last == 7


@pytest.mark.parametrize("kw, match", [({"min_repeats": 0}, "min_repeats"), ({}, "wall")])
def test_timed_repeats_rejects_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        C.timed_repeats(lambda: (0.0, None), inner_wall=True, **kw)


def _reference(f1=50.0, A1=100.0, A_r=2.0, f_r=1000.0, grid=1e-7, periods=2):
    """A dense 'reference': fundamental A1 plus a ripple tone A_r at f_r (RMS A_r/sqrt(2))."""
    tb = periods / f1
    t = np.arange(0.0, tb + grid / 2, grid)
    y = A1 * np.cos(2 * np.pi * f1 * t + 0.3) + A_r * np.sin(2 * np.pi * f_r * t) + 5.0
    A, R = C.window_metrics(t, y, 0.0, tb, f1)
    return {"t": t, "y": y, "ta": 0.0, "tb": tb, "f1": f1, "A1": A, "rip": R}


def test_window_metrics_closed_form():
    ref = _reference()
    # DC offset removed, fundamental and ripple separated over whole periods
    assert ref["A1"] == pytest.approx(100.0, rel=1e-9)
    assert ref["rip"] == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-6)


def test_accuracy_dense_exact_record_has_no_error():
    ref = _reference()
    acc = W.accuracy_dense(ref["t"], ref["y"], ref)
    assert acc["i1_rel_err"] < 1e-12 and acc["ripple_rel_err"] < 1e-12 and acc["max_abs_err_A"] == 0.0


def test_accuracy_dense_measures_a_coarse_record():
    """A record sampled every 50 us misses the 1 kHz ripple's shape: the dense measure
    (linear interpolation onto the reference grid) sees it, as it would for a peer."""
    ref = _reference()
    tc = np.arange(0.0, ref["tb"] + 1e-12, 50e-6)
    yc = np.interp(tc, ref["t"], ref["y"])
    acc = W.accuracy_dense(tc, yc, ref)
    # linear interpolation between samples h apart lowers a tone's amplitude by about
    # (w h)^2 / 12: 0.82 % for the 1 kHz ripple, 2.06e-5 for the 50 Hz fundamental
    h = 50e-6
    assert acc["ripple_rel_err"] == pytest.approx((2 * math.pi * 1000.0 * h) ** 2 / 12, rel=0.05)
    assert acc["i1_rel_err"] == pytest.approx((2 * math.pi * 50.0 * h) ** 2 / 12, rel=0.05)


def test_accuracy_dense_takes_repeated_instants():
    """A sub-step record repeats the instant of an event (the values before and after);
    for a continuous probe both agree and the measure is unchanged."""
    ref = _reference()
    t = np.concatenate([ref["t"][:1000], ref["t"][999:]])
    y = np.concatenate([ref["y"][:1000], ref["y"][999:]])
    acc = W.accuracy_dense(t, y, ref)
    assert acc["i1_rel_err"] < 1e-12 and acc["max_abs_err_A"] == 0.0


def test_accuracy_dense_rejects_bad_records():
    ref = _reference()
    with pytest.raises(ValueError, match="non-decreasing"):
        W.accuracy_dense(ref["t"][::-1], ref["y"], ref)
    with pytest.raises(ValueError, match="does not cover"):
        W.accuracy_dense(ref["t"][: len(ref["t"]) // 2], ref["y"][: len(ref["t"]) // 2], ref)
