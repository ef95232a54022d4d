"""The result of a simulation, and its HDF5 file format.

A :class:`Result` holds raw arrays and offers convenient views:

* ``t`` [s] and ``signals`` (one column per probe) at the recorded grid points,
  ``result["I(L1)"]`` returns a probe's column;
* ``integrals``: cumulative integrals at the same instants (column names in
  ``integral_names``: ``int_i(dev)`` [A s], ``int_i2(dev)`` [A^2 s], ``int_p(src)``
  [J] absorbed by a source, ...), from which conduction losses over any window
  follow exactly by differencing;
* ``events``: the switching-event record -- time [s], device index, kind
  (1 turn-on, 2 turn-off), current before/after [A], voltage before/after [V] --
  and ``event_config`` (the configuration bitmask after the event);
* ``stats``: steps, sub-steps, events, configurations, consistency iterations,
  wall time; ``energy``: the energy audit; ``meta``: circuit, parameters, version.

Files are written atomically: everything goes to ``NAME.tmp-PID-N`` and is renamed
to ``NAME`` only once complete, so an interrupted run never leaves a partial file
under the final name. Datasets are chunked and gzip-compressed; long runs
append chunk by chunk (:class:`ResultWriter`), so memory stays flat.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import threading
from dataclasses import dataclass, field

import numpy as np

from ._atomic import check_output_file
from ._errors import ParameterError, ResultFileError

__all__ = ["Result", "ResultWriter", "EVENT_COLUMNS", "load_result"]

EVENT_COLUMNS = ("t", "device", "kind", "i_before", "i_after", "v_before", "v_after")
FORMAT = "pwlsim-result-1"


_HOOK_LOCK = threading.RLock()  # (re-entrant: a collection inside it may run a deallocator's report)
_MUTED = {}  # temporary file -> [h5py reports naming it dropped, the first one's text]
_SEQ = itertools.count(1)  # writers made in this process (their temporary names)


def _h5py_report(exc, tb):
    """[count, text] of the muted file an h5py deallocator's report names, else None."""
    from ._errors import PwlsimError

    try:
        if isinstance(exc, PwlsimError) or not isinstance(exc, (RuntimeError, OSError)):
            return None
        if tb is not None:
            while tb.tb_next is not None:
                tb = tb.tb_next
            f = tb.tb_frame.f_code.co_filename
            if "h5py" not in f or not f.endswith(".pyx"):
                return None
        text = str(exc)
        for p in tuple(_MUTED):
            if f"'{p}'" in text:
                return _MUTED.get(p)
    except Exception:  # pragma: no cover - (in the interpreter's teardown)
        pass
    return None


def _count(rec, exc):
    if rec is not None:
        with _HOOK_LOCK:
            rec[0] += 1
            rec[1] = rec[1] or str(exc)
        return True
    return False


def _mute(path):
    """Drop h5py's reports about ``path`` (from any thread) until :func:`_unmute_path`.

    After a failed write h5py reports each object it cannot release from its
    deallocator -- in the write itself, as the exception unwinds, and later -- as a
    traceback through ``sys.excepthook`` (innermost frame in h5py's ``.pyx`` code) and an
    "Exception ignored in h5py..." through ``sys.unraisablehook``, every one naming the
    file. In the main thread the guarded write also mutes stderr's descriptor
    (:meth:`ResultWriter._guarded`); a worker thread cannot (the descriptor is the
    process's), so these hooks drop exactly those reports for a muted file and pass
    everything else (never a pwlsim error) on to the hooks they replaced. Each hook is
    installed when a write starts, unless it is ours already. Returns the count of
    reports dropped so far.
    """
    import sys

    with _HOOK_LOCK:
        _MUTED.setdefault(path, [0, ""])
        if not getattr(sys.excepthook, "_pwlsim", False):
            prev_exc = sys.excepthook

            def excepthook(typ, value, tb):
                if not _count(_h5py_report(value, tb), value):
                    prev_exc(typ, value, tb)

            excepthook._pwlsim = True
            sys.excepthook = excepthook
        if not getattr(sys.unraisablehook, "_pwlsim", False):
            prev_unr = sys.unraisablehook

            def unraisablehook(u):
                if "h5py" not in str(u.object) or not _count(_h5py_report(u.exc_value, None), u.exc_value):
                    prev_unr(u)

            unraisablehook._pwlsim = True
            sys.unraisablehook = unraisablehook
        return _MUTED[path][0]


