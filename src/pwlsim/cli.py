"""Command-line interface: ``pwlsim simulate | info | demo | ... | cache``.

Bad input prints one line ``pwlsim: error: ...`` and exits with code 2, writing no
output file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import threading
import warnings

from ._atomic import check_output_file, savefig_atomic, write_text_atomic
from ._errors import Interrupted, PwlsimError

__all__ = ["main"]


def _float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be finite and > 0: {text!r}")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        sys.stderr.write(f"pwlsim: error: {message}\n")
        raise SystemExit(2)


def _parser():
    p = _Parser(prog="pwlsim", description="Piecewise-linear switched-circuit simulator for EV drivetrains.")
    from . import __version__

    p.add_argument("--version", action="version", version=f"pwlsim {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="simulate a circuit file and write an HDF5 result")
    s.add_argument("circuit", help="circuit file (TOML)")
    s.add_argument("--t-end", type=_float, help="end time [s] (default: the file's [simulation] t_end)")
    s.add_argument("--dt", type=_float, help="fixed step [s] (default: the file's [simulation] dt)")
    s.add_argument("--probe", action="append", default=None, help="quantity to record, e.g. 'I(L1)' (repeatable)")
    s.add_argument("--decimation", type=int, default=None, help="record every n-th step")
    s.add_argument("--specialise", action="store_true",
                   help="kernel compiled for this circuit's structure: bit-identical, 11-22 %% less time, "
                        "25-40 s to compile the first time (cached)")
    s.add_argument("--out", required=True, help="result file (HDF5)")
    s.add_argument("--json", action="store_true", help="print a machine-readable summary")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")

    i = sub.add_parser("info", help="summarise a result file")
    i.add_argument("file")
    i.add_argument("--json", action="store_true")

    for name, helptext in (("fig5", "Fig. 5: phase voltage and current of both drivetrains at 50 kW (closed loop)"),
                           ("fig6", "Fig. 6: analytic vs simulated losses of both drivetrains at 50 kW (closed loop)"),
                           ("table4", "Table 4: drive-cycle energy efficiencies (analytic tier; --tier loss_map or switching)"),
                           ("fig7", "Fig. 7: drivetrain loss power over both drive cycles (analytic tier)")):
        f = sub.add_parser(name, help=helptext)
        f.add_argument("--out", default="out", help="output directory (default: out)")
        f.add_argument("--scenario", default=None, help="scenario file (default: the bundled paper scenario)")
        f.add_argument("--json", action="store_true", help="print the JSON result")
    sub.choices["table4"].add_argument("--tier", choices=("analytic", "loss_map", "switching"), default="analytic",
                                       help="analytic (a), or loss maps from the switching simulator (b) beside it, "
                                            "or switching: both drivetrains over both whole cycles at switching "
                                            "level, in parallel (minutes; table4_switching.json/.md)")
    sub.choices["table4"].add_argument("--scheduler", default=None, metavar="ADDRESS",
                                       help="dask scheduler for --tier loss_map or switching (default: local "
                                            "2-process cluster; 'synchronous': one run after the other here)")
    sub.choices["table4"].add_argument("--t-end", type=_float, default=None,
                                       help="--tier switching: simulate only the first T seconds of each cycle")
    sub.choices["table4"].add_argument("--dt", type=_float, default=None,
                                       help="--tier switching: kernel step [s] (default 25e-6)")

    cs = sub.add_parser("cycle-switching", help="a drive cycle at switching level, closed loop "
                                                 "(issue 7 R4; the whole HWFET takes minutes)")
    cs.add_argument("cycle", choices=("highway", "urban"))
    cs.add_argument("--system", choices=("conventional", "dual_inverter"), default="conventional",
                    help="drivetrain (default: conventional)")
    cs.add_argument("--t-end", type=_float, default=None, help="simulate only the first T seconds")
    cs.add_argument("--dt", type=_float, default=25e-6, help="kernel step [s] (default 25e-6)")
    sp = cs.add_mutually_exclusive_group()
    sp.add_argument("--specialise", dest="specialise", action="store_true", default=None,
                    help="kernel compiled for the drivetrain's structure: bit-identical, 11-18 %% less time, "
                         "25-40 s to compile the first time (cached); default: on from 600 s of simulated time")
    sp.add_argument("--no-specialise", dest="specialise", action="store_false",
                    help="the general kernel, whatever the length")
    cs.set_defaults(specialise=None)
    cs.add_argument("--out", default="out", help="output directory (default: out)")
    cs.add_argument("--scenario", default=None, help="scenario file (default: the bundled paper scenario)")
    cs.add_argument("--json", action="store_true", help="print the JSON result")

    rp = sub.add_parser("reproduce", help="every study of the paper and DIR/REPORT.md")
    rp.add_argument("--out", default="out", help="output directory (default: out)")
    rp.add_argument("--scenario", default=None, help="scenario file (default: the bundled paper scenario)")
    rp.add_argument("--quick", action="store_true", help="reduced settings (about 20 s after the first run's compilation)")

    e = sub.add_parser("export-spice", help="write an ngspice netlist of a circuit file (run: ngspice -b -r OUT.raw FILE.cir)")
    e.add_argument("circuit", help="circuit file (TOML)")
    e.add_argument("--t-end", type=_float, help="end time [s] (default: the file's [simulation] t_end)")
    e.add_argument("--dt-max", type=_float, required=True, help="maximum ngspice time step [s]")
    e.add_argument("--probe", action="append", default=None, help="quantity to sense, e.g. 'I(L1)' (repeatable)")
    e.add_argument("--out", required=True, help="netlist file (.cir)")

    d = sub.add_parser("demo", help="simulate a bundled circuit; write a result file and a plot")
    d.add_argument("--out", default="out", help="output directory (default: out)")
    d.add_argument("--json", action="store_true")

    k = sub.add_parser("cache", help="where the configuration cache is, its size; --clear empties it")
    k.add_argument("--clear", action="store_true", help="delete the cached configurations")
    k.add_argument("--json", action="store_true")
    return p


def _make_out_dir(path):
    """Create the output directory (and its parents); a one-line error if it cannot be."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise PwlsimError(f"cannot create the output directory {path!r}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise PwlsimError(f"the output directory {path!r} is not writable")


def _check_out_file(path, inputs=()):
    """An output file's directory must exist; the path must not be a directory, an
    existing file other than a regular one (a link, a FIFO, a device: the atomic rename
    would replace it), or one of the command's input files."""
    if not path or not os.path.basename(path):
        raise PwlsimError(f"--out {path!r}: give a file name")
    for inp in inputs:
        with contextlib.suppress(OSError):  # (a missing file is no input of this one)
            if os.path.samefile(path, inp):
                raise PwlsimError(f"--out {path!r} is the input file {inp!r}: give another name")
    if os.path.isdir(path):
        raise PwlsimError(f"--out {path!r} is a directory: give a file name")
    check_output_file(path)
    out_dir = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(out_dir):
        raise PwlsimError(f"output directory {out_dir!r} does not exist")


def _write_atomic(path, text):
    """Write a text file that appears under its name only when complete (an error names it)."""
    write_text_atomic(path, text)


def _finite_json(o):
    """The JSON tree with non-finite floats as null (JSON has no NaN or Infinity)."""
    if isinstance(o, dict):
        return {k: _finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_json(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _json(o):
    return json.dumps(_finite_json(json.loads(json.dumps(o, default=float))), allow_nan=False)


def _cmd_cache(a):
    from .statespace import _diskcache

    d = _diskcache.cache_dir()
    files = []
    if d is not None and os.path.isdir(d):
        files = [os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".pkl") and not f.startswith(".")]
    size = sum(os.path.getsize(f) for f in files)
    removed = 0
    if a.clear:
        for f in files:
            try:
                os.remove(f)
                removed += 1
            except OSError as exc:
                raise PwlsimError(f"configuration cache: cannot remove {f} ({exc.strerror})") from None
    info = {"directory": d, "enabled": d is not None, "models": len(files), "bytes": size, "removed": removed}
    # the specialised kernels beside it (settings specialise): generated modules and numba's cache of them
    kd = None if d is None else os.path.join(os.path.dirname(d), "kernels")
    kfiles = []
    if kd is not None and os.path.isdir(kd):
        for root, _dirs, names in os.walk(kd):
            kfiles += [os.path.join(root, f) for f in names if f.startswith("k_")]
    ksize = sum(os.path.getsize(f) for f in kfiles)
    kremoved = 0
    if a.clear:
        for f in kfiles:
            try:
                os.remove(f)
                kremoved += 1
            except OSError as exc:
                raise PwlsimError(f"kernel cache: cannot remove {f} ({exc.strerror})") from None
    info["kernels"] = {"directory": kd, "files": len(kfiles), "bytes": ksize, "removed": kremoved}
    if a.json:
        print(_json(info))
    elif d is None:
        print("configuration cache: off (PWLSIM_CACHE_DIR)")
    else:
        print(f"configuration cache: {d}: {len(files)} models, {size / 1e6:.1f} MB" + (f"; removed {removed}" if a.clear else ""))
        print(f"specialised kernels: {kd}: {len(kfiles)} files, {ksize / 1e6:.1f} MB"
              + (f"; removed {kremoved}" if a.clear else ""))
    return 0


def _cmd_simulate(a):
    from ._simulate import simulate
    from .circuit import load_circuit

    cf = load_circuit(a.circuit)
    t_end = a.t_end if a.t_end is not None else cf.simulation.get("t_end")
    dt = a.dt if a.dt is not None else cf.simulation.get("dt")
    if t_end is None or dt is None:
        raise PwlsimError(f"{a.circuit}: give --t-end and --dt (the file has no [simulation] defaults)")
    dec = a.decimation if a.decimation is not None else cf.simulation.get("decimation", 1)
    _check_out_file(a.out, inputs=(a.circuit,))
    res = simulate(cf.circuit, t_end=t_end, dt=dt, controls=cf.controls, probes=a.probe, decimation=dec,
                   out=a.out, keep=False, progress=not a.no_progress and sys.stderr.isatty(),
                   settings={"specialise": a.specialise})
    summ = res.summary()
    if a.json:
        print(_json(summ))
    else:
        st = res.stats
        print(f"{a.out}: {summ['t_end']:.6g} s simulated, {st['steps']} steps, {st['events']} events, "
              f"{st['configurations']} configurations, {st['wall_time_s']:.3f} s wall; "
              f"energy residual {res.energy['relative_residual']:.2e}")
    return 0


def _cmd_info(a):
    from .result import load_result

    r = load_result(a.file)
    s = r.summary()
    s["integrals"] = len(r.integral_names)
    if a.json:
        print(_json(s))
    else:
        print(f"{a.file}: circuit {s['circuit']!r}, pwlsim {r.meta.get('pwlsim_version')}")
        print(f"  {s['samples']} samples to t = {s['t_end']:.6g} s; probes: {', '.join(s['probes'])}")
        print(f"  {s['events']} switching events; stats: {json.dumps(r.stats, default=float)}")
        print(f"  energy audit: {json.dumps(r.energy, default=float)}")
    return 0


def _cmd_export_spice(a):
    from .circuit import load_circuit
    from .spice import export_spice

    cf = load_circuit(a.circuit)
    t_end = a.t_end if a.t_end is not None else cf.simulation.get("t_end")
    if t_end is None:
        raise PwlsimError(f"{a.circuit}: give --t-end (the file has no [simulation] t_end)")
    _check_out_file(a.out, inputs=(a.circuit,))
    txt = export_spice(cf.circuit, cf.controls, t_end, a.dt_max, probes=a.probe)
    _write_atomic(a.out, txt)
    print(f"{a.out}: ngspice netlist of {cf.circuit.name!r}, t_end {t_end:.6g} s, dt_max {a.dt_max:.3g} s")
    return 0


def _cmd_demo(a):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._paths import bundled_file
    from ._simulate import simulate
    from .circuit import load_circuit

    _make_out_dir(a.out)
    cf = load_circuit(bundled_file("buck.toml"))
    h5 = os.path.join(a.out, "demo.h5")
    res = simulate(cf.circuit, controls=cf.controls, out=h5, **cf.simulation)
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    ax[0].plot(res.t * 1e3, res["V(out)"], label="V(out)")
    ax[0].set_ylabel("output voltage [V]")
    ax[1].plot(res.t * 1e3, res["I(L1)"], label="I(L1)", color="C1")
    ax[1].set_ylabel("inductor current [A]")
    ax[1].set_xlabel("time [ms]")
    for x in ax:
        x.legend(loc="lower right")
        x.grid(alpha=0.3)
    fig.suptitle("pwlsim demo: 48 V → 24 V buck converter, 20 kHz")
    png = os.path.join(a.out, "demo.png")
    fig.tight_layout()
    savefig_atomic(fig, png, dpi=120)
    plt.close(fig)
    summ = res.summary()
    summ["plot"] = png
    if a.json:
        print(_json(summ))
    else:
        print(f"wrote {h5} and {png}: {res.stats['steps']} steps, {res.stats['events']} events, "
              f"{res.stats['wall_time_s']:.3f} s wall, energy residual {res.energy['relative_residual']:.1e}")
    return 0


def _cmd_study(a):
    from .scenario import load_scenario

    sc = load_scenario(a.scenario)
    if a.cmd == "table4":  # (the options checked before the output directory is made)
        if a.scheduler and a.tier == "analytic":
            raise PwlsimError("--scheduler applies only to --tier loss_map or switching")
        if (a.t_end is not None or a.dt is not None) and a.tier != "switching":
            raise PwlsimError(f"{'--t-end' if a.t_end is not None else '--dt'} applies only to --tier switching")
        if a.tier == "switching":
            from .studies._table4_switching import check_options

            check_options(sc, t_end=a.t_end, dt=25e-6 if a.dt is None else a.dt, scheduler=a.scheduler)
    _make_out_dir(a.out)
    if a.cmd == "fig5":
        from .studies import run_fig5

        res = run_fig5(a.out, sc)
        line = (f"conventional {res['conventional']['voltage_levels']} levels, dual {res['dual_inverter']['voltage_levels']} "
                f"levels, ripple ratio {res['ripple_ratio']:.3f}")
    elif a.cmd == "fig6":
        from .studies import run_fig6

        res = run_fig6(a.out, sc)
        tr = res["total_ratio"]
        line = (f"total conventional/dual = {tr['analytic']:.4f} analytic, {tr['simulated']:.4f} simulated "
                f"(paper {tr['paper']})")
    elif a.cmd == "table4":
        from .studies import run_table4

        opts = {"scheduler": a.scheduler, "progress": sys.stderr.isatty()} if a.tier != "analytic" else {}
        if a.tier == "switching":
            opts.update(t_end=a.t_end, **({} if a.dt is None else {"dt": a.dt}))
        res = run_table4(a.out, sc, tier=a.tier, **opts)
        line = ", ".join(f"{c} {s}: " + ("undefined" if res[c].get(s) is None else f"{res[c][s]:.2f} %")
                         for c in ("highway", "urban") for s in ("dual_inverter", "conventional") if s in res[c])
        if a.tier == "switching":
            span = "whole cycles" if res["whole_cycles"] else f"first {res['t_end_s']:.10g} s"
            line += f" at switching level ({span}; {res['wall_s']:.0f} s)"
    else:
        from .studies import run_fig7

        res = run_fig7(a.out, sc)
        line = "wrote fig7.png"
    if a.json:
        print(_json(res))
    else:
        print(f"{a.cmd} -> {a.out}: {line}")
    return 0


def _analytic_over(sc, cycle, system, t_end):
    """Eq. 19 of the analytic tier over [0, t_end] of the cycle (the window the switching
    run covered; the whole cycle's value beside a part of it compared unlike things)."""
    from .studies._table4_switching import analytic_over

    return analytic_over(sc, cycle, system, t_end)


def _analytic_text(eta, window, t_end):
    """The analytic tier's part of cycle-switching's line (`window`: the run's, [0, t_end])."""
    span = f"[{window[0]:g}, {window[1]:.10g}] s"
    if eta is None:
        return f"no analytic tier over {span} (eq. 19 is 0 / 0 there: nothing delivered or lost)"
    return f"{100 * eta:.2f} % analytic tier over {span}"


def _eta_text(eta):
    return "undefined (0 / 0: nothing delivered or lost over the window)" if eta is None else f"{100 * eta:.2f} %"


def _cmd_cycle_switching(a):
    from .scenario import load_scenario
    from .studies._cycle_switching import run_cycle_switching

    sc = load_scenario(a.scenario)
    _make_out_dir(a.out)  # the output directory first: the run takes minutes
    res = run_cycle_switching(sc, a.cycle, dt=a.dt, t_end=a.t_end, progress=sys.stderr.isatty(), system=a.system,
                              specialise=a.specialise)
    res.pop("_series")
    res["eta_analytic_tier"], res["analytic_tier_window_s"] = _analytic_over(sc, a.cycle, a.system, res["t_end_s"])
    suffix = "" if a.system == "conventional" else "_dual_inverter"
    path = os.path.join(a.out, f"cycle_switching_{a.cycle}{suffix}.json")
    _write_atomic(path, json.dumps(res, indent=1, default=float))
    if a.json:
        print(_json(res))
    else:
        print(f"cycle-switching {a.cycle} ({a.system}) -> {path}: {res['t_end_s']:.10g} s simulated in {res['wall_s']:.0f} s, "
              f"eta (eq. 19) {_eta_text(res['eta_eq19']['eta'])} switching level, "
              + _analytic_text(res["eta_analytic_tier"], res["analytic_tier_window_s"], res["t_end_s"]))
    return 0


def _cmd_reproduce(a):
    from .scenario import load_scenario
    from .studies._reproduce import run_reproduce

    load_scenario(a.scenario)  # (a missing or bad scenario stops before the output directory is made)
    _make_out_dir(a.out)
    out = run_reproduce(a.out, a.scenario, quick=a.quick, progress=sys.stderr.isatty())
    print(f"wrote {os.path.join(a.out, 'REPORT.md')} ({', '.join(f'{k} {v:.1f} s' for k, v in out['wall_s'].items())})")
    return 0


def _raise_terminated(signum, frame):
    raise Interrupted(signum)


_raise_terminated._pwlsim_raise = True  # (pwlsim.simulate defers it to a kernel return)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Every warning as one line on stderr.

    An :class:`~pwlsim.AccuracyWarning` is its message (``pwlsim: ...``); any other
    is ``pwlsim: warning: MESSAGE``, with the category and the place it was issued
    from when it is not pwlsim's own (a message that starts ``pwlsim:``). Python's
    own format took two lines, the second the source line that issued it.
    """
    from ._errors import AccuracyWarning

    msg = " ".join(str(message).split())
    if issubclass(category, AccuracyWarning):
        text = msg if msg.startswith("pwlsim:") else "pwlsim: warning: " + msg
    elif msg.startswith("pwlsim:"):
        text = "pwlsim: warning: " + msg[len("pwlsim:"):].lstrip()
    else:
        text = f"pwlsim: warning: {msg} ({category.__name__}, {os.path.basename(str(filename))}:{lineno})"
    try:
        sys.stderr.write(text + "\n")
    except (OSError, ValueError, AttributeError):  # (no stderr to write to: as Python's own showwarning)
        pass


def main(argv=None):
    """Entry point of the ``pwlsim`` console script."""
    args = _parser().parse_args(argv)
    old_show, warnings.showwarning = warnings.showwarning, _show_warning
    old_term = None
    if threading.current_thread() is threading.main_thread():
        # SIGTERM as an interrupt: a run stops cleanly (no temporary file left behind)
        old_term = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return {"simulate": _cmd_simulate, "info": _cmd_info, "demo": _cmd_demo, "export-spice": _cmd_export_spice,
                "fig5": _cmd_study,
                "fig6": _cmd_study,
                "table4": _cmd_study, "fig7": _cmd_study, "reproduce": _cmd_reproduce,
                "cycle-switching": _cmd_cycle_switching, "cache": _cmd_cache}[args.cmd](args)
    except PwlsimError as exc:
        msg = " ".join(str(exc).split())
        sys.stderr.write(f"pwlsim: error: {msg}\n")
        if getattr(exc, "hdf5_broken", False):
            # (a failed HDF5 write: the temporary file is gone, but h5py would crash in
            # the interpreter's teardown)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(2)
        return 2
    except BrokenPipeError:  # the reader of our output went away (`pwlsim info F | head`): not an error of ours
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a file the command writes or reads (disk full, permissions, ...)
        where = f": {exc.filename!r}" if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"pwlsim: error: {exc.strerror or ' '.join(str(exc).split())}{where}\n")
        return 2
    except KeyboardInterrupt as exc:
        if getattr(exc, "signum", signal.SIGINT) == signal.SIGTERM:
            sys.stderr.write("pwlsim: terminated\n")
            return 128 + signal.SIGTERM
        sys.stderr.write("pwlsim: interrupted\n")
        return 130
    finally:
        warnings.showwarning = old_show
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