def _unmute_path(path):
    with _HOOK_LOCK:
        _MUTED.pop(path, None)


_EXIT_GUARD = []
_BROKEN_IDS = set()  # HDF5 identifiers of the files whose write failed


def _flush_other_hdf5_files():
    """Flush every HDF5 file still open in this process but the broken ones (at exit,
    where HDF5's own exit handler, which would close them, is skipped)."""
    try:
        import h5py

        for fid in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE):
            try:
                if fid.id not in _BROKEN_IDS:  # (a broken file's name or flush would crash)
                    h5py.h5f.flush(fid)
            except Exception:  # (a file that cannot be flushed: as HDF5's handler would fare)
                pass
    except Exception:  # pragma: no cover
        pass


def _skip_hdf5_exit_handler():
    """End the process, once Python has finalised, without HDF5's exit handler.

    After a failed write HDF5 keeps objects it could not close; its exit handler
    (``H5_term_library``, registered with the C library's ``atexit`` when h5py loads
    HDF5) closes them again and crashes (a segmentation fault in ``H5FO_top_decr``:
    exit status 139 after a script had caught the :class:`ResultFileError`). The C exit
    handlers run in reverse order of registration, so one registered now runs before
    HDF5's: glibc's ``on_exit`` passes it the exit status, and it is ``_exit`` itself,
    which ends the process with that status. What the skipped handlers would have done
    is done first, in a Python ``atexit`` handler: every other open HDF5 file is flushed
    (HDF5's handler would have closed them) and C's stdio buffers are flushed (Python
    flushes its own streams). Other C libraries' exit handlers registered before this
    one do not run. Linux (glibc) only; elsewhere nothing changes.
    """
    import sys

    with _HOOK_LOCK:
        if _EXIT_GUARD or not sys.platform.startswith("linux"):
            return
        _EXIT_GUARD.append(None)
        try:
            import atexit
            import ctypes

            libc = ctypes.CDLL(None)
            on_exit, exit_now, fflush = libc.on_exit, libc._exit, libc.fflush
            fflush.argtypes = [ctypes.c_void_p]
            on_exit.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
            on_exit.restype = ctypes.c_int
            addr = ctypes.cast(exit_now, ctypes.c_void_p).value
        except Exception:  # pragma: no cover - not glibc
            return

        def before_exit():
            _flush_other_hdf5_files()
            fflush(None)

        if on_exit(addr, None) == 0:
            atexit.register(before_exit)
            _EXIT_GUARD[0] = addr


@dataclass
class Result:
    """Simulation result (see module docstring)."""

    t: np.ndarray
    signals: np.ndarray
    signal_names: list
    integrals: np.ndarray
    integral_names: list
    events: np.ndarray
    event_config: np.ndarray
    device_names: list
    stats: dict = field(default_factory=dict)
    energy: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    final_state: np.ndarray = None
    state_names: list = field(default_factory=list)
    path: str | None = None

    def __getitem__(self, name):
        try:
            return self.signals[:, self.signal_names.index(name)]
        except ValueError:
            raise KeyError(f"no probe {name!r}; recorded: {self.signal_names}") from None

    def integral(self, name):
        """Cumulative integral column ``name`` (e.g. ``"int_i2(inv.a.hi.T)"``)."""
        try:
            return self.integrals[:, self.integral_names.index(name)]
        except ValueError:
            raise KeyError(f"no integral {name!r}") from None

    def events_of(self, device):
        """Rows of the event record that concern ``device`` (name or index)."""
        d = self.device_names.index(device) if isinstance(device, str) else int(device)
        return self.events[self.events[:, 1] == d]

    def save(self, path):
        """Write to HDF5 atomically (temporary file, then rename)."""
        w = ResultWriter(path, self.signal_names, self.integral_names, self.device_names, self.meta)
        try:
            w.append_samples(self.t, self.signals, self.integrals)
            w.append_events(self.events, self.event_config)
            w.finish(self.stats, self.energy, self.final_state, self.state_names)
        except BaseException:
            w.abort()
            raise
        self.path = str(path)
        return self.path

    def summary(self):
        """Machine-readable summary (JSON-serialisable)."""
        return {
            "circuit": self.meta.get("circuit"),
            "t_end": float(self.t[-1]) if len(self.t) else float(self.meta.get("t_end", 0.0)),
            # (a run streamed to its file with keep=False holds no arrays: its counts)
            "samples": int(len(self.t)) if len(self.t) else int(self.stats.get("samples", 0)),
            "probes": list(self.signal_names),
            "events": int(self.stats.get("events", len(self.events))),
            "stats": self.stats,
            "energy": self.energy,
            "path": self.path,
        }


class ResultWriter:
    """Streams a result into an HDF5 file that appears under its name only when complete."""

    def __init__(self, path, signal_names, integral_names, device_names, meta):
        self.path = os.fspath(path)
        # (one name per writer: a retry's reports are not the broken file's)
        self.tmp = f"{self.path}.tmp-{os.getpid()}-{next(_SEQ)}"
        d = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(d):
            raise ResultFileError(f"output directory {d!r} does not exist")
        if os.path.isdir(self.path):
            raise ResultFileError(f"output path {self.path!r} is a directory: give a file name such as run.h5")
        check_output_file(self.path)  # (the rename would replace a link, a FIFO or a device)
        import h5py  # (at first use: ~40 ms of import pwlsim, not needed to simulate)

        try:
            self.f = h5py.File(self.tmp, "w")
        except OSError as exc:
            raise ResultFileError(f"cannot write {self.path!r}: {exc}") from None
        try:
            self._layout(meta, signal_names, integral_names, device_names)
        except BaseException:
            self.abort()
            raise

    def _layout(self, meta, signal_names, integral_names, device_names):
        f = self.f
        f.attrs["format"] = FORMAT
        f.attrs["meta"] = json.dumps(meta, default=_json_default)
        for k, v in meta.items():
            if isinstance(v, (str, int, float)):
                f.attrs[k] = v
        ns, ni = len(signal_names), len(integral_names)
        kw = dict(compression="gzip", compression_opts=4, shuffle=True)
        f.create_dataset("t", shape=(0,), maxshape=(None,), dtype="f8", chunks=(16384,), **kw)
        f["t"].attrs["unit"] = "s"
        # (a zero-width record -- no probes, or integrals off -- keeps a chunk width of 1:
        # HDF5 chunks cannot be empty and may not exceed the maximum shape)
        f.create_dataset("signals", shape=(0, ns), maxshape=(None, max(ns, 1)), dtype="f8", chunks=(4096, max(ns, 1)),
                         **kw)
        f["signals"].attrs["names"] = json.dumps(list(signal_names))
        f["signals"].attrs["units"] = json.dumps([_unit(s) for s in signal_names])
        f.create_dataset("integrals", shape=(0, ni), maxshape=(None, max(ni, 1)), dtype="f8", chunks=(4096, max(ni, 1)),
                         **kw)
        f["integrals"].attrs["names"] = json.dumps(list(integral_names))
        f.create_dataset("events", shape=(0, 7), maxshape=(None, 7), dtype="f8", chunks=(8192, 7), **kw)
        f["events"].attrs["columns"] = json.dumps(EVENT_COLUMNS)
        f["events"].attrs["units"] = json.dumps(["s", "", "", "A", "A", "V", "V"])
        f["events"].attrs["kind"] = "1 = turn-on, 2 = turn-off"
        f.create_dataset("event_config", shape=(0,), maxshape=(None,), dtype="i8", chunks=(8192,), **kw)
        f.attrs["devices"] = json.dumps(list(device_names))

    @staticmethod
    def _append(ds, arr):
        n = ds.shape[0]
        ds.resize(n + arr.shape[0], axis=0)
        ds[n:] = arr

    def _guarded(self, fn):
        """Run an HDF5 write; a failure (e.g. the disk is full) becomes a ResultFileError.

        After a failed write HDF5 cannot release the file's objects, and h5py prints a
        traceback for each (dozens of lines on stderr, straight from C) and crashed at
        interpreter exit. So stderr's descriptor points at a temporary file during the
        write (main thread only): HDF5's or h5py's reports there are taken as a failed
        write (they print nothing otherwise), anything else is shown after it. After a
        failure stderr stays muted until :meth:`abort`, and
        the error is marked so that the CLI ends the process without the interpreter's
        teardown. In every thread, h5py's reports that name this file are dropped during
        the write (and for good after a failure; they mark the write as failed, see
        :func:`_mute`), and after a failure the process ends without HDF5's crashing exit
        handler (:func:`_skip_hdf5_exit_handler`).
        """
        import sys
        import tempfile
        import threading

        held = saved = None
        # (the descriptor is the process's: redirected only from the main thread, and
        # never while a failure has it muted)
        if threading.current_thread() is threading.main_thread() and getattr(self, "_saved_fd", None) is None:
            try:
                if sys.stderr is not None:
                    sys.stderr.flush()
                held = tempfile.TemporaryFile()
                saved = os.dup(2)
                os.dup2(held.fileno(), 2)
            except (OSError, ValueError):  # (no descriptor to spare, or none open on 2: unguarded)
                if saved is not None:
                    os.close(saved)
                if held is not None:
                    held.close()
                held = saved = None
        failed = None
        text = ""
        dropped = _mute(self.tmp)
        try:
            fn()
            rec = _MUTED.get(self.tmp) or [0, ""]
            if rec[0] > dropped:
                # h5py reported an object it could not release: the write failed
                m = re.search(r"error message = '([^']*)'", rec[1])
                raise RuntimeError(f"file write failed: {m.group(1) if m else 'HDF5 could not release an object'}")
            if held is not None and os.fstat(held.fileno()).st_size > 0:
                held.seek(0)
                text = held.read().decode(errors="replace")
            if "HDF5" in text or "h5py" in text:
                # HDF5 reported errors without raising (e.g. a chunk it could not write)
                m = re.search(r"error message = '([^']*)'", text)
                raise RuntimeError(f"file write failed: {m.group(1)}" if m else "HDF5 reported an error")
        except (OSError, RuntimeError) as exc:  # HDF5's and h5py's write errors
            failed = exc
        finally:
            if failed is None:
                _unmute_path(self.tmp)  # (also when another exception, an interrupt, ends it)
            if saved is not None:
                if failed is not None:
                    self._saved_fd = saved  # stderr muted until abort()
                    null = os.open(os.devnull, os.O_WRONLY)
                    os.dup2(null, 2)
                    os.close(null)
                else:  # success, or another exception (an interrupt, a bug): stderr back now
                    os.dup2(saved, 2)
                    os.close(saved)
                held.close()
        if failed is not None:  # (its reports stay dropped: the file is broken)
            try:
                _BROKEN_IDS.add(self.f.id.id)
            except Exception:  # pragma: no cover
                pass
            _skip_hdf5_exit_handler()
            err = ResultFileError(f"cannot write {self.path!r}: {' '.join(str(failed).split())[:160]}")
            err.hdf5_broken = True
            raise err from None
        if text:  # anything else printed meanwhile (another library's warning) is shown
            try:
                os.write(2, text.encode())
            except OSError:  # pragma: no cover
                pass

    def _unmute(self):
        fd = getattr(self, "_saved_fd", None)
        if fd is not None:
            os.dup2(fd, 2)
            os.close(fd)
            self._saved_fd = None

    def append_samples(self, t, signals, integrals):
        if len(t):
            f = self.f

            def write():  # (the datasets are opened and released inside the guard)
                self._append(f["t"], np.asarray(t))
                self._append(f["signals"], np.asarray(signals))
                self._append(f["integrals"], np.asarray(integrals))

            self._guarded(write)

    def append_events(self, events, config):
        if len(events):
            f = self.f

            def write():
                self._append(f["events"], np.asarray(events))
                self._append(f["event_config"], np.asarray(config))

            self._guarded(write)

    def finish(self, stats, energy, final_state=None, state_names=()):
        f = self.f

        def write():
            f.attrs["stats"] = json.dumps(stats, default=_json_default)
            f.attrs["energy"] = json.dumps(energy, default=_json_default)
            if final_state is not None:
                f.create_dataset("final_state", data=np.asarray(final_state))
                f["final_state"].attrs["names"] = json.dumps(list(state_names))
            f.close()

        self._guarded(write)
        # (the file is closed: a failed rename is a plain error, not a broken HDF5 file)
        check_output_file(self.path)
        try:
            os.replace(self.tmp, self.path)
        except OSError as exc:
            raise ResultFileError(f"cannot write {self.path!r}: {exc.strerror or exc}") from None

    def abort(self):
        import gc

        try:
            try:
                self.f.close()
            except Exception:  # pragma: no cover
                pass
            self.f = None
            gc.collect()  # (the broken file's objects report their errors now, muted)
        finally:
            self._unmute()
        if os.path.exists(self.tmp):
            os.remove(self.tmp)


def _unit(name):
    return "V" if name.startswith("V(") else "A" if name.startswith("I(") else ""


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _check_layout(r):
    """The parts of a loaded result have the types and shapes a written one has, and its
    times are finite and non-decreasing (ValueError)."""
    for what, names in (("signal names", r.signal_names), ("integral names", r.integral_names),
                        ("device names", r.device_names), ("state names", r.state_names)):
        if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
            raise ValueError(f"{what} are not a list of strings")
    for what, d in (("stats", r.stats), ("energy", r.energy), ("meta", r.meta)):
        if not isinstance(d, dict):
            raise ValueError(f"{what} is not a table")
    n = r.t.shape[0] if r.t.ndim == 1 else -1
    if n < 0:
        raise ValueError("t is not 1-D")
    if r.t.dtype.kind != "f":
        raise ValueError(f"t is not floating-point (dtype {r.t.dtype})")
    bad = np.flatnonzero(~np.isfinite(r.t))
    if len(bad):
        raise ValueError(f"t has {len(bad)} non-finite values, the first t[{bad[0]}] = {r.t[bad[0]]}")
    back = np.flatnonzero(np.diff(r.t) < 0)
    if len(back):
        k = int(back[0])
        raise ValueError(f"t decreases, from t[{k}] = {r.t[k]!r} to t[{k + 1}] = {r.t[k + 1]!r}")
    for what, a, cols in (("signals", r.signals, len(r.signal_names)), ("integrals", r.integrals, len(r.integral_names))):
        if a.ndim != 2 or a.shape != (n, cols):
            raise ValueError(f"{what} have shape {a.shape}, not ({n}, {cols})")
    if r.events.ndim != 2 or r.events.shape[1] != len(EVENT_COLUMNS) or r.event_config.shape[0] != r.events.shape[0]:
        raise ValueError(f"events have shape {r.events.shape}, configurations {r.event_config.shape}")


def load_result(path):
    """Read a result file written by :meth:`Result.save` or a streaming run.

    Parameters
    ----------
    path : str or os.PathLike
        The result file (HDF5).

    Returns
    -------
    Result
        Its arrays, names, statistics, energy audit and meta; ``path`` set.

    Raises
    ------
    ParameterError
        If ``path`` is not a file name (str, bytes or path-like).
    ResultFileError
        If the file does not exist, cannot be read or is not a pwlsim result, or its
        layout is damaged (parts missing, of the wrong type or shape, times that are
        not finite or that decrease).
    """
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise ParameterError(f"load_result: path must be a file name (str or path-like), got "
                             f"{type(path).__name__} {path!r:.60}")
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ResultFileError(f"no such result file: {path!r}")
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise ResultFileError(f"{path!r} is not a pwlsim result file")
            fs = f["final_state"][...] if "final_state" in f else None
            sn = json.loads(f["final_state"].attrs["names"]) if "final_state" in f else []
            res = Result(
                t=f["t"][...],
                signals=f["signals"][...],
                signal_names=json.loads(f["signals"].attrs["names"]),
                integrals=f["integrals"][...],
                integral_names=json.loads(f["integrals"].attrs["names"]),
                events=f["events"][...],
                event_config=f["event_config"][...],
                device_names=json.loads(f.attrs["devices"]),
                stats=json.loads(f.attrs["stats"]),
                energy=json.loads(f.attrs["energy"]),
                meta=json.loads(f.attrs["meta"]),
                final_state=fs,
                state_names=sn,
                path=path,
            )
            _check_layout(res)
            return res
    except ResultFileError:
        raise  # (an OSError too: as it is, not wrapped in "cannot read")
    except (KeyError, ValueError, TypeError) as exc:  # the format tag, but not every part of the layout
        raise ResultFileError(f"{path!r} is an incomplete or damaged pwlsim result file ({exc})") from None
    except OSError as exc:
        raise ResultFileError(f"cannot read {path!r}: {exc}") from None
